"""Tick cost of two checkouts of this project side by side (e.g. before and after a refactor of the
master): the same scenarios, with and without the log, interleaved A, B, A, B... so that load from
other users of the machine hits both alike; prints the median and the minimum us per tick of each
and their differences (the minimum is the least disturbed by other load).

    .venv/bin/python benchmarks/bench_tick_cost.py CHECKOUT_A [CHECKOUT_B] [--repeat 5] [--duration 3]

CPU time of the run (process_time), not wall time: less hit by other processes on a shared machine.
Both run with this checkout's FMUs and virtual environment; OTHER_CHECKOUT only supplies the Python
package `cosim` (and `observers`).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHILD = r"""
import json, sys, tempfile, time
from pathlib import Path
from cosim.api import Simulation, load_scenario, override
from cosim.fmu.build import ensure_fmus
fmus = {k: Path(v) for k, v in json.loads(sys.argv[1]).items()}
name, dur, log = sys.argv[2], float(sys.argv[3]), sys.argv[4] == "log"
sc = override(load_scenario(name), [f"duration={dur}"])
with tempfile.TemporaryDirectory() as tmp:
    sim = Simulation(sc, Path(tmp) / "r.mcap" if log else None, fmu_paths=fmus)
    t0 = time.process_time(); s = sim.run(); wall = time.process_time() - t0
print(json.dumps({"us": wall / sim.k * 1e6}))
"""


def tick_us(tree: Path, fmus: dict, name: str, dur: float, log: bool) -> float:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, "-c", CHILD, json.dumps({k: str(v) for k, v in fmus.items()}), name,
                          str(dur), "log" if log else "nolog"], env=env, cwd=tree, capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])["us"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("other", type=Path, help="checkout A")
    ap.add_argument("this", type=Path, nargs="?", default=ROOT, help="checkout B (default: this one)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--duration", type=float, default=3.0)
    ap.add_argument("--scenarios", nargs="*", default=["wet-patch", "x-move"])
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from cosim.fmu.build import ensure_fmus

    fmus = ensure_fmus()
    print(f"us per tick (CPU), median and minimum of {args.repeat} (A = {args.other}, B = {args.this}); "
          f"load average {os.getloadavg()[0]:.2f}")
    for name in args.scenarios:
        for log in (False, True):
            a, b = [], []
            for _ in range(args.repeat):
                a.append(tick_us(args.other, fmus, name, args.duration, log))
                b.append(tick_us(args.this, fmus, name, args.duration, log))
            ma, mb = statistics.median(a), statistics.median(b)
            print(f"  {name:10s} {'log' if log else 'no log':6s}  median A {ma:6.1f}  B {mb:6.1f}  B-A {mb - ma:+6.1f} us"
                  f"   min A {min(a):6.1f}  B {min(b):6.1f}  B-A {min(b) - min(a):+6.1f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main())
