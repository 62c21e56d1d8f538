"""cosim.fmu.compiled (issue 18): FMU instances stepped in one compiled call give the same numbers
and the same errors as FmuInstance.step_with, instance after instance; the master's FMU blocks use it
and the closed loop is the same either way."""

from __future__ import annotations

import math

import pytest

from cosim.fmu import FmuError, FmuInstance, compiled
from cosim.system.fmu_blocks import MOTOR_INPUTS, MOTOR_OUTPUTS

pytestmark = pytest.mark.skipif(not compiled.available(), reason="numba does not compile (NUMBA_DISABLE_JIT=1)")


def _motors(fmus, n):
    ms = [FmuInstance(fmus["DCMotor"], f"m{i}") for i in range(n)]
    for m in ms:
        m.initialize()
    return ms


def test_group_is_step_with_one_after_another(fmus):
    a, b = _motors(fmus, 2), _motors(fmus, 2)
    try:
        vi, vo = a[0].vrs(MOTOR_INPUTS), a[0].vrs(MOTOR_OUTPUTS)
        # io: [U0, U1 | m0 in (2) | m0 out (4) | m1 in (2) | m1 out (4)]; m1's w_wheel <- m0's w_motor
        group = compiled.StepGroup(a, [vi, vi], [vo, vo], [2, 8], [4, 10], 14, [(2, 0), (8, 1), (9, 6)])
        io = group.io
        for k in range(300):
            u = (12.0 * math.sin(0.05 * k), -6.0 * math.cos(0.03 * k))
            io[0:2] = u
            io[3] = 3.0 * math.cos(0.02 * k)
            group.step(k * 1e-3, 1e-3)
            out0 = b[0].step_with(vi, [u[0], 3.0 * math.cos(0.02 * k)], k * 1e-3, 1e-3, vo)
            out1 = b[1].step_with(vi, [u[1], out0[2]], k * 1e-3, 1e-3, vo)
            assert io[4:8].tolist() == out0 and io[10:14].tolist() == out1
    finally:
        for m in a + b:
            m.free()


def test_group_raises_the_instances_own_error(fmus):
    a, b = _motors(fmus, 2), _motors(fmus, 2)
    try:
        vi, vo = a[0].vrs(MOTOR_INPUTS), a[0].vrs(MOTOR_OUTPUTS)
        group = compiled.StepGroup(a, [vi, vi], [vo, vo], [0, 6], [2, 8], 12)
        group.io[6] = math.nan   # the second motor's voltage: its fmi2SetReal refuses it
        with pytest.raises(FmuError) as got:
            group.step(0.0, 1e-3)
        b[0].step_with(vi, [0.0, 0.0], 0.0, 1e-3, vo)
        with pytest.raises(FmuError) as want:
            b[1].step_with(vi, [math.nan, 0.0], 0.0, 1e-3, vo)
        assert str(got.value).replace("m0", "m1") == str(want.value).replace("m0", "m1")
        assert "fmi2SetReal(U_cmd, w_wheel)" in str(got.value)
        # the first motor stepped as step_with would have: the same outputs
        assert group.io[2:6].tolist() == b[0].get(vo)
        a2 = _motors(fmus, 1)
        try:
            g2 = compiled.StepGroup(a2, [vi], [vo], [0], [2], 6)
            with pytest.raises(FmuError, match=r"fmi2DoStep\(t=0\.5, h=0\.001\).*currentCommunicationPoint"):
                g2.step(0.5, 1e-3)   # the instance is at t = 0
        finally:
            a2[0].free()
    finally:
        for m in a + b:
            m.free()


def test_closed_loop_same_with_and_without_the_compiled_groups(fmus):
    from cosim.api import Simulation, load_scenario, override

    runs = []
    for use in (True, False):
        sim = Simulation(override(load_scenario("wet-patch"), ["duration=0.6"]), None, fmu_paths=fmus)
        sim.context.network.use_compiled = use
        ticks = []
        summary = sim.run(on_tick=lambda s: ticks.append((tuple(s.plant.values()), tuple(s.U))))
        assert (sim.context.network.motor_group is not None) == use
        motors = sim.blocks["motors"]
        runs.append((ticks, summary.final_error_m, motors.tau_wheel, motors.P_elec))
    assert runs[0] == runs[1]
