"""The wheel traction method's parts on their own terms: load model, force-limited allocation,
friction-aware planner limit, slip controller, option checks (cosim/control/wheel_traction.py)."""

from __future__ import annotations

import math

import pytest

from cosim.control.allocation import Allocation, AllocationParams
from cosim.control.wheel_traction import WheelTraction, WheelTractionParams
from cosim.errors import CosimError
from cosim.motion.kinematics import DRIVE_DIRECTIONS


def make(**kw) -> WheelTraction:
    return WheelTraction(WheelTractionParams(**kw), Allocation(AllocationParams()), g=9.81)


def test_loads_balance_weight_and_moments():
    w = make(h_cog=0.12)
    assert w.loads(0.0, 0.0) == pytest.approx([30 * 9.81 / 3] * 3)
    for ax, ay in ((3.0, 0.0), (0.0, -2.5), (1.5, 2.0)):
        N = w.loads(ax, ay)
        assert sum(N) == pytest.approx(30 * 9.81)
        R = 0.2
        px = [R * d[1] for d in DRIVE_DIRECTIONS]
        py = [-R * d[0] for d in DRIVE_DIRECTIONS]
        # moments about the centre of mass vanish: sum p_i N_i + h m a = 0
        assert sum(p * n for p, n in zip(px, N)) == pytest.approx(-0.12 * 30 * ax, abs=1e-9)
        assert sum(p * n for p, n in zip(py, N)) == pytest.approx(-0.12 * 30 * ay, abs=1e-9)


def test_limit_keeps_every_wheel_within_its_bound_and_the_direction():
    w = make()
    w.update((0.0, 0.0, 0.0), (0.0, 0.0), (0.0, 0.0, 0.0))
    rim = (0.0, 0.0, 0.0)
    small = w.limit([0.5, 0.2, 0.1], rim)
    assert small.scale == 1.0 and small.a_cmd == [0.5, 0.2, 0.1]
    big = w.limit([40.0, -10.0, 2.0], rim)
    assert 0.0 < big.scale < 1.0
    assert big.a_cmd[0] / big.a_cmd[1] == pytest.approx(-4.0)     # translation direction kept
    assert big.a_cmd[2] == pytest.approx(2.0)                    # the rotation fits, kept whole
    for f, lim in zip(big.f, big.f_lim):
        assert abs(f) <= lim + 1e-9
    assert max(abs(f) - lim for f, lim in zip(big.f, big.f_lim)) == pytest.approx(0.0, abs=1e-6)


def test_available_accel_puts_the_binding_wheel_at_its_friction():
    w = make(mu_prior=0.8)
    for ux, uy in ((1.0, 0.0), (0.0, 1.0), (math.sqrt(0.5), -math.sqrt(0.5))):
        a = w.available_accel(ux, uy)
        N = w.loads(a * ux, a * uy)
        f = [w._ft[i][0] * a * ux + w._ft[i][1] * a * uy for i in range(3)]
        usage = [abs(f[i]) / (0.8 * N[i]) for i in range(3)]
        assert max(usage) == pytest.approx(1.0, rel=1e-9)
    # three wheels at 120 deg, equal loads: 0.5 mu g along x, more along y (design.md 7)
    flat = make(h_cog=0.0)
    assert flat.available_accel(1.0, 0.0) == pytest.approx(0.5 * 0.8 * 9.81, rel=1e-9)
    assert flat.available_accel(0.0, 1.0) == pytest.approx(0.8 * 9.81 / math.sqrt(3), rel=1e-9)


def test_planner_limit_is_the_lower_of_scenario_and_floor():
    w = make()
    floor = min(w.available_accel(1, 0), w.available_accel(-1, 0)) * w.p.plan_margin
    assert w.planner_a_max(6.0, (5.0, 0.0), 0.0) == pytest.approx(floor)
    assert w.planner_a_max(1.0, (5.0, 0.0), 0.0) == 1.0
    assert w.planner_a_max(6.0, (0.0, 0.0), 0.0) == 6.0   # no direction: unchanged


def test_pi_estimate_a_spinning_wheel_loses_friction_and_grip_comes_back():
    """The slip controller's integral as the estimate (traction.estimate = "pi", before issue 17)."""
    w = make(slip_target=0.1, kp=3.0, ki=30.0, recover_rate=1.0, estimate="pi", share_floor=False)
    none = (0.0, 0.0, 0.0)
    w.update(none, (0.0, 0.0), none)
    w.limit([40.0, 0.0, 0.0], none)                      # wheel 2 at its limit, pushing +x
    lim0 = w._f_lim[1]
    for _ in range(50):                                  # wheel 2 spins at slip 0.4, delivering 30 N
        w.update((0.0, 0.4, 0.0), (0.0, 0.0), (0.0, 30.0, 0.0))
        w.limit([40.0, 0.0, 0.0], none)
    assert w.mu[1] < 0.8 - 0.3
    assert w._f_lim[1] < lim0 * 0.5
    assert w.flags[1] and not w.flags[0]
    assert w.mu_plan[1] == pytest.approx(w.mu[1])        # the planner follows a fall at once
    mu_low = w.mu[1]
    for _ in range(300):                                 # cruising: no evidence, nothing forgotten
        w.update(none, (0.0, 0.0), none)
        w.limit([0.0, 0.0, 0.0], none)
    assert w.mu[1] == pytest.approx(mu_low, abs=0.005)   # (the first tick still had the spin's evidence)
    for _ in range(2000):                                # grip again, pushing hard below the target
        w.update((0.0, 0.02, 0.0), (0.0, 0.0), (0.0, 0.9 * w.mu[1] * w.N[1], 0.0))
        w.limit([40.0, 0.0, 0.0], none)
    assert w.mu[1] == pytest.approx(0.8)                 # probed back up to the prior, not beyond
    assert w.mu_plan[1] <= w.mu[1]


@pytest.mark.parametrize("opt, value, text", [
    ("slip_target", 0.6, "traction.slip_target: must be in (0, 0.5)"),
    ("slip_target", 0.0, "traction.slip_target"),
    ("kp", -1.0, "traction.kp: must be >= 0"),
    ("plan_margin", 0.0, "traction.plan_margin"),
    ("mu_prior", 5.0, "traction.mu_prior: must be in (0, 3], got 5.0"),
    ("mu_prior", 0.04, "traction.mu_min, mu_prior, mu_max: need 0 < mu_min <= mu_prior <= mu_max <= 3"),
    ("slip_flag", 0.05, "traction.slip_flag: must be in (slip_target, 1]"),
    ("ki", "fast", "traction.ki: expected a number"),
    ("ki", math.nan, "traction.ki"),
])
def test_bad_options_get_field_named_errors(opt, value, text):
    with pytest.raises(CosimError, match=re.escape(text)):
        WheelTractionParams(**{opt: value})


def test_unknown_option_is_named():
    from cosim.system.motion_blocks import MotionConfig

    with pytest.raises(CosimError, match="traction.eps_slip: not an option of the wheel method"):
        MotionConfig.from_sections({}, {"method": "wheel", "eps_slip": 0.2})


import re  # noqa: E402


# -- issue 17: the rim-speed loop, the pushed-pi and measured estimates, the braking hold ----------
def _push_x(w, slip2, force2, rim=None, ground=None, ticks=1):
    """Wheel 2 (drive direction +x) pushing the robot along +x: its slip and delivered force."""
    for _ in range(ticks):
        w.update((0.0, slip2, 0.0), (0.0, 0.0), (0.0, force2, 0.0), rim, ground)
        w.limit([40.0, 0.0, 0.0], (0.0, 0.0, 0.0))


def test_the_rim_loop_drives_a_spinning_wheel_back_to_the_slip_target():
    w = make(slip_target=0.1, recovery_tau=0.01)
    _push_x(w, 0.0, 0.0)                                  # wheel 2 pushes: its force sign is +
    ground = (0.0, 2.0, 0.0)
    _push_x(w, 0.5, 10.0, rim=(0.0, 4.0, 0.0), ground=ground)
    # rim target = ground + target x max(|ground|, v_eps) = 2.2 m/s: the rim is 1.8 m/s past it
    assert w.rim_correction[1] == pytest.approx(-(4.0 - 2.2) / 0.01)
    assert w.rim_correction[0] == w.rim_correction[2] == 0.0
    _push_x(w, 0.05, 30.0, rim=(0.0, 2.1, 0.0), ground=ground)   # below the target: no loop
    assert w.rim_correction == [0.0, 0.0, 0.0]
    off = make(slip_target=0.1, recovery_tau=0.0)
    _push_x(off, 0.0, 0.0)
    _push_x(off, 0.5, 10.0, rim=(0.0, 4.0, 0.0), ground=ground)
    assert off.rim_correction == [0.0, 0.0, 0.0]


def test_the_rim_correction_is_the_torque_of_the_wheels_own_inertia():
    """tau_i = f_i r + J_wheel (rim acceleration + correction) / r: the correction adds J d / r."""
    import numpy as np

    from cosim.control.allocation import voltages_core, voltages_dw_core

    alloc = Allocation(AllocationParams(U_max=1e6, I_max=1e6))
    a, e = (1.0, 0.5, 0.2), (0.3, -0.2, 0.1)
    base, corr = np.zeros(9), np.zeros(9)
    voltages_core(alloc.k, *a, *e, base, 0)
    d = (-50.0, 0.0, 20.0)
    voltages_dw_core(alloc.k, *a, *e, *d, corr, 0)
    p = alloc.p
    for i in range(3):
        assert corr[3 + i] - base[3 + i] == pytest.approx(p.J_wheel * d[i] / p.r_wheel)
        assert corr[6 + i] == base[6 + i]                 # the contact force is the allocation's


def test_pushed_pi_learns_only_from_a_wheel_that_pushes():
    """A slip read on a wheel that carries no force (the robot turning, a heading error) is no
    evidence about the floor; the same slip on a wheel driven at its limit is."""
    idle = make(slip_target=0.1, estimate="pushed-pi")
    for _ in range(50):                                   # no force commanded at all
        idle.update((0.0, 0.4, 0.0), (0.0, 0.0), (0.0, 0.0, 0.0))
        idle.limit([0.0, 0.0, 0.0], (0.0, 0.0, 0.0))
    assert idle.mu[1] == pytest.approx(0.8)
    old = make(slip_target=0.1, estimate="pi")            # the estimate before issue 17 falls
    for _ in range(50):
        old.update((0.0, 0.4, 0.0), (0.0, 0.0), (0.0, 0.0, 0.0))
        old.limit([0.0, 0.0, 0.0], (0.0, 0.0, 0.0))
    assert old.mu[1] < 0.5
    pushed = make(slip_target=0.1, estimate="pushed-pi")
    _push_x(pushed, 0.0, 0.0)                             # commanded to its limit
    _push_x(pushed, 0.4, 30.0)
    assert pushed.mu[1] == pytest.approx(0.8 - 30.0 * 0.3 * 1e-3)   # ki (target - slip) dt


def test_measured_estimate_falls_to_what_the_wheel_transmits_and_probes_up_below_the_target():
    w = make(slip_target=0.1, estimate="measured", recover_rate=1.0)
    _push_x(w, 0.0, 0.0)
    N = w.N[1]
    for _ in range(300):                                  # past the target, delivering 0.45 N
        _push_x(w, 0.15, 0.45 * N)
    assert w.mu[1] == pytest.approx(0.45, abs=0.01)
    before = w.mu[1]
    for _ in range(200):                                  # at its limit, far below the target
        _push_x(w, 0.02, w._f_lim[1])
    assert w.mu[1] > before + 0.1                         # up to 4x recover_rate, to the motor's limit
    assert w.mu[1] <= w.p.mu_max


def test_measured_share_caps_a_wheel_without_evidence_at_the_floor_the_others_measured():
    w = make(slip_target=0.1, estimate="measured", share_floor=True)
    _push_x(w, 0.0, 0.0)
    for _ in range(100):
        _push_x(w, 0.15, 0.3 * w.N[1])
    assert w.mu[1] == pytest.approx(0.3, abs=0.01)
    assert w.mu[0] == pytest.approx(0.8) and w.mu_eff[0] == pytest.approx(w.mu[1])   # untested: the floor
    solo = make(slip_target=0.1, estimate="measured", share_floor=False)
    _push_x(solo, 0.0, 0.0)
    for _ in range(100):
        _push_x(solo, 0.15, 0.3 * solo.N[1])
    assert solo.mu_eff[0] == pytest.approx(0.8)


def test_brake_hold_keeps_the_planned_deceleration_while_the_wheels_can_give_it():
    for hold in (True, False):
        w = make(brake_hold=hold, plan_margin=0.9)
        a0 = w.planner_a_max(6.0, (5.0, 0.0), 0.0, braking=False)
        avail = min(w.available_accel(1, 0), w.available_accel(-1, 0))
        assert a0 == pytest.approx(0.9 * avail)
        # the floor's estimate falls by 5 %: within the margin
        w._s[3:6] *= 0.95                                 # mu_plan (the planner's friction)
        a1 = w.planner_a_max(6.0, (5.0, 0.0), 0.0, braking=True)
        avail1 = min(w.available_accel(1, 0), w.available_accel(-1, 0))
        assert avail1 < avail and 0.9 * avail1 < a0 < avail1
        if hold:
            assert a1 == pytest.approx(a0)                # the plan the braking started with
        else:
            assert a1 == pytest.approx(0.9 * avail1)
        w._s[3:6] *= 0.8                                  # now below the plan: it must fall
        a2 = w.planner_a_max(6.0, (5.0, 0.0), 0.0, braking=True)
        assert a2 < a1 and a2 <= min(w.available_accel(1, 0), w.available_accel(-1, 0)) + 1e-12


@pytest.mark.parametrize("opt, value, text", [
    ("estimate", "guess", "traction.estimate: expected 'measured', 'pi' or 'pushed-pi', got 'guess'"),
    ("share_floor", 1, "traction.share_floor: expected true or false"),
    ("brake_hold", "yes", "traction.brake_hold: expected true or false"),
    ("recovery_tau", -0.01, "traction.recovery_tau: must be >= 0"),
    ("h_cog_min", 0.3, "traction.h_cog_min: must be -1 (off) or in [0, h_cog]"),
    ("drive_margin", 2.0, "traction.drive_margin: must be in [0, 1.5], got 2.0"),
    ("push_slip_target", 0.6, "traction.push_slip_target: must be in [0, 0.5), got 0.6"),
    ("push_turn", 1, "traction.push_turn: expected true or false"),
    ("spin_cap", -1.0, "traction.spin_cap: must be >= 0"),
    ("brake_slip_target", 0.5, "traction.brake_slip_target: must be in [0, 0.5), got 0.5"),
    ("follow_delivered", -0.1, "traction.follow_delivered: must be in [0, 10] s, got -0.1"),
    ("follow_delivered", "fast", "traction.follow_delivered: expected a number"),
])
def test_issue_17_options_get_field_named_errors(opt, value, text):
    with pytest.raises(CosimError, match=re.escape(text)):
        WheelTractionParams(**{opt: value})


# -- issue 17, second round: spins on a far worse floor, driving apart from braking, the height range
def test_spin_pushed_a_wheel_that_spins_with_a_small_share_of_its_limit_is_evidence():
    """A wheel on a floor far below its estimate spins while commanded a small share of a limit that
    is too high: not "pushed" (half its limit), so before spin_pushed its estimate never fell."""
    for sp, falls in ((0.0, False), (0.3, True)):
        w = make(slip_target=0.1, spin_pushed=sp)
        for _ in range(50):                               # wheel 2 asked for 10 % of its limit, spinning
            w.update((0.0, 0.8, 0.0), (0.0, 0.0), (0.0, 2.0, 0.0))
            w.limit([1.0, 0.0, 0.0], (0.0, 0.0, 0.0))
        assert (w.mu[1] < 0.5) is falls, (sp, w.mu)
    low = make(slip_target=0.1, spin_pushed=0.3)
    for _ in range(50):                                   # a slip read high below the threshold: nothing
        low.update((0.0, 0.25, 0.0), (0.0, 0.0), (0.0, 2.0, 0.0))
        low.limit([1.0, 0.0, 0.0], (0.0, 0.0, 0.0))
    assert low.mu[1] == pytest.approx(0.8)


def test_spin_cap_limits_a_spinning_wheel_to_the_force_it_delivers():
    for cap in (0.0, 2.0):
        w = make(slip_target=0.1, spin_cap=cap, mu_min=0.05)
        _push_x(w, 0.0, 0.0)
        _push_x(w, 0.5, 3.0)                              # past 2 x the target, delivering 3 N
        if cap:
            assert w._f_lim[1] == pytest.approx(3.0)
        else:
            assert w._f_lim[1] == pytest.approx(max(0.05, w.mu[1] - 3.0 * 0.4) * w.N[1])
        _push_x(w, 0.15, 3.0)                             # past the target, short of 2 x: the estimate's
        assert w._f_lim[1] > 3.0


def test_drive_margin_gives_the_accelerating_phases_their_own_limit():
    off = make(h_cog=0.2)
    a = off.planner_a_max(6.0, (5.0, 0.0), 0.0)
    assert off.a_drive == pytest.approx(a)                # one a_max both ways
    on = make(h_cog=0.2, drive_margin=1.0, plan_margin=0.9)
    b = on.planner_a_max(6.0, (5.0, 0.0), 0.0)
    assert b == pytest.approx(0.9 * on.available_accel(-1.0, 0.0))    # braking alone decides when to brake
    assert on.a_drive == pytest.approx(on.available_accel(1.0, 0.0))  # driving: all the wheels give


def test_h_cog_min_plans_with_the_lower_of_the_two_heights_load_transfer():
    """A friction learnt while driving, through the load model of h_cog, predicts a braking limit that
    a lower centre of mass does not give: with h_cog_min the planner takes the lower."""
    res = {}
    for hlo in (-1.0, 0.05):
        w = make(h_cog=0.2, h_cog_min=hlo, slip_target=0.1)
        ax = 2.0
        for _ in range(100):                              # every wheel past its target while driving +x
            w.update((0.2, 0.2, 0.2), (ax, 0.0), (5.0, 30.0, 5.0))
            w.limit([40.0, 0.0, 0.0], (0.0, 0.0, 0.0))
        res[hlo] = (w.planner_a_max(6.0, (5.0, 0.0), 0.0), w.mu)
    assert res[-1.0][1] == pytest.approx(res[0.05][1])    # the same estimates
    assert res[0.05][0] < res[-1.0][0]                    # a lower (more careful) plan
