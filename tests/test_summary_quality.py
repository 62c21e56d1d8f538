"""The Summary's motion-quality metrics (cosim/analysis/quality.py), recomputed independently with numpy from
the run's own MCAP log (/plant/truth, /planner, /phimaker): the sweep table's columns rest on them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.api import Simulation, scenario_from_dict
from cosim.logging.reader import read_topics_arrays


def test_summary_quality_matches_the_log(tmp_path, fmus):
    # A short, hard stop: 0.3 m at a_max 6, no traction control, so the robot overshoots.
    sc = scenario_from_dict({"name": "hard-stop", "duration": 1.0, "seed": 3,
                             "robot": {"phi0": 0.2},
                             "planner": {"mode": "fixed", "a_max": 6.0, "v_max": 3.0},
                             "events": [{"t": 0.0, "target": {"x": 0.3, "y": 0.1}}]})
    log = tmp_path / "run.mcap"
    s = Simulation(sc, log).run()
    assert s.error is None and s.completed
    cols = read_topics_arrays(log, ["/plant/truth", "/planner", "/phimaker"])
    tr, pl, ph = cols["/plant/truth"], cols["/planner"], cols["/phimaker"]
    assert np.all(pl["target_x"] == 0.3)   # the event is due at the first tick
    x, y, phi = tr["x"], tr["y"], tr["phi"]
    u = np.array([0.3, 0.1]) / math.hypot(0.3, 0.1)
    overshoot = max(0.0, float(np.max((x - 0.3) * u[0] + (y - 0.1) * u[1])))
    lateral = float(np.max(np.abs(x * u[1] - y * u[0])))
    heading = float(np.max(np.abs(np.remainder(phi - ph["phi_ref"] + np.pi, 2 * np.pi) - np.pi)))
    assert s.overshoot_m > 0.005   # the point of the scenario
    assert s.overshoot_m == pytest.approx(overshoot, rel=1e-9, abs=1e-12)
    assert s.max_lateral_m == pytest.approx(lateral, rel=1e-9, abs=1e-12)
    assert s.heading_excursion_rad == pytest.approx(heading, rel=1e-9, abs=1e-12)
