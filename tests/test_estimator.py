"""Odometry estimator: exact on exact encoders, corrected by vision, robust to latency."""

import math

import numpy as np

from observers.odometry_vision import OdometryEstimator
from cosim.motion.kinematics import Kinematics
from cosim.sensors import Encoders, Vision, VisionParams

R = (0.19, 0.2, 0.21)
r = 0.05


def drive(est, v_local_of_t, seconds, vision=None, wheel_bias=(1.0, 1.0, 1.0)):
    """Integrate a true motion, feed the estimator with quantized encoders (and vision)."""
    kin = Kinematics(R)
    enc = Encoders()
    pose = np.zeros(3)
    angles = np.zeros(3)
    errs = []
    for k in range(int(seconds * 1000)):
        t = k * 1e-3
        v = np.asarray(v_local_of_t(t))
        c, s = math.cos(pose[2]), math.sin(pose[2])
        pose += 1e-3 * np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
        angles += 1e-3 * kin.t_in(v) / r * np.asarray(wheel_bias)
        samples = vision.step(k * 1_000_000, *pose) if vision else []
        e = est.step(k * 1_000_000, enc.sample(angles), samples)
        errs.append([e.x - pose[0], e.y - pose[1], e.phi - pose[2]])
    return np.array(errs), e, pose


def make():
    return OdometryEstimator(r, R, Encoders().params.counts_per_wheel_rev, vision_gain=0.2)


def test_odometry_follows_a_curved_path_from_quantized_encoders():
    errs, e, _ = drive(make(), lambda t: (1.0, 0.3, 0.8), 3.0)
    assert np.max(np.abs(errs[:, :2])) < 2e-3          # mm-level over 3 m of curved path
    assert abs(e.vx - (1.0 * math.cos(e.phi) - 0.3 * math.sin(e.phi))) < 0.02


def test_vision_removes_odometry_drift_despite_latency():
    # Wheel 2 reads 3 % fast (a worn wheel): odometry alone drifts; with vision the error stays bounded.
    v = lambda t: (0.8, 0.0, 0.0)
    drift, _, _ = drive(make(), v, 6.0, wheel_bias=(1.0, 1.03, 1.0))
    vis = Vision(np.random.default_rng(1), VisionParams())
    fused, _, _ = drive(make(), v, 6.0, vision=vis, wheel_bias=(1.0, 1.03, 1.0))
    assert np.abs(drift[-1, 0]) > 0.03
    assert np.sqrt(np.mean(fused[-2000:, 0] ** 2)) < 0.02
