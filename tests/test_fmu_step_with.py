"""FmuInstance.step_with (issue 18): set, doStep and get in one method, as the FMU blocks step."""

from __future__ import annotations

import math

import pytest

from cosim.errors import CosimError
from cosim.fmu import FmuInstance
from cosim.system.fmu_blocks import MOTOR_INPUTS, MOTOR_OUTPUTS


def test_step_with_is_set_do_step_get(fmus):
    a, b = (FmuInstance(fmus["DCMotor"], f"m{i}") for i in (1, 2))
    try:
        for m in (a, b):
            m.initialize()
        vi, vo = a.vrs(MOTOR_INPUTS), a.vrs(MOTOR_OUTPUTS)
        for k in range(200):
            u = [12.0 * math.sin(0.05 * k), 3.0 * math.cos(0.02 * k)]
            got = a.step_with(vi, u, k * 1e-3, 1e-3, vo)
            b.set(vi, u)
            b.do_step(k * 1e-3, 1e-3)
            assert got == b.get(vo)
        assert a.step_with(vi, [1.0, 0.0], 0.2, 1e-3) is None      # no outputs asked
        with pytest.raises(CosimError, match="needs 2 numbers"):
            a.step_with(vi, [1.0], 0.201, 1e-3, vo)
        with pytest.raises(CosimError, match="fmi2SetReal"):         # a non-finite input: the FMU's error
            a.step_with(vi, [math.nan, 0.0], 0.201, 1e-3, vo)
    finally:
        a.free()
        b.free()
