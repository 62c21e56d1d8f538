"""What the wheel traction method costs per 1 ms tick (issue 8: <= 15 us more than before).

    .venv/bin/python benchmarks/bench_traction_cost.py [--repeats 3]

Side by side in one process, interleaved, no log: the sprint (3 s) with traction.method = "fixed"
(the report's safety factor, today's default) and "wheel". The fused observer runs in both (it is
logged on /fused in every run), so the difference is the wheel method's own work (slip control,
force-limited allocation, friction-aware planning); the fused observer's own cost is timed on its
own, on the inputs of a recorded run, and added: wheel - fixed + fused = the cost over the code
before the wheel method existed.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.api import Simulation, load_scenario, override  # noqa: E402


def tick_us(method: str, log: bool = False) -> float:
    import tempfile

    sc = override(load_scenario("sprint"), [f'traction.method="{method}"', "duration=3"])
    with tempfile.TemporaryDirectory() as tmp:
        s = Simulation(sc, Path(tmp) / "run.mcap" if log else None).run()
    return s.wall_time_s / (s.sim_time_s * 1000.0) * 1e6


def fused_us() -> float:
    """The fused observer alone on 3000 recorded ticks of a sprint."""
    sim = Simulation(override(load_scenario("sprint"), ["duration=3"]), None)
    rec = []

    def grab(state):
        b = sim.blocks
        rec.append((state.t_ns, list(b["encoders"].counts), tuple(b["fused"].a_local[:2]),
                    tuple(sim.wheel_tc.mu_used)))
    sim.run(on_tick=grab)
    from observers.fused import FusedObserver, FusedParams

    obs = FusedObserver(FusedParams())
    tau = (0.5, -1.0, 0.5)
    t0 = time.perf_counter()
    for t_ns, counts, acc, mu in rec:
        obs.step(t_ns, counts, (), acc, mu, tau)
    return (time.perf_counter() - t0) / len(rec) * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    t = {k: [] for k in ("fixed", "wheel", "fixed log", "wheel log", "fused")}
    for _ in range(args.repeats):
        for m in ("fixed", "wheel"):
            t[m].append(tick_us(m))
            t[m + " log"].append(tick_us(m, log=True))
        t["fused"].append(fused_us())
    med = {k: statistics.median(v) for k, v in t.items()}
    o = med["fused"]
    print(f"per 1 ms tick (median of {args.repeats}, sprint 3 s; the fused observer alone: {o:.1f} us, in every run):")
    for log in ("", " log"):
        f, w = med["fixed" + log], med["wheel" + log]
        print(f"  {'with the MCAP log' if log else 'no log':18s} fixed {f:6.1f} us, wheel {w:6.1f} us: wheel - fixed "
              f"{w - f:+.1f} us, over the code before the wheel method {w - f + o:+.1f} us")
    print("  (without a log the wheel method does not run the wheel-only observer: nothing would see it)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
