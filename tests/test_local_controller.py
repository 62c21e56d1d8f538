"""The local controller: its design meets the margins it claims, the allocation inverts the model."""

import math

import numpy as np
import pytest

from cosim.control.allocation import Allocation, AllocationParams
from cosim.control.design import design, loop_transfer
from cosim.control.local_controller import LocalController
from cosim.motion.kinematics import wrap_angle


def test_default_design_has_healthy_margins_and_is_stable():
    d = design()
    assert d.closed_loop_stable
    assert d.phase_margin_deg > 45.0
    assert d.gain_margin_db > 10.0
    assert d.gain_reduction_margin_db < -10.0
    assert 5.0 < d.crossover_hz < 30.0
    assert d.bandwidth_hz > d.crossover_hz


def test_closed_loop_step_settles_without_steady_error():
    import control as ct

    d = design()
    C, P = loop_transfer(d.gains, 0.082e-3 / 0.299)
    T = ct.feedback(C * P, 1)
    t = np.arange(0, 1.0, d.gains.ts)
    _, y = ct.step_response(T, t)
    y = np.asarray(y).ravel()
    assert abs(y[-1] - 1.0) < 1e-3           # integral action: no steady error
    assert y.max() < 1.5                     # bounded overshoot
    assert np.all(np.abs(y[t > 0.4] - 1.0) < 0.02)


def test_higher_bandwidth_trades_phase_margin():
    lo, hi = design(4.0), design(12.0)
    assert hi.bandwidth_hz > lo.bandwidth_hz
    assert hi.phase_margin_deg < lo.phase_margin_deg


def test_bad_design_inputs_raise():
    with pytest.raises(ValueError, match="natural_frequency_hz"):
        design(-1.0)
    with pytest.raises(ValueError, match="zeta"):
        design(8.0, zeta=0.0)


def test_allocation_forces_reproduce_the_commanded_body_force():
    p = AllocationParams(R=(0.18, 0.2, 0.23))
    alloc = Allocation(p)
    a = (1.2, -0.7, 3.0)
    U, tau, f = alloc.voltages(a, [0.0, 0.0, 0.0])
    M = np.array(alloc.M)
    # M^T f is the body force and moment: m a, J_z phiddot.
    assert np.allclose(M.T @ np.array(f), [p.m * a[0], p.m * a[1], p.J_z * a[2]])
    # At standstill the voltage is R i with i = tau / (N eta k_t) (motoring).
    i = np.array(tau) / (p.gear_ratio * p.gear_efficiency * p.k_t)
    assert np.allclose(U, np.clip(p.R_motor * np.clip(i, -p.I_max, p.I_max), -p.U_max, p.U_max))


def test_allocation_back_emf_and_limits():
    p = AllocationParams()
    alloc = Allocation(p)
    w = alloc.wheel_speeds((1.0, 0.0, 0.0))
    U, _, _ = alloc.voltages((0.0, 0.0, 0.0), w)
    assert np.allclose(U, [p.k_t * p.gear_ratio * wi / p.r_wheel for wi in w])
    U, _, _ = alloc.voltages((100.0, 0.0, 0.0), w)
    assert max(abs(u) for u in U) <= p.U_max
    with pytest.raises(ValueError, match="allocation.m"):
        Allocation(AllocationParams(m=0.0))


def test_wrap_angle():
    for a in (-7.0, -math.pi, 0.3, math.pi, 10.0):
        w = wrap_angle(a)
        assert -math.pi < w <= math.pi + 1e-15
        assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-12)
        assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-12)


def test_controller_drives_a_double_integrator_to_the_reference():
    # The loop the design assumes: each local axis is a double integrator at Ts = 1 ms.
    d = design()
    ctrl = LocalController(d.gains, Allocation(AllocationParams()))
    p = np.zeros(3)
    v = np.zeros(3)
    hist = [p.copy()]
    n = d.gains.velocity_window
    for k in range(1500):
        v_est = (hist[-1] - hist[max(0, len(hist) - 1 - n)]) / (n * d.gains.ts)
        out = ctrl.step((0.1, -0.05, 0.2), (0, 0, 0), (0, 0, 0), tuple(p), tuple(v_est))
        phi = p[2]
        c, s = math.cos(phi), math.sin(phi)
        a_loc = np.array(out.a_ff_local) + np.array(out.u_fb_local)
        a = np.array([c * a_loc[0] - s * a_loc[1], s * a_loc[0] + c * a_loc[1], a_loc[2]])
        v = v + a * d.gains.ts
        p = p + v * d.gains.ts
        hist.append(p.copy())
    assert np.allclose(p, [0.1, -0.05, 0.2], atol=1e-3)


def test_accel_limit_caps_the_command_and_holds_the_integral():
    d = design()
    free = LocalController(d.gains, Allocation(AllocationParams()))
    capped = LocalController(d.gains, Allocation(AllocationParams()), accel_limit=3.0)
    # A large, lasting position error: the uncapped command grows with the integral, the capped one
    # stays on the limit and its integral does not move.
    for _ in range(200):
        a = free.step((0.5, 0.5, 0.0), (0, 0, 0), (2.0, 0.0, 0.0), (0, 0, 0), (0, 0, 0))
        b = capped.step((0.5, 0.5, 0.0), (0, 0, 0), (2.0, 0.0, 0.0), (0, 0, 0), (0, 0, 0))
    cmd_a = np.hypot(a.a_ff_local[0] + a.u_fb_local[0], a.a_ff_local[1] + a.u_fb_local[1])
    cmd_b = np.hypot(b.a_ff_local[0] + b.u_fb_local[0], b.a_ff_local[1] + b.u_fb_local[1])
    assert cmd_a > 100.0
    assert cmd_b == pytest.approx(3.0)
    assert capped._int == [0.0, 0.0, pytest.approx(0.0)]
