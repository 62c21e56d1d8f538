"""The observer's inputs and outputs: its parameters, a vision sample, the per-tick estimate, and the
batching of vision frames into the ticks they arrived in."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from cosim.errors import CosimError, require_finite, require_vec3
from observers.noise_models import ObserverTuning, SensorModel


AXES = ("x", "y", "phi")
_O, _V, _A, _B = range(4)


class VisionSample(NamedTuple):
    """One camera pose (global frame) and the integer time (ns) the frame was taken.

    Any object with attributes x, y, phi, t_taken_ns (e.g. cosim.sensors.VisionSample) is accepted.
    """

    x: float
    y: float
    phi: float
    t_taken_ns: int


def frames_per_tick(t_ns, vision, arrival_ns):
    """For each tick t_ns[k] the vision frames that arrived in it (arrival <= t_ns[k], in order of
    arrival, ties in the given order), or None: what the master hands the observer each tick."""
    arrival = np.asarray(arrival_ns, dtype=np.int64)
    order = np.argsort(arrival, kind="stable")
    vi = 0
    for t in t_ns:
        batch = []
        while vi < len(order) and arrival[order[vi]] <= t:
            batch.append(vision[order[vi]])
            vi += 1
        yield batch or None


@dataclass(frozen=True)
class ObserverParams:
    """Everything the observer needs; defaults are the sensor models of design.md 5."""

    model: SensorModel = field(default_factory=SensorModel)
    tuning: ObserverTuning = field(default_factory=ObserverTuning)
    initial_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)          # m, m, rad
    initial_pose_std: tuple[float, float, float] = (0.05, 0.05, math.radians(5.0))
    initial_vel_std: tuple[float, float, float] = (0.05, 0.05, 0.1)     # robot starts at rest
    initial_acc_std: tuple[float, float, float] = (0.5, 0.5, 2.0)
    buffer_time: float = 0.3          # s of history kept for late vision (latency is ~0.07 s)
    backend: str = "lean"             # "lean" or "filterpy"

    def __post_init__(self):
        if not isinstance(self.model, SensorModel):
            raise CosimError(f"model: expected a SensorModel, got {self.model!r}")
        if not isinstance(self.tuning, ObserverTuning):
            raise CosimError(f"tuning: expected an ObserverTuning, got {self.tuning!r}")
        for name in ("initial_pose", "initial_pose_std", "initial_vel_std", "initial_acc_std"):
            vals = require_vec3(name, getattr(self, name), "" if name == "initial_pose" else "stds > 0")
            object.__setattr__(self, name, vals)
        bt = require_finite("buffer_time", self.buffer_time)
        if bt < self.model.dt:
            raise CosimError(f"buffer_time: expected >= dt ({self.model.dt} s), got {bt!r}")
        if self.backend not in ("lean", "filterpy"):
            raise CosimError(f"backend: expected 'lean' or 'filterpy', got {self.backend!r}")

    @property
    def dt_ns(self) -> int:
        return round(self.model.dt * 1e9)


@dataclass(slots=True)
class Estimate:
    """The observer's output at one tick (global frame unless named local)."""

    t_ns: int
    x: float
    y: float
    phi: float
    vx: float
    vy: float
    phidot: float
    ax: float
    ay: float
    phiddot: float
    var: np.ndarray        # (9,) variances of x, y, phi, vx, vy, phidot, ax, ay, phiddot
    a_local: np.ndarray    # (2,) ax, ay in the local frame = Rot(phi)^T (ax, ay)
    var_a_local: np.ndarray  # (2,) their variances
    offset: np.ndarray     # (3,) odometry minus estimated pose (x, y, phi): accumulated slip + drift
