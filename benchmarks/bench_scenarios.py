"""Quality and speed figures of every built-in scenario, closed loop on the real FMUs.

    .venv/bin/python benchmarks/bench_scenarios.py [--no-log] [NAME[:key=value,...] ...]

Prints, per run: time to target, final position error, peak wheel slip, lowest safety factor, and the
real-time factor (with full MCAP logging to a temporary folder unless --no-log). With no names it runs
every built-in scenario, and sprint / wet-patch / push also without the traction controller.
"""

from __future__ import annotations

import argparse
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
    args = ap.parse_args(argv)
    runs = args.runs or default_runs()
    print(f"{'run':<42} {'to target':>10} {'final err':>10} {'peak slip':>9} {'min sf':>6} {'RTF':>6}")
    with tempfile.TemporaryDirectory() as tmp:
        for i, run in enumerate(runs):
            name, _, sets = run.partition(":")
            sc = override(load_scenario(name), [s for s in sets.split(",") if s])
            log = None if args.no_log else Path(tmp) / f"{i}.mcap"
            s = Simulation(sc, log).run()
            ttt = "-" if s.time_to_target_s is None else f"{s.time_to_target_s:.3f} s"
            print(f"{run:<42} {ttt:>10} {s.final_error_m * 1000:>7.1f} mm {s.peak_wheel_slip:>9.3f} "
                  f"{s.lowest_safety_factor:>6.2f} {s.real_time_factor:>5.1f}x" + (f"  ERROR {s.error}" if s.error else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
