"""The one reader of configuration. A scenario's section is owned by one config dataclass whose fields
declare themselves with `setting` (default, unit, the valid range, the plausible range, the choices,
a line of doc); `read(cls, section, where)` pops the keys that config owns from the section, checks
each value (its type from the default: true/false, an integer, a finite number, one of the choices,
three numbers) and its valid range, and names the field in its one-line error; `reject_unknown`
then names whatever no config owned.

    @dataclass(frozen=True)
    class DriftConfig:
        deadband_m: float = setting(0.02, "m", ge=0, key="drift_deadband_m", doc="...")

    cfg = read(DriftConfig, ctl_section, "control")

The valid range is where the code works at all (a time constant > 0); the plausible range
(`plausible=(lo, hi, what)`) is where a robot like the Turtle lives: `cosim run` refuses a value
outside it unless --allow-unphysical (cosim.config.plausibility takes these declarations into its
table, so each range is written once, beside its field).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from cosim.errors import CosimError, require_finite, require_vec3


@dataclass(frozen=True)
class Spec:
    """What a field declares about itself (dataclasses field metadata "spec")."""

    unit: str = ""
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    plausible: tuple | None = None      # (lo, hi, what)
    choices: tuple | None = None
    doc: str = ""
    key: str | None = None              # the key in the section, if not the field's name
    settable: bool | str = True         # False or a reason: the key is refused


def setting(default, unit: str = "", *, ge=None, gt=None, le=None, lt=None, plausible=None, choices=None,
            doc: str = "", key: str | None = None, settable: bool | str = True):
    """A config field with its declaration (see the module text)."""
    return field(default=default, metadata={"spec": Spec(unit, ge, gt, le, lt, plausible,
                                                         tuple(choices) if choices else None, doc, key, settable)})


def spec_of(f: dataclasses.Field) -> Spec:
    return f.metadata.get("spec", Spec())


def key_of(f: dataclasses.Field) -> str:
    return spec_of(f).key or f.name


def _g(v: float) -> str:
    return f"{v:g}"


def range_text(s: Spec) -> str:
    """"in [0.0001, 0.1] m", "> 0", ">= 0 s"... (empty: no range)."""
    lo = (s.ge, "[") if s.ge is not None else ((s.gt, "(") if s.gt is not None else None)
    hi = (s.le, "]") if s.le is not None else ((s.lt, ")") if s.lt is not None else None)
    unit = f" {s.unit}" if s.unit else ""
    if lo and hi:
        return f"in {lo[1]}{_g(lo[0])}, {_g(hi[0])}{hi[1]}{unit}"
    if lo:
        return f"{'>=' if lo[1] == '[' else '>'} {_g(lo[0])}{unit}"
    if hi:
        return f"{'<=' if hi[1] == ']' else '<'} {_g(hi[0])}{unit}"
    return ""


def in_range(s: Spec, v: float) -> bool:
    return ((s.ge is None or v >= s.ge) and (s.gt is None or v > s.gt)
            and (s.le is None or v <= s.le) and (s.lt is None or v < s.lt))


def parse(name: str, value: Any, default: Any, s: Spec = Spec()):
    """`value` checked as a value of the field whose default is `default`: the one type check of
    every config value. Raises CosimError naming `name`."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise CosimError(f"{name}: expected true or false, got {value!r}")
        return value
    if isinstance(default, int) and (isinstance(value, bool) or not isinstance(value, int)):
        raise CosimError(f"{name}: expected an integer, got {value!r}")
    if s.choices is not None:
        if isinstance(value, bool) or value not in s.choices or type(value) is not type(s.choices[0]):
            quoted = ", ".join(repr(a) for a in s.choices[:-1]) + f" or {s.choices[-1]!r}"
            raise CosimError(f"{name}: expected {quoted}, got {value!r}")
        return value
    if isinstance(default, str):   # (no declared choices: the config's own check names them)
        if not isinstance(value, str):
            raise CosimError(f"{name}: expected a string, got {value!r}")
        return value
    if isinstance(default, int):
        v = value
    elif isinstance(default, tuple):
        vals = require_vec3(name, value)
        if not all(in_range(s, x) for x in vals):
            raise CosimError(f"{name}: expected three numbers {range_text(s)}, got {value!r}")
        return vals
    else:
        if isinstance(value, bool):
            raise CosimError(f"{name}: expected a number, got {value!r}")
        v = require_finite(name, value)
    if not in_range(s, v):
        raise CosimError(f"{name}: must be {range_text(s)}, got {value!r}")
    return v


def read(cls, section: dict, where: str, prefix: str = "", **given):
    """The config `cls` from the keys of `section` it owns (popped: what is left is not its own), each
    `prefix` + its key; `given`: fields set by the caller (not from the section). Each value is checked
    (`parse`)."""
    values = dict(given)
    for f in dataclasses.fields(cls):
        if not f.init or f.name in given:
            continue
        s, key = spec_of(f), prefix + key_of(f)
        if key not in section:
            continue
        name = f"{where}.{key}" if where else key
        if s.settable is not True:
            raise CosimError(f"{name}: not settable ({s.settable})" if isinstance(s.settable, str)
                             else f"{name}: not settable")
        default = f.default if f.default is not dataclasses.MISSING else None
        values[f.name] = parse(name, section.pop(key), default, s)
    return cls(**values)


def validate(obj, where: str) -> None:
    """Check every field of a config built in code (its `__post_init__` calls this): the same checks
    and messages as `read`; a tuple field is stored as a tuple of floats."""
    for f in dataclasses.fields(obj):
        if not f.init or "spec" not in f.metadata:
            continue
        default = f.default if f.default is not dataclasses.MISSING else None
        v = parse(f"{where}.{key_of(f)}" if where else key_of(f), getattr(obj, f.name), default, spec_of(f))
        if isinstance(default, tuple):
            object.__setattr__(obj, f.name, v)


def keys(cls, prefix: str = "") -> tuple[str, ...]:
    """The section keys `cls` owns."""
    return tuple(prefix + key_of(f) for f in dataclasses.fields(cls) if f.init)


def reject_unknown(section: dict, section_name: str, hint: str = "") -> None:
    """What no config owned: one line naming the keys."""
    if section:
        names = ", ".join(f"{section_name}.{k}" for k in sorted(section))
        raise CosimError(f"{names}: unknown field{'s' if len(section) > 1 else ''}" + (f"; {hint}" if hint else ""))


def plausible_ranges(cls, where: str, prefix: str = "") -> dict[str, tuple]:
    """{"where.prefix+key": (lo, hi, unit, what)} of the fields that declare a plausible range."""
    out = {}
    for f in dataclasses.fields(cls):
        s = spec_of(f)
        if s.plausible is not None:
            lo, hi, what = s.plausible
            out[f"{where}.{prefix}{key_of(f)}"] = (lo, hi, s.unit, what)
    return out


def describe(cls, where: str) -> list[tuple[str, Any, str, str, str]]:
    """(key, default, unit, range, doc) of every settable field (`cosim config`)."""
    rows = []
    for f in dataclasses.fields(cls):
        s = spec_of(f)
        if not f.init or s.settable is not True or not f.metadata.get("listed", True):
            continue
        default = f.default if f.default is not dataclasses.MISSING else None
        rows.append((f"{where}.{key_of(f)}", default, s.unit, range_text(s) or
                     (" | ".join(map(repr, s.choices)) if s.choices else ""), s.doc))
    return rows


__all__ = ["Spec", "describe", "in_range", "keys", "parse", "plausible_ranges", "range_text", "read",
           "reject_unknown", "setting", "spec_of", "validate"]

