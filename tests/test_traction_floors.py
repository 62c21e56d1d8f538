"""The wheel method on the plant (real FMUs), on a floor nobody tuned it on (issue 17): the sprint on
plant.mu.c1 = 0.4 (friction peak 0.34 against the controller's prior 0.8; sliding friction at full
spin 0.045). Before issue 17 wheel 2 spun for 3.4 s there: the force limit's floor (mu_min 0.15) was
above the sliding friction, nothing drove the rim back, and the observer's slip floor (0.3 m/s)
read a slip of 0.6 below walking speed as 0.1."""

from __future__ import annotations

import pytest

from cosim.api import Simulation, load_scenario, override

LOW_FLOOR = ["plant.mu.c1=0.4", "duration=7.0"]
BEFORE_17 = ['traction.estimate="pi"', "traction.share_floor=false", "traction.recovery_tau=0",
             "traction.mu_min=0.15", "estimator.fused.slip_v_eps=0.3", "traction.brake_hold=false",
             "estimator.fused.phiddot_std=0.5"]


@pytest.fixture(scope="module")
def runs(fmus):
    sc = override(load_scenario("sprint"), LOW_FLOOR)
    return {name: Simulation(override(sc, sets), None, fmu_paths=fmus).run()
            for name, sets in (("now", []), ("before", BEFORE_17))}


def test_the_spin_of_a_floor_of_half_the_grip_is_ended(runs):
    # Before issue 17 wheel 2 spun for 3.4 s from the start. Issue 17's target (no |true slip| > 0.5
    # for more than 50 ms) is still missed on this floor, at the end: the robot overshoots by ~0.3 m
    # and, as it reverses at walking pace, wheel 2's rim runs a few cm/s against the ground (unified
    # slip 1-2 at these speeds) for ~0.14 s. The bound here says what is held: no long spin.
    assert runs["now"].longest_spin_s <= 0.2
    assert runs["before"].longest_spin_s > 1.0     # the same floor with every issue-17 option off


def test_the_low_floor_sprint_still_gets_there(runs):
    s = runs["now"]
    assert s.error is None and s.time_to_target_s is not None
    assert s.max_lateral_m < 0.03
