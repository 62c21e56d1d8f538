"""Sensor models against their own definitions (design.md 5)."""

import math

import numpy as np
import pytest

from cosim.sensors import Accelerometer, AccelerometerParams, Encoders, Vision, VisionParams


def test_encoder_counts_are_floor_of_scaled_angle():
    enc = Encoders()
    assert enc.params.counts_per_wheel_rev == 24000
    q = enc.params.rad_per_count
    assert enc.sample([0.0, 2 * math.pi, -1e-9]) == [0, 24000, -1]
    assert enc.sample([2.5 * q, -2.5 * q, 7 * q + 1e-12]) == [2, -3, 7]
    # Quantization error is within one count, always below the true angle.
    rng = np.random.default_rng(0)
    angles = rng.uniform(-100, 100, 1000)
    counts = np.array([enc.sample([a, 0, 0])[0] for a in angles])
    err = angles - counts * q
    assert np.all(err >= 0) and np.all(err < q)


def test_vision_rate_latency_noise_and_drops():
    p = VisionParams()
    vis = Vision(np.random.default_rng(3), p)
    samples = []
    for k in range(60_000):  # 60 s at 1 kHz
        t = k * 1_000_000
        for s in vis.step(t, 1.0, -2.0, 0.5):
            assert t - s.t_taken_ns == s.latency_ns == 70_000_000
            samples.append(s)
    n_frames = 60 * 30
    assert len(samples) == pytest.approx(n_frames * (1 - p.drop_probability), rel=0.03)
    xs = np.array([s.x for s in samples])
    phis = np.array([s.phi for s in samples])
    assert np.std(xs) == pytest.approx(p.sigma_xy, rel=0.1)
    assert np.mean(xs) == pytest.approx(1.0, abs=3 * p.sigma_xy / math.sqrt(len(xs)))
    assert np.std(phis) == pytest.approx(p.sigma_phi, rel=0.1)
    taken = np.array([s.t_taken_ns for s in samples])
    assert np.all(np.diff(taken) > 0)
    # Frames are taken on the 1 ms tick grid nearest after each 30 Hz instant: gaps are whole frame
    # periods (more than one after a drop) to within one tick.
    frames = np.diff(taken) / (1e9 / 30)
    assert np.all(np.abs(frames - np.round(frames)) * (1e9 / 30) <= 1_000_000)


def test_vision_same_seed_same_samples():
    def run(seed):
        v = Vision(np.random.default_rng(seed))
        return [(s.x, s.t_taken_ns) for k in range(2000) for s in v.step(k * 1_000_000, 0.0, 0.0, 0.0)]

    assert run(5) == run(5)
    assert run(5) != run(6)


def test_vision_rejects_bad_parameters():
    with pytest.raises(ValueError, match="vision"):
        Vision(np.random.default_rng(0), VisionParams(rate_hz=0.0))


def test_accelerometer_noise_and_constant_bias():
    acc = Accelerometer(np.random.default_rng(7), AccelerometerParams(noise_std=0.05, bias_std=0.1))
    f = np.array([acc.sample([0.0, 1.0, 9.81]) for _ in range(20000)])
    assert np.allclose(f.mean(axis=0), np.array([0.0, 1.0, 9.81]) + acc.bias, atol=0.003)
    assert np.allclose(f.std(axis=0), 0.05, rtol=0.05)
    with pytest.raises(ValueError, match="accelerometer"):
        Accelerometer(np.random.default_rng(0), AccelerometerParams(noise_std=-1.0))
