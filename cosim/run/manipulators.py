"""Scenario events act on a run only through this layer (as libcosim's manipulators do): the loop
reads `RunInputs` every tick and never special-cases an event kind."""

from __future__ import annotations

from dataclasses import dataclass, field

from cosim.config.scenario import Event


@dataclass
class RunInputs:
    """The inputs a scenario can change: the planner's goal (x, y, phi, vx, vy, global frame), the
    surface factor under each wheel, the external force (Fx, Fy global, M), and the report's
    "error + 1" multiplier on the measured acceleration seen by the traction controller (x, y)."""
    target: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    mu_scale: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.0])
    force: tuple[float, float, float] = (0.0, 0.0, 0.0)
    accel_error: tuple[float, float] = (1.0, 1.0)


def _target(inputs: RunInputs, d: dict) -> str:
    x, y, phi, vx, vy = inputs.target
    inputs.target = (d.get("x", x), d.get("y", y), d.get("phi", phi), d.get("vx", 0.0), d.get("vy", 0.0))
    t = inputs.target
    return f"target x={t[0]:g} m, y={t[1]:g} m, phi={t[2]:g} rad, v=({t[3]:g}, {t[4]:g}) m/s"


def _surface(inputs: RunInputs, d: dict) -> str:
    for wheel in d["wheels"]:
        inputs.mu_scale[wheel - 1] = d["mu_scale"]
    return f"surface: mu_scale {d['mu_scale']:g} under wheel(s) {', '.join(map(str, d['wheels']))}"


def _force(inputs: RunInputs, d: dict) -> str:
    inputs.force = (d.get("Fx", 0.0), d.get("Fy", 0.0), d.get("M", 0.0))
    return "external force Fx={:g} N, Fy={:g} N, M={:g} N m".format(*inputs.force)


def _accel_error(inputs: RunInputs, d: dict) -> str:
    inputs.accel_error = (d.get("x", 1.0), d.get("y", 1.0))
    return "imposed error on measured acceleration: x{:g}, y{:g}".format(*inputs.accel_error)


ACTIONS = {"target": _target, "surface": _surface, "force": _force, "accel_error": _accel_error}


class Manipulators:
    """Applies the scenario's events, in time order, when their time comes."""

    def __init__(self, events: list[Event]):
        self._events = sorted(events, key=lambda e: e.t_ns)
        self._next = 0

    def apply_due(self, t_ns: int, inputs: RunInputs) -> list[str]:
        """Apply every event with t <= t_ns not yet applied; returns their descriptions."""
        done = []
        ev = self._events
        while self._next < len(ev) and ev[self._next].t_ns <= t_ns:
            e = ev[self._next]
            done.append(ACTIONS[e.kind](inputs, e.data))
            self._next += 1
        return done
