"""The motion software of figure 3.1 as blocks: the run's inputs (what the scenario's events change),
trajectory preprocessor, planner with the report's traction controller, parking brake, phimaker."""

from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.errors import CosimError
from cosim.motion.options import MODES, MotionOptions, apply_overrides
from cosim.motion.parking_brake import parking_brake
from cosim.motion.phimaker import PhiMaker
from cosim.motion.planner import TrajectoryPlanner
from cosim.motion.preprocessor import DRIBBLING, DRIVING, MotionLimits, TrajectoryPreprocessor
from cosim.config.fields import keys, read, setting, validate
from cosim.system.block import Block, Port

TRACTION_METHODS = ("report", "fixed", "wheel")


class Inputs(Block):
    """The inputs of a run that the scenario's events change (through cosim.run.manipulators): the
    planner's goal, the surface under each wheel, the external force, the imposed "error + 1"."""

    passive = True   # the manipulators (and scripts, between ticks) change `run_inputs`
    outputs = (Port("target", "m | rad | m/s", "goal x, y, phi, vx, vy (global)"),
               Port("mu_scale", "", "surface friction factor under each wheel"),
               Port("force", "N | N*m", "external Fx, Fy (global), M"),
               Port("accel_error", "", 'imposed "error + 1" on the measured acceleration (x, y)'))

    @classmethod
    def from_context(cls, ctx) -> "Inputs":
        return cls(ctx.run_inputs)

    def __init__(self, run_inputs):
        self.run_inputs = run_inputs

    def step(self, t_ns: int) -> None:
        pass

    target = property(lambda self: self.run_inputs.target)
    mu_scale = property(lambda self: self.run_inputs.mu_scale)
    force = property(lambda self: self.run_inputs.force)
    accel_error = property(lambda self: self.run_inputs.accel_error)


@dataclass(frozen=True)
class PlannerConfig:
    """[planner]: the mode, the driving limits and dribbling; the section's other keys are the named
    options of cosim.motion.options."""

    mode: str = setting("report", choices=MODES, doc="report: the report's behaviour; fixed: every fix on")
    a_max: float = setting(DRIVING.a_max, "m/s^2", gt=0, le=100,
                           plausible=(0.01, 50.0, "planner acceleration limit"), doc="driving acceleration limit")
    v_max: float = setting(DRIVING.v_max, "m/s", gt=0, le=100, plausible=(0.01, 20.0, "planner speed limit"),
                           doc="driving speed limit")
    dribbling: bool = setting(False, doc="the dribbling limits instead of the driving ones")

    def __post_init__(self):
        validate(self, "planner")


@dataclass(frozen=True)
class SlipTestConfig:
    """[traction] keys of the report's slip test (listing 7.2). The test compares the measured
    acceleration with a_in, the commanded one, sample by sample. Closed-loop, the robot follows a step
    of a_in only within the controller's bandwidth and the accelerometer is noisy, so the raw test
    raises false alarms at every planner switch. Named fixes ("fixed" mode defaults): low-pass both
    signals with the same first-order filter `filter_s` (equal filters keep a lasting slip difference
    intact and delay its detection by about filter_s), and `one_sided` (only a shortfall against the
    command is slip, see detect_slip)."""

    enabled: bool = setting(False, doc="traction control on")
    slip_source: str = setting("report", choices=("report", "observer"),
                               doc="the report's accelerometer test, or the observer's")
    filter_s: float = setting(0.0, "s", ge=0, le=1, doc="low-pass of both signals (fixed mode: 0.02)")
    one_sided: bool = setting(False, doc="only a shortfall is slip (fixed mode: true)")

    def __post_init__(self):
        validate(self, "traction")


@dataclass(frozen=True)
class TractionMethod:
    """traction.method: "report" / "fixed" = the report's safety factor (listings 7.2-7.8) in that mode;
    "wheel" = per-wheel slip control (cosim/control/wheel_traction.py). Default: the planner's mode."""

    method: str = setting("report", choices=TRACTION_METHODS,
                          doc="report | fixed: the report's safety factor; wheel: per-wheel slip control "
                              "(default: planner.mode)")


@dataclass(frozen=True)
class MotionConfig:
    """[planner] and [traction], read here and only here: the planner's mode, limits and dribbling
    (`PlannerConfig`), traction.method, the slip test (`SlipTestConfig`), and the rest of both
    sections: the named options of cosim.motion.options, or with the "wheel" method the [traction]
    rest are its own options (cosim.control.wheel_traction.WheelTractionParams)."""

    planner: PlannerConfig
    method: str
    slip_test: SlipTestConfig
    options: MotionOptions
    wheel: object | None   # WheelTractionParams with the wheel method

    @property
    def mode(self) -> str:
        return self.planner.mode

    @property
    def limits(self) -> MotionLimits:
        return MotionLimits(self.planner.v_max, self.planner.a_max, DRIVING.w_max, DRIVING.dw_max)

    @property
    def dribbling(self) -> bool:
        return self.planner.dribbling

    @classmethod
    def from_sections(cls, planner: dict, traction: dict) -> "MotionConfig":
        planner, traction = dict(planner), dict(traction)
        pc = read(PlannerConfig, planner, "planner")
        fixed = pc.mode == "fixed"
        # traction.method: "report" / "fixed" = the report's safety factor (listings 7.2-7.8) in the
        # planner's mode, unchanged; "wheel" = per-wheel slip control (cosim/control/wheel_traction.py)
        method = read(TractionMethod, traction, "traction", **({} if "method" in traction else
                                                               {"method": pc.mode})).method
        slip = read(SlipTestConfig, traction, "traction",
                    **{k: v for k, v in (("filter_s", 0.02 if fixed else 0.0), ("one_sided", fixed))
                       if k not in traction})
        overrides = {"mode": pc.mode, **{f"planner.{k}": v for k, v in planner.items()}}
        wheel = None
        if method == "wheel":
            from cosim.control.wheel_traction import WheelTractionParams

            wheel = read(WheelTractionParams, traction, "traction")
            for k in traction:
                raise CosimError(f"traction.{k}: not an option of the wheel method (known: "
                                 f"{', '.join(sorted(keys(WheelTractionParams)))})")
        else:
            overrides.update({f"traction.{k}": v for k, v in traction.items()})
        options = apply_overrides(MotionOptions(), overrides)
        return cls(pc, method, slip, options, wheel)




class Preprocessor(Block):
    """Trajectory preprocessor: the limits of the mode (driving or dribbling)."""

    outputs = (Port("limits", "m/s | m/s^2 | rad/s | rad/s^2", "v_max, a_max, w_max, dw_max"),)
    passive = True   # the mode (planner.dribbling) is the scenario's, fixed for the run

    @classmethod
    def from_context(cls, ctx) -> "Preprocessor":
        return cls(ctx.motion.limits, ctx.motion.dribbling)

    def __init__(self, driving: MotionLimits, dribbling: bool):
        self.pre = TrajectoryPreprocessor(driving, DRIBBLING)
        self.dribbling = dribbling
        self.limits = self.pre.limits(dribbling)

    def step(self, t_ns: int) -> None:
        self.limits = self.pre.limits(self.dribbling)


class Planner(Block):
    """The appendix C planner with the report's traction controller (safety factor on a_max): the
    acceleration toward the goal from the reference's state of the last tick."""

    inputs = (Port("target", "m | m/s", "goal"), Port("ref_p", "m", "reference pose (last tick)"),
              Port("ref_v", "m/s", "reference velocity (last tick)"), Port("limits", "", "preprocessor limits"),
              Port.optional("a_limit", math.inf, "m/s^2", "friction-aware limit on a_max (wheel method)"),
              Port.optional("slip", (False, False), "", "raw slip flags (x, y) for the traction controller"))
    outputs = (Port("out", "", "cosim.motion.planner.PlannerOutput"), Port("a_max", "m/s^2", "limit in use"),
               Port("v_max", "m/s", "limit in use"))
    topics = {
        "/planner": {"target_x": "inputs:target[0]", "target_y": "inputs:target[1]",
                     "target_vx": "inputs:target[3]", "target_vy": "inputs:target[4]",
                     **{f: f"out.{f}" for f in ("ax", "ay", "eta", "alpha", "case_x", "case_y", "overshoot_x",
                                                "overshoot_y")}},
        "/traction": {**{f: f"out.{f}" for f in ("slip_x", "slip_y", "safety_factor", "d_safety_factor", "a_max",
                                                 "roundmax_x", "roundmax_y")},
                      "source": "slip_test:source", "a_meas": "slip_test:a_meas", "a_in": "slip_test:a_in_cmp"},
    }

    @classmethod
    def from_context(cls, ctx) -> "Planner":
        return cls(ctx.motion.options, ctx.robot.robot_id)

    def __init__(self, options: MotionOptions, robot_id: int):
        self.planner = TrajectoryPlanner(options.planner, options.traction)
        self.robot_id = robot_id
        self.out = None

    def step(self, t_ns: int, target, ref_p, ref_v, limits, a_limit, slip) -> None:
        tx, ty, _, tvx, tvy = target
        a_max = self.a_max = min(limits.a_max, a_limit)
        v_max = self.v_max = limits.v_max
        self.out = self.planner.step(tx, ty, tvx, tvy, ref_p[0], ref_p[1], ref_v[0], ref_v[1], v_max, a_max,
                                     self.robot_id, slip)


#: Planner cases that accelerate toward the goal (appendix C: 21 to v_max, 22 to a peak speed).
ACCEL_CASES = (21, 22)


class ParkingBrake(Block):
    """The parking brake: an axis with overshootflag 3 gets its acceleration amplified (x gain); the
    result is capped at a_limit where a limit is connected (the floor gives no more, wheel method).
    With a_drive connected (traction.drive_margin), a plan that accelerates (cases 21/22, none
    braking) is scaled from the planner's a_max to a_drive: the planner decides when to brake with
    the braking limit, the robot accelerates with what the wheels give driving."""

    inputs = (Port("plan", "", "planner output"),
              Port.optional("a_limit", math.inf, "m/s^2", "what the floor can give"),
              Port.optional("a_drive", math.inf, "m/s^2", "the accelerating phases' limit"))
    outputs = (Port("ax", "m/s^2"), Port("ay", "m/s^2"))
    topics = {"/parking_brake": {}}

    @classmethod
    def from_context(cls, ctx) -> "ParkingBrake":
        return cls(ctx.motion.options.planner.parking_gain)

    def __init__(self, gain: float):
        self.gain = gain
        self.ax = self.ay = 0.0

    def step(self, t_ns: int, plan, a_limit, a_drive) -> None:
        ax, ay = parking_brake(plan.ax, plan.ay, plan.overshoot_x, plan.overshoot_y, self.gain)
        cx, cy = plan.case_x, plan.case_y
        if (a_drive != a_limit and math.isfinite(a_drive) and (cx in ACCEL_CASES or cy in ACCEL_CASES)
                and cx in (-1, *ACCEL_CASES) and cy in (-1, *ACCEL_CASES)
                and plan.overshoot_x == 0 and plan.overshoot_y == 0 and plan.a_max > 0.0):
            if plan.a_max < a_limit:   # the scenario's a_max binds the accelerating phases too
                a_drive = min(a_drive, plan.a_max)
            f = a_drive / plan.a_max
            ax, ay = ax * f, ay * f
            a_limit = a_drive
        n = math.hypot(ax, ay)
        if n > a_limit:
            ax, ay = ax * a_limit / n, ay * a_limit / n
        self.ax, self.ay = ax, ay


class Phimaker(Block):
    """The rotation planner: yaw acceleration toward the goal heading from the reference's heading and
    rate of the last tick."""

    inputs = (Port("target", "rad", "goal (phi = target[2])"), Port("ref_p", "rad"), Port("ref_v", "rad/s"),
              Port("limits", "", "preprocessor limits"),
              Port.optional("phi_offset", 0.0, "rad", "heading offset on the goal's (the wheel method's push mode)"))
    outputs = (Port("out", "", "cosim.motion.phimaker.PhiOutput"),)
    topics = {"/phimaker": {"target_phi": "inputs:target[2]", "phi_ref": "drift:ref_p[2]",
                            "phidot_ref": "drift:ref_v[2]", "phiddot": "out.phiddot", "case": "out.case"}}

    @classmethod
    def from_context(cls, ctx) -> "Phimaker":
        return cls(ctx.motion.options)

    def __init__(self, options: MotionOptions):
        self.phimaker = PhiMaker(options.planner)
        self.out = None

    def step(self, t_ns: int, target, ref_p, ref_v, limits, phi_offset) -> None:
        self.out = self.phimaker.step(target[2] + phi_offset, ref_p[2], ref_v[2], limits.w_max, limits.dw_max)
