"""The per-tick Kalman observer (see the package's text for the model)."""

from __future__ import annotations

import math

import numpy as np

from cosim.errors import CosimError, require_finite
from observers.kalman.core import _I, _Core, _lean_estimate, _lean_step, _lean_vision
from observers.kalman.design import initial_covariance, process_noise, transition
from observers.kalman.params import _O, Estimate, ObserverParams
from observers.noise_models import odometry_pose_var, vision_var
from observers.odometry import check_counts


class KalmanObserver:
    """Per-tick observer. Call `step` once per 1 ms tick with that tick's counts and the vision
    samples that arrived during it; it returns the `Estimate` for the tick.

    The first call sets the odometry reference (the robot is at `params.initial_pose`).
    """

    def __init__(self, params: ObserverParams | None = None):
        self.params = params = params if params is not None else ObserverParams()
        m = params.model
        self._dt_ns = params.dt_ns
        r_enc = tuple(float(v) for v in odometry_pose_var(m))
        r_vis = tuple(float(v) for v in vision_var(m))
        X0 = np.zeros((3, 4))
        X0[:, _O] = params.initial_pose
        n = max(2, int(math.ceil(params.buffer_time / m.dt)) + 1)
        self._core = _Core(transition(m.dt), process_noise(m, params.tuning), X0, initial_covariance(params), n,
                           r_enc, r_vis, m.kinematics.M_inv * m.rim_step)
        self._st = np.zeros(_I.size, dtype=np.int64)
        self._st[_I.TICK] = -1                                 # no tick yet
        lean = params.backend == "lean"
        if lean:
            self._step_fn, self._vision_fn = _lean_step, _lean_vision
        else:   # the reference, imported only when chosen (filterpy imports scipy.stats)
            from observers.kalman.reference import _fp_step, _fp_vision

            self._step_fn, self._vision_fn = _fp_step, _fp_vision

    # -- public -----------------------------------------------------------------------------------

    def step(self, t_ns: int, encoder_counts, vision=None) -> Estimate:
        """Advance one tick to t_ns (int ns) with the wheels' counts; vision: None, one sample or an
        iterable of samples (x, y, phi, t_taken_ns) that arrived in this tick."""
        counts = _counts3(encoder_counts)
        t_ns = int(t_ns)
        c = self._core
        if not self._step_fn(c.F, self._st, c.H, c.hnv, c.T, c.h, self._dt_ns, t_ns, counts[0], counts[1],
                             counts[2]):
            expected = int(self._st[_I.T0] + (self._st[_I.TICK] + 1) * self._dt_ns)
            raise CosimError(f"t_ns: expected the next tick {expected} ns, got {t_ns} ns")
        if vision is not None:
            samples = (vision,) if hasattr(vision, "t_taken_ns") else vision
            for s in samples:
                z, t_taken = self._check_vision(s, t_ns)
                while self._vision_fn(c.F, self._st, c.H, c.hv, c.hnv, c.T, c.h, self._dt_ns, z[0], z[1], z[2],
                                      t_taken) < 0:
                    c.hv = np.concatenate([c.hv, np.zeros_like(c.hv)], axis=1)   # more frames on one tick
        out = np.empty(25)
        _lean_estimate(c.F, out)
        e = out.tolist()
        return Estimate(t_ns, e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7], e[8], out[9:18], out[18:20],
                        out[20:22], out[22:25])

    #: Frames that could not be used (older than the buffer, or taken before the first tick), and used.
    vision_rejected = property(lambda self: int(self._st[_I.REJ]))
    vision_used = property(lambda self: int(self._st[_I.USED]))

    # -- internals --------------------------------------------------------------------------------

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
