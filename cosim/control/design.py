"""Design of the local controller C with python-control, and the figures that document it.

Structure (computed-torque): the controller outputs a local acceleration command per axis
(x, y, phi), a_cmd = a_ff + Kp e + Ki sum(e) Ts + Kd e_v, where e = p_ref - p_est and e_v is the velocity
error with the velocity taken as an N-tick finite difference of the encoder position. `cosim.control.
allocation` turns a_cmd into wheel torques and motor voltages through the model's own parameters, so
the loop each axis sees is, to first order, the double integrator 1/s^2 behind the motor's electrical
lag L/R, sampled with a zero-order hold at Ts = 1 ms (the master applies the voltage over the next
step; motors are stepped before the plant, so no extra step of delay).

The design places a PD pair at natural frequency wn = 2 pi f_n with damping zeta (Kp = wn^2,
Kd = 2 zeta wn), and an integral term Ki = ki_ratio * wn * Kp for steady forces (an opponent pushing).
`design()` evaluates the discrete loop L(z) = C(z) P(z) and returns gains, margins and bandwidth.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass

import numpy as np

from cosim.config.physical import MOTOR


@dataclass(frozen=True)
class ControllerGains:
    kp: float          # 1/s^2  (acceleration per metre, or per radian)
    ki: float          # 1/s^3
    kd: float          # 1/s
    velocity_window: int  # ticks of the finite difference that gives the velocity
    ts: float = 1e-3


@dataclass(frozen=True)
class ControllerDesign:
    gains: ControllerGains
    gain_margin_db: float            # how much the loop gain may grow before instability
    gain_reduction_margin_db: float  # how much it may shrink (negative): the integral + 1/s^2 make the
                                     # loop conditionally stable, so too low a gain is unstable too
    phase_margin_deg: float
    crossover_hz: float
    bandwidth_hz: float      # closed-loop -3 dB of T = L / (1 + L)
    closed_loop_stable: bool
    natural_frequency_hz: float
    zeta: float

    def summary(self) -> str:
        g = self.gains
        return (f"local controller: Kp {g.kp:.1f} 1/s^2, Ki {g.ki:.1f} 1/s^3, Kd {g.kd:.2f} 1/s, "
                f"velocity window {g.velocity_window} ms; crossover {self.crossover_hz:.1f} Hz, "
                f"closed-loop bandwidth {self.bandwidth_hz:.1f} Hz, gain margin {self.gain_margin_db:.1f} dB "
                f"(reduction {self.gain_reduction_margin_db:.1f} dB), "
                f"phase margin {self.phase_margin_deg:.1f} deg")


def loop_transfer(gains: ControllerGains, tau_e: float):
    """L(z) = C(z) P(z) of one axis, as python-control discrete transfer functions (C, P)."""
    import control as ct

    ts = gains.ts
    s = ct.tf("s")
    plant = ct.c2d(1 / (s**2 * (tau_e * s + 1)), ts, "zoh")
    z = ct.tf([1, 0], [1], ts)
    n = gains.velocity_window
    ctrl = gains.kp + gains.ki * ts * z / (z - 1) + gains.kd * (1 - z ** (-n)) / (n * ts)
    return ctrl, plant


# Cached per process: a pure function of numbers returning a frozen dataclass, and its margins cost
# ~0.15 s, as much as a 1 s run without log, for every Simulation of a sweep with the same gains.
@functools.lru_cache(maxsize=64)
def design(natural_frequency_hz: float = 5.0, zeta: float = 0.8, ki_ratio: float = 0.2,
           velocity_window: int = 4, tau_e: float = MOTOR["L"] / MOTOR["R"], ts: float = 1e-3) -> ControllerDesign:
    """Gains for the given natural frequency and damping, with the discrete loop's margins.
    Cached (the result is frozen): the margins cost ~0.25 s, and every run of a process designs the
    same controller. Kept on disk too (cosim.results_cache): a later run does not import python-control."""
    from cosim.results_cache import cached, key_of

    args = (natural_frequency_hz, zeta, ki_ratio, velocity_window, tau_e, ts)
    return cached("controller-design", key_of(*args), lambda: _design(*args))


def _design(natural_frequency_hz, zeta, ki_ratio, velocity_window, tau_e, ts) -> ControllerDesign:
    import control as ct

    if not (0 < natural_frequency_hz < 0.5 / ts / 4):
        raise ValueError(f"control.natural_frequency_hz: must be in (0, {0.125 / ts:g}) Hz, got {natural_frequency_hz}")
    if not 0 < zeta <= 2 or ki_ratio < 0 or velocity_window < 1:
        raise ValueError(f"control: invalid zeta={zeta}, ki_ratio={ki_ratio} or velocity_window={velocity_window}")
    wn = 2 * math.pi * natural_frequency_hz
    kp = wn**2
    gains = ControllerGains(kp=kp, ki=ki_ratio * wn * kp, kd=2 * zeta * wn,
                            velocity_window=int(velocity_window), ts=ts)
    ctrl, plant = loop_transfer(gains, tau_e)
    loop = ctrl * plant
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # python-control notes its fallback to the frd method
        gms, pms, _sms, _wpc, wgc, _wms = ct.stability_margins(loop, returnall=True)
    gms_db = 20 * np.log10(np.asarray(gms, dtype=float))
    upper = gms_db[gms_db > 0]
    lower = gms_db[gms_db < 0]
    pm = float(np.min(pms)) if len(pms) else float("inf")
    wcp = float(np.max(wgc)) if len(wgc) else float("nan")
    closed = ct.feedback(loop, 1)
    stable = bool(np.all(np.abs(ct.poles(closed)) < 1.0))
    # -3 dB bandwidth from the frequency response below Nyquist (python-control's bandwidth() needs
    # a monotonic drop, which a loop with integral action and resonance need not have).
    w = np.logspace(-1, math.log10(0.99 * math.pi / ts), 4000)
    mag = np.abs(ct.frequency_response(closed, w).complex).ravel()
    below = np.nonzero(mag < 10 ** (-3 / 20))[0]
    bw = float(w[below[0]]) if below.size else float("inf")
    return ControllerDesign(gains, float(upper.min()) if upper.size else float("inf"),
                            float(lower.max()) if lower.size else float("-inf"),
                            pm, wcp / (2 * math.pi), bw / (2 * math.pi), stable,
                            natural_frequency_hz, zeta)
