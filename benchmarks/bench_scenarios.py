"""Quality and speed figures of every built-in scenario, closed loop on the real FMUs.

    .venv/bin/python benchmarks/bench_scenarios.py [--no-log] [--seeds N] [NAME[:key=value,...] ...]

Prints, per run: time to target, final position error, peak wheel slip, lowest safety factor, and the
real-time factor (with full MCAP logging to a temporary folder unless --no-log). With no names it runs
every built-in scenario, and sprint / wet-patch / push also without the traction controller. With
--seeds N each run is repeated with seeds 1..N (sensor noise differs) and the table shows the mean
(time to target over the runs that reached it, "k/N" how many did) and, for slip, the mean of the peaks:
one seed's comparison of two controllers can be noise.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.api import Simulation, builtin_names, load_scenario, override  # noqa: E402


def default_runs() -> list[str]:
    runs = list(builtin_names())
    for name in ("sprint", "wet-patch", "push"):
        if name in runs:
            runs.insert(runs.index(name) + 1, f"{name}:traction.enabled=false")
    return runs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="*", help="NAME or NAME:key=value,key=value")
    ap.add_argument("--no-log", action="store_true", help="run without MCAP logging")
    ap.add_argument("--seeds", type=int, default=0, help="repeat each run with seeds 1..N, print means")
    args = ap.parse_args(argv)
    runs = args.runs or default_runs()
    print(f"{'run':<42} {'to target':>14} {'final err':>10} {'peak slip':>9} {'min sf':>6} {'RTF':>6}")
    with tempfile.TemporaryDirectory() as tmp:
        for i, run in enumerate(runs):
            name, _, sets = run.partition(":")
            base = [s for s in sets.split(",") if s]
            seeds = [f"seed={k}" for k in range(1, args.seeds + 1)] or [None]
            results = []
            for j, seed in enumerate(seeds):
                sc = override(load_scenario(name), base + ([seed] if seed else []))
                log = None if args.no_log else Path(tmp) / f"{i}-{j}.mcap"
                results.append(Simulation(sc, log).run())
            reached = [r.time_to_target_s for r in results if r.time_to_target_s is not None]
            n = len(results)
            ttt = "-" if not reached else f"{statistics.mean(reached):.3f} s"
            if n > 1:
                ttt += f" {len(reached)}/{n}"
            errors = "; ".join(sorted({r.error for r in results if r.error}))
            print(f"{run:<42} {ttt:>14} {statistics.mean(r.final_error_m for r in results) * 1000:>7.1f} mm "
                  f"{statistics.mean(r.peak_wheel_slip for r in results):>9.3f} "
                  f"{min(r.lowest_safety_factor for r in results):>6.2f} "
                  f"{statistics.mean(r.real_time_factor for r in results):>5.1f}x" + (f"  ERROR {errors}" if errors else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
