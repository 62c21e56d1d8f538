"""Physical plausibility: the one table of the ranges a scenario's values may take for a robot like
the Turtle (an MSL soccer robot on a carpet, on Earth), and the check that refuses a run outside them.

A value outside its range is not a program error (the FMUs and the motion stack run with a mass of
1e9 kg) but almost always a typo or a unit mistake (mm for m, g for kg): `cosim run` refuses it with
the range in the message, unless `--allow-unphysical` (`Simulation(..., allow_unphysical=True)`).
The hard validity limits (a mass > 0, a probability < 1) stay where they are checked, in the
FMUs and the master; this table is the narrower, physical one. The README lists it.

Keys are the scenario's dotted names: `plant.NAME` and `motor.NAME` (FMU parameters, cosim/config/scenario.py),
`sensors.vision.*` / `sensors.accelerometer.*`, `robot.*`, `planner.a_max` / `planner.v_max`, and
`events.KIND.FIELD` for every field of every event.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.errors import CosimError

TWO_PI = 2 * math.pi


@dataclass(frozen=True)
class Range:
    lo: float
    hi: float
    unit: str
    what: str

    def text(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return f"{_g(self.lo)} to {_g(self.hi)}{unit} ({self.what})"


def _g(v: float) -> str:
    if abs(v - TWO_PI) < 1e-12:
        return "2 pi"
    if abs(v + TWO_PI) < 1e-12:
        return "-2 pi"
    if abs(v - math.pi) < 1e-12:
        return "pi"
    return f"{v:g}"


def _wheels(fmt: str, rng: Range) -> dict[str, Range]:
    return {fmt.format(i): rng for i in (1, 2, 3)}


#: name -> physical range. Defaults of the FMUs and sensors lie well inside every range.
RANGES: dict[str, Range] = {
    # TurtlePlant (defaults: 30 kg, 0.5 kg m^2, 50 mm wheels at 0.2 m, Burckhardt dry carpet)
    "plant.m": Range(1.0, 500.0, "kg", "robot mass"),
    "plant.J_z": Range(0.01, 100.0, "kg.m2", "yaw inertia"),
    "plant.r_wheel": Range(0.001, 0.5, "m", "wheel radius, 1 to 500 mm"),
    **_wheels("plant.R[{}]", Range(0.02, 2.0, "m", "wheel distance from the centre")),
    "plant.J_wheel": Range(1e-6, 1.0, "kg.m2", "wheel inertia incl. the reflected rotor"),
    "plant.h_cog": Range(0.0, 1.0, "m", "height of the centre of mass"),
    "plant.mu.c1": Range(0.05, 2.0, "", "Burckhardt c1, about the peak friction coefficient"),
    "plant.mu.c2": Range(1.0, 500.0, "", "Burckhardt c2 (dry asphalt 34, ice 306)"),
    "plant.mu.c3": Range(0.0, 1.0, "", "Burckhardt c3"),
    "plant.mu_roller": Range(0.0, 1.0, "", "roller friction coefficient"),
    "plant.v_eps": Range(1e-4, 1.0, "m/s", "slip regularisation speed"),
    "plant.g": Range(1.6, 25.0, "m/s2", "gravity, from the Moon's to Jupiter's"),
    **_wheels("plant.acc.r[{}]", Range(-1.0, 1.0, "m", "accelerometer mount, within the robot")),
    **_wheels("plant.acc.rpy[{}]", Range(-TWO_PI, TWO_PI, "rad", "accelerometer mount angle")),
    # DCMotor (defaults: Maxon RE 40, 12:1 gearhead, 24 V, 15 A)
    "motor.R": Range(0.01, 100.0, "Ohm", "terminal resistance"),
    "motor.L": Range(1e-6, 1.0, "H", "terminal inductance"),
    "motor.k_t": Range(1e-3, 10.0, "N.m/A", "torque constant"),
    "motor.J_rotor": Range(1e-8, 1e-2, "kg.m2", "rotor inertia"),
    "motor.gear_ratio": Range(1.0, 1000.0, "", "gear reduction"),
    "motor.gear_efficiency": Range(0.1, 1.0, "", "gear efficiency"),
    "motor.U_max": Range(1.0, 1000.0, "V", "supply voltage"),
    "motor.I_max": Range(0.1, 1000.0, "A", "current limit"),
    "motor.b_visc": Range(0.0, 0.1, "N.m.s/rad", "viscous friction"),
    "motor.tau_coul": Range(0.0, 1.0, "N.m", "Coulomb friction"),
    "motor.w_coul": Range(1e-3, 1000.0, "rad/s", "Coulomb regularisation speed"),
    # Sensors, robot, planner limits: declared beside their fields (cosim.config.fields `plausible=`),
    # taken in below
    # Scenario events
    "events.target.x": Range(-50.0, 50.0, "m", "target, on or near the field"),
    "events.target.y": Range(-50.0, 50.0, "m", "target, on or near the field"),
    "events.target.phi": Range(-TWO_PI, TWO_PI, "rad", "target heading"),
    "events.target.vx": Range(-20.0, 20.0, "m/s", "final velocity"),
    "events.target.vy": Range(-20.0, 20.0, "m/s", "final velocity"),
    "events.force.Fx": Range(-2000.0, 2000.0, "N", "external force, a pushing opponent ~160 N"),
    "events.force.Fy": Range(-2000.0, 2000.0, "N", "external force"),
    "events.force.M": Range(-500.0, 500.0, "N.m", "external moment"),
    "events.surface.mu_scale": Range(0.0, 2.0, "", "grip factor of the surface, 1 = carpet"),
    "events.accel_error.x": Range(0.0, 10.0, "", "the report's error + 1 factor"),
    "events.accel_error.y": Range(0.0, 10.0, "", "the report's error + 1 factor"),
}



def _declared() -> dict[str, Range]:
    """The plausible ranges the config dataclasses declare for their fields (cosim.config.catalogue)."""
    from cosim.config.catalogue import configs
    from cosim.config.fields import plausible_ranges

    out = {}
    for section, prefix, cls in configs():
        for name, (lo, hi, unit, what) in plausible_ranges(cls, section, prefix).items():
            out[name] = Range(lo, hi, unit.replace("^", ""), what)
    return out


RANGES.update(_declared())

HINT = "pass --allow-unphysical to run it anyway"


def violations(values: dict[str, object]) -> list[str]:
    """Messages for the values (dotted name -> number) outside their range; names without a range
    and values that are not numbers (the master's own checks name those) are skipped."""
    out = []
    for name, value in values.items():
        rng = RANGES.get(name)
        if rng is None or isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        if not rng.lo <= value <= rng.hi:
            out.append(f"{name} = {value!r} is out of range for a physical robot: {rng.text()}")
    return out


def scenario_values(scenario) -> dict[str, object]:
    """The scenario's own values by dotted name (what the user set; defaults are plausible)."""
    values: dict[str, object] = {}
    for section in ("plant", "motor", "sensors", "robot"):
        for k, v in scenario.section(section).items():
            values[f"{section}.{k}"] = v
    for k in ("a_max", "v_max"):
        if k in scenario.section("planner"):
            values[f"planner.{k}"] = scenario.section("planner")[k]
    for i, ev in enumerate(scenario.events):
        for k, v in ev.data.items():
            if k != "wheels":
                values[f"events[{i}].{ev.kind}.{k}"] = v
    return values


def check(scenario) -> None:
    """Raise CosimError naming the first value outside its physical range (and how many more)."""
    values = scenario_values(scenario)
    # events are numbered in the message but share one range per kind and field
    keyed = {}
    for name, v in values.items():
        key = name
        if name.startswith("events["):
            key = "events." + name.split("].", 1)[1]
        keyed[name] = (key, v)
    problems = []
    for name, (key, v) in keyed.items():
        for text in violations({key: v}):
            problems.append(text.replace(key, name, 1))
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise CosimError(f"{problems[0]}{more}; {HINT}")
