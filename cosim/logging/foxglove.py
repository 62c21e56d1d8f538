"""Foxglove well-known schemas (JSON encoding) and builders for their messages.

The schema names (`foxglove.FrameTransform`, `foxglove.SceneUpdate`, `foxglove.Log`) are what makes
Foxglove's 3D and Log panels recognise a topic. The JSON Schemas below reproduce the ones published in
the foxglove/schemas repository (schemas/jsonschema/*.json), built from the same small parts
(Time, Vector3, Quaternion, Pose, Color, Point3, ...), with every property and enum value of theirs.
Timestamps are {"sec", "nsec"} objects.

The scene: the MSL field (18 m x 12 m between the lines), the robot (0.52 m square footprint, 0.8 m
tall, the MSL size limit) drawn in the `robot` frame so it follows /tf, an outline of the estimate in
`robot_estimate`, and the target marker.
"""

from __future__ import annotations

import math

FRAME_TRANSFORM = "foxglove.FrameTransform"
SCENE_UPDATE = "foxglove.SceneUpdate"
LOG = "foxglove.Log"

LOG_LEVELS = {"unknown": 0, "debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}


# ---------------------------------------------------------------- schema parts (as in foxglove/schemas)
def _num(description: str) -> dict:
    return {"type": "number", "description": description}


def _time(description: str) -> dict:
    return {"type": "object", "title": "time", "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
        "description": description}


def _duration(description: str) -> dict:
    return {"type": "object", "title": "duration", "properties": {
        "sec": {"type": "integer"},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
        "description": description}


def _vector3(description: str) -> dict:
    return {"title": "foxglove.Vector3", "description": description, "type": "object",
            "properties": {a: _num(f"{a} coordinate length") for a in "xyz"}}


def _point3(description: str) -> dict:
    return {"title": "foxglove.Point3", "description": description, "type": "object",
            "properties": {a: _num(f"{a} coordinate position") for a in "xyz"}}


def _quaternion(description: str) -> dict:
    return {"title": "foxglove.Quaternion", "description": description, "type": "object",
            "properties": {a: _num(f"{a} value") for a in "xyzw"}}


def _pose(description: str) -> dict:
    return {"title": "foxglove.Pose", "description": description, "type": "object", "properties": {
        "position": _vector3("Point denoting position in 3D space"),
        "orientation": _quaternion("Quaternion denoting orientation in 3D space")}}


def _color(description: str) -> dict:
    names = {"r": "Red", "g": "Green", "b": "Blue", "a": "Alpha"}
    return {"title": "foxglove.Color", "description": description, "type": "object",
            "properties": {k: _num(f"{v} value between 0 and 1") for k, v in names.items()}}


def _enum(title: str, description: str, values: list[tuple[str, int, str | None]]) -> dict:
    one_of = []
    for name, value, text in values:
        one_of.append({"title": name, "const": value, **({"description": text} if text else {})})
    return {"title": title, "description": description, "oneOf": one_of}


def _array(items: dict, description: str) -> dict:
    return {"type": "array", "items": items, "description": description}


def _indices() -> dict:
    return _array({"type": "integer", "minimum": 0},
                  "Indices into the `points` and `colors` attribute arrays, which can be used to avoid "
                  "duplicating attribute data.\n\nIf omitted or empty, indexing will not be used. This "
                  "default behavior is equivalent to specifying [0, 1, ..., N-1] for the indices (where N "
                  "is the number of `points` provided).")


def _primitive(title: str, description: str, properties: dict) -> dict:
    return {"title": title, "description": description, "type": "object", "properties": properties}


def _scene_entity() -> dict:
    bool_ = lambda d: {"type": "boolean", "description": d}  # noqa: E731
    str_ = lambda d: {"type": "string", "description": d}  # noqa: E731
    arrow = _primitive("foxglove.ArrowPrimitive", "A primitive representing an arrow", {
        "pose": _pose("Position of the arrow's tail and orientation of the arrow. Identity orientation "
                      "means the arrow points in the +x direction."),
        "shaft_length": _num("Length of the arrow shaft"),
        "shaft_diameter": _num("Diameter of the arrow shaft"),
        "head_length": _num("Length of the arrow head"),
        "head_diameter": _num("Diameter of the arrow head"),
        "color": _color("Color of the arrow")})
    cube = _primitive("foxglove.CubePrimitive", "A primitive representing a cube or rectangular prism", {
        "pose": _pose("Position of the center of the cube and orientation of the cube"),
        "size": _vector3("Size of the cube along each axis"),
        "color": _color("Color of the cube")})
    sphere = _primitive("foxglove.SpherePrimitive", "A primitive representing a sphere or ellipsoid", {
        "pose": _pose("Position of the center of the sphere and orientation of the sphere"),
        "size": _vector3("Size (diameter) of the sphere along each axis"),
        "color": _color("Color of the sphere")})
    cylinder = _primitive("foxglove.CylinderPrimitive",
                          "A primitive representing a cylinder, elliptic cylinder, or truncated cone", {
        "pose": _pose("Position of the center of the cylinder and orientation of the cylinder. The flat "
                      "face(s) are perpendicular to the z-axis."),
        "size": _vector3("Size of the cylinder's bounding box"),
        "bottom_scale": _num("0-1, ratio of the diameter of the cylinder's bottom face (min z) to the "
                             "bottom of the bounding box"),
        "top_scale": _num("0-1, ratio of the diameter of the cylinder's top face (max z) to the top of "
                          "the bounding box"),
        "color": _color("Color of the cylinder")})
    rgba = _color("A color in RGBA format")
    line = _primitive("foxglove.LinePrimitive", "A primitive representing a series of points connected by lines", {
        "type": _enum("foxglove.LineType", "Drawing primitive to use for lines", [
            ("LINE_STRIP", 0, "Connected line segments: 0-1, 1-2, ..., (n-1)-n"),
            ("LINE_LOOP", 1, "Closed polygon: 0-1, 1-2, ..., (n-1)-n, n-0"),
            ("LINE_LIST", 2, "Individual line segments: 0-1, 2-3, 4-5, ...")]),
        "pose": _pose("Origin of lines relative to reference frame"),
        "thickness": _num("Line thickness"),
        "scale_invariant": bool_("Indicates whether `thickness` is a fixed size in screen pixels (true), "
                                 "or specified in world coordinates and scales with distance from the "
                                 "camera (false)"),
        "points": _array(_point3("A point representing a position in 3D space"), "Points along the line"),
        "color": _color("Solid color to use for the whole line. One of `color` or `colors` must be provided."),
        "colors": _array(rgba, "Per-point colors (if specified, must have the same length as `points`). "
                               "One of `color` or `colors` must be provided."),
        "indices": _indices()})
    triangles = _primitive("foxglove.TriangleListPrimitive",
                           "A primitive representing a set of triangles or a surface tiled by triangles", {
        "pose": _pose("Origin of triangles relative to reference frame"),
        "points": _array(_point3("A point representing a position in 3D space"),
                         "Vertices to use for triangles, interpreted as a list of triples (0-1-2, 3-4-5, ...)"),
        "color": _color("Solid color to use for the whole shape. One of `color` or `colors` must be provided."),
        "colors": _array(rgba, "Per-vertex colors (if specified, must have the same length as `points`). "
                               "One of `color` or `colors` must be provided."),
        "indices": _indices()})
    text = _primitive("foxglove.TextPrimitive", "A primitive representing a text label", {
        "pose": _pose("Position of the center of the text box and orientation of the text. Identity "
                      "orientation means the text is oriented in the xy-plane and flows from -x to +x."),
        "billboard": bool_("Whether the text should respect `pose.orientation` (false) or always face the "
                           "camera (true)"),
        "font_size": _num("Font size (height of one line of text)"),
        "scale_invariant": bool_("Indicates whether `font_size` is a fixed size in screen pixels (true), or "
                                 "specified in world coordinates and scales with distance from the camera "
                                 "(false)"),
        "color": _color("Color of the text"),
        "text": str_("Text")})
    model = _primitive("foxglove.ModelPrimitive",
                       "A primitive representing a 3D model file loaded from an external URL or embedded data", {
        "pose": _pose("Origin of model relative to reference frame"),
        "scale": _vector3("Scale factor to apply to the model along each axis"),
        "color": _color("Solid color to use for the whole model if `override_color` is true."),
        "override_color": bool_("Whether to use the color specified in `color` instead of any materials "
                                "embedded in the original model."),
        "url": str_("URL pointing to model file. One of `url` or `data` should be provided."),
        "media_type": str_("[Media type](https://developer.mozilla.org/en-US/docs/Web/HTTP/Basics_of_HTTP/"
                           "MIME_types) of embedded model (e.g. `model/gltf-binary`). Required if `data` is "
                           "provided instead of `url`. Overrides the inferred media type if `url` is provided."),
        "data": {"type": "string", "contentEncoding": "base64",
                 "description": "Embedded model. One of `url` or `data` should be provided. If `data` is "
                                "provided, `media_type` must be set to indicate the type of the data."}})
    key_value = _primitive("foxglove.KeyValuePair", "A key with its associated value",
                           {"key": str_("Key"), "value": str_("Value")})
    return _primitive("foxglove.SceneEntity",
                      "A visual element in a 3D scene. An entity may be composed of multiple primitives "
                      "which all share the same frame of reference.", {
        "timestamp": _time("Timestamp of the entity"),
        "frame_id": str_("Frame of reference"),
        "id": str_("Identifier for the entity. A entity will replace any prior entity on the same topic "
                   "with the same `id`."),
        "lifetime": _duration("Length of time (relative to `timestamp`) after which the entity should be "
                              "automatically removed. Zero value indicates the entity should remain "
                              "visible until it is replaced or deleted."),
        "frame_locked": bool_("Whether the entity should keep its location in the fixed frame (false) or "
                              "follow the frame specified in `frame_id` as it moves relative to the fixed "
                              "frame (true)"),
        "metadata": _array(key_value, "Additional user-provided metadata associated with the entity. Keys "
                                      "must be unique."),
        "arrows": _array(arrow, "Arrow primitives"),
        "cubes": _array(cube, "Cube primitives"),
        "spheres": _array(sphere, "Sphere primitives"),
        "cylinders": _array(cylinder, "Cylinder primitives"),
        "lines": _array(line, "Line primitives"),
        "triangles": _array(triangles, "Triangle list primitives"),
        "texts": _array(text, "Text primitives"),
        "models": _array(model, "Model primitives")})


_COMMENT = "Generated by https://github.com/foxglove/schemas"

FRAME_TRANSFORM_SCHEMA: dict = {
    "title": FRAME_TRANSFORM, "description": "A transform between two reference frames in 3D space",
    "$comment": _COMMENT, "type": "object", "properties": {
        "timestamp": _time("Timestamp of transform"),
        "parent_frame_id": {"type": "string", "description": "Name of the parent frame"},
        "child_frame_id": {"type": "string", "description": "Name of the child frame"},
        "translation": _vector3("Translation component of the transform"),
        "rotation": _quaternion("Rotation component of the transform")}}

SCENE_UPDATE_SCHEMA: dict = {
    "title": SCENE_UPDATE, "description": "An update to the entities displayed in a 3D scene",
    "$comment": _COMMENT, "type": "object", "properties": {
        "deletions": _array(_primitive(
            "foxglove.SceneEntityDeletion", "Command to remove previously published entities", {
                "timestamp": _time("Timestamp of the deletion. Only matching entities earlier than this "
                                   "timestamp will be deleted."),
                "type": _enum("foxglove.SceneEntityDeletionType", "Type of deletion action to perform", [
                    ("MATCHING_ID", 0, "Delete the existing entity on the same topic that has the "
                                       "provided `id`"),
                    ("ALL", 1, "Delete all existing entities on the same topic")]),
                "id": {"type": "string",
                       "description": "Identifier which must match if `type` is `MATCHING_ID`."}}),
            "Scene entities to delete"),
        "entities": _array(_scene_entity(), "Scene entities to add or replace")}}

LOG_SCHEMA: dict = {
    "title": LOG, "description": "A log message", "$comment": _COMMENT, "type": "object", "properties": {
        "timestamp": _time("Timestamp of log message"),
        "level": _enum("foxglove.LogLevel", "Log level", [
            (name.upper(), value, None) for name, value in LOG_LEVELS.items()]),
        "message": {"type": "string", "description": "Log message"},
        "name": {"type": "string", "description": "Process or node name"},
        "file": {"type": "string", "description": "Filename"},
        "line": {"type": "integer", "minimum": 0, "description": "Line number in the file"}}}


# ---------------------------------------------------------------- message builders
def stamp(time_ns: int) -> dict:
    """A Foxglove {"sec", "nsec"} timestamp from integer nanoseconds since the Unix epoch."""
    sec, nsec = divmod(time_ns, 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def yaw_quaternion(phi: float) -> dict:
    """The quaternion of a rotation by phi (rad) about z."""
    return {"x": 0.0, "y": 0.0, "z": math.sin(0.5 * phi), "w": math.cos(0.5 * phi)}


def frame_transform(time_ns: int, parent: str, child: str, x: float, y: float, phi: float) -> dict:
    """A planar foxglove.FrameTransform: child at (x, y) rotated by phi about z in the parent frame."""
    return {"timestamp": stamp(time_ns), "parent_frame_id": parent, "child_frame_id": child,
            "translation": {"x": x, "y": y, "z": 0.0}, "rotation": yaw_quaternion(phi)}


def log_message(time_ns: int, level: int, message: str, name: str = "cosim") -> dict:
    """A foxglove.Log message (file and line are left empty: events come from the simulation)."""
    return {"timestamp": stamp(time_ns), "level": level, "message": message, "name": name,
            "file": "", "line": 0}


# MSL field geometry (m): the lines enclose 18 x 12 m; areas per the MSL rules' field drawing.
FIELD_LENGTH, FIELD_WIDTH = 18.0, 12.0
CENTRE_CIRCLE_RADIUS = 2.0
PENALTY_AREA = (2.25, 6.5)  # depth along X, width along Y
GOAL_AREA = (0.75, 3.5)
GOAL_WIDTH, GOAL_DEPTH = 2.0, 0.6
ROBOT_SIZE, ROBOT_HEIGHT = 0.52, 0.8

_WHITE = {"r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0}
_GREEN = {"r": 0.10, "g": 0.45, "b": 0.15, "a": 1.0}
_IDENTITY = {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
             "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def _pose_xy(x: float, y: float, z: float = 0.0, phi: float = 0.0) -> dict:
    return {"position": {"x": x, "y": y, "z": z}, "orientation": yaw_quaternion(phi)}


def _rect(x0: float, y0: float, x1: float, y1: float) -> list[dict]:
    return [{"x": x0, "y": y0, "z": 0.0}, {"x": x1, "y": y0, "z": 0.0},
            {"x": x1, "y": y1, "z": 0.0}, {"x": x0, "y": y1, "z": 0.0}]


def _loop(points: list[dict]) -> dict:
    return {"type": 1, "pose": _IDENTITY, "thickness": 0.125, "scale_invariant": False,
            "points": points, "color": _WHITE}


def field_entity(time_ns: int) -> dict:
    """The MSL field as a SceneEntity in the `world` frame (origin at the centre spot, X along the length)."""
    hl, hw = FIELD_LENGTH / 2, FIELD_WIDTH / 2
    circle = [{"x": CENTRE_CIRCLE_RADIUS * math.cos(a), "y": CENTRE_CIRCLE_RADIUS * math.sin(a), "z": 0.0}
              for a in (2 * math.pi * k / 48 for k in range(48))]
    lines = [_loop(_rect(-hl, -hw, hl, hw)), _loop(circle),
             {**_loop([{"x": 0.0, "y": -hw, "z": 0.0}, {"x": 0.0, "y": hw, "z": 0.0}]), "type": 0}]
    for side in (-1.0, 1.0):
        for depth, width in (PENALTY_AREA, GOAL_AREA):
            lines.append({**_loop(_rect(side * hl, -width / 2, side * (hl - depth), width / 2))})
    goals = [{"pose": _pose_xy(side * (hl + GOAL_DEPTH / 2), 0.0, 0.5), "size":
              {"x": GOAL_DEPTH, "y": GOAL_WIDTH, "z": 1.0}, "color": {"r": 0.9, "g": 0.9, "b": 0.9, "a": 0.3}}
             for side in (-1.0, 1.0)]
    turf = {"pose": _pose_xy(0.0, 0.0, -0.01), "size": {"x": FIELD_LENGTH + 2.0, "y": FIELD_WIDTH + 2.0,
                                                         "z": 0.01}, "color": _GREEN}
    return _entity(time_ns, "world", "field", frame_locked=False, lines=lines, cubes=[turf] + goals)


def robot_entity(time_ns: int, frame: str = "robot", estimate: bool = False) -> dict:
    """The robot (0.52 m square, 0.8 m tall) in its own frame, frame-locked so it follows /tf.

    With estimate=True: a translucent outline for the observer's estimate frame.
    """
    if estimate:
        s = ROBOT_SIZE / 2
        outline = {**_loop(_rect(-s, -s, s, s)), "thickness": 0.02,
                   "color": {"r": 1.0, "g": 0.8, "b": 0.0, "a": 1.0}}
        return _entity(time_ns, frame, "robot_estimate", frame_locked=True, lines=[outline])
    body = {"pose": _pose_xy(0.0, 0.0, ROBOT_HEIGHT / 2), "size": {"x": ROBOT_SIZE, "y": ROBOT_SIZE,
                                                                    "z": ROBOT_HEIGHT},
            "color": {"r": 0.15, "g": 0.15, "b": 0.2, "a": 0.85}}
    heading = {"pose": _pose_xy(0.0, 0.0, ROBOT_HEIGHT + 0.02), "shaft_length": 0.35, "shaft_diameter": 0.04,
               "head_length": 0.12, "head_diameter": 0.1, "color": {"r": 1.0, "g": 0.2, "b": 0.2, "a": 1.0}}
    return _entity(time_ns, frame, "robot", frame_locked=True, cubes=[body], arrows=[heading])


def target_entity(time_ns: int, x: float, y: float, phi: float | None) -> dict:
    """The target marker: a flat disc at (x, y), with an arrow along phi if the target has a heading."""
    disc = {"pose": _pose_xy(x, y, 0.01), "size": {"x": 0.3, "y": 0.3, "z": 0.02}, "bottom_scale": 1.0,
            "top_scale": 1.0, "color": {"r": 0.1, "g": 0.6, "b": 1.0, "a": 0.8}}
    arrows = []
    if phi is not None:
        arrows.append({"pose": _pose_xy(x, y, 0.03, phi), "shaft_length": 0.3, "shaft_diameter": 0.03,
                       "head_length": 0.1, "head_diameter": 0.08, "color": {"r": 0.1, "g": 0.6, "b": 1.0,
                                                                              "a": 1.0}})
    return _entity(time_ns, "world", "target", frame_locked=False, cylinders=[disc], arrows=arrows)


def _entity(time_ns: int, frame: str, id_: str, frame_locked: bool, **primitives: list) -> dict:
    entity = {"timestamp": stamp(time_ns), "frame_id": frame, "id": id_,
              "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": frame_locked, "metadata": []}
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        entity[kind] = primitives.get(kind, [])
    return entity
