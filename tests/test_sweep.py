"""`cosim sweep`: real FMUs, a real local process pool and a real Dask LocalCluster, tables read back
from Parquet and CSV. Short runs (1 s simulated) keep the module within ~20 s."""

from __future__ import annotations

import json
import math
import os
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from cosim.errors import CosimError
from cosim.sweep import expand, load_spec, read_table, run_sweep
from cosim.sweep import table as tbl
from cosim.sweep.plots import pareto_front
from cosim.sweep.worker import WALL_COLUMNS

from test_cli import cosim

HOP = textwrap.dedent("""\
    name = "short-hop"
    description = "0.2 m along x in 0.8 s (sweep tests)"
    duration = 0.8
    seed = 1

    [planner]
    mode = "fixed"
    a_max = 2.0
    v_max = 2.0

    [[events]]
    t = 0.0
    target = { x = 0.2, y = 0.0 }
    """)
# Accepted by the scenario and the master, rejected by the plant FMU at fmi2SetInteger: a run
# that fails when it starts, so its row carries the FMU's error.
BAD_HOP = HOP.replace('name = "short-hop"', 'name = "bad-hop"') + "\n[plant]\nn_substeps = 20000\n"

SPEC = textwrap.dedent("""\
    [sweep]
    name = "hop"
    scenarios = ["hop.toml", "bad-hop.toml"]
    seeds = [1, 2]

    [params]
    "planner.a_max" = { list = [1.5, 3.0, 6.0] }
    """)


def write_spec(folder: Path, text: str, name: str = "spec.toml") -> Path:
    (folder / "hop.toml").write_text(HOP)
    (folder / "bad-hop.toml").write_text(BAD_HOP)
    p = folder / name
    p.write_text(text)
    return p


def rows_without_wall(path: Path) -> list[dict]:
    return read_table(path).drop_columns(list(WALL_COLUMNS) + ["log_path"]).to_pylist()


def assert_same_rows(a: list[dict], b: list[dict]) -> None:
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        assert ra.keys() == rb.keys()
        for k in ra:
            va, vb = ra[k], rb[k]
            if isinstance(va, float) and math.isnan(va):
                assert isinstance(vb, float) and math.isnan(vb), (k, va, vb)
            else:
                assert va == vb, (ra["key"], k, va, vb)


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory, local_pool):
    folder = tmp_path_factory.mktemp("sweep")
    spec = load_spec(write_spec(folder, SPEC))
    runs = expand(spec)
    out = folder / "out" / "hop.parquet"
    result = run_sweep(spec, runs, out, local_pool, logs_dir=folder / "logs")
    return spec, runs, out, result


def test_local_sweep_writes_one_row_per_run(local_sweep, fmus):
    spec, runs, out, result = local_sweep
    assert (result.total, result.skipped, result.ran, result.errors) == (12, 0, 12, 6)
    t = read_table(out)
    assert t.column_names[:4] == ["key", "scenario", "seed", "planner.a_max"]
    for col in ("time_to_target_s", "bound_s", "ratio_to_bound", "peak_wheel_slip", "overshoot_m",
                "max_lateral_m", "heading_excursion_rad", "lowest_safety_factor", "rtf", "error"):
        assert col in t.column_names
    assert str(t.schema.field("planner.a_max").type) == "double"
    rows = t.to_pylist()
    # In spec order: scenario, then parameter value, then seed.
    assert [(r["scenario"], r["planner.a_max"], r["seed"]) for r in rows] == [
        (s, a, seed) for s in ("hop.toml", "bad-hop.toml") for a in (1.5, 3.0, 6.0) for seed in (1, 2)]
    assert len({r["key"] for r in rows}) == 12
    good, bad = rows[:6], rows[6:]
    for r in bad:   # a failed run is a row with its error, not a lost sweep
        assert r["completed"] is False and "n_substeps" in r["error"]
        assert math.isnan(r["time_to_target_s"])
    for r in good:
        assert r["error"] is None and r["completed"] is True and r["sim_time_s"] == pytest.approx(0.8)
        assert Path(r["log_path"]).is_file()    # --logs
    # The physics shows through: a_max 1.5 and 3 arrive (3 sooner); 6 m/s^2 exceeds the grip, the
    # wheels spin (peak slip ~2) and the robot overshoots instead of arriving.
    by_a = {a: [r for r in good if r["planner.a_max"] == a] for a in (1.5, 3.0, 6.0)}
    assert all(0.5 < r["time_to_target_s"] < 0.8 for r in by_a[1.5])
    assert all(r["time_to_target_s"] < min(x["time_to_target_s"] for x in by_a[1.5]) for r in by_a[3.0])
    assert all(math.isnan(r["time_to_target_s"]) and r["peak_wheel_slip"] > 1.5 and r["overshoot_m"] > 0.01
               for r in by_a[6.0])
    # The bound column is optional: nan unless cosim.analysis.bound exists.
    from cosim.sweep.worker import bound_available

    if not bound_available():
        assert all(math.isnan(r["bound_s"]) and math.isnan(r["ratio_to_bound"]) for r in rows)
    else:
        from cosim.analysis.bound import physical_bound
        from cosim.config.scenario import from_dict

        for r in good:
            run = next(x for x in runs if x.key == r["key"])
            assert r["bound_s"] == physical_bound(from_dict(run.scenario)) > 0
            if r["time_to_target_s"] == r["time_to_target_s"]:
                assert r["ratio_to_bound"] == pytest.approx(r["time_to_target_s"] / r["bound_s"])
                assert r["ratio_to_bound"] > 1.0    # nothing beats physics


def test_a_row_equals_the_same_run_done_directly(local_sweep, fmus):
    from cosim.master import Simulation
    from cosim.config.scenario import from_dict

    spec, runs, out, _ = local_sweep
    row = read_table(out).to_pylist()[3]                 # hop.toml, a_max 3.0, seed 2
    run = next(r for r in runs if r.key == row["key"])
    assert run.scenario["planner"]["a_max"] == 3.0 and run.scenario["seed"] == 2
    s = Simulation(from_dict(run.scenario)).run()
    assert row["time_to_target_s"] == s.time_to_target_s
    assert row["peak_wheel_slip"] == s.peak_wheel_slip
    assert row["overshoot_m"] == s.overshoot_m and row["max_lateral_m"] == s.max_lateral_m
    assert row["heading_excursion_rad"] == s.heading_excursion_rad
    assert row["final_error_m"] == s.final_error_m and row["lowest_safety_factor"] == s.lowest_safety_factor


def test_csv_matches_parquet(local_sweep):
    _, _, out, _ = local_sweep
    p = read_table(out).to_pylist()
    c = read_table(tbl.csv_path(out)).to_pylist()
    assert len(c) == len(p)
    for rp, rc in zip(p, c):
        for k in ("key", "scenario", "seed", "planner.a_max", "completed"):
            assert rp[k] == rc[k]
        for k in ("time_to_target_s", "peak_wheel_slip", "overshoot_m"):
            assert (math.isnan(rp[k]) and (rc[k] is None or math.isnan(rc[k]))) or rp[k] == rc[k]


def test_rerun_skips_done_rows_and_resumes_an_interrupted_sweep(local_sweep, local_pool, tmp_path):
    spec, runs, out, _ = local_sweep
    before = rows_without_wall(out)
    again = run_sweep(spec, runs, out, local_pool)
    assert (again.skipped, again.ran) == (12, 0)
    assert_same_rows(rows_without_wall(out), before)
    # An interrupted sweep: only the first 5 rows reached the journal (and the table is gone).
    journal = tbl.journal_path(out)
    lines = journal.read_text().splitlines(keepends=True)
    cut = tmp_path / "cut.parquet"
    tbl.journal_path(cut).write_text("".join(lines[:5]) + lines[5][:17])   # and a torn last line
    resumed = run_sweep(spec, runs, cut, local_pool)
    assert (resumed.skipped, resumed.ran) == (5, 7)
    assert_same_rows(rows_without_wall(cut), before)


def test_retry_errors_reruns_failed_rows(local_sweep, local_pool):
    spec, runs, out, _ = local_sweep
    r = run_sweep(spec, runs, out, local_pool, retry_errors=True)
    assert (r.skipped, r.ran, r.errors) == (6, 6, 6)    # the 6 failing runs again, failing again


def _worker_dies(task, fmus):
    os._exit(3)   # a worker process killed mid-run (segfault, OOM killer)


def test_runs_lost_with_a_worker_are_rows_but_run_again(local_sweep, tmp_path, monkeypatch):
    from cosim.sweep import LocalPool
    from cosim.sweep import runner

    spec, runs, _, _ = local_sweep
    monkeypatch.setattr(runner, "run_task", _worker_dies)
    pool = LocalPool(1)     # forked after the patch: its worker runs _worker_dies
    try:
        out = tmp_path / "lost.parquet"
        r = run_sweep(spec, runs[:3], out, pool)
        rows = read_table(out).to_pylist()
        assert r.errors == 3 and all(row["error"].startswith("executor: BrokenProcessPool") for row in rows)
        assert tbl.done_rows(out) == {}      # not journaled: the next invocation runs them
        monkeypatch.undo()
        again = run_sweep(spec, runs[:3], out, pool)   # the broken pool is made anew
    finally:
        pool.close()
    assert (again.ran, again.errors) == (3, 0)


def test_dask_cluster_gives_the_same_table(local_sweep, tmp_path):
    from distributed import LocalCluster

    from cosim.sweep import DaskExecutor

    spec, runs, out, _ = local_sweep
    seed1 = [r for r in runs if r.seed == 1]        # half the sweep: 3 runs + 3 failing ones
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        ex = DaskExecutor(cluster.scheduler_address)
        try:
            assert ex.workers == 2
            dask_out = tmp_path / "dask.parquet"
            r = run_sweep(spec, seed1, dask_out, ex)
        finally:
            ex.close()
    assert (r.ran, r.errors) == (6, 3)
    local = [row for row in rows_without_wall(out) if row["seed"] == 1]
    assert_same_rows(rows_without_wall(dask_out), local)


def test_grid_random_and_lhs_expansion(tmp_path, fmus):
    spec = load_spec(write_spec(tmp_path, textwrap.dedent("""\
        [sweep]
        scenarios = ["hop.toml"]
        seeds = 2
        samples = 4
        sample_seed = 7

        [params]
        "planner.a_max" = { grid = [1.0, 3.0, 3] }
        "control.zeta" = { lhs = [0.4, 1.0] }
        "plant.mu.c1" = { lhs = [0.5, 0.9] }
        "traction.hold_ticks" = { random = [1, 20], integer = true }
        """)))
    runs = expand(spec, validate=False)
    assert len(runs) == 3 * 4 * 2
    assert [r.seed for r in runs[:4]] == [1, 2, 1, 2]
    assert sorted({r.params["planner.a_max"] for r in runs}) == [1.0, 2.0, 3.0]
    zeta = sorted({r.params["control.zeta"] for r in runs})
    # Latin hypercube: one draw in each quarter of the range.
    assert [int((z - 0.4) / 0.6 * 4) for z in zeta] == [0, 1, 2, 3]
    assert all(isinstance(r.params["traction.hold_ticks"], int) and 1 <= r.params["traction.hold_ticks"] <= 20
               for r in runs)
    # The values reach the scenario as --set would put them.
    assert runs[0].scenario["plant"]["mu.c1"] == runs[0].params["plant.mu.c1"]
    assert runs[0].scenario["control"]["zeta"] == runs[0].params["control.zeta"]
    # Reproducible: the same spec gives the same runs and keys.
    assert [r.key for r in expand(load_spec(spec.base_dir / "spec.toml"), validate=False)] == [r.key for r in runs]
    # Nested tables spell the same path as a quoted key.
    nested = write_spec(tmp_path, '[sweep]\nscenarios = ["hop.toml"]\n[params.plant.mu]\nc1 = { list = [0.5] }\n', "n.toml")
    assert load_spec(nested).param_names == ["plant.mu.c1"]


BAD_SPECS = [
    ('"planner.nope" = { list = [1.0] }', "params.planner.nope"),
    ('"wheels.grip" = { list = [1.0] }', "params.wheels.grip: unknown path"),
    ('"plant.mass" = { list = [30.0] }', "plant.mass: not a TurtlePlant parameter"),
    ('"planner.a_max" = { grid = [3.0, 1.0, 4] }', "params.planner.a_max.grid: empty range"),
    ('"planner.a_max" = { random = [2.0, 2.0] }', "params.planner.a_max.random: empty range"),
    ('"planner.a_max" = { list = [] }', "params.planner.a_max.list: empty list"),
    ('"planner.a_max" = { list = ["fast"] }', 'params.planner.a_max = "fast"'),
    ('"planner.a_max" = { grid = ["a", "b", 3] }', "params.planner.a_max.grid: lo and hi must be finite numbers"),
    ('"planner.a_max" = { grid = [1.0, 3.0, 2.5] }', "params.planner.a_max.grid[2] (n)"),
    ('"planner.a_max" = { list = [1.0, 500.0] }', "params.planner.a_max = 500.0"),
    ('"traction.enabled" = { list = [true, 1] }', "params.traction.enabled.list: expected numbers, booleans"),
    ('"planner.a_max" = { steps = [1, 2] }', "params.planner.a_max: expected exactly one of"),
    ('"seed" = { list = [1, 2] }', "params.seed: unknown path (seeds are swept with seeds)"),
]


@pytest.mark.parametrize("params, fragment", BAD_SPECS, ids=[f[1][:40] for f in BAD_SPECS])
def test_bad_params_named_before_anything_runs(tmp_path, fmus, params, fragment):
    spec = write_spec(tmp_path, f'[sweep]\nscenarios = ["hop.toml"]\n\n[params]\n{params}\n')
    with pytest.raises(CosimError) as e:
        expand(load_spec(spec))
    assert fragment in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("sweep, fragment", [
    ('scenarios = ["hop.toml"]\nseeds = 0', "sweep.seeds: zero seeds"),
    ('scenarios = ["hop.toml"]\nseeds = []', "sweep.seeds: zero seeds"),
    ('scenarios = ["hop.toml"]\nseeds = [1, -2]', "sweep.seeds[1]"),
    ('scenarios = ["hop.toml"]\nseeds = "three"', "sweep.seeds: expected a count or a list"),
    ('scenarios = []', "sweep.scenarios: expected a non-empty list"),
    ('scenarios = ["no-such-scenario"]', "sweep.scenarios[0]: scenario 'no-such-scenario'"),
    ('scenarios = ["hop.toml"]\nseed = 3', "sweep: unknown field(s) ['seed']"),
    ('scenarios = ["hop.toml"]\nset = ["planner.a_max=lots"]', "sweep.set"),
    ('scenarios = ["hop.toml"]\nsamples = 4', "sweep.samples: no random or lhs parameter"),
    ('scenarios = ["hop.toml"]\nduration = -1', "sweep.duration"),
])
def test_bad_sweep_table_named(tmp_path, fmus, sweep, fragment):
    spec = write_spec(tmp_path, f"[sweep]\n{sweep}\n")
    with pytest.raises(CosimError) as e:
        expand(load_spec(spec))
    assert fragment in str(e.value)


def test_random_params_need_samples(tmp_path):
    spec = write_spec(tmp_path, '[sweep]\nscenarios = ["hop.toml"]\n[params]\n"planner.a_max" = { random = [1.0, 2.0] }\n')
    with pytest.raises(CosimError, match="sweep.samples: missing"):
        load_spec(spec)


def test_physical_bound_column_filled_when_cosim_bound_exists(tmp_path, fmus, monkeypatch):
    import types

    from cosim.sweep.worker import run_task

    fake = types.ModuleType("cosim.analysis.bound")
    fake.physical_bound = lambda sc: 0.25
    monkeypatch.setitem(sys.modules, "cosim.analysis.bound", fake)
    spec = load_spec(write_spec(tmp_path, '[sweep]\nscenarios = ["hop.toml"]\nduration = 0.8\n'))
    run = expand(spec, validate=False)[0]
    row = run_task({"key": run.key, "scenario": run.scenario}, fmus)
    assert row["error"] is None and row["bound_s"] == 0.25
    assert row["ratio_to_bound"] == pytest.approx(row["time_to_target_s"] / 0.25)


def test_unreachable_scheduler_is_a_user_error(fmus):
    from cosim.sweep import DaskExecutor

    with pytest.raises(CosimError, match="--scheduler tcp://127.0.0.1:9: cannot reach the Dask scheduler"):
        DaskExecutor("tcp://127.0.0.1:9", timeout_s=1.0)


def test_controller_design_is_cached_per_process():
    from cosim.control.design import design

    assert design(5.0, 0.8) is design(5.0, 0.8)           # a sweep's runs share it
    assert design(5.0, 0.5) is not design(5.0, 0.8) and design(5.0, 0.5).zeta == 0.5


def test_dask_worker_with_other_code_is_refused(fmus, monkeypatch):
    from distributed import LocalCluster

    from cosim.sweep import DaskExecutor
    from cosim.sweep import worker

    calls = iter(["here", "there"])
    monkeypatch.setattr(worker, "code_hash", lambda: next(calls, "there"))   # the client, then the worker
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with pytest.raises(CosimError, match=r"runs other turtle-cosim code \(sources there, here here\)"):
            DaskExecutor(cluster.scheduler_address)


def test_pareto_front():
    a = np.array([1.0, 2.0, 3.0, 1.5, np.nan, 2.5])
    b = np.array([5.0, 1.0, 0.5, 6.0, 0.1, 1.5])
    assert list(pareto_front(a, b)) == [0, 1, 2]


def test_cli_sweep_resume_plot_and_errors(local_sweep, tmp_path, capsys):
    spec, runs, out, _ = local_sweep
    spec_path = spec.base_dir / "spec.toml"
    # The CLI on a finished table: validates, starts its pool, runs nothing.
    r = cosim("sweep", spec_path, "--out", out, "--workers", "1")
    assert r.returncode == 0, r.stderr
    assert "12 runs (12 already done, 0 run now, 6 with an error)" in r.stdout
    assert "n_substeps" in r.stdout and "Traceback" not in r.stderr
    capsys.readouterr()
    # Plots (in-process, the same entry point): the Pareto front, a parameter against a metric,
    # a heat map.
    from cosim.cli import main

    assert main(["sweep", "--plot", str(out), "--out", str(tmp_path)]) == 0
    pngs = [Path(line) for line in capsys.readouterr().out.split()]
    assert [p.name for p in pngs] == ["hop-pareto.png", "hop-planner.a_max-time_to_target_s.png"]
    from cosim.sweep.plots import plot_table

    pngs += plot_table(read_table(out), tmp_path, "h", "planner.a_max", "seed", "peak_wheel_slip")
    assert pngs[-1].name == "h-planner.a_max-seed-peak_wheel_slip.png"
    import matplotlib.image as mpimg

    for p in pngs:
        img = mpimg.imread(p)
        assert img.shape[0] > 300 and img.shape[1] > 500 and img.std() > 0.01
    # Bad input: one line naming the field, exit 2, nothing written.
    bad = write_spec(tmp_path, '[sweep]\nscenarios = ["hop.toml"]\nseeds = 0\n', "bad.toml")
    assert main(["sweep", str(bad), "--out", str(tmp_path / "bad.parquet")]) == 2
    assert capsys.readouterr().err == "cosim: error: sweep.seeds: zero seeds (a count >= 1 or a non-empty list), got 0\n"
    assert not (tmp_path / "bad.parquet").exists() and not tbl.journal_path(tmp_path / "bad.parquet").exists()


@pytest.mark.parametrize("args, fragments", [
    (["--plot", "{tmp}/none.parquet"], ["none.parquet", "not found"]),
    (["--plot", "{tmp}/broken.parquet"], ["broken.parquet: not a readable Parquet/CSV table"]),
    (["--plot", "{out}", "--x", "planner.v_max"], ["'planner.v_max': no such column"]),
    (["--plot", "{out}", "--y", "seed"], ["--y: needs --x"]),
    (["{spec}", "--workers", "0"], ["--workers: expected an integer >= 1"]),
    (["{spec}", "--workers", "2", "--scheduler", "tcp://127.0.0.1:9"], ["--workers: not with --scheduler"]),
    (["{spec}", "--out", "{tmp}/t.csv"], ["expected a .parquet file"]),
    (["{spec}", "--plot", "{out}"], ["not both"]),
    ([], ["missing SPEC.toml"]),
])
def test_cli_sweep_bad_arguments_one_line(local_sweep, tmp_path, capsys, args, fragments):
    """The same entry point as the `cosim` script, in-process: one line, exit 2, no traceback."""
    from cosim.cli import main

    spec, _, out, _ = local_sweep
    (tmp_path / "broken.parquet").write_text("not parquet")
    argv = [a.format(tmp=tmp_path, out=out, spec=spec.base_dir / "spec.toml") for a in args]
    assert main(["sweep", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("cosim: error: "), err
    for f in fragments:
        assert f in err[0]


def test_table_metadata(local_sweep):
    _, _, out, _ = local_sweep
    meta = read_table(out).schema.metadata
    assert json.loads(meta[b"cosim.sweep.params"]) == ["planner.a_max"]


@pytest.mark.parametrize("path", sorted((Path(__file__).resolve().parent.parent / "examples" / "sweeps").glob("*.toml")),
                         ids=lambda p: p.name)
def test_example_specs_validate(path, fmus):
    """The shipped example specs stay valid as the options they name evolve."""
    from cosim.sweep.tune import load_tune_spec

    if "[tune]" in path.read_text():
        assert load_tune_spec(path).runs_per_trial >= 1
    else:
        assert len(expand(load_spec(path))) >= 1
