"""One sweep run, as a worker process (local pool or Dask worker) executes it.

A task is plain data (picklable, small): the resolved scenario dict, its key, an optional log path.
The FMUs come as `fmus`: either {model: path} of FMUs on this machine (the local pool) or
{model: bytes} of the client's built .fmu files (Dask: scattered once to every worker, so workers
need no compiler and run byte-identical binaries). Bytes are written once per worker into a cache
folder named by their sha256 (tempdir/turtle-cosim-fmus/HASH/), atomically.

Every failure of the run itself (bad value caught late, FMU error, exception) comes back as a row
with `error` set: a failed run never loses the sweep.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
import time
from pathlib import Path
from typing import Any

from cosim.code_version import code_hash  # noqa: F401 - the executor compares it across workers

METRICS = ("time_to_target_s", "bound_s", "ratio_to_bound", "bound_prescient_s", "bound_overshoot_m",
           "final_error_m", "peak_wheel_slip",
           "peak_slip_after_50ms", "overshoot_m", "max_lateral_m", "heading_excursion_rad", "given_back_m",
           "lowest_safety_factor", "longest_spin_s")
#: Summary attributes copied as they are (nan where this version's Summary lacks one).
_SUMMARY = ("final_error_m", "peak_wheel_slip", "peak_slip_after_50ms", "overshoot_m", "max_lateral_m",
            "heading_excursion_rad", "given_back_m", "lowest_safety_factor", "longest_spin_s")
#: Columns that depend on the machine's load, not on the run: left out when comparing tables.
WALL_COLUMNS = ("wall_time_s", "rtf")

_fmu_cache: dict[str, dict[str, str]] = {}
_threads_limited = False


def limit_blas_threads() -> None:
    """One BLAS thread in this (worker) process, once. numpy/scipy's OpenBLAS otherwise starts a
    thread per core for the set-up's small matrix solves (the observer's Riccati equations) and
    spins them against the other workers: measured on 2 busy cores, a Simulation's set-up took
    0.17 s instead of 0.04 s and a 0.8 s run 0.50 s instead of 0.35 s."""
    global _threads_limited
    if not _threads_limited:
        _threads_limited = True
        try:
            from threadpoolctl import threadpool_limits

            threadpool_limits(1)
        except Exception:  # noqa: BLE001 - only a speed-up
            pass


def materialize_fmus(fmus: dict[str, Any]) -> dict[str, Path]:
    """{model: path}; bytes are written into a content-addressed cache folder first."""
    if all(isinstance(v, (str, Path)) for v in fmus.values()):
        return {k: Path(v) for k, v in fmus.items()}
    digest = hashlib.sha256()
    for name in sorted(fmus):
        digest.update(name.encode() + b"\0" + hashlib.sha256(fmus[name]).digest())
    h = digest.hexdigest()[:16]
    if h not in _fmu_cache:
        folder = Path(tempfile.gettempdir()) / "turtle-cosim-fmus" / h
        folder.mkdir(parents=True, exist_ok=True)
        paths = {}
        for name, blob in fmus.items():
            p = folder / f"{name}.fmu"
            if not p.exists() or p.read_bytes() != blob:
                tmp = folder / f".{name}.{os.getpid()}.tmp"
                tmp.write_bytes(blob)
                os.replace(tmp, p)
            paths[name] = str(p)
        _fmu_cache[h] = paths
    return {k: Path(v) for k, v in _fmu_cache[h].items()}


_bound_cache: dict[str, tuple] = {}




def bound_figures(scenario) -> tuple[float, float, float]:
    """(causal, prescient, unavoidable overshoot of the causal one) of `cosim.analysis.bound.bounds`, where it
    exists, else nan. A cosim.analysis.bound without `bounds` (an older one) gives physical_bound as the causal
    figure and nan for the others. Cached per worker by the scenario without its seed (the bound does
    not depend on noise): computed once per scenario per worker."""
    nan3 = (math.nan, math.nan, math.nan)
    import importlib

    try:
        mod = importlib.import_module("cosim.analysis.bound")   # sys.modules' entry (a test may swap it)
    except ImportError:
        return nan3
    import json

    d = scenario.to_dict()
    d.pop("seed", None)
    key = f"{id(mod)}:" + json.dumps(d, sort_keys=True)   # per implementation (a test may swap it)
    if key not in _bound_cache:
        try:
            if hasattr(mod, "bounds"):
                b = mod.bounds(scenario)
                v = (float(b.causal_s), float(b.prescient_s), float(b.overshoot_m))
            else:
                v = (float(mod.physical_bound(scenario)), math.nan, math.nan)
        except Exception:  # noqa: BLE001 - "where known": a scenario the bound cannot judge
            v = nan3
        if len(_bound_cache) > 4096:
            _bound_cache.clear()
        ok = math.isfinite(v[0]) and v[0] > 0
        _bound_cache[key] = v if ok else nan3
    return _bound_cache[key]


def physical_bound(scenario) -> float:
    """The physical lower bound on the time to target (the causal figure of cosim.analysis.bound, where it
    exists), else nan."""
    return bound_figures(scenario)[0]


def bound_available() -> bool:
    try:
        import cosim.analysis.bound  # noqa: F401
    except ImportError:
        return False
    return True


def _empty(error: str, wall: float) -> dict[str, Any]:
    row = {m: math.nan for m in METRICS}
    row.update(completed=False, sim_time_s=0.0, wall_time_s=wall, rtf=math.nan, error=error, log_path=None)
    return row


def run_task(task: dict[str, Any], fmus: dict[str, Any]) -> dict[str, Any]:
    """Run one task; returns {"key": ..., metrics..., "error": str | None}. Never raises for a
    failure of the run (only KeyboardInterrupt passes)."""
    limit_blas_threads()
    t0 = time.perf_counter()
    try:
        from cosim.errors import CosimError
        from cosim.master import Simulation
        from cosim.config.scenario import from_dict

        sc = from_dict(task["scenario"], task.get("source", "<sweep>"))
        log = task.get("log")
        if log:
            Path(log).parent.mkdir(parents=True, exist_ok=True)
        try:
            sim = Simulation(sc, log, fmu_paths=materialize_fmus(fmus))
            s = sim.run()
        except CosimError as exc:
            row = _empty(str(exc), time.perf_counter() - t0)
        else:
            ttt = math.nan if s.time_to_target_s is None else float(s.time_to_target_s)
            bound, prescient, over = bound_figures(sc)
            row = {"time_to_target_s": ttt, "bound_s": bound,
                   "ratio_to_bound": ttt / bound if math.isfinite(bound) else math.nan,
                   "bound_prescient_s": prescient, "bound_overshoot_m": over}
            row.update({k: float(getattr(s, k, math.nan)) for k in _SUMMARY})
            row.update({
                "completed": bool(s.completed), "sim_time_s": float(s.sim_time_s),
                "wall_time_s": float(s.wall_time_s), "rtf": float(s.real_time_factor),
                "error": s.error, "log_path": s.log_path,
            })
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # noqa: BLE001 - a failed run is a row, not a lost sweep
        row = _empty(f"{type(exc).__name__}: {exc}", time.perf_counter() - t0)
    row["key"] = task["key"]
    return row
