"""The scenario of a command line, validated once for every command that takes one (`run`,
`export-ssp`, `bound`, `system`): the scenario loaded, `--set KEY=VALUE` (each key once),
`--seed`/`--duration` where the command has them, and then the checks of a run itself (the
physical ranges, unless `--allow-unphysical`; every block's own checks; the FMUs' own checks of
their parameters), by building and starting the run's `Simulation` without a log: nothing is
written."""

from __future__ import annotations

import re

from cosim.errors import CosimError

_DECIMAL_INT = re.compile(r"[0-9]+", re.ASCII)
_DECIMAL = re.compile(r"([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][-+]?[0-9]+)?", re.ASCII)


def add_options(p, allow_unphysical: bool = True) -> None:
    """`--set` (and `--allow-unphysical`) as every command that takes a scenario spells them."""
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scenario value, e.g. planner.a_max=6, traction.enabled=false, "
                        "plant.mu.c1=0.5 (repeatable)")
    p.add_argument("--fmu", action="append", metavar="KIND=PATH",
                   help="run another FMU for a block: plant=PATH or motor=PATH (repeatable; checked to "
                        "have the variables the block uses; as the scenario's [fmus] table)")
    if allow_unphysical:
        p.add_argument("--allow-unphysical", action="store_true",
                       help="accept values outside the physical ranges of cosim/config/plausibility.py (a mass "
                            "of 1e9 kg, a 1 nm wheel); refused otherwise")


def scenario_from_args(args):
    """The scenario named by args.scenario with args.set (and args.seed / args.duration, when the
    command has them) applied."""
    from cosim.config import scenario as scn

    sc = scn.load(args.scenario)
    overrides = list(getattr(args, "set", None) or [])
    # --seed and --duration go through the scenario's validation, as --set seed=... would: one
    # message naming the field ("seed: expected a non-negative integer, got 'x'") for any bad value.
    # Both must be plain decimal numbers (not TOML: `--duration 0x10` or `1_0` are refused); given
    # beside `--set seed=...` they would set the same value twice (refused by apply_overrides).
    # One value per field on the command line: a key given twice is a mistake, not "the last wins"
    # (a script composing override lists for `apply_overrides` keeps last-wins).
    set_keys: dict[str, str] = {}
    for item in overrides:
        key, _, text = item.partition("=")
        key = key.strip()
        if key in set_keys:
            raise CosimError(f"--set {key}: given twice ({set_keys[key]!r}, then {text.strip()!r}); give it once")
        set_keys[key] = text.strip()
    seed, duration = getattr(args, "seed", None), getattr(args, "duration", None)
    for option, key, value in (("--seed", "seed", seed), ("--duration", "duration", duration)):
        if value is not None and key in set_keys:
            raise CosimError(f"{option}: {key} is also given by --set {key}=...; give it once")
    if seed is not None:
        if not _DECIMAL_INT.fullmatch(seed):
            raise CosimError(f"--seed: expected a non-negative decimal integer, got {seed!r}")
        overrides.append(f"seed={seed}")
    if duration is not None:
        if not _DECIMAL.fullmatch(duration):
            raise CosimError(f"--duration: expected a decimal number of seconds (e.g. 2.5), got {duration!r}")
        overrides.append(f"duration={float(duration)!r}")
    sc = scn.apply_overrides(sc, overrides) if overrides else sc
    return scn.with_fmus(sc, fmu_choices(getattr(args, "fmu", None)))


def fmu_choices(items) -> dict[str, str]:
    """`--fmu KIND=PATH` options as {kind: absolute path} (relative to the working directory); each
    kind once."""
    import os

    from cosim.config import scenario as scn

    given: dict[str, str] = {}
    for item in items or ():
        kind, eq, path = item.partition("=")
        kind = kind.strip()
        if not eq or kind not in scn.FMU_KINDS or not path:
            raise CosimError(f"--fmu {item!r}: expected plant=PATH or motor=PATH")
        if kind in given:
            raise CosimError(f"--fmu {kind}: given twice; give it once")
        given[kind] = os.path.abspath(path)
    return given


def simulation(sc, out=None, allow_unphysical: bool = False, **kw):
    """The run's `Simulation` of `sc` (logging to `out`, or to nothing): every check a run makes."""
    from cosim.master import Simulation

    try:
        return Simulation(sc, out, allow_unphysical=allow_unphysical, **kw)
    except (ValueError, TypeError, ArithmeticError) as exc:
        # Safety net: a scenario value that the master's own validation let through (it should
        # raise CosimError naming the field). Bad input must not end in a traceback.
        raise CosimError(f"scenario {sc.name}: invalid value: {exc}") from None


def checked_scenario(args):
    """scenario_from_args, then validated as a run would validate it: the Simulation built and
    started (the FMUs instantiated and initialized with its parameters, which they check too) and
    ended at once, without a log."""
    sc = scenario_from_args(args)
    sim = simulation(sc, None, getattr(args, "allow_unphysical", False))
    sim.start()
    summary = sim.finish()
    if summary.error:
        raise CosimError(summary.error)
    return sc
