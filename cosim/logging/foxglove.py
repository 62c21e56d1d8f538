"""Foxglove well-known messages (/tf, /scene, /events), built with the foxglove-sdk's typed schemas.

The SDK's typed channels write `foxglove.FrameTransform`, `foxglove.SceneUpdate` and `foxglove.Log`
with Foxglove's own Protobuf schemas, so they are right by construction (every field the app
requires, e.g. a LinePrimitive's `colors` and `indices`, is there; the schema is Foxglove's, not a copy
of it). The builders below return SDK message objects; `cosim.logging.reader` decodes them back to
plain dicts ({"sec", "nsec"} timestamps, enums as integers) for the analysis code and the tests.

The scene: the MSL field (18 m x 12 m between the lines), the robot (0.52 m square footprint, 0.8 m
tall, the MSL size limit) drawn in the `robot` frame so it follows /tf, an outline of the estimate in
`robot_estimate`, and the target marker.
"""

from __future__ import annotations

import math
import struct

from foxglove import messages as fm

FRAME_TRANSFORM = "foxglove.FrameTransform"
SCENE_UPDATE = "foxglove.SceneUpdate"
LOG = "foxglove.Log"

LOG_LEVELS = {"unknown": 0, "debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}
_LEVEL = {v: getattr(fm.LogLevel, k.capitalize()) for k, v in LOG_LEVELS.items()}


# ---------------------------------------------------------------- message builders
def timestamp(time_ns: int) -> fm.Timestamp:
    """A Foxglove timestamp from integer nanoseconds since the Unix epoch."""
    sec, nsec = divmod(time_ns, 1_000_000_000)
    return fm.Timestamp(sec=sec, nsec=nsec)


def stamp(time_ns: int) -> dict:
    """The {"sec", "nsec"} dict a decoded timestamp reads back as."""
    sec, nsec = divmod(time_ns, 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def yaw_quaternion(phi: float) -> fm.Quaternion:
    """The quaternion of a rotation by phi (rad) about z."""
    return fm.Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * phi), w=math.cos(0.5 * phi))


def frame_transform(time_ns: int, parent: str, child: str, x: float, y: float, phi: float
                    ) -> fm.FrameTransform:
    """A planar foxglove.FrameTransform: child at (x, y) rotated by phi about z in the parent frame."""
    return fm.FrameTransform(timestamp=timestamp(time_ns), parent_frame_id=parent, child_frame_id=child,
                             translation=fm.Vector3(x=x, y=y, z=0.0), rotation=yaw_quaternion(phi))


# ---------------------------------------------------------------- /tf as ready bytes
# The log writes two FrameTransforms a tick; building the SDK's message objects and encoding them
# cost ~3.5 us each, these bytes ~1 us. They are the SDK's own encoding, byte for byte (proto3 as
# prost writes it: fields in number order, a field equal to zero (also -0.0) left out, doubles as 8
# little-endian bytes, lengths as varints); tests/test_logging_tf_bytes.py checks that on edge cases
# and random ones against `frame_transform(...).encode()`.
# translation (field 4, 18 bytes: Vector3 x = 1, y = 2; z = 0 left out), rotation (field 5, 18 bytes:
# Quaternion z = 3, w = 4; x = y = 0 left out)
_TAIL = struct.Struct("<BBBdBdBBBdBd")
_stamp_last: list = [None, b""]   # (time_ns, encoded timestamp field) of the last call
_varint_cache: dict[int, bytes] = {}


def _varint(n: int) -> bytes:
    b = _varint_cache.get(n)
    if b is None:
        out, v = bytearray(), n
        while v > 0x7F:
            out.append((v & 0x7F) | 0x80)
            v >>= 7
        out.append(v)
        b = bytes(out)
        if len(_varint_cache) < 100_000:   # the times of a run: a few thousand distinct values
            _varint_cache[n] = b
    return b


def _field(tag: int, body: bytes) -> bytes:
    return bytes((tag,)) + _varint(len(body)) + body


def _double(tag: int, value: float) -> bytes:
    return struct.pack("<Bd", tag, value) if value != 0.0 or value != value else b""


def frames_header(parent: str, child: str) -> bytes:
    """The constant part of a FrameTransform between two frames (fields 2 and 3)."""
    return _field(0x12, parent.encode()) + _field(0x1A, child.encode()) if parent and child else (
        (_field(0x12, parent.encode()) if parent else b"") + (_field(0x1A, child.encode()) if child else b""))


def frame_transform_bytes(time_ns: int, header: bytes, x: float, y: float, phi: float) -> bytes:
    """`frame_transform(time_ns, parent, child, x, y, phi).encode()`, without the message objects;
    `header` = frames_header(parent, child)."""
    if time_ns == _stamp_last[0]:   # the two transforms of a tick share their time
        stamp = _stamp_last[1]
    else:
        sec, nsec = divmod(time_ns, 1_000_000_000)
        body = (b"\x08" + _varint(sec) if sec else b"") + (b"\x10" + _varint(nsec) if nsec else b"")
        stamp = b"\x0a" + _varint(len(body)) + body
        _stamp_last[:] = (time_ns, stamp)
    z, w = math.sin(0.5 * phi), math.cos(0.5 * phi)
    if x and y and z and w:   # the common case (NaN is true too, and the SDK writes it)
        return stamp + header + _TAIL.pack(0x22, 18, 0x09, x, 0x11, y, 0x2A, 18, 0x19, z, 0x21, w)
    trans = _double(0x09, x) + _double(0x11, y)
    rot = _double(0x19, z) + _double(0x21, w)
    return b"".join((stamp, header, b"\x22", _varint(len(trans)), trans, b"\x2a", _varint(len(rot)), rot))


def log_message(time_ns: int, level: int, message: str, name: str = "cosim") -> fm.Log:
    """A foxglove.Log message (file and line are left empty: events come from the simulation)."""
    return fm.Log(timestamp=timestamp(time_ns), level=_LEVEL[level], message=message, name=name,
                  file="", line=0)


def scene_update(entities: list) -> fm.SceneUpdate:
    return fm.SceneUpdate(deletions=[], entities=entities)


# MSL field geometry (m): the lines enclose 18 x 12 m; areas per the MSL rules' field drawing.
FIELD_LENGTH, FIELD_WIDTH = 18.0, 12.0
CENTRE_CIRCLE_RADIUS = 2.0
PENALTY_AREA = (2.25, 6.5)  # depth along X, width along Y
GOAL_AREA = (0.75, 3.5)
GOAL_WIDTH, GOAL_DEPTH = 2.0, 0.6
ROBOT_SIZE, ROBOT_HEIGHT = 0.52, 0.8



def _color(r: float, g: float, b: float, a: float = 1.0) -> fm.Color:
    return fm.Color(r=r, g=g, b=b, a=a)


def _vec(x: float, y: float, z: float) -> fm.Vector3:
    return fm.Vector3(x=x, y=y, z=z)


def _pose_xy(x: float, y: float, z: float = 0.0, phi: float = 0.0) -> fm.Pose:
    return fm.Pose(position=_vec(x, y, z), orientation=yaw_quaternion(phi))


def _points(xy: list[tuple[float, float]]) -> list[fm.Point3]:
    return [fm.Point3(x=x, y=y, z=0.0) for x, y in xy]


def _rect(x0: float, y0: float, x1: float, y1: float) -> list[tuple[float, float]]:
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


_WHITE = (1.0, 1.0, 1.0)


def _line(xy: list[tuple[float, float]], kind: fm.LinePrimitiveLineType = fm.LinePrimitiveLineType.LineLoop,
          thickness: float = 0.125, rgb: tuple[float, float, float] = _WHITE) -> fm.LinePrimitive:
    # colors and indices are empty: one solid color, no indexing (the schema's documented defaults).
    return fm.LinePrimitive(type=kind, pose=_pose_xy(0.0, 0.0), thickness=thickness, scale_invariant=False,
                            points=_points(xy), color=_color(*rgb), colors=[], indices=[])


def field_entity(time_ns: int) -> fm.SceneEntity:
    """The MSL field as a SceneEntity in the `world` frame (origin at the centre spot, X along the length)."""
    hl, hw = FIELD_LENGTH / 2, FIELD_WIDTH / 2
    circle = [(CENTRE_CIRCLE_RADIUS * math.cos(a), CENTRE_CIRCLE_RADIUS * math.sin(a))
              for a in (2 * math.pi * k / 48 for k in range(48))]
    lines = [_line(_rect(-hl, -hw, hl, hw)), _line(circle),
             _line([(0.0, -hw), (0.0, hw)], fm.LinePrimitiveLineType.LineStrip)]
    for side in (-1.0, 1.0):
        for depth, width in (PENALTY_AREA, GOAL_AREA):
            lines.append(_line(_rect(side * hl, -width / 2, side * (hl - depth), width / 2)))
    goals = [fm.CubePrimitive(pose=_pose_xy(side * (hl + GOAL_DEPTH / 2), 0.0, 0.5),
                              size=_vec(GOAL_DEPTH, GOAL_WIDTH, 1.0), color=_color(0.9, 0.9, 0.9, 0.3))
             for side in (-1.0, 1.0)]
    turf = fm.CubePrimitive(pose=_pose_xy(0.0, 0.0, -0.01), size=_vec(FIELD_LENGTH + 2.0, FIELD_WIDTH + 2.0, 0.01),
                            color=_color(0.10, 0.45, 0.15))
    return _entity(time_ns, "world", "field", frame_locked=False, lines=lines, cubes=[turf] + goals)


def robot_entity(time_ns: int, frame: str = "robot", estimate: bool = False) -> fm.SceneEntity:
    """The robot (0.52 m square, 0.8 m tall) in its own frame, frame-locked so it follows /tf.

    With estimate=True: a translucent outline for the observer's estimate frame.
    """
    if estimate:
        s = ROBOT_SIZE / 2
        outline = _line(_rect(-s, -s, s, s), thickness=0.02, rgb=(1.0, 0.8, 0.0))
        return _entity(time_ns, frame, "robot_estimate", frame_locked=True, lines=[outline])
    body = fm.CubePrimitive(pose=_pose_xy(0.0, 0.0, ROBOT_HEIGHT / 2),
                            size=_vec(ROBOT_SIZE, ROBOT_SIZE, ROBOT_HEIGHT), color=_color(0.15, 0.15, 0.2, 0.85))
    heading = fm.ArrowPrimitive(pose=_pose_xy(0.0, 0.0, ROBOT_HEIGHT + 0.02), shaft_length=0.35,
                                shaft_diameter=0.04, head_length=0.12, head_diameter=0.1,
                                color=_color(1.0, 0.2, 0.2))
    return _entity(time_ns, frame, "robot", frame_locked=True, cubes=[body], arrows=[heading])


def target_entity(time_ns: int, x: float, y: float, phi: float | None) -> fm.SceneEntity:
    """The target marker: a flat disc at (x, y), with an arrow along phi if the target has a heading."""
    disc = fm.CylinderPrimitive(pose=_pose_xy(x, y, 0.01), size=_vec(0.3, 0.3, 0.02), bottom_scale=1.0,
                                top_scale=1.0, color=_color(0.1, 0.6, 1.0, 0.8))
    arrows = []
    if phi is not None:
        arrows.append(fm.ArrowPrimitive(pose=_pose_xy(x, y, 0.03, phi), shaft_length=0.3, shaft_diameter=0.03,
                                        head_length=0.1, head_diameter=0.08, color=_color(0.1, 0.6, 1.0)))
    return _entity(time_ns, "world", "target", frame_locked=False, cylinders=[disc], arrows=arrows)


def _entity(time_ns: int, frame: str, id_: str, frame_locked: bool, **primitives: list) -> fm.SceneEntity:
    return fm.SceneEntity(timestamp=timestamp(time_ns), frame_id=frame, id=id_,
                          lifetime=fm.Duration(sec=0, nsec=0), frame_locked=frame_locked, metadata=[],
                          **primitives)
