"""The robot's physical defaults, from one source: the start values in the FMUs' own modelDescription.xml
(fmus/TurtlePlant/, fmus/DCMotor/: the files the FMUs are built from). Every other default of a
physical parameter (the allocation's, the bound's, the observers', the sensor models') is read from
here, so a script built on `AllocationParams()` drives the robot the FMU simulates.

A run reads the loaded FMU's own start values instead (`FmuInstance.default_parameters`): that may be a
user's FMU. Also here: the Burckhardt friction curve's peak, the one formula for it.

    from cosim.config.physical import PLANT, MOTOR
    PLANT["m"], PLANT["R[1]"], PLANT["mu.c1"], MOTOR["I_max"]
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from types import MappingProxyType

from cosim.code_version import ROOT


def _start_values(model: str) -> MappingProxyType:
    root = ET.parse(ROOT / "fmus" / model / "modelDescription.xml").getroot()
    values = {}
    for v in root.iter("ScalarVariable"):
        typed = next(iter(v), None)
        if typed is not None and typed.tag in ("Real", "Integer") and typed.get("start") is not None:
            values[v.get("name")] = float(typed.get("start"))
    return MappingProxyType(values)


#: Start values of the TurtlePlant's and the DCMotor's Real and Integer variables, by FMU name.
PLANT = _start_values("TurtlePlant")
MOTOR = _start_values("DCMotor")


def plant_vec3(name: str) -> tuple[float, float, float]:
    """A plant vector parameter as a tuple: plant_vec3("R") = (R[1], R[2], R[3])."""
    return tuple(PLANT[f"{name}[{i}]"] for i in (1, 2, 3))


def burckhardt_peak(c1: float, c2: float, c3: float) -> tuple[float, float]:
    """(slip, mu) at the peak of mu(l) = c1 (1 - exp(-c2 l)) - c3 l on l in [0, 1]: dmu/dl = 0 at
    l* = ln(c1 c2 / c3) / c2, clamped to [0, 1] (1 where the curve has no interior peak)."""
    lam = math.log(c1 * c2 / c3) / c2 if c3 > 0 and c1 * c2 > c3 else 1.0
    lam = min(max(lam, 0.0), 1.0)
    return lam, c1 * (1.0 - math.exp(-c2 * lam)) - c3 * lam
