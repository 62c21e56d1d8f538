"""Traction control compared with the physical bound, closed loop on the real FMUs (issue 8).

    .venv/bin/python benchmarks/bench_traction.py [--seeds N] [--scenarios a,b] [--methods a,b] [--set k=v]...

For each scenario (default: sprint, wet-patch, push, x-move, xy-move) and each method (none = traction
off; report = the report's method as it is, planner.mode "report"; fixed = the safety factor with every
fix, planner.mode "fixed"; wheel = per-wheel slip control), the mean over seeds 1..N of: time to target
(over the runs that reached it, k/N), its ratio to the physical bound (`cosim.analysis.bound`), peak true wheel
slip after the first 50 ms, overshoot past the target, max |lateral| off the line to it, heading
excursion, ground given back (push), locked/spinning runs (|slip| >= 1 after 50 ms). For the wheel
method also the slip-episode flags: flag runs that meet no true episode (true |slip| > the tyre peak),
true episodes and their detection latency. Runs without a log.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.api import Simulation, load_scenario, override  # noqa: E402
from cosim.analysis.bound import physical_bound, robot_from_scenario  # noqa: E402

METHODS = {
    "none": ["traction.enabled=false"],
    "report": ['planner.mode="report"', 'traction.method="report"', "traction.enabled=true"],
    "fixed": ['planner.mode="fixed"', 'traction.method="fixed"', "traction.enabled=true"],
    "wheel": ['traction.method="wheel"', "traction.enabled=true"],
}
SCENARIOS = ["sprint", "wet-patch", "push", "x-move", "xy-move"]


class EpisodeCounter:
    """True slip episodes (any wheel past the tyre peak) against the wheel method's flags."""

    def __init__(self, sim, peak_slip: float):
        self.sim, self.peak = sim, peak_slip
        self.true_on = self.flag_on = False
        self.true_start = None
        self.run_met = False
        self.false_runs = self.episodes = self.detected = 0
        self.latency = []

    def __call__(self, st) -> None:
        p = st.plant
        true = max(abs(p["wheel[1].slip"]), abs(p["wheel[2].slip"]), abs(p["wheel[3].slip"])) > self.peak
        true = true and st.t_ns >= 50_000_000
        w = self.sim.wheel_tc
        flag = w is not None and any(w.flags)
        if true and not self.true_on:
            self.episodes += 1
            self.true_start = st.t_ns
            self._pending = True
        if true:
            self.run_met = True
        if flag and getattr(self, "_pending", False):
            self.detected += 1
            self.latency.append((st.t_ns - self.true_start) * 1e-6)
            self._pending = False
        if not true and self.true_on:
            self._pending = False
        if self.flag_on and not flag:   # a flag run ended
            if not self.run_met:
                self.false_runs += 1
        if flag and not self.flag_on:
            self.run_met = true
        self.true_on, self.flag_on = true, flag


def run_one(name: str, method: str, seed: int, extra: list[str]):
    sc = override(load_scenario(name), METHODS[method] + extra + [f"seed={seed}"])
    sim = Simulation(sc, None)
    counter = EpisodeCounter(sim, robot_from_scenario(sc).peak_slip) if method == "wheel" else None
    s = sim.run(on_tick=counter)
    return s, counter


def fmt(v, spec, none="-"):
    return none if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="extra override for every run (e.g. plant.mu.c1=0.5)")
    args = ap.parse_args(argv)
    print(f"{'scenario':<10} {'method':<7} {'to target':>13} {'x bound':>7} {'peak slip':>9} {'lock':>4} "
          f"{'overshoot':>9} {'max|lat|':>8} {'heading':>8} {'given back':>10}  flags (wheel)")
    for name in args.scenarios.split(","):
        sc = override(load_scenario(name), args.set)
        bound = None
        if name != "push":
            bound = physical_bound(sc)
        print(f"{name:<10} {'bound':<7} {fmt(bound, '10.3f') + ' s':>13}")
        for method in args.methods.split(","):
            rs = [run_one(name, method, k, args.set) for k in range(1, args.seeds + 1)]
            sums = [r[0] for r in rs]
            reached = [s.time_to_target_s for s in sums if s.time_to_target_s is not None]
            ttt = statistics.mean(reached) if reached else None
            ratio = ttt / bound if (ttt and bound) else None
            mean = lambda f: statistics.mean(f(s) for s in sums)  # noqa: E731
            lock = sum(1 for s in sums if s.peak_slip_after_50ms >= 1.0)
            flags = ""
            if method == "wheel":
                c = [r[1] for r in rs]
                lat = [v for x in c for v in x.latency]
                flags = (f"false runs {statistics.mean(x.false_runs for x in c):.1f}, episodes "
                         f"{statistics.mean(x.episodes for x in c):.1f}, detected {sum(x.detected for x in c)}/"
                         f"{sum(x.episodes for x in c)}, latency max {max(lat) if lat else 0:.0f} ms")
            errors = sorted({s.error for s in sums if s.error})
            print(f"{'':<10} {method:<7} {fmt(ttt, '8.3f') + ' s ' + f'{len(reached)}/{len(sums)}':>13} "
                  f"{fmt(ratio, '6.2f') + 'x':>7} {mean(lambda s: s.peak_slip_after_50ms):>9.3f} {lock:>4} "
                  f"{mean(lambda s: s.overshoot_m) * 100:>7.1f}cm {mean(lambda s: s.max_lateral_m) * 100:>6.1f}cm "
                  f"{math.degrees(mean(lambda s: s.heading_excursion_rad)):>6.1f}deg "
                  f"{mean(lambda s: s.given_back_m) * 100:>8.1f}cm  {flags}" + (f" ERRORS {errors}" if errors else ""),
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
