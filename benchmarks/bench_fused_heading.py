"""The fused observer judged open loop (issue 17): how far its heading and velocity stray from the
truth while the robot drives the robustness grid's hardest moves, with the control on ground truth so
that the observer's errors do not feed back into the motion.

    .venv/bin/python benchmarks/bench_fused_heading.py [--cells A,B,...] [--set name=value ...]

Each cell (benchmarks/bench_traction_robustness.py's names) runs once with `estimator.kind = "truth"`;
the fused observer's inputs (encoder counts, vision frames, accelerometer, the last command's mu_used,
the measured motor currents) are recorded from its block, then replayed offline through
`observers.fused.FusedObserver` with today's parameters and with each `--set` variant
(`estimator.fused.<name>` values, e.g. `--set phiddot_std=0.5`). Prints per cell the largest and RMS
heading error (deg) and velocity error (m/s). Why open loop: in closed loop a heading error turns the
robot, which changes the slips, which changes the error; a parameter's effect on the estimate is lost
in that chaos (issue 17's -y cells: 2.7 s or 4.8 s to target for a few tenths of a degree).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import sys
import types
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import cosim.system.estimator_blocks as eb  # noqa: E402
from bench_traction_robustness import GRIDS, _scenario, cells  # noqa: E402
from cosim.master import Simulation  # noqa: E402
from cosim.config.scenario import apply_overrides, from_dict  # noqa: E402
from observers.fused import FusedObserver  # noqa: E402

CELLS = ("-y_none_c1-0.85", "-y_wet_c1-0.55", "45deg_none_c1-0.55", "45deg_loss-brake_c1-0.85",
         "+x_none_c1-0.55", "+y_none_c1-0.85", "-x_split_c1-0.7", "+x-turn180_none_c1-0.7")


def record(name: str) -> dict:
    """One truth-controlled run of a cell: the fused block's inputs per tick and the plant's truth."""
    sc = apply_overrides(from_dict(_scenario(*cells(GRIDS["main"])[name])), ['estimator.kind="truth"'])
    rec = {"inputs": [], "truth": [], "parts": None}
    step = eb.Fused.step

    def recording_step(block, t_ns, counts, frames, f, mu_used, current):
        if rec["parts"] is None:   # the block's compensator, allocation and parameters, as built
            rec["parts"] = (copy.deepcopy(block.comp), copy.deepcopy(block.alloc), block.observer.p)
        rec["inputs"].append((t_ns, tuple(counts), [(v.x, v.y, v.phi, v.t_taken_ns) for v in frames or ()],
                              tuple(f), tuple(mu_used), tuple(current)))
        return step(block, t_ns, counts, frames, f, mu_used, current)

    eb.Fused.step = recording_step
    try:
        Simulation(sc, None).run(on_tick=lambda ts: rec["truth"].append(
            (ts.plant["phi"], ts.plant["vx"], ts.plant["vy"])))
    finally:
        eb.Fused.step = step
    return rec


def replay(rec: dict, **params) -> tuple[float, float, float, float]:
    """The observer over the recorded inputs (as the Fused block steps it): heading error max and RMS
    (deg), velocity error max and RMS (m/s)."""
    comp, alloc, p = rec["parts"]
    obs, prev, est = FusedObserver(dataclasses.replace(p, **params)), None, []
    for t_ns, counts, frames, f, mu_used, current in rec["inputs"]:
        a = comp.compensate_one(f, prev.phidot, prev.phiddot) if prev is not None else comp.compensate_one(f, 0.0, 0.0)
        vision = [types.SimpleNamespace(x=x, y=y, phi=phi, t_taken_ns=t) for x, y, phi, t in frames]
        prev = obs.step(t_ns, counts, vision, a, mu_used, alloc.wheel_torques(current, obs._rim_f))
        est.append((prev.phi, prev.vx, prev.vy))
    e, t = np.array(est), np.array(rec["truth"][:len(est)])
    dphi = np.degrees(np.abs(np.angle(np.exp(1j * (e[:, 0] - t[:, 0])))))
    dv = np.hypot(e[:, 1] - t[:, 1], e[:, 2] - t[:, 2])
    return float(dphi.max()), float(np.sqrt(np.mean(dphi ** 2))), float(dv.max()), float(np.sqrt(np.mean(dv ** 2)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", default=",".join(CELLS))
    ap.add_argument("--set", action="append", default=[], dest="sets",
                    help="a variant: space-separated name=value of observers.fused.FusedParams")
    args = ap.parse_args(argv)
    variants = {"default": {}}
    for s in args.sets:
        variants[s] = {k: float(v) for k, v in (kv.split("=", 1) for kv in s.split())}
    recs = {name: record(name) for name in args.cells.split(",")}
    print(f"{'cell':28s}" + "".join(f"{v[:30]:>32s}" for v in variants))
    print(f"{'':28s}" + "   dphi max/rms deg  dv max/rms m/s" * len(variants))
    means = {v: [] for v in variants}
    for name, rec in recs.items():
        row = f"{name:28s}"
        for v, params in variants.items():
            m = replay(rec, **params)
            means[v].append(m)
            row += f"   {m[0]:6.2f} / {m[1]:4.2f}   {m[2]:.3f} / {m[3]:.3f}"
        print(row)
    print(f"{'mean':28s}" + "".join("   {:6.2f} / {:4.2f}   {:.3f} / {:.3f}".format(*np.mean(means[v], axis=0))
                                   for v in variants))
    return 0


if __name__ == "__main__":
    sys.exit(main())
