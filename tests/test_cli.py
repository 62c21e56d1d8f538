"""The `cosim` command as a user runs it: a real process (the venv's interpreter, `-m cosim.cli`),
real FMUs, a real MCAP log read back by `cosim info` and `cosim plot`; bad input gives one
`cosim: error:` line, exit 2, never a traceback."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.logging.reader import log_summary

ROOT = Path(__file__).resolve().parent.parent
BUILTINS = sorted(p.stem for p in (ROOT / "scenarios").glob("*.toml"))


def cosim(*args: str, cwd: Path | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, "-m", "cosim.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd or ROOT, env=env, timeout=timeout)


def assert_user_error(r: subprocess.CompletedProcess, *fragments: str) -> None:
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr and "Traceback" not in r.stdout
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cosim: error: "), r.stderr
    for f in fragments:
        assert f in lines[0], (f, lines[0])


@pytest.fixture(scope="module")
def x_move_log(tmp_path_factory, fmus):
    out = tmp_path_factory.mktemp("cli") / "x.mcap"
    r = cosim("run", "x-move", "--duration", "0.5", "--out", out, "--set", "traction.enabled=false")
    return out, r


def test_help():
    r = cosim("--help")
    assert r.returncode == 0 and r.stderr == ""
    for command in ("run", "scenarios", "info", "plot", "build-fmus"):
        assert command in r.stdout
    r = cosim("run", "--help")
    assert r.returncode == 0
    for option in ("--out", "--seed", "--duration", "--set", "SCENARIO".lower()):
        assert option in r.stdout.lower()


def test_scenarios_lists_every_builtin_one_line_each():
    r = cosim("scenarios")
    assert r.returncode == 0 and r.stderr == ""
    lines = r.stdout.strip().splitlines()
    assert [line.split()[0] for line in lines] == BUILTINS
    assert {"x-move", "xy-move", "deviation", "traction-error", "traction-vmax", "keeper", "sprint",
            "wet-patch"} <= set(BUILTINS)
    for line in lines:
        name, duration, unit, *description = line.split()
        assert float(duration) > 0 and unit == "s" and description, line


def test_run_writes_the_log_and_prints_the_summary(x_move_log):
    out, r = x_move_log
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    rows = {}
    for line in r.stdout.splitlines():
        parts = line.strip().split("  ")
        if len(parts) >= 2:
            rows[parts[0].strip()] = parts[-1].strip()
    for row in ("time to target", "final position error", "peak wheel slip", "lowest safety factor",
                "real-time factor"):
        assert row in rows, (row, r.stdout)
    assert rows["time to target"] == "not reached"  # 0.5 s of a 3 s move
    assert rows["final position error"].endswith(" mm") and float(rows["final position error"][:-3]) > 1000
    assert 0 <= float(rows["peak wheel slip"]) < 0.1
    assert rows["lowest safety factor"] == "1.00"  # traction control disabled
    assert rows["real-time factor"].endswith("x") and float(rows["real-time factor"][:-1]) > 0
    assert rows["simulated"].startswith("0.500 s")
    # the log is there, finalized, 500 ticks, with the override recorded in its metadata
    s = log_summary(out)
    counts = {t.topic: t.count for t in s.topics}
    assert counts["/plant/truth"] == 500 and counts["/tf"] == 1000
    assert '"enabled": false' in s.metadata["scenario"]["toml"]


def test_info_and_plot_on_the_log(x_move_log, tmp_path):
    out, _ = x_move_log
    r = cosim("info", out)
    assert r.returncode == 0, r.stderr
    assert "/plant/truth" in r.stdout and "turtle.PlantTruth" in r.stdout and "foxglove.FrameTransform" in r.stdout
    assert "fmu_hashes" in r.stdout and "x-move" in r.stdout
    png = tmp_path / "figs" / "x.png"
    r = cosim("plot", out, "--out", png)
    assert r.returncode == 0, r.stderr
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


@pytest.mark.parametrize("args, fragments", [
    (["run", "no-such-scenario"], ["no-such-scenario", "available", "x-move"]),
    (["run", "x-move", "--set", "planner.a_max"], ["expected key=value"]),
    (["run", "x-move", "--set", "bogus.key=1"], ["bogus.key", "unknown key"]),
    (["run", "x-move", "--set", "plant.bogus=1"], ["plant.bogus", "not a TurtlePlant parameter"]),
    (["run", "x-move", "--set", "duration=long"], ["duration", "'long'"]),
    (["run", "x-move", "--duration", "soon"], ["duration", "'soon'"]),
    (["run", "x-move", "--seed", "-1"], ["seed"]),
    (["run", "x-move", "--set", "plant.m=heavy"], []),
    (["run", "x-move", "--set", "planner.a_max=fast"], []),
    (["run", "x-move", "--set", "motor.R=0"], []),
    (["run", "x-move", "--set", "plant.mu.c1=0"], ["mu.c1", "out of range"]),
], ids=["unknown-scenario", "malformed-set", "unknown-set-key", "unknown-plant-parameter",
        "non-numeric-duration", "non-numeric-duration-option", "negative-seed", "non-numeric-plant-mass",
        "non-numeric-a-max", "zero-motor-resistance", "parameter-out-of-range"])
def test_bad_run_input(args, fragments, tmp_path):
    out = tmp_path / "never.mcap"
    r = cosim(*args, "--out", out)
    assert_user_error(r, *fragments)
    assert not out.exists()


@pytest.mark.parametrize("setting, field", [
    ("plant.m=heavy", "plant.m"),
    ("planner.a_max=fast", "planner.a_max"),
    ("motor.R=0", "motor.R"),
])
def test_bad_value_error_names_the_field(setting, field, tmp_path):
    r = cosim("run", "x-move", "--set", setting, "--out", tmp_path / "never.mcap")
    assert_user_error(r, field)


def test_bad_toml_files(tmp_path):
    bad = tmp_path / "broken.toml"
    bad.write_text('name = "broken"\nduration = [1.0\n')
    assert_user_error(cosim("run", bad), "broken.toml", "invalid TOML")
    unknown = tmp_path / "unknown.toml"
    unknown.write_text('duration = 1.0\n[planner]\na_max = 1.0\n[[events]]\nt = 0.0\nteleport = { x = 1 }\n')
    assert_user_error(cosim("run", unknown), "events[0]")
    assert_user_error(cosim("run", tmp_path / "missing.toml"), "missing.toml", "not found")


def test_bad_log_input(tmp_path):
    missing = tmp_path / "missing.mcap"
    assert_user_error(cosim("info", missing), "no such file", "missing.mcap")
    assert_user_error(cosim("plot", missing, "--out", tmp_path / "p.png"), "no such file")
    text = tmp_path / "notes.mcap"
    text.write_text("these are not the bytes you are looking for\n")
    assert_user_error(cosim("info", text), "not an MCAP file")
    assert_user_error(cosim("plot", text, "--out", tmp_path / "p.png"), "not an MCAP file")
    assert not (tmp_path / "p.png").exists()


def test_sigterm_ends_a_run_with_a_finalized_log(tmp_path, fmus):
    import signal
    import time

    from cosim.logging.reader import log_summary

    out = tmp_path / "term.mcap"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    proc = subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", "sprint", "--duration", "60",
                             "--out", str(out), "--quiet"], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    partial = out.with_name(out.name + ".partial")   # the log is written beside its target
    while (not partial.exists() or partial.stat().st_size < 200_000) and time.monotonic() < deadline:
        time.sleep(0.1)   # wait until it has logged something
    proc.send_signal(signal.SIGTERM)
    stdout, err = proc.communicate(timeout=60)
    assert proc.returncode == 143 and "Traceback" not in err
    assert "interrupted by SIGTERM" in err and "(stopped early)" in stdout  # the summary so far
    s = log_summary(out)
    assert 0 < s.duration_s < 60
    assert any(t.topic == "/plant/truth" and t.count > 100 for t in s.topics)


def test_bound_prints_the_physical_minimum_and_refuses_bad_input():
    r = cosim("bound", "x-move", "--no-oracle")
    assert r.returncode == 0, r.stderr
    line = next(l for l in r.stdout.splitlines() if "time-optimal" in l)
    assert 2.0 < float(line.split()[-2]) < 2.5          # x-move: 3 m, v_max 1.0: 2.25 s
    for args, text in ((("bound", "nosuch"), "no such built-in scenario"),
                       (("bound", "x-move", "--no-oracle", "--set", "plant.mu.c1=-1"), "mu.c1")):
        r = cosim(*args)
        assert r.returncode == 2 and "Traceback" not in r.stderr and text in r.stderr, r.stderr
