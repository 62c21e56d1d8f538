"""Scenarios: what a run does, as a validated, plain-data description (design.md 3; issue 4).

A scenario is a TOML file (built-in ones in scenarios/) or a dict built in code. Layout:

    name = "wet-patch"
    description = "one line"
    duration = 4.0            # s
    seed = 1
    [robot]     robot_id = 2, x0, y0, phi0
    [planner]   mode = "report" | "fixed", a_max, v_max, plus option names of cosim.motion options
    [traction]  enabled = true, slip_source = "report" | "observer", plus traction options
    [estimator] kind = "observer" | "odometry"
    [control]   bandwidth_hz, ...
    [plant]     FMU parameter overrides by variable name ("m", "mu.c1", "R[1]", ...)
    [motor]     DCMotor parameter overrides for all three motors
    [sensors]   vision.latency_s, accelerometer.noise_std, ...
    [fmus]      plant = "my/Plant.fmu", motor = "..."   another FMU for that block (relative to the
                scenario file; checked to have the variables the block uses)
    [[events]]  t = 1.0, then one of:
                target = {x, y, phi, vx, vy}        new goal for the planner (global frame)
                surface = {wheels = [1, 2], mu_scale = 0.3}
                force = {Fx, Fy, M}                 external force (global frame) and moment
                accel_error = {x = 1.5, y = 1.0}    the report's "error + 1": multiplies the measured
                                                    acceleration the traction controller sees

`--set key=value` overrides any scalar by its dotted path (`planner.a_max=6`, `plant.mu.c1=0.5`,
`traction.enabled=false`). Every error names the field and the value.
"""

from __future__ import annotations

import copy
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosim.code_version import ROOT
from cosim.config.dotted import flatten as _flatten
from cosim.errors import CosimError, require_finite

BUILTIN_DIR = ROOT / "scenarios"

SECTIONS = ("robot", "planner", "traction", "estimator", "control", "plant", "motor", "sensors")
EVENT_KINDS = {
    "target": {"x", "y", "phi", "vx", "vy"},
    "surface": {"wheels", "mu_scale"},
    "force": {"Fx", "Fy", "M"},
    "accel_error": {"x", "y"},
}
# Sections keyed by FMU/sensor variable names, which contain dots: `mu.c1 = 0.5` in TOML is a nested
# table, flattened here back to the name "mu.c1".
FLAT_SECTIONS = ("plant", "motor", "sensors")
TOP_KEYS = {"name", "description", "duration", "seed", "events", "fmus", *SECTIONS}
#: [fmus] plant = "PATH", motor = "PATH": a variant of the plant or motor FMU (cosim/system/fmu_blocks.py)
FMU_KINDS = ("plant", "motor")
MAX_DURATION_S = 24 * 3600
#: Tables nested deeper than this are refused (the deepest real name, "acc.rpy[1]" in [plant], is 3).
MAX_DEPTH = 16


def _check_depth(d: Any, source: str) -> None:
    """Refuse absurdly nested tables and arrays up front, without recursion (RecursionError)."""
    stack = [(d, 0)]
    while stack:
        obj, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise CosimError(f"{source}: tables or arrays nested more than {MAX_DEPTH} deep")
        if isinstance(obj, dict):
            stack.extend((v, depth + 1) for v in obj.values())
        elif isinstance(obj, list):
            stack.extend((v, depth + 1) for v in obj)


@dataclass(frozen=True)
class Event:
    t_ns: int
    kind: str
    data: dict[str, Any]


@dataclass
class Scenario:
    name: str
    description: str
    duration_s: float
    seed: int
    sections: dict[str, dict[str, Any]] = field(default_factory=dict)
    events: list[Event] = field(default_factory=list)
    source: str = "<code>"

    def section(self, name: str) -> dict[str, Any]:
        return self.sections.get(name, {})

    def to_dict(self) -> dict[str, Any]:
        """Plain data (for the log's metadata and for reproducing the run)."""
        d: dict[str, Any] = {"name": self.name, "description": self.description,
                             "duration": self.duration_s, "seed": self.seed}
        d.update(copy.deepcopy(self.sections))
        d["events"] = [{"t": e.t_ns / 1e9, e.kind: dict(e.data)} for e in self.events]
        return d


def _number(path: str, v: Any) -> float:
    return require_finite(path, v)   # the one number check: a string, a bool, nan or inf is refused


def _flatten_once(section: str, sec: dict[str, Any]) -> dict[str, Any]:
    """A section keyed by dotted variable names, flattened; a name given twice (`"mu.c1" = 0.5`
    beside `[plant.mu] c1 = 0.6`) is an error, not a silent choice of one."""
    flat = _flatten(sec)
    leaves = _count_leaves(sec)
    if leaves != len(flat):
        seen: dict[str, int] = {}
        for key in _leaf_names(sec):
            seen[key] = seen.get(key, 0) + 1
        twice = sorted(k for k, n in seen.items() if n > 1)
        raise CosimError(f"{section}.{twice[0]}: given twice (as a dotted name and as a nested table); "
                         f"give it once")
    return flat


def _count_leaves(d: dict) -> int:
    return sum(_count_leaves(v) if isinstance(v, dict) else 1 for v in d.values())


def _leaf_names(d: dict, prefix: str = ""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _leaf_names(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}"


def _parse_event(i: int, ev: Any) -> Event:
    where = f"events[{i}]"
    if not isinstance(ev, dict):
        raise CosimError(f"{where}: expected a table, got {ev!r}")
    if "t" not in ev:
        raise CosimError(f"{where}.t: missing (time of the event in s)")
    t = _number(f"{where}.t", ev["t"])
    if not 0 <= t <= MAX_DURATION_S:
        raise CosimError(f"{where}.t: must be in [0, {MAX_DURATION_S}] s, got {t}")
    kinds = [k for k in ev if k != "t"]
    if len(kinds) != 1 or kinds[0] not in EVENT_KINDS:
        raise CosimError(f"{where}: expected exactly one of {sorted(EVENT_KINDS)}, got {kinds}")
    kind = kinds[0]
    data = ev[kind]
    if not isinstance(data, dict):
        raise CosimError(f"{where}.{kind}: expected a table, got {data!r}")
    unknown = set(data) - EVENT_KINDS[kind]
    if unknown:
        raise CosimError(f"{where}.{kind}: unknown field(s) {sorted(unknown)}; "
                         f"allowed: {sorted(EVENT_KINDS[kind])}")
    out: dict[str, Any] = {}
    for k, v in data.items():
        if kind == "surface" and k == "wheels":
            if (not isinstance(v, list) or not v
                    or any(type(w) is not int or w not in (1, 2, 3) for w in v)):
                raise CosimError(f"{where}.surface.wheels: expected a list of wheel numbers 1..3, got {v!r}")
            out[k] = [int(w) for w in v]
        else:
            out[k] = _number(f"{where}.{kind}.{k}", v)
    if kind == "surface":
        if "wheels" not in out or "mu_scale" not in out:
            raise CosimError(f"{where}.surface: needs both 'wheels' and 'mu_scale'")
        if out["mu_scale"] < 0:
            raise CosimError(f"{where}.surface.mu_scale: must be >= 0, got {out['mu_scale']}")
    if kind == "target" and not ({"x", "y", "phi"} & set(out)):
        raise CosimError(f"{where}.target: needs at least one of x, y, phi")
    return Event(round(t * 1e9), kind, out)


def _fmus(table: Any, source: str) -> dict[str, str]:
    """[fmus]: {kind: absolute path}; a relative path is relative to the scenario file's folder (to
    the working directory for a scenario built in code)."""
    if not isinstance(table, dict):
        raise CosimError(f"fmus: expected a table (plant = \"PATH\", motor = \"PATH\"), got {table!r}")
    base = Path(source).parent if source not in ("<code>", "<sweep>") and not source.startswith("builtin:") \
        else Path.cwd()
    out = {}
    for kind, path in table.items():
        if kind not in FMU_KINDS:
            raise CosimError(f"fmus.{kind}: unknown; allowed: {', '.join(FMU_KINDS)}")
        if not isinstance(path, str) or not path or "\0" in path:
            raise CosimError(f"fmus.{kind}: expected the path of an .fmu file, got {path!r}")
        out[kind] = os.path.abspath(base / path)
    return out


def _last_tick_ns(duration_s: float) -> int:
    """The time of a run's last 1 ms tick (ns): the master runs round(duration / 1 ms) ticks."""
    return (round(duration_s * 1e9) // 1_000_000 - 1) * 1_000_000


def from_dict(d: dict[str, Any], source: str = "<code>", events_past_end: bool = False) -> Scenario:
    """Validate a scenario given as plain data; raises CosimError naming the bad field. An event after
    the end of the run is an error, unless events_past_end (a --duration that shortens a scenario:
    its later events simply do not happen)."""
    if not isinstance(d, dict):
        raise CosimError(f"{source}: expected a table at the top level")
    _check_depth(d, source)
    unknown = set(d) - TOP_KEYS
    if unknown:
        raise CosimError(f"{source}: unknown top-level field(s) {sorted(unknown)}; allowed: {sorted(TOP_KEYS)}")
    name = d.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise CosimError(f"name: expected a non-empty string, got {name!r}")
    duration = _number("duration", d.get("duration", 5.0))
    if not 1e-3 <= duration <= MAX_DURATION_S:
        raise CosimError(f"duration: must be in [0.001, 86400] s, got {duration}")
    if abs(duration * 1000 - round(duration * 1000)) > 1e-6:
        raise CosimError(f"duration: must be a whole number of 1 ms steps, got {duration}")
    seed = d.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise CosimError(f"seed: expected a non-negative integer, got {seed!r}")
    sections = {}
    for s in SECTIONS:
        sec = d.get(s, {})
        if not isinstance(sec, dict):
            raise CosimError(f"{s}: expected a table, got {sec!r}")
        sections[s] = _flatten_once(s, sec) if s in FLAT_SECTIONS else copy.deepcopy(sec)
    if "fmus" in d:
        sections["fmus"] = _fmus(d["fmus"], source)
    events_raw = d.get("events", [])
    if not isinstance(events_raw, list):
        raise CosimError(f"events: expected an array of tables, got {events_raw!r}")
    events = sorted((_parse_event(i, e) for i, e in enumerate(events_raw)), key=lambda e: e.t_ns)
    if not events_past_end:
        # An event acts on the first tick at or after it (ticks at 0, 1, ... ms); the last tick is
        # at duration - 1 ms, so an event after it (t = 0.9995 in a 1 s run) would never act.
        last_ns = _last_tick_ns(duration)
        for i, e in enumerate(events_raw):
            if round(e["t"] * 1e9) > last_ns:
                raise CosimError(f"events[{i}].t: {e['t']} s is after the run's last tick at "
                                 f"{last_ns / 1e9:g} s (duration {duration} s); the event would never happen")
    return Scenario(name, str(d.get("description", "")), duration, seed, sections, events, source)


def load(name_or_path: str | Path) -> Scenario:
    """Load a built-in scenario by name (`wet-patch`) or a TOML file by path."""
    p = Path(name_or_path)
    source = str(name_or_path)
    if "\0" in source:   # no file name holds one (os.stat: ValueError)
        raise CosimError(f"scenario {source!r}: not a file name (a NUL character)")
    try:
        os.stat(p)
    except FileNotFoundError:
        pass
    except OSError as exc:   # a name too long, a folder we may not enter: bad input, named shortly
        shown = source if len(source) <= 80 else f"{source[:60]}...({len(source)} characters)"
        raise CosimError(f"scenario {shown!r}: cannot read: {exc.strerror or exc}") from None
    if not p.suffix and not p.exists():
        p = BUILTIN_DIR / f"{name_or_path}.toml"
        source = f"builtin:{name_or_path}"   # not the checkout's path: logs stay identical everywhere
        if not p.exists():
            raise CosimError(f"scenario {str(name_or_path)!r}: no such built-in scenario; "
                             f"available: {', '.join(builtin_names())}")
    if not p.is_file():
        raise CosimError(f"scenario {str(p)!r}: file not found")
    try:
        d = tomllib.loads(p.read_text(encoding="utf-8-sig"))   # a byte-order mark (Notepad) is fine
    except tomllib.TOMLDecodeError as exc:
        raise CosimError(f"scenario {p.name}: invalid TOML: {exc}") from None
    except ValueError as exc:   # an integer of more than 4300 digits
        raise CosimError(f"scenario {p.name}: a number too long to read: {str(exc).split(';')[0]}") from None
    except UnicodeDecodeError:
        raise CosimError(f"scenario {p.name}: not a UTF-8 text file") from None
    except RecursionError:
        raise CosimError(f"scenario {p.name}: tables or arrays nested too deeply") from None
    except OSError as exc:
        raise CosimError(f"scenario {p.name}: cannot read: {exc.strerror or exc}") from None
    # a file name that is not valid UTF-8 (surrogate-escaped by Python) gets U+FFFD in the name
    # and source: both go into the log's metadata and onto the terminal
    source = source.encode("utf-8", "surrogateescape").decode("utf-8", "replace")
    d.setdefault("name", p.stem.encode("utf-8", "surrogateescape").decode("utf-8", "replace"))
    return from_dict(d, source)


def scenario_file(sc: Scenario) -> Path | None:
    """The file a scenario was read from (a built-in's TOML too), or None for one built in code."""
    src = sc.source
    if src.startswith("builtin:"):
        return BUILTIN_DIR / f"{src[len('builtin:'):]}.toml"
    p = Path(src)
    return p if src != "<code>" and p.is_file() else None


def builtin_names() -> list[str]:
    return sorted(p.stem for p in BUILTIN_DIR.glob("*.toml"))


def _shown(text: str) -> str:
    return repr(text) if len(text) <= 40 else repr(text[:30] + "...")


def parse_value(text: str) -> Any:
    """A --set value: TOML scalar syntax (numbers, true/false, "strings"), bare words as strings.

    Numbers are TOML's: 6, 0.5, 1e-3, and TOML integers such as 0x10 or 1_000. Anything else is a
    string, and a string is never accepted where a number is expected ("6", a full-width digit)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError):
        return text
    except ValueError:   # an integer of more than 4300 digits (Python's limit on int('...'))
        raise CosimError(f"value {_shown(text)}: a number of {len(text)} characters; too long") from None


def apply_overrides(sc: Scenario, overrides: list[str]) -> Scenario:
    """Apply `key=value` overrides (dotted paths into the sections or top-level fields)."""
    d = sc.to_dict()
    shortened = False
    for item in overrides:
        if "=" not in item:
            raise CosimError(f"--set {item!r}: expected key=value, e.g. planner.a_max=6")
        key, text = item.split("=", 1)
        key = key.strip()
        try:
            value = parse_value(text.strip())
        except CosimError as exc:
            raise CosimError(f"--set {key}: {exc}") from None
        if isinstance(value, (dict, list)):
            raise CosimError(f"--set {key}: expected one value (a number, true/false or a \"string\"), "
                             f"got {text.strip()!r}; set each field by its own dotted name")
        top, _, rest = key.partition(".")
        if top in ("duration", "seed", "name", "description") and not rest:
            d[top] = value
            shortened = shortened or top == "duration"
        elif top in SECTIONS and rest:
            # Plant/motor variable names contain dots themselves ("mu.c1"): keep the rest whole.
            d.setdefault(top, {})[rest] = value
        else:
            raise CosimError(f"--set {key!r}: unknown key; use duration, seed, or SECTION.NAME "
                             f"with SECTION one of {', '.join(SECTIONS)}")
    # a scenario shortened before keeps its later events (they never happen)
    past = shortened or any(e.t_ns > _last_tick_ns(sc.duration_s) for e in sc.events)
    return from_dict(d, sc.source, events_past_end=past)


def with_fmus(sc: Scenario, choices: dict[str, str]) -> Scenario:
    """The scenario with {kind: path} in its [fmus] table (`--fmu plant=PATH`)."""
    if not choices:
        return sc
    d = sc.to_dict()
    d["fmus"] = {**d.get("fmus", {}), **choices}
    past = any(e.t_ns > _last_tick_ns(sc.duration_s) for e in sc.events)
    return from_dict(d, sc.source, events_past_end=past)


def variant(base: str, sets=(), events=(), target: dict | None = None) -> Scenario:
    """A scenario made from another (a built-in name or a file): `events` (dicts, as in the TOML
    files) added to its own, its target events' goal replaced by `target` if given, then the
    `key=value` overrides `sets` (as `--set`). For studies and tests of a scenario's variants."""
    d = load(base).to_dict()
    d["events"] = d["events"] + list(events)
    if target is not None:
        d["events"] = [({"t": e["t"], "target": target} if "target" in e else e) for e in d["events"]]
    sc = from_dict(d)
    return apply_overrides(sc, list(sets)) if sets else sc
