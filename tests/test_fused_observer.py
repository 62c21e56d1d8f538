"""The fused observer (observers/fused.py) on synthetic sensors: it follows the body, not a spinning
wheel; its slip is the wheel's slip; bad options are named."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.errors import CosimError
from cosim.motion.kinematics import t_in_matrix
from observers.fused import FusedObserver, FusedParams

DT = 1e-3
Q = 24000 / (2 * math.pi)   # counts per rad


def drive(spin_from: float | None = None, spin_rate: float = 40.0, n: int = 1500, seed: int = 3):
    """A body accelerating along x at 2 m/s^2, heading 0; wheel 2 (drive direction +x) spins up from
    `spin_from` s, its rim gaining `spin_rate` m/s^2 over the ground. Returns truth and estimates."""
    rng = np.random.default_rng(seed)
    M = t_in_matrix((0.2, 0.2, 0.2))
    obs = FusedObserver(FusedParams())
    angle = np.zeros(3)
    v, extra = 0.0, 0.0
    out = []
    for k in range(n):
        t = k * DT
        a = 2.0
        if k > 0:
            v_prev = v
            v = v_prev + a * DT
            if spin_from is not None and t >= spin_from:
                extra += spin_rate * DT
            rim = M @ np.array([0.5 * (v + v_prev), 0.0, 0.0])
            rim[1] += extra
            angle += rim * DT / 0.05
        counts = [math.floor(x * Q) for x in angle]
        acc = (a + rng.normal(0, 0.05), rng.normal(0, 0.05))
        est = obs.step(k * 1_000_000, counts, (), acc)
        out.append((t, v, extra, est))
    return out


def test_no_slip_velocity_and_slip_are_right():
    run = drive(None)
    errs = [abs(e.vx - v) for t, v, _, e in run[200:]]
    assert max(errs) < 0.01
    t, v, _, e = run[-1]
    assert not any(e.gated)
    assert max(abs(s) for s in e.slip) < 0.02


def test_a_spinning_wheel_is_gated_and_its_slip_is_seen():
    run = drive(spin_from=0.5)
    t, v, extra, e = run[-1]
    assert extra > 0.9                               # the rim runs ~1 m/s faster than the ground
    assert e.gated[1] and not e.gated[0] and not e.gated[2]
    assert abs(e.vx - v) < 0.02                      # the estimate follows the body, not the wheel
    true_slip = extra / (v + extra)
    assert e.slip[1] == pytest.approx(true_slip, abs=0.03)
    # the first ticks of the spin-up are seen within a few ms
    first = next(tt for tt, _, _, ee in run if ee.gated[1])
    assert 0.5 <= first < 0.52


@pytest.mark.parametrize("opt, value, text", [
    ("gate_sigma", 0.0, "fused.gate_sigma: must be > 0"),
    ("vision_gain", 2.0, "fused.vision_gain: must be in (0, 1]"),
    ("rejoin_ticks", 1.5, "fused.rejoin_ticks: expected an integer"),
    ("R", (0.2, -0.1, 0.2), "fused.R"),
    ("slip_per_mu", "x", "fused.slip_per_mu: expected a number"),
])
def test_bad_options_are_named(opt, value, text):
    with pytest.raises(CosimError, match=text.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        FusedParams(**{opt: value})
