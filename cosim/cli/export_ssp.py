"""`cosim export-ssp`: the FMU system and a scenario's parameters as an SSP 1.0 archive (cosim.fmu.ssp)."""

from __future__ import annotations

from cosim.cli.scenario_args import add_options, checked_scenario
from cosim.errors import CosimError
from cosim.fmu.ssp import export_ssp


def cmd_export_ssp(args) -> int:
    from cosim.system.fmu_blocks import run_fmus

    if not str(args.out).endswith(".ssp"):
        raise CosimError(f"export-ssp: the output file must end in .ssp, got {args.out!r}")
    sc = checked_scenario(args)   # the same validation as `cosim run`
    path = export_ssp(args.out, sc, run_fmus(sc))
    print(f"cosim export-ssp: wrote {path} (SSP 1.0: 3 DCMotor + TurtlePlant, scenario {sc.name})")
    return 0


def register(sub) -> None:
    p = sub.add_parser("export-ssp", help="write the FMU system and a scenario's parameters as SSP 1.0",
                       description="Write the FMU system (3 DCMotor + TurtlePlant, the master's connections, "
                                   "the scenario's parameters) as an SSP 1.0 archive.")
    p.add_argument("out", help="the .ssp file to write")
    p.add_argument("--scenario", default="wet-patch", help="whose parameters (default wet-patch)")
    add_options(p)
    p.set_defaults(func=cmd_export_ssp)
