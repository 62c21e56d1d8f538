"""The sweep table: one row per run, the parameters as columns, written as Parquet and CSV.

Columns, in order: key, scenario, seed, the parameters (named by their dotted path), then
time_to_target_s (nan: not reached), bound_s and ratio_to_bound (the causal physical bound of
cosim.analysis.bound; nan where it is unknown), bound_prescient_s and bound_overshoot_m (the prescient bound,
the causal bound's unavoidable overshoot), final_error_m, peak_wheel_slip, peak_slip_after_50ms,
overshoot_m, max_lateral_m ("max |y|": distance from the start->target line), heading_excursion_rad
(from the reference heading), given_back_m, lowest_safety_factor, longest_spin_s (the Summary's
fields, cosim/analysis/quality.py), completed, sim_time_s, wall_time_s, rtf, error (null: none), log_path.

While a sweep runs, every finished row is appended (and flushed) to a journal beside the table,
TABLE.rows.jsonl; a re-run reads it (and the table) and skips the keys already there, so an
interrupted sweep resumes where it stopped.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from cosim.errors import CosimError
from cosim.sweep.worker import METRICS

HEAD = ("key", "scenario", "seed")
TAIL = METRICS + ("completed", "sim_time_s", "wall_time_s", "rtf", "error", "log_path")
LOST = "executor: "   # error prefix of a run the executor lost (not journaled, run again)
_TYPES = {"float": "float64", "int": "int64", "bool": "bool_", "str": "string"}


def journal_path(table: Path) -> Path:
    return table.with_name(table.name.removesuffix(".parquet") + ".rows.jsonl")


def csv_path(table: Path) -> Path:
    return table.with_suffix(".csv")


def read_journal(path: Path) -> dict[str, dict]:
    """Rows by key; a truncated last line (the process was killed mid-write) is ignored."""
    rows: dict[str, dict] = {}
    if not path.exists():
        return rows
    with open(path, encoding="utf-8") as f:
        for line in f:
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(row, dict) and "key" in row:
                rows[row["key"]] = row
    return rows


def done_rows(table: Path) -> dict[str, dict]:
    """Rows already computed for this table: from its journal, else (journal deleted) from the
    table itself. Runs the executor lost (error "executor: ...") do not count as done."""
    j = journal_path(table)
    if j.exists():
        return read_journal(j)
    rows = {}
    if table.exists():
        try:
            for r in read(table).to_pylist():
                if not str(r.get("error") or "").startswith(LOST):
                    rows[r["key"]] = r
        except Exception:  # noqa: BLE001 - an unreadable old table is recomputed
            return {}
    return rows


class Journal:
    def __init__(self, path: Path):
        path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(path, "a", encoding="utf-8")

    def add(self, row: dict) -> None:
        self._f.write(json.dumps(row, allow_nan=True) + "\n")
        self._f.flush()

    def close(self) -> None:
        self._f.close()


def build(rows: list[dict[str, Any]], params: list[tuple[str, str]], metadata: dict[str, str] | None = None):
    """A pyarrow Table from rows; params = [(path, dtype)] (dtype: float, int, bool, str)."""
    import pyarrow as pa

    cols = {}
    types = {"key": pa.string(), "scenario": pa.string(), "seed": pa.int64()}
    types.update({p: getattr(pa, _TYPES[t])() for p, t in params})
    types.update({m: pa.float64() for m in METRICS})
    types.update(completed=pa.bool_(), sim_time_s=pa.float64(), wall_time_s=pa.float64(), rtf=pa.float64(),
                 error=pa.string(), log_path=pa.string())
    names = list(HEAD) + [p for p, _ in params] + list(TAIL)
    for n in names:
        vals = [r.get(n) for r in rows]
        if types[n] == pa.float64():
            vals = [math.nan if v is None else float(v) for v in vals]
        cols[n] = pa.array(vals, type=types[n])
    schema = pa.schema([pa.field(n, types[n]) for n in names], metadata=metadata or {})
    return pa.Table.from_pydict(cols, schema=schema)


def write(table, path: Path) -> tuple[Path, Path]:
    """Parquet at `path` and CSV beside it; each written to a temporary file and renamed."""
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    pq.write_table(table, tmp)
    tmp.replace(path)
    c = csv_path(path)
    tmp = c.with_name(f".{c.name}.tmp")
    pacsv.write_csv(table, tmp)
    tmp.replace(c)
    return path, c


def read(path: str | Path):
    """A sweep or study table (Parquet, or CSV) as a pyarrow Table."""
    p = Path(path)
    if not p.is_file():
        raise CosimError(f"table {str(p)!r}: file not found")
    try:
        if p.suffix == ".csv":
            import pyarrow.csv as pacsv

            return pacsv.read_csv(p)
        import pyarrow.parquet as pq

        return pq.read_table(p)
    except CosimError:
        raise
    except Exception as exc:  # noqa: BLE001 - pyarrow's errors are many; one line names the file
        raise CosimError(f"table {p.name}: not a readable Parquet/CSV table: {str(exc).splitlines()[0]}") from None
