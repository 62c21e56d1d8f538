"""Strict numbers and one source of truth (issue 13): strings are not numbers, --duration/--seed are
decimal, planner internals are not settable or range-checked, the start pose is given once, no value
is given twice. Every refusal is one line `cosim: error: FIELD: ...`, exit 2."""

from __future__ import annotations

import pytest

from cosim.cli import main


def _refused(capsys, args, *fragments):
    assert main(args) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cosim: error: ") and "Traceback" not in err, err
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    return lines[0]


@pytest.mark.parametrize("args, fragments", [
    (["--set", 'planner.a_max="6"'], ["planner.a_max: expected a number, got '6'"]),
    (["--set", "planner.a_max=\uff16"], ["planner.a_max: expected a number, got '\uff16'"]),
    (["--set", "plant.mu.c1=0.5x"], ["plant.mu.c1: expected a number"]),
    (["--set", "control.zeta=inf"], ["control.zeta: expected a finite number"]),
    (["--set", "sensors.vision.latency_s=\"0.07\""], ["sensors.vision.latency_s: expected a number"]),
    (["--set", "planner.clamp_accel=yes"], ["planner.clamp_accel: expected true or false, got 'yes'"]),
    (["--set", "traction.hold_ticks=1.5", "--set", "planner.mode=fixed"], ["traction.hold_ticks: expected an integer"]),
    (["--set", "robot.robot_id=1.0"], ["robot.robot_id"]),
    (["--set", "robot.x0=\"1\""], ["robot.x0: expected a number"]),
    (["--duration", "0x10"], ["--duration: expected a decimal number of seconds", "'0x10'"]),
    (["--duration", "\uff12"], ["--duration: expected a decimal number"]),
    (["--duration", "1_0"], ["--duration"]),
    (["--seed", "0x10"], ["--seed: expected a non-negative decimal integer"]),
    (["--seed", "1.5"], ["--seed"]),
    (["--set", "planner.sample_time=1e-300"], ["planner.sample_time: not settable"]),
    (["--set", "planner.eps_position=1e-300"], ["planner.eps_position: must be in [0.0001, 0.1] m"]),
    (["--set", "traction.eps_slip=-1"], ["traction.eps_slip"]),
    (["--set", "planner.parking_gain=1e6"], ["planner.parking_gain: must be in [1, 10]"]),
    (["--set", "plant.x0=1"], ["plant.x0: the start pose is set once, as robot.x0"]),
    (["--set", "plant.phi0=0.5"], ["plant.phi0", "robot.phi0"]),
    (["--set", "plant.mu={c1=0.5}"], ["--set plant.mu: expected one value"]),
    (["--set", "planner.a_max=1", "--set", "planner.a_max=2"], ["--set planner.a_max: given twice ('1', then '2')"]),
    (["--set", "seed=3", "--seed", "4"], ["--seed: seed is also given by --set seed=...; give it once"]),
    (["--set", "duration=1"], ["--duration: duration is also given by --set duration="]),
])
def test_bad_numbers_and_second_sources_are_refused(capsys, fmus, tmp_path, args, fragments):
    out = tmp_path / "never.mcap"
    _refused(capsys, ["run", "x-move", "--duration", "0.05", "--out", str(out), "--quiet", *args], *fragments)
    assert not out.exists()


def test_toml_strings_are_not_numbers_but_toml_integers_are(capsys, fmus, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('duration = 0.05\n[planner]\na_max = "6"\n')
    _refused(capsys, ["run", str(bad), "--out", str(tmp_path / "b.mcap")], "planner.a_max: expected a number, got '6'")
    bad.write_text('duration = "0.05"\n')
    _refused(capsys, ["run", str(bad), "--out", str(tmp_path / "b.mcap")], "duration: expected a number, got '0.05'")
    bad.write_text('duration = 0.05\n[[events]]\nt = 0.01\nsurface = {wheels = [1.0], mu_scale = 0.5}\n')
    _refused(capsys, ["run", str(bad), "--out", str(tmp_path / "b.mcap")], "events[0].surface.wheels")
    # The same variable as a dotted name and as a nested table: given twice, refused.
    bad.write_text('duration = 0.05\n[plant]\n"mu.c1" = 0.5\n[plant.mu]\nc1 = 0.6\n')
    _refused(capsys, ["run", str(bad), "--out", str(tmp_path / "b.mcap")], "plant.mu.c1: given twice")
    bad.write_text('duration = 0.05\n[sensors]\n"vision.latency_s" = 0.05\nvision = {latency_s = 0.07}\n')
    _refused(capsys, ["run", str(bad), "--out", str(tmp_path / "b.mcap")], "sensors.vision.latency_s: given twice")
    # A TOML integer written in hex is an integer (TOML's own syntax), in a file and in --set.
    from cosim.config import scenario

    good = tmp_path / "good.toml"
    good.write_text('duration = 0.05\nseed = 0x10\n[planner]\na_max = 0x2\n')
    sc = scenario.load(good)
    assert sc.seed == 16 and sc.section("planner")["a_max"] == 2
    assert scenario.apply_overrides(sc, ["planner.a_max=0x3"]).section("planner")["a_max"] == 3


def test_the_start_pose_has_one_source(fmus, tmp_path):
    """robot.x0/y0/phi0 start the plant and the estimator at the same pose."""
    from cosim.logging.reader import read_topics_arrays
    from cosim.master import Simulation
    from cosim.config.scenario import apply_overrides, load

    sc = apply_overrides(load("x-move"), ["duration=0.05", "robot.x0=1.0", "robot.y0=-0.5", "robot.phi0=0.3"])
    sim = Simulation(sc, tmp_path / "pose.mcap")
    assert (sim.plant_params["x0"], sim.plant_params["y0"], sim.plant_params["phi0"]) == (1.0, -0.5, 0.3)
    sim.run()
    d = read_topics_arrays(tmp_path / "pose.mcap", ["/plant/truth", "/observer"])
    tr, ob = d["/plant/truth"], d["/observer"]
    assert (tr["x"][0], tr["y"][0], tr["phi"][0]) == (1.0, -0.5, 0.3)
    assert abs(ob["x"][0] - 1.0) < 1e-9 and abs(ob["y"][0] + 0.5) < 1e-9 and abs(ob["phi"][0] - 0.3) < 1e-9
