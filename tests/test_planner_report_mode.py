"""Report mode is appendix C wherever the C is defined (issue 12): the final velocities are scaled to
0.8 v_max a second time, after the 0.3 m/s snap, only where the snap pushes a component to or past
v_max (there the C divides by zero); anything beyond that is the named option
planner.rescale_after_snap."""

import math

import pytest

from cosim.motion.options import MotionOptions, PlannerOptions, TractionOptions
from cosim.motion.planner import TrajectoryPlanner, final_velocities

E_V2 = 0.3  # EPSILON_VELOCITY_CONVERGED2


def appendix_c(xfdot, yfdot, v_max):
    """The lines of appendix C (mdlOutputs, "check feasibility of final velocities"), transcribed."""
    v_max_d = math.sqrt(xfdot * xfdot + yfdot * yfdot)
    if v_max_d > 0.8 * v_max:
        xfdot = xfdot * (0.8 * v_max) / v_max_d
        yfdot = yfdot * (0.8 * v_max) / v_max_d
    out = []
    for v in (xfdot, yfdot):
        if abs(v) < 0.5 * E_V2:
            v = 0.0
        elif v > 0:
            v = max(v, E_V2)
        else:
            v = min(v, -E_V2)
        out.append(v)
    return tuple(out)


def test_the_issue_case_is_the_c():
    # v_max 0.87 m/s, final velocity (0.66, -0.23): scaled to 0.8 v_max, then y snapped to -0.3;
    # the C goes on with that (speed 0.72 > 0.8 v_max = 0.696) and is well defined there.
    c = appendix_c(0.66, -0.23, 0.87)
    assert c[1] == -0.3 and math.hypot(*c) > 0.8 * 0.87
    assert final_velocities(0.66, -0.23, 0.87, E_V2) == c
    # the named option scales it once more
    fixed = final_velocities(0.66, -0.23, 0.87, E_V2, rescale_after_snap=True)
    assert math.hypot(*fixed) == pytest.approx(0.8 * 0.87) and fixed != c


def test_the_guard_stays_where_the_c_divides_by_zero():
    # v_max 0.25: the snap pushes y to 0.3 >= v_max, where the C computes asin(> 1) = NaN
    c = appendix_c(0.0, 0.2, 0.25)
    assert abs(c[1]) >= 0.25
    g = final_velocities(0.0, 0.2, 0.25, E_V2)
    assert math.hypot(*g) == pytest.approx(0.8 * 0.25)
    p = TrajectoryPlanner(PlannerOptions(), TractionOptions())
    for _ in range(50):
        o = p.step(1.0, 1.0, 0.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.25, 1.0)
        assert all(math.isfinite(v) for v in (o.ax, o.ay, o.eta))


@pytest.mark.parametrize("v_max", [0.4, 0.6, 0.87, 1.0, 2.0, 3.0])
@pytest.mark.parametrize("final", [(0.66, -0.23), (0.2, 0.2), (-0.5, 0.16), (1.5, 0.1)])
def test_report_mode_equals_the_c_wherever_it_is_defined(v_max, final):
    c = appendix_c(*final, v_max)
    if max(abs(c[0]), abs(c[1])) < v_max:
        assert final_velocities(*final, v_max, E_V2) == c


def test_issue_case_eta_differs_between_report_mode_and_the_option():
    def eta(rescale):
        p = TrajectoryPlanner(PlannerOptions(rescale_after_snap=rescale), TractionOptions())
        return p.step(3.0, 0.5, 0.66, -0.23, 0.0, 0.0, 0.0, 0.0, 0.87, 1.0).eta

    report, rescaled = eta(False), eta(True)
    assert math.isfinite(report) and math.isfinite(rescaled)
    assert report == pytest.approx(4.1252, abs=5e-4) and rescaled == pytest.approx(4.1136, abs=5e-4)


def test_fixed_mode_switches_the_option_on():
    assert MotionOptions.from_mode("fixed").planner.rescale_after_snap
    assert not MotionOptions.from_mode("report").planner.rescale_after_snap
