"""Kalman observer on synthetic signals with known truth (observers.kalman)."""


import numpy as np
import pytest

from cosim.errors import CosimError
from observers.kalman import (KalmanObserver, ObserverParams, VisionSample, frames_per_tick, process_noise,
                              run_observer, steady_state_design, transition)
from observers.noise_models import ObserverTuning, SensorModel, odometry_pose_var
from observers.odometry import dead_reckon, double_difference
from observers.synthetic import piecewise, simulate

M = SensorModel()
P0 = ObserverParams()


def _stats(err, start):
    e = err[start:]
    return np.sqrt(np.mean(e**2, axis=0)), np.abs(e).max(axis=0)


@pytest.fixture(scope="module")
def const_acc():
    acc = lambda t: piecewise(t, [0.5, 2.0], [[0, 0, 0], [1.0, -0.6, 0.0], [0, 0, 0]])
    run = simulate(M, 2.5, acc, rng=np.random.default_rng(11))
    return run, run_observer(run.t_ns, run.counts, run.vision, P0, run.vision_arrival_ns)


@pytest.fixture(scope="module")
def turn():
    acc = lambda t: piecewise(t, [0.3, 1.3, 2.3], [[0, 0, 0], [1.5, -1.0, 4.0], [-1.5, 1.0, -4.0], [0, 0, 0]])
    run = simulate(M, 3.0, acc, rng=np.random.default_rng(12))
    return run, run_observer(run.t_ns, run.counts, run.vision, P0, run.vision_arrival_ns)


def test_odometry_noise_is_the_quantization_through_t_out():
    # Uniform +-half-count errors on each wheel, mapped by T_out: the derived variance is the sample's.
    rng = np.random.default_rng(0)
    e = rng.uniform(-0.5, 0.5, (200000, 3)) * M.rim_step
    local = M.kinematics.t_out(e)
    var = odometry_pose_var(M)
    assert local[:, 0].var() == pytest.approx(var[0], rel=0.02)
    assert local[:, 1].var() == pytest.approx(var[1], rel=0.02)
    assert local[:, 2].var() == pytest.approx(var[2], rel=0.02)


def test_dead_reckoning_of_exact_counts_follows_the_truth_while_turning(turn):
    run, _ = turn
    pose = dead_reckon(M, run.counts)
    assert np.abs(pose - run.pose).max() < 2e-4      # quantization + second-order rotation only


def test_steady_state_design_is_the_limit_of_the_full_filter():
    design = steady_state_design(M, P0.tuning)
    obs = KalmanObserver(P0)
    for k in range(3000):                            # encoders only, standing still
        obs.step(k * 1_000_000, [0, 0, 0])
    P = obs._core.get()[1]
    for ax in range(3):
        assert np.allclose(P[ax, :3, :3], design.P[ax], rtol=1e-4, atol=0)
    # And the gain: one more odometry update applies exactly the steady-state gain.
    F, Q = transition(M.dt), process_noise(M, P0.tuning)
    Pp = F @ P[0] @ F.T + Q[0]
    K = Pp[:3, 0] / (Pp[0, 0] + odometry_pose_var(M)[0])
    assert np.allclose(K, design.K[0], rtol=1e-4)


def test_lean_and_filterpy_backends_agree_with_late_vision():
    acc = lambda t: piecewise(t, [0.1], [[0, 0, 0], [1.0, 0.5, 2.0]])
    run = simulate(M, 0.4, acc, rng=np.random.default_rng(3))
    a = run_observer(run.t_ns, run.counts, run.vision, P0, run.vision_arrival_ns)
    b = run_observer(run.t_ns, run.counts, run.vision, ObserverParams(backend="filterpy"),
                     run.vision_arrival_ns)
    assert len(run.vision) >= 8
    assert np.allclose(a.pose, b.pose, atol=1e-9)
    assert np.allclose(a.acc, b.acc, atol=1e-6)
    assert np.allclose(a.var, b.var, rtol=1e-6, atol=1e-15)


def test_late_frame_gives_the_same_estimate_as_the_frame_on_time():
    """Buffer and re-propagate is exact: a frame applied 70 ms late equals the same frame applied when
    it was taken (same information, linear filter)."""
    acc = lambda t: piecewise(t, [0.05], [[0, 0, 0], [2.0, -1.0, 3.0]])
    run = simulate(M, 0.3, acc, rng=np.random.default_rng(4), drop_probability=0.0)
    frame = run.vision[2]
    tick_taken = frame.t_taken_ns // 1_000_000 + 1      # first tick at or after t_taken
    late, prompt = KalmanObserver(P0), KalmanObserver(P0)
    for k, t in enumerate(run.t_ns):
        e1 = late.step(int(t), run.counts[k], frame if k == tick_taken + 70 else None)
        e2 = prompt.step(int(t), run.counts[k], frame if k == tick_taken else None)
    assert late.vision_used == prompt.vision_used == 1
    assert np.allclose([e1.x, e1.y, e1.phi, e1.vx, e1.ax], [e2.x, e2.y, e2.phi, e2.vx, e2.ax], atol=1e-12)
    assert np.allclose(e1.var, e2.var, rtol=1e-9)


def test_constant_acceleration_is_estimated(const_acc):
    run, obs = const_acc
    a_rms, _ = _stats(obs.acc - run.acc, 100)
    v_rms, _ = _stats(obs.vel - run.vel, 100)
    assert a_rms[0] < 0.2 and a_rms[1] < 0.2            # m/s^2, including the two 11 ms-lag steps
    assert v_rms[0] < 3e-3 and v_rms[1] < 3e-3          # m/s
    # In the middle of the constant phase the estimate has settled on the true value.
    mid = slice(1000, 1900)
    assert abs(obs.acc[mid, 0].mean() - 1.0) < 0.01
    assert abs(obs.acc[mid, 1].mean() + 0.6) < 0.01


def test_turn_is_estimated_in_all_three_axes(turn):
    run, obs = turn
    a_rms, _ = _stats(obs.acc - run.acc, 100)
    assert np.all(a_rms[:2] < 0.25)
    assert a_rms[2] < 0.8                                 # rad/s^2; phi's quantization is 12x coarser
    al_rms, _ = _stats(obs.a_local - run.a_local, 100)
    assert np.all(al_rms < 0.25)


@pytest.mark.parametrize("fixture", ["const_acc", "turn"])
def test_observer_beats_double_differencing_tenfold(fixture, request):
    run, obs = request.getfixturevalue(fixture)
    dd, _ = double_difference(M, run.counts)
    obs_rms, _ = _stats(obs.acc - run.acc, 100)
    dd_rms, _ = _stats(dd - run.acc, 100)
    assert np.all(dd_rms / obs_rms > 10.0)


@pytest.mark.parametrize("fixture", ["const_acc", "turn"])
def test_vision_keeps_position_error_below_the_vision_noise(fixture, request):
    run, obs = request.getfixturevalue(fixture)
    rms, peak = _stats(obs.pose - run.pose, 300)          # after the initial 5 cm doubt has gone
    assert np.all(rms[:2] < 0.5 * M.vision_std_xy)
    assert np.all(peak[:2] < M.vision_std_xy * 1.5)
    assert rms[2] < 0.5 * M.vision_std_phi
    # The 3-sigma band of the reported variance holds the true error nearly always.
    z = np.abs(obs.pose - run.pose)[300:] / np.sqrt(obs.var[300:, :3])
    assert np.mean(z < 3.0) > 0.98


def test_position_recovers_within_half_a_second_after_slip():
    """Wheels spin 0.1 m ahead of the body (slip episode) while it stands still; then vision has
    to pull the pose back: within 0.5 s the error is back under the vision noise."""
    kin = M.kinematics

    def slip_speed(t):
        dv = np.where((t >= 0.5) & (t < 0.7), 0.5, 0.0)  # 0.5 m/s rim excess for 0.2 s: 0.1 m
        return kin.t_in(np.column_stack([dv, 0 * dv, 0 * dv]))

    run = simulate(M, 1.6, lambda t: np.zeros((len(t), 3)), slip_speed, rng=np.random.default_rng(5))
    obs = run_observer(run.t_ns, run.counts, run.vision, P0, run.vision_arrival_ns)
    err = np.abs(obs.pose[:, 0] - run.pose[:, 0])
    assert err[700] > 0.08                               # the odometry was fooled by ~0.1 m
    assert np.all(err[1200:] < M.vision_std_xy)          # 0.5 s after the episode ended
    assert abs(obs.offset[-1, 0] - 0.1) < 0.01           # the offset state holds the slipped distance


def test_late_missing_and_shuffled_vision_never_breaks_the_filter():
    rng = np.random.default_rng(6)
    acc = lambda t: piecewise(t, [0.2, 0.8], [[0, 0, 0], [2.0, -1.5, 5.0], [-1.0, 1.0, -5.0]])
    run = simulate(M, 1.5, acc, rng=rng, drop_probability=0.3)
    # Latencies from 0 to beyond the buffer, in random order, duplicates, some frames never arrive.
    arrival = [v.t_taken_ns + int(rng.uniform(0, 0.4e9)) for v in run.vision]
    vision = list(run.vision) + run.vision[:3]
    arrival += arrival[:3]
    obs = KalmanObserver(P0)
    for k, (t, batch) in enumerate(zip(run.t_ns, frames_per_tick(run.t_ns, vision, arrival))):
        e = obs.step(int(t), run.counts[k], batch)
        assert np.all(np.isfinite([e.x, e.y, e.phi, e.vx, e.vy, e.phidot, e.ax, e.ay, e.phiddot]))
        assert np.all(e.var > 0)
        if k % 50 == 0:
            for P in obs._core.get()[1]:
                np.linalg.cholesky(P)                    # positive definite, or this raises
    assert obs.vision_rejected > 0 and obs.vision_used > 0
    assert abs(e.x - run.pose[-1, 0]) < 0.03


def test_no_vision_at_all_is_dead_reckoning_with_growing_doubt(const_acc):
    run, _ = const_acc
    obs = run_observer(run.t_ns, run.counts, [], P0)
    assert np.abs(obs.pose - run.pose).max() < 1e-3
    assert np.all(np.diff(obs.var[:, 0]) > 0)            # position doubt only grows without vision


def test_bad_input_gives_clear_errors():
    obs = KalmanObserver()
    obs.step(0, [0, 0, 0])
    with pytest.raises(CosimError, match="t_ns"):
        obs.step(3_000_000, [0, 0, 0])
    with pytest.raises(CosimError, match="encoder_counts"):
        obs.step(1_000_000, [0, float("nan"), 0])
    with pytest.raises(CosimError, match="t_taken_ns"):
        obs.step(1_000_000, [0, 0, 0], VisionSample(0.0, 0.0, 0.0, 5_000_000))
    with pytest.raises(CosimError, match="vision.phi"):
        obs.step(2_000_000, [0, 0, 0], VisionSample(0.0, 0.0, float("inf"), 0))
    with pytest.raises(CosimError, match="backend"):
        ObserverParams(backend="magic")
    with pytest.raises(CosimError, match="initial_pose_std"):
        ObserverParams(initial_pose_std=(0.1, 0.0, 0.1))
    with pytest.raises(CosimError, match="jerk_psd"):
        ObserverTuning(jerk_psd=(1.0, -1.0, 1.0))
    with pytest.raises(CosimError, match="vision_std_xy"):
        SensorModel(vision_std_xy=0.0)
    with pytest.raises(CosimError, match="counts"):
        run_observer([0, 1_000_000], [[0, 0, 0]])
