"""The wheel traction method's one tuning on surfaces and robots it was not tuned on (issue 8).

    .venv/bin/python benchmarks/bench_traction_robustness.py [--seeds N] [--scenarios sprint,wet-patch]

Grid: friction peak 0.4 / 0.7 / 1.0 (mu.c1 scaled from the default 0.875 for a 0.80 peak), mass 25 /
40 kg, centre of gravity 0.05 / 0.20 m high. The controller keeps its defaults (mu_prior 0.8, its own
h_cog model 0.12 m); the allocation knows the robot's mass, as a real robot's software would. Prints
per cell the mean over seeds: time to target and its ratio to that cell's physical bound, peak slip
after 50 ms, locked/spinning runs (|slip| >= 1), overshoot, max |lateral|, heading excursion; then the
worst cell of each figure.
"""

from __future__ import annotations

import argparse
import itertools
import math
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.api import Simulation, load_scenario, override  # noqa: E402
from cosim.bound import physical_bound  # noqa: E402

C1_FOR_PEAK_0_8 = 0.875


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--scenarios", default="sprint,wet-patch")
    args = ap.parse_args(argv)
    worst = {"lock": 0, "overshoot": 0.0, "lateral": 0.0, "heading": 0.0, "ratio": 0.0, "slip": 0.0}
    print(f"{'scenario':<10} {'peak mu':>7} {'m':>4} {'h_cog':>5}  {'to target':>11} {'x bound':>7} "
          f"{'peak slip':>9} {'lock':>4} {'overshoot':>9} {'max|lat|':>8} {'heading':>8}")
    for name in args.scenarios.split(","):
        for peak, m, h in itertools.product((0.4, 0.7, 1.0), (25.0, 40.0), (0.05, 0.20)):
            sets = [f"plant.mu.c1={C1_FOR_PEAK_0_8 * peak / 0.8:.4f}", f"plant.m={m}", f"plant.h_cog={h}",
                    'traction.method="wheel"', "traction.enabled=true"]
            sc = override(load_scenario(name), sets)
            bound = physical_bound(sc)
            runs = [Simulation(override(sc, [f"seed={k}", "duration=8"]), None).run()
                    for k in range(1, args.seeds + 1)]
            reached = [r.time_to_target_s for r in runs if r.time_to_target_s is not None]
            ttt = statistics.mean(reached) if reached else None
            lock = sum(r.peak_slip_after_50ms >= 1.0 for r in runs)
            mean = lambda f: statistics.mean(f(r) for r in runs)  # noqa: E731
            over, lat = mean(lambda r: r.overshoot_m), mean(lambda r: r.max_lateral_m)
            head, slip = math.degrees(mean(lambda r: r.heading_excursion_rad)), mean(lambda r: r.peak_slip_after_50ms)
            ratio = ttt / bound if ttt else math.inf
            for k, v in (("lock", lock), ("overshoot", over), ("lateral", lat), ("heading", head),
                         ("ratio", ratio), ("slip", slip)):
                worst[k] = max(worst[k], v)
            print(f"{name:<10} {peak:>7.1f} {m:>4.0f} {h:>5.2f}  "
                  f"{(f'{ttt:.3f} s' if ttt else '-') + f' {len(reached)}/{len(runs)}':>11} {ratio:>6.2f}x "
                  f"{slip:>9.3f} {lock:>4} {over * 100:>7.1f}cm {lat * 100:>6.1f}cm {head:>6.1f}deg", flush=True)
    print(f"worst: ratio {worst['ratio']:.2f}x, peak slip {worst['slip']:.3f}, locked runs {worst['lock']}, "
          f"overshoot {worst['overshoot'] * 100:.1f} cm, |lateral| {worst['lateral'] * 100:.1f} cm, "
          f"heading {worst['heading']:.1f} deg")
    return 0


if __name__ == "__main__":
    sys.exit(main())
