"""The physical bound (cosim/bound.py): the tyre peak, limits that hold, monotone in friction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.api import load_scenario, override
from cosim.bound import Robot, min_time, physical_bound


def test_mu_peak_is_the_maximum_of_the_burckhardt_curve():
    rb = Robot()
    lam = np.linspace(0.0, 1.0, 200001)
    mu = rb.c1 * (1 - np.exp(-rb.c2 * lam)) - rb.c3 * lam
    assert rb.mu_peak == pytest.approx(mu.max(), rel=1e-9)
    assert rb.mu_peak == pytest.approx(0.80, abs=0.005)      # design.md 7: peak 0.8


def test_short_move_is_friction_limited_and_between_the_constant_accel_times():
    rb = Robot(h_cog=0.0)                       # no load transfer: 0.5 mu g both ways along x
    a = 0.5 * rb.mu_peak * rb.g
    d = 0.2                                     # short: far from v_max and the motor's speed limit
    t = min_time(rb, d, (1.0, 0.0), v_max=3.0)
    assert t == pytest.approx(2.0 * math.sqrt(d / a), rel=2e-3)


def test_bound_respects_v_max_and_grows_on_a_slippery_floor():
    sc = load_scenario("sprint")
    t = physical_bound(sc)
    assert t > 5.0 / 3.0                                         # never faster than v_max all the way
    assert t == pytest.approx(2.42, rel=0.01)                    # the oracle on the FMUs: 2.42 s
    wet = physical_bound(override(sc, ["plant.mu.c1=0.5"]))
    assert wet > t
