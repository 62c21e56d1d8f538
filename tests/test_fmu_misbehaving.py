"""FMUs that misbehave (issue 21), each a real FMU compiled here from the project's C sources with
fmi2DoStep / fmi2GetReal wrapped (tests/misbehaving_fmu.py), loaded through `--fmu plant=PATH`:
one that hangs is ended by Ctrl-C, SIGTERM, SIGHUP or --step-timeout; one that crashes ends the run,
not the process, with --isolate-fmus; non-finite or absurd outputs end the run naming the variable.
Every case: one line naming the FMU, a finalized log of every tick before the trouble."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import misbehaving_fmu
from cosim.api import Simulation, load_scenario, override
from cosim.config.scenario import with_fmus
from cosim.logging.reader import log_summary

ROOT = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.skipif(not misbehaving_fmu.available() or sys.platform != "linux",
                                reason="needs gcc and objcopy on Linux")


@pytest.fixture(scope="module")
def bad_plant(tmp_path_factory, fmus):
    return misbehaving_fmu.build(tmp_path_factory.mktemp("bad-plant"))


def _scenario(plant: Path, duration: float = 0.2):
    return with_fmus(override(load_scenario("x-move"), [f"duration={duration}"]), {"plant": str(plant)})


def _last_s(log: Path) -> float:
    s = log_summary(log)   # raises unless the log is finalized and readable
    return s.end_ns * 1e-9 if hasattr(s, "end_ns") else s.duration_s


def _start(args, env_extra, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), **env_extra}
    return subprocess.Popen([sys.executable, "-m", "cosim.cli", *map(str, args)], cwd=tmp_path, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _wait_for(path: Path, proc) -> None:
    while not path.exists():
        assert proc.poll() is None, proc.stderr.read()
        time.sleep(0.02)


def _one_line(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


@pytest.mark.parametrize("sig, times, isolate", [("SIGINT", 1, False), ("SIGINT", 3, False), ("SIGTERM", 1, True),
                                                 ("SIGHUP", 2, False)])
def test_a_hanging_fmu_is_ended_by_a_stop_signal(bad_plant, tmp_path, sig, times, isolate):
    marker, out = tmp_path / "hanging", tmp_path / "run.mcap"
    proc = _start(["run", "x-move", "--duration", "5", "--fmu", f"plant={bad_plant}", "--out", out, "--quiet",
                   *(["--isolate-fmus"] if isolate else [])],
                  {"COSIM_TEST_MISBEHAVE": "hang@0.05", "COSIM_TEST_MARKER": str(marker)}, tmp_path)
    _wait_for(marker, proc)
    for _ in range(times):
        proc.send_signal(getattr(signal, sig))
        time.sleep(0.05)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + getattr(signal, sig), err
    line = _one_line(err)
    assert line.startswith(f"cosim: interrupted by {sig} at 0.05"), line
    assert "plant (TurtlePlant)" in line and "fmi2DoStep(t=0.050 s" in line and "log finalized" in line
    assert abs(_last_s(out) - 0.050) < 1e-9   # every tick before the hang
    assert not (tmp_path / "run.mcap.partial").exists()


# the compiled FMU groups (default), the Python path (NUMBA_DISABLE_JIT=1: FmuInstance.step_with):
# each names the FMI call that hangs; isolated FMUs: the same watchdog (the SIGTERM case above)
# (a read that hangs at 0.050 s: the log ends with the tick before, 0.049 s)
@pytest.mark.parametrize("mode, env, shown, last", [
    ("hang", {}, "plant (TurtlePlant) in fmi2DoStep(t=0.050 s", 0.050),
    ("ghang", {}, "plant (TurtlePlant) in fmi2GetReal", 0.049),
    ("hang", {"NUMBA_DISABLE_JIT": "1"}, "plant (TurtlePlant) in fmi2DoStep(t=0.050 s", 0.050)])
def test_step_timeout_ends_a_hanging_fmu_unasked(bad_plant, tmp_path, mode, env, shown, last):
    out = tmp_path / "run.mcap"
    proc = _start(["run", "x-move", "--duration", "5", "--fmu", f"plant={bad_plant}", "--out", out, "--quiet",
                   "--step-timeout", "0.3"], {"COSIM_TEST_MISBEHAVE": f"{mode}@0.05", **env}, tmp_path)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 1, err
    line = _one_line(err)
    assert shown in line and "--step-timeout" in line, line
    assert abs(_last_s(out) - last) < 1e-9


def test_the_compiled_group_is_loaded_before_the_run_and_counts_per_fmi_call(fmus):
    """The group's core is compiled or loaded when the group is made, not inside the first tick
    (where --step-timeout would take the compile for a hanging FMU), and between FMI calls the
    watchdog sees no call in progress."""
    from cosim.fmu import compiled
    from cosim.system.fmu_blocks import FmuNetwork

    if not compiled.available():
        pytest.skip("NUMBA_DISABLE_JIT=1: no compiled groups")
    net = FmuNetwork(fmus, {}, {})
    net.instantiate()
    try:
        assert net.motor_group is not None and compiled._step_group.signatures
        assert net.motor_group.progress() is None and net.plant_group.progress() is None
        net.initialize()
        net.read_plant()
        net.motor_group.step(0.0, 1e-3)
        assert net.motor_group.progress() is None   # (row, call) only while a call runs
    finally:
        net.free()


@pytest.mark.parametrize("mode, how", [("segv", "SIGSEGV"), ("abort", "SIGABRT"), ("exit", "status 3")])
def test_a_crashing_fmu_ends_the_run_not_the_process(bad_plant, tmp_path, monkeypatch, mode, how):
    monkeypatch.setenv("COSIM_TEST_MISBEHAVE", f"{mode}@0.05")   # read by the FMU process
    out = tmp_path / "run.mcap"
    sim = Simulation(_scenario(bad_plant), out, isolate_fmus=True)
    s = sim.run()
    assert not s.completed and how in s.error and "plant (TurtlePlant) in fmi2DoStep(t=0.050 s" in s.error
    assert abs(_last_s(out) - 0.050) < 1e-9
    assert sim.context.network.host.proc.poll() is not None   # no process left behind


def test_isolated_fmus_give_the_same_run(fmus, tmp_path):
    sc = override(load_scenario("x-move"), ["duration=0.3"])
    a = Simulation(sc, None).run()
    b = Simulation(sc, None, isolate_fmus=True).run()
    assert b.completed and a.final_error_m == b.final_error_m and a.peak_wheel_slip == b.peak_wheel_slip


@pytest.mark.parametrize("mode, shown", [("nan", "x = nan"), ("inf", "x = inf"), ("huge", "x = 1e+300")])
def test_a_non_finite_or_absurd_output_ends_the_run_naming_it(bad_plant, tmp_path, monkeypatch, mode, shown):
    monkeypatch.setenv("COSIM_TEST_MISBEHAVE", f"{mode}@0.05")
    out = tmp_path / "run.mcap"
    s = Simulation(_scenario(bad_plant), out).run()
    assert not s.completed and s.error.startswith("plant (TurtlePlant): fmi2GetReal returned " + shown), s.error
    assert abs(s.sim_time_s - 0.050) < 1e-9 and abs(_last_s(out) - 0.049) < 1e-9


def test_a_non_finite_output_on_the_command_line_is_one_line_exit_1(bad_plant, tmp_path):
    out = tmp_path / "run.mcap"
    proc = _start(["run", "x-move", "--duration", "0.2", "--fmu", f"plant={bad_plant}", "--out", out, "--quiet"],
                  {"COSIM_TEST_MISBEHAVE": "nan@0.05"}, tmp_path)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1
    assert "run stopped at 0.050 s: plant (TurtlePlant): fmi2GetReal returned x = nan" in _one_line(err)
