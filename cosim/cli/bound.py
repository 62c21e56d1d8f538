"""`cosim bound SCENARIO`: the physical minimum time to target of a scenario (cosim.analysis.bound)."""

from __future__ import annotations

import math

from cosim.cli.scenario_args import add_options


def _s(t: float) -> str:
    return f"{t:.3f} s" if math.isfinite(t) else "unreachable"


def cmd_bound(args) -> int:
    from cosim.analysis.bound import bounds, oracle_run
    from cosim.cli.scenario_args import checked_scenario

    sc = checked_scenario(args)   # the same validation as `cosim run`
    b = bounds(sc)
    t = b.causal_s
    print(f"cosim bound: {sc.name} - {sc.description}")
    what = "friction + load transfer + motor limit (1-D, time-optimal)"
    if b.turning:
        what = "lower bound of a turning move (best heading at every instant)"
    if b.unannounced_events == 0:
        print(f"  {what:60s}  {_s(t)}")
    else:
        n = b.unannounced_events
        print(f"  {what}, {n} unannounced surface change{'s' if n > 1 else ''}:")
        print(f"    nominal   (the starting floor all the way)                {_s(b.nominal_s)}")
        print(f"    prescient (every floor change known in advance)           {_s(b.prescient_s)}")
        over = f"  (unavoidable overshoot {b.overshoot_m * 1000:.0f} mm)" if b.overshoot_m > 0.0005 else ""
        print(f"    causal    (learns each change when it happens): the bound {_s(t)}{over}")
    if not args.no_oracle:
        s = oracle_run(sc)
        ttt = "not reached" if s.time_to_target_s is None else f"{s.time_to_target_s:.3f} s"
        print(f"  wheel method on ground truth (oracle, real FMUs)              {ttt}"
              f"  (peak slip {s.peak_slip_after_50ms:.2f}, overshoot {s.overshoot_m * 1000:.0f} mm, "
              f"given back {s.given_back_m * 1000:.0f} mm)")
        if s.time_to_target_s is not None and math.isfinite(t):
            print(f"  oracle / bound: {s.time_to_target_s / t:.3f}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("bound", help="the physical minimum time to target of a scenario",
                       description="Minimum time to the scenario's first target that the tyres' friction "
                                   "peak, the load transfer and the motors allow (a 1-D time-optimal "
                                   "solution on the plant's parameters; with unannounced surface changes "
                                   "the nominal, prescient and causal figures, the causal one being the "
                                   "bound), and the wheel traction method run on ground truth (the "
                                   "oracle) on the real FMUs.")
    p.add_argument("scenario", help="built-in name or path to a .toml file")
    add_options(p)
    p.add_argument("--no-oracle", action="store_true", help="only the analytic bound (no simulation)")
    p.set_defaults(func=cmd_bound)
