"""Physical plausibility (issue 12): values no robot like the Turtle has are refused with their range,
unless allow_unphysical; the one table covers every plant, motor, sensor, robot and event value; bad
scenario shapes (events after the end, absurd times, deep nesting) are one-line errors."""

from __future__ import annotations

import math

import pytest

from cosim.config import plausibility, scenario
from cosim.errors import CosimError
from cosim.master import Simulation


def _sc(*overrides: str):
    return scenario.apply_overrides(scenario.load("x-move"), ["duration=0.01", *overrides])


ISSUE_CASES = ["plant.m=1e9", "plant.r_wheel=1e-9", "motor.I_max=1e-9", "motor.gear_ratio=1e-9",
               "plant.R[1]=1e9", "plant.acc.r[1]=1e9", "plant.mu.c1=1e9", "plant.m=0.5",
               "sensors.vision.latency_s=5", "planner.a_max=99", "robot.x0=1000"]


@pytest.mark.parametrize("setting", ISSUE_CASES)
def test_unphysical_values_are_refused_with_their_range(tmp_path, fmus, setting):
    name = setting.split("=")[0]
    rng = plausibility.RANGES[name]
    with pytest.raises(CosimError) as e:
        Simulation(_sc(setting), tmp_path / "x.mcap", fmu_paths=fmus)
    text = str(e.value)
    assert text.startswith(f"{name} = ") and rng.text() in text and "--allow-unphysical" in text
    assert not (tmp_path / "x.mcap").exists()


def test_allow_unphysical_runs_it_and_says_so_in_the_log(tmp_path, fmus):
    from cosim.logging.reader import log_summary

    path = tmp_path / "heavy.mcap"
    summary = Simulation(_sc("plant.m=1e9"), path, fmu_paths=fmus, allow_unphysical=True).run()
    assert summary.completed
    assert log_summary(path).metadata["run"]["allow_unphysical"] == "true"


def test_every_parameter_of_the_fmus_and_sensors_has_a_range_holding_its_default(fmus):
    import dataclasses

    from cosim.config.catalogue import SET_ELSEWHERE
    from cosim.fmu import FmuInstance
    from cosim.sensors import AccelerometerParams, VisionParams

    for section, model in (("plant", "TurtlePlant"), ("motor", "DCMotor")):
        for name, default in FmuInstance.default_parameters(fmus[model]).items():
            if name == "n_substeps":   # numerical, not physical: the FMU checks it (1..10000)
                continue
            # the start pose is robot.x0, y0, phi0
            rng = plausibility.RANGES[SET_ELSEWHERE[section].get(name, f"{section}.{name}")]
            assert rng.lo <= default <= rng.hi, (section, name, default)
    for prefix, cls in (("vision", VisionParams), ("accelerometer", AccelerometerParams)):
        for f in dataclasses.fields(cls):
            rng = plausibility.RANGES[f"sensors.{prefix}.{f.name}"]
            assert rng.lo <= f.default <= rng.hi
    for kind, fields in scenario.EVENT_KINDS.items():
        for f in fields - {"wheels"}:
            assert f"events.{kind}.{f}" in plausibility.RANGES


def test_every_builtin_scenario_is_plausible():
    for name in scenario.builtin_names():
        plausibility.check(scenario.load(name))


@pytest.mark.parametrize("event, fragment", [
    ({"t": 0.5, "force": {"Fx": 1e5}}, "events[0].force.Fx = 100000.0 is out of range"),
    ({"t": 0.5, "surface": {"wheels": [1], "mu_scale": 50.0}}, "events[0].surface.mu_scale"),
    ({"t": 0.5, "target": {"x": 1e4}}, "events[0].target.x"),
    ({"t": 0.5, "accel_error": {"x": -3.0}}, "events[0].accel_error.x"),
])
def test_unphysical_events_are_refused(event, fragment):
    sc = scenario.from_dict({"duration": 1.0, "events": [event]})
    with pytest.raises(CosimError, match=fragment.replace(".", r"\.").replace("[", r"\[").replace("]", r"\]")):
        plausibility.check(sc)


@pytest.mark.parametrize("d, fragment", [
    ({"duration": 1.0, "events": [{"t": 2.0, "force": {"Fx": 1.0}}]}, "after the run's last tick"),
    ({"duration": 1.0, "events": [{"t": 1.0, "force": {"Fx": 1.0}}]}, "after the run's last tick"),
    ({"duration": 1.0, "events": [{"t": 1e300, "force": {"Fx": 1.0}}]}, "events[0].t"),
    ({"duration": 1.0, "events": [{"t": 0.5, "surface": {"wheels": [1], "mu_scale": -0.1}}]}, "mu_scale"),
])
def test_bad_events_are_errors(d, fragment):
    with pytest.raises(CosimError, match=fragment.replace(".", r"\.").replace("[", r"\[").replace("]", r"\]")):
        scenario.from_dict(d)


def test_a_shorter_duration_drops_later_events_without_error():
    sc = scenario.apply_overrides(scenario.load("wet-patch"), ["duration=0.2"])
    assert sc.duration_s == 0.2 and any(e.t_ns > 0.2e9 for e in sc.events)
    scenario.apply_overrides(sc, ["seed=3"])   # and it stays valid


def test_deeply_nested_toml_is_one_error(tmp_path):
    cases = {"tables": "[plant]\n" + "a." * 3000 + "b = 1\n",
             "arrays": "[planner]\nx = " + "[" * 3000 + "]" * 3000 + "\n",
             "inline": "x = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n"}
    for name, text in cases.items():
        p = tmp_path / f"{name}.toml"
        p.write_text(text)
        with pytest.raises(CosimError, match="nested"):
            scenario.load(p)
    assert scenario.parse_value("[" * 3000) == "[" * 3000   # a --set value: kept as a string


def test_ranges_print_as_the_readme_shows():
    assert plausibility.RANGES["plant.m"].text() == "1 to 500 kg (robot mass)"
    assert plausibility.RANGES["robot.phi0"].text().startswith("-2 pi to 2 pi rad")
    assert all(r.lo < r.hi and math.isfinite(r.lo) and math.isfinite(r.hi) for r in plausibility.RANGES.values())


@pytest.mark.parametrize("gear_ratio", [100, 1000])
def test_a_gear_ratio_in_range_runs_with_its_rotor_inertia_reflected(tmp_path, fmus, gear_ratio):
    """motor.gear_ratio is documented 1-1000: it runs (issue 21: 100 diverged at 0.35 s, the plant's
    wheel inertia still that of 12:1), with the plant's J_wheel holding gear_ratio^2 * J_rotor."""
    from cosim.api import Simulation, load_scenario, override
    from cosim.logging.reader import log_summary

    out = tmp_path / "g.mcap"
    s = Simulation(override(load_scenario("x-move"), ["duration=0.6", f"motor.gear_ratio={gear_ratio}"]), out,
                   fmu_paths=fmus).run()
    assert s.completed and s.error is None
    from cosim.fmu import FmuInstance

    plant, motor = (FmuInstance.default_parameters(fmus[m]) for m in ("TurtlePlant", "DCMotor"))
    j_wheel = float(log_summary(out).metadata["parameters.plant"]["J_wheel"])
    rotor = motor["J_rotor"]
    assert j_wheel == pytest.approx(plant["J_wheel"] + (gear_ratio**2 - motor["gear_ratio"]**2) * rotor, rel=1e-9)
