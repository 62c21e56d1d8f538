"""The report's simulation set-up (appendix B and E): the robot follows the commanded acceleration
exactly, in 1 ms steps, so the planner, parking brake and traction controller can be studied alone.

`simulate` runs planner -> parking brake -> ideal plant per tick and returns every signal as numpy
arrays; the measured acceleration fed to slip detection is the commanded one plus an imposed error
(the report's signal builder), so the error stays whatever the controller does (section 7.4).
`REPORT_SCENARIOS` lists the report's simulations (4.4.1-4.4.3, the ch. 5 chatter, 7.4.1-7.4.4).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from cosim.errors import CosimError
from cosim.motion.options import MotionOptions
from cosim.motion.parking_brake import parking_brake
from cosim.motion.planner import TrajectoryPlanner
from cosim.motion.traction import detect_slip


class IdealPlant:
    """A point mass that follows (ax, ay) exactly: constant acceleration over each step (exact)."""

    __slots__ = ("x", "y", "vx", "vy")

    def __init__(self, x: float = 0.0, y: float = 0.0, vx: float = 0.0, vy: float = 0.0):
        self.x, self.y, self.vx, self.vy = x, y, vx, vy

    def step(self, ax: float, ay: float, dt: float) -> None:
        """Advance dt seconds at constant acceleration (m/s^2)."""
        self.x += self.vx * dt + 0.5 * ax * dt * dt
        self.y += self.vy * dt + 0.5 * ay * dt * dt
        self.vx += ax * dt
        self.vy += ay * dt


@dataclass
class Scenario:
    """One ideal-plant run. Times in s, positions in m (global frame).

    displacements: (t, dx, dy) moves of the robot at time t (a deviation the robot notices, 4.4.3).
    accel_error: t -> (ex, ey) m/s^2 added to the measured acceleration (7.4.x).
    velocity_noise: standard deviation (m/s) of Gaussian noise on the velocity the planner sees (ch. 5).
    """

    name: str
    target: tuple[float, float] = (2.0, 0.0)
    final_velocity: tuple[float, float] = (0.0, 0.0)
    v_max: float = 1.0
    a_max: float = 1.0
    duration: float = 5.0
    robot_id: int = 2
    displacements: tuple = ()
    accel_error: Callable[[float], tuple[float, float]] | None = None
    velocity_noise: float = 0.0
    seed: int = 0
    description: str = ""


@dataclass
class SimResult:
    """Per-tick signals of a run (numpy arrays of length n, index k is time k * dt)."""

    scenario: Scenario
    options: MotionOptions
    signals: dict[str, np.ndarray] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]


_FIELDS = (
    "ax", "ay", "eta", "eta_x", "eta_y", "alpha", "case_x", "case_y", "overshoot_x", "overshoot_y",
    "branch", "bisect_iters", "slip_x", "slip_y", "safety_factor", "d_safety_factor", "a_max",
    "roundmax_x", "roundmax_y",
)


def simulate(scenario: Scenario, options: MotionOptions | None = None) -> SimResult:
    """Run `scenario` closed-loop on the ideal plant. Signals: t, x, y, vx, vy (state at the start of
    the tick), the planner's outputs (ax, ay, case_x, ...), ax_pb, ay_pb (after the parking brake,
    what the plant gets), err_x, err_y (imposed acceleration error)."""
    opts = options if options is not None else MotionOptions.from_mode("report")
    if not scenario.duration > 0:
        raise CosimError(f"scenario.duration: expected > 0 s, got {scenario.duration!r}")
    dt = opts.planner.sample_time
    n = int(round(scenario.duration / dt))
    planner = TrajectoryPlanner(opts.planner, opts.traction)
    plant = IdealPlant()
    rng = np.random.default_rng(scenario.seed)
    noise = (rng.normal(0.0, scenario.velocity_noise, (n, 2)).tolist() if scenario.velocity_noise > 0
             else None)
    moves = {int(round(t / dt)): (dx, dy) for t, dx, dy in scenario.displacements}
    eps = opts.traction.eps_slip
    pb_gain = opts.planner.parking_gain
    tx, ty = scenario.target
    vfx, vfy = scenario.final_velocity
    rows = {k: [] for k in ("t", "x", "y", "vx", "vy", "ax_pb", "ay_pb", "err_x", "err_y") + _FIELDS}
    slip = (False, False)
    for k in range(n):
        t = k * dt
        if k in moves:
            plant.x += moves[k][0]
            plant.y += moves[k][1]
        vx, vy = plant.vx, plant.vy
        if noise is not None:
            vx += noise[k][0]
            vy += noise[k][1]
        out = planner.step(tx, ty, vfx, vfy, plant.x, plant.y, vx, vy, scenario.v_max, scenario.a_max,
                           scenario.robot_id, slip)
        ax, ay = parking_brake(out.ax, out.ay, out.overshoot_x, out.overshoot_y, pb_gain)
        ex, ey = scenario.accel_error(t) if scenario.accel_error is not None else (0.0, 0.0)
        # the plant follows exactly, so the accelerometer reads the command plus the imposed error
        slip = (detect_slip(ax + ex, ax, eps), detect_slip(ay + ey, ay, eps))
        for name, v in (("t", t), ("x", plant.x), ("y", plant.y), ("vx", plant.vx), ("vy", plant.vy),
                        ("ax_pb", ax), ("ay_pb", ay), ("err_x", ex), ("err_y", ey)):
            rows[name].append(v)
        for name in _FIELDS:
            rows[name].append(getattr(out, name))
        plant.step(ax, ay, dt)
    return SimResult(scenario, opts, {k: np.asarray(v) for k, v in rows.items()})


def _window(t0: float, t1: float, ex: float, ey: float = 0.0):
    """An imposed acceleration error (ex, ey) during [t0, t1)."""
    return lambda t: (ex, ey) if t0 <= t < t1 else (0.0, 0.0)


#: The report's simulations with the ideal plant (times chosen where the report's figures put them).
REPORT_SCENARIOS = {
    "4.4.1": Scenario("4.4.1", description="2 m in x, a_max 1, v_max 1: cases 21 -> 3 -> 4"),
    "4.4.2": Scenario("4.4.2", target=(2.0, 1.0), description="2 m in x and 1 m in y, synchronised"),
    "4.4.3": Scenario("4.4.3", displacements=((1.5, 0.0, -0.2),), duration=6.0,
                      description="2 m in x; at 1.5 s the robot finds itself 0.2 m off in y"),
    "5": Scenario("5", target=(4.0, 0.0), v_max=1.0, velocity_noise=0.002, duration=6.0, seed=5,
                  description="4 m in x with 2 mm/s velocity noise: the 3/5/21 chatter of ch. 5"),
    "7.4.1": Scenario("7.4.1", description="traction controller, no error"),
    "7.4.2": Scenario("7.4.2", accel_error=_window(0.3, 0.8, 0.5),
                      description="0.5 m/s^2 error on the measured x acceleration during [0.3, 0.8) s"),
    "7.4.3": Scenario("7.4.3", target=(2.0, 1.0), accel_error=_window(0.3, 0.8, 0.5, 0.5),
                      description="2 m x, 1 m y, error on both measured accelerations [0.3, 0.8) s"),
    "7.4.4": Scenario("7.4.4", target=(1.0, 0.0), v_max=0.5, duration=4.0,
                      accel_error=_window(1.45, 2.3, 0.5),
                      description="v_max 0.5: error from 1.45 s, while cruising in case 3, to 2.3 s"),
}


def run_report_scenario(name: str, options: MotionOptions | None = None) -> SimResult:
    """Run one of REPORT_SCENARIOS by name ("4.4.1", ..., "7.4.4")."""
    if name not in REPORT_SCENARIOS:
        raise CosimError(f"scenario: expected one of {', '.join(REPORT_SCENARIOS)}, got {name!r}")
    return simulate(REPORT_SCENARIOS[name], options)
