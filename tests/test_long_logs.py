"""Long logs (issue 13): the column reader behind `cosim plot` / `cosim compare` gives exactly what
the general reader gives, also for files without message indexes; the min/max decimation keeps every
extreme; `cosim info`, `plot` and `compare` refuse a FIFO or a pipe at once. (Extracted-FMU folders:
tests/test_log_integrity.py, with the killed runs.)"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import pytest

from cosim.errors import CosimError

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def small_chunk_log(tmp_path_factory, fmus):
    """A real 0.6 s wet-patch run whose 16 KB chunks give ~100 chunks."""
    from cosim.master import Simulation
    from cosim.config.scenario import apply_overrides, load

    out = tmp_path_factory.mktemp("long") / "wp.mcap"
    os.environ["COSIM_MCAP_CHUNK_SIZE"] = "16384"
    try:
        s = Simulation(apply_overrides(load("wet-patch"), ["duration=0.6"]), out).run()
    finally:
        del os.environ["COSIM_MCAP_CHUNK_SIZE"]
    assert s.completed
    return out


@pytest.fixture(scope="module")
def default_chunk_log(tmp_path_factory, fmus):
    """A real 1 s x-move run with the writer's default chunks (4 chunks of ~3500 messages)."""
    from cosim.master import Simulation
    from cosim.config.scenario import apply_overrides, load

    out = tmp_path_factory.mktemp("long") / "x.mcap"
    assert Simulation(apply_overrides(load("x-move"), ["duration=1.0"]), out).run().completed
    return out


WANTED = {"/plant/truth": ["x", "ax_local", "vy"], "/plant/wheels": ["slip", "N"],
          "/traction": ["safety_factor", "slip_x"], "/sensors/encoders": ["counts"],
          "/sensors/vision": ["x", "t_taken"], "/observer": ["a_local", "slip_y"]}


def test_columns_equal_the_general_reader(small_chunk_log):
    from cosim.logging.columns import read_columns
    from cosim.logging.reader import log_summary, read_topics_arrays

    assert log_summary(small_chunk_log).chunk_count > 50
    fast = read_columns(small_chunk_log, WANTED)
    ref = read_topics_arrays(small_chunk_log, list(WANTED))
    for topic, fields in WANTED.items():
        assert len(fast[topic]["t_ns"]) > 10
        np.testing.assert_array_equal(fast[topic]["t_ns"], ref[topic]["t_ns"])
        for name in fields:
            a, b = fast[topic][name], ref[topic][name]
            assert a.shape == b.shape and a.dtype == b.dtype, (topic, name, a.dtype, b.dtype)
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("index, compression", [("CHUNK", "ZSTD"), ("ALL", "NONE"), ("ALL", "LZ4")])
def test_columns_of_other_writers_and_nulls(tmp_path, index, compression):
    """Files by the official mcap writer: with chunk indexes only (no message index: the chunks are
    scanned), uncompressed or lz4 chunks; JSON nulls become NaN; a wanted field a message lacks is a
    one-line error."""
    import orjson
    from mcap.writer import CompressionType, IndexType, Writer

    from cosim.logging.columns import read_columns
    from cosim.logging.writer import EPOCH_NS

    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=2048, index_types=getattr(IndexType, index),
                   compression=getattr(CompressionType, compression))
        w.start()
        sid = w.register_schema("turtle.PlantTruth", "jsonschema", b"{}")
        truth = w.register_channel("/plant/truth", "json", sid)
        other = w.register_channel("/other", "json", sid)
        for k in range(500):
            t = EPOCH_NS + k * 1_000_000
            x = None if k % 7 == 0 else k * 0.5
            w.add_message(truth, t, orjson.dumps({"x": x, "w": [k, None, 2 * k]}), t)
            w.add_message(other, t, orjson.dumps({"y": 1}), t)
        w.finish()
    d = read_columns(path, {"/plant/truth": ["x", "w"]})["/plant/truth"]
    assert len(d["t"]) == 500 and d["t_ns"][-1] == 499_000_000
    assert np.isnan(d["x"][::7]).all() and d["x"][1] == 0.5
    assert d["w"].shape == (500, 3) and np.isnan(d["w"][:, 1]).all() and d["w"][10, 2] == 20
    with pytest.raises(CosimError, match="has no field 'nope'"):
        read_columns(path, {"/plant/truth": ["nope"]})
    with pytest.raises(CosimError, match="not in .* nor in the topic catalogue"):
        read_columns(path, {"/nowhere": ["x"]})


def _flip_in_an_index(log: Path, field: str) -> tuple[int, int, str]:
    """(byte, mask, topic) of one bit to flip in a message index record of `log`: in an entry's
    log time or offset (far out of the chunk) or in the record's entry length so that it holds
    entries fewer (/plant/truth), or in an offset so that it points at another message of the
    channel (searched for among WANTED's topics in the real log)."""
    import struct

    from mcap.reader import make_reader

    with open(log, "rb") as f:
        summary = make_reader(f).get_summary()
    ids = {c.topic: c.id for c in summary.channels.values()}
    raw = log.read_bytes()
    chunks = summary.chunk_indexes
    # the index record: opcode, length (u64), channel (u16), entries length (u32), then
    # (log time, offset) pairs of 8 bytes each
    for topic in ["/plant/truth", *WANTED]:
        for ci in chunks[len(chunks) // 2:] + chunks[:len(chunks) // 2]:
            rec = ci.message_index_offsets.get(ids[topic])
            if rec is None:
                continue
            (body,) = struct.unpack_from("<I", raw, rec + 11)
            if field in ("time", "offset"):
                return rec + 15 + (0 if field == "time" else 8) + 2, 0x10, topic
            if field == "entries":
                bit = next(b for b in range(4, 32) if body >> b & 1)
                return rec + 11 + bit // 8, 1 << bit % 8, topic
            offsets = np.frombuffer(raw, dtype="<u8", count=body // 8, offset=rec + 15)[1::2].tolist()
            others = set(offsets)
            for i, o in enumerate(offsets):
                for bit in range(24):
                    if o ^ (1 << bit) in others:
                        return rec + 15 + 16 * i + 8 + bit // 8, 1 << bit % 8, topic
    raise AssertionError(f"no flip of kind {field} in {log}")


@pytest.mark.parametrize("field", ["time", "offset", "offset onto another message", "entries"])
def test_a_flipped_bit_in_a_message_index_changes_nothing(small_chunk_log, default_chunk_log, tmp_path, field):
    """The message index has no CRC: one flipped bit in a message's log time (or its offset) there
    must not move a point of `cosim plot`'s figures; the times come from the CRC-checked records.
    An offset flipped onto another message of the channel (found in the real log: 12 of 561,680
    single-bit flips of a 1 s log's offsets do) or an entry length flipped to fewer entries would
    repeat or leave out messages: the index must account for the chunk's messages exactly, else
    the chunk is scanned."""
    from cosim.logging.columns import read_columns

    log = default_chunk_log if field == "offset onto another message" else small_chunk_log
    at, mask, topic = _flip_in_an_index(log, field)
    data = bytearray(log.read_bytes())
    data[at] ^= mask
    flipped = tmp_path / "flipped.mcap"
    flipped.write_bytes(bytes(data))
    want = {topic: WANTED[topic]}
    a, b = read_columns(log, want)[topic], read_columns(flipped, want)[topic]
    for k in ("t", *WANTED[topic]):
        assert np.array_equal(a[k], b[k]), k


def test_envelope_keeps_every_extreme():
    from cosim.logging.columns import envelope

    rng = np.random.default_rng(3)
    n = 600_001
    t = np.arange(n) * 1e-3
    y = rng.normal(size=n)
    y[123_457] = 50.0      # a one-tick spike
    y[400_000] = -40.0
    y[5] = np.nan
    tt, yy = envelope(t, y, bins=2000)
    assert len(tt) <= 4400 and np.all(np.diff(tt) >= 0)
    assert np.nanmax(yy) == 50.0 and np.nanmin(yy) == -40.0
    assert tt[np.nanargmax(yy)] == t[123_457]
    # per bin, the envelope holds the bin's true min and max
    per = -(-n // 2000)
    for b in (0, 17, n // per - 1):
        seg = y[b * per:(b + 1) * per]
        assert np.nanmax(seg) in yy and np.nanmin(seg) in yy
    y2 = np.column_stack([y, -y])
    tt2, yy2 = envelope(t, y2, bins=2000)
    assert yy2.shape[1] == 2 and np.nanmax(yy2[:, 1]) == 40.0 and np.nanmin(yy2[:, 1]) == -50.0
    short_t, short_y = envelope(t[:100], y[:100])
    assert len(short_t) == 100


def test_stream_envelope_holds_each_time_bins_extremes_in_any_block_order():
    """What `cosim plot` draws (and `cosim compare` for its lines), built chunk by chunk: per time
    bin its min and max with their times, whatever order the blocks come in; NaN skipped, a bin of
    NaN only a gap; a short series as it is; dots of a flag one per 1/4000 of the span past 4000."""
    from cosim.logging.columns import StreamEnvelope, StreamMarks

    rng = np.random.default_rng(5)
    n = 300_000
    t = np.arange(n) * 1e-3
    y = rng.normal(size=n)
    y[123_457] = 50.0
    y[200_001] = -40.0
    y[1000:1200] = np.nan                    # bin 6 (150 samples a bin) is NaN only
    env = StreamEnvelope(t[0], t[-1], bins=2000)
    blocks = np.array_split(np.arange(n), 97)
    for k in rng.permutation(len(blocks)):
        env.add(t[blocks[k]], y[blocks[k]])
    tt, yy = env.result()
    assert len(tt) == 4000 and np.all(np.diff(tt) >= 0)
    assert np.nanmax(yy) == 50.0 and tt[np.nanargmax(yy)] == t[123_457]
    assert np.nanmin(yy) == -40.0 and tt[np.nanargmin(yy)] == t[200_001]
    width = (t[-1] - t[0]) / 2000
    b = np.clip(np.floor((t - t[0]) / width), 0, 1999).astype(int)
    for k in (0, 17, 500, 1999):
        seg_t, seg_y = t[b == k], y[b == k]
        pair_t, pair_y = tt[2 * k: 2 * k + 2], yy[2 * k: 2 * k + 2]
        if np.isnan(seg_y).all():
            assert np.isnan(pair_y).all()
            continue
        lo, hi = np.nanargmin(seg_y), np.nanargmax(seg_y)
        assert sorted(pair_y) == [seg_y[lo], seg_y[hi]]
        assert set(pair_t) == {seg_t[lo], seg_t[hi]}
    assert np.isnan(yy[2 * b[1100]: 2 * b[1100] + 2]).all()
    short = StreamEnvelope(0.0, 1.0)
    short.add(t[50:100], y[50:100])
    short.add(t[:50], y[:50])
    st, sy = short.result()
    np.testing.assert_array_equal(st, t[:100])
    np.testing.assert_array_equal(sy, y[:100])
    marks = StreamMarks(t[0], t[-1])
    flag = np.zeros(n, dtype=bool)
    flag[10:20] = True
    marks.add(t, flag)
    np.testing.assert_array_equal(marks.result(), t[10:20])
    flag[:] = rng.random(n) < 0.5
    marks.add(t, flag)
    assert 3500 < len(marks.result()) <= 4001


def test_plot_and_compare_memory_does_not_grow_with_the_log(fmus, tmp_path, monkeypatch):
    """`cosim plot` and `cosim compare` stream the log: the peak of the memory Python and numpy
    allocate (tracemalloc) for a 40 s run is that of a 4 s run (with compare's segments and its
    calibration's ticks cut to 2000, so that both logs are several segments and calibration blocks
    long); the columns in memory were 10x."""
    import tracemalloc

    from cosim import cli
    from cosim.analysis import compare
    from cosim.analysis.log_figures import plot_log

    logs = {}
    for seconds in (4, 40):
        logs[seconds] = tmp_path / f"wp{seconds}.mcap"
        assert cli.main(["run", "wet-patch", "--duration", str(seconds), "--out", str(logs[seconds]), "--quiet"]) == 0
    monkeypatch.setattr(compare, "SEGMENT", 2000)
    monkeypatch.setattr(compare, "CAL_MAX_TICKS", 2000)   # the calibration's fit is bounded by it (60 s)
    monkeypatch.setattr(compare, "CAL_BLOCK", 50)         # ... in blocks that meet every segment

    def peak(fn) -> int:
        tracemalloc.start()
        try:
            fn()
            return tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()

    jobs = {"plot": lambda log: plot_log(log, tmp_path / "plot.png"),
            "compare": lambda log: compare.compare_log(log).plots(tmp_path / "figs")}
    for name, job in jobs.items():
        job(logs[4])                                  # imports and caches first
        short, long_ = peak(lambda: job(logs[4])), peak(lambda: job(logs[40]))
        assert long_ < 1.2 * short + 2e6, (name, short, long_)


def test_info_refuses_a_fifo_at_once(tmp_path, small_chunk_log, capsys):
    from cosim.cli import main

    fifo = tmp_path / "pipe.mcap"
    os.mkfifo(fifo)          # nobody writes it: opening it would block forever
    t0 = time.monotonic()
    assert main(["info", str(fifo)]) == 2
    assert time.monotonic() - t0 < 5
    assert capsys.readouterr().err.strip() == (
        f"cosim: error: log: {fifo} is a pipe (FIFO); logs are read by seeking to their summary, so a "
        f"regular file is needed (save the stream to a file first)")
    # A log given through a pipe (`cat LOG | cosim info /dev/stdin`): the same plain message.
    r, w = os.pipe()
    try:
        os.write(w, small_chunk_log.read_bytes()[:4096])
        assert main(["info", f"/dev/fd/{r}"]) == 2
        assert "is a pipe (FIFO)" in capsys.readouterr().err
    finally:
        os.close(r)
        os.close(w)
    for cmd in (["plot", str(fifo), "--out", str(tmp_path / "p.png")], ["compare", str(fifo)]):
        assert main(cmd) == 2 and "is a pipe (FIFO)" in capsys.readouterr().err
    # A regular file behind /dev/stdin-like paths works.
    with open(small_chunk_log, "rb") as f:
        assert main(["info", f"/dev/fd/{f.fileno()}"]) == 0
    assert "/plant/truth" in capsys.readouterr().out
