"""The wheel method on the plant (real FMUs), on a floor nobody tuned it on (issue 17): the sprint on
plant.mu.c1 = 0.4 (friction peak 0.34 against the controller's prior 0.8; sliding friction at full
spin 0.045). Before issue 17 wheel 2 spun for 3.4 s there: the force limit's floor (mu_min 0.15) was
above the sliding friction, nothing drove the rim back, and the observer's slip floor (0.3 m/s)
read a slip of 0.6 below walking speed as 0.1."""

from __future__ import annotations

import pytest

from cosim.api import Simulation, load_scenario, override

LOW_FLOOR = ["plant.mu.c1=0.4", "duration=7.0"]
#: The spin options' defaults set back (issue 17, second round: spin_pushed 0.3, spin_cap 2 by default).
SPIN_OFF = ["traction.spin_pushed=0", "traction.spin_cap=0"]
BEFORE_17 = ['traction.estimate="pi"', "traction.share_floor=false", "traction.recovery_tau=0",
             "traction.mu_min=0.15", "estimator.fused.slip_v_eps=0.3", "traction.brake_hold=false",
             "estimator.fused.phiddot_std=0.5", *SPIN_OFF, "traction.push_slip_target=0"]


@pytest.fixture(scope="module")
def runs(fmus):
    sc = override(load_scenario("sprint"), LOW_FLOOR)
    return {name: Simulation(override(sc, sets), None, fmu_paths=fmus).run()
            for name, sets in (("now", []), ("spin-off", SPIN_OFF), ("before", BEFORE_17))}


def test_the_spin_of_a_floor_of_half_the_grip_is_ended(runs):
    # Before issue 17 wheel 2 spun for 3.4 s from the start. With the first round's options (the
    # rim-speed loop, the pushed-wheels estimate, mu_min 0.05) but not the spin options, wheel 2 still
    # spins ~0.17 s where the robot reverses at walking pace after a ~0.3 m overshoot (its limit, a
    # share of a too high estimate, was no evidence). With spin_pushed and spin_cap (the defaults)
    # issue 17's definition holds: no |true slip| > 0.5 for more than 50 ms.
    assert runs["now"].longest_spin_s <= 0.05
    assert runs["spin-off"].longest_spin_s > 0.1
    assert runs["before"].longest_spin_s > 1.0     # the same floor with every issue-17 option off


def test_the_low_floor_sprint_still_gets_there(runs):
    s = runs["now"]
    assert s.error is None and s.time_to_target_s is not None
    assert s.max_lateral_m < 0.03


# -- issue 17, second round: a wheel on a strip of a far worse floor; the push ---------------------
SPLIT = ["plant.mu.c1=0.4", "duration=8.0"]
SPIN_ON = ["traction.spin_pushed=0.3", "traction.spin_cap=2"]


@pytest.fixture(scope="module")
def split_runs(fmus):
    """The sprint on mu.c1 = 0.4 with wheel 3 on x0.35 of it all the way (sliding friction 0.016,
    below the limit's floor mu_min 0.05) and the heading the target's."""
    from cosim.config.scenario import from_dict

    d = load_scenario("sprint").to_dict()
    d["events"] = [{"t": 0.0, "target": {"x": 5.0, "y": 0.0, "phi": 0.0}},
                   {"t": 0.0, "surface": {"wheels": [3], "mu_scale": 0.35}}]
    sc = override(from_dict(d, "split-0.4"), SPLIT)
    return {name: Simulation(override(sc, sets), None, fmu_paths=fmus).run()
            for name, sets in (("off", SPIN_OFF), ("on", SPIN_ON))}


def test_a_wheel_spinning_with_a_small_share_of_a_too_high_limit_is_brought_back(split_runs):
    # Without the spin options wheel 3 spins near standstill at the end for ~0.9 s (its limit floored
    # at mu_min 0.05 is 3x the sliding friction, and a wheel asked for a small share of its limit
    # was no evidence) and the target is not reached in 8 s. With them the target is reached; what is
    # left is the start (wheel 3's slip -0.5..-1 at ground speeds below 0.15 m/s, ~0.3 s).
    off, on = split_runs["off"], split_runs["on"]
    assert off.time_to_target_s is None and off.longest_spin_s > 0.6
    assert on.error is None and on.time_to_target_s is not None
    assert on.longest_spin_s < 0.5 * off.longest_spin_s
    assert on.overshoot_m < 0.1 and on.max_lateral_m < 0.05


def test_the_push_held_at_the_peak_gives_back_less(fmus):
    sc = load_scenario("push")
    res = {v: Simulation(override(sc, [f"traction.push_slip_target={v}"]), None, fmu_paths=fmus).run()
           for v in (0.0, 0.16)}
    # slip target 0.10 while pushed gives back ~0.28 m, the peak's 0.16 ~0.15 m (seed 1)
    assert res[0.16].given_back_m < 0.75 * res[0.0].given_back_m
    assert res[0.16].max_lateral_m < 0.02 and res[0.16].heading_excursion_rad < 0.03


def _loss_while_accelerating():
    """The sprint on mu.c1 = 0.85, the whole floor x0.4 from 0.5 s (while accelerating)."""
    from cosim.config.scenario import from_dict

    d = load_scenario("sprint").to_dict()
    d["duration"] = 6.0
    d.setdefault("plant", {})["mu.c1"] = 0.85
    d["events"] = [{"t": 0.0, "target": {"x": 5.0, "y": 0.0, "phi": 0.0}},
                   {"t": 0.5, "surface": {"wheels": [1, 2, 3], "mu_scale": 0.4}}]
    return from_dict(d, "loss-accel-0.85")


@pytest.fixture(scope="module")
def loss_default(fmus):
    """That run with the defaults (brake_slip_target and follow_delivered off), for both tests below."""
    return Simulation(_loss_while_accelerating(), None, fmu_paths=fmus).run()


def _with(option: str, fmus):
    return Simulation(override(_loss_while_accelerating(), [option]), None, fmu_paths=fmus).run()


def _stops_shorter(on, off) -> None:
    assert on.time_to_target_s is not None and off.time_to_target_s is not None
    assert on.overshoot_m < 0.7 * off.overshoot_m
    assert on.time_to_target_s < off.time_to_target_s
    assert on.longest_spin_s <= 0.05


def test_braking_at_the_peak_slip_stops_shorter_after_a_grip_loss(fmus, loss_default):
    """The sprint on mu.c1 = 0.85 with the whole floor at x0.4 from 0.5 s (while accelerating): the
    braking is planned with the friction learnt at the slip target 0.10 (95 % of the peak), which
    the wheels then cannot quite give, and each re-plan stops later. Braking at the peak's slip
    (traction.brake_slip_target 0.15) gives the plan its grip: seed 1 overshoots 124 mm at 0.10, 70 mm
    at 0.15 (the causal bound's own overshoot is 0)."""
    _stops_shorter(_with("traction.brake_slip_target=0.15", fmus), loss_default)


def test_the_estimate_that_follows_the_delivered_grip_plans_a_braking_it_can_make(fmus, loss_default):
    """The same grip loss: wheel 2 is held at the slip target by the rim-speed loop, so the integral
    sees a slip error of a few thousandths and its estimate stays at ~0.34 while it delivers ~0.30
    (seed 1, 1.0-1.4 s); the braking planned on it overshoots 124 mm. With traction.follow_delivered
    the estimate of a wheel commanded to its limit follows what it delivers past its target (not while
    the reference brakes): 62 mm, and the target is reached sooner."""
    on = _with("traction.follow_delivered=0.05", fmus)
    _stops_shorter(on, loss_default)
    assert on.max_lateral_m < 0.02
