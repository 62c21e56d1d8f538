"""Cost per 1 ms tick of the motion software: planner (with its traction controller), slip
detection and parking brake, on a realistic run: the ideal plant visits a series of random field
targets (some with final velocities) with a slip-error burst, 60 s simulated per mode.

    .venv/bin/python benchmarks/bench_motion.py [--seconds 60]
Prints median, 99th percentile and worst microseconds per tick for report and fixed mode.
"""

from __future__ import annotations

import argparse
import random
import statistics
import time

from cosim.motion.ideal_plant import IdealPlant
from cosim.motion.options import MotionOptions
from cosim.motion.parking_brake import parking_brake
from cosim.motion.planner import TrajectoryPlanner
from cosim.motion.traction import detect_slip


def run(mode: str, seconds: float, seed: int = 1) -> list[int]:
    opts = MotionOptions.from_mode(mode)
    planner = TrajectoryPlanner(opts.planner, opts.traction)
    plant = IdealPlant()
    rng = random.Random(seed)
    costs = []
    target = (0.0, 0.0, 0.0, 0.0)
    slip = (False, False)
    clock = time.perf_counter_ns
    for k in range(int(seconds * 1000)):
        if k % 3000 == 0:  # a new target every 3 s, on a 12 x 8 m field
            vf = (rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)) if rng.random() < 0.3 else (0.0, 0.0)
            target = (rng.uniform(-6, 6), rng.uniform(-4, 4), *vf)
        err = 0.5 if 10_000 <= k % 20_000 < 10_400 else 0.0  # a slip burst every 20 s
        t0 = clock()
        o = planner.step(*target, plant.x, plant.y, plant.vx, plant.vy, 2.0, 1.0, 2, slip)
        ax, ay = parking_brake(o.ax, o.ay, o.overshoot_x, o.overshoot_y)
        slip = (detect_slip(ax + err, ax), detect_slip(ay, ay))
        costs.append(clock() - t0)
        plant.step(ax, ay, 0.001)
    return costs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args()
    run("report", 0.01)   # load the compiled planner (cosim.jit) before timing: not a tick's cost
    for mode in ("report", "fixed"):
        c = sorted(run(mode, args.seconds))
        n = len(c)
        print(f"{mode:6s}: {n} ticks, median {statistics.median(c) / 1e3:6.1f} us, "
              f"p99 {c[int(0.99 * n)] / 1e3:6.1f} us, worst {c[-1] / 1e3:7.1f} us, "
              f"mean {sum(c) / n / 1e3:6.1f} us per tick (planner + traction + slip + parking brake)")


if __name__ == "__main__":
    main()
