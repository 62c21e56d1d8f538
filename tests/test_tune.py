"""`cosim tune`: a real Optuna study whose trials run real FMUs on the local pool; it resumes from its
journal file, prints the best parameters as a --set line, and its table reads back."""

from __future__ import annotations

import math
import textwrap

import pytest

from cosim.errors import CosimError
from cosim.sweep import read_table
from cosim.sweep.tune import load_tune_spec, objective, run_study, set_line

from test_cli import cosim
from test_sweep import HOP

TUNE = textwrap.dedent("""\
    [tune]
    name = "hop-tune"
    scenarios = ["hop.toml"]
    seeds = [1]
    duration = 0.8
    trials = 2
    sampler_seed = 3

    [tune.objective]
    metric = "time_to_target_s"
    penalties = { overshoot_m = 10.0, not_reached = 1.0, locked = 0.5 }

    [params]
    "planner.a_max" = { range = [1.0, 6.0] }
    "traction.enabled" = { list = [true, false] }
    """)


def write(folder, text, name="tune.toml"):
    (folder / "hop.toml").write_text(HOP)
    p = folder / name
    p.write_text(text)
    return p


def test_study_runs_resumes_and_prints_the_best_set_line(tmp_path, local_pool):
    spec_path = write(tmp_path, TUNE)
    storage, out = tmp_path / "study.optuna.log", tmp_path / "study.parquet"
    first = run_study(load_tune_spec(spec_path), local_pool, storage, out)
    assert (first.complete, first.ran) == (2, 2)
    # The CLI on the same storage asks for 3: one more trial, not three.
    r = cosim("tune", spec_path, "--trials", "3", "--storage", storage, "--out", out, "--workers", "1")
    assert r.returncode == 0, r.stderr
    assert "3 trials complete (1 now)" in r.stdout
    line = r.stdout.strip().splitlines()[-1].strip()
    assert line.startswith("--set planner.a_max=") and "--set traction.enabled=" in line
    rows = read_table(out).to_pylist()
    assert [t["trial"] for t in rows] == [0, 1, 2] and all(t["state"] == "COMPLETE" for t in rows)
    best = min(rows, key=lambda t: t["objective"])
    assert line == set_line({"planner.a_max": best["planner.a_max"], "traction.enabled": best["traction.enabled"]})
    for t in rows:
        assert 1.0 <= t["planner.a_max"] <= 6.0 and t["runs"] == 1 and t["errors"] == 0
        # The objective as stated: time (the run's end if the target is missed) + penalties.
        reached = not math.isnan(t["mean_time_to_target_s"])
        time_part = t["mean_time_to_target_s"] if reached else 0.8
        expected = (time_part + 10.0 * t["mean_overshoot_m"] + 1.0 * (not reached)
                    + 0.5 * (t["mean_peak_wheel_slip"] >= 0.95))
        assert t["objective"] == pytest.approx(expected, rel=1e-12)
        assert t["locked"] == int(t["mean_peak_wheel_slip"] >= 0.95)
    # The study's table plots like a sweep's (metric means per trial).
    from cosim.sweep.plots import plot_table

    pngs = plot_table(read_table(out), tmp_path, "study", metric="objective")
    assert [p.name for p in pngs] == ["study-pareto.png", "study-planner.a_max-objective.png",
                                      "study-traction.enabled-objective.png",
                                      "study-planner.a_max-traction.enabled-objective.png"]
    assert all(p.stat().st_size > 10_000 for p in pngs)


def test_objective_counts_missed_targets_locks_and_errors():
    from cosim.sweep.tune import TuneSpec

    spec = TuneSpec("t", ["a"], [1], [], [], 1, 0, "time_to_target_s",
                    {"overshoot_m": 2.0, "not_reached": 1.0, "locked": 3.0, "error": 100.0}, 0.95, None)
    nan = math.nan
    rows = [
        {"time_to_target_s": 1.0, "overshoot_m": 0.1, "peak_wheel_slip": 0.2, "sim_time_s": 2.0, "error": None},
        {"time_to_target_s": nan, "overshoot_m": 0.3, "peak_wheel_slip": 1.9, "sim_time_s": 2.0, "error": None},
        {"time_to_target_s": nan, "overshoot_m": nan, "peak_wheel_slip": nan, "sim_time_s": 0.0, "error": "FMU"},
    ]
    value, attrs = objective(spec, rows)
    # time: mean of 1.0 and 2.0 (the miss counts as arriving at the end); the failed run has none.
    assert value == pytest.approx(1.5 + 2.0 * 0.2 + 1.0 * 2 / 3 + 3.0 * 1 / 3 + 100.0 * 1 / 3)
    assert (attrs["not_reached"], attrs["locked"], attrs["errors"]) == (2, 1, 1)
    assert objective(spec, rows[2:])[0] is None        # no run gave a value: a failed trial


@pytest.mark.parametrize("change, fragment", [
    (("[tune.objective]", "[tune.nope]"), "tune: unknown field(s) ['nope']"),
    (('metric = "time_to_target_s"', 'metric = "speed"'), "tune.objective.metric: unknown metric 'speed'"),
    (("overshoot_m = 10.0", "overshot = 10.0"), "tune.objective.penalties.overshot"),
    (("locked = 0.5", "locked = -1"), "tune.objective.penalties.locked: expected a weight >= 0"),
    (("range = [1.0, 6.0]", "range = [6.0, 1.0]"), "params.planner.a_max.range: empty range"),
    (("range = [1.0, 6.0]", "grid = [1.0, 6.0, 3]"), "params.planner.a_max: expected exactly one of range, list"),
    (("seeds = [1]", "seeds = 0"), "tune.seeds: zero seeds"),
    (("trials = 2", "trials = 0"), "tune.trials"),
    (('"planner.a_max"', '"planner.amax"'), "params.planner.amax"),
])
def test_bad_tune_specs_are_named(tmp_path, fmus, change, fragment):
    text = TUNE.replace(*change)
    assert text != TUNE
    with pytest.raises(CosimError) as e:
        load_tune_spec(write(tmp_path, text))
    assert fragment in str(e.value)


def test_ratio_metric_needs_the_bound(tmp_path, fmus, monkeypatch):
    p = write(tmp_path, TUNE.replace('metric = "time_to_target_s"', 'metric = "ratio_to_bound"'))
    monkeypatch.setattr("cosim.sweep.tune.bound_available", lambda: False)   # an install without it
    with pytest.raises(CosimError, match="tune.objective.metric: ratio_to_bound needs the physical bound"):
        load_tune_spec(p, validate=False)
    monkeypatch.undo()
    from cosim.sweep.worker import bound_available

    if bound_available():
        assert load_tune_spec(p, validate=False).metric == "ratio_to_bound"


def _stop_while_running(spec_path, storage, out, sig) -> int:
    """Start `cosim tune` in a real process, send `sig` once a trial is running, return its exit code."""
    import os
    import signal
    import subprocess
    import sys
    import time

    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    from test_cli import ROOT

    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    proc = subprocess.Popen([sys.executable, "-m", "cosim.cli", "tune", str(spec_path), "--storage", str(storage),
                             "--out", str(out), "--workers", "1"], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 90 and proc.poll() is None:
        if storage.exists():
            try:
                trials = optuna.load_study(study_name="hop-tune", storage=JournalStorage(
                    JournalFileBackend(str(storage)))).get_trials(deepcopy=False)
            except KeyError:   # the study is not created yet
                trials = []
            if any(t.state == optuna.trial.TrialState.RUNNING for t in trials):
                time.sleep(0.3)   # inside the trial's run
                break
        time.sleep(0.05)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)   # its pool's worker ends with it (PR_SET_PDEATHSIG)
    assert "Traceback" not in err, err
    return proc.returncode


def test_trials_running_at_a_stop_run_again_when_the_study_resumes(tmp_path, fmus):
    """Real `cosim tune` processes stopped by Ctrl-C and by SIGKILL while a trial runs: each stopped
    trial is marked FAIL, does not count, and its point runs again; the resumed study ends with as
    many COMPLETE trials as asked (issue 21: 28 of 30)."""
    import signal

    spec_path = write(tmp_path, TUNE.replace("duration = 0.8", "duration = 3.0"))   # a trial of ~1 s
    storage, out = tmp_path / "study.optuna.log", tmp_path / "study.parquet"
    assert _stop_while_running(spec_path, storage, out, signal.SIGINT) == 130
    assert _stop_while_running(spec_path, storage, out, signal.SIGKILL) == -signal.SIGKILL
    r = cosim("tune", spec_path, "--storage", storage, "--out", out, "--workers", "1")
    assert r.returncode == 0, r.stderr
    rows = read_table(out).to_pylist()
    complete = [t for t in rows if t["state"] == "COMPLETE"]
    failed = [t for t in rows if t["state"] == "FAIL"]
    assert len(complete) == 2 and 1 <= len(failed) <= 2 and "2 trials complete" in r.stdout, (
        [(t["trial"], t["state"], t["runs"]) for t in rows], r.stdout)
    points = [(t["planner.a_max"], t["traction.enabled"]) for t in rows]
    for t in failed:   # every stopped point ran again, in a later trial
        p = (t["planner.a_max"], t["traction.enabled"])
        assert p in points[t["trial"] + 1:], (p, points)
