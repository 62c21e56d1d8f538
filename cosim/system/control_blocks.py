"""The control side of figure 3.1 as blocks: per-wheel traction control (traction.method = "wheel"),
drift control with the reference integration, and the local controller C with its allocation."""

from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.errors import CosimError
from cosim.config.fields import setting, validate
from cosim.system.block import Block, Port

#: Offset changes (x, y in m, phi in rad) below which they count as vision noise for drift control.
OFFSET_NOISE = (0.01, 0.01, 0.02)


def is_braking(a, v) -> bool:
    """The plan brakes: its acceleration (x, y) opposes its velocity."""
    return a[0] * v[0] + a[1] * v[1] < 0.0


class WheelTractionBlock(Block):
    """Per-wheel slip control (cosim/control/wheel_traction.py): each wheel's friction estimate from
    its slip, the force limits the allocation keeps to (its limiter, set at build), and the
    friction-aware a_max along the way to go, driving and braking, for the planner and the parking
    brake."""

    inputs = (Port("slip", "", "per-wheel slip"), Port("a_local", "m/s^2", "body acceleration, local"),
              Port("force", "N", "contact forces"), Port("target", "m", "goal"),
              Port("ref_p", "m", "reference pose (last tick)"), Port("ref_v", "m/s", "reference velocity (last tick)"),
              Port("a_ref", "m/s^2", "reference acceleration (last tick)"), Port("estimate", "", "the estimate driving control"),
              Port("rim", "m/s", "rim speeds (the rim-speed loop)"),
              Port("ground", "m/s", "contact-point speeds along the drive directions (the rim-speed loop)"))
    outputs = (Port("a_floor", "m/s^2", "what the wheels can transmit along the way"),
               Port("mu_used", "", "friction the delivered forces use"),
               Port("a_drive", "m/s^2", "the accelerating phases' limit (traction.drive_margin; a_floor if off)"),
               Port("phi_offset", "rad", "the push mode's heading offset (traction.push_turn; 0 if off)"))
    topics = {"/traction/wheels": {"slip": "tc.slip_e", "mu": "tc.mu", "N": "tc.N", "flag": "tc.flags",
                                   "f_lim": "controller:controller.last_limit.f_lim",
                                   "f": "controller:controller.last_limit.f",
                                   "scale": "controller:controller.last_limit.scale", "a_max": "planner:a_max"}}

    uses = ("fused?",)   # the fused observer's slip floor (absent with ground truth)

    @classmethod
    def from_context(cls, ctx) -> "WheelTractionBlock":
        # the slip's denominator floor: the fused observer's, or the plant's own (ground truth)
        eps = ctx.pp.get("v_eps", 0.02) if ctx.estimator.kind == "truth" else ctx.blocks["fused"].observer.p.slip_v_eps
        return cls(ctx.wheel_params, ctx.alloc, ctx.pp["g"], ctx.dt, eps)

    def __init__(self, params, alloc, g: float, dt: float, slip_v_eps: float = 0.05):
        from cosim.control.wheel_traction import WheelTraction

        self.tc = WheelTraction(params, alloc, g=g, dt=dt, slip_v_eps=slip_v_eps)
        self.a_floor = math.inf
        self.phi_offset = 0.0
        self.slip_target = params.slip_target
        self.push = (PushDetector(params.push_force, self.tc.m, dt)
                     if params.push_turn or params.push_slip_target > 0.0 else None)

    mu_used = property(lambda self: self.tc.mu_used)
    a_drive = property(lambda self: self.tc.a_drive)

    def step(self, t_ns: int, slip, a_local, force, target, ref_p, ref_v, a_ref, estimate, rim, ground) -> None:
        tc = self.tc
        tc.update(slip, a_local, force, rim, ground)
        braking = is_braking(a_ref, ref_v)   # last tick's plan
        self.a_floor = tc.planner_a_max(math.inf, (target[0] - ref_p[0], target[1] - ref_p[1]), estimate.phi, braking)
        p = tc.p
        if self.push is not None:
            off = self.push.step(tc, a_local, force, estimate.phi, target[2])
            self.phi_offset = off if p.push_turn else 0.0
        # the slip target of this tick: the push's while pushed, the braking's while the reference
        # brakes (traction.brake_slip_target), the tuned one otherwise
        lt = p.slip_target
        if self.push is not None and self.push.pushing and p.push_slip_target > 0.0:
            lt = p.push_slip_target
        elif braking and p.brake_slip_target > 0.0:
            lt = p.brake_slip_target
        if lt != self.slip_target:
            tc.set_slip_target(lt)
            self.slip_target = lt


#: Heading offsets (rad) the push mode tries: -60..60 deg in 5 deg steps (the robot's three-fold
#: symmetry repeats every 120 deg).
PUSH_OFFSETS = tuple(math.radians(d) for d in range(-60, 61, 5))


class PushDetector:
    """The push mode of the wheel method (traction.push_turn, the report's closing recommendation):
    the external force is what the accelerometer sees beyond the wheels' contact forces,
    F_ext = m a - sum_i F_i d_i (local, 20 ms low-pass). Above `force` for 30 ms it is a push: the
    heading offset becomes the one (within +-60 deg of the goal's heading, 5 deg steps) at which the
    wheels can transmit most acceleration against it (`WheelTraction.available_accel`, the friction
    estimates and the load transfer), kept while the push lasts; below half of `force` for 100 ms
    the push has ended and the offset returns to 0."""

    def __init__(self, force: float, m: float, dt: float):
        from cosim.motion.kinematics import DRIVE_DIRECTIONS

        self.force, self.m, self.dt = force, m, dt
        self.d = tuple((float(a), float(b)) for a, b in DRIVE_DIRECTIONS)
        self.f = [0.0, 0.0]   # global, filtered
        self.on = 0
        self.off = 0
        self.pushing = False
        self.offset = 0.0

    def step(self, tc, a_local, force, phi: float, phi_goal: float) -> float:
        d, m = self.d, self.m
        fx = m * a_local[0] - sum(force[i] * d[i][0] for i in range(3))
        fy = m * a_local[1] - sum(force[i] * d[i][1] for i in range(3))
        c, s = math.cos(phi), math.sin(phi)
        gx, gy = c * fx - s * fy, s * fx + c * fy
        g = min(1.0, self.dt / 0.02)
        self.f[0] += g * (gx - self.f[0])
        self.f[1] += g * (gy - self.f[1])
        mag = math.hypot(*self.f)
        self.on = self.on + 1 if mag > self.force else 0
        self.off = self.off + 1 if mag < 0.5 * self.force else 0
        if not self.pushing and self.on >= 30:
            self.pushing = True
        elif self.pushing and self.off >= 100:
            self.pushing = False
            self.offset = 0.0
        if self.pushing and self.on >= 30 and self.on % 10 == 0:
            ux, uy = -self.f[0] / mag, -self.f[1] / mag   # against the push, global
            best, best_a = 0.0, -1.0
            for off in PUSH_OFFSETS:
                h = phi_goal + off
                ch, sh = math.cos(h), math.sin(h)
                a = tc.available_accel(ch * ux + sh * uy, -sh * ux + ch * uy)
                if a > best_a * 1.0001 or (abs(a - best_a) <= 1e-4 * best_a and abs(off) < abs(best)):
                    best, best_a = off, a
            self.offset = best
        return self.offset


@dataclass(frozen=True)
class DriftConfig:
    """[control] drift_*: drift control's dead band and time constants."""

    deadband_m: float = setting(0.02, "m", ge=0, key="drift_deadband_m",
                                doc="tracking error the reference may run ahead before it is pulled back")
    tau_s: float = setting(0.05, "s", gt=0, key="drift_tau_s", doc="time constant of that pull")
    offset_tau_s: float = setting(1.0, "s", gt=0, doc="low-pass of the odometry offset vision reveals")
    # the dead band while the wheel method's limiter holds the command back (the wheels give all
    # they can): a reference left ahead by the dead band is Kp x 2 cm ~ 20 m/s^2 of feedback, which
    # at the switch to braking outweighs the braking feed-forward (issue 17)
    limited_deadband_m: float = setting(0.005, "m", ge=0, key="drift_limited_deadband_m",
                                        doc="the dead band while the wheel method's limiter is active")
    # when the plan turns to braking while the limiter holds the command back, the reference is set
    # to the estimate: the braking is planned from where the robot is and how fast it goes, not from
    # a reference the drift let run ahead or behind (issue 17)
    brake_from_estimate: bool = setting(True, key="drift_brake_from_estimate",
                                        doc="limited and the plan turns to braking: reference := estimate")

    def __post_init__(self):
        validate(self, "control")


class Drift(Block):
    """Drift control and the reference integration (report ch. 5, 7.3.2).

    Part 1, the odometry offset that vision reveals, low-passed, so that the controller works on the
    smooth odometry pose (no 30 Hz steps reach the motors): slowly (offset_tau_s) while the difference
    is at the vision-noise level, 5x faster beyond it, so that the offset a slip episode leaves behind
    is made good within ~0.5 s.

    Part 2, the reference follows the planner exactly while the robot tracks it; beyond the dead band
    it is pulled back toward the estimate (position directly, velocity through an added acceleration),
    so that a robot that slips or is pushed does not leave its reference running away. a_in, the
    acceleration after drift control, is the controller's feedforward and what the report's slip test
    compares with. The pose the controller works on is the smooth odometry pose (estimate + offset)
    shifted back by the filtered offset: it meets the estimate wherever the offset is steady, without
    the estimate's vision steps, so drift control and controller see one and the same error."""

    inputs = (Port("estimate", "", "the estimate driving control"), Port("ax", "m/s^2", "parking brake ax"),
              Port("ay", "m/s^2", "parking brake ay"), Port("phi_plan", "", "phimaker output (phiddot)"),
              Port.optional("limited", False, "", "the wheel method's limiter held the last command back"))
    outputs = (Port("ref_p", "m | rad", "reference pose, integrated this tick"), Port("ref_v", "m/s | rad/s"),
               Port("a_in", "m/s^2 | rad/s^2", "acceleration after drift control (x, y, phi), global"),
               Port("a_ref", "m/s^2 | rad/s^2", "planned acceleration (x, y, phi) before drift control"),
               Port("est_p", "m | rad", "the pose the controller works on"), Port("est_v", "m/s | rad/s"))

    @classmethod
    def from_context(cls, ctx) -> "Drift":
        return cls(ctx.drift, ctx.robot.pose0, ctx.dt)

    def __init__(self, cfg: DriftConfig, pose0, dt: float):
        self.cfg, self.dt = cfg, dt
        self.ref_p, self.ref_v = list(pose0), [0.0, 0.0, 0.0]
        self._offset_f = [0.0, 0.0, 0.0]
        self.a_in = [0.0, 0.0, 0.0]
        self.a_ref = (0.0, 0.0, 0.0)
        self._braking = False

    def step(self, t_ns: int, estimate, ax, ay, phi_plan, limited) -> None:
        est, cfg, dt = estimate, self.cfg, self.dt
        a_ref = self.a_ref = (ax, ay, phi_plan.phiddot)
        off, boff = est.offset, self._offset_f
        g_slow = dt / cfg.offset_tau_s
        g_fast = min(1.0, 5.0 * g_slow)
        for i in range(3):
            d = off[i] - boff[i]
            boff[i] += (g_fast if abs(d) > OFFSET_NOISE[i] else g_slow) * d
        rp, rv = self.ref_p, self.ref_v
        odo_p = (est.x + off[0], est.y + off[1], est.phi + off[2])
        est_p = self.est_p = (odo_p[0] - boff[0], odo_p[1] - boff[1], odo_p[2] - boff[2])
        self.est_v = (est.vx, est.vy, est.phidot)
        err = math.hypot(rp[0] - est_p[0], rp[1] - est_p[1])
        a_in = list(a_ref)
        band = cfg.limited_deadband_m if limited else cfg.deadband_m
        braking = is_braking(a_ref, rv)
        if braking and not self._braking and limited and cfg.brake_from_estimate:
            for i in range(2):
                rp[i], rv[i] = est_p[i], self.est_v[i]
            err = 0.0
        self._braking = braking
        if err > band:
            g = min(1.0, dt / cfg.tau_s) * (1.0 - band / err)
            for i in range(2):
                rp[i] += g * (est_p[i] - rp[i])
                a_in[i] += g * (self.est_v[i] - rv[i]) / dt
        for i in range(3):
            rv[i] += a_in[i] * dt
            rp[i] += rv[i] * dt
        self.a_in = a_in


@dataclass(frozen=True)
class ControllerConfig:
    """[control]: the local controller's design (python-control) and its optional acceleration cap."""

    natural_frequency_hz: float = setting(5.0, "Hz", gt=0, lt=125, doc="closed-loop natural frequency (below "
                                                                      "a quarter of the 1 kHz Nyquist rate)")
    zeta: float = setting(0.8, "", gt=0, le=2, doc="closed-loop damping ratio")
    # Optional cap (m/s^2, 0 = off) on the acceleration the controller asks for, e.g. the traction
    # limit 0.5 mu_peak g = 3.9 m/s^2. Off by default: measured, it helps the traction-controlled
    # sprint and wet patch but ruins the sprint without traction control (the capped feedback can no
    # longer hold the heading while a spinning wheel corrupts the odometry); see the README.
    accel_limit: float = setting(0.0, "m/s^2", ge=0, doc="cap on the commanded acceleration (0: off)")

    def __post_init__(self):
        validate(self, "control")


class Controller(Block):
    """The local controller C (feedforward + PID in the local frame, gains designed with
    python-control) and the allocation T_in -> wheel torques -> motor voltages (cosim.control)."""

    inputs = (Port("ref_p", "m | rad"), Port("ref_v", "m/s | rad/s"), Port("a_in", "m/s^2 | rad/s^2"),
              Port("est_p", "m | rad"), Port("est_v", "m/s | rad/s"),
              Port.optional("w_meas", None, "m/s", "measured rim speeds for the back-EMF (wheel method)"))
    outputs = (Port("out", "", "cosim.control.local_controller.ControlOutput"), Port("U", "V", "voltages"),
               Port("mu_used", "", "friction the feed-forward torques use at the static load"),
               Port("limited", "", "the wheel method's limiter scaled the command down"))
    topics = {"/control": {"ref_x": "drift:ref_p[0]", "ref_y": "drift:ref_p[1]", "ref_phi": "drift:ref_p[2]",
                           "ref_vx": "drift:ref_v[0]", "ref_vy": "drift:ref_v[1]", "ref_phidot": "drift:ref_v[2]",
                           "err_x": "out.err_local[0]", "err_y": "out.err_local[1]", "err_phi": "out.err_local[2]",
                           "a_ff_local": "out.a_ff_local", "u_fb_local": "out.u_fb_local", "w_ref": "out.w_ref",
                           "U": "out.U"}}

    uses = ("wheel_traction?",)   # its force limits, with the wheel method

    @classmethod
    def from_context(cls, ctx) -> "Controller":
        from cosim.control.local_controller import LocalController

        ctl = LocalController(ctx.design.gains, ctx.alloc, accel_limit=ctx.controller_cfg.accel_limit)
        wt = ctx.blocks.get("wheel_traction")
        if wt is not None:
            ctl.limiter = wt.tc.limit   # the allocation keeps to the wheels' force limits
        n_static = ctx.pp["m"] * ctx.pp["g"] / 3.0
        return cls(ctl, 1.0 / (ctx.r_wheel * n_static))

    def __init__(self, controller, mu_per_torque: float):
        self.controller = controller
        self._k = mu_per_torque   # 1 / (r_wheel * static load)
        self.out = None
        self.U = [0.0, 0.0, 0.0]

    def step(self, t_ns: int, ref_p, ref_v, a_in, est_p, est_v, w_meas) -> None:
        self.out = self.controller.step(ref_p, ref_v, a_in, est_p, est_v, w_meas)
        self.U = self.out.U

    @property
    def limited(self) -> bool:
        """The wheel method's limiter scaled this tick's command down (False without the method)."""
        lim = self.controller.last_limit
        return lim is not None and lim.scale < 1.0

    @property
    def mu_used(self) -> tuple[float, float, float]:
        """Computed when read (the fused observer reads it, except with the wheel method)."""
        if self.out is None:
            return (0.0, 0.0, 0.0)
        tau, k = self.out.tau, self._k
        return (abs(tau[0]) * k, abs(tau[1]) * k, abs(tau[2]) * k)


def check_model_parameters(pp: dict, mp: dict) -> None:
    """The controller's model uses these before the FMUs check them: name the scenario's field."""
    for where, values, names in (("plant", pp, ("m", "J_z", "r_wheel", "J_wheel", "R[1]", "R[2]", "R[3]")),
                                 ("motor", mp, ("R", "L", "k_t", "gear_ratio", "U_max", "I_max"))):
        for name in names:
            if not values[name] > 0:
                raise CosimError(f"{where}.{name}: must be > 0, got {values[name]!r}")
    if not 0 < mp["gear_efficiency"] <= 1:
        raise CosimError(f"motor.gear_efficiency: must be in (0, 1], got {mp['gear_efficiency']!r}")
