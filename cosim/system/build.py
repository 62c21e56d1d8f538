"""Building a run's system from a scenario: each section read by the configuration that owns it, the
blocks made in table order (each block class's `from_context`), the connections wired and checked (`System`).

Sections and their owners: [robot] `RobotConfig`; [planner] + [traction] `MotionConfig` (planner,
phimaker, parking brake; the wheel method's options) and `SlipTestConfig`; [plant] / [motor] the FMUs'
own parameters (`fmu_parameters`); [sensors] the sensor blocks; [control] `DriftConfig` and
`ControllerConfig`; [estimator] `EstimatorConfig`. Each names the field in its one-line error.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass
from pathlib import Path

from cosim.errors import CosimError
from cosim.system import control_blocks as cb, estimator_blocks as eb, fmu_blocks as fb, motion_blocks as mb
from cosim.system import sensor_blocks as sb
from cosim.config.fields import keys, parse, read, reject_unknown, setting, validate
from cosim.system.block import Block, split_source
from cosim.system.table import Row, system_table


@dataclass(frozen=True)
class RobotConfig:
    """[robot]: robot_id (1 = keeper: the planner does not synchronise its axes) and the start pose,
    the one source of the plant's and the estimators' initial state."""

    robot_id: int = setting(2, choices=(1, 2, 3, 4, 5, 6), doc="1 = keeper (its axes are not synchronised)")
    x0: float = setting(0.0, "m", plausible=(-50.0, 50.0, "start position, on or near the field"))
    y0: float = setting(0.0, "m", plausible=(-50.0, 50.0, "start position, on or near the field"))
    phi0: float = setting(0.0, "rad", plausible=(-math.tau, math.tau, "start heading"))

    def __post_init__(self):
        validate(self, "robot")

    @property
    def pose0(self) -> tuple[float, float, float]:
        return (float(self.x0), float(self.y0), float(self.phi0))


def fmu_parameters(plant: dict, motor: dict, pose0, fmu_paths: dict[str, Path]):
    """FMU parameters: the FMUs' own start values as defaults, the scenario's overrides by name.
    Returns (plant overrides, motor overrides, plant defaults, motor defaults)."""
    from cosim.config.catalogue import SET_ELSEWHERE
    from cosim.fmu import FmuInstance

    # One source of truth for the start pose: [robot] x0, y0, phi0 sets the plant's initial state and
    # the estimator's, so the plant's own x0/y0/phi0 parameters are not settable.
    for name in SET_ELSEWHERE["plant"]:
        if name in plant:
            raise CosimError(f"plant.{name}: the start pose is set once, as robot.{name} (it sets both "
                             f"the plant and the estimator); remove plant.{name}")
    plant_params = {"x0": pose0[0], "y0": pose0[1], "phi0": pose0[2], **plant}
    motor_params = dict(motor)
    plant_defaults = FmuInstance.default_parameters(fmu_paths["TurtlePlant"])
    motor_defaults = FmuInstance.default_parameters(fmu_paths["DCMotor"])
    for where, given, known in (("plant", plant_params, plant_defaults), ("motor", motor_params, motor_defaults)):
        for name, value in given.items():
            if name not in known:
                raise CosimError(f"{where}.{name}: not a {'TurtlePlant' if where == 'plant' else 'DCMotor'} "
                                 f"parameter (known: {', '.join(sorted(known))})")
            given[name] = parse(f"{where}.{name}", value, 0.0)
    _reflect_rotor_inertia(plant_params, motor_params, plant_defaults, motor_defaults)
    return plant_params, motor_params, plant_defaults, motor_defaults


def _reflect_rotor_inertia(plant: dict, motor: dict, plant_defaults: dict, motor_defaults: dict) -> None:
    """The plant's J_wheel holds the rotor's inertia reflected through the gearbox (gear_ratio^2 *
    J_rotor: counted once, in the plant; the motor FMU does not integrate it). A scenario that
    changes motor.gear_ratio or motor.J_rotor but not plant.J_wheel gets J_wheel with the new
    reflected inertia. (Without it, --set motor.gear_ratio=100 kept the 12:1 wheel inertia while the
    back-EMF damping grew 70-fold: the explicit coupling diverged at 0.34 s, encoder counts beyond
    64 bits.) An explicit plant.J_wheel is used as given."""
    if "J_wheel" in plant or not {"gear_ratio", "J_rotor"} & set(motor):
        return
    def reflected(m: dict) -> float:
        return m.get("gear_ratio", motor_defaults["gear_ratio"]) ** 2 * m.get("J_rotor", motor_defaults["J_rotor"])

    plant["J_wheel"] = plant_defaults["J_wheel"] - reflected({}) + reflected(motor)


class Context:
    """What the blocks build themselves from (`from_context`): configurations, the FMU parameters in force
    (`pp`, `mp`), the run's generator, the blocks built so far."""

    def __init__(self, scenario, fmu_paths, run_inputs, rng, dt: float):
        from cosim.control.allocation import Allocation, AllocationParams
        from cosim.control.design import design as design_controller

        self.scenario, self.fmu_paths, self.run_inputs, self.rng, self.dt = scenario, fmu_paths, run_inputs, rng, dt
        sc = scenario
        robot = dict(sc.section("robot"))
        self.robot = read(RobotConfig, robot, "robot")
        reject_unknown(robot, "robot", "allowed: robot_id, x0, y0, phi0")
        self.motion = mb.MotionConfig.from_sections(sc.section("planner"), sc.section("traction"))
        self.slip_test, self.wheel_params = self.motion.slip_test, self.motion.wheel
        (self.plant_params, self.motor_params, self.plant_defaults,
         self.motor_defaults) = fmu_parameters(sc.section("plant"), sc.section("motor"), self.robot.pose0, fmu_paths)
        pp = self.pp = {**self.plant_defaults, **self.plant_params}
        mp = self.mp = {**self.motor_defaults, **self.motor_params}
        self.R = (pp["R[1]"], pp["R[2]"], pp["R[3]"])
        self.r_wheel = pp["r_wheel"]
        self.sensors = dict(sc.section("sensors"))
        self.vision_params = read(sb.VisionParams, self.sensors, "sensors", prefix="vision.")
        self.acc_params = read(sb.AccelerometerParams, self.sensors, "sensors", prefix="accelerometer.")
        reject_unknown(self.sensors, "sensors", "known: " + ", ".join(
            keys(sb.VisionParams, "vision.") + keys(sb.AccelerometerParams, "accelerometer.")))
        ctl = dict(sc.section("control"))
        self.controller_cfg = read(cb.ControllerConfig, ctl, "control")
        self.drift = read(cb.DriftConfig, ctl, "control")
        reject_unknown(ctl, "control")
        cb.check_model_parameters(pp, mp)
        self.design = design_controller(self.controller_cfg.natural_frequency_hz, self.controller_cfg.zeta,
                                        tau_e=mp["L"] / mp["R"])
        self.alloc = Allocation(AllocationParams.from_fmu(pp, mp))
        self.estimator = eb.EstimatorConfig.from_section(sc.section("estimator"))
        if self.slip_test.slip_source == "observer" and self.estimator.kind != "observer":
            raise CosimError("traction.slip_source: 'observer' needs estimator.kind = 'observer'")
        self.blocks: dict[str, Block] = {}
        self.network = None

    def metadata(self, version: str, step_s: float, fmu_hashes: dict, allow_unphysical: bool) -> dict:
        """The log's metadata records: the scenario, the run, every parameter in force, the FMU
        hashes, the accelerometer's calibration."""
        import json

        sc, acc = self.scenario, self.blocks["accelerometer"]
        return {
            "scenario": {"name": sc.name, "source": str(sc.source), "toml": json.dumps(sc.to_dict())},
            "run": {"seed": str(sc.seed), "duration_s": repr(sc.duration_s), "version": version,
                    "step_s": repr(step_s), **({"allow_unphysical": "true"} if allow_unphysical else {})},
            "parameters.plant": {k: repr(v) for k, v in self.pp.items()},
            "parameters.motor": {k: repr(v) for k, v in self.mp.items()},
            "parameters.motion": {k: str(v) for k, v in self.motion.options.as_dict().items()},
            "parameters.control": {"design": self.design.summary(),
                                   "drift_deadband_m": repr(self.drift.deadband_m),
                                   "drift_limited_deadband_m": repr(self.drift.limited_deadband_m),
                                   "drift_brake_from_estimate": str(self.drift.brake_from_estimate).lower(),
                                   "drift_tau_s": repr(self.drift.tau_s),
                                   "offset_tau_s": repr(self.drift.offset_tau_s),
                                   "accel_limit": repr(self.controller_cfg.accel_limit)},
            "fmu_hashes": dict(fmu_hashes),
            "accelerometer": {"bias_true": repr(list(map(float, acc.sensor.bias))),
                              "bias_calibrated": repr(list(acc.mount.bias)),
                              "bias_stderr": repr(acc.mount.bias_std),
                              "calibration": "1 s standstill before the run, estimate_bias_at_rest"},
        }

    def fmu_network(self) -> fb.FmuNetwork:
        """The four FMUs, made by the first FMU block that asks (instantiated at the run's start)."""
        if self.network is None:
            self.network = fb.FmuNetwork(self.fmu_paths, self.plant_params, self.motor_params)
        return self.network

    @property
    def method(self) -> str:
        return self.motion.method

    @property
    def wheel_method(self) -> bool:
        """Per-wheel slip control drives: traction.method = "wheel" and traction.enabled."""
        return self.motion.method == "wheel" and self.slip_test.enabled


# ------------------------------------------------------------------------------------ the system
class System:
    """The blocks of a run, wired along the table and checked: every step's parameters are the
    block's declared inputs, every connection names an existing output, and one from a block that
    runs later is marked "prev:". The schedule is compiled into two functions, `tick(t_ns)` (the
    software blocks) and `communicate(t_ns)` (the FMU blocks), and the log into `messages(t_ns)`:
    generated from the table and the blocks' topic declarations (`source` shows their text), they
    cost what the same calls written out by hand cost."""

    def __init__(self, rows: list[Row], blocks: dict[str, Block], logged: bool = True):
        self.rows, self.blocks = rows, blocks
        order = {r.name: i for i, r in enumerate(rows)}
        self.connections: list[tuple[str, str, str, str, bool]] = []   # src, output, dst, input, delayed
        self._log_topics: list[str] = []   # the log writer's topics, K_0, K_1, ... (log_writer)
        self._env: dict[str, object] = {}
        calls = {False: [], True: []}
        for i, row in enumerate(rows):
            blk = blocks[row.name]
            blk.name = row.name
            cls = type(blk)
            params = list(inspect.signature(blk.step).parameters)[1:]
            if params != list(cls.input_names()):
                raise ValueError(f"{row.name}: step parameters {params} differ from the declared inputs "
                                 f"{list(cls.input_names())}")
            unknown = set(row.connections) - set(cls.input_names())
            if unknown:
                raise ValueError(f"{row.name}: no input(s) {sorted(unknown)}")
            args = ["t_ns"]
            for port in cls.inputs:
                text = row.connections.get(port.name)
                if text is None:
                    if port.required:
                        raise ValueError(f"{row.name}.{port.name}: not connected")
                    args.append(self._bind(f"C_{row.name}_{port.name}", port.default))
                    continue
                delayed = text.startswith("prev:")
                src, _, out = text.removeprefix("prev:").partition(".")
                if src not in blocks or out not in type(blocks[src]).output_names():
                    raise ValueError(f"{row.name}.{port.name}: no output {text!r} in the system")
                if not delayed and order[src] >= i:
                    raise ValueError(f"{row.name}.{port.name}: {src} runs later; write 'prev:{src}.{out}'")
                if delayed and order[src] < i:   # it would read this tick's value, not the last one
                    raise ValueError(f"{row.name}.{port.name}: {src} runs earlier, its value is this tick's; "
                                     f"write '{src}.{out}'")
                self.connections.append((src, out, row.name, port.name, delayed))
                args.append(f"{self._block(src)}.{out}")
            if not cls.passive:
                calls[row.fmu].append(f"    {self._bind(f'S_{row.name}', blk.step)}({', '.join(args)})")
        self.source = {"tick": "def tick(t_ns):\n" + "\n".join(calls[False] or ["    pass"]),
                       "communicate": "def communicate(t_ns):\n" + "\n".join(calls[True] or ["    pass"])}
        # the log: only for a logged run (some sources, e.g. the slip test, run only then)
        self.source["messages"] = self._messages_source() if logged else "def messages(t_ns):\n    return []"
        self.source["log_writer"] = self._log_writer_source() if logged else "def write(t_ns, log_time):\n    pass"
        for name, text in self.source.items():
            if name == "log_writer":   # compiled by log_writer(), with the log's channels
                continue
            exec(compile(text, f"<system {name}>", "exec"), self._env)   # noqa: S102 - our own table
        self.tick = self._env["tick"]
        self.communicate = self._env["communicate"]
        self.messages = self._env["messages"]

    def _bind(self, name: str, value) -> str:
        self._env[name] = value
        return name

    def _block(self, name: str) -> str:
        return self._bind(f"B_{name}", self.blocks[name])

    # ------------------------------------------------------------------ the log
    def topic_sources(self) -> dict[str, dict[str, tuple[str, str]]]:
        """Per topic of the run, each field's source (block, path) from the blocks' declarations."""
        from cosim.logging.topics import get_topic

        out: dict[str, dict[str, tuple[str, str]]] = {}
        for name, blk in self.blocks.items():
            for topic, explicit in type(blk).topics.items():
                entry = get_topic(topic)
                unknown = set(explicit) - set(entry.field_names())
                if unknown:
                    raise ValueError(f"{name}: {topic} has no field(s) {sorted(unknown)}")
                out[topic] = {f: split_source(name, explicit.get(f, f)) for f in entry.field_names()}
        return out

    def _payloads(self) -> list[tuple[str, str]]:
        """(topic, the source text of its payload dict) per topic of the run, in log order."""
        items = []
        for topic, fields in self.topic_sources().items():
            parts = []
            for fname, (bname, path) in fields.items():
                if bname not in self.blocks:
                    raise ValueError(f"{topic}.{fname}: its source block {bname!r} is not in this run")
                parts.append(f"{fname!r}: {self._block(bname)}.{path}")
            items.append((topic, f"{{{', '.join(parts)}}}"))
        return items

    def _extra_sources(self) -> list[str]:
        return [self._block(n) for n, b in self.blocks.items() if type(b).messages is not Block.messages]

    def _messages_source(self) -> str:
        items = [f"        ({topic!r}, {payload})," for topic, payload in self._payloads()]
        extra = [f"        *{b}.messages(t_ns)," for b in self._extra_sources()]
        return "def messages(t_ns):\n    return [\n" + "\n".join(items + extra) + "\n    ]"

    def log_writer(self, sinks: dict, encode, extra) -> callable:
        """The log's per-tick writer, `write(t_ns, log_time)`: what `messages(t_ns)` returns, written
        out without the list: each topic's payload dict is encoded at once (`encode(dict) -> bytes`)
        and handed to `sinks[topic](data, log_time)`; the blocks' own messages (a vision frame) go to
        `extra(topic, t_ns, payload)`. The same messages in the same order as `messages`, about half
        its cost and no per-message call of the log's Python (`source["log_writer"]` shows it)."""
        for i, topic in enumerate(self._log_topics):
            self._bind(f"K_{i}", sinks[topic])
        self._env["E"], self._env["X"] = encode, extra
        exec(compile(self.source["log_writer"], "<system log_writer>", "exec"), self._env)   # noqa: S102
        return self._env["write"]

    def _log_writer_source(self) -> str:
        lines, self._log_topics = [], []
        for topic, payload in self._payloads():
            lines.append(f"    K_{len(lines)}(E({payload}), log_time)   # {topic}")
            self._log_topics.append(topic)
        for b in self._extra_sources():
            lines.append(f"    for topic, payload in {b}.messages(t_ns):\n        X(topic, t_ns, payload)")
        return "def write(t_ns, log_time):\n" + "\n".join(lines or ["    pass"])


def build_system(scenario, fmu_paths, run_inputs, rng, dt: float, logged: bool) -> tuple[Context, System]:
    """The context (configurations, parameters) and the wired system of a scenario's run. The FMUs
    are instantiated later, by the master's start (`ctx.network.instantiate()`)."""
    ctx = Context(scenario, fmu_paths, run_inputs, rng, dt)
    rows = system_table(ctx.method if ctx.wheel_method else "report", ctx.estimator.kind, logged)
    return ctx, System(rows, build_blocks(ctx, rows), logged)


def build_blocks(ctx: Context, rows) -> dict[str, Block]:
    """Each row's block from its class's `from_context`, in table order; while a block is built,
    `ctx.blocks` holds only the blocks it declares in `uses` (a ValueError names a used block that
    the table builds later or not at all)."""
    built: dict[str, Block] = {}
    in_table = {row.name for row in rows}
    for row in rows:
        impl, visible = row.implementation, {}
        for use in impl.uses:
            name = use.rstrip("?")
            if name in built:
                visible[name] = built[name]
            elif name in in_table or not use.endswith("?"):   # "?": may be absent, never later
                raise ValueError(f"system table: {row.name} ({impl.__name__}) uses block {name!r}, "
                                 "which the table does not build before it")
        ctx.blocks = visible
        built[row.name] = impl.from_context(ctx)
    ctx.blocks = built
    return built
