"""The topic catalogue: every MCAP topic of a run, its schema name and its fields.

This is the one place that lists what a log holds. The JSON Schemas written into the MCAP file are
generated from it, the optional payload validation checks against it, and the Foxglove layout test
checks every plotted path against it.

The blocks of the loop (cosim/system) fill these topics: each block names the topics it fills and,
field by field, where a value comes from (its own attribute of the same name unless it says
otherwise); the log's messages are compiled from that declaration. To add a signal, add one `Field`
line to its topic below and the attribute (or source path) to the block; nothing else needs to
change. (The catalogue stays here, in the logging package, so that a log can be read without the
control code.) Conventions:

- Custom topics are flat JSON objects; array fields are JSON arrays of 3 indexed by wheel 1..3
  (element 0 is wheel 1), except where `size` says otherwise.
- Every field has exactly one JSON type and is present in every message; arrays declare their item
  type and size. That is what Foxglove's JSON Schema parser accepts (an object root, one type per
  field, `items` for arrays): a type array such as ["number", "null"] makes it drop the whole topic.
  So no field is ever null: a signal must have a number at every tick (the master's FMU outputs are
  checked finite; `validate=True` logs reject None and non-finite numbers).
- Frames: "global" is the field frame (X, Y, phi); "local" is the robot frame rotated by phi.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from foxglove import messages as fm

from cosim.logging import foxglove

FIELD_TYPES = ("number", "integer", "boolean", "string")
RESERVED_FIELD_NAMES = ("t", "t_ns")  # used by the reader for the time vectors


@dataclass(frozen=True)
class Field:
    """One signal of a topic: JSON type, SI unit ("" if dimensionless), description, array size."""

    name: str
    type: str = "number"
    unit: str = ""
    description: str = ""
    size: int | None = None  # None: a scalar; n: a JSON array of n elements

    def json_schema(self) -> dict:
        """The JSON Schema of this field: one JSON type, arrays with their item type and size."""
        item: dict = {"type": self.type}
        text = self.description + (f" [{self.unit}]" if self.unit else "")
        if self.size is None:
            return {**item, "description": text}
        return {"type": "array", "items": item, "minItems": self.size, "maxItems": self.size,
                "description": text}


@dataclass(frozen=True)
class Topic:
    """A topic: its schema name, a description and either flat `fields` (our JSON topics) or
    `foxglove_type`, the foxglove-sdk message class of a well-known topic (Protobuf, via the SDK's
    typed channel)."""

    name: str
    schema_name: str
    description: str
    fields: tuple[Field, ...] = ()
    foxglove_type: type | None = field(default=None, repr=False)

    @property
    def is_custom(self) -> bool:
        """True for our own flat topics, False for Foxglove's well-known schemas."""
        return self.foxglove_type is None

    def field_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields)

    def json_schema(self) -> dict:
        """The JSON Schema stored in the MCAP Schema record of a custom topic."""
        if not self.is_custom:
            raise ValueError(f"{self.name} uses Foxglove's own {self.schema_name} (Protobuf, from the SDK)")
        return {
            "title": self.schema_name,
            "description": self.description,
            "type": "object",
            "properties": {f.name: f.json_schema() for f in self.fields},
            "required": list(self.field_names()),
            "additionalProperties": False,
        }


# Short constructors keep each catalogue line readable.
def _n(name: str, unit: str, description: str) -> Field:
    return Field(name, "number", unit, description)


def _w(name: str, unit: str, description: str) -> Field:
    return Field(name, "number", unit, description + ", wheels 1..3", size=3)


def _b(name: str, description: str) -> Field:
    return Field(name, "boolean", "", description)


_CATALOGUE: tuple[Topic, ...] = (
    Topic("/plant/truth", "turtle.PlantTruth", "Ground truth of the rigid body (plant FMU outputs)", (
        _n("x", "m", "position X, global"),
        _n("y", "m", "position Y, global"),
        _n("phi", "rad", "heading, global"),
        _n("vx", "m/s", "velocity X, global"),
        _n("vy", "m/s", "velocity Y, global"),
        _n("phidot", "rad/s", "yaw rate"),
        _n("ax", "m/s^2", "acceleration X, global"),
        _n("ay", "m/s^2", "acceleration Y, global"),
        _n("phiddot", "rad/s^2", "yaw acceleration"),
        _n("vx_local", "m/s", "velocity x, local frame"),
        _n("vy_local", "m/s", "velocity y, local frame"),
        _n("ax_local", "m/s^2", "acceleration x, local frame (Rot(phi)^T a_global)"),
        _n("ay_local", "m/s^2", "acceleration y, local frame (Rot(phi)^T a_global)"),
    )),
    Topic("/plant/wheels", "turtle.Wheels", "Wheel and tyre state (plant FMU outputs)", (
        _w("w", "rad/s", "wheel angular speed"),
        _w("rim_speed", "m/s", "rim speed r_wheel * w"),
        _w("slip", "", "unified slip (r w - v)/max(|r w|, |v|, v_eps)"),
        _w("F", "N", "drive-direction contact force"),
        _w("N", "N", "normal load"),
        _w("angle", "rad", "wheel angle"),
        _w("mu_scale", "", "surface friction factor under the wheel, 1 = nominal"),
    )),
    Topic("/motors", "turtle.Motors", "DC motors with gearbox and amplifier (DCMotor FMUs)", (
        _w("U_cmd", "V", "commanded voltage held over the step that ended at this tick (so it matches i, tau_wheel, P_elec here; /control.U is the one computed now)"),
        _w("i", "A", "armature current"),
        _w("tau_wheel", "N*m", "torque at the wheel axle"),
        _w("w_motor", "rad/s", "motor shaft speed"),
        _w("P_elec", "W", "electrical power"),
    )),
    Topic("/sensors/encoders", "turtle.Encoders", "Wheel encoders, 1 kHz", (
        Field("counts", "integer", "", "encoder counts (24 000 per wheel turn), wheels 1..3", size=3),
    )),
    Topic("/sensors/vision", "turtle.Vision", "Vision pose, 30 Hz, published when a frame arrives", (
        _n("x", "m", "measured position X, global"),
        _n("y", "m", "measured position Y, global"),
        _n("phi", "rad", "measured heading, global"),
        _n("t_taken", "s", "simulated time the frame was taken"),
        _n("latency", "s", "arrival time minus t_taken"),
    )),
    Topic("/sensors/accelerometer", "turtle.Accelerometer", "Accelerometer, 1 kHz, off-centre and rotated", (
        Field("f", "number", "m/s^2", "raw specific force in the sensor frame, axes 1..3", size=3),
        _n("a_body_x", "m/s^2", "compensated body acceleration x, local frame"),
        _n("a_body_y", "m/s^2", "compensated body acceleration y, local frame"),
    )),
    Topic("/planner", "turtle.Planner", "Trajectory planner (report ch. 4)", (
        _n("target_x", "m", "target position X, global"),
        _n("target_y", "m", "target position Y, global"),
        _n("target_vx", "m/s", "target velocity X, global"),
        _n("target_vy", "m/s", "target velocity Y, global"),
        _n("ax", "m/s^2", "planned acceleration X"),
        _n("ay", "m/s^2", "planned acceleration Y"),
        _n("eta", "s", "estimated time of arrival"),
        _n("alpha", "rad", "direction used to split a_max and v_max over x and y"),
        Field("case_x", "integer", "", "planner case number, x direction"),
        Field("case_y", "integer", "", "planner case number, y direction"),
        Field("overshoot_x", "integer", "", "overshootflag 0..3, x direction (3: the parking brake amplifies)"),
        Field("overshoot_y", "integer", "", "overshootflag 0..3, y direction"),
        _n("a_max", "m/s^2", "acceleration limit in use"),
        _n("v_max", "m/s", "velocity limit in use"),
    )),
    Topic("/parking_brake", "turtle.ParkingBrake", "Parking brake output (report ch. 4)", (
        _n("ax", "m/s^2", "acceleration X after the parking brake"),
        _n("ay", "m/s^2", "acceleration Y after the parking brake"),
    )),
    Topic("/phimaker", "turtle.Phimaker", "Rotation planner (phimaker)", (
        _n("target_phi", "rad", "target heading"),
        _n("phi_ref", "rad", "reference heading"),
        _n("phidot_ref", "rad/s", "reference yaw rate"),
        _n("phiddot", "rad/s^2", "planned yaw acceleration"),
        Field("case", "integer", "", "phimaker case number"),
    )),
    Topic("/traction", "turtle.Traction", "Traction controller (report ch. 7)", (
        _b("slip_x", "slip flag after the near-v_max masking of listing 7.2, x direction (global)"),
        _b("slip_y", "slip flag after the near-v_max masking of listing 7.2, y direction (global)"),
        _n("safety_factor", "", "safety factor on a_max"),
        _n("d_safety_factor", "", "change of the safety factor this tick"),
        _n("a_max", "m/s^2", "acceleration limit handed to the planner"),
        _n("roundmax_x", "", "listing 7.2 countdown: set to 5 in case 3/5, minus 1 every other tick (goes negative); slip ignored in case 21 while > 0"),
        _n("roundmax_y", "", "listing 7.2 counter, y axis"),
        Field("a_meas", "number", "m/s^2", "measured acceleration (compensated accelerometer x error+1, global, after the slip filter) compared by the report's test", 2),
        Field("a_in", "number", "m/s^2", "commanded acceleration after drift control (global, after the slip filter) it is compared with", 2),
        Field("source", "string", "", 'slip detector: "report" (accelerometer vs command) or "observer"'),
    )),
    Topic("/control", "turtle.Control", "Local controller: references, errors, wheel commands", (
        _n("ref_x", "m", "reference position X, global (integrated this tick: the target for the end of the step)"),
        _n("ref_y", "m", "reference position Y, global"),
        _n("ref_phi", "rad", "reference heading"),
        _n("ref_vx", "m/s", "reference velocity X, global"),
        _n("ref_vy", "m/s", "reference velocity Y, global"),
        _n("ref_phidot", "rad/s", "reference yaw rate"),
        _n("err_x", "m", "position error x (reference - estimate), local frame"),
        _n("err_y", "m", "position error y (reference - estimate), local frame"),
        _n("err_phi", "rad", "heading error"),
        Field("a_ff_local", "number", "m/s^2 | rad/s^2", "feed-forward acceleration (x, y, phi), local",
              size=3),
        Field("u_fb_local", "number", "m/s^2 | rad/s^2", "feedback acceleration (x, y, phi) added to a_ff_local, local", size=3),
        _w("w_ref", "m/s", "rim speed reference"),
        _w("U", "V", "voltage command"),
    )),
    Topic("/observer", "turtle.Observer", "Kalman observer estimate (encoders + vision)", (
        _n("x", "m", "estimated position X, global"),
        _n("y", "m", "estimated position Y, global"),
        _n("phi", "rad", "estimated heading"),
        _n("vx", "m/s", "estimated velocity X, global"),
        _n("vy", "m/s", "estimated velocity Y, global"),
        _n("phidot", "rad/s", "estimated yaw rate"),
        _n("ax", "m/s^2", "estimated acceleration X, global"),
        _n("ay", "m/s^2", "estimated acceleration Y, global"),
        _n("phiddot", "rad/s^2", "estimated yaw acceleration"),
        Field("var", "number", "SI^2", "covariance diagonal, order x y phi vx vy phidot ax ay phiddot",
              size=9),
        Field("a_local", "number", "m/s^2", "estimated acceleration (x, y), local frame", size=2),
        _b("slip_x", "slip detected (observer vs matched accelerometer), global x axis"),
        _b("slip_y", "slip detected (observer vs matched accelerometer), global y axis"),
    )),
    Topic("/fused", "turtle.Fused", "Fused observer: accelerometer-driven velocity, gated encoders, late vision (observers.fused)", (
        _n("x", "m", "estimated position X, global"),
        _n("y", "m", "estimated position Y, global"),
        _n("phi", "rad", "estimated heading"),
        _n("vx", "m/s", "estimated velocity X, global"),
        _n("vy", "m/s", "estimated velocity Y, global"),
        _n("phidot", "rad/s", "estimated yaw rate"),
        _n("ax", "m/s^2", "acceleration X, global (compensated accelerometer)"),
        _n("ay", "m/s^2", "acceleration Y, global (compensated accelerometer)"),
        _w("rim", "m/s", "rim speed from the encoders, low-passed"),
        _w("ground", "m/s", "contact-point speed along the drive direction, from the fused velocity"),
        _w("slip", "", "estimated slip (rim - ground)/max(|rim|, |ground|, v_eps)"),
        Field("gated", "boolean", "", "encoder out of the velocity update (innovation gate), wheels 1..3", size=3),
        _w("innovation", "m/s", "rim-speed innovation of this tick"),
    )),
    Topic("/traction/wheels", "turtle.WheelTraction", 'Per-wheel traction control (traction.method = "wheel")', (
        _w("slip", "", "slip in the direction of the wheel's force (positive: spinning or locking)"),
        _w("mu", "", "friction estimate: what the wheel transmits at the slip target"),
        _w("N", "N", "normal load, software model (accelerometer load transfer)"),
        _w("f_lim", "N", "contact-force limit this tick in the direction of the force (friction with slip cut, and motor)"),
        _w("f", "N", "contact force commanded after the limit"),
        Field("flag", "boolean", "", "slip episode (|slip| > traction.slip_flag, 2 ticks), wheels 1..3", size=3),
        _n("scale", "", "translation scale of the force-limited allocation (1: no limit active)"),
        _n("a_max", "m/s^2", "friction-aware acceleration limit handed to the planner"),
    )),
    Topic("/tf", foxglove.FRAME_TRANSFORM, "world->robot (truth) and world->robot_estimate",
          foxglove_type=fm.FrameTransform),
    Topic("/scene", foxglove.SCENE_UPDATE, "MSL field, robot footprint, target marker (~10 Hz)",
          foxglove_type=fm.SceneUpdate),
    Topic("/events", foxglove.LOG, "Scenario events, warnings, errors, run end",
          foxglove_type=fm.Log),
)

TOPICS: dict[str, Topic] = {t.name: t for t in _CATALOGUE}


def _check_catalogue() -> None:
    # Catches editing mistakes at import time rather than in a half-written log.
    for t in _CATALOGUE:
        names = t.field_names()
        assert len(set(names)) == len(names), f"{t.name}: duplicate field"
        for f in t.fields:
            assert f.type in FIELD_TYPES, f"{t.name}.{f.name}: type {f.type!r}"
            assert f.name not in RESERVED_FIELD_NAMES, f"{t.name}.{f.name}: reserved name"
        assert t.is_custom == bool(t.fields), f"{t.name}: fields xor foxglove_type"
        assert t.is_custom or t.foxglove_type.get_schema().name == t.schema_name, t.name
    assert len(TOPICS) == len(_CATALOGUE), "duplicate topic"


_check_catalogue()


def get_topic(name: str) -> Topic:
    """The catalogue entry of a topic, or CosimError naming the unknown topic."""
    from cosim.errors import CosimError

    try:
        return TOPICS[name]
    except KeyError:
        raise CosimError(f"topic: unknown topic {name!r} (known: {', '.join(TOPICS)})") from None


def example_payload(name: str, value: float = 0.0) -> dict:
    """A complete payload for a custom topic, every number set from `value` (tests, benchmarks,
    and a template for a block: shows the exact keys and array sizes a topic expects)."""
    entry = get_topic(name)
    if not entry.is_custom:
        raise ValueError(f"{name} uses a Foxglove schema; build it with cosim.logging.foxglove")
    out: dict = {}
    for i, f in enumerate(entry.fields):
        def scalar(j: int):
            if f.type == "boolean":
                return (int(value) + i + j) % 2 == 0
            if f.type == "string":
                return "report"
            if f.type == "integer":
                return int(value) + i + j
            return value + 0.25 * i + 0.125 * j
        out[f.name] = scalar(0) if f.size is None else [scalar(j) for j in range(f.size)]
    return out
