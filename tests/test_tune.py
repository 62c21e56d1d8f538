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
