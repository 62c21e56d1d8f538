"""`cosim system SCENARIO`: the system of blocks a scenario's run is built from (cosim/system/table.py):
each block in tick order with its implementation, its inputs and where they come from (z^-1: the
last tick's value), and the topics it fills; `--code` prints the functions compiled from the table."""

from __future__ import annotations

from cosim.cli.scenario_args import add_options, scenario_from_args, simulation


def cmd_system(args) -> int:
    import tempfile
    from pathlib import Path

    sc = scenario_from_args(args)
    with tempfile.TemporaryDirectory() as tmp:   # a log target only shapes the table: nothing is written
        sim = simulation(sc, None if args.no_log else Path(tmp) / "system.mcap", args.allow_unphysical)
    system = sim.system
    if args.code:
        for name in ("tick", "communicate", "messages", "log_writer"):
            print(system.source[name], end="\n\n")
        return 0
    logged = "with a log" if not args.no_log else "without a log"
    print(f"cosim system: {sc.name} ({logged}; {len(system.rows)} blocks, in tick order)")
    into: dict[str, list[str]] = {}
    for src, out, dst, inp, delayed in system.connections:
        into.setdefault(dst, []).append(f"{inp} <- {'z^-1 ' if delayed else ''}{src}.{out}")
    for row in system.rows:
        blk = system.blocks[row.name]
        phase = "  (FMU, steps t_k -> t_k+1 after the observers)" if row.fmu else ""
        print(f"  {row.name:15s} {type(blk).__module__.rsplit('.', 1)[-1]}.{type(blk).__name__}{phase}")
        for line in into.get(row.name, []):
            print(f"  {'':15s}   {line}")
        for topic in (*type(blk).topics, *type(blk).extra_topics):
            print(f"  {'':15s}   -> {topic}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("system", help="the blocks and connections of a scenario's run",
                       description="The system of blocks a scenario's run is built from, in tick order: "
                                   "implementations, inputs and their sources (z^-1: the last tick's "
                                   "value), and the topics each block fills.")
    p.add_argument("scenario", help="built-in name or path to a .toml file")
    add_options(p)
    p.add_argument("--no-log", action="store_true", help="the table of a run without a log")
    p.add_argument("--code", action="store_true", help="print the tick, communicate and messages functions "
                                                       "compiled from the table")
    p.set_defaults(func=cmd_system)
