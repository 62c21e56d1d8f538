"""`cosim bound SCENARIO`: the physical minimum time to target of a scenario (cosim.bound)."""

from __future__ import annotations

import math


def cmd_bound(args) -> int:
    from cosim import scenario as scn
    from cosim.bound import oracle_run, physical_bound

    sc = scn.load(args.scenario)
    if args.set:
        sc = scn.apply_overrides(sc, list(args.set))
    t = physical_bound(sc)
    print(f"cosim bound: {sc.name} - {sc.description}")
    print(f"  friction + load transfer + motor limit (1-D, time-optimal)  {t:.3f} s")
    if not args.no_oracle:
        s = oracle_run(sc)
        ttt = "not reached" if s.time_to_target_s is None else f"{s.time_to_target_s:.3f} s"
        print(f"  wheel method on ground truth (oracle, real FMUs)            {ttt}"
              f"  (peak slip {s.peak_slip_after_50ms:.2f}, overshoot {s.overshoot_m * 1000:.0f} mm, "
              f"given back {s.given_back_m * 1000:.0f} mm)")
        if s.time_to_target_s is not None and math.isfinite(t):
            print(f"  oracle / bound: {s.time_to_target_s / t:.3f}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("bound", help="the physical minimum time to target of a scenario",
                       description="Minimum time to the scenario's first target that the tyres' friction "
                                   "peak, the load transfer and the motors allow (a 1-D time-optimal "
                                   "integration on the plant's parameters), and the wheel traction method "
                                   "run on ground truth (the oracle) on the real FMUs.")
    p.add_argument("scenario", help="built-in name or path to a .toml file")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario value (repeatable)")
    p.add_argument("--no-oracle", action="store_true", help="only the analytic bound (no simulation)")
    p.set_defaults(func=cmd_bound)
