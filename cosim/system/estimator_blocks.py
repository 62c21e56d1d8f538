"""The state estimate as blocks: the estimator picked by `estimator.kind` (the Kalman observer, encoder
odometry + vision, or ground truth), the fused observer (accelerometer + gated encoders + vision),
and the report's slip test (accelerometer against the command, listing 7.2)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from observers.odometry_vision import OdometryEstimator, StateEstimate
from cosim.motion.traction import detect_slip
from cosim.config.fields import read, reject_unknown, setting, spec_of
from cosim.system.block import Block, Port
from cosim.system.motion_blocks import SlipTestConfig

_ESTIMATE = Port("estimate", "SI", "pose, velocity, acceleration (global), covariance, odometry offset")


class KalmanEstimator(Block):
    """estimator.kind = "observer": the Kalman observer on encoders and vision (observers.kalman)."""

    inputs = (Port("counts", "", "encoder counts"), Port("frames", "", "vision frames of this tick"))
    outputs = (_ESTIMATE,)
    topics = {"/observer": {**{f: f"estimate.{f}" for f in ("x", "y", "phi", "vx", "vy", "phidot", "ax",
                                                                 "ay", "phiddot", "var", "a_local")},
                            "slip_x": "slip_test:obs_slip[0]", "slip_y": "slip_test:obs_slip[1]"}}

    uses = ("accelerometer", "encoders")   # the mount and the encoders' resolution

    @classmethod
    def from_context(cls, ctx) -> "KalmanEstimator":
        from observers.noise_models import SensorModel

        v, a, mount = ctx.vision_params, ctx.acc_params, ctx.blocks["accelerometer"].mount
        model = SensorModel(
            counts_per_rev=ctx.blocks["encoders"].counts_per_rev, r_wheel=ctx.r_wheel, R=ctx.R,
            vision_std_xy=v.sigma_xy, vision_std_phi=v.sigma_phi, vision_latency=v.latency_s,
            vision_rate=v.rate_hz, acc_noise_std=a.noise_std, acc_bias_std=a.bias_std, acc_r=mount.r,
            acc_rpy=mount.rpy, g=ctx.pp["g"])
        return cls(model, ctx.robot.pose0)

    def __init__(self, model, pose0):
        from observers.kalman import KalmanObserver, ObserverParams

        self.model = model
        self.observer = KalmanObserver(ObserverParams(model=model, initial_pose=tuple(pose0)))
        self.estimate = None

    def step(self, t_ns: int, counts, frames) -> None:
        self.estimate = self.observer.step(t_ns, counts, frames)


class OdometryEstimatorBlock(Block):
    """estimator.kind = "odometry": encoder odometry corrected by vision (observers.odometry_vision)."""

    inputs = KalmanEstimator.inputs
    outputs = (_ESTIMATE,)

    uses = ("encoders",)   # the encoders' resolution

    @classmethod
    def from_context(cls, ctx) -> "OdometryEstimatorBlock":
        return cls(ctx.r_wheel, ctx.R, ctx.blocks["encoders"].counts_per_rev, ctx.robot.pose0,
                   ctx.design.gains.velocity_window)

    def __init__(self, r_wheel, R, counts_per_rev, pose0, velocity_window: int):
        self.estimator = OdometryEstimator(r_wheel, R, counts_per_rev, *pose0, velocity_window=velocity_window)
        self.estimate = None

    def step(self, t_ns: int, counts, frames) -> None:
        self.estimate = self.estimator.step(t_ns, counts, frames)


class TruthEstimator(Block):
    """estimator.kind = "truth": ground truth in place of an estimate. Not a sensor: the oracle of
    `cosim bound` (what a controller could do with perfect information). For the wheel method it also
    gives the plant's own slips, local accelerations, contact forces and rim speeds."""

    inputs = (Port("out", "", "the plant's outputs (PLANT_OUTPUTS order)"),)
    outputs = (_ESTIMATE, Port("slip", "", "true slips"), Port("a_local", "m/s^2", "true acceleration, local"),
               Port("force", "N", "true contact forces"), Port("rim", "m/s", "true rim speeds"),
               Port("ground", "m/s", "true contact-point speeds along the drive directions"))

    @classmethod
    def from_context(cls, ctx) -> "TruthEstimator":
        return cls(ctx.r_wheel, ctx.alloc)

    def __init__(self, r_wheel: float, alloc):
        self.r_wheel, self.alloc = r_wheel, alloc
        self.estimate = None

    def step(self, t_ns: int, out) -> None:
        self.estimate = StateEstimate(*out[0:9])
        c, s = math.cos(out[2]), math.sin(out[2])
        self.slip, self.force = out[15:18], out[18:21]
        self.a_local = (c * out[6] + s * out[7], -s * out[6] + c * out[7])
        self.rim = [w * self.r_wheel for w in out[12:15]]
        self.ground = self.alloc.wheel_speeds((c * out[3] + s * out[4], -s * out[3] + c * out[4], out[5]))


class Fused(Block):
    """The fused observer (observers.fused), in every run, logged on /fused: the accelerometer
    (compensated with the last tick's yaw rate and acceleration) drives the velocity; each wheel's rim
    speed is a measurement gated by its own innovation; the yaw model takes the wheel torques from
    the amplifiers' measured currents of the last step; late vision corrects through a pose offset."""

    inputs = (Port("counts", "", "encoder counts"), Port("frames", "", "vision frames"),
              Port("f", "m/s^2", "accelerometer sample"),
              Port("mu_used", "", "friction the last command used per wheel (|f| / N)"),
              Port("current", "A", "measured motor currents of the last step"))
    outputs = (Port("estimate", "SI", "the fused estimate (observers.fused.FusedEstimate)"),
               Port("a_local", "m/s^2", "compensated accelerometer, local x, y (, phi)"),
               Port("slip", "", "estimated slips"),
               Port("force", "N", "contact forces from the motor torques"), Port("rim", "m/s", "rim speeds"),
               Port("ground", "m/s", "contact-point speeds along the drive directions"))
    topics = {"/fused": {f: f"estimate.{f}" for f in ("x", "y", "phi", "vx", "vy", "phidot", "ax", "ay",
                                                      "rim", "ground", "slip", "gated", "innovation")}}

    uses = ("encoders", "accelerometer")   # the encoders' resolution, the accelerometer's compensation

    @classmethod
    def from_context(cls, ctx) -> "Fused":
        pp = ctx.pp
        params = cls.params(
            ctx.estimator.fused, r_wheel=ctx.r_wheel, R=ctx.R, counts_per_rev=ctx.blocks["encoders"].counts_per_rev,
            acc_noise_std=ctx.acc_params.noise_std, vision_std_xy=ctx.vision_params.sigma_xy,
            J_wheel=pp["J_wheel"], J_z=pp["J_z"], initial_pose=tuple(ctx.robot.pose0))
        return cls(params, ctx.blocks["accelerometer"].compensator, ctx.alloc)

    def __init__(self, params, compensator, alloc):
        from observers.fused import FusedObserver

        self.observer = FusedObserver(params)
        self.comp, self.alloc = compensator, alloc
        self.estimate = None

    @staticmethod
    def params(opts: tuple, **model) -> object:
        """FusedParams from the model's values and the scenario's estimator.fused.<name> options."""
        from observers.fused import FusedParams

        section = dict(opts)
        params = read(FusedParams, section, "estimator.fused", **{k: v for k, v in model.items() if k not in section})
        reject_unknown(section, "estimator.fused", "known: " + ", ".join(
            sorted(f.name for f in dataclasses.fields(FusedParams) if spec_of(f).settable is True)))
        return params

    def step(self, t_ns: int, counts, frames, f, mu_used, current) -> None:
        prev = self.estimate
        a_acc = self.a_local = (self.comp.compensate_one(f, prev.phidot, prev.phiddot)
                                if prev is not None else self.comp.compensate_one(f, 0.0, 0.0))
        # the amplifiers' measured currents of the last step -> wheel torques (the yaw model)
        tau_w = self.alloc.wheel_torques(current, self.observer._rim_f)
        fe = self.estimate = self.observer.step(t_ns, counts, frames, a_acc, mu_used, tau_w)
        self.slip, self.force, self.rim, self.ground = fe.slip, fe.force, [fe.rim[i] for i in range(3)], fe.ground


#: estimator.kind -> its block (the table's choice)
ESTIMATORS = {"observer": KalmanEstimator, "odometry": OdometryEstimatorBlock, "truth": TruthEstimator}


@dataclass(frozen=True)
class EstimatorConfig:
    """[estimator]: kind, and fused.<name> for the fused observer's tuning (observers.fused.FusedParams)."""

    kind: str = setting("observer", choices=tuple(ESTIMATORS),
                        doc="observer: the Kalman observer on encoders and vision; odometry: encoder "
                            "odometry reset by vision; truth: the plant's state")
    fused: tuple = field(default=(), metadata={"listed": False})   # ((name, value), ...): FusedParams reads them

    @classmethod
    def from_section(cls, est: dict) -> "EstimatorConfig":
        est = dict(est)
        fused = tuple((k[len("fused."):], est.pop(k)) for k in [k for k in est if k.startswith("fused.")])
        cfg = read(cls, est, "estimator", fused=fused)
        reject_unknown(est, "estimator")
        return cfg


class SlipTest(Block):
    """The report's slip test: the compensated accelerometer (global, times the imposed "error + 1")
    against a_in, per global axis (`detect_slip`); with the Kalman observer also the observer-vs-
    matched-accelerometer test (observers.slip_detection), the planner's flags when slip_source =
    "observer". With the wheel method its flags drive nothing; it then runs only for the log."""

    inputs = (_ESTIMATE, Port("f", "m/s^2", "accelerometer sample"),
              Port("accel_error", "", 'the report\'s imposed "error + 1" (x, y)'),
              Port("a_in", "m/s^2", "commanded acceleration after drift control (last tick), global x, y (, phi)"))
    outputs = (Port("a_body_x", "m/s^2"), Port("a_body_y", "m/s^2"), Port("slip", "", "raw slip flags (x, y)"),
               Port("obs_slip", "", "observer slip flags (x, y)"), Port("a_meas", "m/s^2"),
               Port("a_in_cmp", "m/s^2"), Port("source", "", "slip detector"))

    uses = ("estimator?", "accelerometer")   # the Kalman observer's model, the accelerometer's mount

    @classmethod
    def from_context(cls, ctx) -> "SlipTest":
        detector = None
        est = ctx.blocks.get("estimator")
        if isinstance(est, KalmanEstimator):   # its model, and the observer-vs-accelerometer test
            from observers.slip_detection import SlipDetector

            detector = SlipDetector(est.model, mount=ctx.blocks["accelerometer"].mount)
        return cls(ctx.slip_test, ctx.motion.options.traction.eps_slip, ctx.blocks["accelerometer"].compensator,
                   detector, ctx.dt)

    def __init__(self, cfg: SlipTestConfig, eps_slip: float, compensator, detector, dt: float):
        from observers.slip_detection import Debounce

        self.cfg, self.eps, self.comp, self.detector, self.dt = cfg, eps_slip, compensator, detector, dt
        self.source = cfg.slip_source
        # the master tests per global axis (with the imposed error); same debounce as the detector
        self._debounce = Debounce(detector.min_ticks) if detector is not None else None
        self._f_meas, self._f_in = [0.0, 0.0], [0.0, 0.0]
        self.slip, self.obs_slip = (False, False), (False, False)
        self.a_meas = self.a_in_cmp = (0.0, 0.0)

    def step(self, t_ns: int, estimate, f, accel_error, a_in) -> None:
        est, a_in = estimate, (a_in[0], a_in[1])
        c, s = math.cos(est.phi), math.sin(est.phi)
        ex, ey = accel_error
        obs_slip = None
        if self.detector is not None:
            # Observer (the wheels' story) vs the matched accelerometer (the body's), per global axis;
            # the imposed error acts on the measured side, as it does in the report's test. The
            # detector compensates the sample with the same mount: its a_acc_local is reused.
            r = self.detector.step(est, f)
            a_local = tuple(r.a_acc_local.tolist())   # Python floats, as float() of each gave
            m0, m1 = r.a_acc_matched.tolist()
            thr0, thr1 = r.threshold.tolist()
            rx = est.ax - (c * m0 - s * m1) * ex
            ry = est.ay - (s * m0 + c * m1) * ey
            obs_slip = self._debounce(abs(rx) > thr0, abs(ry) > thr1)
        else:
            ax, ay, _ = self.comp.compensate_one(f, est.phidot, est.phiddot)
            a_local = (ax, ay)
        self.a_body_x, self.a_body_y = a_local
        self.obs_slip = obs_slip
        a_meas = ((c * a_local[0] - s * a_local[1]) * ex, (s * a_local[0] + c * a_local[1]) * ey)
        if self.cfg.filter_s > 0.0:
            g = self.dt / (self.cfg.filter_s + self.dt)
            fm, fi = self._f_meas, self._f_in
            for i in range(2):
                fm[i] += g * (a_meas[i] - fm[i])
                fi[i] += g * (a_in[i] - fi[i])
            a_cmp, a_ref = fm, fi
        else:
            a_cmp, a_ref = a_meas, a_in
        self.a_meas, self.a_in_cmp = tuple(a_cmp), tuple(a_ref)
        if not self.cfg.enabled:
            self.slip = (False, False)
        elif self.cfg.slip_source == "observer":
            self.slip = obs_slip
        else:
            one, eps = self.cfg.one_sided, self.eps
            self.slip = (detect_slip(a_cmp[0], a_ref[0], eps, one), detect_slip(a_cmp[1], a_ref[1], eps, one))
