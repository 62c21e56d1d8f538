"""Per-wheel traction control ("wheel" method): slip control on each wheel, a friction estimate, a
force-limited allocation that keeps heading and lateral motion, and friction-aware planner limits.

Why not the report's method: its safety factor scales a_max only, so the feedforward and the feedback
keep spinning a wheel that has lost grip (a ~50 Hz grip/spin limit cycle), and a_max saw-tooths. Here
the limit acts where the slip is, on each wheel's contact force, every tick:

  * friction estimate mu_i per wheel: the friction coefficient the wheel transmits at the slip target.
    It is a slip controller's state (ASR/ABS-like, PI on the slip error): while wheel i is at its
    limit or slips beyond the target, mu_i += ki (slip_target - slip_i) dt; otherwise it drifts back
    to mu_prior at `recover_rate` (grip that returns after a wet patch is found again).
  * force limit f_lim_i = (mu_i - kp max(0, slip_i - slip_target)) N_i: the proportional cut acts at
    once on a wheel that spins up; N_i from the software's load model (m, g, R, h_cog) and the
    accelerometer (load transfer). The motor's own limit at the wheel's speed (U_max, I_max, back-EMF)
    is added, so the amplifier never saturates one wheel alone.
  * re-allocation: the commanded acceleration is split into the wheel forces for the rotation and for
    the translation; the translation is scaled by the largest s in [0, 1] that keeps every wheel
    within its limits (the rotation first, if even it does not fit). One wheel at its limit thus
    lowers the others in proportion: the direction of travel and the heading stay controlled, the
    robot only accelerates less. The controller holds its integral while s < 1 (no windup).
  * planner limits: the acceleration the three wheels can transmit along the direction of travel,
    both ways (driving and braking), from mu_i and the load transfer, times `plan_margin`, replaces
    the scenario's a_max whenever it is lower: the planner brakes from what the floor gives.

slip_i here is the slip in the direction of the wheel's force (positive: spinning while driving or
locking while braking), from the fused observer (`observers.fused`), never from ground truth.
Plain floats per tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from cosim.control.allocation import Allocation
from cosim.errors import CosimError, require_finite
from cosim.motion.kinematics import DRIVE_DIRECTIONS


#: A wheel whose force uses this share of its friction estimate is pushing hard enough to learn from.
PROBE_USAGE = 0.7
#: Ticks a wheel must deliver its friction limit, below the slip target, before the estimate rises.
EVIDENCE_TICKS = 20


@dataclass(frozen=True)
class WheelTractionParams:
    """Settable as traction.<name> with traction.method = "wheel"."""

    slip_target: float = 0.10     # below the tyre peak (~0.17 on the default carpet): 95 % of its grip
    slip_flag: float = 0.20       # slip reported as an episode (flags, /traction), above the target
    kp: float = 3.0               # friction cut per unit slip above the target
    ki: float = 30.0              # 1/s per unit slip error: the friction estimate's integral gain
    mu_prior: float = 0.8         # friction assumed before anything is learnt (design.md 7)
    mu_min: float = 0.15          # floor of the estimate and of every force limit: a wheel never
                                  # loses all authority to one bad slip estimate
    mu_max: float = 1.5           # the estimate never rises above this
    recover_rate: float = 1.0     # 1/s: the fastest the friction estimate rises (probing while a
                                  # wheel pushes hard below the slip target)
    plan_release: float = 0.5     # 1/s: the planner's friction follows a fall at once, a rise at this
                                  # rate (braking is planned on grip the floor has shown lately)
    plan_margin: float = 0.90     # planner a_max = margin x the transmissible acceleration (the
                                  # reference stays reachable, so the feedback does not pile up)
    h_cog: float = 0.20           # m, the software's centre of mass height for the load transfer: the
                                  # top of the robot's range, as under-estimating it unloads a wheel
                                  # the planner counted on (overshoot), over-estimating costs time

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise CosimError(f"traction.{f.name}: expected a number, got {v!r}")
            require_finite(f"traction.{f.name}", v)
        if not 0.0 < self.slip_target < 0.5:
            raise CosimError(f"traction.slip_target: must be in (0, 0.5), got {self.slip_target!r}")
        if not self.slip_target < self.slip_flag <= 1.0:
            raise CosimError(f"traction.slip_flag: must be in (slip_target, 1], got {self.slip_flag!r}")
        for name in ("kp", "ki", "recover_rate", "h_cog"):
            if getattr(self, name) < 0:
                raise CosimError(f"traction.{name}: must be >= 0, got {getattr(self, name)!r}")
        if not 0.0 < self.mu_min <= self.mu_prior <= self.mu_max <= 3.0:
            raise CosimError("traction.mu_min, mu_prior, mu_max: need 0 < mu_min <= mu_prior <= mu_max <= 3, "
                             f"got {self.mu_min!r}, {self.mu_prior!r}, {self.mu_max!r}")
        if not 0.0 < self.plan_margin <= 1.5:
            raise CosimError(f"traction.plan_margin: must be in (0, 1.5], got {self.plan_margin!r}")

    @classmethod
    def from_section(cls, section: dict) -> "WheelTractionParams":
        known = {f.name for f in fields(cls)}
        for k in section:
            if k not in known:
                raise CosimError(f"traction.{k}: not an option of the wheel method (known: {', '.join(sorted(known))})")
        return cls(**section)


@dataclass(slots=True)
class WheelTractionOutput:
    a_cmd: list          # limited local acceleration command (ax, ay, phiddot)
    scale: float         # translation scale s in [0, 1] (1: no limit active)
    f_lim: list          # N, per wheel contact-force limit this tick, in the direction of its force
    f: list              # N, per wheel contact force commanded after the limit


class WheelTraction:
    """State and per-tick work of the wheel method. Order in a tick: `update(slip, a_local)` with the
    fused observer's slips, then `planner_a_max(...)`, then `limit(a_cmd_local, rim_ref)` in the
    controller before the allocation."""

    def __init__(self, p: WheelTractionParams, alloc: Allocation, g: float = 9.81, dt: float = 1e-3):
        self.p, self.alloc, self.dt = p, alloc, dt
        ap = alloc.p
        self.m, self.g = ap.m, g
        self.mu = [p.mu_prior] * 3
        self.mu_plan = [p.mu_prior] * 3
        self.slip_e = [0.0, 0.0, 0.0]
        self.N = [ap.m * g / 3.0] * 3
        self._engaged = [False, False, False]
        self._at_limit = [False, False, False]
        self._engaged_ticks = [0, 0, 0]
        self._force_prev = [0.0, 0.0, 0.0]
        self._a_plan = math.inf
        self._sign = [0.0, 0.0, 0.0]
        self._f_lim = [0.0, 0.0, 0.0]
        self._d = tuple((float(a), float(b)) for a, b in DRIVE_DIRECTIONS)
        # Load model: [1 1 1; p_x; p_y] N = [m g; -h m ax; -h m ay], p_i the wheel positions
        # (p_ix, p_iy) = (R_i d_iy, -R_i d_ix) (as in the plant's moment balance, design.md 4).
        R = ap.R
        px = [R[i] * self._d[i][1] for i in range(3)]
        py = [-R[i] * self._d[i][0] for i in range(3)]
        A = [[1.0, 1.0, 1.0], px, py]
        self._Ainv = _inv3(A)
        # Contact forces per unit local acceleration (translation) and per unit phiddot.
        Mt = alloc.MinvT
        self._ft = [(ap.m * Mt[i][0], ap.m * Mt[i][1]) for i in range(3)]
        self._fr = [ap.J_z * Mt[i][2] for i in range(3)]
        self.flags = [False, False, False]
        self.mu_used = [0.0, 0.0, 0.0]
        self._flag_run = [0, 0, 0]

    # -- loads and friction ------------------------------------------------------------------------
    def loads(self, ax_l: float, ay_l: float) -> list[float]:
        h, m = self.p.h_cog, self.m
        b = (m * self.g, -h * m * ax_l, -h * m * ay_l)
        Ai = self._Ainv
        return [max(0.0, Ai[i][0] * b[0] + Ai[i][1] * b[1] + Ai[i][2] * b[2]) for i in range(3)]

    def update(self, slip, a_local, force) -> None:
        """Per tick, before the planner: slips from the fused observer, the measured local
        acceleration (for the loads), the contact forces the wheels delivered (from the motor
        currents: a wheel the motor cannot drive to its limit shows no grip, only its limit).
        Updates the friction estimates and this tick's force limits."""
        p, dt = self.p, self.dt
        self.N = N = self.loads(float(a_local[0]), float(a_local[1]))
        lt = p.slip_target
        for i in range(3):
            self.mu_used[i] = abs(force[i]) / N[i] if N[i] > 0.0 else 0.0
            # at the friction limit: the force delivered reached last tick's friction bound
            at = self._at_limit[i] and abs(force[i]) >= 0.95 * self._f_lim[i]
            # evidence only from a force held in one direction (not a command that flips)
            same = force[i] * self._force_prev[i] > 0.0
            self._engaged_ticks[i] = self._engaged_ticks[i] + 1 if (at and same) else 0
            self._force_prev[i] = force[i]
            self._engaged[i] = at
            sg = self._sign[i]
            lam = slip[i] * sg if sg != 0.0 else abs(slip[i])
            self.slip_e[i] = lam
            mu = self.mu[i]
            if lam > lt:       # past the target: the floor gives less than this
                mu += p.ki * (lt - lam) * dt
            elif self._engaged_ticks[i] >= EVIDENCE_TICKS and lam < 0.5 * lt:
                # held at its limit for a while and clearly below the target: the floor gives more;
                # trusted slowly (no faster than recover_rate: the planner's braking depends on it).
                # Near the target is no evidence: a motor that cannot quite deliver looks the same.
                mu += min(p.ki * (0.5 * lt - lam), p.recover_rate) * dt
            elif mu < p.mu_prior and self.mu_used[i] >= PROBE_USAGE * mu and lam < 0.5 * lt:
                # pushing hard and still below the slip target: probe back up toward the prior
                # (after a wet patch the grip is found again); above the prior only with evidence
                mu = min(p.mu_prior, mu + p.recover_rate * dt)
            # else: no evidence (cruising, standing): the estimate is kept, not forgotten
            mu = min(p.mu_max, max(p.mu_min, mu))
            self.mu[i] = mu
            self.mu_plan[i] = min(mu, self.mu_plan[i] + p.plan_release * dt)
            cut = p.kp * (lam - lt) if lam > lt else 0.0
            self._f_lim[i] = max(p.mu_min, mu - cut) * N[i]
            # episode flags, debounced over 2 ticks like the other slip sources
            self._flag_run[i] = self._flag_run[i] + 1 if abs(slip[i]) > p.slip_flag else 0
            self.flags[i] = self._flag_run[i] >= 2

    def available_accel(self, ux: float, uy: float) -> float:
        """Largest acceleration (m/s^2) along the local unit direction (ux, uy) that every wheel can
        transmit with its planning friction (`mu_plan`), loads shifted by that acceleration."""
        Ai, h, m, g = self._Ainv, self.p.h_cog, self.m, self.g
        best = math.inf
        for i in range(3):
            f = abs(self._ft[i][0] * ux + self._ft[i][1] * uy)
            n0 = Ai[i][0] * m * g
            dn = -h * m * (Ai[i][1] * ux + Ai[i][2] * uy)   # dN_i per m/s^2 along u
            mu = self.mu_plan[i]
            den = f - mu * dn
            if den > 1e-9:
                best = min(best, mu * n0 / den)
        return best

    def planner_a_max(self, a_max: float, dir_global, phi: float, braking: bool = False) -> float:
        """The planner's a_max: the scenario's, or the floor's (both ways along the direction of
        travel, times plan_margin) if that is lower. While the reference brakes the floor's limit
        may fall but not rise: a braking plan made with one a_max and finished with a larger one
        makes the report's planner chatter between braking and driving."""
        gx, gy = dir_global
        n = math.hypot(gx, gy)
        if n < 1e-9:
            return a_max
        c, s = math.cos(phi), math.sin(phi)
        ux, uy = (c * gx + s * gy) / n, (-s * gx + c * gy) / n
        a = min(self.available_accel(ux, uy), self.available_accel(-ux, -uy)) * self.p.plan_margin
        if braking:
            a = min(a, self._a_plan)
        self._a_plan = a
        return min(a_max, a)

    # -- force-limited allocation ------------------------------------------------------------------
    def limit(self, a_cmd, rim_ref) -> WheelTractionOutput:
        """Scale the commanded local acceleration (ax, ay, phiddot) so that no wheel's contact force
        exceeds its friction or motor limit: rotation first, then the largest translation scale."""
        lo, hi = self.alloc.force_limits(rim_ref)
        fl = self._f_lim
        up = [min(fl[i], hi[i]) for i in range(3)]
        dn = [min(fl[i], lo[i]) for i in range(3)]
        ax, ay, al = a_cmd
        ft = [self._ft[i][0] * ax + self._ft[i][1] * ay for i in range(3)]
        fr = [self._fr[i] * al for i in range(3)]
        sr = _max_scale([0.0] * 3, fr, up, dn)
        fr = [v * sr for v in fr]
        s = _max_scale(fr, ft, up, dn)
        f = [fr[i] + s * ft[i] for i in range(3)]
        for i in range(3):
            self._sign[i] = 1.0 if f[i] > 1e-6 else (-1.0 if f[i] < -1e-6 else 0.0)
            bound = up[i] if f[i] >= 0.0 else dn[i]
            # commanded to the friction limit (not the motor's): then the slip tells about the floor
            self._at_limit[i] = abs(f[i]) >= 0.98 * bound and (s < 1.0 or sr < 1.0) and bound >= 0.999 * fl[i]
        bounds = [up[i] if f[i] >= 0.0 else dn[i] for i in range(3)]   # in the direction of the force
        return WheelTractionOutput([s * ax, s * ay, sr * al], s, bounds, f)


def _max_scale(base, add, up, dn) -> float:
    """Largest s in [0, 1] with -dn_i <= base_i + s add_i <= up_i for every i (0 if base violates)."""
    s = 1.0
    for i in range(3):
        b, a = base[i], add[i]
        if a > 1e-12:
            s = min(s, (up[i] - b) / a)
        elif a < -1e-12:
            s = min(s, (-dn[i] - b) / a)
    return max(0.0, s)


def _inv3(A):
    (a, b, c), (d, e, f), (g, h, i) = A
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if abs(det) < 1e-12:
        raise CosimError("traction: the wheel positions give a singular load balance")
    return [[(e * i - f * h) / det, (c * h - b * i) / det, (b * f - c * e) / det],
            [(f * g - d * i) / det, (a * i - c * g) / det, (c * d - a * f) / det],
            [(d * h - e * g) / det, (b * g - a * h) / det, (a * e - b * d) / det]]
