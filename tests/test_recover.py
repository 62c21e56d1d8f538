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


def chunk_spans(path) -> list[tuple[int, int]]:
    from mcap.reader import SeekingReader

    with open(path, "rb") as f:
        return [(c.chunk_start_offset, c.chunk_length) for c in SeekingReader(f).get_summary().chunk_indexes]


@pytest.fixture(scope="module")
def big_chunks_log(tmp_path_factory):
    """The run's own chunk size (1 MiB uncompressed: several 128 KiB zstd blocks a chunk)."""
    path = tmp_path_factory.mktemp("recover") / "big.mcap"
    with McapLog(path, {"run": {"seed": "3"}}) as log:
        log.write_event(0, "info", "run start")
        for k in range(6000):
            log.write("/plant/truth", k * MS, example_payload("/plant/truth", float(k)))
            log.write("/traction", k * MS, example_payload("/traction", float(k)))
            log.write_tf(k * MS, "world", "robot", 0.001 * k, 0.0, 0.01 * k)
    return path


@pytest.mark.parametrize("where", [0.3, 0.6, 0.95])
def test_the_cut_off_chunk_gives_its_whole_messages_through_a_streaming_zstd_decoder(big_chunks_log, tmp_path,
                                                                                       where):
    # A finalized log cut inside its second chunk (a copy or a disk cut short): the chunk has its real
    # length, not the streaming writer's placeholder; its complete zstd blocks still decode.
    spans = chunk_spans(big_chunks_log)
    assert len(spans) >= 3
    start, length = spans[1]
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(big_chunks_log.read_bytes()[: start + int(length * where)])
    fixed = tmp_path / "fixed.mcap"
    result = recover(cut, fixed)
    got, want = raw(fixed), raw(big_chunks_log)
    assert result.chunks == 1 and result.partial_messages > 0
    assert got == want[: len(got)] and len(got) == result.messages
    print(f"cut at {where:.0%} of chunk 2: {result.partial_messages} whole messages of it recovered")


def test_no_whole_message_writes_nothing_and_exits_2(full_log, tmp_path):
    import subprocess
    import sys

    start, _ = chunk_spans(full_log)[0]
    cut = tmp_path / "early.mcap.partial"
    cut.write_bytes(full_log.read_bytes()[: start + 60])   # inside the first chunk's first block
    with pytest.raises(CosimError, match="nothing to recover"):
        recover(cut, tmp_path / "x.mcap")
    r = subprocess.run([sys.executable, "-m", "cosim", "recover", str(cut)], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.startswith("cosim: error: recover:") and "nothing written" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["early.mcap.partial"]   # nothing else on disk
    info = subprocess.run([sys.executable, "-m", "cosim", "info", str(cut)], capture_output=True, text=True)
    assert info.returncode == 2 and "Foxglove cannot open it" in info.stderr


@pytest.mark.parametrize("missing", [1, 4, 8])
def test_a_log_missing_its_last_bytes_is_not_finalized_for_recover_info_and_plot(full_log, tmp_path, capsys,
                                                                                missing):
    """The closing magic cut off (1-8 bytes): recover, info and plot agree it is not finalized, and
    recover gives a finalized log with every message."""
    from cosim import cli

    cut = tmp_path / "cut.mcap"
    cut.write_bytes(full_log.read_bytes()[:-missing])
    assert not scan_log(cut).finalized
    for command in (["info", str(cut)], ["plot", str(cut), "--out", str(tmp_path / "p.png")]):
        capsys.readouterr()
        assert cli.main(command) == 2
        assert "was not finalized" in capsys.readouterr().err and not (tmp_path / "p.png").exists()
    fixed = tmp_path / "fixed.mcap"
    assert cli.main(["recover", str(cut), "--out", str(fixed)]) == 0
    assert "wrote" in capsys.readouterr().out
    assert sorted(raw(fixed)) == sorted(raw(full_log))
