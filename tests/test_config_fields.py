"""One reader of configuration (issue 19): each config dataclass declares its fields (default, unit,
valid range, plausible range, doc); `read` checks them with one-line errors naming the field; the
plausibility table takes its ranges from the same declarations, so a range is written once."""

import dataclasses

import pytest

from cosim.cli import main
from cosim.config import catalogue, plausibility
from cosim.config.fields import describe, keys, read, reject_unknown, setting, spec_of, validate
from cosim.errors import CosimError
from cosim.motion.options import PlannerOptions, TractionOptions
from cosim.sensors import AccelerometerParams, VisionParams
from cosim.system.build import RobotConfig
from cosim.system.control_blocks import ControllerConfig, DriftConfig
from cosim.system.motion_blocks import PlannerConfig, SlipTestConfig
from observers.fused import FusedParams

# every config of the catalogue (cosim config)
CONFIGS = tuple(cls for _, _, cls in catalogue.configs())
assert {RobotConfig, ControllerConfig, DriftConfig, PlannerConfig, SlipTestConfig, VisionParams,
        AccelerometerParams, FusedParams, PlannerOptions, TractionOptions} <= set(CONFIGS)


@dataclasses.dataclass(frozen=True)
class _Demo:
    gain: float = setting(1.0, "1/s", gt=0, le=10, doc="a gain")
    ticks: int = setting(5, "ticks", ge=0)
    on: bool = setting(False)
    kind: str = setting("a", choices=("a", "b"))
    r: tuple = setting((1.0, 1.0, 1.0), "m", gt=0)

    def __post_init__(self):
        validate(self, "demo")


@pytest.mark.parametrize("key, value, message", [
    ("gain", 0.0, "demo.gain: must be in (0, 10] 1/s, got 0.0"),
    ("gain", "2", "demo.gain: expected a number, got '2'"),
    ("gain", float("nan"), "demo.gain: expected a finite number"),
    ("gain", True, "demo.gain: expected a number, got True"),
    ("ticks", 1.5, "demo.ticks: expected an integer, got 1.5"),
    ("ticks", -1, "demo.ticks: must be >= 0 ticks, got -1"),
    ("on", 1, "demo.on: expected true or false, got 1"),
    ("kind", "c", "demo.kind: expected 'a' or 'b', got 'c'"),
    ("r", (1.0, 0.0, 1.0), "demo.r: expected three numbers > 0 m"),
    ("r", (1.0, 2.0), "demo.r: expected three numbers"),
])
def test_one_reader_names_the_field_in_one_line(key, value, message):
    with pytest.raises(CosimError) as err:
        read(_Demo, {key: value}, "demo")
    assert str(err.value).startswith(message) and "\n" not in str(err.value)
    with pytest.raises(CosimError, match=message.split(":")[0]):
        _Demo(**{key: value})                 # built in code: the same check


def test_read_takes_only_its_own_keys_and_the_rest_is_named():
    section = {"gain": 2, "ticks": 3, "typo": 1}
    cfg = read(_Demo, section, "demo")
    assert (cfg.gain, cfg.ticks, cfg.on) == (2.0, 3, False) and section == {"typo": 1}
    with pytest.raises(CosimError, match=r"^demo.typo: unknown field$"):
        reject_unknown(section, "demo")


def test_every_config_field_declares_itself_and_its_default_passes_its_own_check():
    for cls in CONFIGS:
        cls()                                 # the defaults are valid
        fields = [f for f in dataclasses.fields(cls) if f.init]
        for f in fields:
            assert "spec" in f.metadata or f.metadata.get("listed") is False, (cls.__name__, f.name)
        rows = describe(cls, "x")   # the settable ones: what `cosim config` lists
        settable = [spec_of(f).key or f.name for f in fields
                    if spec_of(f).settable is True and f.metadata.get("listed", True)]
        assert [r[0] for r in rows] == [f"x.{k}" for k in settable] and set(settable) <= set(keys(cls))


def test_plausible_ranges_come_from_the_field_declarations():
    """planner.a_max has one declaration with both ranges: valid (0, 100] and plausible 0.01..50
    (before issue 19 they were written in two modules)."""
    a_max = spec_of(next(f for f in dataclasses.fields(PlannerConfig) if f.name == "a_max"))
    rng = plausibility.RANGES["planner.a_max"]
    assert (rng.lo, rng.hi) == a_max.plausible[:2] == (0.01, 50.0) and (a_max.gt, a_max.le) == (0, 100)
    for cls, where, prefix in ((VisionParams, "sensors", "vision."), (RobotConfig, "robot", "")):
        for f in dataclasses.fields(cls):
            s = spec_of(f)
            if s.plausible:
                assert (plausibility.RANGES[f"{where}.{prefix}{f.name}"].lo,
                        plausibility.RANGES[f"{where}.{prefix}{f.name}"].hi) == s.plausible[:2]


def test_a_value_past_the_plausible_range_needs_allow_unphysical_one_past_the_valid_never(capsys, fmus, tmp_path):
    out = tmp_path / "run.mcap"
    base = ["run", "x-move", "--duration", "0.02", "--out", str(out), "--quiet"]
    assert main(base + ["--set", "planner.a_max=60"]) == 2
    assert "planner.a_max = 60 is out of range for a physical robot" in capsys.readouterr().err
    assert main(base + ["--set", "planner.a_max=60", "--allow-unphysical"]) == 0 and out.exists()
    capsys.readouterr()
    assert main(base + ["--set", "planner.a_max=150", "--allow-unphysical"]) == 2
    assert "planner.a_max: must be in (0, 100] m/s^2, got 150" in capsys.readouterr().err
    assert main(base + ["--set", "sensors.vision.rate=30"]) == 2
    err = capsys.readouterr().err
    assert "sensors.vision.rate: unknown field;" in err and "vision.rate_hz" in err
