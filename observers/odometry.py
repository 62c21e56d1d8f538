"""Encoder odometry: wheel counts -> pose increments through T_out and the heading.

This is the measurement the Kalman observer fuses at 1 kHz and the input of the report's alternative
(double differencing). The wheels' rim travel over one tick, mapped by T_out, is the local displacement
(T_out is linear, so it maps displacements as it maps speeds); it is turned into the global frame with
the heading at the middle of the tick (second-order accurate while turning).
"""

from __future__ import annotations

import math

import numpy as np

from cosim.errors import CosimError
from cosim.jit import njit
from observers.noise_models import SensorModel


def check_counts(counts, name: str = "encoder_counts") -> np.ndarray:
    """Three finite encoder counts as float64, else CosimError naming the field."""
    c = np.asarray(counts, dtype=float)
    if c.shape != (3,) or not np.isfinite(c).all():
        raise CosimError(f"{name}: expected three finite counts, got {counts!r}")
    return c


def local_increment(model: SensorModel, d_counts) -> np.ndarray:
    """Local displacement (dx_l, dy_l, dphi) for count increments d_counts (shape (3,) or (n, 3))."""
    return model.kinematics.t_out(np.asarray(d_counts, dtype=float) * model.rim_step)


@njit
def rotate_increment(dxl: float, dyl: float, dphi: float, phi_start: float) -> tuple[float, float, float]:
    """Global displacement for one local increment (dxl, dyl, dphi), using the mid-tick heading (compiled:
    the Kalman observer's kernels call it too)."""
    mid = phi_start + 0.5 * dphi
    c, s = math.cos(mid), math.sin(mid)
    return c * dxl - s * dyl, s * dxl + c * dyl, dphi


def dead_reckon(model: SensorModel, counts, pose0=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Encoder-only pose (n, 3) from counts (n, 3), starting at pose0 (the report's odometry)."""
    counts = np.asarray(counts, dtype=float)
    if counts.ndim != 2 or counts.shape[1] != 3 or not np.isfinite(counts).all():
        raise CosimError(f"counts: expected a finite (n, 3) array, got shape {counts.shape}")
    d_local = local_increment(model, np.diff(counts, axis=0))
    phi = pose0[2] + np.concatenate([[0.0], np.cumsum(d_local[:, 2])])
    mid = phi[:-1] + 0.5 * d_local[:, 2]
    c, s = np.cos(mid), np.sin(mid)
    dx = c * d_local[:, 0] - s * d_local[:, 1]
    dy = s * d_local[:, 0] + c * d_local[:, 1]
    x = pose0[0] + np.concatenate([[0.0], np.cumsum(dx)])
    y = pose0[1] + np.concatenate([[0.0], np.cumsum(dy)])
    return np.column_stack([x, y, phi])


def double_difference(model: SensorModel, counts, pose0=(0.0, 0.0, 0.0), causal: bool = True):
    """The report's alternative: differentiate the encoder pose twice.

    Returns (acc_global (n, 3) = (ax, ay, phiddot), a_local (n, 2)). causal=True uses the backward
    difference (p_k - 2 p_{k-1} + p_{k-2}) / dt^2, what a real-time loop can compute (1 tick late);
    causal=False the centred one. The first (or first and last) samples are NaN.
    """
    pose = dead_reckon(model, counts, pose0)
    dd = (pose[2:] - 2.0 * pose[1:-1] + pose[:-2]) / model.dt**2
    acc = np.full_like(pose, np.nan)
    if causal:
        acc[2:] = dd
    else:
        acc[1:-1] = dd
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    a_local = np.column_stack([c * acc[:, 0] + s * acc[:, 1], -s * acc[:, 0] + c * acc[:, 1]])
    return acc, a_local
