"""Traction controller (listings 7.2 and 7.8) and the options, on their own terms, plus the planner
property test over random finite inputs."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.errors import CosimError
from cosim.motion.options import MotionOptions, PlannerOptions, TractionOptions, apply_overrides
from cosim.motion.parking_brake import parking_brake
from cosim.motion.planner import MAX_BISECT, TrajectoryPlanner
from cosim.motion.traction import TractionController, detect_slip


def test_detect_slip_threshold_is_inclusive_and_symmetric():
    assert detect_slip(1.25, 1.0, 0.25) and detect_slip(0.75, 1.0, 0.25)  # exact binary values
    assert not detect_slip(1.24, 1.0, 0.25)


def test_slip_flowchart_sequence():
    tc = TractionController()
    seq = [tc.control(1.0, True) for _ in range(6)]
    # first slip near 1: standard decrease 0.1; then each decrease doubles (0.2, 0.4, ...) to 0.1
    assert [round(a, 12) for a, _ in seq[:4]] == [0.9, 0.7, 0.3, 0.1]
    assert [r for _, r in seq] == [1, 3, 3, 3, 3, 3]
    assert tc.sf_last == pytest.approx(0.1)
    # slip stops: standard positive correction halves the gap, then the rise doubles -> 1
    a1, r1 = tc.control(2.0, False)
    assert a1 == pytest.approx(2.0 * (0.1 + 0.9 / 2)) and r1 == 2
    a2, r2 = tc.control(2.0, False)
    assert a2 == pytest.approx(2.0) and r2 == 2
    assert tc.control(2.0, False) == (2.0, 0)


def test_slip_after_a_rise_takes_back_half_of_it():
    tc = TractionController()
    tc.sf_last, tc.dif_sf_last = 0.6, 0.2  # last step raised the factor by 0.2
    a, ret = tc.control(1.0, True)
    assert a == pytest.approx(0.5) and ret == 3
    tc.sf_last, tc.dif_sf_last = 1.0, 0.4  # near 1 after a positive correction of 0.4
    assert tc.control(1.0, True)[0] == pytest.approx(0.8)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.booleans(), min_size=1, max_size=200), st.booleans())
def test_safety_factor_stays_in_bounds_and_scales_a_max(slips, hold):
    tc = TractionController(TractionOptions(hold=hold, hold_ticks=7))
    for s in slips:
        a, ret = tc.control(2.5, s)
        assert 0.1 - 1e-12 <= tc.sf_last <= 1.0
        assert a == pytest.approx(2.5 * tc.sf_last)
        assert (ret in (1, 3)) == s


def test_hold_keeps_the_factor_for_hold_ticks_after_the_last_slip():
    n = 25
    tc = TractionController(TractionOptions(hold=True, hold_ticks=n))
    for _ in range(5):
        tc.control(1.0, True)
    low = tc.sf_last
    held = [tc.control(1.0, False)[0] for _ in range(n)]
    assert held == [low] * n
    assert tc.control(1.0, False)[0] > low  # the first positive correction after the hold


def test_mask_slip_ignores_slip_near_v_max():
    tc = TractionController()
    assert tc.mask_slip(True, True, 3, 5) == (False, False)
    assert (tc.roundmax_x, tc.roundmax_y) == (5, 5)
    # case 21 right after cruising (chatter): ignored while roundmax > 0, i.e. 4 more ticks
    assert [tc.mask_slip(True, False, 21, 4)[0] for _ in range(6)] == [False] * 4 + [True] * 2
    assert tc.mask_slip(True, True, 4, 22) == (True, True)  # braking: slip counts


def test_overrides_and_modes():
    opts = apply_overrides(MotionOptions(), {"planner.clamp_accel": True, "traction.eps_slip": 0.3,
                                             "traction.hold_ticks": 12})
    assert opts.planner.clamp_accel is True and opts.traction.eps_slip == 0.3
    assert opts.traction.hold_ticks == 12
    assert apply_overrides(MotionOptions(), {"traction.eps_slip": 1}).traction.eps_slip == 1.0  # an int is a number
    fixed = MotionOptions.from_mode("fixed").as_dict()
    report = MotionOptions.from_mode("report").as_dict()
    flags = [k for k, v in fixed.items() if isinstance(v, bool)]
    assert flags and all(fixed[k] for k in flags) and not any(report[k] for k in flags)
    # Strict types (issue 13): strings are not numbers or flags, floats are not tick counts; the
    # planner's sample time is the master's tick, not settable; thresholds within sane ranges.
    for bad, match in (({"planner.clamp": True}, "planner.clamp"), ({"planner.clamp_accel": "maybe"}, "maybe"),
                       ({"planner.clamp_accel": "true"}, "clamp_accel: expected true or false"),
                       ({"planner.clamp_accel": 1}, "clamp_accel: expected true or false"),
                       ({"traction.eps_slip": "0.3"}, "eps_slip: expected a number, got '0.3'"),
                       ({"traction.eps_slip": "\uff16"}, "eps_slip: expected a number"),
                       ({"traction.eps_slip": float("nan")}, "eps_slip"),
                       ({"traction.hold_ticks": 1.5}, "hold_ticks"), ({"traction.hold_ticks": 12.0}, "hold_ticks"),
                       ({"traction.hold_ticks": "12"}, "hold_ticks: expected an integer"),
                       ({"mode": "best"}, "best"), ({"planner.sample_time": 1e-300}, "sample_time: not settable"),
                       ({"planner.sample_time": 0.001}, "sample_time: not settable"),
                       ({"planner.eps_position": 1e-300}, r"eps_position: must be in \[0.0001, 0.1\] m"),
                       ({"planner.sync_precision": 5.0}, "sync_precision: must be in"),
                       ({"planner.parking_gain": 0.5}, "parking_gain: must be in"),
                       ({"traction.sf_min": 0.0}, "sf_min: must be in"),
                       ({"traction.eps_slip": 1e9}, "eps_slip: must be in")):
        with pytest.raises(CosimError, match=match):
            apply_overrides(MotionOptions(), bad)


def test_parking_brake_amplifies_only_flag_3():
    assert parking_brake(1.0, -0.5, 3, 1) == (3.0, -0.5)
    assert parking_brake(1.0, -0.5, 2, 3) == (1.0, -1.5)
    assert parking_brake(1.0, -0.5, 3, 3, enable=False) == (1.0, -0.5)


pos = st.floats(-20, 20)
vel = st.floats(-4, 4)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    st.lists(st.tuples(pos, pos, st.floats(-2, 2), st.floats(-2, 2), pos, pos, vel, vel,
                       st.floats(0.05, 4), st.floats(0.05, 5), st.sampled_from([1, 2]),
                       st.booleans(), st.booleans()), min_size=1, max_size=8),
    st.booleans(),
)
def test_planner_is_total_on_finite_input(ticks, clamp):
    """Never raises, finite outputs, ETA >= 0, bisection ends, factor in [0.1, 1], clamp holds."""
    planner = TrajectoryPlanner(PlannerOptions(clamp_accel=clamp))
    for xr, yr, vxr, vyr, x, y, vx, vy, v_max, a_max, rid, sx, sy in ticks:
        o = planner.step(xr, yr, vxr, vyr, x, y, vx, vy, v_max, a_max, rid, (sx, sy))
        assert math.isfinite(o.ax) and math.isfinite(o.ay) and math.isfinite(o.eta)
        assert o.eta >= 0.0
        assert 0 <= o.bisect_iters <= MAX_BISECT + 1
        assert 0.1 * a_max - 1e-12 <= o.a_max <= a_max
        if clamp:
            assert abs(o.ax) <= o.a_max and abs(o.ay) <= o.a_max


def test_settle_paces_the_decrease_in_standard_steps():
    from cosim.motion.options import TractionOptions
    from cosim.motion.traction import TractionController

    opt = TractionOptions(settle=True, settle_ticks=30)
    tc = TractionController(opt)
    sfs = []
    for _ in range(200):   # slip on every tick
        tc.control(1.0, True)
        sfs.append(tc.sf_last)
    sfs = sfs
    steps = [i for i in range(1, len(sfs)) if sfs[i] != sfs[i - 1]]
    # one standard decrement per settle period (no doubling), until sf_min
    assert all(b - a == opt.settle_ticks + 1 for a, b in zip(steps, steps[1:]))
    assert all(abs((sfs[i - 1] - sfs[i]) - opt.eps_stand_val) < 1e-12 for i in steps)
    assert sfs[0] == 1.0 - opt.eps_stand_val and min(sfs) >= opt.sf_min
    # without settle, the report's doubling reaches sf_min in four ticks
    tc2 = TractionController(TractionOptions())
    for _ in range(4):
        tc2.control(1.0, True)
    assert tc2.sf_last == opt.sf_min


def test_one_sided_slip_test_ignores_a_body_that_accelerates_more_than_commanded():
    from cosim.motion.traction import detect_slip

    assert detect_slip(2.0, 1.0, 0.2) and not detect_slip(2.0, 1.0, 0.2, one_sided=True)
    assert detect_slip(0.5, 1.0, 0.2, one_sided=True)          # shortfall while accelerating
    assert detect_slip(-0.5, -1.0, 0.2, one_sided=True)        # shortfall while braking
    assert not detect_slip(-1.5, -1.0, 0.2, one_sided=True)    # brakes harder than asked
