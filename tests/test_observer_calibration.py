"""Mount calibration by least squares on a simulated run (observers.calibration)."""

import math

import numpy as np
import pytest

from cosim.errors import CosimError
from observers.accel_compensation import mount_dcm, rotation_angle_between
from observers.calibration import calibrate_mount
from observers.kalman import run_observer
from observers.noise_models import SensorModel
from observers.synthetic import simulate

# A mount near the real one (sensor x ~ body z) but not the default, so nothing is guessed.
M = SensorModel(acc_rpy=(0.2, -math.pi / 2 + 0.1, 0.6), acc_r=(0.12, -0.05, 0.10))
EXCITE = lambda t: np.column_stack([1.5 * np.sin(2 * np.pi * 0.7 * t), 1.2 * np.cos(2 * np.pi * 0.5 * t),
                                    3.0 * np.sin(2 * np.pi * 0.3 * t)])

# Stated tolerances: rotation 0.25 deg, lever arm 3 mm, bias 0.02 m/s^2 (5x under the prior 0.1).
TOL_ANGLE, TOL_R, TOL_BIAS = math.radians(0.25), 3e-3, 0.02


@pytest.fixture(scope="module")
def logged_run():
    run = simulate(M, 8.0, EXCITE, rng=np.random.default_rng(31))
    return run, run_observer(run.t_ns, run.counts, run.vision, None, run.vision_arrival_ns)


def _check(cal, run):
    assert rotation_angle_between(cal.dcm, mount_dcm(M.acc_rpy)) < TOL_ANGLE
    assert np.all(np.abs(np.array(cal.r[:2]) - M.acc_r[:2]) < TOL_R)
    assert np.all(np.abs(cal.bias - run.acc_bias) < TOL_BIAS)


def test_calibration_from_ground_truth_recovers_the_mount(logged_run):
    run, _ = logged_run
    cal = calibrate_mount(run.f_sensor, run.a_local, run.vel[:, 2], run.acc[:, 2], r_z=M.acc_r[2],
                          lag_ticks=0)
    _check(cal, run)
    assert cal.residual_rms == pytest.approx(M.acc_noise_std, rel=0.05)   # only sensor noise is left


def test_calibration_from_the_observer_recovers_the_mount(logged_run):
    run, obs = logged_run
    cal = calibrate_mount(run.f_sensor, obs.a_local, obs.vel[:, 2], obs.acc[:, 2], r_z=M.acc_r[2],
                          skip=200, phi=obs.pose[:, 2])
    _check(cal, run)
    assert 3 <= cal.lag_ticks <= 15            # the observer's estimates lag by ~10 ms


def test_calibration_refuses_a_run_without_rotation(logged_run):
    run, _ = logged_run
    with pytest.raises(CosimError, match="excite"):
        calibrate_mount(run.f_sensor, run.a_local, np.zeros(len(run.f_sensor)),
                        np.zeros(len(run.f_sensor)), lag_ticks=0)
    with pytest.raises(CosimError, match="a_local"):
        calibrate_mount(run.f_sensor, run.a_local[:-1], run.vel[:, 2], run.acc[:, 2])


def test_masking_out_a_slip_episode_keeps_the_calibration(logged_run):
    # A slip episode: for 1.5 s the motion signals say the body did something else (wheels spinning).
    run, _ = logged_run
    a = run.a_local.copy()
    bad = slice(3000, 4500)
    a[bad] += np.array([2.5, -1.5])
    corrupted = calibrate_mount(run.f_sensor, a, run.vel[:, 2], run.acc[:, 2], r_z=M.acc_r[2], lag_ticks=0)
    assert np.max(np.abs(corrupted.bias - run.acc_bias)) > 5 * TOL_BIAS
    use = np.ones(len(a), dtype=bool)
    use[bad] = False
    cal = calibrate_mount(run.f_sensor, a, run.vel[:, 2], run.acc[:, 2], r_z=M.acc_r[2], lag_ticks=0, use=use)
    _check(cal, run)
    assert cal.n == len(a) - 1500
    with pytest.raises(CosimError, match="use: expected a boolean mask"):
        calibrate_mount(run.f_sensor, a, run.vel[:, 2], run.acc[:, 2], use=use[:-1])
