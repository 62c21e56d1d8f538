"""Sweep scaling: the same 40 runs (x-move, 1 s simulated, 4 values of planner.a_max x 10 seeds,
no logs) on a local pool of 1 and of 2 workers; throughput (runs per second of wall time) and its
ratio. The pools are made (workers forked) before the clock starts; the spec is validated once.

    .venv/bin/python benchmarks/bench_sweep.py [--runs 40] [--duration 1.0] [--workers 1,2]

On a shared machine the ratio says as much about the other load as about the sweep: the script
prints the load average, the workers' CPU time per run (the same for 1 and 2 workers if running in
parallel costs nothing extra) and how many cores the workers actually obtained (CPU / wall).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def _children_cpu() -> float:
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=40, help="runs per measurement (a multiple of 4)")
    ap.add_argument("--duration", type=float, default=1.0, help="simulated seconds per run")
    ap.add_argument("--workers", default="1,2", help="comma-separated pool sizes")
    a = ap.parse_args(argv)

    from cosim.sweep import LocalPool, expand, run_sweep
    from cosim.sweep.spec import parse

    seeds = max(1, a.runs // 4)
    spec = parse({"sweep": {"scenarios": ["x-move"], "seeds": seeds, "duration": a.duration,
                            "name": "bench"},
                  "params": {"planner.a_max": {"list": [0.5, 1.0, 1.5, 2.0]}}}, Path.cwd(), "bench")
    runs = expand(spec)
    print(f"bench_sweep: {len(runs)} runs of x-move, {a.duration:g} s simulated each; "
          f"{os.cpu_count()} cores; load average {os.getloadavg()[0]:.2f}")
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for w in [int(x) for x in a.workers.split(",")]:
            pool = LocalPool(w)
            c0 = _children_cpu()
            try:
                t0 = time.perf_counter()
                r = run_sweep(spec, runs, Path(tmp) / f"w{w}.parquet", pool)
                wall = time.perf_counter() - t0
            finally:
                pool.close()          # the workers exit: their CPU time is counted from here
            cpu = _children_cpu() - c0
            assert r.ran == len(runs) and r.errors == 0, r
            results[w] = len(runs) / wall
            print(f"  {w} worker{'s' * (w != 1)}: {wall:6.2f} s wall, {results[w]:5.2f} runs/s; workers' CPU "
                  f"{cpu / len(runs):5.3f} s per run, {cpu / wall:4.2f} cores obtained")
    base = min(results)
    for w, thr in results.items():
        if w != base:
            print(f"  throughput ratio {w} vs {base} worker(s): {thr / results[base]:.2f}")
    print(f"  load average after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
