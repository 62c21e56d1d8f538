"""`cosim run SCENARIO` and `cosim scenarios`."""

from __future__ import annotations

import re
import sys
from pathlib import Path

from cosim.errors import CosimError
from cosim.output import default_log_path


_DECIMAL_INT = re.compile(r"[0-9]+", re.ASCII)
_DECIMAL = re.compile(r"([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][-+]?[0-9]+)?", re.ASCII)


def _progress(stream):
    """A one-line progress bar; `show.done()` ends the line (the master reports at most every 1 %,
    so the last report may come before the end, or never, if the run stops early)."""
    state = {"open": False}

    def show(k: int, n: int) -> None:
        frac = k / n
        bar = "#" * int(30 * frac)
        stream.write(f"\r  [{bar:<30}] {100 * frac:5.1f} %  {k / 1000:.2f} / {n / 1000:.2f} s")
        state["open"] = True
        stream.flush()

    def done() -> None:
        if state["open"]:
            stream.write("\n")
            stream.flush()
            state["open"] = False

    show.done = done
    return show


def cmd_run(args) -> int:
    from cosim import scenario as scn
    from cosim.master import Simulation

    sc = scn.load(args.scenario)
    overrides = list(args.set or [])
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
    for option, key in (("--seed", "seed"), ("--duration", "duration")):
        if getattr(args, key) is not None and key in set_keys:
            raise CosimError(f"{option}: {key} is also given by --set {key}=...; give it once")
    if args.seed is not None:
        if not _DECIMAL_INT.fullmatch(args.seed):
            raise CosimError(f"--seed: expected a non-negative decimal integer, got {args.seed!r}")
        overrides.append(f"seed={args.seed}")
    if args.duration is not None:
        if not _DECIMAL.fullmatch(args.duration):
            raise CosimError(f"--duration: expected a decimal number of seconds (e.g. 2.5), got {args.duration!r}")
        overrides.append(f"duration={float(args.duration)!r}")
    if overrides:
        sc = scn.apply_overrides(sc, overrides)
    # The default name comes from the scenario's name, sanitized so that it stays in logs/.
    out = Path(args.out) if args.out else default_log_path(sc.name)
    try:
        sim = Simulation(sc, out)
    except (ValueError, TypeError, ArithmeticError) as exc:
        # Safety net: a scenario value that the master's own validation let through (it should
        # raise CosimError naming the field). Bad input must not end in a traceback.
        raise CosimError(f"scenario {sc.name}: invalid value: {exc}") from None
    long_run = sc.duration_s >= 2.0 and sys.stderr.isatty() and not args.quiet
    progress = _progress(sys.stderr) if long_run else None
    try:
        summary = sim.run(progress=progress)
    finally:
        if progress:
            progress.done()
    print(f"cosim run: {sc.name} - {sc.description}")
    print(summary.table())
    if summary.error:
        # A failed run is a CosimError like any other (cosim.cli: one line, exit 2); the summary of
        # what ran and the finalized log are there.
        print(f"cosim: error: run stopped at {summary.sim_time_s:.3f} s: {summary.error}", file=sys.stderr)
        return 2
    return 0


def cmd_scenarios(args) -> int:
    from cosim import scenario as scn

    names = scn.builtin_names()
    width = max(len(n) for n in names)
    for n in names:
        sc = scn.load(n)
        print(f"  {n:<{width}}  {sc.duration_s:4.1f} s  {sc.description}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("run", help="run a scenario and write its MCAP log",
                       description="Run a built-in scenario (by name) or a TOML file, write the MCAP log, "
                                   "print a summary table.")
    p.add_argument("scenario", help="built-in name (see `cosim scenarios`) or path to a .toml file")
    p.add_argument("--out", help="MCAP log to write (default logs/NAME.mcap)")
    p.add_argument("--seed", help="override the scenario's seed (a non-negative integer)")
    p.add_argument("--duration", help="override the simulated duration (s)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scenario value, e.g. planner.a_max=6, traction.enabled=false, "
                        "plant.mu.c1=0.5 (repeatable)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_run)
    q = sub.add_parser("scenarios", help="list the built-in scenarios")
    q.set_defaults(func=cmd_scenarios)
