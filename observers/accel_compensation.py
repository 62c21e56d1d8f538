"""Accelerometer mount convention and compensation: raw sensor-frame specific force -> the body's
acceleration at the centre, in the local frame (report ch. 3 and future work; design.md 5).

The one convention (the plant's C code must match `specific_force_sensor`):
  * C = Rz(yaw) Ry(pitch) Rx(roll) takes sensor-frame vectors to the body (local) frame;
    the plant outputs f_sensor = C^T f_body.
  * f_body = a_centre + alpha x r + omega x (omega x r) - g_vec, the specific force at the mount r
    (local frame), with a_centre = (ax_l, ay_l, 0), omega = (0, 0, phidot), alpha = (0, 0, phiddot),
    g_vec = (0, 0, -g): at rest on flat ground f_body = (0, 0, +g).
  * a_centre_local = Rot(phi)^T (ax, ay)_global, the inertial acceleration in body axes.
For planar motion the lever-arm terms are
    alpha x r = phiddot * (-r_y, r_x, 0),   omega x (omega x r) = -phidot^2 * (r_x, r_y, 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim.errors import CosimError, require_vec3
from cosim.jit import layout, njit, pack
from observers.noise_models import DEFAULT_ACC_R, DEFAULT_ACC_RPY


def mount_dcm(rpy) -> np.ndarray:
    """C = Rz(yaw) Ry(pitch) Rx(roll), sensor frame -> body frame, rpy = (roll, pitch, yaw) in rad."""
    roll, pitch, yaw = require_vec3("rpy", rpy)
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return Rz @ Ry @ Rx


def dcm_to_rpy(C) -> tuple[float, float, float]:
    """Inverse of `mount_dcm`. At pitch = +-90 deg only roll -+ yaw is defined; roll is set to 0."""
    C = np.asarray(C, dtype=float)
    sp = -C[2, 0]
    pitch = math.asin(max(-1.0, min(1.0, sp)))
    if abs(sp) > 1.0 - 1e-9:
        return 0.0, pitch, math.atan2(-C[0, 1], C[1, 1])
    return math.atan2(C[2, 1], C[2, 2]), pitch, math.atan2(C[1, 0], C[0, 0])


def rotation_angle_between(C1, C2) -> float:
    """Angle (rad) of the rotation C1^T C2: how far apart two mounts are, free of rpy ambiguity."""
    M = np.asarray(C1).T @ np.asarray(C2)
    return math.acos(max(-1.0, min(1.0, (np.trace(M) - 1.0) / 2.0)))


def specific_force_body(a_local, phidot, phiddot, r, g: float = 9.81) -> np.ndarray:
    """Specific force at mount r in the body frame, (..., 3); inputs broadcast over leading axes.

    a_local (..., 2) centre acceleration in the local frame; phidot, phiddot (...) in rad/s, rad/s^2.
    """
    a = np.asarray(a_local, dtype=float)
    w = np.asarray(phidot, dtype=float)
    al = np.asarray(phiddot, dtype=float)
    rx, ry, _ = r
    w2 = w * w
    fx = a[..., 0] - al * ry - w2 * rx
    fy = a[..., 1] + al * rx - w2 * ry
    fz = np.broadcast_to(np.asarray(g, dtype=float), np.shape(fx))
    return np.stack([fx, fy, fz], axis=-1)


def specific_force_sensor(a_local, phidot, phiddot, r, rpy, g: float = 9.81) -> np.ndarray:
    """What an ideal sensor at (r, rpy) reads: C^T f_body (the plant's `acc.f`)."""
    return specific_force_body(a_local, phidot, phiddot, r, g) @ mount_dcm(rpy)


@dataclass(frozen=True)
class AccelMount:
    """Where the accelerometer is and how it is turned, plus its bias (sensor frame, m/s^2).

    bias_std: the remaining doubt about the bias (m/s^2 per axis), used by the slip threshold:
    the sensor model's 0.1 m/s^2 when uncalibrated, the calibration's standard error after it.
    """

    r: tuple[float, float, float] = DEFAULT_ACC_R
    rpy: tuple[float, float, float] = DEFAULT_ACC_RPY
    bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    bias_std: float = 0.10

    def __post_init__(self):
        object.__setattr__(self, "r", require_vec3("r", self.r))
        object.__setattr__(self, "rpy", require_vec3("rpy", self.rpy))
        object.__setattr__(self, "bias", require_vec3("bias", self.bias))
        if not (math.isfinite(self.bias_std) and self.bias_std >= 0.0):
            raise CosimError(f"bias_std: expected a finite value >= 0, got {self.bias_std!r}")


#: The mount as a compiled kernel reads it (the first fields of any array passed to `compensate_core`):
#: C row-major, bias, r.
MOUNT_FIELDS = {"C": 9, "BIAS": 3, "R": 3}
MOUNT = layout("accelerometer mount", **MOUNT_FIELDS)


@njit
def compensate_core(k, f0, f1, f2, phidot, phiddot):
    """The compensation of one raw sample, the one implementation (`AccelCompensator.compensate_one`,
    the slip detector's kernel); k starts with the fields of `MOUNT`. Returns the local (ax, ay) at
    the centre and the vertical (C (f - bias))_z."""
    c, b = MOUNT.C, MOUNT.BIAS
    f0, f1, f2 = f0 - k[b], f1 - k[b + 1], f2 - k[b + 2]
    rx, ry = k[MOUNT.R], k[MOUNT.R + 1]
    w2 = phidot * phidot
    return (k[c] * f0 + k[c + 1] * f1 + k[c + 2] * f2 - (-phiddot * ry - w2 * rx),
            k[c + 3] * f0 + k[c + 4] * f1 + k[c + 5] * f2 - (phiddot * rx - w2 * ry),
            k[c + 6] * f0 + k[c + 7] * f1 + k[c + 8] * f2)


class AccelCompensator:
    """Raw f_sensor -> centre acceleration in the local frame, using the observer's phidot/phiddot.

    a_centre = (C (f_sensor - bias))_xy - (alpha x r)_xy - (omega x (omega x r))_xy; the z row
    (C f)_z - g is also returned as a check (near 0 when the mount is right and the floor is flat).
    """

    def __init__(self, mount: AccelMount | None = None, g: float = 9.81):
        self.mount = mount if mount is not None else AccelMount()
        self.C = mount_dcm(self.mount.rpy)
        self.bias = np.array(self.mount.bias)
        self.r = np.array(self.mount.r)
        self.g = g
        #: The mount as the compiled kernel's parameters (`compensate_core`, layout `MOUNT`).
        self.k = pack(MOUNT, C=self.C, BIAS=self.bias, R=self.r)

    def compensate_one(self, f_sensor, phidot: float, phiddot: float) -> tuple[float, float, float]:
        """One sample (three numbers) -> (ax_l, ay_l, vertical residual) as floats: the per-tick path,
        the same arithmetic as `compensate` without numpy."""
        try:
            f0, f1, f2 = float(f_sensor[0]), float(f_sensor[1]), float(f_sensor[2])
            ok = len(f_sensor) == 3 and math.isfinite(f0 + f1 + f2)
        except (TypeError, ValueError, IndexError):
            ok = False
        if not ok:
            raise CosimError(f"f_sensor: expected three finite values, got {f_sensor!r}")
        ax, ay, fz = compensate_core(self.k, f0, f1, f2, float(phidot), float(phiddot))
        return ax, ay, fz - self.g

    def compensate(self, f_sensor, phidot, phiddot) -> np.ndarray:
        """(..., 3) raw samples -> (..., 3): ax_l, ay_l at the centre and the vertical residual."""
        if (isinstance(f_sensor, (list, tuple)) and len(f_sensor) == 3 and np.ndim(f_sensor[0]) == 0
                and np.ndim(phidot) == 0 and np.ndim(phiddot) == 0):
            return np.array(self.compensate_one(f_sensor, float(phidot), float(phiddot)))
        f = np.asarray(f_sensor, dtype=float)
        if f.shape[-1:] != (3,) or not np.isfinite(f).all():
            raise CosimError(f"f_sensor: expected finite samples of shape (..., 3), got shape {f.shape}")
        fb = (f - self.bias) @ self.C.T
        lever = specific_force_body(np.zeros(fb.shape[:-1] + (2,)), phidot, phiddot, self.r, self.g)
        return np.stack([fb[..., 0] - lever[..., 0], fb[..., 1] - lever[..., 1],
                         fb[..., 2] - self.g], axis=-1)

    def var_local(self, noise_std: float, phidot: float, var_phidot: float, var_phiddot: float) -> float:
        """Variance of one compensated local axis: sensor noise (rotation keeps it isotropic), the
        bias doubt, and the lever-arm terms through the observer's phidot / phiddot variances."""
        rxy2 = float(self.r[0] ** 2 + self.r[1] ** 2)
        return (noise_std**2 + self.mount.bias_std**2 + rxy2 * var_phiddot
                + rxy2 * (2.0 * phidot) ** 2 * var_phidot)


def estimate_bias_at_rest(f_sensor, rpy, g: float = 9.81) -> tuple[np.ndarray, float]:
    """Bias from a standstill (f_body = (0, 0, g)): mean(f_sensor) - C^T (0, 0, g), and its
    standard error per axis (std / sqrt(n))."""
    f = np.asarray(f_sensor, dtype=float)
    if f.ndim != 2 or f.shape[1] != 3 or len(f) < 2:
        raise CosimError(f"f_sensor: expected (n >= 2, 3) samples at rest, got shape {f.shape}")
    expected = np.array([0.0, 0.0, g]) @ mount_dcm(rpy)
    return f.mean(axis=0) - expected, float(f.std(axis=0, ddof=1).max() / math.sqrt(len(f)))
