"""State estimate interface of the master, and the simple estimator: encoder odometry corrected by
vision. The Kalman observer (observers/) plugs in behind the same `step()`.

Odometry: each tick the encoder count increments give rim displacements ds_i = r dtheta_i, T_out
turns them into a local displacement (dx, dy, dphi), which is rotated by the mid-step heading into the
global frame and added to the pose. Velocity is an N-tick finite difference of that pose (the
controller design assumes exactly this, see cosim/control/design.py), acceleration a second one
(noisy by nature: that is the report's "differentiate the encoders twice").

Vision: a frame taken at t_taken arrives ~70 ms later. The odometry pose at t_taken is looked up in a
ring buffer of recent poses, and the innovation (vision - odometry then) moves the current pose by a
fraction `vision_gain`: odometry drift is slow, so shifting the whole recent history by the same offset
is right, and the latency costs nothing but the 70 ms of drift it cannot see yet.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from cosim.motion.kinematics import wrap_angle
from observers.noise_models import SensorModel
from observers.odometry import local_increment, rotate_increment


@dataclass
class StateEstimate:
    """Global-frame pose, velocity and acceleration; var is the covariance diagonal where known."""
    x: float = 0.0
    y: float = 0.0
    phi: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    phidot: float = 0.0
    ax: float = 0.0
    ay: float = 0.0
    phiddot: float = 0.0
    var: list[float] = field(default_factory=lambda: [float("nan")] * 9)
    #: odometry pose minus the estimated pose (x, y, phi): accumulated slip and drift that vision
    #: has revealed. The controller works on the smooth odometry pose, drift control on this offset.
    offset: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


class OdometryEstimator:
    name = "odometry"

    def __init__(self, r_wheel: float, R, counts_per_wheel_rev: float, x0=0.0, y0=0.0, phi0=0.0,
                 velocity_window: int = 4, vision_gain: float = 0.2, ts: float = 1e-3):
        self.ts = ts
        self.n = int(velocity_window)
        self.gain = vision_gain
        self._model = SensorModel(r_wheel=r_wheel, R=tuple(R), counts_per_rev=counts_per_wheel_rev)
        self._last_counts: list[int] | None = None
        self._pose = [float(x0), float(y0), float(phi0)]
        self._hist: deque[tuple[int, float, float, float]] = deque(maxlen=400)   # (t_ns, x, y, phi)
        self._vel_hist: deque[tuple[float, float, float]] = deque(maxlen=self.n + 1)
        self.est = StateEstimate(x0, y0, phi0)

    def step(self, t_ns: int, counts, vision_samples=()) -> StateEstimate:
        if self._last_counts is None:
            self._last_counts = list(counts)
        d_counts = [c - l for c, l in zip(counts, self._last_counts)]
        self._last_counts = list(counts)
        x, y, phi = self._pose
        dx, dy, dphi = rotate_increment(*local_increment(self._model, d_counts), phi)
        x, y, phi = x + dx, y + dy, phi + dphi
        self._hist.append((t_ns, x, y, phi))
        for v in vision_samples:
            ref = self._pose_at(v.t_taken_ns)
            if ref is not None:
                g = self.gain
                cx, cy, cphi = g * (v.x - ref[0]), g * (v.y - ref[1]), g * wrap_angle(v.phi - ref[2])
                # Shift the buffered history too, so the next frame sees the corrected past.
                self._hist = deque(((t, hx + cx, hy + cy, hp + cphi) for t, hx, hy, hp in self._hist),
                                   maxlen=self._hist.maxlen)
                x, y, phi = x + cx, y + cy, phi + cphi
                off = self.est.offset
                off[0], off[1], off[2] = off[0] - cx, off[1] - cy, off[2] - cphi
        self._pose = [x, y, phi]
        # Velocity and acceleration from finite differences over the window.
        h = self._hist
        k = min(self.n, len(h) - 1)
        e = self.est
        if k > 0:
            t0, x0, y0, p0 = h[-1 - k]
            dt = k * self.ts
            vel = ((x - x0) / dt, (y - y0) / dt, (phi - p0) / dt)
        else:
            vel = (0.0, 0.0, 0.0)
        vh = self._vel_hist
        vh.append(vel)
        if len(vh) > 1:
            dt = (len(vh) - 1) * self.ts
            acc = tuple((vel[i] - vh[0][i]) / dt for i in range(3))
        else:
            acc = (0.0, 0.0, 0.0)
        e.x, e.y, e.phi = x, y, phi
        e.vx, e.vy, e.phidot = vel
        e.ax, e.ay, e.phiddot = acc
        return e

    def _pose_at(self, t_ns: int):
        for t, x, y, phi in reversed(self._hist):
            if t <= t_ns:
                return x, y, phi
        return None
