"""`cosim run SCENARIO` and `cosim scenarios`."""

from __future__ import annotations

import sys
from pathlib import Path

from cosim.errors import CosimError


def _progress(stream):
    def show(k: int, n: int) -> None:
        frac = k / n
        bar = "#" * int(30 * frac)
        stream.write(f"\r  [{bar:<30}] {100 * frac:5.1f} %  {k / 1000:.2f} / {n / 1000:.2f} s")
        if k >= n:
            stream.write("\n")
        stream.flush()
    return show


def cmd_run(args) -> int:
    from cosim import scenario as scn
    from cosim.master import Simulation

    sc = scn.load(args.scenario)
    overrides = list(args.set or [])
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    if args.duration is not None:
        overrides.append(f"duration={args.duration}")
    if overrides:
        sc = scn.apply_overrides(sc, overrides)
    out = Path(args.out) if args.out else Path("logs") / f"{sc.name}.mcap"
    sim = Simulation(sc, out)
    long_run = sc.duration_s >= 2.0 and sys.stderr.isatty() and not args.quiet
    summary = sim.run(progress=_progress(sys.stderr) if long_run else None)
    print(f"cosim run: {sc.name} - {sc.description}")
    print(summary.table())
    if summary.error:
        print(f"cosim: error: run stopped at {summary.sim_time_s:.3f} s: {summary.error}", file=sys.stderr)
        return 1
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
    p.add_argument("--seed", type=int, help="override the scenario's seed")
    p.add_argument("--duration", type=float, help="override the simulated duration (s)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scenario value, e.g. planner.a_max=6, traction.enabled=false, "
                        "plant.mu.c1=0.5 (repeatable)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_run)
    q = sub.add_parser("scenarios", help="list the built-in scenarios")
    q.set_defaults(func=cmd_scenarios)
