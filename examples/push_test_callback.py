"""A scenario built in code, stepped with a per-tick callback: an opponent pushes the robot while it
holds position, and the script records the largest position error and the wheel slip.

    .venv/bin/python examples/push_test_callback.py [--out DIR]
"""

import argparse
import math
from pathlib import Path

from cosim.api import Simulation, scenario_from_dict


def main(out_dir: Path) -> dict:
    sc = scenario_from_dict({
        "name": "push-test",
        "description": "hold position at the origin while a 60 N push acts from 0.5 s to 1.5 s",
        "duration": 2.0,
        "seed": 3,
        "events": [
            {"t": 0.0, "target": {"x": 0.0, "y": 0.0}},
            {"t": 0.5, "force": {"Fx": 60.0}},
            {"t": 1.5, "force": {"Fx": 0.0}},
        ],
    })
    worst = {"err": 0.0, "slip": 0.0}

    def on_tick(state):
        p = state.plant
        worst["err"] = max(worst["err"], math.hypot(p["x"], p["y"]))
        worst["slip"] = max(worst["slip"], *(abs(p[f"wheel[{i}].slip"]) for i in (1, 2, 3)))

    summary = Simulation(sc, out_dir / "push-test.mcap").run(on_tick=on_tick)
    print(summary.table())
    print(f"largest position error under the push: {worst['err'] * 1000:.1f} mm, "
          f"largest wheel slip {worst['slip']:.3f}")
    return {"summary": summary, **worst}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="logs", type=Path)
    main(ap.parse_args().out)
