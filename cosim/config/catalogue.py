"""Which config owns which keys of a scenario: the one list of the config dataclasses (section, key
prefix, class), and the FMUs' parameters ([plant], [motor]) from their modelDescription.xml. The
plausibility table takes its declared ranges from here and `cosim config` prints it, so a new
parameter is a `setting` field of its block's config (cosim.config.fields) and, if it is a new
config, one line below.
"""

from __future__ import annotations

import importlib
import xml.etree.ElementTree as ET
from typing import NamedTuple

from cosim.code_version import ROOT

#: (section, key prefix, "module:Class"), in the order `cosim config` lists them. Imported on use: the
#: classes live beside their blocks.
CONFIGS = (
    ("robot", "", "cosim.system.build:RobotConfig"),
    ("planner", "", "cosim.system.motion_blocks:PlannerConfig"),
    ("planner", "", "cosim.motion.options:PlannerOptions"),
    ("traction", "", "cosim.system.motion_blocks:TractionMethod"),
    ("traction", "", "cosim.system.motion_blocks:SlipTestConfig"),
    ("traction", "", "cosim.motion.options:TractionOptions"),
    ("traction", "", "cosim.control.wheel_traction:WheelTractionParams"),
    ("control", "", "cosim.system.control_blocks:ControllerConfig"),
    ("control", "", "cosim.system.control_blocks:DriftConfig"),
    ("estimator", "", "cosim.system.estimator_blocks:EstimatorConfig"),
    ("estimator", "fused.", "observers.fused:FusedParams"),
    ("sensors", "vision.", "cosim.sensors.vision:VisionParams"),
    ("sensors", "accelerometer.", "cosim.sensors.accelerometer:AccelerometerParams"),
)

#: The FMU behind each parameter section.
FMU_SECTIONS = {"plant": "TurtlePlant", "motor": "DCMotor"}
#: FMU parameters a scenario sets under another name (the start pose is set once, in [robot]: it sets
#: the plant's initial state and the estimator's).
SET_ELSEWHERE = {"plant": {"x0": "robot.x0", "y0": "robot.y0", "phi0": "robot.phi0"}, "motor": {}}


class Row(NamedTuple):
    key: str          # dotted scenario name, "planner.a_max"
    default: object
    unit: str
    valid: str        # the range the code accepts ("> 0", "in [0, 1]", the choices)
    plausible: str    # the range of a robot like the Turtle (outside: --allow-unphysical)
    doc: str
    owner: str        # the class (or FMU) that reads it


def configs():
    """(section, prefix, class) of every config, imported."""
    out = []
    for section, prefix, path in CONFIGS:
        module, _, name = path.partition(":")
        out.append((section, prefix, getattr(importlib.import_module(module), name)))
    return out


def _fmu_rows(section: str, model: str) -> list[Row]:
    root = ET.parse(ROOT / "fmus" / model / "modelDescription.xml").getroot()
    rows = []
    for v in root.iter("ScalarVariable"):
        typed = next(iter(v), None)
        if (v.get("causality") != "parameter" or typed is None or typed.get("start") is None
                or v.get("name") in SET_ELSEWHERE[section]):
            continue
        lo, hi = typed.get("min"), typed.get("max")
        valid = (f"in [{lo}, {hi}]" if lo and hi else f">= {lo}" if lo else f"<= {hi}" if hi else "")
        rows.append(Row(f"{section}.{v.get('name')}", float(typed.get("start")), typed.get("unit", ""),
                        valid, "", v.get("description", ""), model))
    return rows


def rows(section: str | None = None) -> list[Row]:
    """Every settable key of a scenario (or of one section), with its default, unit, ranges and doc."""
    from cosim.config.fields import describe
    from cosim.config.plausibility import RANGES

    out = []
    for sec, model in FMU_SECTIONS.items():
        if section in (None, sec):
            out += _fmu_rows(sec, model)
    for sec, prefix, cls in configs():
        if section not in (None, sec):
            continue
        for key, default, unit, valid, doc in describe(cls, sec + ("." + prefix[:-1] if prefix else "")):
            out.append(Row(key, default, unit, valid, "", doc, cls.__name__))
    return [r._replace(plausible=RANGES[r.key].text()) if r.key in RANGES else r for r in out]


def sections() -> tuple[str, ...]:
    return tuple(dict.fromkeys([*FMU_SECTIONS, *(s for s, _, _ in CONFIGS)]))
