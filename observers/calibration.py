"""Accelerometer mount calibration from a logged run, by least squares.

Model (accel_compensation's convention): f_sensor = C^T (a_c + alpha x r + omega x (omega x r) + g e_z) + b
with a_c, omega, alpha taken from the observer (or ground truth). Written out for planar motion,
    f_sensor = M1 ax + M2 ay + M3 (-phidot^2) + M4 phiddot + c
    M1, M2 = C^T e_x, C^T e_y;  M3 = C^T (r_x, r_y, 0);  M4 = C^T (-r_y, r_x, 0);  c = g C^T e_z + b
which is linear in (M1..M4, c). So: (1) ordinary least squares for M and c, (2) the nearest rotation
to [M1 M2 M1xM2] (SVD, orthogonal Procrustes) gives C, (3) r_xy from M3, M4 and b = c - g C^T e_z,
(4) a joint nonlinear least-squares refinement of (C, r_xy, b) from that start.
Not identifiable from planar motion: r_z (it multiplies nothing) -- it is kept at the value given.
The observer's estimates lag the accelerometer (~10 ms group delay); `lag_ticks` shifts them back.
(Filtering f_sensor through the observer's filter instead would be wrong here: the observer filters in
the global frame, and in the rotating sensor frame the same lag turns the vector by phidot * lag.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from cosim.errors import CosimError
from observers.accel_compensation import dcm_to_rpy, specific_force_body


@dataclass(frozen=True)
class MountCalibration:
    dcm: np.ndarray            # C, sensor -> body
    rpy: tuple[float, float, float]   # from dcm_to_rpy (roll = 0 at gimbal lock)
    r: tuple[float, float, float]     # m; r_z is the value passed in (not identifiable)
    bias: np.ndarray           # (3,) m/s^2, sensor frame
    bias_std: float            # m/s^2, largest standard error of the bias components
    r_std: float               # m, largest standard error of r_x, r_y
    angle_std: float           # rad, largest standard error of the rotation
    residual_rms: float        # m/s^2, fit residual (the sensor noise if the model is right)
    n: int
    lag_ticks: int             # ticks the motion signals lagged f_sensor (given or fitted)


def _check(name, a, shape_tail, n=None):
    a = np.asarray(a, dtype=float)
    if a.shape[1:] != shape_tail or (n is not None and len(a) != n) or not np.isfinite(a).all():
        raise CosimError(f"{name}: expected finite samples of shape (n{', ' if shape_tail else ''}"
                         f"{', '.join(map(str, shape_tail))}) with n = {n}, got shape {a.shape}")
    return a


def _check_use(use, n):
    if use is None:
        return None
    use = np.asarray(use)
    if use.shape != (n,) or use.dtype != bool:
        raise CosimError(f"use: expected a boolean mask of shape ({n},), got {use.dtype} {use.shape}")
    return use


def _align(f, a, w, al, phi, lag, skip, use=None):
    """Pair f_sensor[k] with the motion at k + lag. A lag of the global-frame filter is a rotation
    by phi[k + lag] - phi[k] in the local frame, undone when phi is known. use (n,) bool: samples
    allowed in the fit (e.g. False while the wheels slip, when the observer's motion is wrong)."""
    n = len(f)
    if not 0 <= lag < n:
        raise CosimError(f"lag_ticks: expected 0 <= lag_ticks < {n}, got {lag!r}")
    f, a, w, al = f[skip:n - lag], a[skip + lag:], w[skip + lag:], al[skip + lag:]
    if phi is not None and lag:
        d = phi[skip + lag:] - phi[skip:n - lag]
        c, s = np.cos(d), np.sin(d)
        a = np.column_stack([c * a[:, 0] - s * a[:, 1], s * a[:, 0] + c * a[:, 1]])
    if use is not None:
        keep = use[skip:n - lag] & use[skip + lag:]
        f, a, w, al = f[keep], a[keep], w[keep], al[keep]
    return f, a, w, al


def _linear_stage(f, a, w, al, phi, lag, skip, use=None):
    """Ordinary least squares of f_sensor on (ax, ay, -phidot^2, phiddot, 1), motion lagging by `lag`."""
    f, a, w, al = _align(f, a, w, al, phi, lag, skip, use)
    if len(f) < 20:
        raise CosimError(f"f_sensor: need at least 20 samples after skip and lag, got {len(f)}")
    X = np.column_stack([a[:, 0], a[:, 1], -w * w, al, np.ones(len(f))])
    if np.linalg.matrix_rank(X) < 5 or np.linalg.cond(X) > 1e8:
        raise CosimError("calibration: the run does not excite ax, ay, phidot^2 and phiddot independently "
                         "(drive both local axes and vary the rotation rate)")
    coef, *_ = np.linalg.lstsq(X, f, rcond=None)          # (5, 3): rows M1, M2, M3, M4, c
    return lag, coef, float(np.sum((X @ coef - f) ** 2)) / len(f)


def calibrate_mount(f_sensor, a_local, phidot, phiddot, g: float = 9.81, r_z: float = 0.0,
                    lag_ticks: int | None = None, max_lag: int = 30, skip: int = 0,
                    phi=None, use=None) -> MountCalibration:
    """Estimate the mount's rotation, lever arm (x, y) and bias from a run with enough excitation
    (accelerations along both local axes and a varying rotation rate).

    f_sensor (n, 3) raw samples; a_local (n, 2), phidot (n,), phiddot (n,) the body's motion at the
    same ticks; lag_ticks: how many ticks the motion signals lag f_sensor, or None to fit it too
    (0..max_lag, the lag with the smallest linear-stage residual); skip: leading samples to ignore;
    phi (n,): the heading that goes with the motion signals (observer), to align lagged samples;
    use (n,) bool: the samples allowed in the fit (None: all).
    """
    f = _check("f_sensor", f_sensor, (3,))
    n = len(f)
    a = _check("a_local", a_local, (2,), n)
    w = _check("phidot", phidot, (), n)
    al = _check("phiddot", phiddot, (), n)
    phi = None if phi is None else _check("phi", phi, (), n)
    use = _check_use(use, n)
    if lag_ticks is None:
        fits = [_linear_stage(f, a, w, al, phi, lag, skip, use) for lag in range(0, max(0, int(max_lag)) + 1)]
        lag, coef, _ = min(fits, key=lambda fit: fit[2])
    else:
        lag, coef, _ = _linear_stage(f, a, w, al, phi, int(lag_ticks), skip, use)
    f, a, w, al = _align(f, a, w, al, phi, lag, skip, use)
    M1, M2, M3, M4, c = coef
    # C^T = [M1 M2 M1xM2] up to noise -> nearest rotation.
    U, _, Vt = np.linalg.svd(np.column_stack([M1, M2, np.cross(M1, M2)]))
    CT = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    C0 = CT.T
    # M3 = C^T (rx, ry, 0), M4 = C^T (-ry, rx, 0): both give r in the body frame.
    b3, b4 = C0 @ M3, C0 @ M4
    r0 = np.array([0.5 * (b3[0] + b4[1]), 0.5 * (b3[1] - b4[0])])
    bias0 = c - g * CT[:, 2]

    def unpack(p):
        C = C0 @ Rotation.from_rotvec(p[:3]).as_matrix()
        return C, (p[3], p[4], r_z), p[5:8]

    def resid(p):
        C, r, b = unpack(p)
        return (specific_force_body(a, w, al, r, g) @ C + b - f).ravel()     # C^T f_body per row

    sol = least_squares(resid, np.concatenate([np.zeros(3), r0, bias0]), method="lm")
    C, r, b = unpack(sol.x)
    dof = max(1, sol.fun.size - sol.x.size)
    s2 = float(sol.fun @ sol.fun) / dof
    try:
        cov = np.linalg.inv(sol.jac.T @ sol.jac) * s2
        std = np.sqrt(np.diag(cov))
    except np.linalg.LinAlgError:
        std = np.full(8, math.inf)
    return MountCalibration(dcm=C, rpy=dcm_to_rpy(C), r=tuple(float(v) for v in r), bias=np.asarray(b),
                            bias_std=float(std[5:].max()), r_std=float(std[3:5].max()),
                            angle_std=float(std[:3].max()), residual_rms=math.sqrt(s2), n=len(f), lag_ticks=lag)


def calibrate_mount_reduced(f_sensor, a_local, phidot, phiddot, r, g: float = 9.81,
                            lag_ticks: int | None = None, max_lag: int = 30, skip: int = 0, phi=None,
                            min_std: float = 0.05, use=None) -> MountCalibration:
    """Calibration for runs that excite too little for `calibrate_mount` (e.g. a straight drive).

    Only the regressors that vary (std > min_std: ax, ay, -phidot^2, phiddot) enter the least squares;
    the rotation is the nearest one mapping e_x (and e_y if excited) and e_z to their fitted columns
    (M1, M2 and c / g, orthogonal Procrustes), the lever arm stays at the r given (not identifiable
    without rotation) and b = c - g C^T e_z. At least ax or ay must vary.
    """
    f = _check("f_sensor", f_sensor, (3,))
    n = len(f)
    a, w, al = _check("a_local", a_local, (2,), n), _check("phidot", phidot, (), n), _check("phiddot", phiddot, (), n)
    phi = None if phi is None else _check("phi", phi, (), n)
    use = _check_use(use, n)
    r = tuple(float(v) for v in r)

    def fit(lag):
        fl, al_, wl, aal = _align(f, a, w, al, phi, lag, skip, use)
        cols = {"ax": al_[:, 0], "ay": al_[:, 1], "w2": -wl * wl, "al": aal}
        used = [k for k, v in cols.items() if v.std() > min_std]
        if not {"ax", "ay"} & set(used):
            raise CosimError("calibration: the run has no acceleration along a local axis to calibrate on")
        X = np.column_stack([cols[k] for k in used] + [np.ones(len(fl))])
        coef, *_ = np.linalg.lstsq(X, fl, rcond=None)
        return float(np.mean((X @ coef - fl) ** 2)), lag, dict(zip(used + ["c"], coef)), len(fl)

    lags = range(0, max(0, int(max_lag)) + 1) if lag_ticks is None else [int(lag_ticks)]
    mse, lag, coef, m = min((fit(k) for k in lags), key=lambda x: x[0])
    A = [coef[k] for k in ("ax", "ay") if k in coef] + [coef["c"] / g]
    E = np.eye(3)
    B = [E[i] for i, k in ((0, "ax"), (1, "ay")) if k in coef] + [E[2]]
    U, _, Vt = np.linalg.svd(np.column_stack(A) @ np.column_stack(B).T)
    CT = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    bias = coef["c"] - g * CT[:, 2]
    sd = math.sqrt(mse)
    return MountCalibration(dcm=CT.T, rpy=dcm_to_rpy(CT.T), r=r, bias=bias, bias_std=sd / math.sqrt(m),
                            r_std=math.nan, angle_std=math.nan, residual_rms=sd, n=m, lag_ticks=lag)
