"""`cosim config [SECTION]`: every key a scenario (or `--set`) may set, with its default, unit, the range
the code accepts, the physical range (outside it: --allow-unphysical) and a line of doc, read from
the declarations themselves (cosim/config/catalogue.py)."""

from __future__ import annotations

import json

from cosim.errors import CosimError


def cmd_config(args) -> int:
    from cosim.config import catalogue

    if args.section is not None and args.section not in catalogue.sections():
        raise CosimError(f"config: unknown section {args.section!r} (known: {', '.join(catalogue.sections())})")
    rows = catalogue.rows(args.section)
    if args.json:
        print(json.dumps([r._asdict() for r in rows], indent=1, default=str))
        return 0
    width = max(len(r.key) for r in rows)
    for r in rows:
        unit = f" {r.unit}" if r.unit and not isinstance(r.default, (bool, str)) else ""
        ranges = "; ".join(x for x in (r.valid, f"physical {r.plausible}" if r.plausible else "") if x)
        print(f"{r.key:{width}s}  {r.default!r}{unit}" + (f"  [{ranges}]" if ranges else "")
              + (f"  {r.doc}" if r.doc else ""))
    return 0


def register(sub) -> None:
    p = sub.add_parser("config", help="every scenario key: default, unit, ranges, doc",
                       description="Every key a scenario file or --set may set ([plant] and [motor] are the "
                                   "FMUs' parameters), with its default, unit, the range the code accepts, "
                                   "the physical range (outside it a run needs --allow-unphysical) and its "
                                   "doc, from the declarations the reader itself uses.")
    p.add_argument("section", nargs="?", help="only this section (plant, motor, robot, planner, ...)")
    p.add_argument("--json", action="store_true", help="the rows as JSON")
    p.set_defaults(func=cmd_config)
