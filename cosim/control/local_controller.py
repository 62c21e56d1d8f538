"""Runtime local controller C: feedforward of the reference acceleration plus PID feedback on the
position error in the local frame (gains from `cosim.control.design`), then `Allocation` to voltages."""

from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.control.allocation import Allocation
from cosim.control.design import ControllerGains
from cosim.motion.kinematics import wrap_angle


@dataclass
class ControlOutput:
    err_local: list[float]     # position error (x, y local; phi)
    a_ff_local: list[float]
    u_fb_local: list[float]
    w_ref: list[float]         # reference rim speeds (m/s)
    U: list[float]             # motor voltages (V)
    tau: list[float]           # feedforward wheel torques (N m)


class LocalController:
    """Call `step` once per tick with the reference and the estimate (global frame)."""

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
        self._int = [0.0, 0.0, 0.0]

    def reset(self) -> None:
        self._int = [0.0, 0.0, 0.0]

    def step(self, ref_p, ref_v, ref_a, est_p, est_v, w_meas=None) -> ControlOutput:
        """ref_p/est_p = (x, y, phi), ref_v/est_v = (vx, vy, phidot), ref_a = (ax, ay, phiddot), global."""
        g = self.g
        phi = est_p[2]
        c, s = math.cos(phi), math.sin(phi)
        ex, ey = ref_p[0] - est_p[0], ref_p[1] - est_p[1]
        evx, evy = ref_v[0] - est_v[0], ref_v[1] - est_v[1]
        e = [c * ex + s * ey, -s * ex + c * ey, wrap_angle(ref_p[2] - est_p[2])]
        ev = [c * evx + s * evy, -s * evx + c * evy, ref_v[2] - est_v[2]]
        a_ff = [c * ref_a[0] + s * ref_a[1], -s * ref_a[0] + c * ref_a[1], ref_a[2]]
        v_ref_local = [c * ref_v[0] + s * ref_v[1], -s * ref_v[0] + c * ref_v[1], ref_v[2]]
        lim = self.integral_limit
        u_fb = [0.0] * 3
        held = list(self._int)
        for k in range(3):
            # Integral clamped in acceleration units: no windup while the wheels slip or saturate.
            i_new = max(-lim, min(lim, self._int[k] + g.ki * g.ts * e[k]))
            u_fb[k] = g.kp * e[k] + g.kd * ev[k] + i_new
            self._int[k] = i_new
        a_cmd = [a_ff[k] + u_fb[k] for k in range(3)]
        amax = self.accel_limit
        if amax > 0.0:
            norm = math.hypot(a_cmd[0], a_cmd[1])
            if norm > amax:   # scale the translation, keep its direction; hold the integral
                scale = amax / norm
                for k in range(2):
                    self._int[k] = held[k]
                    a_cmd[k] *= scale
                    u_fb[k] = a_cmd[k] - a_ff[k]
        w_ref = self.alloc.wheel_speeds(v_ref_local)
        if self.limiter is not None:
            lim = self.last_limit = self.limiter(a_cmd, w_ref)
            if lim.scale < 1.0 or lim.a_cmd[2] != a_cmd[2]:
                self._int = held   # the wheels give what they can: no windup meanwhile
                u_fb = [lim.a_cmd[k] - a_ff[k] for k in range(3)]
            a_cmd = lim.a_cmd
        U, tau, _f = self.alloc.voltages(a_cmd, w_ref, w_meas)
        return ControlOutput(e, a_ff, u_fb, w_ref, U, tau)
