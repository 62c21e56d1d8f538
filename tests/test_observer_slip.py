"""Slip detection: observer vs compensated accelerometer (observers.slip_detection)."""

import numpy as np
import pytest

from cosim.errors import CosimError
from observers.accel_compensation import AccelMount
from observers.kalman import KalmanObserver, ObserverParams, frames_per_tick, run_observer, steady_state_design
from observers.noise_models import ObserverTuning, SensorModel
from observers.slip_detection import SlipDetector
from observers.synthetic import STABLE_SLIP, piecewise, simulate, slip_episode

M = SensorModel()


def _detect(run, mount):
    obs, det = KalmanObserver(ObserverParams(model=M)), SlipDetector(M, mount=mount)
    flags, res, thr = [], [], []
    for k, (t, batch) in enumerate(zip(run.t_ns, frames_per_tick(run.t_ns, run.vision, run.vision_arrival_ns))):
        r = det.step(obs.step(int(t), run.counts[k], batch), run.f_sensor[k])
        flags.append(r.flags)
        res.append(r.residual)
        thr.append(r.threshold)
    return np.array(flags), np.array(res), np.array(thr)


def _mount(run, calibrated):
    if calibrated:      # bias known to 5 mm/s^2, as after `calibrate_mount`
        return AccelMount(r=M.acc_r, rpy=M.acc_rpy, bias=tuple(run.acc_bias), bias_std=0.005)
    return AccelMount(r=M.acc_r, rpy=M.acc_rpy, bias_std=M.acc_bias_std)   # bias unknown


def _slip_run(v0, seed):
    return slip_episode(M, v0, seed)


@pytest.mark.parametrize("v0", [0.5, 0.0])   # driving, and pushing an opponent (body at rest)
def test_slip_is_detected_within_20_ms_of_leaving_the_stable_region(v0):
    run = _slip_run(v0, seed=21)
    flags, _, _ = _detect(run, _mount(run, calibrated=True))
    k_true = int(np.argmax(np.abs(run.slip).max(axis=1) > STABLE_SLIP))
    k_det = int(np.argmax(flags[:, 0]))
    assert flags[:, 0].any()
    assert k_det - k_true <= 20                          # ticks of 1 ms
    assert not flags[:k_true - 30, 0].any()              # nothing before the episode
    assert not flags[:, 1].any()                         # slip along x only: y stays quiet


def test_float_path_equals_the_numpy_path():
    """The per-tick float detector and the numpy reference agree to 1e-12 through a slip episode."""
    run = _slip_run(0.5, seed=23)
    obs = KalmanObserver(ObserverParams(model=M))
    mount = AccelMount(r=M.acc_r, rpy=M.acc_rpy, bias=(0.02, -0.03, 0.05), bias_std=0.01)
    fast, ref = SlipDetector(M, mount=mount), SlipDetector(M, mount=mount, backend="numpy")
    worst, n_flags = 0.0, 0
    for k, (t, batch) in enumerate(zip(run.t_ns[:1400], frames_per_tick(run.t_ns[:1400], run.vision, run.vision_arrival_ns))):
        e = obs.step(int(t), run.counts[k], batch)
        a, b = fast.step(e, list(run.f_sensor[k])), ref.step(e, run.f_sensor[k])
        for name in ("residual", "threshold", "a_acc_local", "a_acc_matched"):
            worst = max(worst, float(np.abs(getattr(a, name) - getattr(b, name)).max()))
        assert np.array_equal(a.flags, b.flags)
        n_flags += int(a.flags.any())
    assert worst < 1e-12
    assert n_flags > 0                                     # the episode was flagged by both
    with pytest.raises(CosimError, match="backend"):
        SlipDetector(M, backend="fast")


@pytest.mark.parametrize("calibrated", [True, False])
def test_no_false_alarm_without_slip(calibrated):
    acc = lambda t: piecewise(t, [0.3, 1.3, 2.3, 2.8], [[0, 0, 0], [1.5, -1.0, 4.0], [-1.5, 1.0, -4.0],
                                                          [0, 0, 3.0], [0, 0, 0]])
    run = simulate(M, 3.2, acc, rng=np.random.default_rng(22))
    assert np.abs(run.slip).max() == 0.0
    flags, res, thr = _detect(run, _mount(run, calibrated))
    assert not flags[50:].any()
    # Still a useful detector: the threshold stays under half the traction-limited acceleration
    # (0.5 mu g with mu = 0.8, design.md 7), so a wheel that spins up gets caught.
    assert thr[50:].max() < 0.5 * 0.5 * 0.8 * M.g
    assert np.abs(res[50:]).max() < thr[50:].min()
    # Before the observer has converged its own acceleration variance widens the threshold.
    assert thr[0].min() > 1.5 * thr[50:].max()


def test_quantization_bound_holds_for_the_observer_acceleration():
    """The hard bound used by the threshold: the observer's acceleration on real (quantized) counts
    differs from the same observer on ~exact counts by no more than the bound."""
    acc = lambda t: piecewise(t, [0.2, 1.2], [[0, 0, 0], [1.5, -1.0, 4.0], [-1.5, 1.0, -4.0]])
    fine = SensorModel(counts_per_rev=24000 * 4096)
    tun = ObserverTuning()
    run_q = simulate(M, 2.0, acc, rng=np.random.default_rng(23))
    run_f = simulate(fine, 2.0, acc, rng=np.random.default_rng(23))
    # Same filter gains for both (the gains of the real encoders), only the input differs.
    obs_q = run_observer(run_q.t_ns, run_q.counts, [], ObserverParams(model=M, tuning=tun))
    obs_f = run_observer(run_f.t_ns, run_f.counts * (M.counts_per_rev / fine.counts_per_rev), [],
                         ObserverParams(model=M, tuning=tun))
    bound = steady_state_design(M, tun).accel_quantization_bound(0)
    diff = np.abs(obs_q.acc[:, :2] - obs_f.acc[:, :2])[20:]
    assert diff.max() <= bound
    # Reaching the bound takes an adversarial error pattern; smooth motion gets to ~20 % of it.
    assert diff.max() > 0.1 * bound


def test_threshold_grows_with_bias_doubt_and_rejects_bad_settings():
    sharp = SlipDetector(M, mount=AccelMount(bias_std=0.005))
    blunt = SlipDetector(M, mount=AccelMount(bias_std=0.1))
    assert blunt.threshold() > sharp.threshold() > sharp.quant_bound
    assert sharp.threshold(phidot=5.0, var_phidot=1e-2) > sharp.threshold()
    with pytest.raises(CosimError, match="k_sigma"):
        SlipDetector(M, k_sigma=0.0)
    with pytest.raises(CosimError, match="extra_std"):
        SlipDetector(M, extra_std=-1.0)
    obs = KalmanObserver()
    with pytest.raises(CosimError, match="f_sensor"):
        sharp.step(obs.step(0, [0, 0, 0]), [0.0, 9.81])
