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


def test_a_spinning_wheel_loses_friction_and_grip_comes_back():
    w = make(slip_target=0.1, kp=3.0, ki=30.0, recover_rate=1.0)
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
    ("mu_prior", 5.0, "traction.mu_min, mu_prior, mu_max"),
    ("ki", "fast", "traction.ki: expected a number"),
    ("ki", math.nan, "traction.ki"),
])
def test_bad_options_get_field_named_errors(opt, value, text):
    with pytest.raises(CosimError, match=re.escape(text)):
        WheelTractionParams(**{opt: value})


def test_unknown_option_is_named():
    with pytest.raises(CosimError, match="traction.eps_slip: not an option of the wheel method"):
        WheelTractionParams.from_section({"eps_slip": 0.2})


import re  # noqa: E402
