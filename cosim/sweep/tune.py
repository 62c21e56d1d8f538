"""`cosim tune SPEC.toml`: an Optuna study over named parameters, minimising a stated objective over
a set of scenarios and seeds, its trials' runs on the sweep executors.

    [tune]
    scenarios = ["wet-patch", "sprint"]      # as in a sweep spec
    seeds = 2                                # every trial runs every scenario on every seed
    duration = 3.0                           # optional; set = [...] optional
    trials = 40                              # finished trials wanted in the study (a re-run adds the rest)
    sampler_seed = 0                         # TPE sampler seed (offset by the trials already finished)

    [tune.objective]
    metric = "ratio_to_bound"                # mean over the trial's runs; or time_to_target_s, ...
    penalties = { overshoot_m = 10.0, locked = 1.0, not_reached = 1.0 }
    lock_slip = 0.95                         # a run "locks" when its peak wheel slip reaches this

    [params]
    "traction.eps_slip"  = { range = [0.05, 1.0], log = true }
    "traction.hold_ticks" = { range = [1, 50], integer = true }
    "traction.slip_source" = { list = ["report", "observer"] }

objective = mean(metric) + sum(weight * mean(penalty)), over the trial's runs. Penalties name a
metric column (weight times its mean) or one of: `not_reached` (fraction of runs that miss the
target), `locked` (fraction with peak wheel slip >= lock_slip), `error` (fraction of failed runs;
weight 100 unless given). For time_to_target_s and ratio_to_bound, a run that misses the target
counts as arriving at the end of the run (duration, or duration / bound). A trial none of whose runs
gives a value is a failed trial. The study lives in an Optuna journal file: a re-run of the same
spec resumes it: the trials that were running when it stopped (Ctrl-C, a killed process) are marked
failed, do not count, and run again first with the same parameters (run one `cosim tune` per study
at a time).
"""

from __future__ import annotations

import math
import shlex
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.errors import CosimError
from cosim.sweep import spec as sp
from cosim.sweep.worker import METRICS, bound_available

TUNE_KEYS = {"scenarios", "seeds", "duration", "set", "trials", "sampler_seed", "name", "objective"}
SPECIAL = {"not_reached", "locked", "error"}
OBJ_KEYS = {"metric", "penalties", "lock_slip"}
REACH_METRICS = ("time_to_target_s", "ratio_to_bound")
BOUND_METRICS = ("ratio_to_bound", "bound_s", "bound_prescient_s", "bound_overshoot_m")


@dataclass
class TuneSpec:
    name: str
    scenarios: list[str]
    seeds: list[int]
    overrides: list[str]
    params: list[sp.Param]
    trials: int
    sampler_seed: int
    metric: str
    penalties: dict[str, float]
    lock_slip: float
    base_dir: Path
    bases: dict = field(default_factory=dict)

    @property
    def runs_per_trial(self) -> int:
        return len(self.scenarios) * len(self.seeds)


def parse_tune(d: dict, base_dir: Path, name: str) -> TuneSpec:
    sec = sp.main_table(d, "tune", "scenarios, seeds, trials, objective")
    scen, seeds, overrides = sp.parse_common(sec, "tune", TUNE_KEYS)
    trials = sp._int("tune.trials", sec.get("trials", 20), 1)
    sampler_seed = sp._int("tune.sampler_seed", sec.get("sampler_seed", 0))
    obj = sec.get("objective")
    if obj is None:
        raise CosimError("tune.objective: missing (metric = \"...\", penalties = {...})")
    if not isinstance(obj, dict):
        raise CosimError(f"tune.objective: expected a table, got {obj!r}")
    bad = set(obj) - OBJ_KEYS
    if bad:
        raise CosimError(f"tune.objective: unknown field(s) {sorted(bad)}; allowed: {sorted(OBJ_KEYS)}")
    metric = obj.get("metric", "ratio_to_bound")
    if metric not in METRICS:
        raise CosimError(f"tune.objective.metric: unknown metric {metric!r}; one of {', '.join(METRICS)}")
    if metric in BOUND_METRICS and not bound_available():
        raise CosimError(f"tune.objective.metric: {metric} needs the physical bound (cosim.analysis.bound), which this "
                         f"installation lacks; use time_to_target_s")
    pen = obj.get("penalties", {})
    if not isinstance(pen, dict):
        raise CosimError(f"tune.objective.penalties: expected a table of weights, got {pen!r}")
    penalties = {}
    for k, w in pen.items():
        if k not in METRICS and k not in SPECIAL:
            raise CosimError(f"tune.objective.penalties.{k}: unknown; a metric ({', '.join(METRICS)}) or one of "
                             f"{', '.join(sorted(SPECIAL))}")
        if not sp._is_num(w) or w < 0:
            raise CosimError(f"tune.objective.penalties.{k}: expected a weight >= 0, got {w!r}")
        if k in BOUND_METRICS and not bound_available():
            raise CosimError(f"tune.objective.penalties.{k}: needs the physical bound (cosim.analysis.bound), not available")
        penalties[k] = float(w)
    penalties.setdefault("error", 100.0)
    lock = obj.get("lock_slip", 0.95)
    if not sp._is_num(lock) or lock <= 0:
        raise CosimError(f"tune.objective.lock_slip: expected a number > 0, got {lock!r}")
    raw = d.get("params")
    if not raw:
        raise CosimError("params: missing: at least one parameter to tune")
    params = [sp.parse_param(p, s, kinds=("range", "list")) for p, s in sp._param_tables(raw)]
    sp.check_paths(params, overrides, "params")
    for p in params:
        if p.kind == "range" and p.integer and p.log and p.lo < 1:
            raise CosimError(f"params.{p.path}.range: an integer log range needs lo >= 1, got {p.lo}")
    nm = sec.get("name", name)
    if not isinstance(nm, str) or not nm:
        raise CosimError(f"tune.name: expected a non-empty string, got {nm!r}")
    return TuneSpec(nm, scen, seeds, overrides, params, trials, sampler_seed, metric, penalties, float(lock),
                    base_dir)


def load_tune_spec(path: str | Path, validate: bool = True) -> TuneSpec:
    p = Path(path)
    spec = parse_tune(sp.load_toml(p, "tune"), p.resolve().parent, p.stem)
    spec.bases = sp.bases(spec.scenarios, spec.overrides, spec.base_dir, "tune")
    if validate:
        sp.dry_run(spec.bases, spec.overrides, spec.params, "params")
    return spec


# ----------------------------------------------------------------------------- objective
def objective(spec: TuneSpec, rows: list[dict]) -> tuple[float | None, dict[str, Any]]:
    """(value or None for a failed trial, attributes: metric means and counts) of a trial's rows."""
    n = len(rows)
    errors = [r for r in rows if r.get("error")]
    reached = [r for r in rows if not r.get("error") and _finite(r.get("time_to_target_s"))]
    locked = [r for r in rows if _finite(r.get("peak_wheel_slip")) and r["peak_wheel_slip"] >= spec.lock_slip]
    attrs: dict[str, Any] = {"runs": n, "errors": len(errors), "not_reached": n - len(reached),
                             "locked": len(locked), "first_error": errors[0]["error"] if errors else ""}
    for m in METRICS:
        vals = [r[m] for r in rows if _finite(r.get(m))]
        attrs[f"mean_{m}"] = sum(vals) / len(vals) if vals else math.nan

    def value_of(r: dict, m: str) -> float:
        v = r.get(m)
        if _finite(v) or r.get("error") or m not in REACH_METRICS:
            return v if _finite(v) else math.nan
        t = float(r.get("sim_time_s") or 0.0)   # missed the target: arrives at the end of the run
        return t if m == "time_to_target_s" else (t / r["bound_s"] if _finite(r.get("bound_s")) else math.nan)

    main = [value_of(r, spec.metric) for r in rows]
    main = [v for v in main if math.isfinite(v)]
    if not main:
        return None, attrs
    value = sum(main) / len(main)
    for k, w in spec.penalties.items():
        if not w:
            continue
        if k == "not_reached":
            value += w * attrs["not_reached"] / n
        elif k == "locked":
            value += w * len(locked) / n
        elif k == "error":
            value += w * len(errors) / n
        else:
            vals = [value_of(r, k) for r in rows]
            vals = [v for v in vals if math.isfinite(v)]
            value += w * (sum(vals) / len(vals) if vals else 0.0)
    return value, attrs


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


# ----------------------------------------------------------------------------- the study
@dataclass
class StudyResult:
    table: Path
    csv: Path
    complete: int
    ran: int
    best: Any            # optuna FrozenTrial or None
    set_line: str
    wall_s: float


def _suggest(trial, p: sp.Param):
    if p.kind == "list":
        return trial.suggest_categorical(p.path, list(p.values))
    if p.integer:
        return trial.suggest_int(p.path, int(math.ceil(p.lo)), int(math.floor(p.hi)), log=p.log)
    return trial.suggest_float(p.path, p.lo, p.hi, log=p.log)


def set_line(params: dict[str, Any]) -> str:
    return " ".join(f"--set {shlex.quote(f'{k}={sp.toml_literal(v)}')}" for k, v in params.items())


def _open_study(spec: TuneSpec, storage: Path):
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage.parent.mkdir(parents=True, exist_ok=True)
    store = JournalStorage(JournalFileBackend(str(storage)))
    probe = optuna.load_study(study_name=spec.name, storage=store) if spec.name in \
        optuna.get_all_study_names(store) else None
    finished = 0
    if probe is not None:
        for t in probe.get_trials(deepcopy=False):
            if t.state != optuna.trial.TrialState.RUNNING:
                continue
            if "objective" in t.user_attrs:   # evaluated, stopped before it was told: tell it now
                value = t.user_attrs["objective"]
                probe.tell(t.number, value) if value is not None else \
                    probe.tell(t.number, state=optuna.trial.TrialState.FAIL)
            else:                             # stopped while its runs ran: run it again
                _rerun_later(probe, t)
        finished = sum(map(_done, probe.get_trials(deepcopy=False)))
    # constant_liar: trials asked together (a batch that fills the workers) are told apart while
    # they run, instead of all landing on the same point.
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # ExperimentalWarning for constant_liar in some versions
        sampler = optuna.samplers.TPESampler(seed=spec.sampler_seed + finished, constant_liar=True)
    study = optuna.create_study(study_name=spec.name, storage=store, sampler=sampler, direction="minimize",
                                load_if_exists=True)
    return study


def _done(t) -> bool:
    """A trial that counts towards `trials`: complete, or failed by its own runs (its objective was
    evaluated: the "objective" attribute, None, is set before it is told). One stopped while its runs
    ran (Ctrl-C, a killed process) is marked FAIL and does not count: its point runs again."""
    from optuna.trial import TrialState

    return t.state == TrialState.COMPLETE or (t.state == TrialState.FAIL and "objective" in t.user_attrs)


def _rerun_later(study, trial) -> None:
    """Mark a trial stopped while running as failed and queue its parameters, so that the resumed
    study runs that point again, first."""
    from optuna.trial import TrialState

    study.tell(trial.number, state=TrialState.FAIL)
    study.enqueue_trial(dict(trial.params), skip_if_exists=False)


def run_study(spec: TuneSpec, executor, storage: Path, out: Path, progress: bool = False) -> StudyResult:
    import optuna
    from tqdm import tqdm

    from cosim.sweep.runner import execute

    t0 = time.perf_counter()
    study = _open_study(spec, storage)
    state = optuna.trial.TrialState

    def finished() -> int:
        return sum(map(_done, study.get_trials(deepcopy=False)))

    done0 = finished()
    batch = max(1, -(-max(1, executor.workers) // spec.runs_per_trial))   # enough runs to fill the workers
    bar = tqdm(total=spec.trials, initial=min(done0, spec.trials), unit="trial", desc=spec.name, disable=not progress)
    ran = 0
    try:
        while finished() < spec.trials:
            k = min(batch, spec.trials - finished())
            trials = [study.ask() for _ in range(k)]
            runs_of: dict[int, list[sp.Run]] = {}
            for tr in trials:
                point = {p.path: _suggest(tr, p) for p in spec.params}
                runs = []
                for label, base in spec.bases.items():
                    for seed in spec.seeds:
                        sc = sp.apply_point(base, spec.overrides, point, seed)
                        d = sc.to_dict()
                        runs.append(sp.Run(f"{sp.run_key(label, d)}-t{tr.number}", label, seed, point, d,
                                           str(sc.source)))
                runs_of[tr.number] = runs
            try:
                rows = execute([r for rs in runs_of.values() for r in rs], executor)
            except KeyboardInterrupt:   # stopped: these points run again when the study resumes
                for tr in trials:
                    _rerun_later(study, tr)
                raise
            for tr in trials:
                value, attrs = objective(spec, [rows[r.key] for r in runs_of[tr.number]])
                for a, v in attrs.items():
                    tr.set_user_attr(a, v if not (isinstance(v, float) and math.isnan(v)) else None)
                tr.set_user_attr("objective", value)   # last: a stop before the tell is told on resume
                if value is None:
                    study.tell(tr, state=state.FAIL)
                else:
                    study.tell(tr, value)
                ran += 1
                bar.update(1)
    finally:
        bar.close()
        table, csv = write_study_table(spec, study, out)
    complete = [t for t in study.get_trials(deepcopy=False) if t.state == state.COMPLETE]
    best = study.best_trial if complete else None
    return StudyResult(table, csv, len(complete), ran, best, set_line(best.params) if best else "",
                       time.perf_counter() - t0)


def write_study_table(spec: TuneSpec, study, out: Path):
    """One row per trial: number, state, objective, the parameters, the metric means and counts."""
    import json

    import pyarrow as pa

    from cosim import __version__
    from cosim.sweep import table as tbl

    trials = study.get_trials(deepcopy=False)
    cols: dict[str, Any] = {
        "trial": pa.array([t.number for t in trials], pa.int64()),
        "state": pa.array([t.state.name for t in trials], pa.string()),
        "objective": pa.array([t.value if t.value is not None else math.nan for t in trials], pa.float64()),
    }
    for p in spec.params:
        typ = {"float": pa.float64(), "int": pa.int64(), "bool": pa.bool_(), "str": pa.string()}[p.dtype]
        cols[p.path] = pa.array([t.params.get(p.path) for t in trials], typ)
    for m in METRICS:
        cols[f"mean_{m}"] = pa.array([_nan(t.user_attrs.get(f"mean_{m}")) for t in trials], pa.float64())
    for c in ("runs", "errors", "not_reached", "locked"):
        cols[c] = pa.array([t.user_attrs.get(c) for t in trials], pa.int64())
    cols["first_error"] = pa.array([t.user_attrs.get("first_error") or None for t in trials], pa.string())
    meta = {"cosim.tune.name": spec.name, "cosim.version": __version__,
            "cosim.sweep.params": json.dumps([p.path for p in spec.params]),
            "cosim.tune.objective": json.dumps({"metric": spec.metric, "penalties": spec.penalties,
                                                "lock_slip": spec.lock_slip})}
    table = pa.table(cols).replace_schema_metadata(meta)
    return tbl.write(table, out)


def _nan(v):
    return math.nan if v is None else float(v)
