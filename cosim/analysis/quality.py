"""Quality of a run's motion, tracked per tick from ground truth (for the summary and benchmarks, never
for control): overshoot past the target, lateral deviation from the straight line to it, heading
error, peak wheel slip after the start, the longest spin or lock, and the ground given back (e.g. to a
push).

A spin or lock is a stretch of ticks in which some wheel's |unified slip| stays above `SPIN_SLIP`; it
is judged from 50 ms after the start and after every change of the floor (a wheel meets a new surface
and needs a moment to take it up), as issue 17 defines "no wheel spins or locks".

Per target (a scenario event may set a new one), distances are measured along and across the line
from where the robot was when the target was set to the target."""

from __future__ import annotations

import math

from cosim.motion.kinematics import wrap_angle

#: Slip at the very start is the wheels taking up the first torque; judged from this time on.
SLIP_FROM_NS = 50_000_000
#: |unified slip| above this is a spinning (driving) or locked (braking) wheel: past every tyre peak.
SPIN_SLIP = 0.5


class MotionQuality:
    __slots__ = ("overshoot_m", "max_lateral_m", "heading_excursion_rad", "peak_slip", "given_back_m",
                 "longest_spin_s", "_target", "_p0", "_u", "_L", "_s_max", "_judge_from", "_spin_since")

    def __init__(self):
        self.overshoot_m = 0.0
        self.max_lateral_m = 0.0
        self.heading_excursion_rad = 0.0
        self.peak_slip = 0.0
        self.given_back_m = 0.0
        self._target = None
        self._p0 = (0.0, 0.0)
        self._u = None
        self._L = 0.0
        self._s_max = 0.0
        self.longest_spin_s = 0.0
        self._judge_from = SLIP_FROM_NS
        self._spin_since = None

    def surface_changed(self, t_ns: int) -> None:
        """The floor under a wheel changed at t_ns: spins are judged again from 50 ms later."""
        self._judge_from = t_ns + SLIP_FROM_NS
        self._spin_since = None

    def update(self, t_ns: int, x: float, y: float, phi: float, target_xy, phi_ref: float, slip) -> None:
        if target_xy != self._target:
            self._target, self._p0 = target_xy, (x, y)
            dx, dy = target_xy[0] - x, target_xy[1] - y
            self._L = math.hypot(dx, dy)
            self._u = (dx / self._L, dy / self._L) if self._L > 1e-9 else None
            self._s_max = 0.0
        if self._u is not None:
            ux, uy = self._u
            rx, ry = x - self._p0[0], y - self._p0[1]
            s = rx * ux + ry * uy
            if s - self._L > self.overshoot_m:
                self.overshoot_m = s - self._L
            lat = abs(rx * uy - ry * ux)
            if lat > self.max_lateral_m:
                self.max_lateral_m = lat
            if s > self._s_max:
                self._s_max = s
            elif self._s_max - s > self.given_back_m:
                self.given_back_m = self._s_max - s
        e = abs(wrap_angle(phi - phi_ref))
        if e > self.heading_excursion_rad:
            self.heading_excursion_rad = e
        if t_ns >= SLIP_FROM_NS:
            m = max(abs(slip[0]), abs(slip[1]), abs(slip[2]))
            if m > self.peak_slip:
                self.peak_slip = m
        if t_ns >= self._judge_from and max(abs(slip[0]), abs(slip[1]), abs(slip[2])) > SPIN_SLIP:
            if self._spin_since is None:
                self._spin_since = t_ns
            d = (t_ns - self._spin_since) * 1e-9 + 1e-3   # a tick counts as one ms
            if d > self.longest_spin_s:
                self.longest_spin_s = d
        else:
            self._spin_since = None
