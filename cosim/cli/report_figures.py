"""`cosim report-figures --out DIR`: PNG figures of the report's simulations on the ideal plant, in report
mode and with its fix (drawn by cosim.analysis.report_figures)."""

from __future__ import annotations

import argparse
from pathlib import Path

from cosim.analysis.report_figures import make_figures
from cosim.errors import CosimError
from cosim.motion.ideal_plant import REPORT_SCENARIOS


def _main(args: argparse.Namespace) -> int:
    names = args.only.split(",") if args.only else None
    for n in names or []:
        if n not in REPORT_SCENARIOS:
            raise CosimError(f"--only: unknown simulation {n!r} (known: {', '.join(REPORT_SCENARIOS)})")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CosimError(f"--out: {out} is not a folder")
    try:
        paths = make_figures(out, names)
    except OSError as exc:
        raise CosimError(f"--out: cannot write into {out}: {exc.strerror or exc}") from None
    for p in paths:
        print(p)
    return 0


def register(subparsers) -> None:
    """Add `report-figures` to the cosim CLI."""
    p = subparsers.add_parser("report-figures", help="PNG figures of the report's simulations (ideal plant)",
                              description=__doc__)
    p.add_argument("--out", required=True, help="output folder for the PNGs")
    p.add_argument("--only", default="", help=f"comma-separated subset of {','.join(REPORT_SCENARIOS)}")
    p.set_defaults(func=_main)
