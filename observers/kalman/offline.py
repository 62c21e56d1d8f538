"""The observer run offline over logged arrays, exactly as the master runs it per tick."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np

from cosim.errors import CosimError
from observers.kalman.observer import KalmanObserver
from observers.kalman.params import ObserverParams, frames_per_tick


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
    obs = KalmanObserver(params)
    n = len(t_ns)
    pose, vel, acc = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    var, a_loc, var_al, off = np.empty((n, 9)), np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 3))
    for k, arrived in enumerate(frames_per_tick(t_ns, vision, arrival)):
        e = obs.step(int(t_ns[k]), counts[k], arrived)
        pose[k] = (e.x, e.y, e.phi)
        vel[k] = (e.vx, e.vy, e.phidot)
        acc[k] = (e.ax, e.ay, e.phiddot)
        var[k], a_loc[k], var_al[k], off[k] = e.var, e.a_local, e.var_a_local, e.offset
    return ObserverRun(t_ns=t_ns.astype(np.int64), pose=pose, vel=vel, acc=acc, var=var,
                       a_local=a_loc, var_a_local=var_al, offset=off)
