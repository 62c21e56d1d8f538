"""Synthetic runs with known truth, for tests and benchmarks of the observers (no plant, no FMUs).

The body's motion is given as the global acceleration (ax, ay, phiddot) as a function of time; it is
integrated exactly on a fine grid (piecewise-constant acceleration per sub-step). The wheels' rim travel
is the integral of w_i = d_i . v_local + R_i phidot (Simpson per sub-step) plus an optional slip speed
per wheel: the wheel spins faster than its contact point moves, the body does not follow. Encoders,
vision and the accelerometer then follow the sensor models of design.md 5.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from cosim.config.physical import PLANT, burckhardt_peak
from observers.accel_compensation import specific_force_sensor
from observers.kalman import VisionSample
from observers.noise_models import SensorModel

#: Peak of the default friction curve mu(lambda) (Burckhardt, design.md 4): beyond it slip is unstable.
STABLE_SLIP = burckhardt_peak(PLANT["mu.c1"], PLANT["mu.c2"], PLANT["mu.c3"])[0]


@dataclass(frozen=True)
class SyntheticRun:
    t_ns: np.ndarray          # (n,) int64, 1 ms ticks
    pose: np.ndarray          # (n, 3) true x, y, phi
    vel: np.ndarray           # (n, 3) true vx, vy, phidot (global)
    acc: np.ndarray           # (n, 3) true ax, ay, phiddot (global)
    a_local: np.ndarray       # (n, 2) true centre acceleration in the local frame
    counts: np.ndarray        # (n, 3) int64 encoder counts
    slip: np.ndarray          # (n, 3) true unified slip (r w - v) / max(|r w|, |v|, v_eps) per wheel
    vision: list              # VisionSample list (frames not dropped)
    vision_arrival_ns: np.ndarray
    f_sensor: np.ndarray      # (n, 3) accelerometer samples (noise and bias included)
    acc_bias: np.ndarray      # (3,) the drawn bias


def simulate(model: SensorModel, duration: float,
             accel: Callable[[np.ndarray], np.ndarray],
             slip_speed: Callable[[np.ndarray], np.ndarray] | None = None,
             rng: np.random.Generator | None = None,
             pose0=(0.0, 0.0, 0.0), vel0=(0.0, 0.0, 0.0),
             drop_probability: float = 0.05, substeps: int = 10, v_eps: float = 0.01,
             acc_bias=None) -> SyntheticRun:
    """Simulate `duration` s. accel(t) -> (len(t), 3) global (ax, ay, phiddot); slip_speed(t) ->
    (len(t), 3) extra rim speed of each wheel (m/s). acc_bias: fixed bias, default drawn from the model."""
    rng = rng if rng is not None else np.random.default_rng(0)
    dt = model.dt
    n = int(round(duration / dt)) + 1
    h = dt / substeps
    ns = (n - 1) * substeps
    t_mid = (np.arange(ns) + 0.5) * h
    a = np.asarray(accel(t_mid), dtype=float).reshape(ns, 3)
    # Exact integration of piecewise-constant acceleration on the fine grid.
    v = np.vstack([vel0, np.asarray(vel0) + np.cumsum(a * h, axis=0)])
    p = np.vstack([pose0, np.asarray(pose0) + np.cumsum(v[:-1] * h + 0.5 * a * h * h, axis=0)])
    v_half = v[:-1] + 0.5 * a * h
    p_half = p[:-1] + v[:-1] * 0.5 * h + 0.125 * a * h * h

    kin = model.kinematics

    def rim_speed(pp, vv):
        c, s = np.cos(pp[:, 2]), np.sin(pp[:, 2])
        vl = np.column_stack([c * vv[:, 0] + s * vv[:, 1], -s * vv[:, 0] + c * vv[:, 1], vv[:, 2]])
        return kin.t_in(vl)

    w0, wm, w1 = rim_speed(p[:-1], v[:-1]), rim_speed(p_half, v_half), rim_speed(p[1:], v[1:])
    if slip_speed is not None:
        t_all = np.arange(ns + 1) * h
        s_grid = np.asarray(slip_speed(t_all), dtype=float).reshape(ns + 1, 3)
        s_mid = np.asarray(slip_speed(t_mid), dtype=float).reshape(ns, 3)
        w0, wm, w1 = w0 + s_grid[:-1], wm + s_mid, w1 + s_grid[1:]
    else:
        s_grid = np.zeros((ns + 1, 3))
    rim = np.vstack([np.zeros(3), np.cumsum((w0 + 4.0 * wm + w1) * h / 6.0, axis=0)])

    ticks = slice(0, ns + 1, substeps)
    pose, vel = p[ticks], v[ticks]
    acc = np.vstack([a[0::substeps], a[-1]])   # acceleration in force just after each tick
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    a_local = np.column_stack([c * acc[:, 0] + s * acc[:, 1], -s * acc[:, 0] + c * acc[:, 1]])
    angle = rim[ticks] / model.r_wheel
    counts = np.floor(angle * model.counts_per_rev / (2.0 * math.pi)).astype(np.int64)

    v_contact = rim_speed(pose, vel)
    rw = v_contact + s_grid[ticks]
    slip = (rw - v_contact) / np.maximum(np.maximum(np.abs(rw), np.abs(v_contact)), v_eps)

    # Vision: frames on a 30 Hz grid of integer ns, pose at the exact instant, noise, drops, latency.
    period = round(1e9 / model.vision_rate)
    latency = round(model.vision_latency * 1e9)
    t_end = (n - 1) * round(dt * 1e9)
    vision, arrival = [], []
    sd = np.array([model.vision_std_xy, model.vision_std_xy, model.vision_std_phi])
    for tf in range(0, t_end + 1, period):
        noise = rng.normal(0.0, 1.0, 3) * sd
        if rng.random() < drop_probability:
            continue
        k = min(int(tf * 1e-9 / h), ns - 1)
        tau = tf * 1e-9 - k * h
        truth = p[k] + v[k] * tau + 0.5 * a[k] * tau * tau
        z = truth + noise
        z[2] = (z[2] + math.pi) % (2.0 * math.pi) - math.pi     # a camera reports a wrapped angle
        vision.append(VisionSample(float(z[0]), float(z[1]), float(z[2]), int(tf)))
        arrival.append(tf + latency)

    bias = (rng.normal(0.0, model.acc_bias_std, 3) if acc_bias is None
            else np.asarray(acc_bias, dtype=float))
    f_true = specific_force_sensor(a_local, vel[:, 2], acc[:, 2], model.acc_r, model.acc_rpy, model.g)
    f_sensor = f_true + bias + rng.normal(0.0, model.acc_noise_std, f_true.shape)

    t_ns = np.arange(n, dtype=np.int64) * round(dt * 1e9)
    return SyntheticRun(t_ns=t_ns, pose=pose, vel=vel, acc=acc, a_local=a_local, counts=counts,
                        slip=slip, vision=vision, vision_arrival_ns=np.array(arrival, dtype=np.int64),
                        f_sensor=f_sensor, acc_bias=bias)


def slip_episode(model: SensorModel, v0: float, seed: int) -> SyntheticRun:
    """The reference slip episode: the wheels spin up 5 m/s^2 faster than the body (along local x)
    from t = 1.0 s for 0.2 s, then regain grip over 0.1 s, while the body keeps its velocity v0
    (v0 = 0: pushing an opponent). 2 s long."""
    kin = model.kinematics

    def slip_speed(t):
        dv = np.where(t < 1.0, 0.0, np.where(t < 1.2, 5.0 * (t - 1.0), np.maximum(0.0, 1.0 - 10.0 * (t - 1.2))))
        return kin.t_in(np.column_stack([dv, 0 * dv, 0 * dv]))

    return simulate(model, 2.0, lambda t: np.zeros((len(t), 3)), slip_speed, vel0=(v0, 0.0, 0.0),
                    rng=np.random.default_rng(seed))


def piecewise(t: np.ndarray, breaks, values) -> np.ndarray:
    """Piecewise-constant rows: values[i] for breaks[i-1] <= t < breaks[i] (len(values) = len(breaks)+1)."""
    idx = np.searchsorted(np.asarray(breaks, dtype=float), t, side="right")
    return np.asarray(values, dtype=float)[idx]
