"""The trajectory planner of report ch. 4 and appendix C, with the traction controller of ch. 7
called inside its four convergence branches (listings 7.4-7.7).

Port notes (design.md 8): OCR damage is repaired (`o`/`i` indices, `I.I` = 1.1, and calculate_time
updates `wodot`, not `wdot`). Everything else is kept, including the anomalies the report shows;
the fixes are named options (cosim.motion.options). Where the listings are ambiguous:
  * Case numbers are not in appendix C ("one line is added to define the case"); an axis reports the
    case of the first check_case iteration of the calculate_time call whose acceleration it outputs,
    and -1 when its output is not from calculate_time (converged, or zeroed while not syncable).
  * Listing 7.7 does not show where the traction calls sit relative to `a_max_x = cos(alpha)*a_max`.
    In branch 4 both calls are made first, so the corrected a_max reaches every sub-branch (keeper,
    not syncable, bisection): "the same a_max is used for both directions" (section 7.4.3). The x
    overshootflag of the first synchronised estimate is zeroed when the x call corrected, as 7.7 does.
  * The final velocities are scaled to 0.8 v_max again after the 0.3 m/s snap only where the snap
    pushes one of them to or past v_max (possible for v_max < 0.375 m/s): there the C computes
    acos(>= 1) and then divides by a_max_y = sin(0) * a_max = 0 (NaN/inf outputs). Where the C is
    defined nothing changes; planner.rescale_after_snap (a named option, on in "fixed" mode) scales
    whenever the snapped speed exceeds 0.8 v_max.
  * The bookkeeping copies tract.overshootflag* of listings 7.4-7.6 (which swap x and y in 7.6 and
    write -1 in 7.5) feed nothing and are not kept; the output's flags are povershootflag.
  * appendix C keeps `alpha` and `overshootflag` in C statics shared by every block instance; here
    they live in the object, so several robots can run in one process.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim.errors import CosimError, require_finite
from cosim.jit import layout, njit, pack
from cosim.motion.options import PlannerOptions, TractionOptions
from cosim.motion.traction import _FS, _NS, _OPT, TractionController, control_core, mask_slip_core

#: check_case iterations of calculate_time (N in the listing).
N_ESTIMATE = 10
#: Bisection iterations after which the listing gives up (j > 50).
MAX_BISECT = 50
EPS = 1e-16  # "machine precision" of the listing, added to some distances

_HALF_PI = 0.5 * math.pi


@njit
def _check_case(wf, wodot, wfdot, v_max, a_max, q, t_a, w_a, wd_a, eps_pos, eps_v, T, h):
    """Appendix C `check_case` for one axis: which acceleration the remaining move wants.

    wf is the distance to go (m), wodot the current and wfdot the final velocity (m/s). q, t_a, w_a,
    wd_a are the previous outputs: the C keeps them when no case matches. h > 0 widens the case-3
    band to h and moves the case-5 threshold to v_max + h (the hysteresis option); h = 0 is the report.
    Returns (converged, case, q, t_accnt, w_accnt, wdot_accnt).
    """
    rev = 1.0
    if (wf <= 0.0 and wfdot >= 0.0) or (wf < 0.0 and wfdot < 0.0):
        # case 0: mirror a move in negative direction
        wf = -wf
        wodot = -wodot
        wfdot = -wfdot
        rev = -1.0
    band = h if h > eps_v else eps_v
    if abs(wf) <= eps_pos and abs(wfdot - wodot) < eps_v:
        # converged; the listing returns before un-mirroring (q keeps the mirrored sign)
        q = (wfdot - wodot) / T
        q = a_max if q > a_max else (-a_max if q < -a_max else q)
        return True, -1, q, 0.0, 0.0, wfdot
    case = -1
    d_stop = 0.5 * (wodot * wodot - wfdot * wfdot) / a_max  # distance to brake to wfdot
    if wodot > v_max + h:
        case = 5  # too fast: decelerate
        q = -a_max
        t_a = (wodot - v_max) / a_max
        w_a = 0.5 * (wodot * wodot - v_max * v_max) / a_max
        wd_a = v_max
    elif abs(wodot - v_max) <= band and wf > d_stop:
        case = 3  # cruise at v_max; q is unbounded (the 4.4.1 peak)
        q = (v_max - wodot) / T
        t_a = wf / v_max + 0.5 * wfdot * wfdot / v_max / a_max - 0.5 * v_max / a_max
        w_a = wf + 0.5 * (wfdot * wfdot - v_max * v_max) / a_max + EPS
        wd_a = v_max
    elif v_max + band >= wodot and wodot > 0.0 and wf <= d_stop:
        case = 4  # brake to stop in time
        q = -a_max
        t_a = (wodot - wfdot) / a_max
        w_a = d_stop
        wd_a = wfdot
    elif wf > -d_stop:
        # case 2: accelerate, to v_max (21) or to the peak velocity widot < v_max (22)
        t_1 = (v_max - wodot) / a_max
        widot = math.sqrt(max(wf * a_max + 0.5 * (wodot * wodot + wfdot * wfdot), 0.0))
        t_2 = (widot - wodot) / a_max
        q = a_max
        if t_1 <= t_2:
            case = 21
            t_a = t_1
            w_a = 0.5 * (v_max * v_max - wodot * wodot) / a_max
            wd_a = v_max
        else:
            case = 22
            t_a = t_2
            w_a = 0.5 * wf + 0.25 * (wfdot * wfdot - wodot * wodot) / a_max + EPS
            wd_a = widot
    elif wf > d_stop:
        case = 6  # "aanloopje": too short to reach the final velocity, take a run-up
        if wfdot > 0.0:
            widot = -1.1 * math.sqrt(max(-wf * a_max + 0.5 * (wodot * wodot + wfdot * wfdot), 0.0))
            q = -a_max
            t_a = (wodot - widot) / a_max
            w_a = 0.5 * (wodot * wodot - widot * widot) / a_max
        else:
            widot = 1.1 * math.sqrt(max(wf * a_max + 0.5 * (wodot * wodot + wfdot * wfdot), 0.0))
            q = a_max
            t_a = (widot - wodot) / a_max
            w_a = 0.5 * (widot * widot - wodot * wodot) / a_max
        wd_a = widot
    elif wodot < 0.0:
        case = 1  # driving in the wrong direction
        q = a_max
        t_a = -wodot / a_max
        w_a = -0.5 * wodot * wodot / a_max
        wd_a = 0.0
    # else: no case matches (the listing's commented-out "Error"); previous values are kept
    return False, case, rev * q, t_a, rev * w_a, rev * wd_a


@njit
def _calculate_time(wf, wodot, wfdot, v_max, a_max, eps_pos, eps_v, T, h0, eta_fix, cruise_flag):
    """Appendix C `calculate_time`: ETA (s) of one axis by chaining up to N_ESTIMATE check_cases.

    Returns (eta, q, overshootflag, case, iterations): q and case are those of the first iteration
    (the acceleration to apply now). overshootflag: 1 (2) when the first q brakes while the distance
    is still positive (negative), 3 when that estimate has not converged at the second iteration.
    Report behaviour: an estimate that never converges gives ETA 0; `eta_fix` returns the time
    accumulated instead. h0 is the hysteresis band for the first iteration only. Report behaviour:
    a cruise correction (case 3 with q < 0, v just above v_max) also raises flag 1 and then 3, since
    the next estimate step (case 4) never converges; cruise_flag=False raises no flag in case 3.
    """
    t = 0.0
    q = t_a = w_a = wd_a = 0.0
    q_impl = 0.0
    flag = 0
    case0 = -1
    i = 0
    for i in range(N_ESTIMATE):
        conv, case, q, t_a, w_a, wd_a = _check_case(
            wf, wodot, wfdot, v_max, a_max, q, t_a, w_a, wd_a, eps_pos, eps_v, T, h0 if i == 0 else 0.0
        )
        if i == 0:
            if case == 3 and not cruise_flag:
                pass
            elif q < 0.0 and wf > 0.0:
                flag = 1
            elif q > 0.0 and wf < 0.0:
                flag = 2
            q_impl = q
            case0 = case
        elif i == 1 and flag != 0 and not conv:
            flag = 3
        t += t_a
        wf -= w_a
        wodot = wd_a
        if conv:
            return t, q_impl, flag, case0, i + 1
    return (t if eta_fix else 0.0), q_impl, flag, case0, i + 1


def check_case(wf, wodot, wfdot, v_max, a_max, q, t_a, w_a, wd_a, eps_pos, eps_v, T, h=0.0):
    """`_check_case` (compiled, cosim.jit) for callers in Python: the same arguments, as floats."""
    return _check_case(float(wf), float(wodot), float(wfdot), float(v_max), float(a_max), float(q), float(t_a),
                       float(w_a), float(wd_a), float(eps_pos), float(eps_v), float(T), float(h))


def calculate_time(wf, wodot, wfdot, v_max, a_max, eps_pos, eps_v, T, h0=0.0, eta_fix=False, cruise_flag=True):
    """`_calculate_time` (compiled, cosim.jit) for callers in Python: the same arguments, as floats."""
    return _calculate_time(float(wf), float(wodot), float(wfdot), float(v_max), float(a_max), float(eps_pos),
                           float(eps_v), float(T), float(h0), bool(eta_fix), bool(cruise_flag))


@dataclass(slots=True)
class PlannerOutput:
    """One tick of the planner (global frame). Cases use the report's numbers -1, 1, 21, 22, 3, 4,
    5, 6; overshoot flags 0..3 go to the parking brake. The traction fields are its state after
    this tick (the report's outputs t[] and c[] of listing 7.3)."""

    ax: float  # m/s^2
    ay: float  # m/s^2
    eta: float  # s
    eta_x: float  # s, the x estimate behind eta (0 when x is not estimated this tick)
    eta_y: float  # s
    alpha: float  # rad, synchronisation angle (x gets cos, y sin)
    case_x: int
    case_y: int
    overshoot_x: int
    overshoot_y: int
    branch: int  # 1 both converged, 2 only x, 3 only y, 4 none (section 4.1 order)
    bisect_iters: int  # bisection steps this tick (0..51)
    slip_x: bool  # slip flags after the near-v_max masking of listing 7.2
    slip_y: bool
    safety_factor: float
    d_safety_factor: float
    a_max: float  # m/s^2, a_max after the traction correction
    roundmax_x: int
    roundmax_y: int
    traction_ret: int  # return code of the last traction_control call (0..3)


_INPUT_NAMES = ("x_ref", "y_ref", "vx_ref", "vy_ref", "x", "y", "vx", "vy", "v_max", "a_max")


# The compiled core's state (floats, ints), options and outputs, each one array (cosim.jit.layout).
_PS = layout("planner floats", ALPHA=1, LQX=1, LQY=1, LETA=1)   # alpha, last q_x, q_y, eta
_PI = layout("planner ints", FX=1, FY=1, CX=1, CY=1, RET=1)       # overshoot flags, last cases, traction ret
_PO = layout("planner options", T=1, EP=1, EV=1, EV2=1, FIX=1, NOCRUISE=1, HYST=1, HBAND=1, RESCALE=1,
             RESET=1, CLAMP=1, SYNC=1)
_OUTF = layout("planner output floats", AX=1, AY=1, ETA=1, ETA_X=1, ETA_Y=1, ALPHA=1, SF=1, DSF=1, AMAX=1)
_OUTI = layout("planner output ints", CASE_X=1, CASE_Y=1, OVER_X=1, OVER_Y=1, BRANCH=1, ITERS=1, SLIP_X=1,
               SLIP_Y=1, RMX=1, RMY=1, RET=1)


def _options_array(o: PlannerOptions) -> np.ndarray:
    return pack(_PO, T=o.sample_time, EP=o.eps_position, EV=o.eps_velocity, EV2=o.eps_velocity2,
                FIX=bool(o.eta_unconverged), NOCRUISE=bool(o.no_cruise_overshoot), HYST=bool(o.hysteresis),
                HBAND=o.hysteresis_band, RESCALE=bool(o.rescale_after_snap), RESET=bool(o.reset_overshoot),
                CLAMP=bool(o.clamp_accel), SYNC=o.sync_precision)


@njit
def _control(ts, ti, to, pi, a_max, slip):
    a_max, ret = control_core(ts, ti, to, a_max, slip)
    pi[_PI.RET] = ret
    return a_max, ret != 0


@njit
def _planner_core(ps, pi, po, ts, ti, to, x_ref, y_ref, vx_ref, vy_ref, x, y, vx, vy, v_max, a_max,
                  robot_id, slip_in_x, slip_in_y, outf, outi):
    """`TrajectoryPlanner.step` after its input checks, on the state arrays; the output into outf
    (ax, ay, eta, eta_x, eta_y, alpha, safety_factor, d_safety_factor, a_max) and outi (case_x,
    case_y, overshoot_x, overshoot_y, branch, bisect_iters, slip_x, slip_y, roundmax_x, roundmax_y,
    traction_ret)."""
    T = po[_PO.T]
    e_p = po[_PO.EP]
    e_v = po[_PO.EV]
    e_v2 = po[_PO.EV2]
    fix = po[_PO.FIX] != 0.0
    cf = not (po[_PO.NOCRUISE] != 0.0)
    reset_overshoot = po[_PO.RESET] != 0.0
    merge = to[_OPT.MERGE] != 0.0
    xf = x_ref - x
    yf = y_ref - y
    xfdot = vx_ref
    yfdot = vy_ref
    xodot = vx
    yodot = vy
    # hysteresis band for the current state only, when the axis cruised (case 3) last tick
    hyst = po[_PO.HYST] != 0.0
    hx = po[_PO.HBAND] if (hyst and pi[_PI.CX] == 3) else 0.0
    hy = po[_PO.HBAND] if (hyst and pi[_PI.CY] == 3) else 0.0

    slip_x, slip_y = mask_slip_core(ti, to, slip_in_x, slip_in_y, pi[_PI.CX], pi[_PI.CY])
    pi[_PI.RET] = 0

    # feasibility of the final velocities (also keeps alpha_min <= alpha_max)
    xfdot, yfdot = _final_velocities(xfdot, yfdot, v_max, e_v2, po[_PO.RESCALE] != 0.0)

    alpha_min = 0.0
    alpha_max = _HALF_PI
    eta_x_min = eta_x_max = eta_y_min = eta_y_max = 0.0
    if xfdot != 0.0:
        alpha_max = math.acos(min(abs(xfdot) / v_max, 1.0))
        v_x, v_y = abs(xfdot), math.sin(alpha_max) * v_max
        a_y, a_x = math.sin(alpha_max) * a_max, math.cos(alpha_max) * a_max
        eta_x_max, _, pi[_PI.FX], _, _ = _calculate_time(xf, xodot, xfdot, v_x, a_x, e_p, e_v, T, 0.0, fix, cf)
        eta_y_min, _, pi[_PI.FY], _, _ = _calculate_time(yf, yodot, yfdot, v_y, a_y, e_p, e_v, T, 0.0, fix, cf)
    if yfdot != 0.0:
        alpha_min = math.asin(min(abs(yfdot) / v_max, 1.0))
        v_y, v_x = abs(yfdot), math.cos(alpha_min) * v_max
        a_x, a_y = math.cos(alpha_min) * a_max, math.sin(alpha_min) * a_max
        eta_x_min, _, pi[_PI.FX], _, _ = _calculate_time(xf, xodot, xfdot, v_x, a_x, e_p, e_v, T, 0.0, fix, cf)
        eta_y_max, _, pi[_PI.FY], _, _ = _calculate_time(yf, yodot, yfdot, v_y, a_y, e_p, e_v, T, 0.0, fix, cf)
    alpha = ps[_PS.ALPHA]
    alpha = alpha_min if alpha < alpha_min else alpha
    alpha = alpha_max if alpha > alpha_max else alpha

    conv_x = abs(xf) <= e_p and abs(xfdot - xodot) < e_v2
    conv_y = abs(yf) <= e_p and abs(yfdot - yodot) < e_v2
    case_x = case_y = -1
    eta_x = eta_y = 0.0
    iters = 0
    q_x, q_y, eta = ps[_PS.LQX], ps[_PS.LQY], ps[_PS.LETA]  # kept if no branch assigns (the listing's "not possible" case)

    if conv_x and conv_y and abs(yf) < e_p:  # listing 7.4: both converged
        branch = 1
        if merge:
            a_max, _ = _control(ts, ti, to, pi, a_max, slip_x or slip_y)
        else:
            a_max, controlled = _control(ts, ti, to, pi, a_max, slip_x)
            if not controlled:
                a_max, controlled = _control(ts, ti, to, pi, a_max, slip_y)
        q_x = _clip((xfdot - xodot) / T, a_max)
        q_y = _clip((yfdot - yodot) / T, a_max)
        eta_x = (xfdot - xodot) / q_x if q_x != 0.0 else 0.0
        eta_y = (yfdot - yodot) / q_y if q_y != 0.0 else 0.0
        eta = eta_x if eta_x > eta_y else eta_y
        if reset_overshoot:
            pi[_PI.FX] = pi[_PI.FY] = 0
    elif conv_x:  # listing 7.5: only x converged
        branch = 2
        a_max, controlled = _control(ts, ti, to, pi, a_max, (slip_x or slip_y) if merge else slip_x)
        q_x = _clip((xfdot - xodot) / T, a_max)
        if not controlled and not merge:
            a_max, controlled = _control(ts, ti, to, pi, a_max, slip_y)
        eta_y, q_y, pi[_PI.FY], case_y, _ = _calculate_time(yf, yodot, yfdot, v_max, a_max, e_p, e_v, T, hy, fix, cf)
        eta = eta_y
        if reset_overshoot:
            pi[_PI.FX] = 0
    elif conv_y:  # listing 7.6: only y converged
        branch = 3
        a_max, controlled = _control(ts, ti, to, pi, a_max, (slip_x or slip_y) if merge else slip_x)
        eta_x, q_x, flag, case_x, _ = _calculate_time(xf, xodot, xfdot, v_max, a_max, e_p, e_v, T, hx, fix, cf)
        eta = eta_x
        pi[_PI.FX] = 0 if controlled else flag
        if not controlled and not merge:
            a_max, controlled = _control(ts, ti, to, pi, a_max, slip_y)
        q_y = _clip((yfdot - yodot) / T, a_max)
        if reset_overshoot:
            pi[_PI.FY] = 0
    else:  # listing 7.7: no direction converged, synchronise if possible
        branch = 4
        a_max, controlled_x = _control(ts, ti, to, pi, a_max, (slip_x or slip_y) if merge else slip_x)
        if not controlled_x and not merge:
            a_max, _ = _control(ts, ti, to, pi, a_max, slip_y)
        syncable = False
        zero_x = zero_y = False
        if robot_id == 1:  # keeper: each axis on its own with the full limits
            eta_x, q_x, pi[_PI.FX], case_x, _ = _calculate_time(xf, xodot, xfdot, v_max, a_max, e_p, e_v, T, hx, fix, cf)
            eta_y, q_y, pi[_PI.FY], case_y, _ = _calculate_time(yf, yodot, yfdot, v_max, a_max, e_p, e_v, T, hy, fix, cf)
            eta = eta_x if eta_x > eta_y else eta_y
        elif xfdot != 0.0 and yfdot != 0.0:
            if eta_y_min <= eta_x_max and eta_x_min <= eta_y_max:
                syncable = True
            elif eta_y_min > eta_x_max:
                alpha = alpha_max
                zero_x = True
            elif eta_x_min > eta_y_max:
                alpha = alpha_min
                zero_y = True
        elif xfdot != 0.0:
            if eta_y_min <= eta_x_max:
                syncable = True
            else:
                alpha = alpha_max
                zero_x = True
        elif yfdot != 0.0:
            if eta_x_min <= eta_y_max:
                syncable = True
            else:
                alpha = alpha_min
                zero_y = True
        else:
            syncable = True
        if zero_x:  # y cannot make it in time: all effort to y at alpha_max, x output 0
            sa = math.sin(alpha)
            eta_y, q_y, pi[_PI.FY], case_y, _ = _calculate_time(
                yf, yodot, yfdot, sa * v_max, sa * a_max, e_p, e_v, T, hy, fix, cf
            )
            eta = eta_y
            q_x = 0.0
            if reset_overshoot:
                pi[_PI.FX] = 0
        elif zero_y:
            ca = math.cos(alpha)
            eta_x, q_x, pi[_PI.FX], case_x, _ = _calculate_time(
                xf, xodot, xfdot, ca * v_max, ca * a_max, e_p, e_v, T, hx, fix, cf
            )
            eta = eta_x
            q_y = 0.0
            if reset_overshoot:
                pi[_PI.FY] = 0
        elif syncable:
            ca, sa = math.cos(alpha), math.sin(alpha)
            eta_x, q_x, flag, case_x, _ = _calculate_time(xf, xodot, xfdot, ca * v_max, ca * a_max, e_p, e_v, T, hx, fix, cf)
            pi[_PI.FX] = 0 if controlled_x else flag
            eta_y, q_y, pi[_PI.FY], case_y, _ = _calculate_time(yf, yodot, yfdot, sa * v_max, sa * a_max, e_p, e_v, T, hy, fix, cf)
            prec = po[_PO.SYNC]
            if abs(eta_x - eta_y) > prec:  # renew alpha by bisection in [alpha_min, alpha_max]
                while abs(eta_x - eta_y) > prec:
                    if eta_x < eta_y:
                        alpha_min = alpha
                        alpha = 0.5 * alpha + 0.5 * alpha_max
                    else:
                        alpha_max = alpha
                        alpha = 0.5 * alpha + 0.5 * alpha_min
                    ca, sa = math.cos(alpha), math.sin(alpha)
                    eta_x, q_x, pi[_PI.FX], case_x, _ = _calculate_time(
                        xf, xodot, xfdot, ca * v_max, ca * a_max, e_p, e_v, T, hx, fix, cf
                    )
                    eta_y, q_y, pi[_PI.FY], case_y, _ = _calculate_time(
                        yf, yodot, yfdot, sa * v_max, sa * a_max, e_p, e_v, T, hy, fix, cf
                    )
                    iters += 1
                    if iters > MAX_BISECT:
                        break
            eta = 0.5 * (eta_x + eta_y)

    if po[_PO.CLAMP] != 0.0:  # listing 4.1
        q_x = _clip(q_x, a_max)
        q_y = _clip(q_y, a_max)
    ps[_PS.ALPHA] = alpha
    pi[_PI.CX] = case_x
    pi[_PI.CY] = case_y
    ps[_PS.LQX], ps[_PS.LQY], ps[_PS.LETA] = q_x, q_y, eta
    outf[_OUTF.AX], outf[_OUTF.AY], outf[_OUTF.ETA], outf[_OUTF.ETA_X], outf[_OUTF.ETA_Y] = q_x, q_y, eta, eta_x, eta_y
    outf[_OUTF.ALPHA], outf[_OUTF.SF], outf[_OUTF.DSF], outf[_OUTF.AMAX] = alpha, ts[_FS.SF], ts[_FS.DSF], a_max
    outi[_OUTI.CASE_X], outi[_OUTI.CASE_Y], outi[_OUTI.OVER_X], outi[_OUTI.OVER_Y] = case_x, case_y, pi[_PI.FX], pi[_PI.FY]
    outi[_OUTI.BRANCH], outi[_OUTI.ITERS], outi[_OUTI.SLIP_X], outi[_OUTI.SLIP_Y] = branch, iters, slip_x, slip_y
    outi[_OUTI.RMX], outi[_OUTI.RMY], outi[_OUTI.RET] = ti[_NS.RX], ti[_NS.RY], pi[_PI.RET]


def _pstate(kind, i):
    if kind == "f":
        return property(lambda self: float(self._ps[i]), lambda self, v: self._ps.__setitem__(i, v))
    return property(lambda self: int(self._pi[i]), lambda self, v: self._pi.__setitem__(i, v))


class TrajectoryPlanner:
    """The appendix C planner with the ch. 7 traction controller, as an object with its own state
    (alpha, overshoot flags, last cases, traction state). One instance per robot. The tick's work is
    one compiled core (`_planner_core`, cosim.jit) on the state arrays; the attributes are views.

    options: PlannerOptions (clamp, hysteresis, bug fixes, thresholds); traction: TractionOptions.
    Both are read when the planner is made and at `reset()`.
    """

    alpha = _pstate("f", _PS.ALPHA)
    flag_x = _pstate("i", _PI.FX)
    flag_y = _pstate("i", _PI.FY)
    case_x = _pstate("i", _PI.CX)
    case_y = _pstate("i", _PI.CY)

    def __init__(self, options: PlannerOptions | None = None, traction: TractionOptions | None = None):
        self.opt = options if options is not None else PlannerOptions()
        self.traction = TractionController(traction)
        self._ps = np.zeros(_PS.size)
        self._pi = np.zeros(_PI.size, dtype=np.int64)
        self._outf = np.zeros(_OUTF.size)
        self._outi = np.zeros(_OUTI.size, dtype=np.int64)
        self.reset()

    def reset(self) -> None:
        """Initial state: alpha = pi/4, flags 0, cases -1, traction factor 1."""
        self._po = _options_array(self.opt)
        self._ps[:] = 0.0
        self._ps[_PS.ALPHA] = 0.25 * math.pi
        self._pi[:] = 0
        self._pi[_PI.CX] = self._pi[_PI.CY] = -1
        self.traction.reset()

    def step(
        self,
        x_ref: float,
        y_ref: float,
        vx_ref: float,
        vy_ref: float,
        x: float,
        y: float,
        vx: float,
        vy: float,
        v_max: float,
        a_max: float,
        robot_id: int = 2,
        slip: tuple[bool, bool] = (False, False),
    ) -> PlannerOutput:
        """One planner tick. Global frame: target position (m) and final velocity (m/s), current
        position and velocity, limits v_max (m/s) and a_max (m/s^2) from the preprocessor, robot_id
        (1 = keeper: axes not synchronised). slip = raw slip flags (x, y) of the last tick, e.g.
        from `detect_slip`; this method masks them near v_max (listing 7.2) before the traction
        controller sees them. Raises CosimError for non-finite input or limits <= 0.
        """
        if not math.isfinite(x_ref + y_ref + vx_ref + vy_ref + x + y + vx + vy + v_max + a_max):
            for name, v in zip(_INPUT_NAMES, (x_ref, y_ref, vx_ref, vy_ref, x, y, vx, vy, v_max, a_max)):
                require_finite(f"planner.{name}", v)
        if not (v_max > 0.0 and a_max > 0.0):
            raise CosimError(f"planner: v_max and a_max must be > 0, got v_max={v_max!r}, a_max={a_max!r}")
        tc, outf, outi = self.traction, self._outf, self._outi
        _planner_core(self._ps, self._pi, self._po, tc._ts, tc._ti, tc._to, float(x_ref), float(y_ref),
                      float(vx_ref), float(vy_ref), float(x), float(y), float(vx), float(vy), float(v_max),
                      float(a_max), int(robot_id), bool(slip[0]), bool(slip[1]), outf, outi)
        f, i, F, I = outf.tolist(), outi.tolist(), _OUTF, _OUTI
        return PlannerOutput(f[F.AX], f[F.AY], f[F.ETA], f[F.ETA_X], f[F.ETA_Y], f[F.ALPHA], i[I.CASE_X],
                             i[I.CASE_Y], i[I.OVER_X], i[I.OVER_Y], i[I.BRANCH], i[I.ITERS], i[I.SLIP_X] != 0,
                             i[I.SLIP_Y] != 0, f[F.SF], f[F.DSF], f[F.AMAX], i[I.RMX], i[I.RMY], i[I.RET])


def final_velocities(xfdot: float, yfdot: float, v_max: float, e_v2: float,
                     rescale_after_snap: bool = False) -> tuple[float, float]:
    """`_final_velocities` (compiled) for callers in Python."""
    return _final_velocities(float(xfdot), float(yfdot), float(v_max), float(e_v2), bool(rescale_after_snap))


@njit
def _final_velocities(xfdot, yfdot, v_max, e_v2, rescale_after_snap):
    """Appendix C's feasibility of the final velocities: scaled to 0.8 v_max if faster, then snapped
    (below e_v2/2 to 0, else at least e_v2). Not in the C: after the snap a component at or past
    v_max makes acos/asin give 0 or NaN and calculate_time divide by zero; only there is the pair
    scaled to 0.8 v_max again (report mode = the C wherever the C is defined). rescale_after_snap
    (planner.rescale_after_snap) scales it whenever the snapped speed exceeds 0.8 v_max."""
    v_max_d = math.sqrt(xfdot * xfdot + yfdot * yfdot)
    if v_max_d > 0.8 * v_max:
        xfdot = xfdot * (0.8 * v_max) / v_max_d
        yfdot = yfdot * (0.8 * v_max) / v_max_d
    xfdot = _snap(xfdot, e_v2)
    yfdot = _snap(yfdot, e_v2)
    if abs(xfdot) >= v_max or abs(yfdot) >= v_max or rescale_after_snap:
        v_max_d = math.sqrt(xfdot * xfdot + yfdot * yfdot)
        if v_max_d > 0.8 * v_max:
            xfdot = xfdot * (0.8 * v_max) / v_max_d
            yfdot = yfdot * (0.8 * v_max) / v_max_d
    return xfdot, yfdot


@njit
def _clip(v: float, lim: float) -> float:
    return lim if v > lim else (-lim if v < -lim else v)


@njit
def _snap(v: float, e_v2: float) -> float:
    """Final velocities below e_v2/2 become 0, others at least e_v2 in magnitude (appendix C)."""
    if abs(v) < 0.5 * e_v2:
        return 0.0
    if v > 0.0:
        return v if v > e_v2 else e_v2
    return v if v < -e_v2 else -e_v2
