"""DCMotor checked against the Maxon RE 40 (148867) datasheet and against energy conservation."""

import math

import pytest

from cosim.fmu import FmuInstance

# Maxon RE 40, 150 W, 24 V, order number 148867 (datasheet figures)
STALL_TORQUE = 2.420  # N m
STALL_CURRENT = 80.2  # A
NO_LOAD_SPEED = 7590 * 2 * math.pi / 60  # rad/s at the motor
NO_LOAD_CURRENT = 0.137  # A
N, ETA = 12.0, 0.81


def _motor(fmus, **params):
    m = FmuInstance(fmus["DCMotor"], "motor", params)
    m.initialize()
    return m, m.vrs(["U_cmd", "w_wheel"]), m.vrs(["tau_wheel", "i", "w_motor", "P_elec"])


def _steady(m, vin, vout, U, w, n=20):
    """Outputs after n ms at constant voltage and wheel speed (L/R = 0.27 ms: long settled)."""
    m.set(vin, [U, w])
    for _ in range(n):
        m.do_step(m.t, 1e-3)
        m.t += 1e-3
    return m.get(vout)


def test_stall_torque_and_current_at_the_wheel_match_the_datasheet(fmus):
    m, vin, vout = _motor(fmus, I_max=1000.0)  # amplifier limit out of the way: the motor itself
    m.t = 0.0
    tau, i, _, P = _steady(m, vin, vout, 24.0, 0.0)
    m.free()
    assert tau == pytest.approx(STALL_TORQUE * N * ETA, rel=0.01)
    assert i == pytest.approx(STALL_CURRENT, rel=0.01)
    assert P == pytest.approx(24.0 * i, rel=1e-9)  # at stall all power is copper loss


def test_no_load_speed_and_current_match_the_datasheet(fmus):
    m, vin, vout = _motor(fmus)
    m.t = 0.0
    lo, hi = 0.0, 100.0  # wheel speed where the output torque crosses zero at 24 V
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        tau = _steady(m, vin, vout, 24.0, mid)[0]
        lo, hi = (mid, hi) if tau > 0 else (lo, mid)
    _, i, w_motor, _ = _steady(m, vin, vout, 24.0, lo)
    m.free()
    assert w_motor == pytest.approx(NO_LOAD_SPEED, rel=0.01)
    assert i == pytest.approx(NO_LOAD_CURRENT, rel=0.01)


def test_amplifier_limits_current_and_voltage(fmus):
    m, vin, vout = _motor(fmus)  # default I_max = 15 A
    m.t = 0.0
    peak = 0.0
    m.set(vin, [24.0, 0.0])
    for _ in range(10):
        m.do_step(m.t, 1e-3)
        m.t += 1e-3
        peak = max(peak, abs(m.get(vout)[1]))
    assert peak == pytest.approx(15.0, rel=1e-12)
    tau_limited = m.get(vout)[0]
    assert tau_limited == pytest.approx(N * ETA * 30.2e-3 * 15.0, rel=1e-12)
    # U_cmd beyond U_max acts as U_max: same no-load behaviour at 30 V command as at 24 V
    a = _steady(m, vin, vout, 30.0, 60.0)
    b = _steady(m, vin, vout, 24.0, 60.0)
    m.free()
    assert a == b


def test_results_do_not_depend_on_the_macro_step(fmus):
    # Exact electrical solution: 1 step of 1 ms == 4 steps of 0.25 ms, including the crossing of
    # the current limit inside a step.
    for U, w in [(24.0, 0.0), (5.0, 10.0), (-24.0, 50.0)]:
        ends = []
        for n in (1, 4):
            m, vin, vout = _motor(fmus)
            m.set(vin, [U, w])
            charge = energy = 0.0
            for k in range(n):
                m.do_step(k * 1e-3 / n, 1e-3 / n)
                tau, i, _, P = m.get(vout)
                charge += tau * 1e-3 / n
                energy += P * 1e-3 / n
            ends.append((i, charge, energy))
            m.free()
        (i1, c1, e1), (i4, c4, e4) = ends
        assert i4 == pytest.approx(i1, rel=1e-9, abs=1e-12)
        assert c4 == pytest.approx(c1, rel=1e-9)
        assert e4 == pytest.approx(e1, rel=1e-9)


def test_energy_balance_motoring_and_braking(fmus):
    """Electrical energy in = mechanical out + copper loss + friction loss + gear loss, within 1 %,
    for a drive of a flywheel up (motoring), reversed (braking through zero, the gear sees power
    from the wheel) and regenerating; the gear loss is (1/eta - 1) P_wheel when motoring and
    (1 - eta) |P_wheel| when braking, both >= 0."""
    R, k_t, b, tau_c, w_c = 0.299, 30.2e-3, 2.6e-6, 2.07e-3, 1.0
    J, h = 0.05, 1e-3  # flywheel (about the robot mass reflected to one wheel), stepped here
    m, vin, vout = _motor(fmus)
    w = 0.0
    E = dict(elec=0.0, mech=0.0, copper=0.0, friction=0.0, gear=0.0, throughput=0.0)
    braking_energy = 0.0
    for k in range(1500):
        U = 24.0 if k < 600 else (-24.0 if k < 1100 else 0.0)
        m.set(vin, [U, w])
        m.do_step(k * h, h)
        tau, i, w_m, P = m.get(vout)
        P_wheel = tau * w
        E["elec"] += P * h
        E["throughput"] += abs(P) * h
        E["mech"] += P_wheel * h
        E["copper"] += R * i * i * h
        E["friction"] += (tau_c * math.tanh(w_m / w_c) + b * w_m) * w_m * h
        gear = (1 / ETA - 1) * P_wheel if P_wheel >= 0 else (1 - ETA) * -P_wheel
        E["gear"] += gear * h
        if P_wheel < 0:
            braking_energy += -P_wheel * h
        w += tau / J * h  # the flywheel, explicit Euler with the step's mean torque
    m.free()
    assert braking_energy > 50.0  # the run really has a braking phase
    losses = E["mech"] + E["copper"] + E["friction"] + E["gear"]
    assert abs(E["elec"] - losses) < 0.01 * E["throughput"]


def test_regeneration_returns_less_than_the_wheel_puts_in(fmus):
    # Wheel driven above the no-load speed: the motor brakes and feeds power back.
    m, vin, vout = _motor(fmus)
    m.t = 0.0
    w = 80.0
    tau, i, _, P = _steady(m, vin, vout, 24.0, w)
    m.free()
    assert tau < 0 and P < 0  # braking torque, power into the supply
    assert -tau * w > -P  # mechanical power in exceeds electrical power out: losses >= 0
