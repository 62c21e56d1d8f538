"""The sensors as blocks (design.md 5): encoders, vision, the off-centre accelerometer. All draw on
the run's one seeded generator, in this order every tick (encoders, vision, accelerometer), so the
same scenario and seed give the same log."""

from __future__ import annotations

from cosim.sensors import Accelerometer as AccelerometerModel, AccelerometerParams
from cosim.sensors import Encoders as EncoderModel, Vision as VisionModel, VisionParams
from cosim.system.block import Block, Port


class Encoders(Block):
    """Wheel encoders, 1 kHz: ideal quantization of the wheel angles."""

    inputs = (Port("angle", "rad", "wheel angles, wheels 1..3"),)
    outputs = (Port("counts", "", "encoder counts, wheels 1..3"),)
    topics = {"/sensors/encoders": {}}

    @classmethod
    def from_context(cls, ctx) -> "Encoders":
        return cls()

    def __init__(self):
        self.sensor = EncoderModel()
        self.counts_per_rev = self.sensor.params.counts_per_wheel_rev
        self.counts = [0, 0, 0]

    def step(self, t_ns: int, angle) -> None:
        self.counts = self.sensor.sample(angle)


class Vision(Block):
    """Vision pose, 30 Hz with latency and drops; `frames` are those arriving this tick."""

    inputs = (Port("x", "m"), Port("y", "m"), Port("phi", "rad"))
    outputs = (Port("frames", "", "vision frames arriving at this tick (cosim.sensors.VisionSample)"),)
    extra_topics = ("/sensors/vision",)   # one message per frame (`messages`)

    @classmethod
    def from_context(cls, ctx) -> "Vision":
        return cls(ctx.rng, ctx.vision_params)

    def __init__(self, rng, params: VisionParams):
        self.params = params
        self.sensor = VisionModel(rng, params)
        self.frames = []

    def step(self, t_ns: int, x, y, phi) -> None:
        self.frames = self.sensor.step(t_ns, x, y, phi)

    def messages(self, t_ns: int):
        return [("/sensors/vision", {"x": v.x, "y": v.y, "phi": v.phi, "t_taken": v.t_taken_ns * 1e-9,
                                     "latency": v.latency_ns * 1e-9}) for v in self.frames]


class Accelerometer(Block):
    """The accelerometer, 1 kHz, off-centre and rotated; calibrated at construction as one would the
    real robot: position and rotation from the drawing (the plant's parameters), the bias from a 1 s
    standstill before the run (1000 samples of the same sensor through `estimate_bias_at_rest`)."""

    inputs = (Port("acc_f", "m/s^2", "true specific force at the mount, sensor frame"),)
    outputs = (Port("f", "m/s^2", "raw specific force, sensor frame, axes 1..3"),)
    # the compensated body acceleration shown beside the raw sample is the slip test's
    topics = {"/sensors/accelerometer": {"a_body_x": "slip_test:a_body_x", "a_body_y": "slip_test:a_body_y"}}

    @classmethod
    def from_context(cls, ctx) -> "Accelerometer":
        return cls(ctx.rng, ctx.acc_params, ctx.pp)

    def __init__(self, rng, params: AccelerometerParams, pp: dict):
        from observers.accel_compensation import (AccelCompensator, AccelMount, estimate_bias_at_rest,
                                                  specific_force_sensor)

        self.params = params
        self.sensor = AccelerometerModel(rng, params)
        r = tuple(pp[f"acc.r[{i}]"] for i in (1, 2, 3))
        rpy = tuple(pp[f"acc.rpy[{i}]"] for i in (1, 2, 3))
        f_rest = specific_force_sensor((0.0, 0.0), 0.0, 0.0, r, rpy, pp["g"])
        samples = [self.sensor.sample(f_rest) for _ in range(1000)]
        bias, stderr = estimate_bias_at_rest(samples, rpy, pp["g"])
        self.mount = AccelMount(r=r, rpy=rpy, bias=tuple(bias), bias_std=stderr)
        self.compensator = AccelCompensator(self.mount, g=pp["g"])
        self.f = [0.0, 0.0, 0.0]

    def step(self, t_ns: int, acc_f) -> None:
        self.f = self.sensor.sample(acc_f)

