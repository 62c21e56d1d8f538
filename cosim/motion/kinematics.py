"""Omniwheel kinematics of the Turtle (report ch. 2.2, appendix A) and the frame transforms.

Wheel i has drive direction d_i in the local frame and distance R_i to the centre; its rim speed is
    w_i = d_i . v_local + R_i * phidot                         (report eq. 2.1, design.md 3)
with d_1 = (-1/2, -sqrt3/2), d_2 = (1, 0), d_3 = (-1/2, sqrt3/2). T_in is that map, T_out its inverse.

The inverse, derived here rather than copied: because d_1 + d_2 + d_3 = 0, summing the three rows gives
    phidot = (w_1 + w_2 + w_3) / S,   S = R_1 + R_2 + R_3,
then row 2 gives vx = w_2 - R_2 phidot and rows 3 - 1 give vy = (w_3 - w_1 - (R_3 - R_1) phidot) / sqrt3:
    [vx]         [ -R_2              R_1 + R_3          -R_2            ] [w_1]
    [vy] = 1/S * [ -(R_2+2R_3)/sqrt3  (R_1 - R_3)/sqrt3  (R_2+2R_1)/sqrt3 ] [w_2]
    [phidot]     [  1                 1                  1               ] [w_3]
The report's printed matrix A (eq. 2.3) has R_3 + R_2 where R_1 + R_3 belongs (row 1, column 2); the two
agree only when R_1 = R_2. `REPORT_A` keeps the printed matrix so that the difference can be shown.
"""

from __future__ import annotations

import math

import numpy as np

from cosim.config.physical import plant_vec3
from cosim.jit import njit

SQRT3 = math.sqrt(3.0)

#: Drive directions d_i of wheels 1..3 in the local frame (rows).
DRIVE_DIRECTIONS = np.array([[-0.5, -SQRT3 / 2.0], [1.0, 0.0], [-0.5, SQRT3 / 2.0]])
#: Roller (free) directions: d_i rotated by +90 degrees.
ROLLER_DIRECTIONS = np.column_stack([-DRIVE_DIRECTIONS[:, 1], DRIVE_DIRECTIONS[:, 0]])


def _check_radii(R) -> np.ndarray:
    R = np.asarray(R, dtype=float).reshape(-1)
    if R.shape != (3,) or not np.all(np.isfinite(R)) or np.any(R <= 0.0):
        raise ValueError(f"R: expected three finite wheel distances > 0 m, got {R.tolist()}")
    return R


def t_in_matrix(R) -> np.ndarray:
    """The 3x3 matrix of eq. 2.1: wheel rim speeds = M @ (vx, vy, phidot) in the local frame."""
    R = _check_radii(R)
    return np.column_stack([DRIVE_DIRECTIONS, R])


def t_out_matrix(R) -> np.ndarray:
    """The exact inverse of `t_in_matrix(R)` in closed form (derivation in the module docstring)."""
    R1, R2, R3 = _check_radii(R)
    S = R1 + R2 + R3
    return np.array(
        [
            [-R2, R1 + R3, -R2],
            [-(R2 + 2.0 * R3) / SQRT3, (R1 - R3) / SQRT3, (R2 + 2.0 * R1) / SQRT3],
            [1.0, 1.0, 1.0],
        ]
    ) / S


def report_a_matrix(R) -> np.ndarray:
    """The report's printed (1/S) * A of eq. 2.2/2.3, kept verbatim for comparison ("report" mode)."""
    R1, R2, R3 = _check_radii(R)
    S = R1 + R2 + R3
    return np.array(
        [
            [-R2, R3 + R2, -R2],
            [-(2.0 * R3 + R2) / SQRT3, (-R3 + R1) / SQRT3, (R2 + 2.0 * R1) / SQRT3],
            [1.0, 1.0, 1.0],
        ]
    ) / S


class Kinematics:
    """T_in / T_out for fixed wheel distances R (m); matrices are computed once.

    Works on a single vector of shape (3,) or on stacked rows of shape (n, 3).
    """

    def __init__(self, R=plant_vec3("R")):
        self.R = _check_radii(R)
        self.M = t_in_matrix(self.R)
        self.M_inv = t_out_matrix(self.R)

    def t_in(self, v_local) -> np.ndarray:
        """Local velocity (vx, vy, phidot) [m/s, m/s, rad/s] -> wheel rim speeds w_1..3 [m/s]."""
        return np.asarray(v_local, dtype=float) @ self.M.T

    def t_out(self, w) -> np.ndarray:
        """Wheel rim speeds w_1..3 [m/s] -> local velocity (vx, vy, phidot)."""
        return np.asarray(w, dtype=float) @ self.M_inv.T


def wrap_angle(a: float) -> float:
    """Angle in (-pi, pi] (the one angle wrap of the project)."""
    return a - 2.0 * math.pi * math.ceil((a - math.pi) / (2.0 * math.pi))


#: The same function compiled, for the numba cores (cosim.jit) to call.
wrap_angle_jit = njit(wrap_angle)


def rot(phi: float) -> np.ndarray:
    """Rotation matrix Rot(phi) taking local-frame vectors to the global frame."""
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[c, -s], [s, c]])


def global_to_local(vec_xy, phi: float) -> np.ndarray:
    """v_local = Rot(phi)^T v_global (design.md 3). vec_xy has shape (2,) or (n, 2)."""
    return np.asarray(vec_xy, dtype=float) @ rot(phi)


def local_to_global(vec_xy, phi: float) -> np.ndarray:
    """v_global = Rot(phi) v_local; the inverse of `global_to_local`."""
    return np.asarray(vec_xy, dtype=float) @ rot(phi).T
