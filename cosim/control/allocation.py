"""From a local acceleration command to three motor voltages, through the model's own parameters.

Wheel forces: the drive forces f_i do work f . w = F . v for every motion, so with w = M v (T_in),
M^T f = (Fx, Fy, Mz) and f = M^-T (m ax, m ay, J_z phiddot). Each wheel also has to spin up its own
inertia (wheel + reflected rotor, J_wheel): tau_i = f_i r + J_wheel (M a)_i / r.
Motor: w_motor = N w_wheel; the gearhead loses (1 - eta) of the power in whichever direction it
flows, so tau_motor = tau / (N eta) when motoring and tau eta / N when braking; i = tau_motor / k_t;
U = R i + k_t w_motor, using the *reference* wheel speed for the back-EMF term so that encoder noise
does not reach the voltage (the motor's own back-EMF then adds a small velocity feedback, ~9 1/s).
Current and voltage are clamped to the amplifier's limits I_max and U_max.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.motion.kinematics import t_in_matrix, t_out_matrix


@dataclass(frozen=True)
class AllocationParams:
    m: float = 30.0
    J_z: float = 0.5
    r_wheel: float = 0.05
    R: tuple[float, float, float] = (0.20, 0.20, 0.20)
    J_wheel: float = 2.5e-3
    R_motor: float = 0.299
    k_t: float = 30.2e-3
    gear_ratio: float = 12.0
    gear_efficiency: float = 0.81
    U_max: float = 24.0
    I_max: float = 10.0
    # motor friction (datasheet; DCMotor's b_visc, tau_coul, w_coul): used where torque is inferred
    # from current (`wheel_torques`); the allocation's feed-forward leaves it to the feedback
    b_visc: float = 2.6e-6
    tau_coul: float = 2.07e-3
    w_coul: float = 1.0


class Allocation:
    def __init__(self, p: AllocationParams):
        for name in ("m", "J_z", "r_wheel", "J_wheel", "R_motor", "k_t", "gear_ratio", "U_max", "I_max"):
            v = getattr(p, name)
            if not v > 0:
                raise ValueError(f"allocation.{name}: must be > 0, got {v}")
        if not 0 < p.gear_efficiency <= 1:
            raise ValueError(f"allocation.gear_efficiency: must be in (0, 1], got {p.gear_efficiency}")
        self.p = p
        self.M = [list(map(float, row)) for row in t_in_matrix(p.R)]
        self.MinvT = [list(map(float, row)) for row in t_out_matrix(p.R).T]

    def wheel_speeds(self, v_local) -> list[float]:
        """Rim speeds (m/s) for a local velocity (vx, vy, phidot): T_in on plain floats."""
        M = self.M
        return [M[i][0] * v_local[0] + M[i][1] * v_local[1] + M[i][2] * v_local[2] for i in range(3)]

    def voltages(self, a_local, w_rim_ref, w_rim_emf=None) -> tuple[list[float], list[float], list[float]]:
        """a_local = (ax, ay, phiddot) local; w_rim_ref = reference rim speeds (m/s).
        w_rim_emf: rim speeds for the back-EMF term (default: the reference). A slipping wheel runs
        away from its reference, and then the reference's back-EMF gets its torque wrong by
        k_t^2 N (w - w_ref) / (R r) (3.6 A at 6 % slip and 2.5 m/s): the wheel method passes the
        measured (encoder) rim speeds, so the torque it limits is the torque the wheel gets.
        Returns (U, tau_wheel, f_wheel): voltages (V), wheel torques (N m), drive forces (N)."""
        p = self.p
        w_emf = w_rim_ref if w_rim_emf is None else w_rim_emf
        F = (p.m * a_local[0], p.m * a_local[1], p.J_z * a_local[2])
        MinvT, M = self.MinvT, self.M
        r, N, eta, kt, R = p.r_wheel, p.gear_ratio, p.gear_efficiency, p.k_t, p.R_motor
        U, tau, f = [0.0] * 3, [0.0] * 3, [0.0] * 3
        for i in range(3):
            fi = MinvT[i][0] * F[0] + MinvT[i][1] * F[1] + MinvT[i][2] * F[2]
            wdot = M[i][0] * a_local[0] + M[i][1] * a_local[1] + M[i][2] * a_local[2]
            ti = fi * r + p.J_wheel * wdot / r
            w_motor = N * w_emf[i] / r
            t_motor = ti / (N * eta) if ti * w_motor >= 0.0 else ti * eta / N
            cur = max(-p.I_max, min(p.I_max, t_motor / kt))
            U[i] = max(-p.U_max, min(p.U_max, R * cur + kt * w_motor))
            tau[i], f[i] = ti, fi
        return U, tau, f

    def force_limits(self, w_rim_ref, headroom: float = 0.95) -> tuple[list[float], list[float]]:
        """The contact forces (N) each motor can give at the reference rim speeds (m/s), for a
        negative and a positive force: (lo, hi), both >= 0. Motoring, the current is limited by
        I_max and by the voltage left over the back-EMF, (U_max - k_t w_motor) / R; braking by I_max
        (the back-EMF helps). `headroom` keeps a margin for the wheel's own inertia and the feedback."""
        p = self.p
        r, N, eta, kt, R = p.r_wheel, p.gear_ratio, p.gear_efficiency, p.k_t, p.R_motor
        lo, hi = [0.0] * 3, [0.0] * 3
        for i in range(3):
            emf = kt * N * w_rim_ref[i] / r
            i_pos = max(0.0, min(p.I_max, (p.U_max - emf) / R))    # current for a positive torque
            i_neg = max(0.0, min(p.I_max, (p.U_max + emf) / R))    # for a negative one
            # motoring when the torque and the speed have the same sign
            hi[i] = headroom * kt * i_pos * N * (eta if w_rim_ref[i] >= 0.0 else 1.0 / eta) / r
            lo[i] = headroom * kt * i_neg * N * (eta if w_rim_ref[i] <= 0.0 else 1.0 / eta) / r
        return lo, hi

    def wheel_torques(self, current, w_rim) -> list[float]:
        """Wheel torques (N m) from the amplifiers' measured currents (A) and the rim speeds (m/s):
        the DC motor model (k_t i less the motor's Coulomb and viscous friction, the gearhead's loss
        by the direction of power flow). The friction matters: ~0.5 N at the rim per wheel, and
        the yaw model sums three such forces."""
        p = self.p
        N, eta, kt, r = p.gear_ratio, p.gear_efficiency, p.k_t, p.r_wheel
        out = [0.0] * 3
        for i in range(3):
            w_m = N * w_rim[i] / r
            t_motor = kt * current[i] - p.tau_coul * math.tanh(w_m / p.w_coul) - p.b_visc * w_m
            out[i] = t_motor * N * (eta if t_motor * w_rim[i] >= 0.0 else 1.0 / eta)
        return out
