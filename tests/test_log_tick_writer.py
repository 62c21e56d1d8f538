"""The log's per-tick writer (issue 18): the run's messages written without the per-message Python,
/tf as ready bytes. It must write what the message-by-message path writes, byte for byte: the
validating log (`validate_log=True`, every payload checked against the catalogue) still goes through
`McapLog.write` / `write_tf`, so the two runs below are written by the two paths."""

from __future__ import annotations

import math
import random

import pytest
from mcap.reader import make_reader

from cosim.logging import foxglove


def _records(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = [(c.topic, m.log_time, m.publish_time, m.sequence, bytes(m.data))
                    for _, c, m in reader.iter_messages()]
        channels = [(c.id, c.topic, c.message_encoding, summary.schemas[c.schema_id].name,
                     summary.schemas[c.schema_id].data) for c in summary.channels.values()]
    return messages, channels


@pytest.mark.parametrize("name", ["wet-patch", "x-move"])
def test_the_tick_writer_writes_what_the_message_by_message_path_writes(tmp_path, fmus, name):
    from cosim.api import Simulation, load_scenario, override

    sc = override(load_scenario(name), ["duration=0.4"])
    fast, checked = tmp_path / "fast.mcap", tmp_path / "checked.mcap"
    sim = Simulation(sc, fast, fmu_paths=fmus)
    assert sim.run().completed
    assert Simulation(sc, checked, fmu_paths=fmus, validate_log=True).run().completed
    a, ca = _records(fast)
    b, cb = _records(checked)
    assert ca == cb                 # the same channels, ids, schemas
    assert len(a) == len(b) > 400 * 13
    assert a == b                   # every message: topic, times, sequence, bytes
    topics = {t for t, *_ in a}
    assert {"/tf", "/scene", "/events", "/sensors/vision", "/plant/truth", "/motors"} <= topics
    assert "log_writer" in sim.system.source


def test_cosim_system_code_shows_the_log_writer(fmus, capsys):
    from cosim.cli import main

    assert main(["system", "wet-patch", "--code"]) == 0
    out = capsys.readouterr().out
    assert "def write(t_ns, log_time):" in out and "K_0(E({'counts': B_encoders.counts}), log_time)" in out
    assert "X(topic, t_ns, payload)" in out   # the vision frames, through McapLog.write


def _cases():
    vals = [0.0, -0.0, 1.0, -1.5, 1e-300, 5e-324, 1e300, math.inf, -math.inf, math.nan, math.pi, -1e-17]
    times = [0, 1, 999_999_999, 1_000_000_000, 1_767_225_600_000_000_000, 1_767_225_600_123_000_000,
             1_767_225_600_000_000_001, 4_294_967_295 * 10**9 + 999_999_999]
    for t in times:
        for x in vals:
            for y in vals[:6]:
                for phi in vals:
                    if not math.isinf(phi):
                        yield t, x, y, phi
    rng = random.Random(18)
    for _ in range(5000):
        yield (rng.randrange(0, 4_000_000_000 * 10**9), rng.uniform(-20, 20), rng.uniform(-20, 20),
               rng.uniform(-10, 10))


def test_tf_bytes_are_the_sdk_encoding_of_the_frame_transform():
    n = 0
    for parent, child in (("world", "robot"), ("world", "robot_estimate"), ("", "robot"), ("w", "")):
        header = foxglove.frames_header(parent, child)
        for t, x, y, phi in _cases():
            want = foxglove.frame_transform(t, parent, child, x, y, phi).encode()
            assert foxglove.frame_transform_bytes(t, header, x, y, phi) == want, (parent, child, t, x, y, phi)
            n += 1
    assert n > 20_000


def test_write_tf_still_checks_the_time_order(tmp_path):
    from cosim.errors import CosimError
    from cosim.logging import McapLog

    with McapLog(tmp_path / "t.mcap") as log:
        log.write_tf(2_000_000, "world", "robot", 1.0, 2.0, 0.5)
        with pytest.raises(CosimError, match="earlier than the last message"):
            log.write_tf(1_000_000, "world", "robot", 1.0, 2.0, 0.5)
        log.advance(2_000_000)
        with pytest.raises(CosimError, match="earlier than the last message"):
            log.advance(1_000_000)
