"""cosim.logging.recover on files cut anywhere: never a crash, always a prefix of the messages; and the
column reader on the same SDK-written log."""

from __future__ import annotations

import pytest
from mcap.reader import make_reader

from cosim.errors import CosimError
from cosim.logging import McapLog
from cosim.logging.recover import recover, scan_log
from cosim.logging.topics import example_payload

MS = 1_000_000


def raw(path):
    with open(path, "rb") as f:
        return [(c.topic, m.log_time, bytes(m.data)) for _, c, m in make_reader(f).iter_messages(log_time_order=False)]


@pytest.fixture(scope="module")
def full_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("recover") / "full.mcap"
    with McapLog(path, {"run": {"seed": "3"}}, chunk_size=32 * 1024) as log:
        log.write_event(0, "info", "run start")
        for k in range(1500):
            log.write("/plant/truth", k * MS, example_payload("/plant/truth", float(k)))
            log.write("/traction", k * MS, example_payload("/traction", float(k)))
            log.write_tf(k * MS, "world", "robot", 0.001 * k, 0.0, 0.01 * k)
            log.write_scene(k * MS, (1.0, 2.0))
    return path


@pytest.mark.parametrize("fraction", [0.05, 0.2, 0.37, 0.5, 0.73, 0.9, 0.999])
def test_a_log_cut_anywhere_recovers_a_prefix_of_its_messages(full_log, tmp_path, fraction):
    data = full_log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * fraction)])
    scan = scan_log(cut)
    assert not scan.finalized
    fixed = tmp_path / "fixed.mcap"
    result = recover(cut, fixed)
    got, want = raw(fixed), raw(full_log)
    assert len(got) == result.messages == scan.messages
    assert got == want[: len(got)]
    if fraction > 0.2:
        assert len(got) > 0.5 * fraction * len(want)  # most of what reached the disk
    with open(fixed, "rb") as f:
        assert {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()} == {"run": {"seed": "3"}}


def test_finalized_log_scans_as_such(full_log):
    scan = scan_log(full_log)
    assert scan.finalized and scan.messages == len(raw(full_log)) and scan.partial_messages == 0


def test_recover_refuses_to_overwrite_its_input(full_log):
    with pytest.raises(CosimError, match="--out must differ"):
        recover(full_log, full_log)


def test_column_reader_decodes_the_sdk_protobuf_topics(full_log):
    # cosim.logging.columns (plot, compare) on a foxglove.Log channel: decoded by its schema, not as JSON
    from cosim.logging.columns import read_columns

    cols = read_columns(full_log, {"/events": ["level", "line"], "/plant/truth": ["x"]})
    assert cols["/events"]["level"].tolist() == [2] and len(cols["/plant/truth"]["x"]) == 1500
