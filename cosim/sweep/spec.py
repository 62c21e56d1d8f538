"""Sweep specs: which runs a sweep makes, validated before any of them runs.

    [sweep]
    scenarios = ["wet-patch", "my.toml"]   # built-in names or TOML files (relative to this spec)
    seeds = 3                               # a count (seeds 1, 2, 3) or a list, e.g. [1, 7]
    duration = 1.0                          # optional, s (same as set = ["duration=1.0"])
    set = ["traction.enabled=true"]         # optional: fixed --set overrides on every run
    samples = 16                            # points drawn for the random / lhs parameters
    sample_seed = 0                         # the draw is reproducible (default 0)

    [params]                                # dotted paths, as `cosim run --set` spells them
    "planner.a_max"    = { grid = [2.0, 4.0, 5] }     # lo, hi, n: n points from lo to hi
    "traction.enabled" = { list = [true, false] }     # these values
    "plant.mu.c1"      = { random = [0.4, 0.9] }      # uniform in [lo, hi], `samples` draws
    "control.zeta"     = { lhs = [0.3, 1.0] }         # Latin hypercube over all lhs params jointly

    Options on grid/random/lhs: `log = true` (spaced or drawn in log space, lo > 0),
    `integer = true` (rounded to integers, e.g. traction.hold_ticks).

Grid and list parameters form a Cartesian product; the random and lhs parameters give `samples`
points, combined with every grid point; every point runs on every scenario and every seed. The
dotted keys may be quoted (`"plant.mu.c1"`) or nested tables (`[params.plant.mu]` `c1 = {...}`).

Validation (one CosimError naming the field): unknown top-level or [sweep] keys, an unknown or
duplicated path, an empty range or list, wrong types, zero seeds; then every parameter's extreme
values are applied to every scenario and a Simulation is built (not run) from each, so that an
unknown option, a value of the wrong type or out of range is reported before anything runs.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.errors import CosimError

KINDS = ("grid", "list", "random", "lhs")
OPTIONS = {"log", "integer"}
SWEEP_KEYS = {"scenarios", "seeds", "duration", "set", "samples", "sample_seed", "name"}
MAX_RUNS = 1_000_000


@dataclass(frozen=True)
class Param:
    path: str
    kind: str                 # grid | list | random | lhs (sweeps); range | list (tune)
    values: tuple = ()        # grid and list: the values
    lo: float = 0.0           # random and lhs: the range
    hi: float = 0.0
    log: bool = False
    integer: bool = False

    @property
    def dtype(self) -> str:
        """Column type: "float", "int", "bool" or "str"."""
        if self.kind != "list":
            return "int" if self.integer else "float"
        v = self.values
        if all(isinstance(x, bool) for x in v):
            return "bool"
        if all(isinstance(x, str) for x in v):
            return "str"
        return "int" if all(isinstance(x, int) for x in v) else "float"

    def extremes(self) -> list:
        """The values the dry run tries: a list's every value, a range's two ends."""
        if self.kind == "list":
            return list(self.values)
        if self.kind == "grid":
            return [self.values[0], self.values[-1]]
        return [self._cast(self.lo), self._cast(self.hi)]

    def _cast(self, v: float):
        return int(round(v)) if self.integer else float(v)


@dataclass
class Run:
    """One run of a sweep: `key` is a stable hash of the base scenario's label and the resolved
    scenario (parameters and seed applied), so a re-run finds it again."""
    key: str
    label: str                # the base scenario as the spec names it
    seed: int
    params: dict[str, Any]
    scenario: dict[str, Any]  # the resolved scenario as plain data (Scenario.to_dict)
    source: str


@dataclass
class SweepSpec:
    name: str
    scenarios: list[str]
    seeds: list[int]
    overrides: list[str]
    params: list[Param]
    samples: int
    sample_seed: int
    base_dir: Path = field(default_factory=Path.cwd)
    text: str = ""

    @property
    def param_names(self) -> list[str]:
        return [p.path for p in self.params]


# ----------------------------------------------------------------------------- small checks
def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _int(where: str, v: Any, lo: int = 0) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise CosimError(f"{where}: expected an integer >= {lo}, got {v!r}")
    return v


def toml_literal(v: Any) -> str:
    """A value as `--set` text (TOML scalar syntax)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, float):
        return repr(v)
    return str(v)


def load_toml(path: str | Path, kind: str) -> dict:
    import tomllib

    p = Path(path)
    if not p.is_file():
        raise CosimError(f"{kind} spec {str(p)!r}: file not found")
    try:
        return tomllib.loads(p.read_text(encoding="utf-8-sig"))   # a byte-order mark is fine
    except tomllib.TOMLDecodeError as exc:
        raise CosimError(f"{kind} spec {p.name}: invalid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise CosimError(f"{kind} spec {p.name}: not a UTF-8 text file") from None
    except ValueError as exc:   # an integer of more than 4300 digits
        raise CosimError(f"{kind} spec {p.name}: a number too long to read: {str(exc).split(';')[0]}") from None
    except OSError as exc:
        raise CosimError(f"{kind} spec {p.name}: cannot read: {exc.strerror or exc}") from None


def parse_common(sec: dict, where: str, allowed: set[str]) -> tuple[list[str], list[int], list[str]]:
    """scenarios, seeds, overrides (set + duration) of a [sweep] or [tune] table."""
    if not isinstance(sec, dict):
        raise CosimError(f"{where}: expected a table, got {sec!r}")
    unknown = set(sec) - allowed
    if unknown:
        raise CosimError(f"{where}: unknown field(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
    scen = sec.get("scenarios")
    if isinstance(scen, str):
        scen = [scen]
    if scen is None:
        raise CosimError(f"{where}.scenarios: missing (built-in names or TOML files)")
    if not isinstance(scen, list) or not scen or not all(isinstance(s, str) and s for s in scen):
        raise CosimError(f"{where}.scenarios: expected a non-empty list of scenario names or files, got {scen!r}")
    if len(set(scen)) != len(scen):
        raise CosimError(f"{where}.scenarios: listed twice: {sorted({s for s in scen if scen.count(s) > 1})}")
    seeds = sec.get("seeds", 1)
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        if seeds < 1:
            raise CosimError(f"{where}.seeds: zero seeds (a count >= 1 or a non-empty list), got {seeds!r}")
        seeds = list(range(1, seeds + 1))
    elif isinstance(seeds, list):
        if not seeds:
            raise CosimError(f"{where}.seeds: zero seeds (a count >= 1 or a non-empty list), got []")
        for i, s in enumerate(seeds):
            _int(f"{where}.seeds[{i}]", s)
        if len(set(seeds)) != len(seeds):
            raise CosimError(f"{where}.seeds: duplicate seeds in {seeds}")
    else:
        raise CosimError(f"{where}.seeds: expected a count or a list of integers, got {seeds!r}")
    overrides = sec.get("set", [])
    if isinstance(overrides, str):
        overrides = [overrides]
    if not isinstance(overrides, list) or not all(isinstance(o, str) for o in overrides):
        raise CosimError(f"{where}.set: expected a list of \"key=value\" strings, got {overrides!r}")
    for i, o in enumerate(overrides):
        if "=" not in o:
            raise CosimError(f"{where}.set[{i}]: expected key=value, got {o!r}")
        if o.split("=", 1)[0].strip() == "seed":
            raise CosimError(f"{where}.set[{i}]: the seed is set by {where}.seeds, not by set")
    overrides = list(overrides)
    if "duration" in sec:
        d = sec["duration"]
        if not _is_num(d) or d <= 0:
            raise CosimError(f"{where}.duration: expected a number of seconds > 0, got {d!r}")
        overrides.append(f"duration={toml_literal(d)}")
    return scen, seeds, overrides


def _param_tables(d: Any, prefix: str = "") -> list[tuple[str, Any]]:
    """Leaves of [params]: a table with one of KINDS is a parameter, other tables nest paths."""
    out = []
    if not isinstance(d, dict):
        raise CosimError(f"params: expected a table, got {d!r}")
    for k, v in d.items():
        path = f"{prefix}{k}"
        # A table of tables nests the path ([params.plant.mu] c1 = {...}); a table with values
        # is one parameter (and parse_param names what is wrong with it).
        if isinstance(v, dict) and v and all(isinstance(x, dict) for x in v.values()):
            out.extend(_param_tables(v, f"{path}."))
        else:
            out.append((path, v))
    return out


def _range(where: str, v: Any, n_items: int) -> list:
    if not isinstance(v, list) or len(v) != n_items:
        shape = "[lo, hi, n]" if n_items == 3 else "[lo, hi]"
        raise CosimError(f"{where}: expected {shape}, got {v!r}")
    if not all(_is_num(x) for x in v[:2]):
        raise CosimError(f"{where}: lo and hi must be finite numbers, got {v[:2]!r}")
    return v


def parse_param(path: str, spec: Any, kinds=KINDS, where_prefix: str = "params") -> Param:
    where = f"{where_prefix}.{path}"
    if not isinstance(spec, dict):
        raise CosimError(f"{where}: expected a table such as {{ list = [...] }}; kinds: {', '.join(kinds)}")
    given = [k for k in spec if k in kinds]
    if len(given) != 1:
        raise CosimError(f"{where}: expected exactly one of {', '.join(kinds)}, got {sorted(spec)}")
    kind = given[0]
    unknown = set(spec) - {kind} - OPTIONS
    if unknown:
        raise CosimError(f"{where}: unknown field(s) {sorted(unknown)}; options: {sorted(OPTIONS)}")
    opts = {}
    for o in OPTIONS & set(spec):
        if not isinstance(spec[o], bool):
            raise CosimError(f"{where}.{o}: expected true or false, got {spec[o]!r}")
        if kind == "list":
            raise CosimError(f"{where}.{o}: only for ranges, not for a list")
        opts[o] = spec[o]
    log, integer = opts.get("log", False), opts.get("integer", False)
    v = spec[kind]
    w = f"{where}.{kind}"
    if kind == "list":
        if not isinstance(v, list):
            raise CosimError(f"{w}: expected a list of values, got {v!r}")
        if not v:
            raise CosimError(f"{w}: empty list")
        kinds_of = {bool if isinstance(x, bool) else (float if isinstance(x, (int, float)) else type(x)) for x in v}
        if len(kinds_of) > 1 or not kinds_of <= {bool, float, str}:
            raise CosimError(f"{w}: expected numbers, booleans or strings of one type, got {v!r}")
        if any(isinstance(x, float) and not math.isfinite(x) for x in v):
            raise CosimError(f"{w}: non-finite number in {v!r}")
        if len({json.dumps(x) for x in v}) != len(v):
            raise CosimError(f"{w}: duplicate values in {v!r}")
        return Param(path, kind, tuple(v))
    if kind == "grid":
        lo, hi, n = _range(w, v, 3)
        n = _int(f"{w}[2] (n)", n, 1)
        if n > 1 and not lo < hi:
            raise CosimError(f"{w}: empty range: lo < hi needed for n > 1, got [{lo}, {hi}]")
        if n == 1 and lo != hi:
            raise CosimError(f"{w}: n = 1 needs lo == hi (or use list), got [{lo}, {hi}]")
        if log and lo <= 0:
            raise CosimError(f"{w}: log spacing needs lo > 0, got {lo}")
        if n == 1:
            vals = [lo]
        elif log:
            vals = [math.exp(math.log(lo) + i * (math.log(hi) - math.log(lo)) / (n - 1)) for i in range(n)]
        else:
            vals = [lo + i * (hi - lo) / (n - 1) for i in range(n)]
        vals[-1] = hi
        vals = [int(round(x)) for x in vals] if integer else [float(x) for x in vals]
        if len(set(vals)) != len(vals):
            raise CosimError(f"{w}: {n} integer points between {lo} and {hi} repeat values")
        return Param(path, kind, tuple(vals), log=log, integer=integer)
    lo, hi = _range(w, v, 2)
    if not lo < hi:
        raise CosimError(f"{w}: empty range: lo < hi needed, got [{lo}, {hi}]")
    if log and lo <= 0:
        raise CosimError(f"{w}: log range needs lo > 0, got {lo}")
    return Param(path, kind, lo=float(lo), hi=float(hi), log=log, integer=integer)


def main_table(d: dict, table: str, contents: str) -> dict:
    """The spec's [table] (sweep or tune), with [params] the only other top-level table allowed."""
    unknown = set(d) - {table, "params"}
    if unknown:
        raise CosimError(f"{table} spec: unknown top-level table(s) {sorted(unknown)}; allowed: {table}, params")
    if table not in d:
        raise CosimError(f"{table}: missing table [{table}] ({contents})")
    return d[table]


def parse(d: dict, base_dir: Path, name: str, text: str = "") -> SweepSpec:
    sec = main_table(d, "sweep", "scenarios, seeds, ...")
    scen, seeds, overrides = parse_common(sec, "sweep", SWEEP_KEYS)
    params = [parse_param(p, s) for p, s in _param_tables(d.get("params", {}))]
    check_paths(params, overrides, "params")
    sampled = [p for p in params if p.kind in ("random", "lhs")]
    samples = sec.get("samples")
    if sampled and samples is None:
        raise CosimError(f"sweep.samples: missing: how many points to draw for {sampled[0].path} "
                         f"({sampled[0].kind})")
    if samples is not None:
        samples = _int("sweep.samples", samples, 1)
        if not sampled:
            raise CosimError("sweep.samples: no random or lhs parameter to draw")
    sample_seed = _int("sweep.sample_seed", sec.get("sample_seed", 0))
    nm = sec.get("name", name)
    if not isinstance(nm, str) or not nm:
        raise CosimError(f"sweep.name: expected a non-empty string, got {nm!r}")
    return SweepSpec(nm, scen, seeds, overrides, params, samples or 1, sample_seed, base_dir, text)


def check_paths(params: list[Param], overrides: list[str], where: str) -> None:
    """Paths: the `--set` grammar (cosim.config.scenario.apply_overrides), each once, not also fixed in set."""
    from cosim.config.scenario import SECTIONS

    fixed = {o.split("=", 1)[0].strip() for o in overrides}
    seen = set()
    for p in params:
        top, _, rest = p.path.partition(".")
        if not ((top in ("duration",) and not rest) or (top in SECTIONS and rest)):
            hint = " (seeds are swept with seeds)" if p.path == "seed" else ""
            raise CosimError(f"{where}.{p.path}: unknown path{hint}; use duration or SECTION.NAME with "
                             f"SECTION one of {', '.join(SECTIONS)}")
        if p.path in seen:
            raise CosimError(f"{where}.{p.path}: given twice")
        if p.path in fixed:
            raise CosimError(f"{where}.{p.path}: also fixed by set; give it one or the other")
        seen.add(p.path)


def load(path: str | Path) -> SweepSpec:
    p = Path(path)
    d = load_toml(p, "sweep")
    return parse(d, p.resolve().parent, p.stem, p.read_text(encoding="utf-8"))


# ----------------------------------------------------------------------------- expansion
def _points(spec: SweepSpec) -> list[dict[str, Any]]:
    """Parameter points: the grid/list product times the random/lhs draws."""
    import numpy as np

    fixed = [p for p in spec.params if p.kind in ("grid", "list")]
    rand = [p for p in spec.params if p.kind == "random"]
    lhs = [p for p in spec.params if p.kind == "lhs"]
    n = spec.samples if (rand or lhs) else 1
    draws: list[dict[str, Any]] = [{} for _ in range(n)]

    def scale(p: Param, u: float):
        if p.log:
            v = math.exp(math.log(p.lo) + u * (math.log(p.hi) - math.log(p.lo)))
        else:
            v = p.lo + u * (p.hi - p.lo)
        return int(round(v)) if p.integer else float(v)

    if rand:
        rng = np.random.default_rng(spec.sample_seed)
        u = rng.random((n, len(rand)))
        for i in range(n):
            for j, p in enumerate(rand):
                draws[i][p.path] = scale(p, float(u[i, j]))
    if lhs:
        from scipy.stats import qmc

        u = qmc.LatinHypercube(d=len(lhs), seed=spec.sample_seed + 1).random(n)
        for i in range(n):
            for j, p in enumerate(lhs):
                draws[i][p.path] = scale(p, float(u[i, j]))
    points = []
    for combo in itertools.product(*(p.values for p in fixed)):
        base = dict(zip((p.path for p in fixed), combo))
        for dr in draws:
            pt = {**base, **dr}
            points.append({p.path: pt[p.path] for p in spec.params})
    return points


def _resolve_base(label: str, base_dir: Path):
    """A scenario named in a spec: a built-in name, or a file relative to the spec's folder."""
    from cosim.config import scenario as scn

    p = Path(label)
    if p.suffix or p.exists() or (base_dir / p).exists():
        p = p if p.is_absolute() else base_dir / p
        return scn.load(p)
    return scn.load(label)


def run_key(label: str, scenario: dict) -> str:
    text = json.dumps({"scenario": label, "run": scenario}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def apply_point(base, overrides: list[str], point: dict[str, Any], seed: int | None):
    """The base scenario with the fixed overrides, a parameter point and a seed applied."""
    from cosim.config.scenario import apply_overrides

    items = list(overrides) + [f"{k}={toml_literal(v)}" for k, v in point.items()]
    if seed is not None:
        items.append(f"seed={seed}")
    return apply_overrides(base, items)


def bases(scenarios: list[str], overrides: list[str], base_dir: Path, where: str, fmus=None) -> dict:
    """Each named scenario loaded (with the `--fmu` choices `fmus` in its [fmus] table), with the
    fixed overrides checked on it."""
    from cosim.config.scenario import apply_overrides, with_fmus

    out = {}
    for i, label in enumerate(scenarios):
        try:
            sc = with_fmus(_resolve_base(label, base_dir), fmus or {})
        except CosimError as exc:
            raise CosimError(f"{where}.scenarios[{i}]: {exc}") from None
        for j, o in enumerate(overrides):
            try:
                apply_overrides(sc, [o])
            except CosimError as exc:
                raise CosimError(f"{where}.set[{j}] on {label}: {exc}") from None
        out[label] = sc
    return out


def dry_run(base_scenarios: dict, overrides: list[str], params: list[Param], where: str,
            fmu_paths=None) -> None:
    """Build (not run) Simulations on every scenario: with the fixed overrides alone, then with
    each parameter alone at each of its extreme values, then with every parameter at its first
    value. The master's own checks name a bad path or value; the message says which entry."""
    from cosim.fmu.build import ensure_fmus
    from cosim.master import Simulation

    fmu_paths = fmu_paths or ensure_fmus()
    trials: list[tuple[str, dict]] = [("sweep.set", {})]
    for p in params:
        trials += [(f"{where}.{p.path} = {toml_literal(v)}", {p.path: v}) for v in p.extremes()]
    if len(params) > 1:
        trials.append((f"{where} (every parameter at its first value)",
                       {p.path: p.extremes()[0] for p in params}))
    try:   # one BLAS thread while building them (as the workers do): 4x quicker set-up
        from threadpoolctl import threadpool_limits

        limits = threadpool_limits(1)
    except Exception:  # noqa: BLE001
        limits = None
    try:
        _dry_run(base_scenarios, overrides, trials, Simulation, fmu_paths)
    finally:
        if limits is not None:
            limits.restore_original_limits()


def _dry_run(base_scenarios, overrides, trials, Simulation, fmu_paths) -> None:
    for label, base in base_scenarios.items():
        for head, point in trials:
            try:
                Simulation(apply_point(base, overrides, point, None), None, fmu_paths=fmu_paths)
            except CosimError as exc:
                raise CosimError(f"{head} on {label}: {exc}") from None
            except (ValueError, TypeError, ArithmeticError) as exc:
                raise CosimError(f"{head} on {label}: invalid value: {exc}") from None


def expand(spec: SweepSpec, validate: bool = True, fmu_paths=None, fmus=None) -> list[Run]:
    """Every run of the sweep, in order (scenario, parameter point, seed), duplicates dropped.
    With validate, the dry run comes first (see dry_run). fmus: {kind: path}, as `--fmu`."""
    base_scenarios = bases(spec.scenarios, spec.overrides, spec.base_dir, "sweep", fmus)
    if validate:
        dry_run(base_scenarios, spec.overrides, spec.params, "params", fmu_paths)
    n = math.prod(len(p.values) for p in spec.params if p.kind in ("grid", "list"))
    n *= (spec.samples if any(p.kind in ("random", "lhs") for p in spec.params) else 1)
    n *= len(spec.seeds) * len(spec.scenarios)
    if n > MAX_RUNS:
        raise CosimError(f"sweep: {n} runs is more than {MAX_RUNS}; reduce the grid, samples or seeds")
    points = _points(spec)
    runs, seen = [], set()
    for label, base in base_scenarios.items():
        for point in points:
            for seed in spec.seeds:
                try:
                    sc = apply_point(base, spec.overrides, point, seed)
                except CosimError as exc:
                    raise CosimError(f"params {point} on {label}: {exc}") from None
                d = sc.to_dict()
                key = run_key(label, d)
                if key in seen:
                    continue
                seen.add(key)
                runs.append(Run(key, label, seed, dict(point), d, str(sc.source)))
    return runs
