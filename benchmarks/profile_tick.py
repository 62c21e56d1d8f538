"""Where a tick goes: each block the master calls, timed with perf_counter_ns around its calls.

    .venv/bin/python benchmarks/profile_tick.py [SCENARIO] [--log] [--duration 2] [--repeat 3] [--clock cpu]

Wraps the blocks' steps (the names the system's compiled tick calls), the observers and the log's
calls on one `Simulation` (nothing is changed) and prints us per tick, the best of `repeat` runs per
item (a shared machine). Indented items are inside the one
above; "master's own code" is the step's total minus its timed top-level parts. Each timed call
costs ~0.3 us of overhead, so the items read a little high. Written for issue 11 (SPEED-NOTES.md).
--clock cpu times with this thread's CPU clock (thread_time_ns) instead of perf_counter_ns: on a
machine shared with other jobs, the time the process was not running is not counted.
"""

from __future__ import annotations

import argparse
import collections
import sys
import tempfile
from pathlib import Path
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.api import Simulation, load_scenario, override  # noqa: E402

acc: collections.Counter = collections.Counter()
now = time.perf_counter_ns


def _timed(f, label: str):
    def timed(*a, **k):
        t = now()
        r = f(*a, **k)
        acc[label] += now() - t
        return r
    return timed


def _wrap(obj, attr: str, label: str) -> None:
    setattr(obj, attr, _timed(getattr(obj, attr), label))


def _instrument(sim: Simulation) -> None:
    """Every block's step (the names the system's compiled tick calls: S_<block>), the log's
    messages, the observers, the plant's read and the manipulators."""
    env = sim.system._env
    for name in [n for n in env if n.startswith("S_")]:
        block = name[2:]
        fmu = next(r.fmu for r in sim.system.rows if r.name == block)
        _wrap_env(env, name, f"{'fmu: ' if fmu else ''}{block}.step")
    start = sim.start

    def started():
        start()
        _wrap(sim.blocks["plant"], "read", "fmu: plant.read (outputs at t_k)")
        for obs in sim.observers:
            _wrap(obs, "observe", f"observer: {type(obs).__name__}")
        if sim.log and getattr(sim.run_log, "_fast", False):   # the per-tick writer (issue 18)
            _wrap(sim.run_log, "_write_tick", "  JSON topics: payloads, encode, SDK log")
            _wrap(sim.run_log, "_tf_bytes", "  /tf: encode (x2)")
            _wrap(sim.log, "write_scene", "  McapLog.write_scene")
        elif sim.log:
            _wrap(sim.run_log, "messages", "  messages (compiled from the topics)")
            _wrap(sim.log, "write", "  McapLog.write (JSON topics)")
            _wrap(sim.log, "write_tf", "  McapLog.write_tf")
            _wrap(sim.log, "write_scene", "  McapLog.write_scene")

    sim.start = started
    _wrap(sim.manipulators, "apply_due", "manipulators.apply_due")
    _wrap(sim, "step", "TOTAL step()")


def _wrap_env(env: dict, name: str, label: str) -> None:
    env[name] = _timed(env[name], label)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default="wet-patch")
    ap.add_argument("--log", action="store_true", help="with the full MCAP log")
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="perf_counter (default) or this thread's CPU time (a shared machine)")
    args = ap.parse_args(argv)
    global now
    now = time.thread_time_ns if args.clock == "cpu" else time.perf_counter_ns
    best: dict | None = None
    with tempfile.TemporaryDirectory(prefix="profile-tick-") as tmp:
        Simulation(override(load_scenario(args.scenario), ["duration=0.2"]), None).run()   # warm-up
        for _ in range(args.repeat):
            acc.clear()
            sim = Simulation(override(load_scenario(args.scenario), [f"duration={args.duration}"]),
                             Path(tmp) / "run.mcap" if args.log else None)
            _instrument(sim)
            sim.run()
            n = sim.k
            per = {k: v / n / 1e3 for k, v in acc.items()}
            best = per if best is None else {k: min(v, per.get(k, v)) for k, v in best.items()}
    total = best.pop("TOTAL step()")
    print(f"profile_tick: {args.scenario}, {'full log' if args.log else 'no log'}, {args.duration:g} s, "
          f"best of {args.repeat}, us/tick ({'thread CPU time' if args.clock == 'cpu' else 'wall time'})")
    top = 0.0
    for k, v in sorted(best.items(), key=lambda kv: -kv[1]):
        if not k.startswith(" "):
            top += v
        print(f"  {k:<42} {v:7.1f}")
    print(f"  {'master own code (total - timed parts)':<42} {total - top:7.1f}")
    print(f"  {'TOTAL step()':<42} {total:7.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
