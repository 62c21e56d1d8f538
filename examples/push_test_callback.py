"""A scenario built in code, stepped with a per-tick callback: an opponent pushes the robot while it
holds position, and the script records the largest position error before, during and after the push,
and the largest wheel slip.

    .venv/bin/python examples/push_test_callback.py [--out DIR]
"""

import argparse
import math
from pathlib import Path

from cosim.api import Simulation, scenario_from_dict

PUSH_START_S, PUSH_END_S, PUSH_N = 0.5, 1.0, 100.0


def main(out_dir: Path) -> dict:
    sc = scenario_from_dict({
        "name": "push-test",
        "description": f"hold position at the origin while a {PUSH_N:g} N push acts from "
                       f"{PUSH_START_S:g} s to {PUSH_END_S:g} s",
        "duration": 2.0,
        "seed": 3,
        "events": [
            {"t": 0.0, "target": {"x": 0.0, "y": 0.0}},
            {"t": PUSH_START_S, "force": {"Fx": PUSH_N}},
            {"t": PUSH_END_S, "force": {"Fx": 0.0}},
        ],
    })
    err = {"before": 0.0, "during": 0.0, "after": 0.0}
    slip = {"before": 0.0, "during": 0.0, "after": 0.0}
    start_ns, end_ns = round(PUSH_START_S * 1e9), round(PUSH_END_S * 1e9)

    def on_tick(state):
        p = state.plant
        phase = "before" if state.t_ns < start_ns else "during" if state.t_ns < end_ns else "after"
        err[phase] = max(err[phase], math.hypot(p["x"], p["y"]))
        slip[phase] = max(slip[phase], *(abs(p[f"wheel[{i}].slip"]) for i in (1, 2, 3)))

    summary = Simulation(sc, Path(out_dir) / "push-test.mcap").run(on_tick=on_tick)
    print(summary.table())
    for phase in err:
        print(f"{phase:>6} the push: largest position error {err[phase] * 1000:6.1f} mm, "
              f"largest wheel slip {slip[phase]:.3f}")
    return {"summary": summary, "err": max(err.values()), "slip": max(slip.values()),
            "err_by_phase": err, "slip_by_phase": slip}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="logs", type=Path)
    main(ap.parse_args().out)
