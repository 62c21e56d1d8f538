"""The catalogue of settable keys (`cosim config`, cosim/config/catalogue.py) is the reader's truth: a
run accepts every key it lists at its listed default, refuses a value just outside a listed range
naming the key, and every physical range of the plausibility table belongs to a listed key."""

from __future__ import annotations

import json
import math

import pytest

from cosim.cli import main
from cosim.cli.scenario_args import simulation
from cosim.config import catalogue, scenario
from cosim.config.fields import keys, read, spec_of
from cosim.config.plausibility import RANGES
from cosim.errors import CosimError

ROWS = catalogue.rows()
WHEEL_ONLY = set(keys(__import__("cosim.control.wheel_traction", fromlist=["x"]).WheelTractionParams, "traction."))
REPORT_ONLY = set(keys(__import__("cosim.motion.options", fromlist=["x"]).TractionOptions, "traction."))


def _scenario_with(rows, **fixed):
    d = scenario.load("x-move").to_dict()
    for r in rows:
        section, _, rest = r.key.partition(".")
        d.setdefault(section, {})[rest] = list(r.default) if isinstance(r.default, tuple) else r.default
    for key, value in fixed.items():
        section, _, rest = key.partition(".")
        d.setdefault(section, {})[rest] = value
    return scenario.from_dict(d)


@pytest.mark.parametrize("method, skip", [("report", WHEEL_ONLY), ("wheel", REPORT_ONLY)])
def test_a_run_accepts_every_listed_key_at_its_listed_default(method, skip):
    rows = [r for r in ROWS if r.key not in skip and r.key != "traction.method"]
    sim = simulation(_scenario_with(rows, **{"traction.method": method}))
    # the defaults listed are the values in force: the FMU parameters and the planner's limits
    assert sim.context.pp["m"] == next(r.default for r in ROWS if r.key == "plant.m")
    assert sim.context.motion.planner.a_max == next(r.default for r in ROWS if r.key == "planner.a_max")


def _outside(s):
    for bound, step in ((s.ge, -1), (s.gt, 0), (s.le, 1), (s.lt, 0)):
        if bound is not None:
            return bound + step * max(abs(bound), 1.0) * 1e-3 if step else bound
    return None


@pytest.mark.parametrize("section, prefix, cls", catalogue.configs(), ids=lambda x: getattr(x, "__name__", x))
def test_a_value_outside_a_listed_range_is_refused_naming_its_key(section, prefix, cls):
    import dataclasses

    checked = 0
    for f in dataclasses.fields(cls):
        s = spec_of(f)
        bad = _outside(s)
        if bad is None or s.settable is not True or isinstance(f.default, bool) or isinstance(f.default, tuple):
            continue
        key = prefix + (s.key or f.name)
        value = math.floor(bad) - (1 if s.ge is not None else 0) if isinstance(f.default, int) else bad
        with pytest.raises(CosimError, match=rf"^{section}\.{key.replace('.', '[.]')}: "):
            read(cls, {key: value}, section, prefix=prefix)
        checked += 1
    assert checked or not any(spec_of(f).ge is not None or spec_of(f).gt is not None for f in dataclasses.fields(cls))


def test_every_physical_range_belongs_to_a_listed_key():
    listed = {r.key for r in ROWS}
    missing = [k for k in RANGES if not k.startswith("events.") and k not in listed]
    assert not missing, missing


def test_an_unlisted_key_is_refused(capsys):
    for key in ("control.bogus=1", "estimator.fused.bogus=1", "sensors.vision.bogus=1", "robot.bogus=1"):
        assert main(["run", "x-move", "--duration", "0.01", "--set", key]) == 2
        assert key.split("=")[0].rsplit(".", 1)[-1] in capsys.readouterr().err


def test_cosim_config_prints_the_catalogue(capsys):
    assert main(["config", "planner", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    a_max = next(r for r in rows if r["key"] == "planner.a_max")
    assert a_max["unit"] == "m/s^2" and a_max["valid"] == "in (0, 100] m/s^2" and "50" in a_max["plausible"]
    assert main(["config", "nowhere"]) == 2
    assert "unknown section 'nowhere'" in capsys.readouterr().err
