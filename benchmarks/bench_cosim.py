"""Speed of the closed-loop co-simulation, measured side by side in one run:

  full     the default scenario (wet-patch) through `Simulation`, every signal logged to MCAP
  nolog    the same run without a log
  fmus     the bare cost of stepping the four FMUs alone (3 DCMotor + TurtlePlant through
           cosim.fmu.FmuInstance): per tick one batched get, set, do_step (and get) per FMU from
           Python (`step_with`, the master's path before issue 18 and its NUMBA_DISABLE_JIT=1 path),
           with constant motor voltages and the wheel speeds passed through the connections
  fmus-c   the same through the master's compiled FMU groups (cosim.fmu.compiled: the plant's get,
           then one compiled call for the three motors and one for the plant): the FMUs' own cost
           plus three calls from Python a tick

and the ratios (what the master's Python - sensors, observer, motion stack, controller - and the
logging cost on top of the FMUs). Real-time factor = simulated time / wall time.

    .venv/bin/python benchmarks/bench_cosim.py [--duration 3] [--repeat 3] [--scenario wet-patch] [--clock cpu]
    .venv/bin/python benchmarks/bench_cosim.py --minutes [N]     # memory check, default 10 min

The three measurements are interleaved (full, nolog, fmus, full, ...) and the median of `repeat`
is printed, so that load from other users of the machine hits them alike. `--minutes N` runs N
simulated minutes of wet-patch (the scenario's events, then holding the target) with logging to a
temporary file and prints the process RSS at intervals: it should stay flat.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.api import Simulation, load_scenario, override  # noqa: E402
from cosim.fmu.build import ensure_fmus  # noqa: E402
from cosim.fmu import FmuInstance  # noqa: E402
from cosim.system.fmu_blocks import MOTOR_INPUTS, MOTOR_OUTPUTS, PLANT_INPUTS, PLANT_OUTPUTS  # noqa: E402

SCENARIO = "wet-patch"
H = 1e-3
#: The clock of the side-by-side figures: wall time, or with --clock cpu this process's CPU time (on a
#: machine shared with other jobs, closer to what a quiet machine's wall clock would show).
CLOCK = time.perf_counter


def run_master(duration: float, log_dir: Path | None) -> tuple[float, int]:
    """Wall time and ticks of one run of the scenario (with a log if log_dir)."""
    sc = override(load_scenario(SCENARIO), [f"duration={duration}"])
    sim = Simulation(sc, log_dir / f"{SCENARIO}.mcap" if log_dir else None)
    t0 = CLOCK()
    summary = sim.run()
    wall = CLOCK() - t0
    if summary.error:
        raise SystemExit(f"bench_cosim: the run failed: {summary.error}")
    return wall, sim.k


def run_fmus(duration: float, paths: dict) -> tuple[float, int]:
    """Wall time and ticks of stepping the four FMUs alone, as the master exchanges their values."""
    plant = FmuInstance(paths["TurtlePlant"], "plant")
    motors = [FmuInstance(paths["DCMotor"], f"motor{i}") for i in (1, 2, 3)]
    try:
        p_out, p_in = plant.vrs(PLANT_OUTPUTS), plant.vrs(PLANT_INPUTS)
        m_in = [m.vrs(MOTOR_INPUTS) for m in motors]
        m_out = [m.vrs(MOTOR_OUTPUTS) for m in motors]
        for f in (plant, *motors):
            f.initialize()
        U = (2.0, -2.0, 0.5)           # constant voltages: the robot drives and turns slowly
        n = round(duration * 1000)
        i_w = PLANT_OUTPUTS.index("wheel[1].w")
        t0 = CLOCK()
        for k in range(n):
            out = plant.get(p_out)
            t = k * H
            tau = []
            for i, m in enumerate(motors):   # set, doStep, get: one method, as the master's Motors block
                tau.append(m.step_with(m_in[i], [U[i], out[i_w + i]], t, H, m_out[i])[0])
            plant.step_with(p_in, [tau[0], tau[1], tau[2], 1.0, 1.0, 1.0, 0.0, 0.0, 0.0], t, H)
        return CLOCK() - t0, n
    finally:
        for f in (plant, *motors):
            f.free()


def run_fmus_compiled(duration: float, paths: dict) -> tuple[float, int]:
    """As run_fmus, through the compiled groups the master's FMU blocks step (cosim.fmu.compiled)."""
    from cosim.system.fmu_blocks import FmuNetwork

    net = FmuNetwork(paths, {}, {})
    try:
        net.instantiate()
        net.initialize()
        if net.motor_group is None:
            raise SystemExit("bench_cosim: the compiled FMU groups are not available (NUMBA_DISABLE_JIT=1?)")
        io, m_in, p_in = net.io, net._m_in, net._p_in
        U = (2.0, -2.0, 0.5)
        n = round(duration * 1000)
        t0 = CLOCK()
        for k in range(n):
            net.read_plant()
            t = k * H
            io[m_in[0]], io[m_in[1]], io[m_in[2]] = U
            net.motor_group.step(t, H)
            io[p_in + 3:p_in + 9] = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0]
            net.plant_group.step(t, H)
        return CLOCK() - t0, n
    finally:
        net.free()


def side_by_side(duration: float, repeat: int) -> None:
    paths = ensure_fmus()
    cases = ("full", "nolog", "fmus", "fmus-c")
    us: dict[str, list[float]] = {c: [] for c in cases}
    run_master(0.2, None)  # warm-up: imports, FMU extraction, controller design caches
    run_fmus_compiled(0.05, paths)
    with tempfile.TemporaryDirectory(prefix="bench-cosim-") as tmp:
        for _ in range(repeat):
            for case in cases:
                if case == "full":
                    wall, n = run_master(duration, Path(tmp))
                elif case == "nolog":
                    wall, n = run_master(duration, None)
                elif case == "fmus-c":
                    wall, n = run_fmus_compiled(duration, paths)
                else:
                    wall, n = run_fmus(duration, paths)
                us[case].append(wall / n * 1e6)
        log_size = (Path(tmp) / f"{SCENARIO}.mcap").stat().st_size
    med = {c: statistics.median(v) for c, v in us.items()}
    labels = {"full": f"{SCENARIO}, full MCAP logging", "nolog": f"{SCENARIO}, no log",
              "fmus": "4 FMUs alone (3 DCMotor + TurtlePlant)",
              "fmus-c": "4 FMUs alone, compiled groups"}
    print(f"bench_cosim: {duration:g} s simulated per run, median of {repeat} interleaved runs "
          f"(python {sys.version.split()[0]}, {os.cpu_count()} cpus, "
          f"{'CPU time' if CLOCK is time.process_time else 'wall time'})")
    print(f"  {'case':<42} {'us/tick':>9} {'real-time factor':>17}  {'spread (min..max us)':>22}")
    for c in cases:
        print(f"  {labels[c]:<42} {med[c]:9.1f} {1000.0 / med[c]:16.1f}x  "
              f"{min(us[c]):9.1f} .. {max(us[c]):7.1f}")
    print("  ratios:")
    print(f"    full / fmus   {med['full'] / med['fmus']:5.2f}   (whole loop vs stepping the FMUs)")
    print(f"    nolog / fmus  {med['nolog'] / med['fmus']:5.2f}   (master's Python without logging)")
    print(f"    full / fmus-c {med['full'] / med['fmus-c']:5.2f}   nolog / fmus-c {med['nolog'] / med['fmus-c']:5.2f}"
          f"   (against the FMUs' own cost through the compiled groups; fmus-c / fmus "
          f"{med['fmus-c'] / med['fmus']:.2f})")
    print(f"    full / nolog  {med['full'] / med['nolog']:5.2f}   (logging: {med['full'] - med['nolog']:.1f} us/tick, "
          f"{log_size / duration / 1e6:.2f} MB per simulated s)")
    print(f"    master overhead on top of the FMUs: {med['nolog'] - med['fmus']:.1f} us/tick; "
          f"logging {med['full'] - med['nolog']:.1f} us/tick")
    for case, target in (("full", 15.0), ("nolog", 25.0)):   # issue 11's targets
        rtf = 1000.0 / med[case]
        verdict = "meets" if rtf >= target else "MISSES"
        print(f"  {labels[case]}: {rtf:.1f}x real time ({verdict} the >= {target:g}x target)")


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def memory_check(minutes: float) -> None:
    sc = override(load_scenario(SCENARIO), [f"duration={minutes * 60}"])
    with tempfile.TemporaryDirectory(prefix="bench-cosim-mem-") as tmp:
        path = Path(tmp) / f"{SCENARIO}-{minutes:g}min.mcap"
        sim = Simulation(sc, path)
        sim.start()
        n = sim.n_ticks
        every = max(1000, n // 20)
        print(f"bench_cosim --minutes {minutes:g}: {SCENARIO} for {minutes * 60:g} s simulated, "
              f"logging to {path.name}")
        print(f"  {'simulated':>10} {'RSS MB':>8} {'log MB':>8} {'wall s':>7}")
        t0 = time.perf_counter()
        rss = []
        try:
            for k in range(1, n + 1):
                sim.step()
                if k % every == 0 or k == n:
                    rss.append(_rss_mb())
                    print(f"  {k / 1000:9.0f}s {rss[-1]:8.1f} {path.stat().st_size / 1e6:8.1f} "
                          f"{time.perf_counter() - t0:7.1f}", flush=True)
        finally:
            summary = sim.finish()
        size = path.stat().st_size
    wall = time.perf_counter() - t0
    first = rss[1] if len(rss) > 1 else rss[0]   # after the first interval: warmed up
    print(f"  RSS from {first:.1f} MB (after {2 * every / 1000:g} s) to {rss[-1]:.1f} MB at the end: "
          f"{rss[-1] - first:+.1f} MB while writing {size / 1e6:.0f} MB of log; "
          f"real-time factor {n / 1000 / wall:.1f}x; {'completed' if summary.completed else summary.error}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=3.0, help="simulated seconds per run (default 3)")
    ap.add_argument("--repeat", type=int, default=3, help="interleaved repeats (default 3)")
    ap.add_argument("--scenario", default="wet-patch", help="built-in scenario (default wet-patch)")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="wall time (default) or this process's CPU time (a shared machine)")
    ap.add_argument("--minutes", type=float, nargs="?", const=10.0, default=None,
                    help="memory check instead: run N simulated minutes (default 10) and print RSS")
    args = ap.parse_args(argv)
    global SCENARIO, CLOCK
    SCENARIO = args.scenario
    CLOCK = time.process_time if args.clock == "cpu" else time.perf_counter
    if args.minutes is not None:
        if not args.minutes > 0:
            ap.error("--minutes: expected a positive number")
        memory_check(args.minutes)
    else:
        if not (args.duration > 0 and args.repeat >= 1):
            ap.error("--duration must be > 0 and --repeat >= 1")
        side_by_side(args.duration, args.repeat)
    return 0


if __name__ == "__main__":
    sys.exit(main())
