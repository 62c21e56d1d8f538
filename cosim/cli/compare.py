"""`cosim compare LOG [--out DIR]`: the observer, the compensated accelerometer and the slip detector
of a run against ground truth (the analysis: cosim.analysis.compare)."""

from __future__ import annotations

from pathlib import Path

from cosim.analysis.compare import compare_log
from cosim.errors import CosimError


def _one_blas_thread():
    """One BLAS thread while comparing: the lag search's ~180 dot products a segment, each split
    over OpenBLAS's spinning threads, took 3x the CPU of the whole comparison on 2 busy cores (a
    10-minute log: 93 s instead of 29 s); single-threaded they cost microseconds. The caller's
    setting is put back after (cli.main from a script or a test)."""
    try:
        from threadpoolctl import threadpool_limits

        return threadpool_limits(1, user_api="blas")
    except Exception:  # noqa: BLE001 - only a speed-up
        import contextlib

        return contextlib.nullcontext()


def cmd_compare(args) -> int:
    with _one_blas_thread():
        return _compare(args)


def _compare(args) -> int:
    try:
        cmp_ = compare_log(args.log)
        table = cmp_.table()
    except (IndexError, TypeError, ValueError, KeyError, ZeroDivisionError) as exc:  # a log of another shape
        raise CosimError(f"log: {args.log}: cannot compare: {type(exc).__name__}: {exc}") from None
    print(table)
    if args.out:
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise CosimError(f"--out: {out} is not a folder")
        try:
            paths = cmp_.plots(out)
        except OSError as exc:
            raise CosimError(f"--out: cannot write into {out}: {exc.strerror or exc}") from None
        for p in paths:
            print(f"cosim compare: wrote {p}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("compare", help="acceleration estimates and slip detection of a log vs ground truth",
                       description="RMS / peak error of the observer, the compensated accelerometer and "
                                   "double differencing against /plant/truth; observer lag; slip detection "
                                   "latency and false alarms; position error vs the vision noise.")
    p.add_argument("log", help="an MCAP log written by `cosim run` (with the observer as estimator)")
    p.add_argument("--out", help="directory for the PNG figures")
    p.set_defaults(func=cmd_compare)
