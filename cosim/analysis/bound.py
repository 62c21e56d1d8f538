"""The physical bound of a scenario: the minimum time to its target that friction and motors allow.

`bounds(scenario) -> Bounds` solves the move from the start pose to the scenario's first target as a
1-D time-optimal problem along the straight line, on the plant's own parameters (not the controller's):

* **Limits.** At speed v along the line, the largest driving and braking acceleration such that every
  wheel's contact force stays within its friction peak, mu_peak * mu_scale_i * N_i(a) (Burckhardt peak
  of mu.c1..c3, the surface under each wheel, the plant's load transfer through h_cog), no wheel lifts,
  and every motor gives the torque for that force plus its wheel's spin-up (U_max, I_max, back-EMF,
  gearhead efficiency: `Allocation.force_limits`). Every constraint is linear in a at a given v, so
  the limits are exact (closed form), tabulated on a 1 mm/s speed grid, and the times and distances
  of full acceleration and full braking are integrals over speed (T(v) = int dv/A, S(v) = int v dv/A).
  A floor that does not change in time is then solved exactly by the forward/backward construction:
  accelerate at the limit (up to the planner's v_max) until the braking curve, brake along it.
* **Surface events** change the limits in time. Those at or before the move starts (the target's
  time: a mu-split from t = 0) are the floor the move starts on, the **nominal** floor; later ones are
  unannounced. Three figures:

  - ``nominal_s``: the move on the nominal floor held for the whole move (no unannounced event);
  - ``prescient_s``: the minimum on the true time-varying floor, known in advance. By Pontryagin's
    principle the 1-D minimum-time control is bang-bang with a single switch, whatever the limits'
    dependence on v and t: the switching function lambda_v obeys lambda_v' = -lambda_s - lambda_v dA/dv
    with lambda_s constant, so at every zero lambda_v' = -lambda_s has the same sign and lambda_v can
    cross zero once (singular arcs would force all multipliers to zero; v = v_max is the only
    constrained arc). So the optimum is: full driving (capped at v_max) until a switch time tau,
    then full braking to rest. The stopping point grows continuously and monotonically with tau (the
    braking ODE's solutions cannot cross, so a later switch never stops earlier), so a bisection on
    tau finds the one that stops exactly at the target. It never overshoots.
  - ``causal_s``: a controller that learns each event when it happens but not before: time-optimal on
    the floor it stands on, assuming that floor stays, re-planned at each event from the state
    (position, velocity) the event finds it in. Before the first unannounced event that is the
    nominal optimum; after it the best continuation on the new floor: if it can still stop before the
    target, accelerate to the new braking curve and brake; if not, brake at the new floor's limit,
    overshoot (``overshoot_m``, the largest distance past the target: what no controller that does
    not see the event coming can avoid) and come back time-optimally (rest-to-rest along the
    opposite direction, with that direction's limits). By construction causal >= prescient (the
    causal trajectory is one feasible trajectory on the true floor), and both equal the nominal
    figure when there is no unannounced event.

  `physical_bound(scenario)` returns ``causal_s``: the figure a controller that senses the floor (and
  does not foresee it) is judged by; the sweep's `bound_s` / `ratio_to_bound` use it.
* **A move that also turns** (the first target sets phi != the start heading): the limits at every
  speed are the best over all headings of the robot (every local direction of travel: a 2 deg grid
  refined to 0.1 deg around the best), separately for driving and braking, with the yaw
  acceleration free (eliminated exactly: the projection of the feasible (a, yaw acceleration)
  polygon onto a, which is up to ~3 % wider than the zero-yaw slice: 4.97 against 4.84 m/s^2 driving
  on the default floor) and no rim speed spent on a yaw rate. That relaxes the real move (a robot
  that turns drives and brakes at one heading at a time, visits the headings in order, and its yaw
  acceleration integrates into a yaw rate and a heading it has to end at), so its minimum time is a
  **lower bound**: it is <= the straight move's bound at any fixed heading, the best heading included.
  What is not relaxed: the motors' limits are taken at the rim speeds of the translation alone (a
  yaw rate shifts the rim speeds; on the default robot the motors bind only near 3 m/s).

It assumes a force-free floor (a push is not a move to a target; the bound ignores force events). `benchmarks/bench_bound_check.py` checks the figures against an independent dynamic
programme over (position, velocity).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim.control.allocation import Allocation, AllocationParams
from cosim.config.physical import PLANT, burckhardt_peak
from cosim.errors import CosimError
from cosim.motion.kinematics import DRIVE_DIRECTIONS, t_in_matrix, t_out_matrix

DV = 1e-3   # m/s, speed grid of the limit tables
A_CAP = 20.0  # m/s^2, the largest acceleration considered (far above any friction limit)
HEADINGS = 180  # heading grid of a turning move's envelope (2 deg; refined where it is best)
T_GIVE_UP = 120.0  # s: a move that takes longer is "cannot reach"


@dataclass(frozen=True)
class Robot(AllocationParams):
    """The plant parameters the bound needs: the allocation's and the floor's (defaults: the FMUs'
    start values)."""

    h_cog: float = PLANT["h_cog"]
    c1: float = PLANT["mu.c1"]
    c2: float = PLANT["mu.c2"]
    c3: float = PLANT["mu.c3"]
    g: float = PLANT["g"]

    @property
    def peak_slip(self) -> float:
        """Slip at the peak of mu(l) = c1 (1 - exp(-c2 l)) - c3 l on l in [0, 1]."""
        return burckhardt_peak(self.c1, self.c2, self.c3)[0]

    @property
    def mu_peak(self) -> float:
        """Peak of mu(l) = c1 (1 - exp(-c2 l)) - c3 l on l in [0, 1]."""
        return burckhardt_peak(self.c1, self.c2, self.c3)[1]

    def allocation(self) -> Allocation:
        return Allocation(self)


def _check(rb: Robot) -> None:
    if not rb.mu_peak > 0.0:
        raise CosimError(f"plant.mu.c1..c3: the friction curve has no positive peak "
                         f"(c1 {rb.c1}, c2 {rb.c2}, c3 {rb.c3}): no bound")
    for name in ("m", "J_z", "r_wheel", "J_wheel", "g", "R_motor", "k_t", "gear_ratio", "U_max", "I_max"):
        if not getattr(rb, name) > 0.0:
            raise CosimError(f"bound: {name} must be > 0, got {getattr(rb, name)!r}")


# ------------------------------------------------------------------------------------------------
# Limits. _Limits is the direct statement (is this acceleration feasible? bisection on it), kept as
# the reference the closed-form tables are checked against (tests, benchmarks/bench_bound_check.py).

class _Limits:
    def __init__(self, rb: Robot, u_local):
        self.rb = rb
        self.u = u_local
        M, Mt = t_in_matrix(rb.R), t_out_matrix(rb.R).T
        self.fu = [rb.m * (Mt[i][0] * u_local[0] + Mt[i][1] * u_local[1]) for i in range(3)]  # N per m/s^2
        self.wu = [M[i][0] * u_local[0] + M[i][1] * u_local[1] for i in range(3)]           # rim per m/s
        px = [rb.R[i] * DRIVE_DIRECTIONS[i][1] for i in range(3)]
        py = [-rb.R[i] * DRIVE_DIRECTIONS[i][0] for i in range(3)]
        self.Ainv = np.linalg.inv(np.array([[1.0, 1.0, 1.0], px, py]))
        self._memo: dict = {}
        self.alloc = rb.allocation()

    def feasible(self, a: float, v: float, mu_scale) -> bool:
        """Acceleration a (signed, along u) at speed v (signed, along u) on the surface mu_scale."""
        rb = self.rb
        h, m, u = rb.h_cog, rb.m, self.u
        b = (m * rb.g, -h * m * a * u[0], -h * m * a * u[1])
        rim = [self.wu[i] * v for i in range(3)]
        lo, hi = self.alloc.force_limits(rim, headroom=1.0)
        mu = rb.mu_peak
        for i in range(3):
            N = sum(self.Ainv[i][j] * b[j] for j in range(3))
            if N < 0.0:
                return False
            f = self.fu[i] * a
            if abs(f) > mu * mu_scale[i] * N:
                return False
            # the motor also spins the wheel up: contact force + J_wheel * rim acceleration / r^2
            f_motor = f + rb.J_wheel * self.wu[i] * a / (rb.r_wheel * rb.r_wheel)
            if f_motor > hi[i] or -f_motor > lo[i]:
                return False
        return True

    def max_accel(self, v: float, mu_scale, sign: float) -> float:
        """Largest |a| (m/s^2) with sign +1 (along u) or -1 (against u) at speed v (signed) along u
        (bisection to 1e-5 m/s^2; memoized on v to 1 mm/s)."""
        key = (round(v, 3), tuple(mu_scale), sign)
        hit = self._memo.get(key)
        if hit is None:
            hit = self._memo[key] = self._max_accel(key[0], mu_scale, sign)
        return hit

    def _max_accel(self, v: float, mu_scale, sign: float) -> float:
        lo, hi = 0.0, A_CAP
        if not self.feasible(sign * 1e-6, v, mu_scale):
            return 0.0
        for _ in range(21):
            mid = 0.5 * (lo + hi)
            if self.feasible(sign * mid, v, mu_scale):
                lo = mid
            else:
                hi = mid
        return lo


class _Motor:
    """The motors' contact-force limits (Allocation.force_limits, headroom 1) as functions of the rim
    speed, tabulated once per robot on both sides of zero (the gearhead's efficiency flips there)."""

    def __init__(self, rb: Robot, w_top: float):
        alloc = rb.allocation()
        n = int(math.ceil(w_top / DV)) + 2
        self.w = np.arange(n) * DV
        self.hi_p, self.lo_p, self.hi_n, self.lo_n = (np.empty(n) for _ in range(4))
        for k in range(0, n, 3):
            ws = [float(self.w[min(k + j, n - 1)]) for j in range(3)]
            lo, hi = alloc.force_limits(ws, headroom=1.0)
            lo2, hi2 = alloc.force_limits([-w if w > 0 else -1e-12 for w in ws], headroom=1.0)
            for j in range(3):
                if k + j < n:
                    self.hi_p[k + j], self.lo_p[k + j] = hi[j], lo[j]
                    self.hi_n[k + j], self.lo_n[k + j] = hi2[j], lo2[j]

    def limits(self, rim):
        """(lo, hi) >= 0 at rim speeds `rim` (any shape)."""
        a = np.abs(rim)
        pos = rim >= 0.0
        hi = np.where(pos, np.interp(a, self.w, self.hi_p), np.interp(a, self.w, self.hi_n))
        lo = np.where(pos, np.interp(a, self.w, self.lo_p), np.interp(a, self.w, self.lo_n))
        return lo, hi


def _accel_limits(rb: Robot, motor: _Motor, u_local, v, mu_scale, yaw_free: bool = False):
    """Closed form of _Limits.max_accel on a speed array v (>= 0 along u): (driving, braking) >= 0,
    i.e. the largest a > 0 and the largest b > 0 such that +a and -b are feasible at each v.
    u_local: (2,) or (H, 2) (then the results are (H, len(v))).

    At a given v every constraint is linear in a: c a <= d. With yaw_free the yaw acceleration al is
    a second free variable (c a + c_al al <= d: the wheel forces and the wheels' spin-up of a yaw
    acceleration) and is eliminated exactly (Fourier-Motzkin: every pair of constraints with opposite
    signs of c_al gives one on a alone), so the result is the projection of the feasible (a, al)
    polygon onto a: the most a heading can give when the rotation may take any acceleration."""
    u = np.atleast_2d(np.asarray(u_local, float))                  # (H, 2)
    M, Mt = t_in_matrix(rb.R), t_out_matrix(rb.R).T
    fu = rb.m * (u @ Mt[:, :2].T)                                  # (H, 3) N per m/s^2 (wheel force)
    wu = u @ M[:, :2].T                                            # (H, 3) rim per m/s
    fr = rb.J_z * Mt[:, 2]                                         # (3,) N per rad/s^2 of yaw
    px = [rb.R[i] * DRIVE_DIRECTIONS[i][1] for i in range(3)]
    py = [-rb.R[i] * DRIVE_DIRECTIONS[i][0] for i in range(3)]
    Ainv = np.linalg.inv(np.array([[1.0, 1.0, 1.0], px, py]))
    N0 = Ainv[:, 0] * rb.m * rb.g                                  # (3,)
    Nu = -rb.h_cog * rb.m * (u @ Ainv[:, 1:].T)                    # (H, 3) N per m/s^2
    mu = rb.mu_peak * np.asarray(mu_scale, float)                  # (3,)
    rr = 1.0 / (rb.r_wheel * rb.r_wheel)
    gu = fu + rb.J_wheel * wu * rr                                 # motor force per m/s^2
    gr = fr + rb.J_wheel * M[:, 2] * rr                            # motor force per rad/s^2
    rim = wu[:, None, :] * np.asarray(v, float)[None, :, None]     # (H, V, 3)
    lo, hi = motor.limits(rim)
    shape = rim.shape

    def b(x):
        return np.broadcast_to(x[:, None, :] if np.ndim(x) == 2 else x, shape)
    # constraints (c_a, c_al, d), each (H, V, 3): friction both ways, load >= 0, motor both ways
    cons = [(b(fu - mu * Nu), fr, b(mu * N0)), (b(-fu - mu * Nu), -fr, b(mu * N0)),
            (b(-Nu), np.zeros(3), b(N0)), (b(gu), gr, hi), (b(-gu), -gr, lo)]
    if not yaw_free:
        cons = [(ca, np.zeros(3), d) for ca, _, d in cons]
    # flatten to K constraints of shape (H, V); c_al is a constant per constraint
    flat = [(ca[..., i], float(cal[i]), d[..., i]) for ca, cal, d in cons for i in range(3)]
    zero = [(ca, d) for ca, cal, d in flat if cal == 0.0]
    pos = [(ca, cal, d) for ca, cal, d in flat if cal > 0.0]
    neg = [(ca, cal, d) for ca, cal, d in flat if cal < 0.0]
    on_a = zero + [(-cq * cap + cp * caq, -cq * dp + cp * dq) for cap, cp, dp in pos for caq, cq, dq in neg]
    out = []
    for sgn in (1.0, -1.0):
        best = np.full(shape[:2], A_CAP)
        ok = np.ones(shape[:2], bool)
        for c, d in on_a:
            c = sgn * c
            up = c > 1e-15
            with np.errstate(divide="ignore", invalid="ignore"):
                r = np.where(up, d / np.where(up, c, 1.0), np.inf)
            best = np.minimum(best, r)
            # a constraint violated at a = 0+ (d < 0, or d == 0 with c > 0) leaves no acceleration
            ok &= ~((d < 0.0) | ((d <= 0.0) & up))
        out.append(np.where(ok, np.maximum(best, 0.0), 0.0))
    drive, brake = out
    if np.ndim(u_local) == 1:
        return drive[0], brake[0]
    return drive, brake


# ------------------------------------------------------------------------------------------------
# One direction of travel on one floor: full driving and full braking as integrals over speed.

class _Axis:
    """Travel along one direction (speeds >= 0 along it) on one floor that does not change.

    T_acc(v), S_acc(v): time and distance of full driving from rest to v; T_stop(v), S_stop(v): of
    full braking from v to rest (trapezoidal integrals of 1/A and v/A over the 1 mm/s grid)."""

    def __init__(self, v: np.ndarray, drive: np.ndarray, brake: np.ndarray, v_max: float):
        self.v_max = v_max
        self.v = v
        self.drive, self.brake = drive, brake
        self.T_acc, self.S_acc, self.n_acc = self._integrals(v, drive)
        self.T_stop, self.S_stop, self.n_stop = self._integrals(v, brake)
        n = min(self.n_acc, self.n_stop)
        self.n = n                                           # nodes usable by a plan
        self.G = self.S_acc[:n] + self.S_stop[:n]            # distance of drive-to-v then brake
        self.can_drive = bool(drive[0] > 0.0)
        self.can_brake = bool(brake[0] > 0.0)

    @staticmethod
    def _integrals(v, A):
        """Cumulative T and S; n = number of nodes where they are finite (up to the top speed)."""
        bad = np.nonzero(A <= 1e-9)[0]
        n = len(v) if len(bad) == 0 else int(bad[0])
        if n < 2:
            return np.zeros(1), np.zeros(1), 1
        inv = 1.0 / A[:n]
        dv = np.diff(v[:n])
        T = np.concatenate(([0.0], np.cumsum(0.5 * (inv[1:] + inv[:-1]) * dv)))
        S = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:n] * inv[1:] + v[:n - 1] * inv[:-1]) * dv)))
        return T, S, n

    # v -> T, S and back (all monotone)
    def t_acc(self, v):
        return float(np.interp(v, self.v[:self.n_acc], self.T_acc))

    def s_acc(self, v):
        return float(np.interp(v, self.v[:self.n_acc], self.S_acc))

    def t_stop(self, v):
        if v > self.v[self.n_stop - 1]:
            return math.inf
        return float(np.interp(v, self.v[:self.n_stop], self.T_stop))

    def s_stop(self, v):
        if v > self.v[self.n_stop - 1]:
            return math.inf
        return float(np.interp(v, self.v[:self.n_stop], self.S_stop))

    def v_after_acc(self, v0, dt):
        """Speed after driving at the limit for dt from v0 (capped at the top of the table)."""
        return float(np.interp(self.t_acc(v0) + dt, self.T_acc, self.v[:self.n_acc]))

    def v_after_brake(self, v0, dt):
        return float(np.interp(self.t_stop(v0) - dt, self.T_stop, self.v[:self.n_stop]))

    @property
    def v_top(self) -> float:
        """The fastest speed a plan reaches (v_max, or the last node where the motors still drive)."""
        return float(self.v[self.n - 1])

    def plan(self, e: float, v0: float):
        """Time-optimal plan from speed v0 >= 0 with e >= S_stop(v0) metres to go to rest at the target:
        [(kind, duration, v_start)], kind in "acc", "cruise", "brake"."""
        if not self.can_drive and e > self.s_stop(v0) + 1e-12:
            raise _Unreachable()
        want = e + self.s_acc(v0)            # G(v*) = S_acc(v*) + S_stop(v*) = e + S_acc(v0)
        if want >= self.G[-1]:
            vs = self.v_top
            cruise = (want - self.G[-1]) / vs if vs > 0 else math.inf
        else:
            vs = float(np.interp(want, self.G, self.v[:self.n]))
            cruise = 0.0
        vs = max(vs, v0)
        out = []
        if vs > v0:
            out.append(("acc", self.t_acc(vs) - self.t_acc(v0), v0))
        if cruise > 0.0:
            out.append(("cruise", cruise, vs))
        out.append(("brake", self.t_stop(vs), vs))
        return out

    def advance(self, kind: str, v_start: float, dt: float):
        """(speed, distance) after dt of a phase started at v_start."""
        if kind == "acc":
            v1 = self.v_after_acc(v_start, dt)
            return v1, self.s_acc(v1) - self.s_acc(v_start)
        if kind == "cruise":
            return v_start, v_start * dt
        v1 = self.v_after_brake(v_start, dt)
        return v1, self.s_stop(v_start) - self.s_stop(v1)


class _Unreachable(Exception):
    pass


# ------------------------------------------------------------------------------------------------
# A move: its axes (direction x floor), and the three figures.

def _surface_at(events, t: float):
    """mu_scale of the three wheels at time t from the scenario's surface events."""
    ms = [1.0, 1.0, 1.0]
    for ev in sorted(events, key=lambda e: e.t_ns):
        if ev.t_ns * 1e-9 > t:
            break
        if ev.kind == "surface":
            for w in ev.data.get("wheels", (1, 2, 3)):
                ms[int(w) - 1] = float(ev.data.get("mu_scale", 1.0))
    return tuple(ms)


class Move:
    """The 1-D problem of one straight move of `distance` m along local unit direction u (or, with
    turning=True, at the best heading at every instant), started at t0 on the scenario's events."""

    def __init__(self, rb: Robot, distance: float, u_local, v_max: float, events=(), t0: float = 0.0,
                 turning: bool = False):
        _check(rb)
        if not v_max > 0.0:
            raise CosimError(f"bound: planner.v_max must be > 0, got {v_max!r}")
        self.rb, self.D, self.v_max, self.t0, self.turning = rb, float(distance), float(v_max), t0, turning
        self.u = (float(u_local[0]), float(u_local[1]))
        n = int(math.ceil(self.v_max / DV))
        self.vgrid = np.minimum(np.arange(n + 1) * DV, self.v_max)
        M = t_in_matrix(rb.R)
        w_top = self.v_max * float(np.abs(M[:, :2]).sum(axis=1).max()) + 0.01
        self.motor = _Motor(rb, w_top)
        self._axes: dict = {}
        # the floor in pieces: [(t_start, mu_scale)], the first at t0 (the nominal floor)
        times = sorted({e.t_ns * 1e-9 for e in events if e.kind == "surface" and e.t_ns * 1e-9 > t0})
        self.pieces = [(t0, _surface_at(events, t0))]
        for t in times:
            ms = _surface_at(events, t)
            if ms != self.pieces[-1][1]:
                self.pieces.append((t, ms))

    @property
    def nominal_floor(self):
        return self.pieces[0][1]

    def axis(self, sign: int, floor) -> _Axis:
        key = (sign, tuple(floor))
        ax = self._axes.get(key)
        if ax is None:
            if self.turning:
                hit = self._axes.get((-sign, tuple(floor)))   # every heading: both ways are the same
                if hit is not None:
                    self._axes[key] = hit
                    return hit
                drive, brake = self._envelope(floor)
            else:
                drive, brake = _accel_limits(self.rb, self.motor, (sign * self.u[0], sign * self.u[1]),
                                             self.vgrid, floor)
            ax = self._axes[key] = _Axis(self.vgrid, drive, brake, self.v_max)
        return ax

    def _envelope(self, floor):
        """The best driving and braking limits over every heading (a turning move's relaxation):
        a 2 deg grid refined to 0.1 deg around each heading that is best at some speed, on a 10 mm/s
        speed grid interpolated to the 1 mm/s one (the limits are piecewise linear in v)."""
        vc = np.unique(np.concatenate((self.vgrid[::10], self.vgrid[-1:])))
        th = np.arange(HEADINGS) * (2.0 * math.pi / HEADINGS)

        def run(angles):
            return _accel_limits(self.rb, self.motor, np.column_stack([np.cos(angles), np.sin(angles)]),
                                 vc, floor, yaw_free=True)

        d, b = run(th)
        fine = [th[k] + np.radians(np.arange(-20, 21) * 0.1)
                for k in sorted(set(d.argmax(axis=0)) | set(b.argmax(axis=0)))[:16]]
        drive, brake = d.max(axis=0), b.max(axis=0)
        if fine:
            d2, b2 = run(np.concatenate(fine))
            drive, brake = np.maximum(drive, d2.max(axis=0)), np.maximum(brake, b2.max(axis=0))
        return np.interp(self.vgrid, vc, drive), np.interp(self.vgrid, vc, brake)

    # -- nominal: one floor, rest to rest ---------------------------------------------------------
    def rest_to_rest(self, floor, sign: int = 1, distance: float | None = None) -> float:
        D = self.D if distance is None else distance
        if not D > 0.0:
            return 0.0
        ax = self.axis(sign, floor)
        if not ax.can_drive or not ax.can_brake:
            return math.inf
        return sum(d for _, d, _ in ax.plan(D, 0.0))

    # -- causal: re-planned at each event on the floor it stands on ------------------------------
    def causal(self):
        """(time from t0 to rest at the target, largest distance past the target)."""
        t, s, v = self.t0, 0.0, 0.0          # s along +u from the start, v along +u
        over = 0.0
        for k, (t_start, floor) in enumerate(self.pieces):
            t_end = self.pieces[k + 1][0] if k + 1 < len(self.pieces) else math.inf
            budget = t_end - t
            try:
                while budget > 0.0:
                    e = self.D - s
                    if abs(e) < 1e-9 and abs(v) < 1e-9:
                        return t - self.t0, over
                    sign = (1 if v > 0 else -1) if abs(v) > 1e-12 else (1 if e > 0 else -1)
                    ax = self.axis(sign, floor)
                    es, vs = sign * e, sign * v
                    if vs < 0.0:
                        vs = 0.0
                    if es >= ax.s_stop(vs) - 1e-12:
                        phases = ax.plan(max(es, ax.s_stop(vs)), vs)
                    else:                          # cannot stop before the target: brake to rest
                        if not ax.can_brake:
                            raise _Unreachable()
                        phases = [("brake", ax.t_stop(vs), vs)]
                    for kind, dur, v_start in phases:
                        if not math.isfinite(dur):
                            raise _Unreachable()
                        step = min(dur, budget)
                        v1, ds = ax.advance(kind, v_start, step)
                        s += sign * ds
                        v = sign * v1
                        t += step
                        budget -= step
                        over = max(over, s - self.D)
                        if step < dur:
                            break
                    else:
                        if len(phases) > 1 or phases[0][0] != "brake" or abs(self.D - s) < 1e-9:
                            s, v = (self.D, 0.0) if abs(self.D - s) < 1e-6 else (s, 0.0)
                        else:
                            v = 0.0
                    if t - self.t0 > T_GIVE_UP:
                        raise _Unreachable()
            except _Unreachable:
                return math.inf, over
        return math.inf, over

    # -- prescient: full driving until tau, full braking after, tau by bisection -------------------
    def _stop_after_switch(self, tau: float):
        """(stop position, stop time) of full driving on the true floor until tau, then full braking."""
        t, s, v = self.t0, 0.0, 0.0
        k = 0
        pieces = self.pieces
        # driving until tau
        while t < tau - 1e-15:
            while k + 1 < len(pieces) and pieces[k + 1][0] <= t + 1e-15:
                k += 1
            t_end = min(tau, pieces[k + 1][0] if k + 1 < len(pieces) else math.inf)
            ax = self.axis(1, pieces[k][1])
            dt = t_end - t
            t_top = ax.t_acc(ax.v[ax.n_acc - 1]) - ax.t_acc(v) if ax.can_drive else 0.0
            if ax.can_drive and v < ax.v[ax.n_acc - 1]:
                v1, ds = ax.advance("acc", v, min(dt, t_top))
                s += ds
                rest = dt - min(dt, t_top)
                v = v1
            else:
                rest = dt
            s += v * rest                      # at the top speed (or no drive: holds its speed)
            t = t_end
        # braking to rest
        while v > 1e-12:
            while k + 1 < len(pieces) and pieces[k + 1][0] <= t + 1e-15:
                k += 1
            t_end = pieces[k + 1][0] if k + 1 < len(pieces) else math.inf
            ax = self.axis(1, pieces[k][1])
            if not ax.can_brake and not math.isfinite(t_end):
                return math.inf, math.inf
            if ax.can_brake:
                t_rest = ax.t_stop(v)
                if t + t_rest <= t_end:
                    return s + ax.s_stop(v), t + t_rest
                v1, ds = ax.advance("brake", v, t_end - t)
                s, v = s + ds, v1
            else:
                s += v * (t_end - t)
            t = t_end
            if t - self.t0 > T_GIVE_UP:
                return math.inf, math.inf
        return s, t

    def prescient(self, t_hint: float | None = None) -> float:
        if len(self.pieces) == 1:
            return self.rest_to_rest(self.nominal_floor)
        lo, hi = self.t0, self.t0 + (t_hint if t_hint and math.isfinite(t_hint) else 1.0)
        while self._stop_after_switch(hi)[0] < self.D:
            lo, hi = hi, self.t0 + 2.0 * (hi - self.t0)
            if hi - self.t0 > T_GIVE_UP:
                return math.inf
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            if self._stop_after_switch(mid)[0] < self.D:
                lo = mid
            else:
                hi = mid
            if hi - lo < 1e-10:
                break
        return self._stop_after_switch(hi)[1] - self.t0


@dataclass(frozen=True)
class Bounds:
    """The bound's figures for one scenario (s from the scenario's start, i.e. including the first
    target's time; see the module docstring):

    nominal_s:   on the floor the move starts on, held for the whole move;
    prescient_s: on the true floor, every event known in advance;
    causal_s:    learning each event when it happens (what `physical_bound` returns);
    overshoot_m: how far past the target the causal bound has to go (0 without an unannounced event);
    turning:     the move turns, so every figure is a lower bound from the best-heading envelope."""

    nominal_s: float
    prescient_s: float
    causal_s: float
    overshoot_m: float
    turning: bool = False
    unannounced_events: int = 0


def min_time(rb: Robot, distance: float, u_local, v_max: float, events=(), t0: float = 0.0) -> float:
    """Minimum time (s) to move `distance` (m) along local unit direction u from rest to rest, the
    causal figure on the events after t0 (the nominal one without events)."""
    if not distance > 0:
        return 0.0
    mv = Move(rb, distance, u_local, v_max, events, t0)
    _reachable(mv)
    return mv.causal()[0]


def _reachable(mv: Move) -> None:
    ax = mv.axis(1, mv.nominal_floor)
    if not ax.can_brake:
        raise CosimError("bound: the robot can neither drive nor brake along the way to the target")
    if not ax.can_drive:
        raise CosimError("bound: the robot cannot reach the target (no acceleration available)")


def robot_from_scenario(sc) -> Robot:
    plant = dict(sc.section("plant"))
    motor = dict(sc.section("motor"))
    kw = {}
    for k, v in plant.items():
        if k in ("m", "J_z", "r_wheel", "J_wheel", "h_cog", "g"):
            kw[k] = float(v)
        elif k in ("mu.c1", "mu.c2", "mu.c3"):
            kw[k[3:]] = float(v)
    R = [float(plant.get(f"R[{i}]", PLANT[f"R[{i}]"])) for i in (1, 2, 3)]
    kw["R"] = tuple(R)
    for k, dst in (("R", "R_motor"), ("k_t", "k_t"), ("gear_ratio", "gear_ratio"),
                   ("gear_efficiency", "gear_efficiency"), ("U_max", "U_max"), ("I_max", "I_max")):
        if k in motor:
            kw[dst] = float(motor[k])
    return Robot(**kw)


def move_from_scenario(sc) -> tuple[Move | None, float]:
    """(the scenario's Move, the first target's time); Move is None for a target at the start."""
    robot = sc.section("robot")
    x0, y0, phi0 = (float(robot.get(k, 0.0)) for k in ("x0", "y0", "phi0"))
    targets = [e for e in sc.events if e.kind == "target"]
    if not targets:
        raise CosimError(f"bound: scenario {sc.name} sets no target")
    ev = targets[0]
    t_ev = ev.t_ns * 1e-9
    tx, ty = float(ev.data.get("x", x0)), float(ev.data.get("y", y0))
    phi = float(ev.data.get("phi", phi0))
    turn = math.remainder(phi - phi0, 2.0 * math.pi)
    turning = abs(turn) > 1e-6
    dx, dy = tx - x0, ty - y0
    L = math.hypot(dx, dy)
    c, s = math.cos(phi0), math.sin(phi0)
    u = ((c * dx + s * dy) / L, (-s * dx + c * dy) / L) if L > 0 else (1.0, 0.0)
    v_max = float(sc.section("planner").get("v_max", 2.0))
    if not L > 0:
        return None, t_ev
    return Move(robot_from_scenario(sc), L, u, v_max, sc.events, t_ev, turning=turning), t_ev


def _scenario_key(sc) -> str:
    import json

    d = sc.to_dict()
    for k in ("seed", "name", "description", "duration"):
        d.pop(k, None)
    d["events"] = [e for e in d["events"] if "target" in e or "surface" in e]
    return json.dumps(d, sort_keys=True, default=str)


def bounds(sc) -> Bounds:
    """The bound's figures for a scenario (nominal, prescient, causal, the causal overshoot)."""
    return _bounds_cached(_scenario_key(sc), sc)


_memo: dict[str, Bounds] = {}


def _bounds_cached(key: str, sc) -> Bounds:
    hit = _memo.get(key)
    if hit is None:
        hit = _bounds(sc)
        if len(_memo) > 256:
            _memo.clear()
        _memo[key] = hit
    return hit


def _bounds(sc) -> Bounds:
    mv, t_ev = move_from_scenario(sc)
    if mv is None:
        return Bounds(t_ev, t_ev, t_ev, 0.0)
    _reachable(mv)
    nominal = mv.rest_to_rest(mv.nominal_floor)
    if len(mv.pieces) == 1:
        t = float(t_ev + nominal)
        return Bounds(t, t, t, 0.0, mv.turning, 0)
    causal, over = mv.causal()
    prescient = mv.prescient(t_hint=causal)
    # the causal trajectory is feasible on the true floor, so prescient <= causal; min() only drops
    # the bisection's rounding (1e-10 s)
    prescient = min(prescient, causal)
    return Bounds(float(t_ev + nominal), float(t_ev + prescient), float(t_ev + causal), float(max(0.0, over)), mv.turning,
                  len(mv.pieces) - 1)


def physical_bound(sc) -> float:
    """Minimum time (s) from the scenario's start to its first target: the **causal** figure of
    `bounds` (the nominal one when the floor does not change after the move starts)."""
    return bounds(sc).causal_s


def oracle_overrides(sc) -> list[str]:
    """The oracle: the wheel method on ground truth (estimator.kind = "truth"), its slip target just
    under the tyre peak, the true peak friction as its prior, and no planning margin."""
    rb = robot_from_scenario(sc)
    return ['estimator.kind="truth"', "traction.enabled=true", 'traction.method="wheel"',
            f"traction.slip_target={0.9 * rb.peak_slip:.4f}", f"traction.slip_flag={min(1.0, 1.5 * rb.peak_slip):.4f}",
            f"traction.mu_prior={0.97 * rb.mu_peak:.4f}", "traction.plan_margin=0.95"]


def oracle_run(sc):
    """Run the oracle on the real FMUs; returns its Summary (time to target, given back, ...)."""
    from cosim.master import Simulation
    from cosim.config.scenario import apply_overrides

    return Simulation(apply_overrides(sc, oracle_overrides(sc)), None).run()
