"""Slip detection: what the wheels say the body did (the observer) against what the accelerometer
felt, per local axis, with a threshold derived from the two estimates' uncertainties.

Like with like: the observer's acceleration is the encoder pose passed through the filter, so it lags
a true step by ~8 ms. Comparing it with the raw accelerometer would flag every planner step as slip.
Instead the accelerometer's mount-point specific force is passed through the same filter (the
steady-state gain, as an error recursion driven by the accelerometer's change, see `_MatchedFilter`),
then the lever-arm terms are removed with the observer's phidot and phiddot (which have that same
lag). Without slip the two then differ by
    * the encoders' quantization as seen in the observer's acceleration. It is deterministic and
      correlated (a wheel at a near-integer count rate makes a slow sawtooth), so the white model's
      std underestimates its tails several-fold; it enters as its hard bound B_q
      (`SteadyStateDesign.accel_quantization_bound`), for a and, through the lever arm, for phiddot;
    * Gaussian terms: the accelerometer noise after the same filter, the doubt about its bias, the
      centripetal term's doubt through the observer's phidot variance, and `extra_std` (model error
      the user knows of, e.g. the tyres' small slip on the real plant).
Slip is flagged on a local axis when |residual| > B_q + k_sigma * std(Gaussian terms), k_sigma = 5 by
default (~6e-7 false alarms per test).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim.errors import CosimError, require_finite
from cosim.jit import layout, njit, pack
from observers.accel_compensation import MOUNT_FIELDS, AccelCompensator, AccelMount, compensate_core
from observers.kalman import Estimate, SteadyStateDesign, steady_state_design
from observers.noise_models import ObserverTuning, SensorModel


class _MatchedFilter:
    """The observer's steady-state acceleration response, applied to a measured acceleration.

    With truth t = (p, v, a) and the filter's estimate of it from positions, the error e = t - est obeys
    e' = (I - K H)(F e + g da), g = (0, 0, 1), da the change of a. The filtered acceleration is a - e_a.
    Two global axes (x, y) share the gain (their designs are identical).
    """

    def __init__(self, design: SteadyStateDesign):
        K = design.K[0]
        self.AT = ((np.eye(3) - np.outer(K, [1.0, 0.0, 0.0])) @ design.F).T
        self.e = np.zeros((2, 3))
        self.a_prev = None

    def step(self, a) -> np.ndarray:
        a = np.asarray(a, dtype=float)
        if self.a_prev is None:
            self.a_prev = a            # start converged: as if a had always been this value
        e = self.e @ self.AT
        e[:, 2] += a - self.a_prev     # (I - K H) g = g because H g = 0
        self.e, self.a_prev = e, a
        return a - e[:, 2]

    def white_noise_gain(self, n: int = 4000) -> float:
        """Std of the output for unit white noise on the input."""
        # Impulse on a at step 0 and its removal at step 1 (a is a level, the recursion sees changes).
        e = np.zeros(3)
        out = []
        a_prev = 0.0
        for i in range(n):
            a = 1.0 if i == 0 else 0.0
            e = self.AT.T @ e
            e[2] += a - a_prev
            a_prev = a
            out.append(a - e[2])
        return float(math.sqrt(np.sum(np.square(out))))


class Debounce:
    """Per axis: True only after `min_ticks` consecutive raw True values (slip lasts; a one-tick
    excursion of the residual does not)."""

    def __init__(self, min_ticks: int = 2):
        self.min_ticks = min_ticks
        self._run = [0, 0]

    def __call__(self, raw_x: bool, raw_y: bool) -> tuple[bool, bool]:
        run = self._run
        run[0] = run[0] + 1 if raw_x else 0
        run[1] = run[1] + 1 if raw_y else 0
        return run[0] >= self.min_ticks, run[1] >= self.min_ticks


@dataclass(slots=True)
class SlipResult:
    flags: np.ndarray          # (2,) bool, slip in local x, y
    residual: np.ndarray       # (2,) observer minus matched accelerometer, local (m/s^2)
    threshold: np.ndarray      # (2,) m/s^2
    a_acc_local: np.ndarray    # (2,) compensated accelerometer (unfiltered), local: for /sensors/accelerometer
    a_acc_matched: np.ndarray  # (2,) the same through the observer's filter


#: The compiled core's parameters: the mount (`compensate_core` reads it), the matched filter's A
#: (row-major), the threshold's Gaussian variance, |r_xy|^2, steady-state acceleration variance,
#: quantization bound and k_sigma; its state: the filter's errors ex, ey, the last input and whether
#: there is one.
_K = layout("slip detector parameters", **MOUNT_FIELDS, A=9, GAUSS=1, RXY2=1, VARSS=1, QUANT=1, KSIG=1)
_S = layout("slip detector state", EX=3, EY=3, PREV=2, HAS_PREV=1)


@njit
def _threshold(k, phidot, var_phidot, has_var_a, var_a):
    """`SlipDetector.threshold` (k: `SlipDetector._k`)."""
    var = k[_K.GAUSS] + k[_K.RXY2] * (2.0 * phidot) ** 2 * var_phidot
    if has_var_a and var_a > k[_K.VARSS]:
        var += var_a - k[_K.VARSS]
    return k[_K.QUANT] + k[_K.KSIG] * math.sqrt(var)


@njit
def _slip_core(k, st, f0, f1, f2, three, phi, w, al, a_local, var, out):
    """One tick of `SlipDetector` (the "float" backend): flags (2), residual (2), threshold (2),
    a_acc_local (2), a_acc_matched (2) into out. k: the mount C (9), bias (3), r (3), the matched
    filter's A (9), the threshold's terms (layout `_K`); st: layout `_S`; a_local, var: the
    estimate's. False: a bad sample."""
    al0, al1, var_phidot, var_a = a_local[0], a_local[1], var[5], max(var[6], var[7])
    b = _K.BIAS
    if not (three and math.isfinite((f0 - k[b]) + (f1 - k[b + 1]) + (f2 - k[b + 2]))):
        return False
    rx, ry = k[_K.R], k[_K.R + 1]
    # C (f - bias), no lever arm yet (the compensation with phidot = phiddot = 0)
    fb0, fb1, _ = compensate_core(k, f0, f1, f2, 0.0, 0.0)
    l0, l1 = -al * ry - w * w * rx, al * rx - w * w * ry
    c, s = math.cos(phi), math.sin(phi)
    gx, gy = c * fb0 - s * fb1, s * fb0 + c * fb1                 # local -> global
    x, y, p = _S.EX, _S.EY, _S.PREV
    if st[_S.HAS_PREV] == 0.0:
        st[p], st[p + 1], st[_S.HAS_PREV] = gx, gy, 1.0   # start converged: as if a had always been this value
    A = _K.A
    a00, a01, a02, a10, a11, a12, a20, a21, a22 = (k[A], k[A + 1], k[A + 2], k[A + 3], k[A + 4], k[A + 5], k[A + 6],
                                                   k[A + 7], k[A + 8])
    ex0, ex1, ex2, ey0, ey1, ey2 = st[x], st[x + 1], st[x + 2], st[y], st[y + 1], st[y + 2]
    st[x], st[x + 1] = a00 * ex0 + a01 * ex1 + a02 * ex2, a10 * ex0 + a11 * ex1 + a12 * ex2
    st[x + 2] = a20 * ex0 + a21 * ex1 + a22 * ex2 + gx - st[p]
    st[y], st[y + 1] = a00 * ey0 + a01 * ey1 + a02 * ey2, a10 * ey0 + a11 * ey1 + a12 * ey2
    st[y + 2] = a20 * ey0 + a21 * ey1 + a22 * ey2 + gy - st[p + 1]
    st[p], st[p + 1] = gx, gy
    mx, my = gx - st[x + 2], gy - st[y + 2]
    m0, m1 = c * mx + s * my - l0, -s * mx + c * my - l1
    r0, r1 = al0 - m0, al1 - m1
    thr = _threshold(k, w, var_phidot, True, var_a)
    out[0], out[1] = abs(r0) > thr, abs(r1) > thr
    out[2], out[3], out[4], out[5] = r0, r1, thr, thr
    out[6], out[7], out[8], out[9] = fb0 - l0, fb1 - l1, m0, m1
    return True


class SlipDetector:
    """Per-tick slip detector. `step(estimate, f_sensor)` with the observer's Estimate of this tick and
    the raw accelerometer sample (sensor frame, m/s^2)."""

    def __init__(self, model: SensorModel | None = None, tuning: ObserverTuning | None = None,
                 mount: AccelMount | None = None, k_sigma: float = 5.0, extra_std: float = 0.0,
                 design: SteadyStateDesign | None = None, backend: str = "float", min_ticks: int = 2):
        """min_ticks: ticks the residual must stay above the threshold before an axis is flagged.
        Slip lasts; a one-tick excursion (a jolt at a planner switch that the observer's lag model
        does not follow) does not. 2 ticks cost 1 ms of detection latency."""
        if backend not in ("float", "numpy"):
            raise CosimError(f"backend: expected 'float' or 'numpy', got {backend!r}")
        if not (isinstance(min_ticks, int) and min_ticks >= 1):
            raise CosimError(f"min_ticks: expected an integer >= 1, got {min_ticks!r}")
        self.min_ticks = min_ticks
        self.debounce = Debounce(min_ticks)
        self.backend = backend
        self.model = model if model is not None else SensorModel()
        tuning = tuning if tuning is not None else ObserverTuning()
        if mount is None:
            mount = AccelMount(r=self.model.acc_r, rpy=self.model.acc_rpy, bias_std=self.model.acc_bias_std)
        self.k_sigma = require_finite("k_sigma", k_sigma)
        if self.k_sigma <= 0.0:
            raise CosimError(f"k_sigma: expected a value > 0, got {k_sigma!r}")
        self.extra_std = require_finite("extra_std", extra_std)
        if self.extra_std < 0.0:
            raise CosimError(f"extra_std: expected a value >= 0, got {extra_std!r}")
        self.design = design if design is not None else steady_state_design(self.model, tuning)
        self.comp = AccelCompensator(mount, self.model.g)
        self._mf = _MatchedFilter(self.design)
        self.s_acc = self.model.acc_noise_std * self._mf.white_noise_gain()
        r = self.comp.r
        self._rxy2 = float(r[0] ** 2 + r[1] ** 2)
        #: Quantization bound on the residual (m/s^2): the observer's a, plus |r| times its phiddot's.
        self.quant_bound = (self.design.accel_quantization_bound(0)
                            + math.sqrt(self._rxy2) * self.design.accel_quantization_bound(2))
        self._gauss_var = self.s_acc**2 + mount.bias_std**2 + self.extra_std**2
        #: The observer's steady-state acceleration variance (x axis; y is the same): while its own
        #: variance is above this (after start-up), the excess widens the threshold.
        self._var_a_ss = float(self.design.P[0][2][2])
        # The per-tick path's constants for the compiled core (`_slip_core`): the mount, the matched
        # filter's A = AT^T, the threshold's terms; its state: the filter's errors and last input.
        comp = self.comp
        self._k = pack(_K, C=comp.C, BIAS=comp.bias, R=comp.r, A=self._mf.AT.T, GAUSS=self._gauss_var,
                       RXY2=self._rxy2, VARSS=self._var_a_ss, QUANT=self.quant_bound, KSIG=self.k_sigma)
        self._st = np.zeros(_S.size)

    def threshold(self, phidot: float = 0.0, var_phidot: float = 0.0, var_a: float | None = None) -> float:
        """No-slip bound of |residual| (m/s^2); grows with the doubt of the centripetal term and with
        the observer's own acceleration variance var_a where it exceeds its steady state (the first
        ~20 ms after start-up, when the filter has not converged yet)."""
        return _threshold(self._k, float(phidot), float(var_phidot), var_a is not None,
                          0.0 if var_a is None else float(var_a))

    def step(self, est: Estimate, f_sensor) -> SlipResult:
        """One tick: the observer's Estimate and the raw accelerometer sample (sensor frame)."""
        if self.backend == "float":
            return self._step_float(est, f_sensor)   # debounced there
        r = self._step_numpy(est, f_sensor)
        r.flags[0], r.flags[1] = self.debounce(bool(r.flags[0]), bool(r.flags[1]))
        return r

    def _step_float(self, est: Estimate, f_sensor) -> SlipResult:
        """`_step_numpy` as one compiled core on floats (`_slip_core`, cosim.jit)."""
        out = np.empty(10)
        a_local, var = est.a_local, est.var
        if type(a_local) is not np.ndarray or a_local.dtype != np.float64:
            a_local = np.asarray(a_local, dtype=float)
        if type(var) is not np.ndarray or var.dtype != np.float64:
            var = np.asarray(var, dtype=float)
        try:
            ok = _slip_core(self._k, self._st, float(f_sensor[0]), float(f_sensor[1]), float(f_sensor[2]),
                            len(f_sensor) == 3, float(est.phi), float(est.phidot), float(est.phiddot),
                            a_local, var, out)
        except (TypeError, ValueError, IndexError):
            ok = False
        if not ok:
            raise CosimError(f"f_sensor: expected three finite values, got {f_sensor!r}")
        raw0, raw1 = out[:2].tolist()
        return SlipResult(flags=np.array(self.debounce(raw0 != 0.0, raw1 != 0.0)), residual=out[2:4],
                          threshold=out[4:6], a_acc_local=out[6:8], a_acc_matched=out[8:10])

    def _step_numpy(self, est: Estimate, f_sensor) -> SlipResult:
        """The reference: the same equations on numpy vectors."""
        f = np.asarray(f_sensor, dtype=float)
        if f.shape != (3,) or not np.isfinite(f).all():
            raise CosimError(f"f_sensor: expected three finite values, got {f_sensor!r}")
        C, r = self.comp.C, self.comp.r
        fb = C @ (f - self.comp.bias)                       # body-frame specific force at the mount
        w, al = est.phidot, est.phiddot
        lever = np.array([-al * r[1] - w * w * r[0], al * r[0] - w * w * r[1]])
        c, s = math.cos(est.phi), math.sin(est.phi)
        fg = np.array([c * fb[0] - s * fb[1], s * fb[0] + c * fb[1]])   # local -> global
        mg = self._mf.step(fg)
        matched = np.array([c * mg[0] + s * mg[1], -s * mg[0] + c * mg[1]]) - lever
        residual = est.a_local - matched
        thr = self.threshold(w, float(est.var[5]), float(max(est.var[6], est.var[7])))
        return SlipResult(flags=np.abs(residual) > thr, residual=residual,
                          threshold=np.array([thr, thr]), a_acc_local=fb[:2] - lever,
                          a_acc_matched=matched)
