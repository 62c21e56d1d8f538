"""From a local acceleration command to three motor voltages, through the model's own parameters.

Wheel forces: the drive forces f_i do work f . w = F . v for every motion, so with w = M v (T_in),
M^T f = (Fx, Fy, Mz) and f = M^-T (m ax, m ay, J_z phiddot). Each wheel also has to spin up its own
inertia (wheel + reflected rotor, J_wheel): tau_i = f_i r + J_wheel (M a)_i / r.
Motor: w_motor = N w_wheel; the gearhead loses (1 - eta) of the power in whichever direction it
flows, so tau_motor = tau / (N eta) when motoring and tau eta / N when braking; i = tau_motor / k_t;
U = R i + k_t w_motor, using the *reference* wheel speed for the back-EMF term so that encoder noise
does not reach the voltage (the motor's own back-EMF then adds a small velocity feedback, ~9 1/s).
Current and voltage are clamped to the amplifier's limits I_max and U_max.
The per-tick arithmetic is in compiled kernels (cosim.jit) on the parameter array `Allocation.k`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim.config.physical import MOTOR, PLANT, plant_vec3
from cosim.jit import layout, njit, pack
from cosim.motion.kinematics import t_in_matrix, t_out_matrix


@dataclass(frozen=True)
class AllocationParams:
    """The plant's and the motors' parameters the allocation uses (defaults: the FMUs' start values,
    cosim.config.physical)."""

    m: float = PLANT["m"]
    J_z: float = PLANT["J_z"]
    r_wheel: float = PLANT["r_wheel"]
    R: tuple[float, float, float] = plant_vec3("R")
    J_wheel: float = PLANT["J_wheel"]
    R_motor: float = MOTOR["R"]
    k_t: float = MOTOR["k_t"]
    gear_ratio: float = MOTOR["gear_ratio"]
    gear_efficiency: float = MOTOR["gear_efficiency"]
    U_max: float = MOTOR["U_max"]
    I_max: float = MOTOR["I_max"]
    # motor friction (DCMotor's b_visc, tau_coul, w_coul): used where torque is inferred from current
    # (`wheel_torques`); the allocation's feed-forward leaves it to the feedback
    b_visc: float = MOTOR["b_visc"]
    tau_coul: float = MOTOR["tau_coul"]
    w_coul: float = MOTOR["w_coul"]

    @classmethod
    def from_fmu(cls, plant, motor) -> "AllocationParams":
        """From the plant's and the motor's parameters by their FMU names (a run's values in force)."""
        return cls(m=plant["m"], J_z=plant["J_z"], r_wheel=plant["r_wheel"],
                   R=(plant["R[1]"], plant["R[2]"], plant["R[3]"]), J_wheel=plant["J_wheel"],
                   R_motor=motor["R"], k_t=motor["k_t"], gear_ratio=motor["gear_ratio"],
                   gear_efficiency=motor["gear_efficiency"], U_max=motor["U_max"], I_max=motor["I_max"],
                   b_visc=motor["b_visc"], tau_coul=motor["tau_coul"], w_coul=motor["w_coul"])


# Parameters of the compiled kernels, one float64 array (`Allocation.k`).
_K = layout("allocation parameters", M=1, JZ=1, RW=1, JW=1, RM=1, KT=1, NG=1, ETA=1, UMAX=1, IMAX=1, BV=1,
            TC=1, WC=1, MM=9, MINVT=9)


@njit
def wheel_speeds_core(k, v0, v1, v2, out, o):
    """T_in: rim speeds (m/s) of the local velocity (v0, v1, v2) into out[o:o+3]."""
    for i in range(3):
        m = _K.MM + 3 * i
        out[o + i] = k[m] * v0 + k[m + 1] * v1 + k[m + 2] * v2


@njit
def voltages_core(k, a0, a1, a2, e0, e1, e2, out, o):
    """`Allocation.voltages` with the back-EMF rim speeds (e0, e1, e2): U, tau, f into out[o:o+9]."""
    voltages_dw_core(k, a0, a1, a2, e0, e1, e2, 0.0, 0.0, 0.0, out, o)


@njit
def voltages_dw_core(k, a0, a1, a2, e0, e1, e2, d0, d1, d2, out, o):
    """`voltages_core` with (d0, d1, d2) m/s^2 added to each wheel's rim acceleration: the torque
    that spins a wheel's own inertia to a rim speed other than the body's (the wheel method's
    rim-speed loop, cosim.control.wheel_traction)."""
    F0, F1, F2 = k[_K.M] * a0, k[_K.M] * a1, k[_K.JZ] * a2
    r, N, eta, kt, R = k[_K.RW], k[_K.NG], k[_K.ETA], k[_K.KT], k[_K.RM]
    for i in range(3):
        mi, mt = _K.MM + 3 * i, _K.MINVT + 3 * i
        fi = k[mt] * F0 + k[mt + 1] * F1 + k[mt + 2] * F2
        wdot = k[mi] * a0 + k[mi + 1] * a1 + k[mi + 2] * a2 + (d0 if i == 0 else (d1 if i == 1 else d2))
        ti = fi * r + k[_K.JW] * wdot / r
        w_emf = e0 if i == 0 else (e1 if i == 1 else e2)
        w_motor = N * w_emf / r
        t_motor = ti / (N * eta) if ti * w_motor >= 0.0 else ti * eta / N
        cur = max(-k[_K.IMAX], min(k[_K.IMAX], t_motor / kt))
        out[o + i] = max(-k[_K.UMAX], min(k[_K.UMAX], R * cur + kt * w_motor))
        out[o + 3 + i] = ti
        out[o + 6 + i] = fi


@njit
def force_limits_core(k, w0, w1, w2, headroom, out, o):
    """`Allocation.force_limits`: lo into out[o:o+3], hi into out[o+3:o+6]."""
    r, N, eta, kt, R = k[_K.RW], k[_K.NG], k[_K.ETA], k[_K.KT], k[_K.RM]
    for i in range(3):
        w = w0 if i == 0 else (w1 if i == 1 else w2)
        emf = kt * N * w / r
        i_pos = max(0.0, min(k[_K.IMAX], (k[_K.UMAX] - emf) / R))    # current for a positive torque
        i_neg = max(0.0, min(k[_K.IMAX], (k[_K.UMAX] + emf) / R))    # for a negative one
        # motoring when the torque and the speed have the same sign
        out[o + 3 + i] = headroom * kt * i_pos * N * (eta if w >= 0.0 else 1.0 / eta) / r
        out[o + i] = headroom * kt * i_neg * N * (eta if w <= 0.0 else 1.0 / eta) / r


@njit
def wheel_torques_core(k, c0, c1, c2, w0, w1, w2, out):
    """`Allocation.wheel_torques` into out[0:3]."""
    N, eta, kt, r = k[_K.NG], k[_K.ETA], k[_K.KT], k[_K.RW]
    for i in range(3):
        cur = c0 if i == 0 else (c1 if i == 1 else c2)
        w = w0 if i == 0 else (w1 if i == 1 else w2)
        w_m = N * w / r
        t_motor = kt * cur - k[_K.TC] * math.tanh(w_m / k[_K.WC]) - k[_K.BV] * w_m
        out[i] = t_motor * N * (eta if t_motor * w >= 0.0 else 1.0 / eta)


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
        #: Everything the compiled kernels need, as one array (layout `_K`).
        self.k = pack(_K, M=p.m, JZ=p.J_z, RW=p.r_wheel, JW=p.J_wheel, RM=p.R_motor, KT=p.k_t, NG=p.gear_ratio,
                      ETA=p.gear_efficiency, UMAX=p.U_max, IMAX=p.I_max, BV=p.b_visc, TC=p.tau_coul, WC=p.w_coul,
                      MM=self.M, MINVT=self.MinvT)
        self._out = np.zeros(9)

    def wheel_speeds(self, v_local) -> list[float]:
        """Rim speeds (m/s) for a local velocity (vx, vy, phidot): T_in."""
        out = self._out
        wheel_speeds_core(self.k, float(v_local[0]), float(v_local[1]), float(v_local[2]), out, 0)
        return out[0:3].tolist()

    def voltages(self, a_local, w_rim_ref, w_rim_emf=None) -> tuple[list[float], list[float], list[float]]:
        """a_local = (ax, ay, phiddot) local; w_rim_ref = reference rim speeds (m/s).
        w_rim_emf: rim speeds for the back-EMF term (default: the reference). A slipping wheel runs
        away from its reference, and then the reference's back-EMF gets its torque wrong by
        k_t^2 N (w - w_ref) / (R r) (3.6 A at 6 % slip and 2.5 m/s): the wheel method passes the
        measured (encoder) rim speeds, so the torque it limits is the torque the wheel gets.
        Returns (U, tau_wheel, f_wheel): voltages (V), wheel torques (N m), drive forces (N)."""
        w = w_rim_ref if w_rim_emf is None else w_rim_emf
        out = self._out
        voltages_core(self.k, float(a_local[0]), float(a_local[1]), float(a_local[2]),
                      float(w[0]), float(w[1]), float(w[2]), out, 0)
        v = out.tolist()
        return v[0:3], v[3:6], v[6:9]

    def force_limits(self, w_rim_ref, headroom: float = 0.95) -> tuple[list[float], list[float]]:
        """The contact forces (N) each motor can give at the reference rim speeds (m/s), for a
        negative and a positive force: (lo, hi), both >= 0. Motoring, the current is limited by
        I_max and by the voltage left over the back-EMF, (U_max - k_t w_motor) / R; braking by I_max
        (the back-EMF helps). `headroom` keeps a margin for the wheel's own inertia and the feedback."""
        out = self._out
        force_limits_core(self.k, float(w_rim_ref[0]), float(w_rim_ref[1]), float(w_rim_ref[2]),
                          float(headroom), out, 0)
        v = out.tolist()
        return v[0:3], v[3:6]

    def wheel_torques(self, current, w_rim) -> list[float]:
        """Wheel torques (N m) from the amplifiers' measured currents (A) and the rim speeds (m/s):
        the DC motor model (k_t i less the motor's Coulomb and viscous friction, the gearhead's loss
        by the direction of power flow). The friction matters: ~0.5 N at the rim per wheel, and
        the yaw model sums three such forces."""
        out = self._out
        wheel_torques_core(self.k, float(current[0]), float(current[1]), float(current[2]),
                           float(w_rim[0]), float(w_rim[1]), float(w_rim[2]), out)
        return out[0:3].tolist()
