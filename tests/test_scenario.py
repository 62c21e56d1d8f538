"""Scenario files: the built-ins load, bad input gets an error naming the field, --set overrides."""

import pytest

from cosim.config import scenario
from cosim.errors import CosimError


def test_all_builtins_load_and_are_ordered():
    names = scenario.builtin_names()
    for required in ("x-move", "xy-move", "deviation", "traction-error", "traction-vmax", "keeper",
                     "sprint", "wet-patch"):
        assert required in names
    for n in names:
        sc = scenario.load(n)
        assert sc.name == n and sc.duration_s > 0 and sc.description
        ts = [e.t_ns for e in sc.events]
        assert ts == sorted(ts)
        assert any(e.kind == "target" for e in sc.events)


@pytest.mark.parametrize(
    "d, message",
    [
        ({"duration": -1}, "duration: must be in"),
        ({"duration": "long"}, "duration: expected a number, got 'long'"),
        ({"duration": float("inf")}, "duration: expected a finite number"),
        ({"seed": 1.5}, "seed: expected a non-negative integer"),
        ({"bogus": 1}, "unknown top-level field"),
        ({"events": [{"target": {"x": 1}}]}, r"events\[0\].t: missing"),
        ({"events": [{"t": 0, "teleport": {}}]}, r"events\[0\]: expected exactly one of"),
        ({"events": [{"t": 0, "target": {"z": 1}}]}, r"events\[0\].target: unknown field"),
        ({"events": [{"t": 0, "surface": {"wheels": [4], "mu_scale": 0.3}}]}, "wheel numbers 1..3"),
        ({"events": [{"t": 0, "surface": {"wheels": [1], "mu_scale": -1}}]}, "mu_scale: must be >= 0"),
        ({"events": [{"t": 0, "force": {"Fx": float("nan")}}]}, r"events\[0\].force.Fx: expected a finite"),
        ({"planner": 3}, "planner: expected a table"),
    ],
)
def test_bad_scenarios_name_the_field(d, message):
    with pytest.raises(CosimError, match=message):
        scenario.from_dict({"name": "t", **d})


def test_overrides_and_flattened_plant_names(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('duration = 1.0\n[plant]\nmu.c1 = 0.5\n[[events]]\nt = 0\ntarget = { x = 1.0 }\n')
    sc = scenario.load(p)
    assert sc.section("plant") == {"mu.c1": 0.5}
    sc2 = scenario.apply_overrides(sc, ["planner.a_max=6", "traction.enabled=false", "plant.mu.c2=20",
                                        "duration=2.5", 'planner.mode="fixed"'])
    assert sc2.section("planner") == {"a_max": 6, "mode": "fixed"}
    assert sc2.section("traction") == {"enabled": False}
    assert sc2.section("plant") == {"mu.c1": 0.5, "mu.c2": 20}
    assert sc2.duration_s == 2.5
    with pytest.raises(CosimError, match="expected key=value"):
        scenario.apply_overrides(sc, ["planner.a_max"])
    with pytest.raises(CosimError, match="unknown key"):
        scenario.apply_overrides(sc, ["warp.speed=9"])


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(CosimError, match="no such built-in scenario"):
        scenario.load("no-such-scenario")
    bad = tmp_path / "bad.toml"
    bad.write_text("duration = = 3")
    with pytest.raises(CosimError, match="invalid TOML"):
        scenario.load(bad)
    with pytest.raises(CosimError, match="file not found"):
        scenario.load(tmp_path / "nope.toml")


def test_duration_is_whole_ticks_and_builtins_are_recorded_by_name():
    with pytest.raises(CosimError, match="duration: must be in"):
        scenario.from_dict({"name": "t", "duration": 0.0004})
    with pytest.raises(CosimError, match="whole number of 1 ms steps"):
        scenario.from_dict({"name": "t", "duration": 1.0005})
    assert scenario.load("x-move").source == "builtin:x-move"   # no checkout path in the logs


def test_an_event_in_the_last_tick_acts_or_is_refused(tmp_path, fmus):
    """Ticks are at 0, 1, ..., 9 ms in a 10 ms run: an event at 9 ms or at 8.5 ms acts on the last
    tick (the log's /events says so, at 9 ms); one at 9.5 ms would never act and is refused naming it."""
    from cosim.api import Simulation
    from cosim.logging.reader import read_messages

    def events(*ts):
        return {"duration": 0.01, "events": [{"t": t, "target": {"x": 1.0 + i}} for i, t in enumerate(ts)]}

    with pytest.raises(CosimError, match=r"events\[1\]\.t: 0\.0095 s is after the run's last tick at 0\.009 s"):
        scenario.from_dict(events(0.0, 0.0095))
    with pytest.raises(CosimError, match=r"events\[0\]\.t: 0\.01 s is after"):
        scenario.from_dict(events(0.01))
    out = tmp_path / "last.mcap"
    assert Simulation(scenario.from_dict(events(0.0085, 0.009)), out, fmu_paths=fmus).run().completed
    acted = [(t, m["message"]) for _, t, m in read_messages(out, ["/events"]) if m["message"].startswith("target")]
    assert acted == [(9_000_000, "target x=1 m, y=0 m, phi=0 rad, v=(0, 0) m/s"),
                     (9_000_000, "target x=2 m, y=0 m, phi=0 rad, v=(0, 0) m/s")]
