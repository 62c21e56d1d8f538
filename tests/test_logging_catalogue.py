"""The topic catalogue, the Foxglove schemas our messages must fit, and the shipped Foxglove layout."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from cosim.logging import TOPICS, foxglove, read_messages
from cosim.logging.topics import example_payload
from cosim.logging.writer import EPOCH_NS, McapLog

LAYOUT = Path(__file__).resolve().parents[1] / "foxglove" / "turtle-layout.json"

# design.md section 6 and the issue: topic -> schema name
EXPECTED = {
    "/plant/truth": "turtle.PlantTruth", "/plant/wheels": "turtle.Wheels", "/motors": "turtle.Motors",
    "/sensors/encoders": "turtle.Encoders", "/sensors/vision": "turtle.Vision",
    "/sensors/accelerometer": "turtle.Accelerometer", "/planner": "turtle.Planner",
    "/parking_brake": "turtle.ParkingBrake", "/phimaker": "turtle.Phimaker",
    "/traction": "turtle.Traction", "/control": "turtle.Control", "/observer": "turtle.Observer",
    "/fused": "turtle.Fused", "/traction/wheels": "turtle.WheelTraction",
    "/tf": "foxglove.FrameTransform", "/scene": "foxglove.SceneUpdate", "/events": "foxglove.Log",
}


def test_catalogue_has_the_contract_topics():
    assert {name: t.schema_name for name, t in TOPICS.items()} == EXPECTED


def test_generated_schema_matches_fields():
    for name, topic in TOPICS.items():
        if not topic.is_custom:
            continue
        schema = topic.json_schema()
        assert schema["title"] == topic.schema_name
        assert list(schema["properties"]) == list(topic.field_names()) == schema["required"]
        for f in topic.fields:
            prop = schema["properties"][f.name]
            if f.size is not None:
                assert prop["type"] == "array" and prop["minItems"] == prop["maxItems"] == f.size
            if f.unit:
                assert f"[{f.unit}]" in prop["description"]
        # every example payload is valid against its own schema
        conforms(example_payload(name, 1.0), schema, name)


def conforms(value, schema: dict, where: str) -> None:
    """A small JSON Schema check (type, properties, items, oneOf consts): enough to prove that our
    messages only use what Foxglove's schemas declare."""
    if "oneOf" in schema:
        assert value in [c["const"] for c in schema["oneOf"]], where
        return
    kind = schema.get("type")
    kinds = kind if isinstance(kind, list) else [kind]
    checks = {"object": lambda v: isinstance(v, dict), "array": lambda v: isinstance(v, list),
              "string": lambda v: isinstance(v, str), "boolean": lambda v: isinstance(v, bool),
              "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
              "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
              "null": lambda v: v is None}
    assert any(checks[k](value) for k in kinds), f"{where}: {value!r} is not {kinds}"
    if isinstance(value, dict):
        props = schema["properties"]
        for key, sub in value.items():
            assert key in props, f"{where}.{key} is not in the schema"
            conforms(sub, props[key], f"{where}.{key}")
    elif isinstance(value, list):
        for i, item in enumerate(value):
            conforms(item, schema["items"], f"{where}[{i}]")
    if isinstance(value, int) and "minimum" in schema:
        assert schema["minimum"] <= value <= schema.get("maximum", value), where


def test_foxglove_messages_fit_foxglove_schemas(tmp_path):
    time = EPOCH_NS + 1_234_567_890
    conforms(foxglove.frame_transform(time, "world", "robot", 1.0, 2.0, 0.3),
             foxglove.FRAME_TRANSFORM_SCHEMA, "tf")
    conforms(foxglove.log_message(time, 3, "hello"), foxglove.LOG_SCHEMA, "log")
    scene = {"deletions": [{"timestamp": foxglove.stamp(time), "type": 1, "id": ""}],
             "entities": [foxglove.field_entity(time), foxglove.robot_entity(time),
                          foxglove.robot_entity(time, "robot_estimate", estimate=True),
                          foxglove.target_entity(time, 1.0, 2.0, 0.5)]}
    conforms(scene, foxglove.SCENE_UPDATE_SCHEMA, "scene")
    # and what McapLog.write_scene actually writes
    with McapLog(tmp_path / "s.mcap") as log:
        log.write_scene(0, (1.0, 2.0, 0.5))
    (_, _, written), = read_messages(tmp_path / "s.mcap")
    conforms(written, foxglove.SCENE_UPDATE_SCHEMA, "written scene")


def test_foxglove_schema_shapes():
    assert foxglove.FRAME_TRANSFORM_SCHEMA["title"] == "foxglove.FrameTransform"
    assert set(foxglove.FRAME_TRANSFORM_SCHEMA["properties"]) == {
        "timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"}
    levels = foxglove.LOG_SCHEMA["properties"]["level"]["oneOf"]
    assert [(c["title"], c["const"]) for c in levels] == [
        ("UNKNOWN", 0), ("DEBUG", 1), ("INFO", 2), ("WARNING", 3), ("ERROR", 4), ("FATAL", 5)]
    entity = foxglove.SCENE_UPDATE_SCHEMA["properties"]["entities"]["items"]["properties"]
    assert {"arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"} <= set(entity)
    stamp = foxglove.stamp(EPOCH_NS + 2_000_000_001)
    assert stamp == {"sec": EPOCH_NS // 10**9 + 2, "nsec": 1}


# ---------------------------------------------------------------- the shipped layout
_PATH = re.compile(r"^(?P<topic>/[\w/]+)\.(?P<field>\w+)(?:\[(?P<index>\d+)\])?$")


def layout_paths(layout: dict) -> list[str]:
    return [p["value"] for cfg in layout["configById"].values() for p in cfg.get("paths", [])]


def panel_ids(tree) -> list[str]:
    if isinstance(tree, str):
        return [tree]
    return panel_ids(tree["first"]) + panel_ids(tree["second"])


def check_path(path: str) -> None:
    """Assert that a Foxglove message path names a catalogue field (with a valid index for arrays)."""
    m = _PATH.match(path)
    assert m, f"unsupported message path {path!r}"
    topic = TOPICS.get(m["topic"])
    assert topic is not None and topic.is_custom, f"{path}: unknown topic"
    fields = {f.name: f for f in topic.fields}
    assert m["field"] in fields, f"{path}: no field {m['field']} in {topic.name}"
    size = fields[m["field"]].size
    if m["index"] is None:
        assert size is None, f"{path}: array field plotted without an index"
    else:
        assert size is not None and int(m["index"]) < size, f"{path}: bad index"


def test_layout_paths_exist_in_catalogue():
    paths = layout_paths(json.loads(LAYOUT.read_text()))
    assert len(paths) >= 20
    for path in paths:
        check_path(path)


@pytest.mark.parametrize("bad", ["/plant/truth.nope", "/nope.x", "/tf.translation",
                                 "/plant/wheels.slip", "/plant/wheels.slip[3]", "/planner.ax[0]"])
def test_path_check_catches_bad_paths(bad):
    with pytest.raises(AssertionError):
        check_path(bad)


def test_layout_panels_cover_the_report_figures():
    layout = json.loads(LAYOUT.read_text())
    configs = layout["configById"]
    assert sorted(panel_ids(layout["layout"])) == sorted(configs)
    three_d = next(c for k, c in configs.items() if k.startswith("3D!"))
    assert three_d["followTf"] == "robot"
    assert set(three_d["topics"]) <= set(TOPICS)
    logs = [c for k, c in configs.items() if k.startswith("RosOut!")]
    assert [c["topicToRender"] for c in logs] == ["/events"]
    paths = set(layout_paths(layout))
    for needed in ("/planner.ax", "/parking_brake.ax", "/plant/truth.ax_local", "/planner.case_x",
                   "/planner.case_y", "/planner.overshoot_x", "/traction.safety_factor",
                   "/plant/truth.vx", "/plant/truth.vy", "/plant/wheels.slip[0]",
                   "/plant/wheels.slip[1]", "/plant/wheels.slip[2]"):
        assert needed in paths
