"""The observer's model matrices (transition, process noise, initial covariance) and the steady-state
encoder-rate design (python-control's dlqe) that slip detection also uses."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from observers.kalman.params import _B, ObserverParams
from observers.noise_models import ObserverTuning, SensorModel, jerk_q, odometry_pose_var, offset_q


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
