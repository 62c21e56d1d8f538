"""The appendix C planner checked on its own terms: each case's estimate obeys constant-acceleration
kinematics, calculate_time's ETA is the time of the bang-coast-bang profile, mirror symmetry,
the overshoot flags, final-velocity handling, the keeper, independence of instances, bad input."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.errors import CosimError
from cosim.motion.ideal_plant import IdealPlant
from cosim.motion.options import PlannerOptions
from cosim.motion.parking_brake import parking_brake
from cosim.motion.planner import TrajectoryPlanner, calculate_time, check_case

T, EP, EV = 0.001, 0.005, 0.0025


def _ct(wf, wodot, wfdot, v, a, **kw):
    return calculate_time(wf, wodot, wfdot, v, a, EP, EV, T, **kw)


@settings(max_examples=300, deadline=None)
@given(
    wf=st.floats(-5, 5), wodot=st.floats(-3, 3), wfdot=st.floats(-1, 1),
    v=st.floats(0.2, 3), a=st.floats(0.2, 4),
)
def test_each_case_estimate_obeys_kinematics(wf, wodot, wfdot, v, a):
    conv, case, q, t_a, w_a, wd_a = check_case(wf, wodot, wfdot, v, a, 0.0, 0.0, 0.0, 0.0, EP, EV, T)
    if conv or case == -1:
        return
    assert t_a >= -EV / a  # only case 3 just below v_max may estimate a (tiny) negative time
    if case == 3:  # cruise at v_max: distance = v_max * time (plus the listing's EPS)
        assert w_a == pytest.approx(math.copysign(v, wd_a) * t_a, abs=1e-9)
    else:  # constant acceleration q over t_a from wodot to wdot_accnt
        assert abs(q) == pytest.approx(a)
        assert wd_a == pytest.approx(wodot + q * t_a, abs=1e-9)
        assert w_a == pytest.approx(wodot * t_a + 0.5 * q * t_a * t_a, abs=1e-9)


@pytest.mark.parametrize("dist", [0.05, 0.3, 0.99, 1.01, 2.0, 7.5])
def test_eta_is_the_time_of_the_trapezoidal_profile(dist):
    v, a = 1.0, 1.0
    expect = dist / v + v / a if dist > v * v / a else 2.0 * math.sqrt(dist / a)
    eta, q, flag, case, n = _ct(dist, 0.0, 0.0, v, a)
    assert eta == pytest.approx(expect, rel=1e-9, abs=1e-9)
    assert q == a and flag == 0 and case == (21 if dist > v * v / a else 22)


@settings(max_examples=200, deadline=None)
@given(wf=st.floats(0.01, 5), wodot=st.floats(-2, 2), v=st.floats(0.3, 3), a=st.floats(0.3, 3))
def test_mirrored_move_has_same_eta_and_opposite_acceleration(wf, wodot, v, a):
    e1, q1, f1, c1, _ = _ct(wf, wodot, 0.0, v, a)
    e2, q2, f2, c2, _ = _ct(-wf, -wodot, 0.0, v, a)
    assert e1 == pytest.approx(e2, abs=1e-12) and q1 == pytest.approx(-q2, abs=1e-12)
    assert c1 == c2
    assert f1 == f2 if f1 in (0, 3) else {f1, f2} == {1, 2}  # 1 (braking forward) mirrors to 2


def test_overshoot_flags():
    # braking in time (case 4): flag 1, or 2 for the mirrored move; estimate converges
    eta, q, flag, case, _ = _ct(0.5, 1.0, 0.0, 1.0, 1.0)
    assert (case, flag, q) == (4, 1, -1.0) and eta == pytest.approx(1.0)
    assert _ct(-0.5, -1.0, 0.0, 1.0, 1.0)[2] == 2
    # too fast to stop in the distance left: the second estimate step is not converged -> 3
    assert _ct(0.2, 1.0, 0.0, 1.0, 1.0)[2] == 3
    # too fast for v_max (case 5) with a long way to go: 3 as well
    eta, q, flag, case, _ = _ct(3.0, 1.5, 0.0, 1.0, 1.0)
    assert (case, flag) == (5, 3)
    # report bug: a cruise correction just above v_max flags 3; the option removes it
    assert _ct(3.0, 1.0 + 1e-4, 0.0, 1.0 + 2e-4, 1.0)[2:4] == (0, 3)  # below v_max: q > 0, no flag
    assert _ct(3.0, 1.0, 0.0, 1.0 - 1e-4, 1.0, h0=0.01)[2:4] == (3, 3)
    assert _ct(3.0, 1.0, 0.0, 1.0 - 1e-4, 1.0, h0=0.01, cruise_flag=False)[2:4] == (0, 3)


def test_unconverged_estimate_gives_eta_zero_in_report_mode():
    # a final velocity above the axis's v_max: the estimate alternates 21/3 and never converges
    eta, *_, n = _ct(1.0, 0.0, 1.0, 0.5, 1.0)
    eta_fixed, *_ = _ct(1.0, 0.0, 1.0, 0.5, 1.0, eta_fix=True)
    assert n == 10 and eta == 0.0 and eta_fixed > 1.0 / 0.5
    eta_ok, *_, n_ok = _ct(1.0, 0.0, 0.4, 0.5, 1.0)  # feasible final velocity: converges
    assert n_ok < 10 and eta_ok > 1.0 / 0.5


def _drive(planner, target, steps, v_max=1.0, a_max=1.0, robot_id=2, final=(0.0, 0.0)):
    plant = IdealPlant()
    outs = []
    for _ in range(steps):
        o = planner.step(target[0], target[1], final[0], final[1], plant.x, plant.y, plant.vx, plant.vy,
                         v_max, a_max, robot_id)
        ax, ay = parking_brake(o.ax, o.ay, o.overshoot_x, o.overshoot_y)
        outs.append((o, plant.x, plant.y, plant.vx, plant.vy))
        plant.step(ax, ay, 0.001)
    return plant, outs


def test_move_reaches_target_and_first_eta_predicts_arrival():
    planner = TrajectoryPlanner()
    plant, outs = _drive(planner, (2.0, 0.0), 4000)
    assert abs(plant.x - 2.0) <= 0.005 and plant.vx == pytest.approx(0.0, abs=1e-9)
    t_conv = next(k for k, (o, *_) in enumerate(outs) if o.branch == 1) * 0.001
    # the first ETA (3 s: 1 s up, 1 s cruise, 1 s down) vs entering the converged band at 5 mm
    assert outs[0][0].eta == pytest.approx(3.0, abs=1e-9)
    assert 3.0 - math.sqrt(2 * 0.005 / 1.0) - 0.003 <= t_conv <= 3.0


def test_final_velocity_is_met_at_the_target():
    planner = TrajectoryPlanner()
    plant, outs = _drive(planner, (2.0, 0.0), 4000, final=(0.5, 0.0))
    k = next(k for k, (o, x, *_) in enumerate(outs) if abs(2.0 - x) <= 0.005)
    assert abs(outs[k][3] - 0.5) < 0.3  # the report's EPSILON_VELOCITY_CONVERGED2 criterion
    assert outs[k][3] == pytest.approx(0.5, abs=0.01)


def test_keeper_axes_are_not_synchronised():
    o_field = TrajectoryPlanner().step(2, 1, 0, 0, 0, 0, 0, 0, 1.0, 1.0, 2)
    o_keeper = TrajectoryPlanner().step(2, 1, 0, 0, 0, 0, 0, 0, 1.0, 1.0, 1)
    assert (o_keeper.ax, o_keeper.ay) == (1.0, 1.0)  # full a_max on both axes
    assert math.hypot(o_field.ax, o_field.ay) == pytest.approx(1.0)
    assert o_field.ay / o_field.ax == pytest.approx(0.5, rel=1e-3)  # along the line to the target
    assert o_field.eta_x == pytest.approx(o_field.eta_y, abs=0.001)


def test_instances_are_independent():
    a, b = TrajectoryPlanner(), TrajectoryPlanner()
    _, alone = _drive(TrajectoryPlanner(), (2.0, 1.0), 300)
    pa, pb = IdealPlant(), IdealPlant()
    for k in range(300):
        oa = a.step(2, 1, 0, 0, pa.x, pa.y, pa.vx, pa.vy, 1.0, 1.0)
        ob = b.step(-1, 3, 0, 0, pb.x, pb.y, pb.vx, pb.vy, 1.0, 1.0)
        assert oa == alone[k][0]
        pa.step(*parking_brake(oa.ax, oa.ay, oa.overshoot_x, oa.overshoot_y), 0.001)
        pb.step(*parking_brake(ob.ax, ob.ay, ob.overshoot_x, ob.overshoot_y), 0.001)
    assert a.alpha != b.alpha


def test_clamp_option_removes_the_case_3_peak():
    for clamp in (False, True):
        planner = TrajectoryPlanner(PlannerOptions(clamp_accel=clamp))
        _, outs = _drive(planner, (2.0, 0.0), 3500)
        peak = max(abs(o.ax) for o, *_ in outs)
        assert (peak <= 1.0) if clamp else (peak > 1.5)


def test_bad_input_is_named():
    p = TrajectoryPlanner()
    with pytest.raises(CosimError, match="planner.vx"):
        p.step(1, 0, 0, 0, 0, 0, float("nan"), 0, 1, 1)
    with pytest.raises(CosimError, match="a_max=0"):
        p.step(1, 0, 0, 0, 0, 0, 0, 0, 1, 0.0)
    with pytest.raises(CosimError, match="planner.x_ref"):
        p.step(float("inf"), 0, 0, 0, 0, 0, 0, 0, 1, 1)


def test_snapped_final_velocity_above_a_small_v_max_stays_defined():
    # v_max 0.3: the 0.3 m/s snap of a 0.2 m/s final velocity reaches v_max (the C: acos(1), then /0)
    o = TrajectoryPlanner().step(1.0, 0.5, 0.2, 0.0, 0, 0, 0, 0, 0.3, 1.0)
    assert math.isfinite(o.ax) and math.isfinite(o.ay) and o.eta > 0
