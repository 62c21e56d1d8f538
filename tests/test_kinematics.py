"""Kinematics checked on its own terms: T_out inverts T_in for any R, the frames are inverse rotations."""

import math

import numpy as np
import pytest

from cosim.motion.kinematics import (
    DRIVE_DIRECTIONS,
    Kinematics,
    global_to_local,
    local_to_global,
    report_a_matrix,
    t_out_matrix,
)


def test_t_out_inverts_t_in_for_random_unequal_radii():
    rng = np.random.default_rng(1)
    for _ in range(200):
        R = rng.uniform(0.05, 0.5, 3)
        kin = Kinematics(R)
        v = rng.normal(0.0, 3.0, 3)
        assert np.allclose(kin.t_out(kin.t_in(v)), v, rtol=0, atol=1e-12)
        assert np.allclose(kin.M_inv @ kin.M, np.eye(3), atol=1e-12)


def test_t_in_is_eq_2_1_rim_speeds():
    # Pure rotation: every rim moves at R_i * phidot. Pure translation along wheel 2's axis: w_2 = v.
    kin = Kinematics((0.1, 0.2, 0.3))
    assert np.allclose(kin.t_in([0.0, 0.0, 2.0]), [0.2, 0.4, 0.6])
    assert np.allclose(kin.t_in([1.5, 0.0, 0.0]), [-0.75, 1.5, -0.75])
    # Eq. 2.1 in the report's polar form: w_1 = -|V| sin(30deg + a), w_3 = |V| sin(a - 30deg).
    a, speed = 0.7, 1.3
    w = kin.t_in([speed * math.cos(a), speed * math.sin(a), 0.0])
    assert w[0] == pytest.approx(-speed * math.sin(math.radians(30) + a))
    assert w[1] == pytest.approx(speed * math.cos(a))
    assert w[2] == pytest.approx(speed * math.sin(a - math.radians(30)))


def test_drive_directions_sum_to_zero_and_are_unit():
    assert np.allclose(DRIVE_DIRECTIONS.sum(axis=0), 0.0)
    assert np.allclose(np.linalg.norm(DRIVE_DIRECTIONS, axis=1), 1.0)


def test_report_matrix_matches_only_for_equal_r1_r2():
    assert np.allclose(report_a_matrix([0.2, 0.2, 0.3]), t_out_matrix([0.2, 0.2, 0.3]))
    assert not np.allclose(report_a_matrix([0.1, 0.2, 0.3]), t_out_matrix([0.1, 0.2, 0.3]))


def test_global_local_are_inverse_rotations():
    rng = np.random.default_rng(2)
    for _ in range(50):
        phi = rng.uniform(-10, 10)
        v = rng.normal(size=2)
        assert np.allclose(local_to_global(global_to_local(v, phi), phi), v, atol=1e-14)
    # A robot heading +90 deg moving along global +Y moves along its own +x.
    assert np.allclose(global_to_local([0.0, 1.0], math.pi / 2), [1.0, 0.0], atol=1e-15)


@pytest.mark.parametrize("R", [(0.2, 0.2), (0.2, -0.1, 0.2), (0.2, float("nan"), 0.2), (0.0, 0.2, 0.2)])
def test_bad_radii_raise_clear_error(R):
    with pytest.raises(ValueError, match="R: expected three finite wheel distances"):
        Kinematics(R)
