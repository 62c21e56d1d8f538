"""The physical bound (cosim/analysis/bound.py): the tyre peak, limits that hold, monotone in friction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.api import load_scenario, override
from cosim.analysis.bound import Robot, min_time, physical_bound


def test_mu_peak_is_the_maximum_of_the_burckhardt_curve():
    rb = Robot()
    lam = np.linspace(0.0, 1.0, 200001)
    mu = rb.c1 * (1 - np.exp(-rb.c2 * lam)) - rb.c3 * lam
    assert rb.mu_peak == pytest.approx(mu.max(), rel=1e-9)
    assert rb.mu_peak == pytest.approx(0.80, abs=0.005)      # design.md 7: peak 0.8


def test_short_move_is_friction_limited_and_between_the_constant_accel_times():
    rb = Robot(h_cog=0.0)                       # no load transfer: 0.5 mu g both ways along x
    a = 0.5 * rb.mu_peak * rb.g
    d = 0.2                                     # short: far from v_max and the motor's speed limit
    t = min_time(rb, d, (1.0, 0.0), v_max=3.0)
    assert t == pytest.approx(2.0 * math.sqrt(d / a), rel=2e-3)


def test_bound_respects_v_max_and_grows_on_a_slippery_floor():
    sc = load_scenario("sprint")
    t = physical_bound(sc)
    assert t > 5.0 / 3.0                                         # never faster than v_max all the way
    assert t == pytest.approx(2.42, rel=0.01)                    # the oracle on the FMUs: 2.42 s
    wet = physical_bound(override(sc, ["plant.mu.c1=0.5"]))
    assert wet > t


# ------------------------------------------------------------------------------------------------
# Issue 17: a bound that is a bound everywhere (surface events in braking, prescient / causal,
# turning moves), cross-checked against an independent DP.

from cosim.analysis.bound import Move, _accel_limits, _Limits, _Motor, bounds  # noqa: E402
from cosim.config.scenario import variant  # noqa: E402


def scenario(base="sprint", sets=(), events=(), target=None):
    return variant(base, sets, events, target)


def loss(t, scale=0.4, wheels=(1, 2, 3)):
    return {"t": t, "surface": {"wheels": list(wheels), "mu_scale": scale}}


@pytest.mark.parametrize("name, before", [("sprint", 2.43184), ("wet-patch", 2.50684), ("x-move", 2.25445),
                                          ("xy-move", 2.48385)])
def test_figures_without_a_braking_event_are_those_of_the_former_bound(name, before):
    b = bounds(load_scenario(name))
    assert abs(b.causal_s - before) < 1e-3                      # the former forward/backward pass
    assert b.causal_s == pytest.approx(b.prescient_s, abs=1e-9)
    assert b.causal_s == physical_bound(load_scenario(name))
    assert b.overshoot_m == 0.0


def test_closed_form_limits_equal_the_bisected_feasibility_test():
    rb = Robot(h_cog=0.2, R=(0.2, 0.21, 0.19))
    motor = _Motor(rb, 5.0)
    v = np.array([0.0, 0.4, 1.3, 2.2, 2.9, 3.3])
    for u in ((1.0, 0.0), (0.0, -1.0), (-0.6, 0.8), (0.28, 0.96)):
        for floor in ((1.0, 1.0, 1.0), (1.0, 0.3, 1.0), (0.5, 0.5, 0.35)):
            lim = _Limits(rb, u)
            drive, brake = _accel_limits(rb, motor, u, v, floor)
            ref_d = [lim.max_accel(x, floor, 1.0) for x in v]
            ref_b = [lim.max_accel(x, floor, -1.0) for x in v]
            np.testing.assert_allclose(drive, ref_d, atol=5e-4)   # the bisection's and the 1 mm/s grid's
            np.testing.assert_allclose(brake, ref_b, atol=5e-4)


def test_grip_loss_while_braking_is_slower_than_no_loss_and_causal_overshoots():
    base = bounds(scenario())
    b = bounds(scenario(events=[loss(1.9)]))                     # the case: 2.432 s was no bound
    assert b.nominal_s == pytest.approx(base.causal_s)
    assert b.causal_s > b.prescient_s > base.causal_s + 0.3      # causal 4.69 s, prescient 2.86 s
    assert b.overshoot_m > 0.5                                   # it cannot stop: 0.83 m past, and back
    assert physical_bound(scenario(events=[loss(1.9)])) == b.causal_s


@pytest.mark.parametrize("events", [
    [loss(0.5)], [loss(1.0)], [loss(1.9)], [loss(2.2, 0.3)], [loss(1.9), loss(2.0, 1.0)],
    [loss(0.3, 0.35, (3,))], [loss(1.8, 0.5, (1, 2))], [loss(0.5, 0.3, (1, 2)), loss(0.9, 1.0, (1, 2))]])
def test_causal_ge_prescient_ge_nominal_when_the_floor_only_loses_grip(events):
    b = bounds(scenario(events=events))
    assert b.causal_s >= b.prescient_s - 1e-9
    assert b.prescient_s >= b.nominal_s - 1e-9
    assert b.overshoot_m >= 0.0


def test_a_better_floor_after_the_start_is_used_by_both():
    b = bounds(scenario(sets=["plant.mu.c1=0.5"], events=[{"t": 0.5, "surface": {"wheels": [1, 2, 3],
                                                                                "mu_scale": 1.6}}]))
    assert b.prescient_s <= b.causal_s < b.nominal_s


@pytest.mark.parametrize("events", [[], [loss(1.9)], [loss(0.0, 0.35, (3,))]])
def test_bound_is_monotone_in_friction(events):
    prev = math.inf
    for c1 in (0.3, 0.4, 0.55, 0.7, 0.875, 1.0, 1.3):
        b = bounds(scenario(sets=[f"plant.mu.c1={c1}"], events=events))
        assert b.prescient_s <= prev + 1e-9                       # lower friction is never faster
        if not events or events[0]["t"] == 0.0:
            assert b.causal_s == pytest.approx(b.prescient_s, abs=1e-9)
        prev = b.prescient_s


def test_turning_move_lower_bound_is_below_every_fixed_heading():
    turn = bounds(scenario(target={"x": 5.0, "y": 0.0, "phi": math.pi}))
    assert turn.turning
    fixed = []
    for deg in range(0, 360, 10):                               # the same move at another fixed heading
        phi0 = math.radians(deg)
        sc = scenario(sets=[f"robot.phi0={phi0}"], target={"x": 5.0, "y": 0.0, "phi": phi0})
        b = bounds(sc)
        assert not b.turning
        fixed.append(b.causal_s)
    assert turn.causal_s <= min(fixed) + 1e-9                   # <= the best heading's bound
    assert turn.causal_s > 0.8 * min(fixed)                     # and not a trivial one


def test_turning_limits_are_the_projection_over_yaw_acceleration():
    """A turning move's limits (yaw_free): at each heading, the largest translational acceleration
    over every yaw acceleration, checked against a linear programme in (a, yaw acceleration) on the
    friction, load and motor constraints written out here. It is wider than the zero-yaw slice (the
    reason the yaw acceleration is left free: the relaxation must not be tighter than the robot)."""
    from scipy.optimize import linprog

    from cosim.motion.kinematics import DRIVE_DIRECTIONS, t_in_matrix, t_out_matrix

    rb = Robot(R=(0.2, 0.22, 0.19))
    motor = _Motor(rb, 5.0)
    alloc = rb.allocation()
    M, Mt = t_in_matrix(rb.R), t_out_matrix(rb.R).T
    px = [rb.R[i] * DRIVE_DIRECTIONS[i][1] for i in range(3)]
    py = [-rb.R[i] * DRIVE_DIRECTIONS[i][0] for i in range(3)]
    Ainv = np.linalg.inv(np.array([[1.0, 1.0, 1.0], px, py]))
    floor = (1.0, 0.6, 1.0)
    mu = rb.mu_peak * np.array(floor)
    wider = 0.0
    for deg in (0.0, 17.0, 30.0, 75.0, 90.0, 200.0, 325.0):
        for v in (0.5, 2.9):
            u = np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg))])
            drive, brake = _accel_limits(rb, motor, u, np.array([v]), floor, yaw_free=True)
            slice_d, slice_b = _accel_limits(rb, motor, u, np.array([v]), floor)
            fu, fr = rb.m * (Mt[:, :2] @ u), rb.J_z * Mt[:, 2]
            k = rb.J_wheel / rb.r_wheel ** 2
            gu, gr = fu + k * (M[:, :2] @ u), fr + k * M[:, 2]
            N0, Nu = Ainv[:, 0] * rb.m * rb.g, -rb.h_cog * rb.m * (Ainv[:, 1:] @ u)
            lo, hi = alloc.force_limits(list(M[:, :2] @ u * v), headroom=1.0)
            A, bb = [], []
            for i in range(3):
                A += [[fu[i] - mu[i] * Nu[i], fr[i]], [-fu[i] - mu[i] * Nu[i], -fr[i]], [-Nu[i], 0.0],
                      [gu[i], gr[i]], [-gu[i], -gr[i]]]
                bb += [mu[i] * N0[i], mu[i] * N0[i], N0[i], hi[i], lo[i]]
            for sgn, ours, sl in ((1.0, drive[0], slice_d[0]), (-1.0, brake[0], slice_b[0])):
                res = linprog([-sgn, 0.0], A_ub=A, b_ub=bb, bounds=[(None, None), (None, None)])
                assert ours == pytest.approx(max(0.0, -res.fun), abs=2e-3), (deg, v, sgn)
                assert ours >= sl - 1e-9
                wider = max(wider, ours - sl)
    assert wider > 0.05                     # the yaw acceleration does widen some headings' limits


def test_bound_agrees_with_an_independent_dynamic_programme():
    """benchmarks/bench_bound_check.py on two small cases (a 1.2 m move at v_max 1.5, a grip loss while
    braking): prescient and causal within 2 ms (the DP's 2 ms step and 2 mm/s grid; at 1 ms and
    1 mm/s the benchmark agrees within 0.5 ms on the sprint-sized cases)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_bound_check.py"
    spec = importlib.util.spec_from_file_location("bench_bound_check", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    short = {"x": 1.2, "y": 0.0}
    for sc in (scenario(sets=["planner.v_max=1.5"], target=short),
               scenario(sets=["planner.v_max=1.5"], target=short, events=[loss(0.75)])):
        rows = mod.check("test", sc, dt=2e-3, dv=2e-3, dv_tab=5e-3)
        for fig, ours, ref in rows:
            tol = 1e-3 if fig.startswith("overshoot") else 2e-3
            assert abs(ours - ref) < tol, (fig, ours, ref)
        assert len(rows) == (1 if len(sc.events) == 1 else 3)


def test_sweep_worker_bound_columns():
    from cosim.sweep.worker import METRICS, bound_figures

    assert {"bound_s", "bound_prescient_s", "bound_overshoot_m"} <= set(METRICS)
    sc = scenario(events=[loss(1.9)])
    b = bounds(sc)
    assert bound_figures(sc) == (b.causal_s, b.prescient_s, b.overshoot_m)


def test_bound_is_quick():
    import time

    for sc in (scenario(sets=["plant.mu.c1=0.61"], events=[loss(1.7)]),
               scenario(sets=["plant.mu.c1=0.62"], target={"x": 5.0, "y": 0.0, "phi": math.pi})):
        t = time.perf_counter()
        bounds(sc)
        assert time.perf_counter() - t < 2.0                       # aim < 1 s (shared 2-core machine)


def test_move_from_rest_with_no_distance_and_an_unreachable_floor():
    from cosim.errors import CosimError

    assert min_time(Robot(), 0.0, (1.0, 0.0), 3.0) == 0.0
    b = bounds(scenario(events=[loss(1.0, 0.0)]))                 # the floor vanishes: never arrives
    assert math.isinf(b.causal_s) and math.isinf(b.prescient_s)
    with pytest.raises(CosimError):
        bounds(scenario(events=[loss(0.0, 0.0)]))
    mv = Move(Robot(), 1.0, (1.0, 0.0), 2.0)
    assert mv.causal()[0] == pytest.approx(mv.rest_to_rest(mv.nominal_floor))
