"""Reader, summary and `cosim info` on real logs, and clear errors on bad files."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from cosim import cli
from cosim.errors import CosimError
from cosim.cli.info import format_summary
from cosim.logging import McapLog, log_summary, read_messages, read_topic_arrays, read_topics_arrays
from cosim.logging.topics import example_payload

MS = 1_000_000
TICKS = 600


@pytest.fixture(scope="module")
def run_log(tmp_path_factory):
    """0.6 s of a fake run: 1 kHz topics, vision at 30 Hz, tf, scene, events; small chunks."""
    path = tmp_path_factory.mktemp("logs") / "run.mcap"
    meta = {"scenario": {"name": "sprint", "seed": "42"}, "fmus": {"TurtlePlant": "ab" * 32}}
    with McapLog(path, meta, chunk_size=32 * 1024) as log:
        log.write_event(0, "info", "run start")
        for k in range(TICKS):
            t = k * MS
            log.write("/plant/truth", t, {**example_payload("/plant/truth", k), "x": 0.001 * k})
            wheels = example_payload("/plant/wheels", k)
            wheels["slip"] = [0.01 * k, None, -0.01 * k]
            log.write("/plant/wheels", t, wheels)
            traction = example_payload("/traction", k)
            traction["source"] = "report" if k < 300 else "observer"
            log.write("/traction", t, traction)
            if k % 33 == 0:
                log.write("/sensors/vision", t, example_payload("/sensors/vision", k))
            log.write_tf(t, "world", "robot", 0.001 * k, 0.0, 0.0)
            log.write_scene(t, (1.0, 2.0))
        log.write_event((TICKS - 1) * MS, "info", "run end")
    return path


def test_read_messages_all_and_filtered(run_log):
    everything = list(read_messages(run_log))
    times = [t for _, t, _ in everything]
    assert times == sorted(times) and times[0] == 0 and times[-1] == (TICKS - 1) * MS
    vision = list(read_messages(run_log, ["/sensors/vision"]))
    assert [t for _, t, _ in vision] == [k * MS for k in range(0, TICKS, 33)]
    assert vision[2][2] == example_payload("/sensors/vision", 66)
    events = [p["message"] for _, _, p in read_messages(run_log, ["/events"])]
    assert events == ["run start", "run end"]


def test_read_topic_arrays_shapes_nulls_bools_strings(run_log):
    truth = read_topic_arrays(run_log, "/plant/truth")
    assert list(truth)[:4] == ["t_ns", "t", "x", "y"]
    assert truth["t_ns"].dtype == np.int64 and len(truth["t_ns"]) == TICKS
    np.testing.assert_allclose(truth["t"], np.arange(TICKS) * 1e-3)
    np.testing.assert_allclose(truth["x"], 0.001 * np.arange(TICKS))
    wheels = read_topic_arrays(run_log, "/plant/wheels")
    assert wheels["slip"].shape == (TICKS, 3)
    assert np.isnan(wheels["slip"][:, 1]).all()
    np.testing.assert_allclose(wheels["slip"][:, 2], -0.01 * np.arange(TICKS))
    traction = read_topic_arrays(run_log, "/traction")
    assert traction["slip_x"].dtype == bool
    assert traction["slip_x"].tolist() == [example_payload("/traction", k)["slip_x"] for k in range(TICKS)]
    assert traction["source"].tolist() == ["report"] * 300 + ["observer"] * 300
    tf = read_topic_arrays(run_log, "/tf")
    np.testing.assert_allclose(tf["translation.x"], 0.001 * np.arange(TICKS))


def test_read_topic_arrays_empty_and_unknown(run_log):
    control = read_topic_arrays(run_log, "/control")  # in the catalogue, never written
    assert len(control["t"]) == 0 and control["U"].shape == (0,)
    with pytest.raises(CosimError, match="'/bogus' is not in"):
        read_topic_arrays(run_log, "/bogus")


def test_log_summary(run_log):
    s = log_summary(run_log)
    assert s.start_ns == 0 and s.end_ns == (TICKS - 1) * MS
    assert s.duration_s == pytest.approx((TICKS - 1) * 1e-3)
    counts = {t.topic: t.count for t in s.topics}
    n_vision = len(range(0, TICKS, 33))
    n_scene = len(list(read_messages(run_log, ["/scene"])))
    assert counts == {"/plant/truth": TICKS, "/plant/wheels": TICKS, "/traction": TICKS,
                      "/sensors/vision": n_vision, "/tf": TICKS, "/scene": n_scene, "/events": 2}
    assert s.message_count == sum(counts.values())
    schemas = {t.topic: t.schema_name for t in s.topics}
    assert schemas["/plant/truth"] == "turtle.PlantTruth" and schemas["/tf"] == "foxglove.FrameTransform"
    rates = {t.topic: t.rate_hz for t in s.topics}
    assert rates["/plant/truth"] == pytest.approx(1000, rel=0.01)
    assert rates["/sensors/vision"] == pytest.approx(1000 / 33, rel=0.1)
    assert s.metadata == {"scenario": {"name": "sprint", "seed": "42"}, "fmus": {"TurtlePlant": "ab" * 32}}
    assert s.chunk_count > 1 and s.library.startswith("foxglove-sdk")


def test_format_summary_lists_every_topic(run_log):
    s = log_summary(run_log)
    text = format_summary(s)
    for t in s.topics:
        row = next(line for line in text.splitlines() if line.startswith(t.topic + " "))
        assert t.schema_name in row and f" {t.count} " in row and f"{t.rate_hz:.1f} Hz" in row
    assert "scenario:" in text and "seed = 42" in text
    assert f"duration {s.duration_s:.3f} s" in text


@pytest.fixture()
def bad_files(run_log, tmp_path):
    data = run_log.read_bytes()
    files = {"missing": tmp_path / "nope.mcap", "text": tmp_path / "notes.mcap",
             "empty": tmp_path / "empty.mcap", "half": tmp_path / "half.mcap",
             "minus1": tmp_path / "minus1.mcap", "dir": tmp_path / "adir.mcap"}
    files["text"].write_text("this is a text file, not a log\n")
    files["empty"].write_bytes(b"")
    files["half"].write_bytes(data[: len(data) // 2])
    files["minus1"].write_bytes(data[:-1])
    files["dir"].mkdir()
    return files


@pytest.mark.parametrize("kind, message", [
    ("missing", "no such file"), ("text", "not an MCAP file"), ("empty", "not an MCAP file"),
    ("half", "truncated"), ("minus1", "truncated"), ("dir", "cannot open")])
def test_bad_files_raise_one_line_cosim_error(bad_files, kind, message):
    path = bad_files[kind]
    for call in (lambda: log_summary(path), lambda: list(read_messages(path)),
                 lambda: read_topic_arrays(path, "/plant/truth")):
        with pytest.raises(CosimError, match=message) as info:
            call()
        assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_corrupted_chunk_is_reported(run_log, tmp_path):
    data = bytearray(run_log.read_bytes())
    for i in range(2000, 2064):  # inside the first chunk's compressed bytes
        data[i] ^= 0x5A
    bad = tmp_path / "corrupt.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(CosimError, match="corrupt"):
        list(read_messages(bad))


def test_cli_info(run_log, bad_files, capsys, tmp_path):
    good = tmp_path / "copy.mcap"
    shutil.copy(run_log, good)
    assert cli.main(["info", str(good)]) == 0
    out = capsys.readouterr().out
    assert "/plant/truth" in out and "turtle.PlantTruth" in out
    for kind in ("missing", "text", "half"):
        assert cli.main(["info", str(bad_files[kind])]) == 2
        err = capsys.readouterr().err
        assert err.startswith("cosim: error: log:") and err.count("\n") == 1


def test_read_several_topics_in_one_pass_matches_single_reads(run_log):
    both = read_topics_arrays(run_log, ["/plant/wheels", "/sensors/vision", "/control"])
    assert set(both) == {"/plant/wheels", "/sensors/vision", "/control"}
    for topic, columns in both.items():
        single = read_topic_arrays(run_log, topic)
        assert list(columns) == list(single)
        for name in columns:
            np.testing.assert_array_equal(columns[name], single[name])
