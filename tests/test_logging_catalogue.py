"""The topic catalogue, what Foxglove makes of real logs' schemas, and the shipped Foxglove layout."""

from __future__ import annotations

import json
from pathlib import Path

import fastjsonschema
import jsonschema
import pytest
from foxglove_rules import Unsupported, parse_json_schema, parse_protobuf_schema, resolve_path
from mcap.reader import make_reader

from cosim.logging.layout import layout_text, sdk_layout
from cosim.logging import TOPICS, read_messages
from cosim.logging.reader import message_decoder
from cosim.logging.topics import example_payload

LAYOUT = Path(__file__).resolve().parents[1] / "foxglove" / "turtle-layout.json"         # any run
LAYOUT_WHEEL = Path(__file__).resolve().parents[1] / "foxglove" / "turtle-layout-wheel.json"  # wheel method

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
    schema (checked against the Draft 2020-12 metaschema by jsonschema, messages validated by
    fastjsonschema): all fields present, right types, no null, no extra field;
    every Protobuf message must decode with its schema's descriptors."""
    every = set()
    for scenario, path in builtin_logs.items():
        channels = _channels(path)
        assert set(channels) <= set(TOPICS), scenario
        every |= set(channels)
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
                # compiled validator (fastjsonschema): the same rules as jsonschema, ~50x faster a message
                validators[topic] = fastjsonschema.compile(js)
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
                    try:
                        validators[channel.topic](payload)
                    except fastjsonschema.JsonSchemaValueException as exc:
                        raise AssertionError((scenario, channel.topic, exc.message)) from None
                else:
                    assert decoders[channel.topic](message.data), channel.topic  # decodes, not empty
                seen.add(channel.topic)
        assert seen == set(channels), scenario  # no channel without messages
    assert every == set(TOPICS)  # together the built-in scenarios log every catalogue topic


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
def layout_paths(layout: dict) -> list[str]:
    return [p["value"] for cfg in layout["configById"].values() for p in cfg.get("paths", [])]


def panel_ids(tree) -> list[str]:
    if isinstance(tree, str):
        return [tree]
    return panel_ids(tree["first"]) + panel_ids(tree["second"])


def log_types(path) -> dict[str, tuple[str, dict]]:
    """{topic: (root type, message definitions)} as Foxglove builds them from a log's schemas."""
    out = {}
    for topic, (channel, schema) in _channels(path).items():
        if schema.encoding == "jsonschema":
            out[topic] = (schema.name, parse_json_schema(json.loads(schema.data), schema.name))
        else:
            out[topic] = (schema.name, parse_protobuf_schema(schema.data, schema.name))
    return out


def test_layout_files_are_the_ones_built_from_code():
    assert LAYOUT.read_text() == layout_text("any"), "run: .venv/bin/python -m cosim.logging.layout"
    assert LAYOUT_WHEEL.read_text() == layout_text("wheel"), "run: .venv/bin/python -m cosim.logging.layout"
    # and the SDK's own Layout of the same panels serializes
    sdk = json.loads(sdk_layout().to_json())
    assert sdk["version"] == 1 and sdk["content"]["type"] == "split"


@pytest.mark.parametrize("path, n_plots", [(LAYOUT, 6), (LAYOUT_WHEEL, 7)])
def test_panels_are_titled_for_foxglove_and_for_lichtblick(path, n_plots):
    # Foxglove and Studio read foxglovePanelTitle, Lichtblick (since 1.15) only lichtblickPanelTitle
    layout = json.loads(path.read_text())
    plots = {k: c for k, c in layout["configById"].items() if k.startswith("Plot!")}
    assert len(plots) == n_plots
    for key, config in layout["configById"].items():
        assert "title" not in config, key  # not a Plot key: the app drops it
        assert config["foxglovePanelTitle"] and config["lichtblickPanelTitle"] == config["foxglovePanelTitle"], key
    assert sum(len(c["paths"]) for c in plots.values()) >= 30
    assert sorted(panel_ids(layout["layout"])) == sorted(layout["configById"])


def _check_layout_on_log(layout: dict, types: dict, counts: dict, frames: set, scenario: str) -> None:
    """Every plot line of the layout resolves in the log to a number Foxglove can plot and its topic
    has messages (no empty panel); the 3D and Log panels' topics and frames exist."""
    for p in layout_paths(layout):
        topic = p.rpartition(".")[0]
        assert counts.get(topic, 0) > 0, (scenario, p)
        assert resolve_path(p, types) in ("float64", "bool"), (scenario, p)
    for key, config in layout["configById"].items():
        if key.startswith("3D!"):
            assert config["followTf"] in frames
            assert {k.removeprefix("frame:") for k in config["transforms"]} <= frames
            for topic in config["topics"]:
                assert types[topic][0] == "foxglove.SceneUpdate" and counts[topic] > 0, topic
        if key.startswith("RosOut!"):
            assert types[config["topicToRender"]][0] == "foxglove.Log" and counts[config["topicToRender"]] > 0


def test_no_layout_panel_is_empty_in_any_builtin_log(builtin_logs, tmp_path):
    """turtle-layout.json has data in every panel in every built-in log; turtle-layout-wheel.json in
    every log of the wheel method; `cosim layout LOG` picks the wheel one exactly for those logs."""
    import subprocess
    import sys

    from cosim.logging import log_summary

    any_layout, wheel_layout = json.loads(LAYOUT.read_text()), json.loads(LAYOUT_WHEEL.read_text())
    picked = {}
    for scenario, path in builtin_logs.items():
        types = log_types(path)
        counts = {t.topic: t.count for t in log_summary(path).topics}
        frames = {m["child_frame_id"] for _, _, m in read_messages(path, ["/tf"])}
        _check_layout_on_log(any_layout, types, counts, frames, scenario)
        if "/traction/wheels" in counts:
            _check_layout_on_log(wheel_layout, types, counts, frames, scenario)
        out = tmp_path / f"{scenario}.layout.json"
        r = subprocess.run([sys.executable, "-m", "cosim", "layout", str(path), "--out", str(out)],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        chosen = json.loads(out.read_text())
        _check_layout_on_log(chosen, types, counts, frames, scenario)
        picked[scenario] = chosen == wheel_layout
        assert chosen in (any_layout, wheel_layout)
    assert sorted(s for s, w in picked.items() if w) == ["push", "sprint", "wet-patch"]
    # a log it cannot use: one line, exit 2
    bad = tmp_path / "notes.mcap"
    bad.write_text("no log")
    r = subprocess.run([sys.executable, "-m", "cosim", "layout", str(bad)], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.startswith("cosim: error:") and len(r.stderr.splitlines()) == 1


@pytest.mark.parametrize("bad", ["/plant/truth.nope", "/nope.x", "/tf.translation.w",
                                 "/plant/wheels.slip", "/planner.ax[0]", "/tf.translation[0]"])
def test_path_check_catches_bad_paths(builtin_logs, bad):
    with pytest.raises(AssertionError):
        resolve_path(bad, log_types(builtin_logs["x-move"]))
    assert resolve_path("/tf.translation.x", log_types(builtin_logs["x-move"])) == "float64"


@pytest.mark.parametrize("path", [LAYOUT, LAYOUT_WHEEL])
def test_layout_panels_cover_the_report_figures(path):
    layout = json.loads(path.read_text())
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


def test_message_validation_catches_what_foxglove_would_not_show():
    # the validator of the schema test, on messages that break the rules
    validate = fastjsonschema.compile(TOPICS["/planner"].json_schema())
    good = example_payload("/planner", 1.0)
    validate(good)
    for bad in ({**good, "ax": None}, {**good, "case_x": 1.5}, {k: v for k, v in good.items() if k != "eta"},
                {**good, "extra": 1.0}):
        with pytest.raises(fastjsonschema.JsonSchemaValueException):
            validate(bad)
