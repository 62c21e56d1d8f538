"""`cosim plot LOG --out FILE.png`: the report-style figures of a log (drawn by cosim.analysis.log_figures)."""

from __future__ import annotations

from cosim.analysis.log_figures import plot_log
from cosim.errors import CosimError


def cmd_plot(args) -> int:
    try:
        out = plot_log(args.log, args.out)
    except (IndexError, TypeError, ValueError, KeyError) as exc:   # a log of a shape not foreseen
        raise CosimError(f"log: {args.log}: cannot draw its figures: {type(exc).__name__}: {exc}") from None
    print(f"cosim plot: wrote {out}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("plot", help="draw the report-style figures of a log to a PNG",
                       description="Accelerations, cases and overshootflags, safety factor, velocities "
                                   "and wheel slip, from the MCAP log alone.")
    p.add_argument("log", help="an MCAP log written by `cosim run`")
    p.add_argument("--out", required=True, help="PNG file to write")
    p.set_defaults(func=cmd_plot)
