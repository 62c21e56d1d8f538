"""Accelerometer mount convention and compensation (observers.accel_compensation)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.errors import CosimError
from observers.accel_compensation import (AccelCompensator, AccelMount, dcm_to_rpy, estimate_bias_at_rest,
                                          mount_dcm, rotation_angle_between, specific_force_body,
                                          specific_force_sensor)
from observers.noise_models import DEFAULT_ACC_RPY

angles = st.floats(-math.pi, math.pi)
small = st.floats(-0.3, 0.3)


@given(angles, st.floats(-1.5, 1.5), angles)
def test_mount_dcm_is_a_rotation_and_rpy_inverts_it(roll, pitch, yaw):
    C = mount_dcm((roll, pitch, yaw))
    assert np.allclose(C.T @ C, np.eye(3), atol=1e-12)
    assert np.linalg.det(C) == pytest.approx(1.0)
    assert np.allclose(mount_dcm(dcm_to_rpy(C)), C, atol=1e-9)


def test_dcm_is_z_y_x_and_maps_sensor_to_body():
    # Yaw alone: sensor x seen in the body frame is turned by +yaw about body z.
    assert np.allclose(mount_dcm((0, 0, math.pi / 2)) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    # Roll alone turns sensor y towards body z.
    assert np.allclose(mount_dcm((math.pi / 2, 0, 0)) @ [0, 1, 0], [0, 0, 1], atol=1e-12)


def test_default_mount_has_sensor_x_along_body_z_and_gravity_on_sensor_x():
    C = mount_dcm(DEFAULT_ACC_RPY)
    assert np.allclose(C @ [1, 0, 0], [0, 0, 1], atol=1e-12)
    f = specific_force_sensor([0.0, 0.0], 0.0, 0.0, (0.12, -0.05, 0.1), DEFAULT_ACC_RPY, 9.81)
    assert np.allclose(f, [9.81, 0.0, 0.0], atol=1e-12)   # at rest the sensor's x reads +g
    # Gimbal lock: rpy cannot be recovered uniquely, the DCM is.
    assert rotation_angle_between(mount_dcm(dcm_to_rpy(C)), C) < 1e-9


def test_spinning_robot_reads_centripetal_force_pointing_inwards():
    r = np.array([0.12, -0.05, 0.10])
    w = 4.0
    f = specific_force_body([0.0, 0.0], w, 0.0, r)
    # Body at rest in translation, spinning: the mount point accelerates towards the axis, -w^2 r.
    assert np.allclose(f[:2], -w * w * r[:2])
    assert f[2] == pytest.approx(9.81)


@settings(max_examples=60, deadline=None)
@given(st.tuples(small, small, small), st.tuples(angles, st.floats(-1.5, 1.5), angles),
       st.floats(-5, 5), st.floats(-5, 5), st.floats(-8, 8), st.floats(-30, 30),
       st.tuples(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2), st.floats(-0.2, 0.2)))
def test_compensation_returns_the_centre_acceleration(r, rpy, ax, ay, w, alpha, bias):
    f_sensor = specific_force_sensor([ax, ay], w, alpha, r, rpy) + np.array(bias)
    comp = AccelCompensator(AccelMount(r=r, rpy=rpy, bias=bias))
    out = comp.compensate(f_sensor, w, alpha)
    assert out[:2] == pytest.approx([ax, ay], abs=1e-9)
    assert out[2] == pytest.approx(0.0, abs=1e-9)


def test_compensation_without_lever_arm_terms_is_wrong_for_an_offcentre_sensor():
    # The report's complaint (ch. 3): an off-centre sensor on a spinning robot "detects" acceleration.
    r, rpy = (0.12, -0.05, 0.1), DEFAULT_ACC_RPY
    f = specific_force_sensor([0.0, 0.0], 3.0, 0.0, r, rpy)
    naive = (mount_dcm(rpy) @ f)[:2]
    assert np.hypot(*naive) > 1.0
    assert np.allclose(AccelCompensator(AccelMount(r=r, rpy=rpy)).compensate(f, 3.0, 0.0)[:2], 0, atol=1e-12)


def test_compensation_vectorised_over_samples():
    rng = np.random.default_rng(1)
    a, w, al = rng.normal(size=(50, 2)), rng.normal(size=50), rng.normal(size=50)
    f = specific_force_sensor(a, w, al, (0.1, 0.05, 0.0), (0.1, 0.2, 0.3))
    out = AccelCompensator(AccelMount(r=(0.1, 0.05, 0.0), rpy=(0.1, 0.2, 0.3))).compensate(f, w, al)
    assert np.allclose(out[:, :2], a, atol=1e-12)


def test_float_path_equals_the_numpy_path():
    """compensate_one (per tick, floats) and compensate (vectorised numpy) give the same numbers."""
    rng = np.random.default_rng(2)
    mount = AccelMount(r=(0.12, -0.07, 0.3), rpy=(0.2, -1.3, 0.6), bias=(0.05, -0.1, 0.2))
    comp = AccelCompensator(mount)
    f = rng.normal(0.0, 5.0, size=(200, 3))
    w, al = rng.normal(0.0, 4.0, size=200), rng.normal(0.0, 20.0, size=200)
    vec = comp.compensate(f, w, al)
    one = np.array([comp.compensate_one(list(f[k]), float(w[k]), float(al[k])) for k in range(200)])
    assert np.abs(one - vec).max() < 1e-12
    assert np.abs(vec).max() > 1.0                         # not a trivial all-zero comparison
    # A list of three numbers (the master's sample) takes the float path and returns the same array.
    assert np.abs(comp.compensate(list(f[0]), w[0], al[0]) - vec[0]).max() < 1e-12
    with pytest.raises(CosimError, match="f_sensor"):
        comp.compensate_one([0.0, float("nan"), 9.81], 0.0, 0.0)
    with pytest.raises(CosimError, match="f_sensor"):
        comp.compensate_one([0.0, 9.81], 0.0, 0.0)


def test_bias_at_rest_recovers_the_bias_within_its_standard_error():
    rng = np.random.default_rng(2)
    bias = np.array([0.08, -0.12, 0.05])
    f = specific_force_sensor(np.zeros((2000, 2)), 0.0, 0.0, (0.1, 0, 0), DEFAULT_ACC_RPY)
    f = f + bias + rng.normal(0, 0.05, f.shape)
    est, se = estimate_bias_at_rest(f, DEFAULT_ACC_RPY)
    assert se == pytest.approx(0.05 / math.sqrt(2000), rel=0.1)
    assert np.all(np.abs(est - bias) < 4 * se)


def test_bad_input_names_the_field():
    with pytest.raises(CosimError, match="rpy"):
        mount_dcm((0.0, 1.0))
    with pytest.raises(CosimError, match=r"r\[2\]"):
        AccelMount(r=(0.1, float("nan"), 0.0))
    with pytest.raises(CosimError, match="f_sensor"):
        AccelCompensator().compensate([1.0, float("inf"), 0.0], 0.0, 0.0)
    with pytest.raises(CosimError, match="bias_std"):
        AccelMount(bias_std=-1.0)
