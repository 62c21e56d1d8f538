"""One source for the robot's physical defaults: every default of a physical parameter, in every
dataclass that has one, is the start value of the built FMUs (issue 19: AllocationParams had
I_max 10 A against the DCMotor's 15 A and J_wheel 2.5e-3 against the plant's 2.545e-3)."""

import numpy as np

from cosim.analysis.bound import Robot
from cosim.config.physical import burckhardt_peak
from cosim.control.allocation import AllocationParams
from cosim.fmu import FmuInstance
from cosim.motion.kinematics import Kinematics
from observers.accel_compensation import AccelMount, mount_dcm
from observers.fused import FusedParams
from observers.noise_models import SensorModel


def _built(fmus):
    return (FmuInstance.default_parameters(fmus["TurtlePlant"]),
            FmuInstance.default_parameters(fmus["DCMotor"]))


def test_every_physical_default_is_the_fmus_start_value(fmus):
    plant, motor = _built(fmus)
    R = tuple(plant[f"R[{i}]"] for i in (1, 2, 3))
    a, rb = AllocationParams(), Robot()
    assert AllocationParams.from_fmu(plant, motor) == a
    for obj in (a, rb):
        assert (obj.m, obj.J_z, obj.r_wheel, tuple(obj.R), obj.J_wheel) == \
            (plant["m"], plant["J_z"], plant["r_wheel"], R, plant["J_wheel"])
        assert (obj.R_motor, obj.k_t, obj.gear_ratio, obj.gear_efficiency, obj.U_max, obj.I_max) == \
            (motor["R"], motor["k_t"], motor["gear_ratio"], motor["gear_efficiency"], motor["U_max"], motor["I_max"])
    assert (rb.h_cog, rb.c1, rb.c2, rb.c3, rb.g) == (plant["h_cog"], plant["mu.c1"], plant["mu.c2"],
                                                     plant["mu.c3"], plant["g"])
    f, s = FusedParams(), SensorModel()
    assert (f.r_wheel, tuple(f.R), f.J_wheel, f.J_z) == (plant["r_wheel"], R, plant["J_wheel"], plant["J_z"])
    assert (s.r_wheel, tuple(s.R), s.g) == (plant["r_wheel"], R, plant["g"])
    mount = AccelMount()
    assert tuple(mount.r) == tuple(s.acc_r) == tuple(plant[f"acc.r[{i}]"] for i in (1, 2, 3))
    rpy = tuple(plant[f"acc.rpy[{i}]"] for i in (1, 2, 3))
    assert np.allclose(mount_dcm(mount.rpy), mount_dcm(rpy))
    assert tuple(Kinematics().R) == R


def test_the_friction_peak_is_where_the_curve_stops_rising(fmus):
    plant, _ = _built(fmus)
    c = (plant["mu.c1"], plant["mu.c2"], plant["mu.c3"])
    lam, mu = burckhardt_peak(*c)
    grid = np.linspace(0.0, 1.0, 200001)
    curve = c[0] * (1.0 - np.exp(-c[1] * grid)) - c[2] * grid
    assert abs(grid[np.argmax(curve)] - lam) < 1e-5 and abs(curve.max() - mu) < 1e-9
    assert burckhardt_peak(0.9, 5.0, 10.0) == (1.0, 0.9 * (1.0 - np.exp(-5.0)) - 10.0)   # no interior peak
    assert Robot().peak_slip == lam and Robot().mu_peak == mu
