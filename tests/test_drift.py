"""Drift control (cosim.system.control_blocks.Drift): the reference follows the planner while the
robot tracks it and is pulled back beyond the dead band; while the wheel method's limiter holds the
command back the dead band is the smaller `limited_deadband_m` (issue 17: a reference left 2 cm
ahead is Kp x 2 cm ~ 20 m/s^2 of feedback, which outweighs the braking feed-forward)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from cosim.config.fields import read
from cosim.errors import CosimError
from cosim.system.control_blocks import Drift, DriftConfig


def estimate(x: float, vx: float = 0.0):
    return SimpleNamespace(x=x, y=0.0, phi=0.0, vx=vx, vy=0.0, phidot=0.0, offset=(0.0, 0.0, 0.0))


def run(limited: bool, lag_m: float, ticks: int = 200) -> float:
    """The reference starts lag_m ahead of a robot standing still; its lead after `ticks` ticks."""
    d = Drift(DriftConfig(), (lag_m, 0.0, 0.0), 1e-3)
    for k in range(ticks):
        d.step(k * 1_000_000, estimate(0.0), 0.0, 0.0, SimpleNamespace(phiddot=0.0), limited)
    return d.ref_p[0]


def test_a_lead_inside_the_dead_band_is_kept_unless_the_wheels_limit():
    assert run(False, 0.015) == pytest.approx(0.015, abs=1e-12)   # 1.5 cm < 2 cm: left alone
    lead = run(True, 0.015)
    assert 0.005 <= lead < 0.006   # pulled to the limited dead band (5 mm), not past it


def test_beyond_the_dead_band_the_reference_comes_back_to_it():
    assert run(False, 0.10, ticks=2000) == pytest.approx(0.02, abs=2e-4)
    assert math.isclose(run(True, 0.10, ticks=2000), 0.005, abs_tol=2e-4)


def test_the_limited_dead_band_is_checked():
    with pytest.raises(CosimError, match="drift_limited_deadband_m"):
        read(DriftConfig, {"drift_limited_deadband_m": -0.001}, "control")


def brake_switch(brake_from_estimate: bool, limited: bool):
    """A reference running 1 m/s ahead of a robot doing 0.8 m/s, 3 mm ahead of it, for 10 ticks of a
    driving plan, then the plan brakes: the reference's state just after the switch."""
    d = Drift(DriftConfig(brake_from_estimate=brake_from_estimate), (0.003, 0.0, 0.0), 1e-3)
    d.ref_v[0] = 1.0
    phi = SimpleNamespace(phiddot=0.0)
    for k in range(10):
        d.step(k * 1_000_000, estimate(0.0, 0.8), 0.0, 0.0, phi, limited)
    d.step(10_000_000, estimate(0.0, 0.8), -2.0, 0.0, phi, limited)
    return d.ref_p[0], d.ref_v[0]


def test_the_braking_is_planned_from_the_robot_when_the_wheels_limit():
    x, v = brake_switch(True, limited=True)
    assert v == pytest.approx(0.8 - 2.0e-3, abs=1e-9)       # the robot's speed, then one tick of braking
    assert x == pytest.approx(v * 1e-3, abs=1e-9)            # from the robot's position
    # option off, or the wheels not limiting: the reference keeps its own speed (drift only nudges it)
    assert brake_switch(False, limited=True)[1] > 0.95
    assert brake_switch(True, limited=False)[1] > 0.95
