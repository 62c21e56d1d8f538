"""Phimaker and preprocessor: a heading turn follows the bang-coast-bang law and takes the short way."""

import math

import pytest

from cosim.errors import CosimError
from cosim.motion.kinematics import wrap_angle
from cosim.motion.phimaker import PhiMaker
from cosim.motion.preprocessor import DRIBBLING, DRIVING, MotionLimits, TrajectoryPreprocessor


def _turn(phi0, phi_ref, w_max=4.0, dw_max=8.0, steps=3000):
    pm, phi, w, dt = PhiMaker(), phi0, 0.0, 0.001
    first = None
    for _ in range(steps):
        o = pm.step(phi_ref, phi, w, w_max, dw_max)
        first = first or o
        phi += w * dt + 0.5 * o.phiddot * dt * dt
        w += o.phiddot * dt
    return first, phi, w


def test_turn_converges_with_the_profile_eta():
    first, phi, w = _turn(0.0, 1.0)
    d, v, a = 1.0, 4.0, 8.0  # v^2/a = 2 > 1: triangular profile
    assert first.eta == pytest.approx(2.0 * math.sqrt(d / a))
    assert first.case == 22 and first.phiddot == a
    assert abs(wrap_angle(1.0 - phi)) <= 0.005 and abs(w) < 1e-9


def test_turn_takes_the_short_way_round():
    first, phi, w = _turn(3.0, -3.0)  # 0.28 rad through +pi, not 6 rad back
    assert first.phiddot > 0
    assert abs(wrap_angle(-3.0 - phi)) <= 0.005


def test_wrap_angle_range():
    for a in (-10.0, -math.pi, 0.0, math.pi, 7.0):
        w = wrap_angle(a)
        assert -math.pi < w <= math.pi and math.isclose(math.cos(w), math.cos(a), abs_tol=1e-12)


def test_bad_input_and_limits():
    with pytest.raises(CosimError, match="phimaker.phi"):
        PhiMaker().step(0.0, float("nan"), 0.0, 1.0, 1.0)
    with pytest.raises(CosimError, match="limits.a_max"):
        MotionLimits(1.0, -1.0, 1.0, 1.0)
    pre = TrajectoryPreprocessor()
    assert pre.limits(False) is DRIVING and pre.limits(True) is DRIBBLING
    assert DRIBBLING.v_max < DRIVING.v_max and DRIBBLING.a_max < DRIVING.a_max
