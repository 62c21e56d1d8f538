"""Run the `sprint` scenario twice, with and without the traction controller, and compare.

    .venv/bin/python examples/sprint_with_and_without_traction_control.py [--out DIR]
"""

import argparse
from pathlib import Path

from cosim.api import Simulation, load_scenario, override


def main(out_dir: Path) -> dict:
    results = {}
    for label, sets in (("with TC", ["traction.enabled=true"]), ("without TC", ["traction.enabled=false"])):
        sc = override(load_scenario("sprint"), sets + ["duration=2.0"])
        results[label] = Simulation(sc, Path(out_dir) / f"sprint-{label.replace(' ', '-').lower()}.mcap").run()
    for label, s in results.items():
        print(f"{label:>11}: peak wheel slip {s.peak_wheel_slip:.3f}, lowest safety factor "
              f"{s.lowest_safety_factor:.2f}, final error {s.final_error_m * 1000:.0f} mm, "
              f"time to target {s.time_to_target_s}")
    return results


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="logs", type=Path)
    main(ap.parse_args().out)
