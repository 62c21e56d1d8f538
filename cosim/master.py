"""The co-simulation master: three DCMotor FMUs and the TurtlePlant FMU at 1 kHz, closed by the
report's motion scheme (figure 3.1) running on sensor data, every signal logged to MCAP.

Per tick k (t_k = k * 1 ms, integer ns):
  1. read the plant's outputs at t_k (one batched get);
  2. sensors (encoders, vision, accelerometer) -> state estimate;
  3. scenario events due at t_k act through `Manipulators` (targets, surface, forces, imposed errors);
  4. preprocessor -> slip detection -> planner (with traction controller) -> parking brake, phimaker;
  5. reference integration with drift control -> local controller C -> T_in -> motor voltages;
  6. log the tick; then Gauss-Seidel stepping: motors first (U, w_wheel at t_k), their torques at
     t_k+1 into the plant, plant step. Every FMI status is checked by `cosim.fmu`.

The motion stack and the estimators are plain Python objects (no fmpy); this module only wires them.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from cosim import __version__
from cosim.control.allocation import Allocation, AllocationParams
from cosim.control.design import design as design_controller
from cosim.control.local_controller import LocalController
from cosim.errors import CosimError, require_finite
from cosim.estimator import OdometryEstimator, StateEstimate
from cosim.manipulators import Manipulators, RunInputs
from cosim.motion.options import MotionOptions, apply_overrides
from cosim.motion.parking_brake import parking_brake
from cosim.motion.phimaker import PhiMaker
from cosim.motion.planner import TrajectoryPlanner
from cosim.motion.preprocessor import DRIVING, DRIBBLING, MotionLimits, TrajectoryPreprocessor
from cosim.motion.traction import detect_slip
from cosim.interrupts import DeferredInterrupts
from cosim.output import OutputFile
from cosim.scenario import Scenario, scenario_file
from cosim.sensors import Accelerometer, AccelerometerParams, Encoders, Vision, VisionParams

TICK_NS = 1_000_000
TS = 1e-3
#: Sane ranges of the sensor parameters a scenario may set: (low, high, text for the error).
SENSOR_RANGES = {
    "rate_hz": (0.0, 1000.0, "in (0, 1000] Hz"), "latency_s": (0.0, 10.0, "in [0, 10] s"),
    "sigma_xy": (0.0, 10.0, "in [0, 10] m"), "sigma_phi": (0.0, 3.2, "in [0, pi] rad"),
    "drop_probability": (0.0, 0.999, "in [0, 0.999]"),
    "noise_std": (0.0, 100.0, "in [0, 100] m/s^2"), "bias_std": (0.0, 100.0, "in [0, 100] m/s^2"),
}
#: Offset changes (x, y in m, phi in rad) below which they count as vision noise for drift control.
OFFSET_NOISE = (0.01, 0.01, 0.02)

PLANT_OUTPUTS = (
    ["x", "y", "phi", "vx", "vy", "phidot", "ax", "ay", "phiddot"]
    + [f"wheel[{i}].{v}" for v in ("angle", "w", "slip", "F", "N") for i in (1, 2, 3)]
    + ["acc.f[1]", "acc.f[2]", "acc.f[3]"]
)
PLANT_INPUTS = ([f"wheel[{i}].tau" for i in (1, 2, 3)] + [f"wheel[{i}].mu_scale" for i in (1, 2, 3)]
                + ["F_ext[1]", "F_ext[2]", "M_ext"])
MOTOR_INPUTS = ["U_cmd", "w_wheel"]
MOTOR_OUTPUTS = ["tau_wheel", "i", "w_motor", "P_elec"]

#: The declared connections between FMUs (source instance, output) -> (target instance, input).
#: The exchange in `step()` is derived from this list (`_connection_indices`).
CONNECTIONS = (
    [((f"motor{i}", "tau_wheel"), ("plant", f"wheel[{i}].tau")) for i in (1, 2, 3)]
    + [(("plant", f"wheel[{i}].w"), (f"motor{i}", "w_wheel")) for i in (1, 2, 3)]
)
INSTANCES = ("plant", "motor1", "motor2", "motor3")
MOTOR_NAMES = INSTANCES[1:]
_OUTPUTS = {"plant": PLANT_OUTPUTS, "motor": MOTOR_OUTPUTS}
_INPUTS = {"plant": PLANT_INPUTS, "motor": MOTOR_INPUTS}


def _connection_indices() -> dict[str, list[tuple[int, str, int]]]:
    """For each target instance: (input index, source instance, output index) per connection, as
    positions in the batched input/output vectors. Raises if a connection names an unknown variable."""
    table: dict[str, list[tuple[int, str, int]]] = {name: [] for name in INSTANCES}
    for (src, out), (dst, inp) in CONNECTIONS:
        kind_src, kind_dst = src.rstrip("123"), dst.rstrip("123")
        table[dst].append((_INPUTS[kind_dst].index(inp), src, _OUTPUTS[kind_src].index(out)))
    return table


@dataclass
class Summary:
    scenario: str
    seed: int
    sim_time_s: float
    wall_time_s: float
    time_to_target_s: float | None
    final_error_m: float
    peak_wheel_slip: float
    lowest_safety_factor: float
    completed: bool
    log_path: str | None
    error: str | None = None
    overshoot_m: float = 0.0            # past the target along the line to it (cosim.quality)
    max_lateral_m: float = 0.0          # off that line
    heading_excursion_rad: float = 0.0  # largest |phi - phi_ref|
    peak_slip_after_50ms: float = 0.0   # true wheel slip, after the first 50 ms
    given_back_m: float = 0.0           # largest retreat along the line (e.g. to a push)

    @property
    def real_time_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else float("inf")

    def rows(self) -> list[tuple[str, str]]:
        ttt = "not reached" if self.time_to_target_s is None else f"{self.time_to_target_s:.3f} s"
        return [
            ("scenario", f"{self.scenario} (seed {self.seed})"),
            ("simulated", f"{self.sim_time_s:.3f} s" + ("" if self.completed else " (stopped early)")),
            ("time to target", ttt),
            ("final position error", f"{self.final_error_m * 1000:.1f} mm"),
            ("peak wheel slip", f"{self.peak_wheel_slip:.3f}"),
            ("lowest safety factor", f"{self.lowest_safety_factor:.2f}"),
            ("overshoot / max |lateral|", f"{self.overshoot_m * 1000:.1f} mm / {self.max_lateral_m * 1000:.1f} mm"),
            ("heading excursion", f"{math.degrees(self.heading_excursion_rad):.2f} deg"),
            ("real-time factor", f"{self.real_time_factor:.1f}x"),
            ("log", self.log_path or "(none)"),
        ]

    def table(self) -> str:
        w = max(len(k) for k, _ in self.rows())
        return "\n".join(f"  {k:<{w}}  {v}" for k, v in self.rows())


@dataclass
class TickState:
    """What the loop computed at one tick; handed to the per-tick callback of `run()`."""
    k: int
    t_ns: int
    plant: dict[str, float]
    estimate: object
    planner: object
    a_ref: tuple[float, float, float]
    U: list[float]
    log: dict[str, dict] = field(default_factory=dict)


def _num(field: str, value) -> float:
    """A finite number from a scenario value, or a CosimError naming the field."""
    if isinstance(value, bool):
        raise CosimError(f"{field}: expected a number, got {value!r}")
    return require_finite(field, value)


def _flag(field: str, value) -> bool:
    if not isinstance(value, bool):
        raise CosimError(f"{field}: expected true or false, got {value!r}")
    return value


def _params_split(section: dict, known: set[str]) -> tuple[dict, dict]:
    """The master's own keys of a section, and the rest (motion-stack options)."""
    return ({k: v for k, v in section.items() if k in known},
            {k: v for k, v in section.items() if k not in known})


class Simulation:
    """One run of a scenario. Build it, then `run()`; or drive it yourself with `start()`, `step()`
    and `finish()` (what `run()` does), e.g. to change inputs from a script between ticks. Ctrl-C,
    SIGTERM and SIGHUP act only between ticks (cosim.interrupts), also in a loop of your own.
    allow_unphysical: run values outside the physical ranges of cosim/plausibility.py."""

    def __init__(self, scenario: Scenario, log_path: str | Path | None = None,
                 fmu_paths: dict[str, Path] | None = None, validate_log: bool = False,
                 allow_unphysical: bool = False):
        from cosim.build_fmus import ensure_fmus, fmu_hashes

        self.scenario = sc = scenario
        self.allow_unphysical = bool(allow_unphysical)
        if not self.allow_unphysical:  # values no robot like the Turtle has (cosim/plausibility.py)
            from cosim.plausibility import check as check_plausible

            check_plausible(sc)
        self.log_path = Path(log_path) if log_path else None
        self.validate_log = validate_log
        self.fmu_paths = fmu_paths or ensure_fmus()
        # The log target: checked now (never an input file, never a directory), locked in start().
        self._output = (OutputFile(self.log_path, [scenario_file(sc), *self.fmu_paths.values()])
                        if self.log_path else None)
        if self._output is not None:
            self._output.probe()   # another run writing the target: refused before any work
        self._interrupts = DeferredInterrupts()
        self.fmu_hashes = fmu_hashes()
        self.rng = np.random.default_rng(sc.seed)
        self.n_ticks = round(sc.duration_s * 1e9) // TICK_NS
        try:
            self._setup_robot(dict(sc.section("robot")))
            self._setup_motion(sc.section("planner"), sc.section("traction"))
            pp, mp = self._setup_parameters(sc.section("plant"), sc.section("motor"))
            vis_p, acc_p = self._setup_sensors(dict(sc.section("sensors")), pp)
            self._setup_control(dict(sc.section("control")), pp, mp)
            self._setup_estimator(dict(sc.section("estimator")), pp, vis_p, acc_p)
        except ValueError as exc:  # the blocks' own checks name the field; make them user errors
            raise CosimError(str(exc)) from None
        self.manipulators = Manipulators(sc.events)
        self.inputs = RunInputs(target=(self._pose0[0], self._pose0[1], self._pose0[2], 0.0, 0.0))

    def _setup_robot(self, robot: dict) -> None:
        rid = robot.pop("robot_id", 2)
        if type(rid) is not int or rid not in (1, 2, 3, 4, 5, 6):
            raise CosimError(f"robot.robot_id: expected 1..6 (1 = keeper), got {rid!r}")
        self.robot_id = int(rid)
        self._pose0 = [_num(f"robot.{k}", robot.pop(k, 0.0)) for k in ("x0", "y0", "phi0")]
        if robot:
            raise CosimError(f"robot: unknown field(s) {sorted(robot)}; allowed: robot_id, x0, y0, phi0")

    def _setup_motion(self, planner: dict, traction: dict) -> None:
        """[planner] and [traction]: the master's own keys here, the rest are motion options."""
        planner_sec, planner_opts = _params_split(planner, {"a_max", "v_max", "mode", "dribbling"})
        traction_sec, traction_opts = _params_split(
            traction, {"enabled", "slip_source", "filter_s", "one_sided", "method"})
        overrides = {"mode": planner_sec.get("mode", "report")}
        overrides.update({f"planner.{k}": v for k, v in planner_opts.items()})
        # traction.method: "report" / "fixed" = the report's safety factor (listings 7.2-7.8) in the
        # planner's mode, unchanged; "wheel" = per-wheel slip control (cosim/control/wheel_traction.py),
        # whose options are its own.
        mode = planner_sec.get("mode", "report")
        self.traction_method = traction_sec.get("method", mode if mode in ("report", "fixed") else "report")
        if self.traction_method not in ("report", "fixed", "wheel"):
            raise CosimError(f"traction.method: expected 'report', 'fixed' or 'wheel', got {self.traction_method!r}")
        self._wheel_opts = None
        if self.traction_method == "wheel":
            from cosim.control.wheel_traction import WheelTractionParams

            self._wheel_opts = WheelTractionParams.from_section(traction_opts)
        else:
            overrides.update({f"traction.{k}": v for k, v in traction_opts.items()})
        self.motion_options = apply_overrides(MotionOptions(), overrides)
        fixed = self.motion_options.mode == "fixed"
        self.traction_enabled = _flag("traction.enabled", traction_sec.get("enabled", False))
        self.wheel_method = self.traction_enabled and self.traction_method == "wheel"
        self.slip_source = traction_sec.get("slip_source", "report")
        if self.slip_source not in ("report", "observer"):
            raise CosimError(f"traction.slip_source: expected 'report' or 'observer', got {self.slip_source!r}")
        # The report's slip test (listing 7.2) compares the measured acceleration with a_in, the
        # commanded acceleration, sample by sample. Closed-loop, the robot follows a step of a_in only
        # within the controller's bandwidth and the accelerometer is noisy, so the raw test raises
        # false alarms at every planner switch. Named fixes ("fixed" mode defaults): low-pass both
        # signals with the same first-order filter traction.filter_s (equal filters keep a lasting
        # slip difference intact and delay its detection by about filter_s), and traction.one_sided
        # (only a shortfall against the command is slip, see detect_slip).
        self.slip_one_sided = _flag("traction.one_sided", traction_sec.get("one_sided", fixed))
        self.slip_filter_s = _num("traction.filter_s", traction_sec.get("filter_s", 0.02 if fixed else 0.0))
        if not 0.0 <= self.slip_filter_s <= 1.0:
            raise CosimError(f"traction.filter_s: expected 0..1 s, got {self.slip_filter_s!r}")
        # The scenario's a_max / v_max replace the driving limits of the preprocessor.
        v_max = _num("planner.v_max", planner_sec.get("v_max", DRIVING.v_max))
        a_max = _num("planner.a_max", planner_sec.get("a_max", DRIVING.a_max))
        for name, value in (("planner.v_max", v_max), ("planner.a_max", a_max)):
            if not 0 < value <= 100:
                raise CosimError(f"{name}: must be in (0, 100], got {value!r}")
        driving = MotionLimits(v_max, a_max, DRIVING.w_max, DRIVING.dw_max)
        self.preprocessor = TrajectoryPreprocessor(driving, DRIBBLING)
        self.dribbling = _flag("planner.dribbling", planner_sec.get("dribbling", False))
        self.planner = TrajectoryPlanner(self.motion_options.planner, self.motion_options.traction)
        self.phimaker = PhiMaker(self.motion_options.planner)

    def _setup_parameters(self, plant: dict, motor: dict) -> tuple[dict, dict]:
        """FMU parameters: the FMUs' own start values as defaults, the scenario's overrides by name."""
        from cosim.fmu import FmuInstance

        self._FmuInstance = FmuInstance
        x0, y0, phi0 = self._pose0
        # One source of truth for the start pose: [robot] x0, y0, phi0 sets the plant's initial state
        # and the estimator's, so the plant's own x0/y0/phi0 parameters are not settable.
        for name in ("x0", "y0", "phi0"):
            if name in plant:
                raise CosimError(f"plant.{name}: the start pose is set once, as robot.{name} (it sets both "
                                 f"the plant and the estimator); remove plant.{name}")
        self.plant_params = {"x0": x0, "y0": y0, "phi0": phi0, **plant}
        self.motor_params = dict(motor)
        self.plant_defaults = FmuInstance.default_parameters(self.fmu_paths["TurtlePlant"])
        self.motor_defaults = FmuInstance.default_parameters(self.fmu_paths["DCMotor"])
        for where, given, known in (("plant", self.plant_params, self.plant_defaults),
                                    ("motor", self.motor_params, self.motor_defaults)):
            for name, value in given.items():
                if name not in known:
                    raise CosimError(f"{where}.{name}: not a {'TurtlePlant' if where == 'plant' else 'DCMotor'} "
                                     f"parameter (known: {', '.join(sorted(known))})")
                given[name] = _num(f"{where}.{name}", value)
        pp = {**self.plant_defaults, **self.plant_params}
        mp = {**self.motor_defaults, **self.motor_params}
        self.R = (pp["R[1]"], pp["R[2]"], pp["R[3]"])
        self.r_wheel = pp["r_wheel"]
        return pp, mp

    def _setup_sensors(self, sens: dict, pp: dict) -> tuple[VisionParams, AccelerometerParams]:
        """Sensors, all drawing on the run's one seeded generator (design.md 3)."""
        def group(prefix: str, cls):
            known = [f.name for f in dataclasses.fields(cls)]
            given = {}
            for key in [k for k in sens if k.startswith(prefix)]:
                name = key[len(prefix):]
                if name not in known:
                    raise CosimError(f"sensors.{key}: unknown field; known: "
                                     f"{', '.join(prefix + k for k in known)}")
                given[name] = value = _num(f"sensors.{key}", sens.pop(key))
                lo, hi, rule = SENSOR_RANGES.get(name, (0.0, 1e3, "in [0, 1000]"))
                if not lo <= value <= hi or (name == "rate_hz" and value == 0):
                    raise CosimError(f"sensors.{key}: must be {rule}, got {value!r}")
            return cls(**given)

        vis_p = group("vision.", VisionParams)
        acc_p = group("accelerometer.", AccelerometerParams)
        if sens:
            raise CosimError(f"sensors: unknown field(s) {sorted(sens)}; use vision.* or accelerometer.*")
        self.encoders = Encoders()
        self.vision = Vision(self.rng, vis_p)
        self.accelerometer = Accelerometer(self.rng, acc_p)
        self.acc_mount = self._calibrate_accelerometer(pp)
        return vis_p, acc_p

    def _setup_control(self, ctl: dict, pp: dict, mp: dict) -> None:
        """Controller C, designed with python-control (cosim/control/design.py), and drift control."""
        fn = _num("control.natural_frequency_hz", ctl.pop("natural_frequency_hz", 5.0))
        zeta = _num("control.zeta", ctl.pop("zeta", 0.8))
        self.drift_deadband = _num("control.drift_deadband_m", ctl.pop("drift_deadband_m", 0.02))
        self.drift_tau = _num("control.drift_tau_s", ctl.pop("drift_tau_s", 0.05))
        self.offset_tau = _num("control.offset_tau_s", ctl.pop("offset_tau_s", 1.0))
        # Optional cap (m/s^2, 0 = off) on the acceleration the controller asks for, e.g. the traction
        # limit 0.5 mu_peak g = 3.9 m/s^2. Off by default: measured, it helps the traction-controlled
        # sprint and wet patch but ruins the sprint without traction control (the capped feedback can
        # no longer hold the heading while a spinning wheel corrupts the odometry); see the README.
        self.accel_limit = _num("control.accel_limit", ctl.pop("accel_limit", 0.0))
        if self.accel_limit < 0:
            raise CosimError(f"control.accel_limit: must be >= 0 (0 = off), got {self.accel_limit!r}")
        if ctl:
            raise CosimError(f"control: unknown field(s) {sorted(ctl)}")
        if self.drift_deadband < 0 or self.drift_tau <= 0 or self.offset_tau <= 0:
            raise CosimError("control: drift_deadband_m must be >= 0, drift_tau_s and offset_tau_s > 0")
        # The controller's model uses these before the FMUs check them: name the scenario's field.
        for where, values, names in (("plant", pp, ("m", "J_z", "r_wheel", "J_wheel", "R[1]", "R[2]", "R[3]")),
                                     ("motor", mp, ("R", "L", "k_t", "gear_ratio", "U_max", "I_max"))):
            for name in names:
                if not values[name] > 0:
                    raise CosimError(f"{where}.{name}: must be > 0, got {values[name]!r}")
        if not 0 < mp["gear_efficiency"] <= 1:
            raise CosimError(f"motor.gear_efficiency: must be in (0, 1], got {mp['gear_efficiency']!r}")
        self.controller_design = design_controller(fn, zeta, tau_e=mp["L"] / mp["R"])
        alloc = Allocation(AllocationParams(
            m=pp["m"], J_z=pp["J_z"], r_wheel=pp["r_wheel"], R=self.R, J_wheel=pp["J_wheel"],
            R_motor=mp["R"], k_t=mp["k_t"], gear_ratio=mp["gear_ratio"],
            gear_efficiency=mp["gear_efficiency"], U_max=mp["U_max"], I_max=mp["I_max"],
            b_visc=mp["b_visc"], tau_coul=mp["tau_coul"], w_coul=mp["w_coul"]))
        self.controller = LocalController(self.controller_design.gains, alloc, accel_limit=self.accel_limit)
        self.wheel_tc = None
        if self.wheel_method:
            from cosim.control.wheel_traction import WheelTraction

            self.wheel_tc = WheelTraction(self._wheel_opts, alloc, g=pp["g"], dt=TS)
            self.controller.limiter = self.wheel_tc.limit

    def _setup_estimator(self, est: dict, pp: dict, vis_p: VisionParams, acc_p: AccelerometerParams) -> None:
        """The state estimate: the Kalman observer (default) or encoder odometry + vision."""
        kind = est.pop("kind", "observer")
        # estimator.fused.<name>: the fused observer's tuning (observers.fused.FusedParams)
        fused_opts = {k[len("fused."):]: est.pop(k) for k in [k for k in est if k.startswith("fused.")]}
        if est:
            raise CosimError(f"estimator: unknown field(s) {sorted(est)}")
        self.estimator_kind = kind
        self.slip_detector = None
        if kind == "observer":
            from observers.kalman import KalmanObserver, ObserverParams
            from observers.noise_models import SensorModel
            from observers.slip_detection import Debounce, SlipDetector

            model = SensorModel(
                counts_per_rev=self.encoders.params.counts_per_wheel_rev, r_wheel=self.r_wheel, R=self.R,
                vision_std_xy=vis_p.sigma_xy, vision_std_phi=vis_p.sigma_phi, vision_latency=vis_p.latency_s,
                vision_rate=vis_p.rate_hz, acc_noise_std=acc_p.noise_std, acc_bias_std=acc_p.bias_std,
                acc_r=self.acc_mount.r, acc_rpy=self.acc_mount.rpy, g=pp["g"])
            self.estimator = KalmanObserver(ObserverParams(model=model, initial_pose=tuple(self._pose0)))
            self.slip_detector = SlipDetector(model, mount=self.acc_mount)
            # The master tests per global axis (with the imposed error); same debounce as the detector.
            self._obs_debounce = Debounce(self.slip_detector.min_ticks)
        elif kind == "odometry":
            if self.slip_source == "observer":
                raise CosimError("traction.slip_source: 'observer' needs estimator.kind = 'observer'")
            self.estimator = OdometryEstimator(
                self.r_wheel, self.R, self.encoders.params.counts_per_wheel_rev, *self._pose0,
                velocity_window=self.controller_design.gains.velocity_window)
        elif kind == "truth":
            # Ground truth in place of an estimate: not a sensor, the oracle of `cosim bound` (what
            # a controller could do with perfect information). The wheel method then also takes the
            # plant's own slips and accelerations.
            if self.slip_source == "observer":
                raise CosimError("traction.slip_source: 'observer' needs estimator.kind = 'observer'")
            self.estimator = None
        else:
            raise CosimError(f"estimator.kind: expected 'observer', 'odometry' or 'truth', got {kind!r}")
        # The fused observer (accelerometer + gated encoders + vision) runs in every run and is
        # logged on /fused; the wheel traction method also drives the controller with it.
        from observers.fused import FusedObserver, FusedParams

        known = {f.name for f in dataclasses.fields(FusedParams)} - {"r_wheel", "R", "counts_per_rev", "initial_pose"}
        for k in fused_opts:
            if k not in known:
                raise CosimError(f"estimator.fused.{k}: not a fused-observer option (known: {', '.join(sorted(known))})")
        self.fused = FusedObserver(FusedParams(**{**dict(
            r_wheel=self.r_wheel, R=self.R, counts_per_rev=self.encoders.params.counts_per_wheel_rev,
            acc_noise_std=acc_p.noise_std, vision_std_xy=vis_p.sigma_xy, J_wheel=pp["J_wheel"], J_z=pp["J_z"],
            initial_pose=tuple(self._pose0)), **fused_opts}))
        self._fe = None
        self._last_tau = (0.0, 0.0, 0.0)
        self._a_ref_last = (0.0, 0.0, 0.0)
        self._n_static = pp["m"] * pp["g"] / 3.0

    # ------------------------------------------------------------------ set-up
    def metadata(self) -> dict[str, dict[str, str]]:
        import json

        return {
            "scenario": {"name": self.scenario.name, "source": str(self.scenario.source),
                         "toml": json.dumps(self.scenario.to_dict())},
            "run": {"seed": str(self.scenario.seed), "duration_s": repr(self.scenario.duration_s),
                    "version": __version__, "step_s": repr(TS),
                    **({"allow_unphysical": "true"} if self.allow_unphysical else {})},
            "parameters.plant": {k: repr(v) for k, v in {**self.plant_defaults, **self.plant_params}.items()},
            "parameters.motor": {k: repr(v) for k, v in {**self.motor_defaults, **self.motor_params}.items()},
            "parameters.motion": {k: str(v) for k, v in self.motion_options.as_dict().items()},
            "parameters.control": {"design": self.controller_design.summary(),
                                   "drift_deadband_m": repr(self.drift_deadband),
                                   "drift_tau_s": repr(self.drift_tau),
                                   "offset_tau_s": repr(self.offset_tau),
                                   "accel_limit": repr(self.accel_limit)},
            "fmu_hashes": dict(self.fmu_hashes),
            "accelerometer": {"bias_true": repr(list(map(float, self.accelerometer.bias))),
                              "bias_calibrated": repr(list(self.acc_mount.bias)),
                              "bias_stderr": repr(self.acc_mount.bias_std),
                              "calibration": "1 s standstill before the run, estimate_bias_at_rest"},
        }

    def start(self) -> None:
        """Instantiate and initialize the FMUs, open the log. On failure nothing is left allocated.
        A Simulation runs once: its sensors, estimator and motion stack carry the run's state."""
        if getattr(self, "_started", False):
            raise CosimError("Simulation: already run; build a new Simulation for another run")
        self._started = True
        self.plant, self.motors, self.log = None, [], None
        # Signals wait for the end of the start-up and of each tick (cosim.interrupts): a Ctrl-C never
        # lands inside the log writer, so every finalized log's statistics, index and content agree.
        intr = self._interrupts.install()
        intr.critical = True
        try:
            self._start()
        except BaseException:
            for f in (self.plant, *self.motors):
                if f is not None:
                    f.free()
            try:
                if self.log is not None:
                    self.log.close()
            finally:
                if self._output is not None:
                    self._output.abort()
                intr.restore()
            raise
        try:
            intr.check()
        except KeyboardInterrupt as exc:   # the log's last event: "run end at T s: interrupted (SIGINT)"
            from cosim.signals import Interrupted

            summary = self.finish(f"interrupted ({exc})" if str(exc) else "interrupted")
            raise Interrupted(_signum(exc), summary) from None

    def _start(self) -> None:
        F = self._FmuInstance
        self.plant = F(self.fmu_paths["TurtlePlant"], "plant", self.plant_params)
        for i in (1, 2, 3):
            self.motors.append(F(self.fmu_paths["DCMotor"], f"motor{i}", self.motor_params))
        self._vr_plant_out = self.plant.vrs(PLANT_OUTPUTS)
        self._vr_plant_in = self.plant.vrs(PLANT_INPUTS)
        self._vr_motor_in = [m.vrs(MOTOR_INPUTS) for m in self.motors]
        self._vr_motor_out = [m.vrs(MOTOR_OUTPUTS) for m in self.motors]
        self._conn = _connection_indices()
        # Initialization: start values propagated through the connections before the first step
        # (plant outputs -> motor inputs, then motor outputs -> plant inputs), in initialization mode.
        for f in (self.plant, *self.motors):
            f.enter_initialization()
        self._plant_in = [0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0]  # torques, mu_scale, F_ext, M_ext
        self.plant.set(self._vr_plant_in, self._plant_in)
        self._plant_out = self.plant.get(self._vr_plant_out)
        self._motor_in = [[0.0, 0.0] for _ in self.motors]
        self._motor_out = [None, None, None]
        for i, m in enumerate(self.motors):
            self._exchange(f"motor{i + 1}", self._motor_in[i])
            m.set(self._vr_motor_in[i], self._motor_in[i])
            self._motor_out[i] = m.get(self._vr_motor_out[i])
        self._exchange("plant", self._plant_in)
        self.plant.set(self._vr_plant_in, self._plant_in)
        for f in (self.plant, *self.motors):
            f.exit_initialization()
        self.k = 0
        self._ref_p = list(self._pose0)
        self._ref_v = [0.0, 0.0, 0.0]
        self._offset_f = [0.0, 0.0, 0.0]
        self._f_meas = [0.0, 0.0]
        self._f_in = [0.0, 0.0]
        self._a_in = (0.0, 0.0)
        self._slip = (False, False)
        self._peak_slip = 0.0
        self._min_sf = 1.0
        from cosim.quality import MotionQuality

        self.quality = MotionQuality()
        self._t_target: int | None = None
        self._last_target = None
        self._wall0 = time.perf_counter()
        if self._output is not None:
            from cosim.logging.writer import McapLog

            path = self._output.open()   # refuses a second writer on the same target
            self.log = McapLog(path, self.metadata(), validate=self.validate_log, **_log_options())
            self.log.write_event(0, "info", f"run start: {self.scenario.name}, seed {self.scenario.seed}")

    # ------------------------------------------------------------------ one tick
    def step(self, on_tick: Callable[[TickState], None] | None = None) -> TickState | None:
        """One 1 ms tick: plant outputs at t_k -> sensors, estimate, motion stack, controller ->
        log -> motors and plant stepped to t_k+1."""
        k = self.k
        t_ns = k * TICK_NS
        self._interrupts.critical = True
        out = self._plant_out = self.plant.get(self._vr_plant_out)
        x, y, phi, vx, vy = out[0:5]
        slip = out[15:18]

        # Manipulators: scenario events acting on the run's inputs.
        for ev_text in self.manipulators.apply_due(t_ns, self.inputs):
            if self.log:
                self.log.write_event(t_ns, "info", ev_text)

        # Sensors and state estimate.
        counts = self.encoders.sample(out[9:12])
        vision = self.vision.step(t_ns, x, y, phi)
        f_meas = self.accelerometer.sample(out[24:27])
        wtc = self.wheel_tc
        # The wheel method drives on the fused observer; the wheel-only observer and its slip test
        # are then only for the log (/observer, `cosim compare`): without a log they are not run.
        log_only = wtc is not None and self.log is None and self.estimator is not None
        if self.estimator is None:   # estimator.kind = "truth"
            est = StateEstimate(x, y, phi, vx, vy, out[5], out[6], out[7], out[8])
        elif log_only:
            est = None
        else:
            est = self.estimator.step(t_ns, counts, vision)
        fe_prev = self._fe
        a_acc = (self._comp.compensate_one(f_meas, fe_prev.phidot, fe_prev.phiddot) if fe_prev is not None
                 else self._comp.compensate_one(f_meas, 0.0, 0.0))
        # the amplifiers' measured currents of the last step -> wheel torques (the fused yaw model)
        tau_w = self.controller.alloc.wheel_torques([m[1] for m in self._motor_out], self.fused._rim_f)
        fe = self._fe = self.fused.step(t_ns, counts, vision, a_acc, self._mu_used(wtc), tau_w)
        if wtc is not None and self.estimator is None:
            c, s = math.cos(phi), math.sin(phi)
            wtc.update(slip, (c * out[6] + s * out[7], -s * out[6] + c * out[7]), out[18:21])
            est_ctl = est
        elif wtc is not None:
            wtc.update(fe.slip, a_acc, fe.force)
            est_ctl = fe
            if est is None:
                est = fe
        else:
            est_ctl = est
        # Drift control, part 1: the odometry offset that vision reveals, low-passed, so that the
        # controller can work on the smooth odometry pose (no 30 Hz steps reach the motors). Slowly
        # (offset_tau_s) while the difference is at the vision-noise level, 5x faster beyond it, so
        # that the offset a slip episode leaves behind is made good within ~0.5 s.
        off, boff = est_ctl.offset, self._offset_f
        g_slow = TS / self.offset_tau
        g_fast = min(1.0, 5.0 * g_slow)
        for i in range(3):
            d = off[i] - boff[i]
            boff[i] += (g_fast if abs(d) > OFFSET_NOISE[i] else g_slow) * d

        if log_only:
            a_meas_local, slip_raw, obs_slip = (a_acc[0], a_acc[1]), (False, False), (False, False)
        else:
            a_meas_local, slip_raw, obs_slip = self._slip_flags(est, f_meas)

        # Trajectory preprocessor -> planner (+ traction) -> parking brake; phimaker.
        tx, ty, tphi, tvx, tvy = self.inputs.target
        lim = self.preprocessor.limits(self.dribbling)
        a_max, v_max = lim.a_max, lim.v_max
        rp, rv = self._ref_p, self._ref_v
        if wtc is not None:   # the floor's limit along the way to go, driving and braking
            # braking: the reference's acceleration opposes its velocity (last tick's plan)
            braking = self._a_ref_last[0] * rv[0] + self._a_ref_last[1] * rv[1] < 0.0
            a_floor = wtc.planner_a_max(math.inf, (tx - rp[0], ty - rp[1]), est_ctl.phi, braking)
            a_max = min(a_max, a_floor)
            slip_raw = (False, False)
        po = self.planner.step(tx, ty, tvx, tvy, rp[0], rp[1], rv[0], rv[1], v_max, a_max,
                               self.robot_id, slip_raw)
        pb_ax, pb_ay = parking_brake(po.ax, po.ay, po.overshoot_x, po.overshoot_y,
                                     self.motion_options.planner.parking_gain)
        if wtc is not None:   # the floor gives a_floor, not the parking brake's 3 a_max
            n = math.hypot(pb_ax, pb_ay)
            if n > a_floor:
                pb_ax, pb_ay = pb_ax * a_floor / n, pb_ay * a_floor / n
        ph = self.phimaker.step(tphi, rp[2], rv[2], lim.w_max, lim.dw_max)
        a_ref = self._a_ref_last = (pb_ax, pb_ay, ph.phiddot)
        ctl = self._drift_and_control(est_ctl, a_ref)
        self._last_tau = ctl.tau
        U = ctl.U

        # Bookkeeping for the summary.
        self._peak_slip = max(self._peak_slip, max(abs(v) for v in slip))
        self._min_sf = min(self._min_sf, po.safety_factor)
        self.quality.update(t_ns, x, y, out[2], (tx, ty), rp[2], slip)
        on_target = math.hypot(x - tx, y - ty) < 0.01 and math.hypot(vx, vy) < 0.05
        if on_target and self._t_target is None:
            self._t_target = t_ns
        elif not on_target:
            self._t_target = None

        if self.log:
            self._log_tick(t_ns, out, counts, vision, f_meas, a_meas_local, est, po, (pb_ax, pb_ay),
                           ph, ctl, a_max, v_max, obs_slip)
            self._log_wheels(t_ns, fe, a_max)
        state = None
        if on_tick:   # built only for a callback: the dict of 27 outputs costs ~3 us a tick
            state = TickState(k, t_ns, dict(zip(PLANT_OUTPUTS, out)), est, po, a_ref, U)
            on_tick(state)
        self._step_fmus(t_ns, U)
        self.k += 1
        self._interrupts.check()   # a signal that came during the tick acts now, between ticks
        return state

    def _slip_flags(self, est, f_meas):
        """The compensated accelerometer (local), the slip flags handed to the planner (x, y, global)
        and the observer-vs-accelerometer flags (for the log; None without the observer)."""
        c, s = math.cos(est.phi), math.sin(est.phi)
        ex, ey = self.inputs.accel_error   # the report's imposed "error + 1"
        obs_slip = None
        if self.slip_detector is not None:
            # Observer (the wheels' story) vs the matched accelerometer (the body's), per global axis;
            # the imposed error acts on the measured side, as it does in the report's test. The
            # detector compensates the sample with the same mount: its a_acc_local is reused.
            r = self.slip_detector.step(est, f_meas)
            a_meas_local = (float(r.a_acc_local[0]), float(r.a_acc_local[1]))
            m0, m1 = float(r.a_acc_matched[0]), float(r.a_acc_matched[1])
            rx = est.ax - (c * m0 - s * m1) * ex
            ry = est.ay - (s * m0 + c * m1) * ey
            obs_slip = self._obs_debounce(bool(abs(rx) > r.threshold[0]), bool(abs(ry) > r.threshold[1]))
        else:
            a_meas_local = self._compensate(f_meas, est.phidot, est.phiddot)
        a_meas = ((c * a_meas_local[0] - s * a_meas_local[1]) * ex, (s * a_meas_local[0] + c * a_meas_local[1]) * ey)
        if self.slip_filter_s > 0.0:
            g = TS / (self.slip_filter_s + TS)
            fm, fi = self._f_meas, self._f_in
            for i in range(2):
                fm[i] += g * (a_meas[i] - fm[i])
                fi[i] += g * (self._a_in[i] - fi[i])
            a_cmp, a_in = fm, fi
        else:
            a_cmp, a_in = a_meas, self._a_in
        self._cmp = (tuple(a_cmp), tuple(a_in))
        if not self.traction_enabled:
            slip_raw = (False, False)
        elif self.slip_source == "observer":
            slip_raw = obs_slip
        else:
            eps = self.motion_options.traction.eps_slip
            one = self.slip_one_sided
            slip_raw = (detect_slip(a_cmp[0], a_in[0], eps, one), detect_slip(a_cmp[1], a_in[1], eps, one))
        return a_meas_local, slip_raw, obs_slip

    def _drift_and_control(self, est, a_ref):
        """Reference integration with drift control, then the local controller C.

        The reference follows the planner exactly while the robot tracks it; beyond the dead band it
        is pulled back toward the estimate (position directly, velocity through an added
        acceleration), so that a robot that slips or is pushed does not leave its reference running
        away. a_in, the acceleration after drift control, is the controller's feedforward and what
        the report's slip test compares with (ch. 5, 7.3.2). The pose the controller works on is the
        smooth odometry pose (estimate + offset) shifted back by the filtered offset: it meets the
        estimate wherever the offset is steady, without the estimate's vision steps, so drift control
        and controller see one and the same error."""
        rp, rv, off, boff = self._ref_p, self._ref_v, est.offset, self._offset_f
        odo_p = (est.x + off[0], est.y + off[1], est.phi + off[2])
        est_p = (odo_p[0] - boff[0], odo_p[1] - boff[1], odo_p[2] - boff[2])
        est_v = (est.vx, est.vy, est.phidot)
        err = math.hypot(rp[0] - est_p[0], rp[1] - est_p[1])
        a_in = list(a_ref)
        if err > self.drift_deadband:
            g = min(1.0, TS / self.drift_tau) * (1.0 - self.drift_deadband / err)
            for i in range(2):
                rp[i] += g * (est_p[i] - rp[i])
                a_in[i] += g * (est_v[i] - rv[i]) / TS
        for i in range(3):
            rv[i] += a_in[i] * TS
            rp[i] += rv[i] * TS
        self._a_in = (a_in[0], a_in[1])
        w_meas = None
        if self.wheel_tc is not None:   # back-EMF from the encoders: the torque is what the limit allowed
            fe = self._fe
            lag = self.fused.p.rim_filter_s
            w_meas = ([w * self.r_wheel for w in self._plant_out[12:15]] if self.estimator is None
                      else [fe.rim[i] for i in range(3)])
        return self.controller.step(rp, rv, a_in, est_p, est_v, w_meas)

    def _step_fmus(self, t_ns: int, U) -> None:
        """Gauss-Seidel co-simulation step: the motors first (voltage, wheel speed at t_k), then the
        plant with the motors' torques, both to t_k+1; inputs through the connection list."""
        h = TS
        t = t_ns * 1e-9
        for i, m in enumerate(self.motors):
            u = self._motor_in[i]
            u[0] = U[i]
            self._exchange(MOTOR_NAMES[i], u)
            m.set(self._vr_motor_in[i], u)
            m.do_step(t, h)
            self._motor_out[i] = m.get(self._vr_motor_out[i])
        p_in = self._plant_in
        p_in[3:6] = self.inputs.mu_scale   # manipulated inputs
        p_in[6:9] = self.inputs.force
        self._exchange("plant", p_in)
        self.plant.set(self._vr_plant_in, p_in)
        self.plant.do_step(t, h)
        self._last_U = U

    def _exchange(self, target: str, inputs: list[float]) -> None:
        """Fill `inputs` of `target` from its sources' latest outputs, per the connection list."""
        for j, src, k in self._conn[target]:
            inputs[j] = (self._plant_out if src == "plant" else self._motor_out[int(src[-1]) - 1])[k]

    def _calibrate_accelerometer(self, pp: dict):
        """The mount as the software knows it: position and rotation from the drawing (the plant's
        parameters), the bias from a 1 s standstill before the run (1000 samples of the same
        sensor model through `estimate_bias_at_rest`), as one would calibrate the real robot."""
        from observers.accel_compensation import (AccelCompensator, AccelMount, estimate_bias_at_rest,
                                                  specific_force_sensor)

        r = tuple(pp[f"acc.r[{i}]"] for i in (1, 2, 3))
        rpy = tuple(pp[f"acc.rpy[{i}]"] for i in (1, 2, 3))
        f_rest = specific_force_sensor((0.0, 0.0), 0.0, 0.0, r, rpy, pp["g"])
        samples = [self.accelerometer.sample(f_rest) for _ in range(1000)]
        bias, stderr = estimate_bias_at_rest(samples, rpy, pp["g"])
        mount = AccelMount(r=r, rpy=rpy, bias=tuple(bias), bias_std=stderr)
        self._comp = AccelCompensator(mount, g=pp["g"])
        return mount

    def _compensate(self, f_meas, phidot, phiddot):
        ax, ay, _ = self._comp.compensate_one(f_meas, phidot, phiddot)
        return ax, ay

    def _log_tick(self, t_ns, out, counts, vision, f_meas, a_meas_local, est, po, pb, ph, ctl,
                  a_max, v_max, obs_slip):
        L = self.log
        x, y, phi, vx, vy, phidot, ax, ay, phiddot = out[0:9]
        c, s = math.cos(phi), math.sin(phi)
        L.write("/plant/truth", t_ns, {
            "x": x, "y": y, "phi": phi, "vx": vx, "vy": vy, "phidot": phidot, "ax": ax, "ay": ay,
            "phiddot": phiddot, "vx_local": c * vx + s * vy, "vy_local": -s * vx + c * vy,
            "ax_local": c * ax + s * ay, "ay_local": -s * ax + c * ay})
        w = out[12:15]
        r = self.r_wheel
        L.write("/plant/wheels", t_ns, {
            "w": w, "rim_speed": [wi * r for wi in w], "slip": out[15:18], "F": out[18:21], "N": out[21:24],
            "angle": out[9:12], "mu_scale": list(self.inputs.mu_scale)})
        mo = self._motor_out
        L.write("/motors", t_ns, {
            "U_cmd": list(getattr(self, "_last_U", [0.0, 0.0, 0.0])), "i": [m[1] for m in mo],
            "tau_wheel": [m[0] for m in mo], "w_motor": [m[2] for m in mo], "P_elec": [m[3] for m in mo]})
        L.write("/sensors/encoders", t_ns, {"counts": counts})
        for v in vision:
            L.write("/sensors/vision", t_ns, {"x": v.x, "y": v.y, "phi": v.phi, "t_taken": v.t_taken_ns * 1e-9,
                                              "latency": v.latency_ns * 1e-9})
        L.write("/sensors/accelerometer", t_ns, {"f": f_meas, "a_body_x": a_meas_local[0],
                                                 "a_body_y": a_meas_local[1]})
        tx, ty, tphi, tvx, tvy = self.inputs.target
        L.write("/planner", t_ns, {
            "target_x": tx, "target_y": ty, "target_vx": tvx, "target_vy": tvy, "ax": po.ax, "ay": po.ay,
            "eta": po.eta, "alpha": po.alpha, "case_x": po.case_x, "case_y": po.case_y,
            "overshoot_x": po.overshoot_x, "overshoot_y": po.overshoot_y, "a_max": a_max, "v_max": v_max})
        L.write("/parking_brake", t_ns, {"ax": pb[0], "ay": pb[1]})
        L.write("/phimaker", t_ns, {"target_phi": tphi, "phi_ref": self._ref_p[2], "phidot_ref": self._ref_v[2],
                                    "phiddot": ph.phiddot, "case": ph.case})
        L.write("/traction", t_ns, {
            "slip_x": po.slip_x, "slip_y": po.slip_y, "safety_factor": po.safety_factor,
            "d_safety_factor": po.d_safety_factor, "a_max": po.a_max, "roundmax_x": po.roundmax_x,
            "roundmax_y": po.roundmax_y, "source": self.slip_source, "a_meas": self._cmp[0], "a_in": self._cmp[1]})
        rp, rv = self._ref_p, self._ref_v
        L.write("/control", t_ns, {
            "ref_x": rp[0], "ref_y": rp[1], "ref_phi": rp[2], "ref_vx": rv[0], "ref_vy": rv[1],
            "ref_phidot": rv[2], "err_x": ctl.err_local[0], "err_y": ctl.err_local[1],
            "err_phi": ctl.err_local[2], "a_ff_local": ctl.a_ff_local, "u_fb_local": ctl.u_fb_local,
            "w_ref": ctl.w_ref, "U": ctl.U})
        if self.estimator_kind == "observer":
            L.write("/observer", t_ns, {
                "x": est.x, "y": est.y, "phi": est.phi, "vx": est.vx, "vy": est.vy, "phidot": est.phidot,
                "ax": est.ax, "ay": est.ay, "phiddot": est.phiddot, "var": est.var, "a_local": est.a_local,
                "slip_x": obs_slip[0], "slip_y": obs_slip[1]})
        L.write_tf(t_ns, "world", "robot", x, y, phi)
        L.write_tf(t_ns, "world", "robot_estimate", est.x, est.y, est.phi)
        L.write_scene(t_ns, (tx, ty, tphi))

    def _mu_used(self, wtc):
        """Per wheel, the friction the last command used (|f| / N): the wheel method's own figures,
        else the controller's feed-forward torques over the static load."""
        if wtc is not None:
            return wtc.mu_used   # from the delivered forces
        tau = self._last_tau
        k = 1.0 / (self.r_wheel * self._n_static)
        return (abs(tau[0]) * k, abs(tau[1]) * k, abs(tau[2]) * k)

    def _log_wheels(self, t_ns, fe, a_max):
        L = self.log
        L.write("/fused", t_ns, {
            "x": fe.x, "y": fe.y, "phi": fe.phi, "vx": fe.vx, "vy": fe.vy, "phidot": fe.phidot,
            "ax": fe.ax, "ay": fe.ay, "rim": list(fe.rim), "ground": list(fe.ground), "slip": list(fe.slip),
            "gated": list(fe.gated), "innovation": list(fe.innovation)})
        w = self.wheel_tc
        if w is not None:
            lim = self.controller.last_limit
            L.write("/traction/wheels", t_ns, {
                "slip": list(w.slip_e), "mu": list(w.mu), "N": list(w.N), "f_lim": list(lim.f_lim),
                "f": list(lim.f), "flag": list(w.flags), "scale": lim.scale, "a_max": a_max})

    # ------------------------------------------------------------------ whole run
    def finish(self, error: str | None = None) -> Summary:
        """End the run: finalize the log and move it onto its target (also after an error or an
        interrupt; the log's last /events message says why it ended), free the FMUs. A further
        Ctrl-C waits until the log is finalized. If the log cannot be written or finalized (a full
        disk), the summary's error says so and how much it kept."""
        intr = self._interrupts
        intr.critical = True   # a further Ctrl-C waits until the log is finalized
        try:
            summary = self._finish(error)
        finally:
            intr.restore()
        try:
            intr.check()
        except KeyboardInterrupt as exc:   # a signal during the finalization acts now, with the summary
            from cosim.signals import Interrupted

            raise Interrupted(_signum(exc), summary) from None
        return summary

    def _finish(self, error: str | None) -> Summary:
        wall = time.perf_counter() - self._wall0
        tx, ty = self.inputs.target[0], self.inputs.target[1]
        try:
            out = self.plant.get(self._vr_plant_out)
            final_err = math.hypot(out[0] - tx, out[1] - ty)
        except Exception:  # noqa: BLE001 - the plant may be the reason we stop
            final_err = float("nan")
        try:
            if self.log:
                try:
                    if not self.log.closed:
                        level = "info" if error is None else "error"
                        self.log.write_event(self.log.last_time_ns, level,
                                             f"run end at {self.k * TS:.3f} s" + (f": {error}" if error else ""))
                except CosimError:
                    pass  # the log failed (its own error is raised by close() or was raised already)
                try:
                    self.log.close()
                except CosimError as exc:   # a full disk: salvage kept what fit, or nothing
                    if error is None or not error.startswith("log:"):
                        error = str(exc) if error is None else f"{error}; {exc}"
                if "nothing readable" in (getattr(self.log, "error", None) or ""):
                    if self._output is not None and self._output.locked:
                        self._output.abandon()   # not finalized: the partial file stays for recovery
                else:
                    self._output.commit()        # finalized, also with what fit on a full disk
                    if error and self.log_path is not None:   # name the file the user will find
                        error = error.replace(str(self._output.partial), str(self.log_path))
        except BaseException:
            # Not finalized or not moved (a full disk...): the partial file stays for recovery.
            if self._output is not None and self._output.locked:
                self._output.abandon()
            raise
        finally:
            for f in (self.plant, *self.motors):
                try:
                    f.free()
                except Exception:  # noqa: BLE001 - freeing after an FMU error must not hide the error
                    pass
        q = self.quality
        return Summary(self.scenario.name, self.scenario.seed, self.k * TS, wall,
                       None if self._t_target is None else self._t_target * 1e-9, final_err,
                       self._peak_slip, self._min_sf, self.k >= self.n_ticks and error is None,
                       str(self.log_path) if self.log_path else None, error,
                       q.overshoot_m, q.max_lateral_m, q.heading_excursion_rad, q.peak_slip, q.given_back_m)

    def run(self, on_tick: Callable[[TickState], None] | None = None,
            progress: Callable[[int, int], None] | None = None) -> Summary:
        """Run the whole scenario. A CosimError (e.g. an FMU error, a full disk) ends the run early
        with a finalized log; the error is in the summary. SIGINT (Ctrl-C), SIGTERM and SIGHUP stop
        the run between two ticks (cosim.interrupts): the log keeps every tick up to the stop, is
        finalized, and `cosim.signals.Interrupted` (a KeyboardInterrupt carrying the signal and the
        summary) is raised. Any other exception (from on_tick, say) finalizes the log and is re-raised."""
        from cosim.signals import Interrupted

        self.start()
        error = None
        try:
            n = self.n_ticks
            every = max(1, n // 100)
            for _ in range(n):
                self.step(on_tick)
                if progress and self.k % every == 0:
                    progress(self.k, n)
        except CosimError as exc:
            error = str(exc)
        except KeyboardInterrupt as exc:   # the log's last event: "run end at T s: interrupted (SIGINT)"
            # kept for the caller (the CLI prints it) and carried by the Interrupted
            self.summary = summary = self.finish(f"interrupted ({exc})" if str(exc) else "interrupted")
            raise Interrupted(_signum(exc), summary) from None
        except BaseException as exc:
            self.finish(f"{type(exc).__name__}: {exc}")
            raise
        return self.finish(error)


def _signum(exc: KeyboardInterrupt) -> int:
    """The signal a KeyboardInterrupt stands for: its own, the name cosim.interrupts gives it, or
    SIGINT (a plain Ctrl-C or a KeyboardInterrupt raised by a callback)."""
    import signal

    if getattr(exc, "signum", None):
        return int(exc.signum)
    try:
        return int(signal.Signals[str(exc)])
    except KeyError:
        return int(signal.SIGINT)


def _log_options() -> dict:
    """McapLog options from the environment: COSIM_MCAP_CHUNK_SIZE (bytes, uncompressed) makes chunks
    smaller, e.g. for tests that must interrupt a run while a chunk is being written."""
    import os

    text = os.environ.get("COSIM_MCAP_CHUNK_SIZE")
    if not text:
        return {}
    if not text.isascii() or not text.isdigit() or not 1024 <= int(text) <= 1 << 30:
        raise CosimError(f"COSIM_MCAP_CHUNK_SIZE: expected a number of bytes in [1024, 2**30], got {text!r}")
    return {"chunk_size": int(text)}


def run_scenario(scenario: Scenario, log_path: str | Path | None = None, **kw) -> Summary:
    """Convenience: build a Simulation and run it."""
    return Simulation(scenario, log_path, **kw).run()
