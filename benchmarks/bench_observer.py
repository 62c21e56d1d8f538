"""Observer figures on synthetic signals: cost per 1 ms tick, and the quality figures of issue 5.

    .venv/bin/python benchmarks/bench_observer.py

Prints; asserts nothing (the tests hold the tolerances). Timings depend on the machine and its load.
"""

from __future__ import annotations

import time

import numpy as np

from observers.accel_compensation import AccelCompensator, AccelMount
from observers.kalman import KalmanObserver, ObserverParams, frames_per_tick, run_observer, steady_state_design
from observers.noise_models import ObserverTuning, SensorModel
from observers.odometry import double_difference
from observers.slip_detection import SlipDetector
from observers.synthetic import STABLE_SLIP, piecewise, simulate, slip_episode

M = SensorModel()


def scenarios():
    const = lambda t: piecewise(t, [0.5, 2.0], [[0, 0, 0], [1.0, -0.6, 0.0], [0, 0, 0]])
    turn = lambda t: piecewise(t, [0.3, 1.3, 2.3], [[0, 0, 0], [1.5, -1.0, 4.0], [-1.5, 1.0, -4.0], [0, 0, 0]])
    return {"constant acceleration": simulate(M, 2.5, const, rng=np.random.default_rng(11)),
            "turn": simulate(M, 3.0, turn, rng=np.random.default_rng(12))}


def slip_run(v0, seed=21):
    return slip_episode(M, v0, seed)


def timed_loop(run, params, detector=None, compensator=None):
    """Per-tick cost (s) of observer (+ slip detector, + compensation of the raw sample), and which
    ticks had a vision frame arrive (those replay the buffer)."""
    obs = KalmanObserver(params)
    costs = np.empty(len(run.t_ns))
    vis = np.zeros(len(run.t_ns), dtype=bool)
    f_list = run.f_sensor.tolist()          # the master's sample is a list of floats
    for k, (t, batch) in enumerate(zip(run.t_ns, frames_per_tick(run.t_ns, run.vision, run.vision_arrival_ns))):
        vis[k] = batch is not None
        t0 = time.perf_counter()
        e = obs.step(int(t), run.counts[k], batch)
        if compensator is not None:
            compensator(e, f_list[k])
        if detector is not None:
            detector.step(e, f_list[k])
        costs[k] = time.perf_counter() - t0
    return costs, vis


def main():
    runs = scenarios()
    turn = runs["turn"]
    print("== cost per 1 ms tick (us), 'turn' run, 30 Hz vision 70 ms late, 5 % dropped")
    comp = AccelCompensator(AccelMount())
    comp_float = lambda e, f: comp.compensate_one(f, e.phidot, e.phiddot)
    comp_numpy = lambda e, f: comp.compensate(np.asarray(f), np.float64(e.phidot), np.float64(e.phiddot))
    for label, params, det, cmp_ in [
            ("observer (lean)", ObserverParams(), None, None),
            ("+ slip (float) + comp (float)", ObserverParams(), SlipDetector(M), comp_float),
            ("+ slip (numpy) + comp (numpy)", ObserverParams(), SlipDetector(M, backend="numpy"), comp_numpy),
            ("filterpy backend", ObserverParams(backend="filterpy"), None, None)]:
        c, vis = timed_loop(turn, params, det, cmp_)
        c *= 1e6
        print(f"  {label:30s} mean {c.mean():7.1f}  median {np.median(c):6.1f}  no-vision ticks "
              f"{c[~vis].mean():6.1f}  vision ticks {c[vis].mean():7.1f}  p99 {np.percentile(c, 99):7.1f}")

    print("\n== steady-state design (python-control dlqe) vs jerk PSD q, x axis")
    for q in (0.3, 1.0, 3.0, 10.0, 30.0):
        d = steady_state_design(M, ObserverTuning(jerk_psd=(q, q, 12.5 * q)))
        print(f"  q {q:5.1f}: 63% step lag {d.accel_step_lag(0) * 1e3:4.1f} ms, group delay "
              f"{d.accel_group_delay(0) * 1e3:4.1f} ms, white-quantization noise {d.accel_noise_std(0):.3f}, "
              f"quantization bound {d.accel_quantization_bound(0):.3f} m/s^2")

    print("\n== acceleration RMS error (after 0.1 s): observer vs double differencing of the encoder pose")
    for name, run in runs.items():
        obs = run_observer(run.t_ns, run.counts, run.vision, None, run.vision_arrival_ns)
        dd, _ = double_difference(M, run.counts)
        e_o = np.sqrt(np.mean((obs.acc - run.acc)[100:] ** 2, axis=0))
        e_d = np.sqrt(np.mean((dd - run.acc)[100:] ** 2, axis=0))
        p_o = np.abs(obs.acc - run.acc)[100:].max(axis=0)
        for i, ax in enumerate(("ax", "ay", "phiddot")):
            print(f"  {name:22s} {ax:8s} observer {e_o[i]:6.3f} (peak {p_o[i]:5.2f})  double diff "
                  f"{e_d[i]:7.2f}  ratio {e_d[i] / e_o[i]:5.1f}x")
        pe = obs.pose - run.pose
        rms = np.sqrt(np.mean(pe[300:] ** 2, axis=0))
        pk = np.abs(pe[300:]).max(axis=0)
        print(f"  {name:22s} position RMS x {rms[0] * 1e3:.1f} mm, y {rms[1] * 1e3:.1f} mm (peak "
              f"{pk[0] * 1e3:.1f}, {pk[1] * 1e3:.1f}), phi {np.degrees(rms[2]):.2f} deg; vision noise "
              f"{M.vision_std_xy * 1e3:.0f} mm, {np.degrees(M.vision_std_phi):.1f} deg")

    print("\n== slip detection (wheels spin up 5 m/s^2 ahead of the body for 0.2 s)")
    for v0, label in ((0.5, "driving 0.5 m/s"), (0.0, "pushing (body at rest)")):
        run = slip_run(v0)
        for cal, mount in (("calibrated bias", AccelMount(bias=tuple(run.acc_bias), bias_std=0.005)),
                           ("unknown bias", AccelMount(bias_std=0.1))):
            det, obs = SlipDetector(M, mount=mount), KalmanObserver()
            flags = []
            for k, (t, batch) in enumerate(zip(run.t_ns, frames_per_tick(run.t_ns, run.vision, run.vision_arrival_ns))):
                flags.append(det.step(obs.step(int(t), run.counts[k], batch), run.f_sensor[k]).flags)
            flags = np.array(flags)
            k_true = int(np.argmax(np.abs(run.slip).max(axis=1) > STABLE_SLIP))
            k_det = int(np.argmax(flags[:, 0]))
            print(f"  {label:24s} {cal:16s} threshold {det.threshold():.2f} m/s^2: detected "
                  f"{k_det - k_true:+d} ms from |slip| > {STABLE_SLIP:.2f} (slip onset +{k_det - 1000} ms), "
                  f"y flags {int(flags[:, 1].sum())}")
    for name, run in runs.items():
        det, obs = SlipDetector(M, mount=AccelMount(bias_std=0.1)), KalmanObserver()
        n_fa, worst = 0, 0.0
        for k, (t, batch) in enumerate(zip(run.t_ns, frames_per_tick(run.t_ns, run.vision, run.vision_arrival_ns))):
            r = det.step(obs.step(int(t), run.counts[k], batch), run.f_sensor[k])
            n_fa += int(r.flags.any())
            worst = max(worst, float(np.abs(r.residual).max() / r.threshold[0]))
        print(f"  no slip, {name:22s}: false alarms {n_fa}, worst |residual| / threshold {worst:.2f}")


if __name__ == "__main__":
    main()
