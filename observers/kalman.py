"""Kalman observer: 1 kHz encoder odometry fused with late, sometimes missing, 30 Hz vision poses.

Model, per axis x, y, phi (global frame), state (o, v, a, b):
    o        odometry pose: what the integrated encoders say
    v, a     its velocity and acceleration (white-jerk model): what the wheels say the body did
    b        odometry offset, o - p with p the true pose: accumulated slip and heading drift (random walk)
    o' = o + v dt + a dt^2/2 (+ jerk noise),  v' = v + a dt,  a' = a (+ jerk),  b' = b (+ walk)
Encoders measure o (noise: count quantization through T_out); vision measures p = o - b.
The offset's walk is kept out of o on purpose: then the encoder-rate part (o, v, a) is exactly the
steady-state design of `steady_state_design`, sharp enough for slip detection, and vision corrects
the pose through b. v and a are the wheels' story by construction, which is what slip detection
compares with the accelerometer; the pose estimate p = o - b is the one vision keeps honest.
Using o rather than p as a state also keeps P well conditioned: o is known to micrometres, p and b
to millimetres, and a (p, b) state would carry a correlation of -1 + 1e-7.
The axes decouple because the heading used to rotate the odometry increments is an input (the
filter's own heading estimate); heading errors and slip both land in b.

Vision delay: buffer and re-propagate. Every tick's posterior and its odometry measurement are kept
for `buffer_time`; a frame taken at t_taken updates the stored tick just before t_taken (measurement
predicted forward by the remaining fraction of a tick) and the filter is re-run to now, re-applying
other frames stored on the way. For this linear filter that is exactly the filter that had the frame
on time, for any latency, for dropped frames and for frames arriving out of order. State augmentation
would need a clone per frame in flight, taken at a camera instant the observer does not know (frames are
dropped), so it was not chosen. Cost: ~70 extra ticks per frame, measured in benchmarks/bench_observer.py.

Backends: "lean" (the default, per-tick path: compiled kernels on arrays, the upper triangle of P,
cosim.jit) and "filterpy" (three filterpy KalmanFilter objects driven by the Python code below, the
reference). Both run the same equations; tests check that they agree.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable, NamedTuple

import numpy as np

from cosim.errors import CosimError, require_finite
from cosim.jit import njit
from cosim.motion.kinematics import wrap_angle, wrap_angle_jit
from observers.noise_models import (ObserverTuning, SensorModel, jerk_q, offset_q, odometry_pose_var,
                                    vision_var)
from observers.odometry import check_counts, rotate_increment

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
            v = getattr(self, name)
            try:
                vals = tuple(require_finite(f"{name}[{i + 1}]", x) for i, x in enumerate(v))
            except TypeError:
                raise CosimError(f"{name}: expected three numbers, got {v!r}") from None
            if len(vals) != 3 or (name != "initial_pose" and min(vals) <= 0.0):
                raise CosimError(f"{name}: expected three numbers (stds > 0), got {v!r}")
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


# ---------------------------------------------------------------------------------------------------
# Model matrices


def transition(dt: float) -> np.ndarray:
    """State transition of one axis, state (o, v, a, b)."""
    return np.array([[1.0, dt, 0.5 * dt * dt, 0.0],
                     [0.0, 1.0, dt, 0.0],
                     [0.0, 0.0, 1.0, 0.0],
                     [0.0, 0.0, 0.0, 1.0]])


def process_noise(model: SensorModel, tuning: ObserverTuning) -> np.ndarray:
    """(3, 4, 4) per-axis Q: white jerk on (o, v, a), the offset's random walk on b."""
    qb = offset_q(model, tuning)
    Q = np.zeros((3, 4, 4))
    for k in range(3):
        Q[k, :3, :3] = jerk_q(model.dt, tuning.jerk_psd[k])
        Q[k, _B, _B] = qb[k]
    return Q


def initial_covariance(params: ObserverParams) -> np.ndarray:
    r_enc = odometry_pose_var(params.model)
    P = np.zeros((3, 4, 4))
    for k in range(3):
        # The odometry starts exactly at the initial pose; all doubt about the pose is in b.
        P[k] = np.diag([r_enc[k], params.initial_vel_std[k] ** 2, params.initial_acc_std[k] ** 2,
                        params.initial_pose_std[k] ** 2])
    return P


# ---------------------------------------------------------------------------------------------------
# Steady-state design (python-control)


@dataclass(frozen=True)
class SteadyStateDesign:
    """Steady-state encoder-rate filter per axis on the observable part (o, v, a), via control.dlqe.

    K: (3, 3) posterior gains per axis; P: (3, 3, 3) posterior covariances; F: 3x3 transition.
    Between vision frames the full filter converges to this one (tests check it).
    """

    F: np.ndarray
    K: np.ndarray
    P: np.ndarray
    R: np.ndarray
    quant_half_step: np.ndarray   # (3,) worst odometry error per axis from quantization (m, m, rad)

    def accel_quantization_bound(self, axis: int) -> float:
        """Hard bound of the acceleration error caused by count quantization on `axis`.

        Each wheel's rim error lies in [-q/2, q/2] whatever its pattern in time; through T_out (any
        heading) and the filter's impulse response h_a this bounds |a error| <= sum|h_a| * half-step.
        """
        h = self.impulse(axis, 0)[:, 2]
        return float(np.abs(h).sum() * self.quant_half_step[axis])

    def accel_noise_std(self, axis: int) -> float:
        """Std of the acceleration estimate caused by the encoder quantization alone (white)."""
        h = self.impulse(axis, 0)[:, 2]
        return float(math.sqrt(self.R[axis] * np.sum(h * h)))

    def impulse(self, axis: int, which: int, n: int = 2000) -> np.ndarray:
        """Response (n, 3) of the estimate (o, v, a) to a unit impulse on measurement `which` = 0."""
        K = self.K[axis]
        A = (np.eye(3) - np.outer(K, [1.0, 0.0, 0.0])) @ self.F
        out = np.empty((n, 3))
        x = K.copy()
        for i in range(n):
            out[i] = x
            x = A @ x
        return out

    def accel_step_response(self, axis: int, n: int = 3000) -> np.ndarray:
        """Acceleration estimate (n,) after the true acceleration steps from 0 to 1 at tick 0."""
        K = self.K[axis]
        A = (np.eye(3) - np.outer(K, [1.0, 0.0, 0.0])) @ self.F
        truth, est = np.array([0.0, 0.0, 1.0]), np.zeros(3)
        out = np.empty(n)
        for i in range(n):
            truth = self.F @ truth
            est = A @ est + K * truth[0]
            out[i] = est[2]
        return out

    def accel_group_delay(self, axis: int) -> float:
        """Low-frequency delay (s) of the acceleration estimate behind the true acceleration."""
        h = np.diff(self.accel_step_response(axis), prepend=0.0)
        return float((np.arange(1, len(h) + 1) * h).sum() / h.sum()) * self.F[0, 1]

    def accel_step_lag(self, axis: int) -> float:
        """Time (s) for the acceleration estimate to reach 63 % of a step of the true acceleration."""
        dt = self.F[0, 1]
        K = self.K[axis]
        A = (np.eye(3) - np.outer(K, [1.0, 0.0, 0.0])) @ self.F
        truth = np.array([0.0, 0.0, 1.0])
        est = np.zeros(3)
        for i in range(1, 10000):
            truth = self.F @ truth
            est = A @ est + K * truth[0]
            if est[2] >= 1.0 - math.exp(-1.0):
                return i * dt
        return math.inf


def _dlqe(F, H, Q, R):
    """control.dlqe(F, I, H, Q, R)'s gain and prior covariance; kept on disk (cosim.results_cache),
    so that a later run does not import python-control (~1.5 s, it imports matplotlib)."""
    from cosim.results_cache import cached, key_of

    def compute():
        import control

        L, P_prior, _ = control.dlqe(F, np.eye(3), H, Q, R)
        return np.asarray(L), np.asarray(P_prior)

    L, P_prior = cached("dlqe", key_of(F, H, Q, R), compute)
    return L.copy(), P_prior.copy()


def steady_state_design(model: SensorModel, tuning: ObserverTuning) -> SteadyStateDesign:
    """Solve the encoder-rate filter's Riccati equation per axis with python-control's dlqe."""
    F4 = transition(model.dt)
    Q4 = process_noise(model, tuning)
    R = odometry_pose_var(model)
    F = F4[:3, :3]
    H = np.array([[1.0, 0.0, 0.0]])
    Ks, Ps = [], []
    for k in range(3):
        # dlqe gives the predictor gain L = F P- H^T / S and the prior P-; turn them into the
        # filter (posterior) gain K = P- H^T / S and covariance P+ = (I - K H) P-.
        L, P_prior = _dlqe(F, H, Q4[k, :3, :3], np.array([[R[k]]]))
        K = np.linalg.solve(F, np.asarray(L)).reshape(3)
        Ks.append(K)
        Ps.append((np.eye(3) - np.outer(K, H)) @ np.asarray(P_prior))
    T = model.kinematics.M_inv
    half = 0.5 * model.rim_step
    # Any-heading bound for x, y: sum over wheels of |column i of T_out (x, y rows)|.
    bound_xy = half * float(np.hypot(T[0], T[1]).sum())
    quant = np.array([bound_xy, bound_xy, half * float(np.abs(T[2]).sum())])
    return SteadyStateDesign(F=F, K=np.array(Ks), P=np.array(Ps), R=R, quant_half_step=quant)


# ---------------------------------------------------------------------------------------------------
# Filter cores: same equations, two implementations (compiled, and filterpy as the reference).
# State per axis (o, v, a, b).


_UPPER = tuple((i, j) for i in range(4) for j in range(i, 4))   # P's upper triangle, row-major


@njit
def _predict(X, P, Q, T, h):
    """x' = F x, P' = F P F^T + Q on the three axes (P, Q: upper triangles, see `_UPPER`)."""
    for k in range(3):
        o, v, a = X[k, 0], X[k, 1], X[k, 2]
        oo, ov, oa, ob, vv, va, vb, aa, ab, bb = (P[k, 0], P[k, 1], P[k, 2], P[k, 3], P[k, 4], P[k, 5],
                                                  P[k, 6], P[k, 7], P[k, 8], P[k, 9])
        X[k, 0], X[k, 1] = o + T * v + h * a, v + T * a
        # u_i = P f_i for the rows f_o = (1, T, h, 0), f_v = (0, 1, T, 0) of F; P' = F P F^T.
        uo_o, uo_v, uo_a = oo + T * ov + h * oa, ov + T * vv + h * va, oa + T * va + h * aa
        uv_o, uv_v, uv_a = ov + T * oa, vv + T * va, va + T * aa
        P[k, 0] = uo_o + T * uo_v + h * uo_a + Q[k, 0]
        P[k, 1] = uv_o + T * uv_v + h * uv_a + Q[k, 1]
        P[k, 2] = oa + T * va + h * aa + Q[k, 2]
        P[k, 3] = ob + T * vb + h * ab + Q[k, 3]
        P[k, 4] = uv_v + T * uv_a + Q[k, 4]
        P[k, 5] = va + T * aa + Q[k, 5]
        P[k, 6] = vb + T * ab + Q[k, 6]
        P[k, 7] = aa + Q[k, 7]
        P[k, 8] = ab + Q[k, 8]
        P[k, 9] = bb + Q[k, 9]


@njit
def _update_odometry(X, P, z0, z1, z2, r):
    """Scalar measurement of o per axis: c = P e_o, K = c / (c_o + r), P -= c c^T / s."""
    for k in range(3):
        zk = z0 if k == 0 else (z1 if k == 1 else z2)
        o, v, a, b = X[k, 0], X[k, 1], X[k, 2], X[k, 3]
        oo, ov, oa, ob, vv, va, vb, aa, ab, bb = (P[k, 0], P[k, 1], P[k, 2], P[k, 3], P[k, 4], P[k, 5],
                                                  P[k, 6], P[k, 7], P[k, 8], P[k, 9])
        s = oo + r[k]
        g = (zk - o) / s
        X[k, 0], X[k, 1], X[k, 2], X[k, 3] = o + oo * g, v + ov * g, a + oa * g, b + ob * g
        ko, kv, ka, kb = oo / s, ov / s, oa / s, ob / s
        P[k, 0], P[k, 1], P[k, 2], P[k, 3] = oo - ko * oo, ov - ko * ov, oa - ko * oa, ob - ko * ob
        P[k, 4], P[k, 5], P[k, 6] = vv - kv * ov, va - kv * oa, vb - kv * ob
        P[k, 7], P[k, 8], P[k, 9] = aa - ka * oa, ab - ka * ob, bb - kb * ob


@njit
def _update_axis(X, P, k, h0, h1, h2, h3, z, r, wrap):
    """One scalar measurement h . x of axis k (wrap: the innovation is an angle)."""
    oo, ov, oa, ob, vv, va, vb, aa, ab, bb = (P[k, 0], P[k, 1], P[k, 2], P[k, 3], P[k, 4], P[k, 5],
                                              P[k, 6], P[k, 7], P[k, 8], P[k, 9])
    c0 = oo * h0 + ov * h1 + oa * h2 + ob * h3
    c1 = ov * h0 + vv * h1 + va * h2 + vb * h3
    c2 = oa * h0 + va * h1 + aa * h2 + ab * h3
    c3 = ob * h0 + vb * h1 + ab * h2 + bb * h3
    s = h0 * c0 + h1 * c1 + h2 * c2 + h3 * c3 + r
    innov = z - (h0 * X[k, 0] + h1 * X[k, 1] + h2 * X[k, 2] + h3 * X[k, 3])
    if wrap:
        innov = wrap_angle_jit(innov)
    g = innov / s
    X[k, 0] += c0 * g
    X[k, 1] += c1 * g
    X[k, 2] += c2 * g
    X[k, 3] += c3 * g
    n = 0
    for i in range(4):
        ci = c0 if i == 0 else (c1 if i == 1 else (c2 if i == 2 else c3))
        for j in range(i, 4):
            cj = c0 if j == 0 else (c1 if j == 1 else (c2 if j == 2 else c3))
            P[k, n] = P[k, n] - ci * cj / s
            n += 1


@njit
def _apply_vision(X, P, r_vis, z0, z1, z2, tau):
    h2 = 0.5 * tau * tau                    # p(t_taken) = o + v tau + a tau^2/2 - b
    _update_axis(X, P, 0, 1.0, tau, h2, -1.0, z0, r_vis[0], False)
    _update_axis(X, P, 1, 1.0, tau, h2, -1.0, z1, r_vis[1], False)
    _update_axis(X, P, 2, 1.0, tau, h2, -1.0, z2, r_vis[2], True)


@njit
def _rotate_increment(d0, d1, d2, phi_start):
    """`observers.odometry.rotate_increment`: the global displacement, with the mid-tick heading."""
    mid = phi_start + 0.5 * d2
    c, s = math.cos(mid), math.sin(mid)
    return c * d0 - s * d1, s * d0 + c * d1, d2


# Integer state of the compiled observer: last tick, t0 (ns), frames rejected and used.
_I_TICK, _I_T0, _I_REJ, _I_USED = 0, 1, 2, 3
# Its float state, one array F: X (3x4), P (3x10), Q (3x10), r_enc, r_vis, counts -> local increment
# (3x3), the odometry pose, the last counts. The ring buffer H, one row a tick: X, P, the odometry
# pose fed to the filter, the local increment.
_F_X, _F_P, _F_Q, _F_RENC, _F_RVIS, _F_MINV, _F_ODO, _F_CNT, _NF = 0, 12, 42, 72, 75, 78, 87, 90, 93
_H_Z, _H_D, _NH = 42, 45, 48


@njit
def _views(F):
    return (F[_F_X:_F_P].reshape((3, 4)), F[_F_P:_F_Q].reshape((3, 10)), F[_F_Q:_F_RENC].reshape((3, 10)),
            F[_F_RENC:_F_RVIS], F[_F_RVIS:_F_MINV], F[_F_MINV:_F_ODO].reshape((3, 3)))


@njit
def _lean_step(F, st, H, hnv, T, h, dt_ns, t_ns, c0, c1, c2):
    """One tick of the compiled ("lean") observer: odometry increment, predict, update, ring buffer.
    Returns False (and changes nothing) when t_ns is not the next tick."""
    X, P, Q, r_enc, _, Minv = _views(F)
    n = H.shape[0]
    odo, cnt = _F_ODO, _F_CNT
    if st[_I_TICK] < 0:
        st[_I_T0] = t_ns
        F[cnt], F[cnt + 1], F[cnt + 2] = c0, c1, c2
        st[_I_TICK] = 0
        i = 0
        d_l0 = d_l1 = d_l2 = 0.0
    else:
        expected = st[_I_T0] + (st[_I_TICK] + 1) * dt_ns
        if t_ns != expected:
            return False
        d0, d1, d2 = c0 - F[cnt], c1 - F[cnt + 1], c2 - F[cnt + 2]
        d_l0 = Minv[0, 0] * d0 + Minv[0, 1] * d1 + Minv[0, 2] * d2
        d_l1 = Minv[1, 0] * d0 + Minv[1, 1] * d1 + Minv[1, 2] * d2
        d_l2 = Minv[2, 0] * d0 + Minv[2, 1] * d1 + Minv[2, 2] * d2
        F[cnt], F[cnt + 1], F[cnt + 2] = c0, c1, c2
        dx, dy, dphi = _rotate_increment(d_l0, d_l1, d_l2, X[2, 0] - X[2, 3])
        F[odo], F[odo + 1], F[odo + 2] = F[odo] + dx, F[odo + 1] + dy, F[odo + 2] + dphi
        st[_I_TICK] += 1
        _predict(X, P, Q, T, h)
        _update_odometry(X, P, F[odo], F[odo + 1], F[odo + 2], r_enc)
        i = st[_I_TICK] % n
    H[i, 0:_H_Z] = F[0:_F_Q]
    H[i, _H_Z], H[i, _H_Z + 1], H[i, _H_Z + 2] = F[odo], F[odo + 1], F[odo + 2]
    H[i, _H_D], H[i, _H_D + 1], H[i, _H_D + 2] = d_l0, d_l1, d_l2
    hnv[i] = 0
    return True


@njit
def _lean_vision(F, st, H, hv, hnv, T, h, dt_ns, z0, z1, z2, t_taken):
    """A frame taken at t_taken: roll back to the stored tick just before it, apply it there, re-run
    the filter to now (rotating the stored increments with the corrected heading, re-applying other
    frames on the way). Returns 1 used, 0 rejected (too old), -1 no room for it in the buffer."""
    X, P, Q, r_enc, r_vis, _ = _views(F)
    n = H.shape[0]
    t0, tick = st[_I_T0], st[_I_TICK]
    j = (t_taken - t0) // dt_ns          # stored tick at or just before t_taken
    if j < 0 or j <= tick - n:
        st[_I_REJ] += 1                  # too old: keep running without it
        return 0
    i = j % n
    m = hnv[i]
    if m >= hv.shape[1]:
        return -1
    tau = (t_taken - t0 - j * dt_ns) * 1e-9
    hv[i, m, 0], hv[i, m, 1], hv[i, m, 2], hv[i, m, 3] = z0, z1, z2, tau
    hnv[i] = m + 1
    F[0:_F_Q] = H[i, 0:_H_Z]
    _apply_vision(X, P, r_vis, z0, z1, z2, tau)
    H[i, 0:_H_Z] = F[0:_F_Q]
    ox, oy, ophi = H[i, _H_Z], H[i, _H_Z + 1], H[i, _H_Z + 2]
    for k in range(j + 1, tick + 1):
        ik = k % n
        # The frame changed the heading: rotate the stored local increments again with it,
        # so that the replay is the filter that had the frame on time.
        dx, dy, dphi = _rotate_increment(H[ik, _H_D], H[ik, _H_D + 1], H[ik, _H_D + 2], X[2, 0] - X[2, 3])
        ox, oy, ophi = ox + dx, oy + dy, ophi + dphi
        H[ik, _H_Z], H[ik, _H_Z + 1], H[ik, _H_Z + 2] = ox, oy, ophi
        _predict(X, P, Q, T, h)
        _update_odometry(X, P, ox, oy, ophi, r_enc)
        for e in range(hnv[ik]):
            _apply_vision(X, P, r_vis, hv[ik, e, 0], hv[ik, e, 1], hv[ik, e, 2], hv[ik, e, 3])
        H[ik, 0:_H_Z] = F[0:_F_Q]
    F[_F_ODO], F[_F_ODO + 1], F[_F_ODO + 2] = ox, oy, ophi
    st[_I_USED] += 1
    return 1


@njit
def _lean_estimate(F, out):
    """x y phi vx vy phidot ax ay phiddot, var (9), a_local (2), var_a_local (2), offset (3)."""
    X, P = F[_F_X:_F_P].reshape((3, 4)), F[_F_P:_F_Q].reshape((3, 10))
    for k in range(3):
        out[k] = X[k, 0] - X[k, 3]
        out[3 + k] = X[k, 1]
        out[6 + k] = X[k, 2]
        # upper-triangle indices: oo 0, ob 3, vv 4, aa 7, bb 9
        out[9 + k] = P[k, 0] + P[k, 9] - 2.0 * P[k, 3]
        out[12 + k] = P[k, 4]
        out[15 + k] = P[k, 7]
        out[22 + k] = X[k, 3]
    c, s = math.cos(out[2]), math.sin(out[2])
    ax, ay = X[0, 2], X[1, 2]
    vxx, vyy = out[15], out[16]
    out[18], out[19] = c * ax + s * ay, -s * ax + c * ay
    out[20], out[21] = c * c * vxx + s * s * vyy, s * s * vxx + c * c * vyy


class _CompiledCore:
    """All three axes in arrays, the tick's work in compiled kernels (`_lean_step`, `_lean_vision`,
    cosim.jit), with the ring buffer of the vision replay. F holds the state (see `_F_X`...): X (3, 4)
    (o, v, a, b) and P (3, 10), the upper triangles (oo, ov, oa, ob, vv, va, vb, aa, ab, bb), are
    views of it."""

    def __init__(self, F, Q, X0, P0, n, r_enc, r_vis, M_inv_step):
        self.T, self.h = float(F[0, 1]), float(F[0, 2])
        self.F = np.zeros(_NF)
        self.X = self.F[_F_X:_F_P].reshape(3, 4)
        self.P = self.F[_F_P:_F_Q].reshape(3, 10)
        self.X[:] = X0
        self.P[:] = [[p[i, j] for i, j in _UPPER] for p in P0]
        self.F[_F_Q:_F_RENC] = [q[i, j] for q in Q for i, j in _UPPER]
        self.F[_F_RENC:_F_RVIS], self.F[_F_RVIS:_F_MINV] = r_enc, r_vis
        self.F[_F_MINV:_F_ODO] = np.ravel(M_inv_step)
        self.F[_F_ODO:_F_CNT] = X0[:, _O]
        self.H = np.zeros((n, _NH))
        self.hv, self.hnv = np.zeros((n, 2, 4)), np.zeros(n, dtype=np.int64)   # frames stored per tick

    def get(self):
        P = np.empty((3, 4, 4))
        for k, p in enumerate(self.P):
            for n, (i, j) in enumerate(_UPPER):
                P[k, i, j] = P[k, j, i] = p[n]
        return self.X.copy(), P

    def set(self, X, P):
        self.X[:] = X
        self.P[:] = [[p[i, j] for i, j in _UPPER] for p in P]


class _FilterpyCore:
    """Three filterpy KalmanFilter objects (dim_x 4, dim_z 1): the reference implementation."""

    def __init__(self, F, Q, X0, P0):
        self.kfs = []
        for k in range(3):
            from filterpy.kalman import KalmanFilter   # the reference backend only (imports scipy.stats)

            kf = KalmanFilter(dim_x=4, dim_z=1)
            kf.F = F.copy()
            kf.Q = Q[k].copy()
            kf.H = np.array([[1.0, 0.0, 0.0, 0.0]])
            kf.x = X0[k].reshape(4, 1).copy()
            kf.P = P0[k].copy()
            self.kfs.append(kf)

    def predict(self):
        for kf in self.kfs:
            kf.predict()

    def update_odometry(self, z, r):
        for k, kf in enumerate(self.kfs):
            kf.update(np.array([[z[k]]]), R=np.array([[r[k]]]))

    def update_axis(self, k, h, z, r, wrap=False):
        kf = self.kfs[k]
        H = np.asarray(h, dtype=float).reshape(1, 4)
        pred = (H @ kf.x).item()
        innov = z - pred
        if wrap:
            innov = wrap_angle(innov)
        kf.update(np.array([[pred + innov]]), R=np.array([[r]]), H=H)

    def get(self):
        X = np.array([kf.x.reshape(4) for kf in self.kfs])
        P = np.array([kf.P for kf in self.kfs])
        return X, P

    def set(self, X, P):
        for k, kf in enumerate(self.kfs):
            kf.x = X[k].reshape(4, 1).copy()
            kf.P = P[k].copy()

    def snapshot(self):
        return self.get()

    def restore(self, snap):
        self.set(*snap)


# ---------------------------------------------------------------------------------------------------


class KalmanObserver:
    """Per-tick observer. Call `step` once per 1 ms tick with that tick's counts and the vision
    samples that arrived during it; it returns the `Estimate` for the tick.

    The first call sets the odometry reference (the robot is at `params.initial_pose`).
    """

    def __init__(self, params: ObserverParams | None = None):
        self.params = params = params if params is not None else ObserverParams()
        m = params.model
        self._dt = m.dt
        self._dt_ns = params.dt_ns
        self._r_enc = tuple(float(v) for v in odometry_pose_var(m))
        self._r_vis = tuple(float(v) for v in vision_var(m))
        # counts increment -> local displacement, as rows of floats (a 3x3 product in numpy costs more)
        self._M_inv_step = tuple(tuple(float(v) for v in row) for row in m.kinematics.M_inv * m.rim_step)
        X0 = np.zeros((3, 4))
        X0[:, _O] = params.initial_pose
        n = max(2, int(math.ceil(params.buffer_time / m.dt)) + 1)
        self._n = n
        self._lean = params.backend == "lean"
        if self._lean:
            self._core = _CompiledCore(transition(m.dt), process_noise(m, params.tuning), X0,
                                       initial_covariance(params), n, self._r_enc, self._r_vis, self._M_inv_step)
            self._st = np.array([-1, 0, 0, 0], dtype=np.int64)     # tick, t0, rejected, used
            return
        self._core = _FilterpyCore(transition(m.dt), process_noise(m, params.tuning), X0,
                                   initial_covariance(params))
        # Ring buffer per tick: the core's posterior snapshot, the odometry pose o fed to the filter,
        # the tick's local increment (to re-rotate it on replay) and the frames applied at that tick.
        self._hist_snap: list = [None] * n
        self._hist_z: list = [None] * n
        self._hist_d: list = [None] * n
        self._hist_vis: list[list] = [[] for _ in range(n)]
        self._tick = -1              # index of the last tick
        self._t0_ns = 0
        self._counts = None
        self._odo = tuple(float(v) for v in params.initial_pose)
        #: Frames that could not be used (older than the buffer, or taken before the first tick).
        self.vision_rejected = 0
        self.vision_used = 0

    # -- public -----------------------------------------------------------------------------------

    def step(self, t_ns: int, encoder_counts, vision=None) -> Estimate:
        """Advance one tick to t_ns (int ns) with the wheels' counts; vision: None, one sample or an
        iterable of samples (x, y, phi, t_taken_ns) that arrived in this tick."""
        counts = _counts3(encoder_counts)
        t_ns = int(t_ns)
        if self._lean:
            return self._step_lean(t_ns, counts, vision)
        if self._tick < 0:
            self._t0_ns = t_ns
            self._counts = counts
            self._tick = 0
            self._store(0, self._odo, (0.0, 0.0, 0.0))
        else:
            expected = self._t0_ns + (self._tick + 1) * self._dt_ns
            if t_ns != expected:
                raise CosimError(f"t_ns: expected the next tick {expected} ns, got {t_ns} ns")
            p = self._counts
            d0, d1, d2 = counts[0] - p[0], counts[1] - p[1], counts[2] - p[2]
            d_local = tuple(r0 * d0 + r1 * d1 + r2 * d2 for r0, r1, r2 in self._M_inv_step)
            self._counts = counts
            dx, dy, dphi = rotate_increment(d_local, self._phi_estimate())
            o = self._odo
            self._odo = (o[0] + dx, o[1] + dy, o[2] + dphi)
            self._tick += 1
            self._core.predict()
            self._core.update_odometry(self._odo, self._r_enc)
            self._store(self._tick, self._odo, d_local)
        if vision is not None:
            samples = (vision,) if hasattr(vision, "t_taken_ns") else vision
            for s in samples:
                self._add_vision(s, t_ns)
        return self._estimate(t_ns)

    # the compiled observer's counters, as the reference's attributes
    vision_rejected = property(lambda self: int(self._st[_I_REJ]) if self._lean else self._rejected,
                               lambda self, v: setattr(self, "_rejected", v))
    vision_used = property(lambda self: int(self._st[_I_USED]) if self._lean else self._used,
                           lambda self, v: setattr(self, "_used", v))

    # -- internals --------------------------------------------------------------------------------

    def _step_lean(self, t_ns: int, counts, vision) -> Estimate:
        c = self._core
        if not _lean_step(c.F, self._st, c.H, c.hnv, c.T, c.h, self._dt_ns, t_ns, counts[0], counts[1], counts[2]):
            expected = int(self._st[_I_T0] + (self._st[_I_TICK] + 1) * self._dt_ns)
            raise CosimError(f"t_ns: expected the next tick {expected} ns, got {t_ns} ns")
        if vision is not None:
            samples = (vision,) if hasattr(vision, "t_taken_ns") else vision
            for s in samples:
                z, t_taken = self._check_vision(s, t_ns)
                while _lean_vision(c.F, self._st, c.H, c.hv, c.hnv, c.T, c.h, self._dt_ns, z[0], z[1], z[2],
                                   t_taken) < 0:
                    c.hv = np.concatenate([c.hv, np.zeros_like(c.hv)], axis=1)   # more frames on one tick
        out = np.empty(25)
        _lean_estimate(c.F, out)
        e = out.tolist()
        return Estimate(t_ns, e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7], e[8], out[9:18], out[18:20],
                        out[20:22], out[22:25])

    def _check_vision(self, s, t_now_ns: int):
        try:
            z = (require_finite("vision.x", s.x), require_finite("vision.y", s.y),
                 require_finite("vision.phi", s.phi))
            t_taken = int(s.t_taken_ns)
        except AttributeError:
            raise CosimError(f"vision: expected a sample with x, y, phi, t_taken_ns, got {s!r}") from None
        if t_taken > t_now_ns:
            raise CosimError(f"vision.t_taken_ns: {t_taken} ns is after the current tick {t_now_ns} ns")
        return z, t_taken

    def _phi_estimate(self) -> float:
        X = self._core.get()[0]
        return float(X[2][_O] - X[2][_B])

    def _store(self, tick: int, z, d_local) -> None:
        i = tick % self._n
        self._hist_snap[i], self._hist_z[i], self._hist_d[i] = self._core.snapshot(), z, d_local
        self._hist_vis[i] = []

    def _add_vision(self, s, t_now_ns: int) -> None:
        z, t_taken = self._check_vision(s, t_now_ns)
        j = (t_taken - self._t0_ns) // self._dt_ns          # stored tick at or just before t_taken
        if j < 0 or j <= self._tick - self._n:
            self.vision_rejected += 1                        # too old: keep running without it
            return
        tau = (t_taken - self._t0_ns - j * self._dt_ns) * 1e-9
        entry = (z, tau)
        i = j % self._n
        self._hist_vis[i].append(entry)
        # Roll back to tick j, apply the frame there, re-run to now.
        core, n = self._core, self._n
        core.restore(self._hist_snap[i])
        self._apply_vision(entry)
        self._hist_snap[i] = core.snapshot()
        ox, oy, ophi = self._hist_z[i]
        for k in range(j + 1, self._tick + 1):
            ik = k % n
            # The frame changed the heading: rotate the stored local increments again with it,
            # so that the replay is the filter that had the frame on time.
            dx, dy, dphi = rotate_increment(self._hist_d[ik], self._phi_estimate())
            ox, oy, ophi = ox + dx, oy + dy, ophi + dphi
            self._hist_z[ik] = (ox, oy, ophi)
            core.predict()
            core.update_odometry(self._hist_z[ik], self._r_enc)
            for e in self._hist_vis[ik]:
                self._apply_vision(e)
            self._hist_snap[ik] = core.snapshot()
        self._odo = (ox, oy, ophi)
        self.vision_used += 1

    def _apply_vision(self, entry) -> None:
        z, tau = entry
        h = (1.0, tau, 0.5 * tau * tau, -1.0)               # p(t_taken) = o + v tau + a tau^2/2 - b
        for k in range(3):
            self._core.update_axis(k, h, z[k], self._r_vis[k], wrap=(k == 2))

    def _estimate(self, t_ns: int) -> Estimate:
        Xa, Pa = self._core.get()
        X = Xa
        pos = tuple(float(v) for v in Xa[:, _O] - Xa[:, _B])
        var = np.concatenate([Pa[:, _O, _O] + Pa[:, _B, _B] - 2.0 * Pa[:, _O, _B], Pa[:, _V, _V],
                              Pa[:, _A, _A]])
        phi = float(pos[2])
        c, s = math.cos(phi), math.sin(phi)
        ax, ay = float(X[0][_A]), float(X[1][_A])
        vxx, vyy = float(var[6]), float(var[7])
        return Estimate(
            t_ns=t_ns, x=float(pos[0]), y=float(pos[1]), phi=phi,
            vx=float(X[0][_V]), vy=float(X[1][_V]), phidot=float(X[2][_V]),
            ax=ax, ay=ay, phiddot=float(X[2][_A]), var=var,
            a_local=np.array([c * ax + s * ay, -s * ax + c * ay]),
            var_a_local=np.array([c * c * vxx + s * s * vyy, s * s * vxx + c * c * vyy]),
            offset=np.array([float(X[0][_B]), float(X[1][_B]), float(X[2][_B])]),
        )


def _counts3(counts) -> tuple[float, float, float]:
    """Three finite counts as floats, else CosimError naming the field (cheap for a list of ints)."""
    try:
        if len(counts) == 3:
            c = (float(counts[0]), float(counts[1]), float(counts[2]))
            if math.isfinite(c[0] + c[1] + c[2]):
                return c
    except (TypeError, ValueError):
        pass
    check_counts(counts)          # raises the one message for bad counts
    raise CosimError(f"encoder_counts: expected three finite counts, got {counts!r}")


# ---------------------------------------------------------------------------------------------------
# Offline


@dataclass(frozen=True)
class ObserverRun:
    """Arrays (n, ...) of what the observer said in real time at each tick (not smoothed)."""

    t_ns: np.ndarray        # (n,) int64
    pose: np.ndarray        # (n, 3) x, y, phi
    vel: np.ndarray         # (n, 3) vx, vy, phidot
    acc: np.ndarray         # (n, 3) ax, ay, phiddot
    var: np.ndarray         # (n, 9) as Estimate.var
    a_local: np.ndarray     # (n, 2)
    var_a_local: np.ndarray  # (n, 2)
    offset: np.ndarray      # (n, 3)


def run_observer(t_ns, counts, vision: Iterable = (), params: ObserverParams | None = None,
                 vision_arrival_ns=None) -> ObserverRun:
    """Run the observer offline over logged arrays, exactly as the master runs it per tick.

    t_ns: (n,) integer tick times, 1 ms apart; counts: (n, 3); vision: samples with t_taken_ns;
    vision_arrival_ns: when each arrived (a log's log_time); default t_taken + the nominal latency.
    """
    params = params if params is not None else ObserverParams()
    t_ns = np.asarray(t_ns)
    counts = np.asarray(counts, dtype=float)
    if t_ns.ndim != 1 or counts.shape != (len(t_ns), 3):
        raise CosimError(f"counts: expected shape ({len(t_ns)}, 3) to match t_ns, got {counts.shape}")
    vision = list(vision)
    if vision_arrival_ns is None:
        lat = round(params.model.vision_latency * 1e9)
        arrival = np.array([int(v.t_taken_ns) + lat for v in vision], dtype=np.int64)
    else:
        arrival = np.asarray(vision_arrival_ns, dtype=np.int64)
        if arrival.shape != (len(vision),):
            raise CosimError(f"vision_arrival_ns: expected {len(vision)} times, got shape {arrival.shape}")
    order = np.argsort(arrival, kind="stable")
    obs = KalmanObserver(params)
    n = len(t_ns)
    pose, vel, acc = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    var, a_loc, var_al, off = np.empty((n, 9)), np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 3))
    vi = 0
    for k in range(n):
        tk = int(t_ns[k])
        arrived = []
        while vi < len(order) and arrival[order[vi]] <= tk:
            arrived.append(vision[order[vi]])
            vi += 1
        e = obs.step(tk, counts[k], arrived or None)
        pose[k] = (e.x, e.y, e.phi)
        vel[k] = (e.vx, e.vy, e.phidot)
        acc[k] = (e.ax, e.ay, e.phiddot)
        var[k], a_loc[k], var_al[k], off[k] = e.var, e.a_local, e.var_a_local, e.offset
    return ObserverRun(t_ns=t_ns.astype(np.int64), pose=pose, vel=vel, acc=acc, var=var,
                       a_local=a_loc, var_a_local=var_al, offset=off)
