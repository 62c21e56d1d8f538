"""TurtlePlant checked on its own terms: kinematics without slip, the friction limit, integration
accuracy, rest, the accelerometer, and the explicit motor<->wheel coupling at 1 ms."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cosim.fmu import FmuInstance
from cosim.motion.kinematics import DRIVE_DIRECTIONS, Kinematics, global_to_local, t_in_matrix

TAU = ["wheel[1].tau", "wheel[2].tau", "wheel[3].tau"]
MU = ["wheel[1].mu_scale", "wheel[2].mu_scale", "wheel[3].mu_scale"]
STATE = ["x", "y", "phi", "vx", "vy", "phidot"]
W = ["wheel[1].w", "wheel[2].w", "wheel[3].w"]
SLIP = ["wheel[1].slip", "wheel[2].slip", "wheel[3].slip"]
N_LOAD = ["wheel[1].N", "wheel[2].N", "wheel[3].N"]
ACC = ["acc.f[1]", "acc.f[2]", "acc.f[3]"]
C1, C2, C3, G = 0.875, 23.99, 0.355, 9.81
LAMBDA_PEAK = math.log(C1 * C2 / C3) / C2  # d mu / d lambda = 0 of the Burckhardt curve
MU_PEAK = C1 * (1 - math.exp(-C2 * LAMBDA_PEAK)) - C3 * LAMBDA_PEAK


class Plant:
    """A TurtlePlant instance stepped at 1 ms with integer tick time."""

    def __init__(self, fmus, name="plant", **params):
        self.fmu = FmuInstance(fmus["TurtlePlant"], name, params)
        self.fmu.initialize()
        self.k = 0
        self.tau = self.fmu.vrs(TAU)

    def step(self, tau=None, n=1):
        if tau is not None:
            self.fmu.set(self.tau, tau)
        for _ in range(n):
            self.fmu.do_step(self.k * 1e-3, 1e-3)
            self.k += 1

    def read(self, names):
        return np.array(self.fmu.get(self.fmu.vrs(names)))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.fmu.free()


def test_rolling_without_slip_follows_eq_2_1_and_its_exact_inverse(fmus):
    R = (0.18, 0.20, 0.23)  # unequal wheel distances
    params = {"R[1]": R[0], "R[2]": R[1], "R[3]": R[2], "mu.c1": 4 * C1}  # high friction
    kin = Kinematics(R)
    checked = 0
    with Plant(fmus, **params) as p:
        for k in range(1500):  # gentle torques: about 6 N per wheel, ~0.07 % slip carries it
            p.step([0.3 * math.cos(0.002 * k), -0.2, 0.25 + 0.2 * math.sin(0.003 * k)])
            if k % 100 != 99:
                continue
            x, y, phi, vx, vy, phidot = p.read(STATE)
            v_local = np.array([*global_to_local([vx, vy], phi), phidot])
            rim = 0.05 * p.read(W)
            w_eq = DRIVE_DIRECTIONS @ v_local[:2] + np.array(R) * phidot  # report eq. 2.1
            scale = np.maximum(np.abs(rim), 0.02)
            assert np.all(np.abs(rim - w_eq) <= 2e-3 * scale)
            assert np.max(np.abs(p.read(SLIP))) < 2e-3
            # back from the wheels: the derived inverse and an independent linear solve agree
            speed = np.linalg.norm(v_local[:2]) + 0.2 * abs(phidot)
            assert np.allclose(kin.t_out(rim), v_local, atol=3e-3 * speed)
            assert np.allclose(np.linalg.solve(t_in_matrix(R), rim), kin.t_out(rim), atol=1e-12)
            checked += 1
    assert checked == 15 and speed > 0.1  # it really moved, and rotated


def _ramp_to_traction_limit(fmus, pattern, direction, **params):
    """Torques T * pattern with T ramped 0 -> 8 N m over 3 s, heading held by a yaw PD acting through
    the pure-rotation torque pattern (1, 1, 1). Returns the largest acceleration along `direction`
    (local frame) and the slips and loads at that moment."""
    best = (0.0, None, None)
    with Plant(fmus, **params) as p:
        phi = phidot = 0.0
        for k in range(3000):
            T = 8.0 * k / 3000
            yaw = -(100.0 * phi + 5.0 * phidot)
            p.step([T * c + yaw for c in pattern])
            ax, ay, phi, phidot = p.read(["ax", "ay", "phi", "phidot"])
            a = np.dot(global_to_local([ax, ay], phi), direction)
            if a > best[0]:
                best = (a, p.read(SLIP), p.read(N_LOAD))
    return best


@pytest.mark.parametrize("pattern, direction, factor", [
    ((-1.0, 0.0, 1.0), (0.0, 1.0), 1 / math.sqrt(3)),   # perpendicular to wheel 2: wheels 1, 3 drive
    ((-0.5, 1.0, -0.5), (1.0, 0.0), 0.5),               # along wheel 2
])
def test_friction_limit_of_acceleration_for_equal_loads(fmus, pattern, direction, factor):
    # Equal loads (h_cog = 0), free rollers (mu_roller = 0): with |F_i| <= mu N and no net moment the
    # largest force is sqrt3 mu N along y and 1.5 mu N along x, i.e. 0.577 / 0.5 mu g.
    a, slip, N = _ramp_to_traction_limit(fmus, pattern, direction, h_cog=0.0, mu_roller=0.0)
    assert a / (factor * MU_PEAK * G) == pytest.approx(1.0, abs=0.01)
    saturated = np.abs(slip).max()  # the wheel that limits sits at the peak of the curve
    assert saturated == pytest.approx(LAMBDA_PEAK, rel=0.05)
    assert np.allclose(N, 30.0 * G / 3, rtol=1e-12)


def test_load_transfer_lowers_the_limit_as_the_moment_balance_predicts(fmus):
    # Accelerating along +y moves load to wheel 2 (at y = -R) away from the driving wheels 1, 3 (at
    # y = +R/2): sum p_y N = -h m a gives N_1 = N_3 = m g / 3 - h m a / (3 R); with F = mu N on each:
    # a = (sqrt3 mu g / 3) / (1 + sqrt3 mu h / (3 R)).
    h, R, m = 0.12, 0.20, 30.0
    a, slip, N = _ramp_to_traction_limit(fmus, (-1.0, 0.0, 1.0), (0.0, 1.0), h_cog=h, mu_roller=0.0)
    predicted = (math.sqrt(3) * MU_PEAK * G / 3) / (1 + math.sqrt(3) * MU_PEAK * h / (3 * R))
    assert a == pytest.approx(predicted, rel=0.01)
    assert N[0] == pytest.approx(m * G / 3 - h * m * a / (3 * R), rel=1e-6)
    assert N[1] == pytest.approx(m * G / 3 + 2 * h * m * a / (3 * R), rel=1e-6)
    assert N.sum() == pytest.approx(m * G, rel=1e-12)


def test_wheels_spin_beyond_the_peak_under_excess_torque(fmus):
    with Plant(fmus, h_cog=0.0, mu_roller=0.0) as p:
        p.step([-8.0, 0.0, 8.0], n=500)  # far more torque than traction
        slip = p.read(SLIP)
        ay = p.read(["ay"])[0]
    assert abs(slip[0]) > 2 * LAMBDA_PEAK and abs(slip[2]) > 2 * LAMBDA_PEAK  # beyond the peak
    assert 0 < ay < 0.98 * MU_PEAK * G / math.sqrt(3)  # and less traction than at the peak


@pytest.mark.parametrize("tau", [(-4.4, 0.0, 4.4), (-2.2, 4.4, -2.2)], ids=["y-sprint", "x-sprint-spins"])
def test_halving_the_internal_step_changes_a_full_torque_sprint_by_less_than_0_1_percent(fmus, tau):
    # 4.4 N m = the torque at the wheel at the amplifier's current limit (15 A * k_t * 12 * 0.81).
    # The default (20 internal steps per ms) against its halving, and both against a converged
    # reference (320): the method is first order here, so the halving test alone would undersell
    # the true error by about half.
    ends = {}
    for n_sub in (20, 40, 320):
        with Plant(fmus, n_substeps=n_sub) as p:
            p.step(list(tau), n=2000)
            ends[n_sub] = p.read(["x", "y"])
    moved = np.linalg.norm(ends[320])
    assert moved > 1.5
    assert np.linalg.norm(ends[20] - ends[40]) < 1e-3 * moved
    assert np.linalg.norm(ends[20] - ends[320]) < 1e-3 * moved


def test_a_step_too_long_for_the_internal_steps_is_an_error_not_garbage(fmus):
    from cosim.errors import CosimError

    with Plant(fmus, n_substeps=10_000) as p:
        with pytest.raises(CosimError, match="internal steps"):
            p.fmu.do_step(0.0, 3.0e5)   # 3e12 internal steps: would overflow an int


def test_a_robot_at_rest_stays_put_and_a_pushed_one_comes_to_rest(fmus):
    params = dict(x0=1.0, y0=-2.0, phi0=0.7, **{"R[1]": 0.19, "R[2]": 0.21, "R[3]": 0.2})
    with Plant(fmus, **params) as p:
        p.fmu.set(p.fmu.vrs(MU), [1.0, 0.3, 0.7])
        p.step([0.0, 0.0, 0.0], n=10_000)  # 10 s
        assert list(p.read(STATE)) == [1.0, -2.0, 0.7, 0.0, 0.0, 0.0]
        assert list(p.read(W)) == [0.0, 0.0, 0.0]
    with Plant(fmus, **params) as p:
        # A translational push: the roller friction must stop it. (A spin on free wheels would go
        # on: the plant has no bearing friction; the motors' friction and back-EMF stop it.)
        push = p.fmu.vrs(["F_ext[1]", "F_ext[2]"])
        p.fmu.set(push, [20.0, 15.0])
        p.step(n=200)
        p.fmu.set(push, [0.0, 0.0])
        assert np.linalg.norm(p.read(["vx", "vy"])) > 0.05  # it was pushed into motion
        p.step(n=5000)
        mid = p.read(STATE)
        p.step(n=5000)
        end = p.read(STATE)
    assert np.abs(end[3:]).max() < 1e-6  # stopped by the roller friction ...
    assert np.abs(end[:3] - mid[:3]).max() < 1e-5  # ... and no creep afterwards


def _expected_acc(rpy, r, a_local, phidot, phiddot):
    f_body = np.array([
        a_local[0] - phiddot * r[1] - phidot**2 * r[0],
        a_local[1] + phiddot * r[0] - phidot**2 * r[1],
        G,
    ])
    C = Rotation.from_euler("ZYX", [rpy[2], rpy[1], rpy[0]]).as_matrix()  # Rz(yaw) Ry(pitch) Rx(roll)
    return C.T @ f_body


@pytest.mark.parametrize("rpy", [(0.3, -math.pi / 2, 0.0), (0.0, 0.0, 0.0), (0.2, 0.4, -1.0)])
def test_accelerometer_spinning_in_place(fmus, rpy):
    r = (0.12, -0.05, 0.10)
    params = {"acc.rpy[1]": rpy[0], "acc.rpy[2]": rpy[1], "acc.rpy[3]": rpy[2]}
    with Plant(fmus, **params) as p:
        p.step([0.5, 0.5, 0.5], n=300)  # spin up (pure rotation pattern) ...
        ax, ay, phi, phidot, phiddot = p.read(["ax", "ay", "phi", "phidot", "phiddot"])
        assert phiddot > 1.0  # spin-up: the tangential term alpha x r is present
        a_local = global_to_local([ax, ay], phi)
        assert np.allclose(p.read(ACC), _expected_acc(rpy, r, a_local, phidot, phiddot), atol=1e-9)
        p.step([0.0, 0.0, 0.0], n=300)  # ... then coast: pure rotation loses no energy
        ax, ay, phidot, phiddot = p.read(["ax", "ay", "phidot", "phiddot"])
        f = p.read(ACC)
    assert phidot > 2.0 and abs(phiddot) < 1e-6 and math.hypot(ax, ay) < 1e-9  # constant rate
    assert np.allclose(f, _expected_acc(rpy, r, (0.0, 0.0), phidot, 0.0), atol=1e-9)
    # what the sensor sees, frame-free: |f| = |centripetal at the lever arm + gravity|
    assert np.linalg.norm(f) == pytest.approx(math.hypot(phidot**2 * math.hypot(r[0], r[1]), G), rel=1e-12)
    if rpy == (0.3, -math.pi / 2, 0.0):  # default mount: sensor x = body z carries gravity
        assert f[0] == pytest.approx(G, rel=1e-12)
        assert math.hypot(f[1], f[2]) == pytest.approx(phidot**2 * math.hypot(r[0], r[1]), rel=1e-9)
    if rpy == (0.0, 0.0, 0.0):  # sensor = body frame: the centripetal term points to the centre
        assert f[:2] == pytest.approx([-phidot**2 * r[0], -phidot**2 * r[1]], rel=1e-9)


def test_outputs_feed_through_as_the_model_structure_declares(fmus):
    with Plant(fmus, mu_roller=0.0) as p:
        p.step([0.0, 0.0, 0.0])
        before = p.read(["ax", "ay", "phiddot"])
        p.fmu.set(p.tau, [1.0, 1.0, 1.0])  # torques act through the wheels only: no feedthrough
        assert list(p.read(["ax", "ay", "phiddot"])) == list(before)
        p.fmu.set(p.fmu.vrs(["F_ext[1]", "F_ext[2]", "M_ext"]), [30.0, -15.0, 2.0])
        ax, ay, phiddot = p.read(["ax", "ay", "phiddot"])  # F_ext, M_ext act at once
    assert (ax, ay) == pytest.approx((1.0, -0.5), rel=1e-12)  # F / m: the wheels carry no force at rest
    assert phiddot == pytest.approx(2.0 / 0.5, rel=1e-12)


def _coupled(fmus, h, T, mu_scale):
    """Motor 2 at 24 V driving wheel 2, Gauss-Seidel as the master steps it: motor over [t, t+h] with
    w(t), then the plant with the motor's new torque. Returns {time in us: (wheel speed, vx)}."""
    plant = FmuInstance(fmus["TurtlePlant"], "plant")
    motor = FmuInstance(fmus["DCMotor"], "motor2")
    try:
        plant.initialize({"wheel[2].mu_scale": mu_scale})
        motor.initialize()
        m_in, m_out = motor.vrs(["U_cmd", "w_wheel"]), motor.vrs(["tau_wheel"])
        p_in, p_out = plant.vrs(["wheel[2].tau"]), plant.vrs(["wheel[2].w", "vx"])
        w, out = 0.0, {}
        for k in range(round(T / h)):
            motor.set(m_in, [24.0, w])
            motor.do_step(k * h, h)
            plant.set(p_in, motor.get(m_out))
            plant.do_step(k * h, h)
            w, vx = plant.get(p_out)
            out[round((k + 1) * h * 1e6)] = (w, vx)
        return out
    finally:
        plant.free()
        motor.free()


@pytest.mark.parametrize("mu_scale, T, tol_w, tol_v", [(0.0, 0.05, 0.01, None), (1.0, 1.0, 0.002, 0.002)],
                         ids=["free-wheel", "on-ground"])
def test_motor_wheel_loop_is_stable_and_accurate_at_1_ms(fmus, mu_scale, T, tol_w, tol_v):
    # Free wheel: back-EMF damping N^2 k_t^2 / R = 0.44 N m s/rad on J_wheel = 2.5e-3 kg m^2, so
    # h b / J = 0.17 per 1 ms step: stable, with a small lag. On the ground the robot's mass dominates.
    ref = _coupled(fmus, 5e-5, T, mu_scale)
    run = _coupled(fmus, 1e-3, T, mu_scale)
    w_ref = np.array([ref[t][0] for t in run])
    w_run = np.array([run[t][0] for t in run])
    reversals = lambda w: int(np.sum(np.diff(np.sign(np.diff(w))) != 0))  # noqa: E731
    assert reversals(w_run) <= reversals(w_ref)  # the coupling adds no oscillation
    assert np.abs(w_run - w_ref).max() < tol_w * np.abs(w_ref).max()
    if tol_v:
        v_ref = np.array([ref[t][1] for t in run])
        v_run = np.array([run[t][1] for t in run])
        assert np.abs(v_run - v_ref).max() < tol_v * np.abs(v_ref).max()


def test_tipping_is_reported_once_and_the_run_goes_on(fmus):
    # A centre of mass at 0.5 m over a support of inradius R/2 = 0.1 m tips under hard acceleration:
    # the load on the unloaded wheel is clipped at 0 and the FMU warns (once), the step succeeds.
    with Plant(fmus, h_cog=0.5, mu_roller=0.0) as p:
        p.step([-4.4, 0.0, 4.4], n=300)
        N = p.read(N_LOAD)
        warnings = [m for m in p.fmu.messages if m.status == 1]
    assert min(N) == 0.0 and sum(N) > 0
    assert len(warnings) == 1 and "tip over" in warnings[0].text and "h_cog = 0.5" in warnings[0].text
