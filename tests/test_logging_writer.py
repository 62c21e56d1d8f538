"""McapLog (foxglove-sdk writer) writes real MCAP files that the official mcap reader reads back exactly."""

from __future__ import annotations

import json
import math
import struct
import zlib

import numpy as np
import orjson
import pytest
from mcap.reader import NonSeekingReader, make_reader

from cosim.errors import CosimError
from cosim.logging import EPOCH_NS, TOPICS, McapLog, get_topic
from cosim.logging.reader import message_decoder
from cosim.logging.topics import example_payload
from cosim.logging.writer import SCENE_PERIOD_NS, validate_payload

CUSTOM = [name for name, t in TOPICS.items() if t.is_custom]
MS = 1_000_000


def official_messages(path):
    """(topic, schema, channel, message) for every message, read linearly with CRC checks."""
    with open(path, "rb") as f:
        reader = NonSeekingReader(f, validate_crcs=True)
        return [(c.topic, s, c, m) for s, c, m in reader.iter_messages()]


def decoded(item) -> dict:
    """A message of official_messages decoded by its own schema (JSON or the SDK's Protobuf)."""
    _, schema, channel, msg = item
    return message_decoder(schema, channel.message_encoding)(msg.data)


def write_all_topics(path, ticks, **kwargs):
    """Every custom topic each tick with tick-dependent values; returns what was written."""
    written = []
    with McapLog(path, {"run": {"seed": "7"}}, validate=True, **kwargs) as log:
        for k in range(ticks):
            for name in CUSTOM:
                payload = example_payload(name, float(k))
                log.write(name, k * MS, payload)
                written.append((name, k * MS, payload))
    return written


def test_round_trip_counts_order_schemas_and_payloads(tmp_path):
    path = tmp_path / "run.mcap"
    written = write_all_topics(path, 50)
    got = official_messages(path)
    assert len(got) == len(written)
    for (topic, t_ns, payload), (g_topic, schema, channel, msg) in zip(written, got):
        assert g_topic == topic
        assert msg.log_time == msg.publish_time == EPOCH_NS + t_ns
        assert channel.message_encoding == "json"
        assert schema.encoding == "jsonschema"
        assert schema.name == get_topic(topic).schema_name
        assert json.loads(schema.data) == get_topic(topic).json_schema()
        assert json.loads(msg.data) == payload
    log_times = [m.log_time for *_, m in got]
    assert log_times == sorted(log_times)


def test_summary_statistics_indexes_and_crc(tmp_path):
    path = tmp_path / "run.mcap"
    written = write_all_topics(path, 400, chunk_size=16 * 1024)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        stats = summary.statistics
        assert stats.message_count == len(written)
        assert stats.message_start_time == EPOCH_NS
        assert stats.message_end_time == EPOCH_NS + 399 * MS
        by_topic = {summary.channels[c].topic: n for c, n in stats.channel_message_counts.items()}
        assert by_topic == {name: 400 for name in CUSTOM}
        assert stats.chunk_count == len(summary.chunk_indexes) > 5
        assert all(ci.compression == "zstd" for ci in summary.chunk_indexes)
        # bounded chunks: at most chunk_size plus one message and the schema + channel records that a
        # topic's first message brings along
        biggest = (max(len(orjson.dumps(p)) for *_, p in written)
                   + max(len(orjson.dumps(t.json_schema())) for t in TOPICS.values() if t.is_custom) + 3 * 64)
        assert max(ci.uncompressed_size for ci in summary.chunk_indexes) <= 16 * 1024 + biggest
        # indexed (seeking) read gives the same messages as the linear read
        seek = [(c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages()]
    linear = [(t, m.log_time, m.data) for t, _, _, m in official_messages(path)]
    assert seek == linear
    # footer's summary CRC covers summary start .. footer's summary_offset_start
    raw = path.read_bytes()
    summary_start, _, crc = struct.unpack("<QQI", raw[-8 - 20:-8])
    assert crc == zlib.crc32(raw[summary_start:-8 - 4])


def test_one_topic_read_by_index_matches(tmp_path):
    path = tmp_path / "run.mcap"
    write_all_topics(path, 300, chunk_size=8 * 1024)
    with open(path, "rb") as f:
        got = [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=["/planner"])]
    assert got == [example_payload("/planner", float(k)) for k in range(300)]


def test_non_finite_numbers_are_rejected_when_validated_and_numpy_is_accepted(tmp_path):
    # The schemas have one type per field and no null (Foxglove's parser): a validated log rejects
    # NaN and None, naming the field; the unvalidated fast path writes them as null (valid JSON).
    with McapLog(tmp_path / "v.mcap", validate=True) as log:
        for bad in (math.nan, math.inf, None):
            with pytest.raises(CosimError, match="/observer.x: expected a number"):
                log.write("/observer", 0, {**example_payload("/observer"), "x": bad})
        with pytest.raises(CosimError, match="/observer.var\\[8\\]: expected a number, got inf"):
            log.write("/observer", 0, {**example_payload("/observer"), "var": [1.0] * 8 + [math.inf]})
        log.write("/observer", 0, {**example_payload("/observer"), "vx": np.float64(1.5),
                                   "var": np.arange(9.0), "slip_x": np.bool_(True)})
    (_, _, _, msg), = official_messages(tmp_path / "v.mcap")
    back = json.loads(msg.data)
    assert back["vx"] == 1.5 and back["slip_x"] is True and back["var"] == list(range(9))
    path = tmp_path / "run.mcap"
    payload = example_payload("/observer")
    payload.update(x=math.nan, y=math.inf, phi=-math.inf, vx=np.float64(1.5),
                   var=np.array([1.0, np.nan, 3.0, 4, 5, 6, 7, 8, np.inf]), slip_x=np.bool_(True))
    with McapLog(path) as log:
        log.write("/observer", 0, payload)
    (_, _, _, msg), = official_messages(path)
    text = msg.data.decode()
    assert "NaN" not in text and "Infinity" not in text
    back = json.loads(text)
    assert back["x"] is None and back["y"] is None and back["phi"] is None
    assert back["vx"] == 1.5 and back["slip_x"] is True
    assert back["var"] == [1.0, None, 3.0, 4, 5, 6, 7, 8, None]


def test_time_going_backwards_is_rejected_and_file_stays_valid(tmp_path):
    path = tmp_path / "run.mcap"
    with McapLog(path) as log:
        log.write("/parking_brake", 5 * MS, {"ax": 1.0, "ay": 2.0})
        log.write("/parking_brake", 5 * MS, {"ax": 1.5, "ay": 2.0})  # equal time is fine
        with pytest.raises(CosimError, match="t_ns.*earlier"):
            log.write("/parking_brake", 4 * MS, {"ax": 3.0, "ay": 4.0})
        log.write("/parking_brake", 6 * MS, {"ax": 5.0, "ay": 6.0})
    assert [json.loads(m.data)["ax"] for *_, m in official_messages(path)] == [1.0, 1.5, 5.0]


@pytest.mark.parametrize("exc_type", [RuntimeError, KeyboardInterrupt])
def test_finalized_after_exception_inside_with(tmp_path, exc_type):
    path = tmp_path / "run.mcap"
    with pytest.raises(exc_type):
        with McapLog(path, {"run": {"scenario": "sprint"}}, chunk_size=4096) as log:
            for k in range(1000):
                log.write("/parking_brake", k * MS, {"ax": float(k), "ay": 0.0})
                if k == 700:
                    raise exc_type("stop here")
    assert log.closed
    got = official_messages(path)
    brake = [json.loads(m.data)["ax"] for t, *_, m in got if t == "/parking_brake"]
    assert brake == [float(k) for k in range(701)]
    events = [decoded(g) for g in got if g[0] == "/events"]
    assert len(events) == 1 and events[0]["level"] == 4
    assert events[0]["message"] == f"run aborted: {exc_type.__name__}: stop here"
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary().statistics.message_count == 702
        assert {m.name: m.metadata for m in reader.iter_metadata()} == {"run": {"scenario": "sprint"}}


def test_close_is_idempotent_and_writing_after_close_fails(tmp_path):
    path = tmp_path / "run.mcap"
    log = McapLog(path)
    log.write("/parking_brake", 0, {"ax": 0.0, "ay": 0.0})
    log.close()
    size = path.stat().st_size
    log.close()
    assert path.stat().st_size == size
    with pytest.raises(CosimError, match="closed"):
        log.write("/parking_brake", MS, {"ax": 0.0, "ay": 0.0})
    with pytest.raises(CosimError, match="closed"):
        log.write("/planner", MS, example_payload("/planner"))
    assert len(official_messages(path)) == 1


def test_empty_log_is_valid(tmp_path):
    path = tmp_path / "empty.mcap"
    with McapLog(path, {"run": {"seed": "1"}}):
        pass
    with open(path, "rb") as f:
        reader = make_reader(f)
        assert reader.get_summary().statistics.message_count == 0
        assert [m.name for m in reader.iter_metadata()] == ["run"]


def test_bad_input_errors_name_the_field(tmp_path):
    with pytest.raises(CosimError, match="metadata\\['run'\\]\\['seed'\\]"):
        McapLog(tmp_path / "a.mcap", {"run": {"seed": 7}})
    with McapLog(tmp_path / "b.mcap") as log:
        with pytest.raises(CosimError, match="unknown topic '/nope'"):
            log.write("/nope", 0, {})
        with pytest.raises(CosimError, match="/tf: a Foxglove topic.*write_tf"):
            log.write("/tf", 0, {"parent_frame_id": "world"})
        with pytest.raises(CosimError, match="t_ns: expected an integer"):
            log.write("/parking_brake", 0.001, {"ax": 0.0, "ay": 0.0})
        with pytest.raises(CosimError, match="t_ns: expected a time >= 0"):
            log.write("/parking_brake", -1, {"ax": 0.0, "ay": 0.0})
        with pytest.raises(CosimError, match="level"):
            log.write_event(0, "loud", "x")
        with pytest.raises(CosimError, match="/parking_brake: payload cannot be encoded"):
            log.write("/parking_brake", 0, {"ax": object(), "ay": 0.0})
        log.write("/parking_brake", np.int64(3), {"ax": 0.0, "ay": 0.0})  # numpy ints are fine


def test_validation_against_catalogue():
    good = example_payload("/control")
    validate_payload("/control", good)
    with pytest.raises(CosimError, match="/control: missing field\\(s\\) err_x"):
        validate_payload("/control", {k: v for k, v in good.items() if k != "err_x"})
    with pytest.raises(CosimError, match="/control: unknown field\\(s\\) extra"):
        validate_payload("/control", {**good, "extra": 1.0})
    with pytest.raises(CosimError, match="/control.U: expected 3 elements, got 2"):
        validate_payload("/control", {**good, "U": [1.0, 2.0]})
    with pytest.raises(CosimError, match="/control.ref_x: expected a number, got 'a'"):
        validate_payload("/control", {**good, "ref_x": "a"})
    with pytest.raises(CosimError, match="/traction.slip_x: expected a boolean"):
        validate_payload("/traction", {**example_payload("/traction"), "slip_x": 1.0})
    with pytest.raises(CosimError, match="/sensors/encoders.counts\\[1\\]: expected a integer"):
        validate_payload("/sensors/encoders", {"counts": [1, 2.5, 3]})
    with pytest.raises(CosimError, match="/sensors/accelerometer.a_body_x: expected a number, got None"):
        validate_payload("/sensors/accelerometer", {**example_payload("/sensors/accelerometer"),
                                                    "a_body_x": None})


def test_validate_flag_checks_payloads_in_write(tmp_path):
    with McapLog(tmp_path / "v.mcap", validate=True) as log:
        with pytest.raises(CosimError, match="missing"):
            log.write("/parking_brake", 0, {"ax": 1.0})
    with McapLog(tmp_path / "nv.mcap") as log:  # unvalidated: the fast path trusts the master
        log.write("/parking_brake", 0, {"ax": 1.0})


def yaw(q):
    return 2.0 * math.atan2(q["z"], q["w"])


def test_tf_and_events(tmp_path):
    path = tmp_path / "tf.mcap"
    with McapLog(path) as log:
        log.write_tf(1_500_000_123, "world", "robot", 1.0, -2.0, 2.5)
        log.write_tf(1_500_000_123, "world", "robot_estimate", 1.1, -2.1, -3.0)
        log.write_event(2 * 10**9, "warning", "wheel 2 slipping")
        log.write_event(2 * 10**9, 2, "run end")
    got = official_messages(path)
    assert [t for t, *_ in got] == ["/tf", "/tf", "/events", "/events"]
    assert got[0][1].name == "foxglove.FrameTransform" and got[2][1].name == "foxglove.Log"
    assert all(g[2].message_encoding == "protobuf" for g in got)
    tf0, tf1 = (decoded(g) for g in got[:2])
    assert tf0["timestamp"] == {"sec": (EPOCH_NS + 1_500_000_123) // 10**9, "nsec": 500_000_123}
    assert (tf0["parent_frame_id"], tf0["child_frame_id"]) == ("world", "robot")
    assert (tf0["translation"]["x"], tf0["translation"]["y"]) == (1.0, -2.0)
    assert yaw(tf0["rotation"]) == pytest.approx(2.5) and yaw(tf1["rotation"]) == pytest.approx(-3.0)
    ev = [decoded(g) for g in got[2:]]
    assert [(e["level"], e["message"]) for e in ev] == [(3, "wheel 2 slipping"), (2, "run end")]


def test_scene_rate_change_and_content(tmp_path):
    path = tmp_path / "scene.mcap"
    written = []
    with McapLog(path) as log:
        for k in range(2000):  # 2 s of 1 kHz ticks, target moves at 0.5 s
            target = (3.0, 1.0, 0.5) if k < 500 else (-2.0, 4.0, 0.5)
            if log.write_scene(k * MS, target):
                written.append(k * MS)
    times = [m.log_time - EPOCH_NS for *_, m in official_messages(path)]
    assert times == written
    expected = sorted(set(range(0, 2000 * MS, SCENE_PERIOD_NS)) | {500 * MS} | set(
        range(500 * MS, 2000 * MS, SCENE_PERIOD_NS)))
    assert times == expected
    scene = decoded(official_messages(path)[-1])
    entities = {e["id"]: e for e in scene["entities"]}
    assert set(entities) == {"field", "robot", "robot_estimate", "target"}
    assert entities["robot"]["frame_id"] == "robot" and entities["robot"]["frame_locked"] is True
    body = entities["robot"]["cubes"][0]["size"]
    assert (body["x"], body["y"], body["z"]) == (0.52, 0.52, 0.8)
    outline = entities["field"]["lines"][0]["points"]
    assert max(p["x"] for p in outline) - min(p["x"] for p in outline) == 18.0
    assert max(p["y"] for p in outline) - min(p["y"] for p in outline) == 12.0
    for line in entities["field"]["lines"] + entities["robot_estimate"]["lines"]:
        # foxglove.SceneUpdate's LinePrimitive: one color, and colors / indices present (empty)
        assert line["colors"] == [] and line["indices"] == [] and line["color"]["a"] == 1.0
    disc = entities["target"]["cylinders"][0]["pose"]["position"]
    assert (disc["x"], disc["y"]) == (-2.0, 4.0)
    assert yaw(entities["target"]["arrows"][0]["pose"]["orientation"]) == pytest.approx(0.5)


def test_streams_to_disk_while_running(tmp_path):
    path = tmp_path / "stream.mcap"
    with McapLog(path, chunk_size=8 * 1024) as log:
        for k in range(2000):
            log.write("/plant/truth", k * MS, example_payload("/plant/truth", float(k)))
        # chunks are compressed and written as they fill, not held until close
        on_disk = path.stat().st_size
        assert on_disk > 50 * 1024
    assert path.stat().st_size > on_disk


def test_scene_target_is_checked(tmp_path):
    with McapLog(tmp_path / "t.mcap") as log:
        with pytest.raises(CosimError, match="target"):
            log.write_scene(0, (1.0,))
        with pytest.raises(CosimError, match="target\\[1\\]"):
            log.write_scene(0, (1.0, math.nan))
        assert log.write_scene(0, np.array([1.0, 2.0])) is True
        assert log.write_scene(MS, np.array([1.0, 2.0])) is False


def test_same_input_gives_byte_identical_logs(tmp_path):
    # design.md: same scenario and seed -> same log; nothing wall-clock dependent goes in the file
    write_all_topics(tmp_path / "a.mcap", 300, chunk_size=8 * 1024)
    write_all_topics(tmp_path / "b.mcap", 300, chunk_size=8 * 1024)
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()


def test_closed_logs_release_their_sdk_channels(tmp_path):
    # Many runs in one process (benchmarks, scripts, this suite) must not pile up closed channels.
    import foxglove.channel

    def one(k):
        with McapLog(tmp_path / f"{k}.mcap") as log:
            log.write("/plant/truth", 0, example_payload("/plant/truth"))
            log.write_tf(0, "world", "robot", 0.0, 0.0, 0.0)
            log.write_event(0, "info", "x")

    one(0)
    before = len(foxglove.channel._channels_by_id)
    for k in range(1, 6):
        one(k)
    assert len(foxglove.channel._channels_by_id) == before
