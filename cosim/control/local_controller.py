"""Runtime local controller C: feedforward of the reference acceleration plus PID feedback on the
position error in the local frame (gains from `cosim.control.design`), then `Allocation` to voltages."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim.control.allocation import Allocation, voltages_dw_core, wheel_speeds_core
from cosim.control.design import ControllerGains
from cosim.control.wheel_traction import _S, WheelTraction, _limit_output, limit_core
from cosim.jit import layout, njit
from cosim.motion.kinematics import wrap_angle_jit


@dataclass
class ControlOutput:
    err_local: list[float]     # position error (x, y local; phi)
    a_ff_local: list[float]
    u_fb_local: list[float]
    w_ref: list[float]         # reference rim speeds (m/s)
    U: list[float]             # motor voltages (V)
    tau: list[float]           # feedforward wheel torques (N m)


# Output layout of `_control_core` (float64): err_local, a_ff_local, u_fb_local, w_ref, U, tau, the
# allocation's forces (3 each), then the limiter's a_cmd (3), scale, bounds (3), forces (3).
_OUT = layout("controller output", E=3, FF=3, FB=3, W=3, U=3, TAU=3, F=3, LIM=10)


@njit
def _control_core(ka, intg, kp, kd, ki, ts, ilim, amax, rp0, rp1, rp2, rv0, rv1, rv2, ra0, ra1, ra2,
                  ep0, ep1, ep2, ev0, ev1, ev2, has_w, wm0, wm1, wm2, part, ws, wn, wk, out):
    """`LocalController.step` on floats: part 0 = all of it (ws, wn, wk: the wheel method's limiter
    state, `cosim.control.wheel_traction.limit_core`, or empty arrays for none); part 1 = up to the
    limiter only (for a limiter in Python; `_control_finish` does the rest). intg: the integral;
    has_w: (wm0, wm1, wm2) are the measured rim speeds for the back-EMF, else the reference's."""
    c, s = math.cos(ep2), math.sin(ep2)
    ex, ey = rp0 - ep0, rp1 - ep1
    evx, evy = rv0 - ev0, rv1 - ev1
    e0, e1, e2 = c * ex + s * ey, -s * ex + c * ey, wrap_angle_jit(rp2 - ep2)
    v0, v1, v2 = c * evx + s * evy, -s * evx + c * evy, rv2 - ev2
    f0, f1, f2 = c * ra0 + s * ra1, -s * ra0 + c * ra1, ra2
    h0, h1, h2 = intg[0], intg[1], intg[2]   # held: the integral before this tick
    for k in range(3):
        e = e0 if k == 0 else (e1 if k == 1 else e2)
        ev = v0 if k == 0 else (v1 if k == 1 else v2)
        # Integral clamped in acceleration units: no windup while the wheels slip or saturate.
        i_new = max(-ilim, min(ilim, intg[k] + ki * ts * e))
        out[_OUT.FB + k] = kp * e + kd * ev + i_new
        intg[k] = i_new
    a0, a1, a2 = f0 + out[_OUT.FB], f1 + out[_OUT.FB + 1], f2 + out[_OUT.FB + 2]
    if amax > 0.0:
        norm = math.hypot(a0, a1)
        if norm > amax:   # scale the translation, keep its direction; hold the integral
            scale = amax / norm
            intg[0], intg[1] = h0, h1
            a0 *= scale
            a1 *= scale
            out[_OUT.FB] = a0 - f0
            out[_OUT.FB + 1] = a1 - f1
    out[_OUT.E], out[_OUT.E + 1], out[_OUT.E + 2] = e0, e1, e2
    out[_OUT.FF], out[_OUT.FF + 1], out[_OUT.FF + 2] = f0, f1, f2
    wheel_speeds_core(ka, c * rv0 + s * rv1, -s * rv0 + c * rv1, rv2, out, _OUT.W)
    # the command before the limiter, and the integral before this tick (for a limiter in Python)
    out[_OUT.LIM], out[_OUT.LIM + 1], out[_OUT.LIM + 2] = a0, a1, a2
    out[_OUT.LIM + 4], out[_OUT.LIM + 5], out[_OUT.LIM + 6] = h0, h1, h2
    if part == 1:
        return
    if ws.shape[0] > 0:
        limit_core(ws, wn, wk, ka, a0, a1, a2, out[_OUT.W], out[_OUT.W + 1], out[_OUT.W + 2], out, _OUT.LIM)
        l0, l1, l2 = out[_OUT.LIM], out[_OUT.LIM + 1], out[_OUT.LIM + 2]
        if out[_OUT.LIM + 3] < 1.0 or l2 != a2:
            intg[0], intg[1], intg[2] = h0, h1, h2   # the wheels give what they can: no windup meanwhile
            out[_OUT.FB], out[_OUT.FB + 1], out[_OUT.FB + 2] = l0 - f0, l1 - f1, l2 - f2
        a0, a1, a2 = l0, l1, l2
    d0 = d1 = d2 = 0.0
    if ws.shape[0] > 0:   # the wheel method's rim-speed loop
        d0, d1, d2 = ws[_S.DW], ws[_S.DW + 1], ws[_S.DW + 2]
    if has_w:
        voltages_dw_core(ka, a0, a1, a2, wm0, wm1, wm2, d0, d1, d2, out, _OUT.U)
    else:
        voltages_dw_core(ka, a0, a1, a2, out[_OUT.W], out[_OUT.W + 1], out[_OUT.W + 2], d0, d1, d2, out, _OUT.U)


class LocalController:
    """Call `step` once per tick with the reference and the estimate (global frame). The arithmetic
    is one compiled core (`_control_core`, cosim.jit); with the wheel method's limiter
    (`WheelTraction.limit`) the limiter runs inside it too."""

    def __init__(self, gains: ControllerGains, allocation: Allocation, integral_limit: float = 3.0,
                 accel_limit: float = 0.0):
        """accel_limit (m/s^2, 0 = none): the largest translational acceleration the controller asks
        for (feedforward + feedback, vector norm). Set to the traction limit, it keeps the feedback from
        demanding more than the tyres can give while it catches up a lag (after a push or a slip),
        which otherwise spins the wheels; the integral does not wind up while the limit acts."""
        self.g = gains
        self.alloc = allocation
        self.integral_limit = integral_limit  # m/s^2 (or rad/s^2) the integral may contribute
        self.accel_limit = accel_limit
        #: Optional per-wheel force limiter (e.g. `WheelTraction.limit`): (a_cmd_local, w_ref) ->
        #: an output with .a_cmd and .scale; the integral is held while it scales the command down.
        self.limiter = None
        self.last_limit = None
        self._intg = np.zeros(3)
        self._out = np.zeros(_OUT.size)
        self._lim_seen, self._lim_kind, self._lim_wt = None, (True, (_NONE, _NONE_I, _NONE)), None

    @property
    def _int(self) -> list:
        return self._intg.tolist()

    def reset(self) -> None:
        self._intg[:] = 0.0

    def step(self, ref_p, ref_v, ref_a, est_p, est_v, w_meas=None) -> ControlOutput:
        """ref_p/est_p = (x, y, phi), ref_v/est_v = (vx, vy, phidot), ref_a = (ax, ay, phiddot), global."""
        g, out, lim = self.g, self._out, self.limiter
        if lim is not self._lim_seen:   # the limiter's kind, worked out once per limiter set
            wt = getattr(lim, "__self__", None)
            native = lim is None or (type(wt) is WheelTraction and getattr(lim, "__func__", None) is WheelTraction.limit)
            arrays = (wt._s, wt._n, wt._k) if lim is not None and native else (_NONE, _NONE_I, _NONE)
            self._lim_seen, self._lim_kind = lim, (native, arrays)
            self._lim_wt = wt if isinstance(wt, WheelTraction) else None   # its rim-speed loop
        native, (ws, wn, wk) = self._lim_kind
        has_w = w_meas is not None
        wm = w_meas if has_w else (0.0, 0.0, 0.0)
        _control_core(self.alloc.k, self._intg, g.kp, g.kd, g.ki, g.ts, float(self.integral_limit),
                      float(self.accel_limit), float(ref_p[0]), float(ref_p[1]), float(ref_p[2]),
                      float(ref_v[0]), float(ref_v[1]), float(ref_v[2]), float(ref_a[0]), float(ref_a[1]),
                      float(ref_a[2]), float(est_p[0]), float(est_p[1]), float(est_p[2]), float(est_v[0]),
                      float(est_v[1]), float(est_v[2]), has_w, float(wm[0]), float(wm[1]), float(wm[2]),
                      0 if native else 1, ws, wn, wk, out)
        v = out.tolist()
        if native:
            if lim is not None:
                self.last_limit = _limit_output(v, _OUT.LIM)
        else:   # a limiter of the caller's own, in Python, between the two parts of the core
            a_cmd = v[_OUT.LIM:_OUT.LIM + 3]
            res = self.last_limit = lim(a_cmd, v[_OUT.W:_OUT.W + 3])
            if res.scale < 1.0 or res.a_cmd[2] != a_cmd[2]:
                self._intg[:] = v[_OUT.LIM + 4:_OUT.LIM + 7]   # the wheels give what they can: no windup
                v[_OUT.FB:_OUT.FB + 3] = [res.a_cmd[k] - v[_OUT.FF + k] for k in range(3)]
            a_cmd = res.a_cmd
            e = wm if has_w else v[_OUT.W:_OUT.W + 3]
            dw = self._lim_wt.rim_correction if self._lim_wt is not None else (0.0, 0.0, 0.0)
            voltages_dw_core(self.alloc.k, float(a_cmd[0]), float(a_cmd[1]), float(a_cmd[2]),
                             float(e[0]), float(e[1]), float(e[2]), float(dw[0]), float(dw[1]), float(dw[2]),
                             out, _OUT.U)
            v[_OUT.U:_OUT.TAU + 3] = out[_OUT.U:_OUT.TAU + 3].tolist()
        return ControlOutput(v[_OUT.E:_OUT.E + 3], v[_OUT.FF:_OUT.FF + 3], v[_OUT.FB:_OUT.FB + 3], v[_OUT.W:_OUT.W + 3],
                             v[_OUT.U:_OUT.U + 3], v[_OUT.TAU:_OUT.TAU + 3])


_NONE = np.zeros(0)
_NONE_I = np.zeros(0, dtype=np.int64)
