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
Per tick: compiled kernels (cosim.jit) on the state arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim.control.allocation import Allocation, force_limits_core
from cosim.config.fields import setting, validate
from cosim.errors import CosimError
from cosim.jit import layout, njit, pack
from cosim.motion.kinematics import DRIVE_DIRECTIONS


#: A wheel whose force uses this share of its friction estimate is pushing hard enough to learn from.
PROBE_USAGE = 0.7
#: Ticks a wheel must deliver its friction limit, below the slip target, before the estimate rises.
EVIDENCE_TICKS = 20
#: The friction estimates (traction.estimate).
ESTIMATES = ("measured", "pi", "pushed-pi")
#: "measured": above BAND_HI x the slip target a wheel is past its peak (|F| / N is its sliding
#: friction, not the floor's best).
BAND_HI = 2.0
#: "measured": probe up only below this x the target (near it, the limit is right: a probe there
#: would hold the slip at the target by probing and cutting in turn, a limit above the floor's)
PROBE_BELOW = 0.8
#: A wheel is pushed when commanded at least this share of its friction limit (before the cut).
PUSHED = 0.5
#: s, the measured estimate's time constant (the force and slip are 4 ms filtered already).
MEASURE_TAU = 0.02
#: Ticks a wheel's own friction evidence stays fresh for the shared floor (traction.share_floor).
FRESH_TICKS = 500


@dataclass(frozen=True)
class WheelTractionParams:
    """Settable as traction.<name> with traction.method = "wheel". Each field declares its unit, range
    and doc (cosim.config.fields.setting: read, checked and listed by `cosim config traction` from
    these); the checks between fields are in __post_init__. The comments say why a default is what it
    is and what an option did on the robustness grid (issue 17)."""

    slip_target: float = setting(0.10, gt=0, lt=0.5, doc="slip the wheels are held at: below the tyre peak "
                                 "(~0.17 on the default carpet), 95 % of its grip")
    slip_flag: float = setting(0.20, gt=0, le=1, doc="slip reported as an episode (flags, /traction); "
                               "above slip_target")
    kp: float = setting(3.0, ge=0, doc="friction cut per unit slip above the target")
    ki: float = setting(30.0, "1/s", ge=0, doc="the friction estimate's integral gain per unit slip error")
    mu_prior: float = setting(0.8, gt=0, le=3, doc="friction assumed before anything is learnt (design.md 7)")
    # mu_min: 0.15 until issue 17, above the sliding friction of a 0.4 floor, so a spinning wheel
    # there was still driven harder than the floor could hold
    mu_min: float = setting(0.05, gt=0, le=3, doc="floor of the estimate and of every force limit (a wheel "
                            "never loses all authority to one bad slip estimate)")
    mu_max: float = setting(1.5, gt=0, le=3, doc="the estimate never rises above this")
    recover_rate: float = setting(1.0, "1/s", ge=0, doc="the estimate's rise while a wheel pushes at its "
                                  "limit below the slip target (\"measured\": up to 4x, the further below the faster)")
    plan_release: float = setting(0.5, "1/s", ge=0, doc="the planner's friction follows a fall at once, a "
                                  "rise at this rate (braking planned on grip the floor has shown lately)")
    plan_margin: float = setting(0.90, gt=0, le=1.5, doc="planner a_max = margin x the transmissible "
                                 "acceleration (the reference stays reachable)")
    # h_cog: under-estimating it unloads a wheel the planner counted on (overshoot), over-estimating
    # costs time
    h_cog: float = setting(0.20, "m", ge=0, doc="the software's centre of mass height for the load "
                           "transfer: the top of the robot's range")
    recovery_tau: float = setting(0.01, "s", ge=0, doc="the rim-speed loop: a wheel past its slip target "
                                  "has its rim driven back to the target's speed with this time constant (0: off)")
    estimate: str = setting("pushed-pi", choices=ESTIMATES, doc="the friction estimate: \"pushed-pi\" (the "
                            "slip controller's integral, learning only from a wheel that pushes), \"pi\" (from "
                            "every wheel, before issue 17), \"measured\" (|F|/N past the target)")
    brake_hold: bool = setting(True, doc="while the reference brakes, keep the a_max the braking was planned "
                               "with as long as the wheels can give it (false: margin x what they give)")
    share_floor: bool = setting(True, doc="a wheel with no recent evidence of its own plans with the lowest "
                                "friction a wheel measured lately, if lower (false: each its own)")
    # h_cog_min: a friction learnt through the load model with h_cog is biased by the true height's
    # load transfer, and the bias reverses when the acceleration does (a wheel unloaded while driving
    # is loaded while braking): the planner's limits are the lower of h_cog's and h_cog_min's
    h_cog_min: float = setting(-1.0, "m", ge=-1, doc="the lowest centre of mass height the robot may have "
                               "(-1: off, h_cog); the braking limit then holds for any height in the range")
    # drive_margin >= 1 holds the driving wheels at their limit, so the estimate learns the grip of a
    # better floor (evidence below the slip target)
    drive_margin: float = setting(0.0, ge=0, le=1.5, doc="the accelerating phases' limit, drive_margin x "
                                  "what the wheels transmit driving; the planner brakes with the braking one (0: off)")
    # spin_pushed: a wheel on a far worse floor than its estimate spins with a small share of a limit
    # that is too high, and was never taken as evidence
    spin_pushed: float = setting(0.3, ge=0, doc="a wheel slipping past this in the direction of its force "
                                 "counts as pushed whatever its share of the limit (0: off)")
    # spin_cap: a limit floored at mu_min is above the sliding friction of a 0.14 floor and kept such
    # a wheel spinning near standstill
    spin_cap: float = setting(2.0, ge=0, doc="x slip_target: past it a wheel's limit is at most the force it "
                              "delivers, so the rim-speed loop brings the rim back (0: off)")
    push_turn: bool = setting(False, doc="push mode: while pushed (m a - sum F_i > push_force for 30 ms) the "
                              "heading turns by the offset (+-60 deg) at which the wheels transmit most force against it")
    # push_slip_target: the tyres' peaks of the floors 0.4-1.0 lie at slips 0.14-0.18 (0.18 gave back
    # more on the built-in push)
    push_slip_target: float = setting(0.16, ge=0, lt=0.5, doc="the slip target while a push lasts: the "
                                      "report's \"hold the wheels at their peak\" (0: off, slip_target)")
    # brake_slip_target, off: on the main grid (seed 1) 0.15 / 0.13 halve the overshoot of a grip
    # loss while accelerating on the 0.7-1.0 floors but spin or lock a wheel > 50 ms in 13 / 12 more
    # cells on the 0.4 / 0.55 floors (their peaks lie at 0.137 / 0.151)
    brake_slip_target: float = setting(0.0, ge=0, lt=0.5, doc="the slip target while the reference brakes "
                                       "(0: off, slip_target)")
    # follow_delivered, off: the rim-speed loop holds a limiting wheel at the target, so the slip error
    # the integral learns from is a few thousandths and the estimate stays above the floor's grip (the
    # sprint on 0.85 after a x0.4 loss: 0.34 planned on, 0.30 delivered; 0.12 m overshoot). 0.05 s
    # helps the main grid (seed 1: ratio <= 1.15 in 71 -> 77 cells, reached 166 -> 168) but not the
    # check grid's turning moves (mean 1.285 -> 1.318, no spin 47 -> 45 of 51: a spinning wheel
    # follows its sliding friction)
    follow_delivered: float = setting(0.0, "s", ge=0, le=10, doc="a pushed wheel past its slip target has its "
                                      "estimate follow the friction it delivers with this time constant, "
                                      "except while braking (0: off)")
    push_force: float = setting(60.0, "N", ge=0, doc="the external force that counts as a push (push_turn, "
                                "push_slip_target)")
    rise_below: float = setting(0.5, gt=0, le=1, doc="x slip_target: a wheel held at its limit below this "
                                "slip is evidence of more grip (the estimate rises, at most recover_rate)")

    def __post_init__(self):
        validate(self, "traction")   # each field's type and range (cosim.config.fields)
        if not self.slip_target < self.slip_flag:
            raise CosimError(f"traction.slip_flag: must be in (slip_target, 1], got {self.slip_flag!r}")
        if not self.mu_min <= self.mu_prior <= self.mu_max:
            raise CosimError("traction.mu_min, mu_prior, mu_max: need 0 < mu_min <= mu_prior <= mu_max <= 3, "
                             f"got {self.mu_min!r}, {self.mu_prior!r}, {self.mu_max!r}")
        if not (self.h_cog_min == -1.0 or 0.0 <= self.h_cog_min <= self.h_cog):
            raise CosimError(f"traction.h_cog_min: must be -1 (off) or in [0, h_cog], got {self.h_cog_min!r}")


@dataclass(slots=True)
class WheelTractionOutput:
    a_cmd: list          # limited local acceleration command (ax, ay, phiddot)
    scale: float         # translation scale s in [0, 1] (1: no limit active)
    f_lim: list          # N, per wheel contact-force limit this tick, in the direction of its force
    f: list              # N, per wheel contact force commanded after the limit


# State of the compiled kernels: floats s, ints n, parameters k (one array each; cosim.jit.layout).
_S = layout("wheel traction floats", MU=3, MUP=3, SLE=3, LOAD=3, FPREV=3, SIGN=3, FLIM=3, MUU=3, APLAN=1,
            DW=3, FCMD=3, MUE=3, QLO=3, ADRV=1, BRK=1)
_N = layout("wheel traction ints", ENG=3, ATL=3, ETK=3, FLG=3, FRUN=3, AGE=3)
_K = layout("wheel traction parameters", ST=1, SF=1, KP=1, KI=1, MUPR=1, MUMIN=1, MUMAX=1, REC=1, PREL=1,
            PMARG=1, H=1, MASS=1, G=1, DT=1, AINV=9, FT=6, FR=3, RTAU=1, EMODE=1, SHARE=1, VEPS=1, BHOLD=1,
            HLO=1, DMARG=1, RISE=1, SPUSH=1, SCAP=1, FOLD=1)


@njit
def _loads(s, k, ax_l, ay_l):
    h, m = k[_K.H], k[_K.MASS]
    b0, b1, b2 = m * k[_K.G], -h * m * ax_l, -h * m * ay_l
    for i in range(3):
        a = _K.AINV + 3 * i
        s[_S.LOAD + i] = max(0.0, k[a] * b0 + k[a + 1] * b1 + k[a + 2] * b2)


@njit
def _load_h(k, i, ax_l, ay_l, h):
    m = k[_K.MASS]
    a = _K.AINV + 3 * i
    return max(0.0, k[a] * m * k[_K.G] - k[a + 1] * h * m * ax_l - k[a + 2] * h * m * ay_l)


@njit
def _update_core(s, n, k, sl0, sl1, sl2, ax_l, ay_l, f0, f1, f2, has_rim, r0, r1, r2, g0, g1, g2):
    """`WheelTraction.update` on the state arrays."""
    dt = k[_K.DT]
    _loads(s, k, ax_l, ay_l)
    lt = k[_K.ST]
    measured = k[_K.EMODE] == 0.0
    for i in range(3):
        slip = sl0 if i == 0 else (sl1 if i == 1 else sl2)
        force = f0 if i == 0 else (f1 if i == 1 else f2)
        Ni = s[_S.LOAD + i]
        mu_meas = abs(force) / Ni if Ni > 0.0 else 0.0
        s[_S.MUU + i] = mu_meas
        # at the friction limit: the force delivered reached last tick's friction bound
        at = n[_N.ATL + i] != 0 and abs(force) >= 0.95 * s[_S.FLIM + i]
        # evidence only from a force held in one direction (not a command that flips)
        same = force * s[_S.FPREV + i] > 0.0
        n[_N.ETK + i] = n[_N.ETK + i] + 1 if (at and same) else 0
        s[_S.FPREV + i] = force
        n[_N.ENG + i] = 1 if at else 0
        sg = s[_S.SIGN + i]
        lam = slip * sg if sg != 0.0 else abs(slip)
        s[_S.SLE + i] = lam
        mu = s[_S.MU + i]
        n[_N.AGE + i] += 1
        # pushed: commanded a force in the slip's direction near its limit (a slip without a push
        # is a measurement artefact, or the wheel turning the robot: no evidence). Against the
        # limit before the slip's own cut: with the cut (floored at mu_min), any slip would count as
        # pushed, and a wheel whose slip reads high took its estimate down with the force it was
        # allowed, to nothing (measured: a robot driving 5 m past its target on the -y wet patch)
        pushed = sg != 0.0 and (s[_S.FCMD + i] * sg >= PUSHED * s[_S.MUE + i] * Ni
                                or (k[_K.SPUSH] > 0.0 and lam > k[_K.SPUSH]))
        if measured:
            if lam > BAND_HI * lt and pushed:
                # past the peak: |F| / N is the sliding friction, below the peak; cut as the slip
                # controller would, but never below what the wheel transmits
                mu = max(mu + k[_K.KI] * (lt - lam) * dt, min(mu, mu_meas))
                n[_N.AGE + i] = 0
            elif lt < lam <= BAND_HI * lt and pushed and force * sg > 0.0:
                # past the target, short of the peak: the floor holds this much at this slip, and
                # no more at the target
                if mu_meas < mu:
                    mu += (mu_meas - mu) * min(1.0, dt / MEASURE_TAU)
                n[_N.AGE + i] = 0
            elif n[_N.ETK + i] >= EVIDENCE_TICKS and lam < PROBE_BELOW * lt:
                # held at its limit clearly below the target: the floor gives more; probe up, the
                # faster the further below (concave curve: mu(target) <= mu(slip) target / slip)
                mu += k[_K.REC] * min(4.0, lt / max(lam, 0.25 * lt)) * dt
                n[_N.AGE + i] = 0
            if lam <= lt and force * sg > 0.0 and mu_meas > mu:
                mu = mu_meas   # below the target the floor gave at least this
                n[_N.AGE + i] = 0
        elif lam > lt and (k[_K.EMODE] == 1.0 or pushed):
            # "pi", "pushed-pi": past the target: the floor gives less than this ("pushed-pi":
            # seen on a wheel that pushes; a wheel that carries no force, whose slip reads high
            # while the robot turns, has nothing to say about the floor)
            mu += k[_K.KI] * (lt - lam) * dt
            if (k[_K.FOLD] > 0.0 and s[_S.BRK] == 0.0 and n[_N.ATL + i] != 0 and pushed and force * sg > 0.0
                    and mu_meas < mu):
                # follow_delivered (not while the reference brakes): past the target the rim-speed
                # loop holds the slip at it, so the slip error the integral learns from stays a
                # few thousandths while the estimate is above what the floor gives there; what a
                # wheel commanded to its limit delivers past its target is what the floor holds
                # at it (a wheel commanded below its limit, whose slip reads high while the robot
                # turns, says nothing)
                mu += (mu_meas - mu) * min(1.0, dt / k[_K.FOLD])
        elif n[_N.ETK + i] >= EVIDENCE_TICKS and lam < k[_K.RISE] * lt:
            # held at its limit for a while and clearly below the target: the floor gives more;
            # trusted slowly (no faster than recover_rate: the planner's braking depends on it).
            # Near the target is no evidence: a motor that cannot quite deliver looks the same.
            mu += min(k[_K.KI] * (k[_K.RISE] * lt - lam), k[_K.REC]) * dt
        elif mu < k[_K.MUPR] and mu_meas >= PROBE_USAGE * mu and lam < 0.5 * lt:
            # pushing hard and still below the slip target: probe back up toward the prior
            # (after a wet patch the grip is found again); above the prior only with evidence
            mu = min(k[_K.MUPR], mu + k[_K.REC] * dt)
        # else: no evidence (cruising, standing): the estimate is kept, not forgotten
        mu = min(k[_K.MUMAX], max(k[_K.MUMIN], mu))
        if mu != s[_S.MU + i] and k[_K.HLO] >= 0.0:
            # learnt now, at these loads: the same force with h_cog_min's load transfer
            nlo = _load_h(k, i, ax_l, ay_l, k[_K.HLO])
            if nlo > 0.0:
                s[_S.QLO + i] = Ni / nlo
        s[_S.MU + i] = mu
        # the rim-speed loop: a wheel past its target has its rim driven back to the target's speed
        dw = 0.0
        if has_rim and k[_K.RTAU] > 0.0 and lam > lt:
            g = g0 if i == 0 else (g1 if i == 1 else g2)
            rim = r0 if i == 0 else (r1 if i == 1 else r2)
            d = sg if sg != 0.0 else (1.0 if slip > 0.0 else -1.0)
            err = rim - (g + d * lt * max(abs(g), k[_K.VEPS]))
            if err * d > 0.0:
                dw = -err / k[_K.RTAU]
        s[_S.DW + i] = dw
        # episode flags, debounced over 2 ticks like the other slip sources
        n[_N.FRUN + i] = n[_N.FRUN + i] + 1 if abs(slip) > k[_K.SF] else 0
        n[_N.FLG + i] = 1 if n[_N.FRUN + i] >= 2 else 0
    # one floor until a wheel shows otherwise: a wheel with no fresh evidence of its own is taken to
    # stand on the lowest friction a wheel measured lately, if lower than its own estimate (kept
    # for later): a wheel that brakes may be one that did not push while driving
    floor = math.inf
    if k[_K.SHARE] != 0.0:
        for i in range(3):
            if n[_N.AGE + i] < FRESH_TICKS:
                floor = min(floor, s[_S.MU + i])
    for i in range(3):
        mu = s[_S.MU + i] if n[_N.AGE + i] < FRESH_TICKS else min(s[_S.MU + i], floor)
        s[_S.MUE + i] = mu
        s[_S.MUP + i] = min(mu, s[_S.MUP + i] + k[_K.PREL] * dt)
        sle = s[_S.SLE + i]
        cut = k[_K.KP] * (sle - lt) if sle > lt else 0.0
        flim = max(k[_K.MUMIN], mu - cut) * s[_S.LOAD + i]
        if k[_K.SCAP] > 0.0 and sle > k[_K.SCAP] * lt:
            flim = min(flim, s[_S.MUU + i] * s[_S.LOAD + i])   # what the floor takes now
        s[_S.FLIM + i] = flim


@njit
def _available_h(s, k, ux, uy, h, lo):
    m, g = k[_K.MASS], k[_K.G]
    best = math.inf
    for i in range(3):
        a = _K.AINV + 3 * i
        f = abs(k[_K.FT + 2 * i] * ux + k[_K.FT + 2 * i + 1] * uy)
        n0 = k[a] * m * g
        dn = -h * m * (k[a + 1] * ux + k[a + 2] * uy)   # dN_i per m/s^2 along u
        mu = s[_S.MUP + i] * (s[_S.QLO + i] if lo else 1.0)
        den = f - mu * dn
        if den > 1e-9:
            best = min(best, mu * n0 / den)
    return best


@njit
def _available_core(s, k, ux, uy):
    best = _available_h(s, k, ux, uy, k[_K.H], False)
    if k[_K.HLO] >= 0.0:
        best = min(best, _available_h(s, k, ux, uy, k[_K.HLO], True))
    return best


@njit
def _planner_a_max_core(s, k, a_max, gx, gy, phi, braking):
    s[_S.BRK] = 1.0 if braking else 0.0   # for follow_delivered (the next update)
    n = math.hypot(gx, gy)
    if n < 1e-9:
        return a_max
    c, sn = math.cos(phi), math.sin(phi)
    ux, uy = (c * gx + sn * gy) / n, (-sn * gx + c * gy) / n
    drive = _available_core(s, k, ux, uy)
    avail = _available_core(s, k, -ux, -uy)   # braking
    if k[_K.DMARG] > 0.0:
        s[_S.ADRV] = drive * k[_K.DMARG]   # the accelerating phases' own limit
    else:
        avail = min(drive, avail)
    a = avail * k[_K.PMARG]
    if braking:
        # the braking was planned with s[_S.APLAN]: kept while the wheels can still give it (the
        # margin is for this), as a plan finished with less a_max than it started with overshoots
        a = min(s[_S.APLAN], avail) if k[_K.BHOLD] != 0.0 else min(a, s[_S.APLAN])
    s[_S.APLAN] = a
    if k[_K.DMARG] <= 0.0:
        s[_S.ADRV] = a
    return min(a_max, a)


@njit
def _max_scale(b0, b1, b2, a0, a1, a2, u0, u1, u2, d0, d1, d2):
    """Largest s in [0, 1] with -dn_i <= base_i + s add_i <= up_i for every i (0 if base violates)."""
    sc = 1.0
    for i in range(3):
        b = b0 if i == 0 else (b1 if i == 1 else b2)
        a = a0 if i == 0 else (a1 if i == 1 else a2)
        if a > 1e-12:
            up = u0 if i == 0 else (u1 if i == 1 else u2)
            sc = min(sc, (up - b) / a)
        elif a < -1e-12:
            dn = d0 if i == 0 else (d1 if i == 1 else d2)
            sc = min(sc, (-dn - b) / a)
    return max(0.0, sc)


@njit
def limit_core(s, n, k, ka, ax, ay, al, w0, w1, w2, out, o):
    """`WheelTraction.limit` (ka: the allocation's kernel parameters): a_cmd (3), scale, the bounds
    (3) and the forces (3) into out[o:o+10]."""
    force_limits_core(ka, w0, w1, w2, 0.95, out, o)   # lo, hi: scratch in the output's slots
    lo0, lo1, lo2, hi0, hi1, hi2 = out[o], out[o + 1], out[o + 2], out[o + 3], out[o + 4], out[o + 5]
    fl0, fl1, fl2 = s[_S.FLIM], s[_S.FLIM + 1], s[_S.FLIM + 2]
    up0, up1, up2 = min(fl0, hi0), min(fl1, hi1), min(fl2, hi2)
    dn0, dn1, dn2 = min(fl0, lo0), min(fl1, lo1), min(fl2, lo2)
    ft0 = k[_K.FT] * ax + k[_K.FT + 1] * ay
    ft1 = k[_K.FT + 2] * ax + k[_K.FT + 3] * ay
    ft2 = k[_K.FT + 4] * ax + k[_K.FT + 5] * ay
    fr0, fr1, fr2 = k[_K.FR] * al, k[_K.FR + 1] * al, k[_K.FR + 2] * al
    sr = _max_scale(0.0, 0.0, 0.0, fr0, fr1, fr2, up0, up1, up2, dn0, dn1, dn2)
    fr0, fr1, fr2 = fr0 * sr, fr1 * sr, fr2 * sr
    sc = _max_scale(fr0, fr1, fr2, ft0, ft1, ft2, up0, up1, up2, dn0, dn1, dn2)
    for i in range(3):
        fri = fr0 if i == 0 else (fr1 if i == 1 else fr2)
        fti = ft0 if i == 0 else (ft1 if i == 1 else ft2)
        up = up0 if i == 0 else (up1 if i == 1 else up2)
        dn = dn0 if i == 0 else (dn1 if i == 1 else dn2)
        f = fri + sc * fti
        s[_S.SIGN + i] = 1.0 if f > 1e-6 else (-1.0 if f < -1e-6 else 0.0)
        bound = up if f >= 0.0 else dn   # in the direction of the force
        # commanded to the friction limit (not the motor's): then the slip tells about the floor
        at = abs(f) >= 0.98 * bound and (sc < 1.0 or sr < 1.0) and bound >= 0.999 * s[_S.FLIM + i]
        n[_N.ATL + i] = 1 if at else 0
        out[o + 4 + i] = bound
        out[o + 7 + i] = f
        s[_S.FCMD + i] = f
    out[o], out[o + 1], out[o + 2], out[o + 3] = sc * ax, sc * ay, sr * al, sc


class WheelTraction:
    """State and per-tick work of the wheel method. Order in a tick: `update(slip, a_local)` with the
    fused observer's slips, then `planner_a_max(...)`, then `limit(a_cmd_local, rim_ref)` in the
    controller before the allocation. The state is in arrays, the work in compiled kernels
    (cosim.jit); the attributes below are views of it as lists."""

    def __init__(self, p: WheelTractionParams, alloc: Allocation, g: float = 9.81, dt: float = 1e-3,
                 slip_v_eps: float = 0.05):
        """slip_v_eps: m/s, the slip's denominator floor of the slips `update` gets (the fused
        observer's), for the rim-speed loop's target."""
        self.p, self.alloc, self.dt = p, alloc, dt
        ap = alloc.p
        self.m, self.g = ap.m, g
        self._s = st = np.zeros(_S.size)
        self._n = np.zeros(_N.size, dtype=np.int64)
        self._n[_N.AGE:_N.AGE + 3] = FRESH_TICKS   # no evidence yet
        st[_S.MU:_S.MU + 3] = p.mu_prior
        st[_S.MUP:_S.MUP + 3] = p.mu_prior
        st[_S.MUE:_S.MUE + 3] = p.mu_prior
        st[_S.LOAD:_S.LOAD + 3] = ap.m * g / 3.0
        st[_S.APLAN] = math.inf
        st[_S.QLO:_S.QLO + 3] = 1.0
        st[_S.ADRV] = math.inf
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
        self._k = pack(_K, ST=p.slip_target, SF=p.slip_flag, KP=p.kp, KI=p.ki, MUPR=p.mu_prior, MUMIN=p.mu_min,
                       MUMAX=p.mu_max, REC=p.recover_rate, PREL=p.plan_release, PMARG=p.plan_margin, H=p.h_cog,
                       MASS=ap.m, G=g, DT=dt, AINV=[v for row in self._Ainv for v in row],
                       FT=[v for f in self._ft for v in f], FR=list(self._fr), RTAU=p.recovery_tau,
                       EMODE=float(ESTIMATES.index(p.estimate)), SHARE=float(p.share_floor), VEPS=slip_v_eps,
                       BHOLD=float(p.brake_hold), HLO=p.h_cog_min, DMARG=p.drive_margin, RISE=p.rise_below,
                       SPUSH=p.spin_pushed, SCAP=p.spin_cap, FOLD=p.follow_delivered)
        self._out = np.zeros(10)

    # -- views of the state ------------------------------------------------------------------------
    mu = property(lambda self: self._s[_S.MU:_S.MU + 3].tolist(), doc="friction estimate per wheel")
    mu_eff = property(lambda self: self._s[_S.MUE:_S.MUE + 3].tolist(),
                      doc="the friction each wheel's limit uses: its own, or the shared floor's if lower")
    mu_plan = property(lambda self: self._s[_S.MUP:_S.MUP + 3].tolist(), doc="the planner's friction per wheel")
    slip_e = property(lambda self: self._s[_S.SLE:_S.SLE + 3].tolist(), doc="slip in the direction of the force")
    N = property(lambda self: self._s[_S.LOAD:_S.LOAD + 3].tolist(), doc="loads (N) of the last update")
    mu_used = property(lambda self: self._s[_S.MUU:_S.MUU + 3].tolist(), doc="|f_i| / N_i delivered")
    _f_lim = property(lambda self: self._s[_S.FLIM:_S.FLIM + 3].tolist())
    flags = property(lambda self: [bool(v) for v in self._n[_N.FLG:_N.FLG + 3]], doc="slip episode per wheel")
    a_drive = property(lambda self: float(self._s[_S.ADRV]),
                       doc="m/s^2, the accelerating phases' limit of the last planner_a_max (drive_margin)")
    rim_correction = property(lambda self: self._s[_S.DW:_S.DW + 3].tolist(),
                              doc="m/s^2, the rim-speed loop's rim acceleration per wheel (0: inactive)")

    def set_slip_target(self, target: float) -> None:
        """The slip target from the next update on (the push mode's; `p.slip_target` otherwise)."""
        self._k[_K.ST] = float(target)

    # -- loads and friction ------------------------------------------------------------------------
    def loads(self, ax_l: float, ay_l: float) -> list[float]:
        s = self._s.copy()
        _loads(s, self._k, float(ax_l), float(ay_l))
        return s[_S.LOAD:_S.LOAD + 3].tolist()

    def update(self, slip, a_local, force, rim=None, ground=None) -> None:
        """Per tick, before the planner: slips from the fused observer, the measured local
        acceleration (for the loads), the contact forces the wheels delivered (from the motor
        currents: a wheel the motor cannot drive to its limit shows no grip, only its limit), and
        the rim and contact-point speeds (m/s) for the rim-speed loop (None: no loop).
        Updates the friction estimates, this tick's force limits and rim corrections."""
        has = rim is not None and ground is not None
        r, g = (rim, ground) if has else ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        _update_core(self._s, self._n, self._k, float(slip[0]), float(slip[1]), float(slip[2]),
                     float(a_local[0]), float(a_local[1]), float(force[0]), float(force[1]), float(force[2]),
                     has, float(r[0]), float(r[1]), float(r[2]), float(g[0]), float(g[1]), float(g[2]))

    def available_accel(self, ux: float, uy: float) -> float:
        """Largest acceleration (m/s^2) along the local unit direction (ux, uy) that every wheel can
        transmit with its planning friction (`mu_plan`), loads shifted by that acceleration."""
        return _available_core(self._s, self._k, float(ux), float(uy))

    def planner_a_max(self, a_max: float, dir_global, phi: float, braking: bool = False) -> float:
        """The planner's a_max: the scenario's, or the floor's (both ways along the direction of
        travel, times plan_margin) if that is lower. While the reference brakes the floor's limit
        may fall but not rise: a braking plan made with one a_max and finished with a larger one
        makes the report's planner chatter between braking and driving."""
        return _planner_a_max_core(self._s, self._k, float(a_max), float(dir_global[0]), float(dir_global[1]),
                                   float(phi), bool(braking))

    # -- force-limited allocation ------------------------------------------------------------------
    def limit(self, a_cmd, rim_ref) -> WheelTractionOutput:
        """Scale the commanded local acceleration (ax, ay, phiddot) so that no wheel's contact force
        exceeds its friction or motor limit: rotation first, then the largest translation scale."""
        out = self._out
        limit_core(self._s, self._n, self._k, self.alloc.k, float(a_cmd[0]), float(a_cmd[1]), float(a_cmd[2]),
                   float(rim_ref[0]), float(rim_ref[1]), float(rim_ref[2]), out, 0)
        return _limit_output(out.tolist(), 0)


def _limit_output(v: list, o: int) -> WheelTractionOutput:
    return WheelTractionOutput(v[o:o + 3], v[o + 3], v[o + 4:o + 7], v[o + 7:o + 10])


def _inv3(A):
    (a, b, c), (d, e, f), (g, h, i) = A
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if abs(det) < 1e-12:
        raise CosimError("traction: the wheel positions give a singular load balance")
    return [[(e * i - f * h) / det, (c * h - b * i) / det, (b * f - c * e) / det],
            [(f * g - d * i) / det, (a * i - c * g) / det, (c * d - a * f) / det],
            [(d * h - e * g) / det, (b * g - a * h) / det, (a * e - b * d) / det]]
