"""Running a list of sweep runs on an executor, resumable through the table's journal."""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cosim.sweep import table as tbl
from cosim.sweep.spec import Run, SweepSpec
from cosim.sweep.worker import _empty, run_task


@dataclass
class SweepResult:
    table: Path
    csv: Path
    total: int        # runs in the sweep
    skipped: int      # already in the journal / table
    ran: int          # run now
    errors: int       # rows with an error (all of them, old and new)
    wall_s: float


def _log_name(run: Run, logs_dir: Path) -> str:
    return str(logs_dir / f"{Path(run.label).stem}-s{run.seed}-{run.key}.mcap")


def task_of(run: Run, logs_dir: Path | None) -> dict[str, Any]:
    return {"key": run.key, "scenario": run.scenario, "source": run.source,
            "log": _log_name(run, logs_dir) if logs_dir else None}


def execute(runs: list[Run], executor, logs_dir: Path | None = None, journal: "tbl.Journal | None" = None,
            progress: bool = False, desc: str = "sweep", initial: int = 0,
            total: int | None = None) -> dict[str, dict]:
    """Run `runs` on `executor`; rows by key (the run's key, label, seed and params + metrics).
    Rows of runs that ran are added to `journal`; runs the executor lost (a worker died) become
    error rows that are not journaled, so the next invocation runs them again."""
    from tqdm import tqdm

    by_key = {r.key: r for r in runs}
    rows: dict[str, dict] = {}
    bar = tqdm(total=total if total is not None else len(runs), initial=initial, unit="run", desc=desc,
               file=sys.stderr, disable=not progress, dynamic_ncols=True)
    errors = 0
    try:
        for task, result, exc in executor.map(run_task, [task_of(r, logs_dir) for r in runs]):
            run = by_key[task["key"]]
            lost = exc is not None
            if lost:
                result = _empty(f"{tbl.LOST}{type(exc).__name__}: {exc}", 0.0)
            row = {"key": run.key, "scenario": run.label, "seed": run.seed, **run.params,
                   **{k: v for k, v in result.items() if k != "key"}}
            rows[run.key] = row
            if journal is not None and not lost:
                journal.add(row)
            errors += row.get("error") is not None
            bar.update(1)
            if errors:
                bar.set_postfix(errors=errors, refresh=False)
    finally:
        bar.close()
    return rows


def run_sweep(spec: SweepSpec, runs: list[Run], out: Path, executor, logs_dir: Path | None = None,
              progress: bool = False, retry_errors: bool = False) -> SweepResult:
    """Run the sweep's runs not yet done, write the table (Parquet + CSV) in the runs' order.
    Ctrl-C writes the table of the rows done so far, then re-raises."""
    t0 = time.perf_counter()
    done = tbl.done_rows(out)
    if retry_errors:
        done = {k: r for k, r in done.items() if r.get("error") is None}
    todo = [r for r in runs if r.key not in done]
    journal = tbl.Journal(tbl.journal_path(out))
    new: dict[str, dict] = {}
    try:
        new = execute(todo, executor, logs_dir, journal, progress, spec.name,
                      initial=len(runs) - len(todo), total=len(runs))
    except KeyboardInterrupt:
        _write(spec, runs, {**done, **_journal_rows(out)}, out)
        raise
    finally:
        journal.close()
    rows = {**done, **new}
    table_path, csv = _write(spec, runs, rows, out)
    errors = sum(1 for r in runs if r.key in rows and rows[r.key].get("error") is not None)
    return SweepResult(table_path, csv, len(runs), len(runs) - len(todo), len(todo), errors,
                       time.perf_counter() - t0)


def _journal_rows(out: Path) -> dict[str, dict]:
    return tbl.read_journal(tbl.journal_path(out))


def _write(spec: SweepSpec, runs: list[Run], rows: dict[str, dict], out: Path):
    from cosim import __version__

    ordered = [rows[r.key] for r in runs if r.key in rows]
    meta = {"cosim.sweep.name": spec.name, "cosim.sweep.spec": spec.text, "cosim.version": __version__,
            "cosim.sweep.params": json.dumps(spec.param_names)}
    t = tbl.build(ordered, [(p.path, p.dtype) for p in spec.params], meta)
    return tbl.write(t, out)
