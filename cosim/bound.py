"""The physical bound of a scenario: the minimum time to its target that friction and motors allow.

`physical_bound(scenario)` integrates the straight-line move from the start pose to the scenario's
first target as a 1-D time-optimal problem on the plant's own parameters (not the controller's):
  * at speed v along the line, the largest acceleration a such that every wheel's contact force
    stays within its friction peak, mu_peak * mu_scale_i(t) * N_i(a) (Burckhardt peak of mu.c1..c3,
    the scenario's surface events, the plant's load transfer through h_cog), and every motor can
    give the torque for that force plus its wheel's spin-up (U_max, I_max, back-EMF, gearhead
    efficiency); the same for braking;
  * the forward pass accelerates at that limit (capped at the planner's v_max) in time, so that
    surface events act when they happen; the backward pass is the braking curve from the target
    (nominal surface); the move brakes when it meets the curve. The time is where they meet plus the
    time along the curve.
It assumes the heading stays as it starts (no turning toward a better wheel pair) and a force-free
floor (a push is not a move to a target: `push_bound` gives the ground that a push takes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.control.allocation import Allocation, AllocationParams
from cosim.errors import CosimError
from cosim.motion.kinematics import DRIVE_DIRECTIONS, t_in_matrix, t_out_matrix

DT = 5e-4   # s, forward-pass step
DS = 5e-4   # m, braking-curve step


@dataclass(frozen=True)
class Robot:
    """The plant parameters the bound needs (defaults: the FMUs' start values)."""

    m: float = 30.0
    J_z: float = 0.5
    r_wheel: float = 0.05
    R: tuple = (0.2, 0.2, 0.2)
    J_wheel: float = 0.002545
    h_cog: float = 0.12
    c1: float = 0.875
    c2: float = 23.99
    c3: float = 0.355
    g: float = 9.81
    R_motor: float = 0.299
    k_t: float = 30.2e-3
    gear_ratio: float = 12.0
    gear_efficiency: float = 0.81
    U_max: float = 24.0
    I_max: float = 15.0

    @property
    def peak_slip(self) -> float:
        """Slip at the peak of mu(l) = c1 (1 - exp(-c2 l)) - c3 l on l in [0, 1]."""
        c1, c2, c3 = self.c1, self.c2, self.c3
        lam = math.log(c1 * c2 / c3) / c2 if c3 > 0 and c1 * c2 > c3 else 1.0
        return min(max(lam, 0.0), 1.0)

    @property
    def mu_peak(self) -> float:
        """Peak of mu(l) = c1 (1 - exp(-c2 l)) - c3 l on l in [0, 1]."""
        lam = self.peak_slip
        return self.c1 * (1.0 - math.exp(-self.c2 * lam)) - self.c3 * lam


class _Limits:
    def __init__(self, rb: Robot, u_local):
        self.rb = rb
        self.u = u_local
        M, Mt = t_in_matrix(rb.R), t_out_matrix(rb.R).T
        self.fu = [rb.m * (Mt[i][0] * u_local[0] + Mt[i][1] * u_local[1]) for i in range(3)]  # N per m/s^2
        self.wu = [M[i][0] * u_local[0] + M[i][1] * u_local[1] for i in range(3)]           # rim per m/s
        px = [rb.R[i] * DRIVE_DIRECTIONS[i][1] for i in range(3)]
        py = [-rb.R[i] * DRIVE_DIRECTIONS[i][0] for i in range(3)]
        import numpy as np

        self.Ainv = np.linalg.inv(np.array([[1.0, 1.0, 1.0], px, py]))
        self._memo: dict = {}
        self.alloc = Allocation(AllocationParams(
            m=rb.m, J_z=rb.J_z, r_wheel=rb.r_wheel, R=tuple(rb.R), J_wheel=rb.J_wheel, R_motor=rb.R_motor,
            k_t=rb.k_t, gear_ratio=rb.gear_ratio, gear_efficiency=rb.gear_efficiency, U_max=rb.U_max,
            I_max=rb.I_max))

    def feasible(self, a: float, v: float, mu_scale) -> bool:
        rb = self.rb
        h, m, u = rb.h_cog, rb.m, self.u
        b = (m * rb.g, -h * m * a * u[0], -h * m * a * u[1])
        rim = [self.wu[i] * v for i in range(3)]
        lo, hi = self.alloc.force_limits(rim, headroom=1.0)
        mu = rb.mu_peak
        for i in range(3):
            N = sum(self.Ainv[i][j] * b[j] for j in range(3))
            if N < 0.0:
                return False
            f = self.fu[i] * a
            if abs(f) > mu * mu_scale[i] * N:
                return False
            # the motor also spins the wheel up: contact force + J_wheel * rim acceleration / r^2
            f_motor = f + rb.J_wheel * self.wu[i] * a / (rb.r_wheel * rb.r_wheel)
            if f_motor > hi[i] or -f_motor > lo[i]:
                return False
        return True

    def max_accel(self, v: float, mu_scale, sign: float) -> float:
        """Largest |a| (m/s^2) with sign +1 (driving along u) or -1 (braking), at speed v along u
        (bisection to 1e-5 m/s^2; memoized on v to 1 mm/s)."""
        key = (round(v, 3), tuple(mu_scale), sign)
        hit = self._memo.get(key)
        if hit is None:
            hit = self._memo[key] = self._max_accel(key[0], mu_scale, sign)
        return hit

    def _max_accel(self, v: float, mu_scale, sign: float) -> float:
        lo, hi = 0.0, 20.0
        if not self.feasible(sign * 1e-6, v, mu_scale):
            return 0.0
        for _ in range(21):
            mid = 0.5 * (lo + hi)
            if self.feasible(sign * mid, v, mu_scale):
                lo = mid
            else:
                hi = mid
        return lo


def _surface_at(events, t: float):
    """mu_scale of the three wheels at time t from the scenario's surface events."""
    ms = [1.0, 1.0, 1.0]
    for ev in sorted(events, key=lambda e: e.t_ns):
        if ev.t_ns * 1e-9 > t:
            break
        if ev.kind == "surface":
            for w in ev.data.get("wheels", (1, 2, 3)):
                ms[int(w) - 1] = float(ev.data.get("mu_scale", 1.0))
    return ms


def min_time(rb: Robot, distance: float, u_local, v_max: float, events=(), t0: float = 0.0) -> float:
    """Minimum time (s) to move `distance` (m) along local unit direction u from rest to rest."""
    if not distance > 0:
        return 0.0
    if not rb.mu_peak > 0.0:
        raise CosimError(f"plant.mu.c1..c3: the friction curve has no positive peak "
                         f"(c1 {rb.c1}, c2 {rb.c2}, c3 {rb.c3}): no bound")
    for name in ("m", "J_z", "r_wheel", "J_wheel", "g", "R_motor", "k_t", "gear_ratio", "U_max", "I_max"):
        if not getattr(rb, name) > 0.0:
            raise CosimError(f"bound: {name} must be > 0, got {getattr(rb, name)!r}")
    lim = _Limits(rb, u_local)
    if not lim.max_accel(0.0, (1.0, 1.0, 1.0), -1.0) > 0.0:
        raise CosimError("bound: the robot can neither drive nor brake along the way to the target")
    # braking curve: v_brake(s_to_go), built backward from the target on the nominal surface
    nominal = (1.0, 1.0, 1.0)
    n = int(distance / DS) + 2
    vb = [0.0] * n                 # vb[k]: the largest speed from which one stops within k*DS
    tb = [0.0] * n                 # time to stop from there
    for k in range(1, n):
        v = vb[k - 1]
        a = lim.max_accel(v, nominal, -1.0)
        v_new = math.sqrt(v * v + 2.0 * a * DS)
        vb[k] = min(v_new, v_max)
        tb[k] = tb[k - 1] + (2.0 * DS / (v + vb[k]) if v + vb[k] > 0 else 0.0)
    # forward pass in time
    t, s, v = t0, 0.0, 0.0
    while True:
        k = int((distance - s) / DS)
        if k <= 0:
            return t - t0
        if v >= vb[min(k, n - 1)]:
            return t - t0 + tb[min(k, n - 1)]
        a = lim.max_accel(v, _surface_at(events, t), 1.0)
        v_new = min(v + a * DT, v_max)
        s += 0.5 * (v + v_new) * DT
        v = v_new
        t += DT
        if t - t0 > 120.0:
            raise CosimError("bound: the robot cannot reach the target (no acceleration available)")


def robot_from_scenario(sc) -> Robot:
    plant = dict(sc.section("plant"))
    motor = dict(sc.section("motor"))
    kw = {}
    for k, v in plant.items():
        if k in ("m", "J_z", "r_wheel", "J_wheel", "h_cog", "g"):
            kw[k] = float(v)
        elif k in ("mu.c1", "mu.c2", "mu.c3"):
            kw[k[3:]] = float(v)
    R = [float(plant.get(f"R[{i}]", 0.2)) for i in (1, 2, 3)]
    kw["R"] = tuple(R)
    for k, dst in (("R", "R_motor"), ("k_t", "k_t"), ("gear_ratio", "gear_ratio"),
                   ("gear_efficiency", "gear_efficiency"), ("U_max", "U_max"), ("I_max", "I_max")):
        if k in motor:
            kw[dst] = float(motor[k])
    return Robot(**kw)


def physical_bound(sc) -> float:
    """Minimum time (s) from the scenario's start to its first target: see the module docstring."""
    robot = sc.section("robot")
    x0, y0, phi0 = (float(robot.get(k, 0.0)) for k in ("x0", "y0", "phi0"))
    targets = [e for e in sc.events if e.kind == "target"]
    if not targets:
        raise CosimError(f"bound: scenario {sc.name} sets no target")
    ev = targets[0]
    t_ev = ev.t_ns * 1e-9
    tx, ty = float(ev.data.get("x", x0)), float(ev.data.get("y", y0))
    dx, dy = tx - x0, ty - y0
    L = math.hypot(dx, dy)
    c, s = math.cos(phi0), math.sin(phi0)
    u = ((c * dx + s * dy) / L, (-s * dx + c * dy) / L) if L > 0 else (1.0, 0.0)
    v_max = float(sc.section("planner").get("v_max", 2.0))
    return t_ev + min_time(robot_from_scenario(sc), L, u, v_max, sc.events, t_ev)


def oracle_overrides(sc) -> list[str]:
    """The oracle: the wheel method on ground truth (estimator.kind = "truth"), its slip target just
    under the tyre peak, the true peak friction as its prior, and no planning margin."""
    rb = robot_from_scenario(sc)
    return ['estimator.kind="truth"', "traction.enabled=true", 'traction.method="wheel"',
            f"traction.slip_target={0.9 * rb.peak_slip:.4f}", f"traction.slip_flag={min(1.0, 1.5 * rb.peak_slip):.4f}",
            f"traction.mu_prior={0.97 * rb.mu_peak:.4f}", "traction.plan_margin=0.95"]


def oracle_run(sc):
    """Run the oracle on the real FMUs; returns its Summary (time to target, given back, ...)."""
    from cosim.master import Simulation
    from cosim.scenario import apply_overrides

    return Simulation(apply_overrides(sc, oracle_overrides(sc)), None).run()
