"""`cosim sweep SPEC.toml`, `cosim sweep --plot TABLE` and `cosim tune SPEC.toml`."""

from __future__ import annotations

import sys
from pathlib import Path

from cosim.errors import CosimError


def _workers(text: str | None, option: str = "--workers") -> int | None:
    if text is None:
        return None
    try:
        n = int(text)
    except ValueError:
        raise CosimError(f"{option}: expected an integer >= 1, got {text!r}") from None
    if n < 1:
        raise CosimError(f"{option}: expected an integer >= 1, got {n}")
    return n


def _writable_folder(path: Path, option: str) -> None:
    """The folder of an output file exists (made if need be) and takes a new file: checked before
    any run, so that an unwritable `--out` (or the default `sweeps/` in a read-only working
    directory) is one line and exit 2, not a failure after the runs."""
    import tempfile

    folder = path.parent
    if folder.exists() and not folder.is_dir():
        raise CosimError(f"{option}: {folder} is a file, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise CosimError(f"{option}: cannot write into {folder}/: {exc.strerror or exc}") from None


def _progress(args) -> bool:
    return not args.quiet and sys.stderr.isatty()


def cmd_sweep(args) -> int:
    if args.plot:
        if args.spec:
            raise CosimError("sweep: give either SPEC.toml (run a sweep) or --plot TABLE (plot one), not both")
        return _plot(args)
    if not args.spec:
        raise CosimError("sweep: missing SPEC.toml (or --plot TABLE)")
    for opt in ("x", "y", "metric"):
        if getattr(args, opt):
            raise CosimError(f"--{opt}: only with --plot TABLE")
    from cosim.sweep import expand, load_spec, make_executor, run_sweep

    workers = _workers(args.workers)
    if args.out and not args.out.endswith(".parquet"):
        raise CosimError(f"--out {args.out!r}: expected a .parquet file (the CSV is written beside it)")
    if args.scheduler and workers:
        raise CosimError("--workers: not with --scheduler (the cluster has its own workers)")
    spec = load_spec(args.spec)
    from cosim.cli.scenario_args import fmu_choices

    runs = expand(spec, fmus=fmu_choices(args.fmu))   # validated: nothing has run yet
    out = Path(args.out) if args.out else Path("sweeps") / f"{spec.name}.parquet"
    _writable_folder(out, "--out" if args.out else "sweep (default --out sweeps/)")
    if args.logs:
        _writable_folder(Path(args.logs) / "x", "--logs")
    executor = make_executor(args.scheduler, workers)
    try:
        print(f"cosim sweep: {spec.name}: {len(runs)} runs on {executor.description}", flush=True)
        r = run_sweep(spec, runs, out, executor, Path(args.logs) if args.logs else None,
                      progress=_progress(args), retry_errors=args.retry_errors)
    finally:
        executor.close()
    print(f"cosim sweep: {r.total} runs ({r.skipped} already done, {r.ran} run now, {r.errors} with an error) "
          f"in {r.wall_s:.1f} s -> {r.table}, {r.csv}")
    if r.errors:
        from cosim.sweep import read_table

        t = read_table(r.table)
        errs = [(k, e) for k, e in zip(t.column("key").to_pylist(), t.column("error").to_pylist()) if e]
        print(f"  first error ({errs[0][0]}): {errs[0][1]}")
    return 0


def _plot(args) -> int:
    from cosim.sweep import read_table
    from cosim.sweep.plots import plot_table

    table_path = Path(args.plot)
    t = read_table(table_path)
    if args.out and args.out.endswith(".png"):
        if not args.x:
            raise CosimError("--out FILE.png: needs --x (one figure); without --x give a folder")
        out_dir, stem = Path(args.out).parent, None
    else:
        out_dir = Path(args.out) if args.out else table_path.parent
        stem = table_path.stem
    paths = plot_table(t, out_dir, stem or "plot", args.x, args.y, args.metric or "time_to_target_s")
    if stem is None:
        paths[0].replace(args.out)
        paths = [Path(args.out)]
    for p in paths:
        print(p)
    return 0


def cmd_tune(args) -> int:
    from cosim.sweep import make_executor
    from cosim.sweep.tune import load_tune_spec, run_study

    workers = _workers(args.workers)
    if args.out and not args.out.endswith(".parquet"):
        raise CosimError(f"--out {args.out!r}: expected a .parquet file (the CSV is written beside it)")
    trials = _workers(args.trials, "--trials")
    spec = load_tune_spec(args.spec)        # validated: nothing has run yet
    out = Path(args.out) if args.out else Path("sweeps") / f"{spec.name}-study.parquet"
    storage = Path(args.storage) if args.storage else out.with_name(out.name.removesuffix(".parquet") + ".optuna.log")
    _writable_folder(out, "--out" if args.out else "tune (default --out sweeps/)")
    _writable_folder(storage, "--storage")
    if trials is not None:
        spec.trials = trials
    executor = make_executor(args.scheduler, workers)
    try:
        print(f"cosim tune: {spec.name}: {spec.trials} trials x {spec.runs_per_trial} runs on "
              f"{executor.description}; study in {storage}", flush=True)
        res = run_study(spec, executor, storage, out, progress=_progress(args))
    finally:
        executor.close()
    print(f"cosim tune: {res.complete} trials complete ({res.ran} now) -> {res.table}, {res.csv}")
    if res.best is None:
        print("cosim tune: no trial completed")
        return 0
    print(f"best objective {res.best.value:.6g} (trial {res.best.number}):")
    print("  " + res.set_line)
    return 0


def register(sub) -> None:
    p = sub.add_parser(
        "sweep", help="run a parameter sweep (table of summaries as Parquet + CSV), or plot one",
        description="Run every combination of a sweep spec (README, 'Sweeps and tuning') on a local process pool or a "
                    "Dask cluster; one summary row per run, resumable. With --plot TABLE: PNG figures.")
    p.add_argument("spec", nargs="?", help="sweep spec (.toml)")
    p.add_argument("--out", help="table to write (.parquet; CSV beside it; default sweeps/NAME.parquet); "
                                 "with --plot: a folder, or FILE.png with --x")
    p.add_argument("--logs", metavar="DIR", help="write each run's MCAP log into DIR")
    p.add_argument("--fmu", action="append", metavar="KIND=PATH",
                   help="every run uses another FMU for a block: plant=PATH or motor=PATH (as `cosim run`)")
    p.add_argument("--workers", help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask cluster, e.g. tcp://host:8786")
    p.add_argument("--retry-errors", action="store_true", help="run again the rows that ended with an error")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--plot", metavar="TABLE", help="plot a sweep table instead of running a sweep")
    p.add_argument("--x", help="--plot: parameter on the x axis")
    p.add_argument("--y", help="--plot: second parameter (heat map of the metric)")
    p.add_argument("--metric", help="--plot: metric column (default time_to_target_s)")
    p.set_defaults(func=cmd_sweep)

    q = sub.add_parser(
        "tune", help="search parameters with Optuna to minimise an objective over scenarios and seeds",
        description="Optuna study over the parameters of a tune spec (README, 'Sweeps and tuning'); resumes from its "
                    "storage file; prints the best parameters as a --set line and writes the study's table.")
    q.add_argument("spec", help="tune spec (.toml)")
    q.add_argument("--out", help="study table (.parquet; CSV beside it; default sweeps/NAME-study.parquet)")
    q.add_argument("--storage", help="Optuna journal file (default beside the table, NAME-study.optuna.log)")
    q.add_argument("--trials", help="total trials wanted (overrides the spec's tune.trials)")
    q.add_argument("--workers", help="local worker processes (default: one per core)")
    q.add_argument("--scheduler", metavar="ADDRESS", help="run the trials' runs on a Dask cluster")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=cmd_tune)
