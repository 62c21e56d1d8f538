"""The topic catalogue, the Foxglove schemas our messages must fit, and the shipped Foxglove layout."""

from __future__ import annotations

import json
import re
from pathlib import Path

import jsonschema
import pytest
from foxglove_rules import Unsupported, parse_json_schema, parse_protobuf_schema
from mcap.reader import make_reader

from cosim.logging import TOPICS, read_messages
from cosim.logging.reader import message_decoder
from cosim.logging.topics import example_payload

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
                assert prop["items"]["type"] == f.type
            else:
                assert prop["type"] == f.type  # one JSON type, never a list
            if f.unit:
                assert f"[{f.unit}]" in prop["description"]
        # every example payload is valid against its own schema
        jsonschema.validate(example_payload(name, 1.0), schema)


def _channels(path):
    """{topic: (channel, schema)} of a log, from its summary."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    return {ch.topic: (ch, summary.schemas[ch.schema_id]) for ch in summary.channels.values()}


def test_every_channel_schema_of_every_builtin_log_parses_in_foxglove_and_every_message_fits(builtin_logs):
    """What Foxglove does with a log: parse each channel's schema with its own rules (Studio's
    JSON Schema parser: object root, one type per field, items for arrays; Protobuf descriptors for
    the SDK's topics), then decode the messages. Every JSON message must validate against its
    schema (jsonschema, Draft 2020-12): all fields present, right types, no null, no extra field;
    every Protobuf message must decode with its schema's descriptors."""
    for scenario, path in builtin_logs.items():
        channels = _channels(path)
        assert set(channels) == set(TOPICS), scenario
        validators, decoders = {}, {}
        for topic, (channel, schema) in channels.items():
            entry = TOPICS[topic]
            assert schema.name == entry.schema_name
            if entry.is_custom:
                assert (channel.message_encoding, schema.encoding) == ("json", "jsonschema"), topic
                js = json.loads(schema.data)
                jsonschema.Draft202012Validator.check_schema(js)
                types = parse_json_schema(js, schema.name)[schema.name]
                assert set(types) == set(entry.field_names()) == set(js["required"]), topic
                assert js["additionalProperties"] is False
                validators[topic] = jsonschema.Draft202012Validator(js)
            else:  # the SDK's typed schemas, byte for byte
                assert (channel.message_encoding, schema.encoding) == ("protobuf", "protobuf"), topic
                sdk = entry.foxglove_type.get_schema()
                assert (schema.name, schema.data) == (sdk.name, sdk.data), topic
                parse_protobuf_schema(schema.data, schema.name)
                decoders[topic] = message_decoder(schema, channel.message_encoding)
        seen = set()
        with open(path, "rb") as f:
            for schema, channel, message in make_reader(f).iter_messages():
                if channel.topic in validators:
                    payload = json.loads(message.data)
                    errors = list(validators[channel.topic].iter_errors(payload))
                    assert not errors, (scenario, channel.topic, errors[0].message)
                else:
                    assert decoders[channel.topic](message.data), channel.topic  # decodes, not empty
                seen.add(channel.topic)
        assert seen == set(TOPICS), scenario


def test_studio_rules_reject_what_foxglove_drops():
    # The old nullable numbers, an array without items, a non-object root: each is dropped by the app.
    with pytest.raises(Unsupported, match="Unsupported type"):
        parse_json_schema({"type": "object", "properties": {"x": {"type": ["number", "null"]}}}, "t")
    with pytest.raises(Unsupported, match="array without items"):
        parse_json_schema({"type": "object", "properties": {"x": {"type": "array"}}}, "t")
    with pytest.raises(Unsupported, match="object"):
        parse_json_schema({"type": "array", "items": {"type": "number"}}, "t")
    with pytest.raises(Unsupported, match="Unsupported type"):
        parse_json_schema({"type": "object", "properties": {"x": {"type": "array", "items": {
            "type": "array", "items": {"type": "number"}}}}}, "t")
    # and every catalogue schema passes them
    for topic in TOPICS.values():
        if topic.is_custom:
            parse_json_schema(topic.json_schema(), topic.schema_name)


def test_scene_lines_carry_colors_and_indices(builtin_logs):
    """foxglove.SceneUpdate's LinePrimitive: points, a color, and colors / indices (empty: solid
    color, no indexing), in every /scene message."""
    scenes = [p for _, _, p in read_messages(builtin_logs["wet-patch"], ["/scene"])]
    assert scenes
    for scene in scenes:
        lines = [line for e in scene["entities"] for line in e["lines"]]
        assert len(lines) >= 8
        for line in lines:
            assert line["points"] and line["color"]["a"] > 0
            assert line["colors"] == [] and line["indices"] == []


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
