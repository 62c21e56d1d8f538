"""Fast, bounded-memory reading of a few fields of a few topics of a (long) log, and decimation for
plotting: what `cosim plot` and `cosim compare` use.

`read_columns(path, {"/plant/truth": ["x", "ax_local"], ...})` makes one pass over the file: each
chunk is read and decompressed once (its CRC checked), the messages of the wanted channels are found
through the chunk's message index, their times read from the records themselves (a sequential scan of the chunk where a writer left no index), only
they are decoded, and only the wanted fields are kept, in numpy arrays sized from the log's
statistics. Nothing per message survives the chunk it came from, so memory is the arrays themselves
(a 10-minute log at 1 kHz: 600 000 rows, 4.8 MB per float column) plus one chunk.

Compared with `cosim.logging.reader.read_topics_arrays` (the general reader, every field of every
message as Python objects first): about 10x faster and 20x less memory on a 10-minute log
(benchmarks/bench_long_log.py).

`envelope(t, y, bins)` decimates a series for drawing: the minimum and the maximum of every time bin,
in time order, so a one-tick spike or flag stays visible at any zoom the figure can show.
"""

from __future__ import annotations

import os
import struct
import zlib
from concurrent.futures import ThreadPoolExecutor
from collections.abc import Mapping, Sequence
from operator import itemgetter
from pathlib import Path

import numpy as np
import orjson

from cosim.errors import CosimError
from cosim.logging.reader import _open_log, message_decoder
from cosim.logging.topics import TOPICS
from cosim.logging.writer import EPOCH_NS

_OP_MESSAGE, _OP_CHUNK, _OP_MESSAGE_INDEX = 0x05, 0x06, 0x07
_RECORD_HEAD = struct.Struct("<BQ")
_CHUNK_HEAD = struct.Struct("<QQQI")       # start, end, uncompressed size, uncompressed crc
_MESSAGE_HEAD = struct.Struct("<HIQQ")     # channel, sequence, log time, publish time
_HEAD_BYTES = np.arange(31)               # a message record's head: opcode .. publish time


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        try:
            import lz4.frame
        except ImportError:
            raise CosimError("log: lz4-compressed chunks need the lz4 package") from None
        return lz4.frame.decompress(data)
    raise CosimError(f"log: unknown chunk compression {compression!r}")


class _Sink:
    """The wanted fields of one topic: rows are buffered per chunk, then moved into numpy arrays."""

    def __init__(self, topic: str, fields: Sequence[str], capacity: int, loads=orjson.loads, on_block=None):
        self.topic, self.fields = topic, list(fields)
        self.on_block = on_block  # streaming: each chunk's block goes to on_block(topic, columns), none kept
        self.loads = loads  # orjson for JSON channels; the schema's decoder for the SDK's Protobuf ones
        self.getter = itemgetter(*self.fields) if len(self.fields) > 1 else (lambda d, k=self.fields[0]: (d[k],))
        self.capacity = max(capacity, 16)
        self.n = 0
        self.t_ns = np.empty(self.capacity, dtype=np.int64)
        self.columns: dict[str, np.ndarray] = {}
        self.rows: list[tuple] = []
        self.times: list[int] = []
        entry = TOPICS.get(topic)
        self.kinds = {f.name: f for f in entry.fields} if entry is not None else {}

    def add(self, log_time: int, data: bytes) -> None:
        self.add_block([log_time], [data])

    def add_block(self, times, payloads) -> None:
        """Decode the payloads (bytes or memoryviews) logged at `times` and keep the fields."""
        getter, loads = self.getter, self.loads
        try:
            self.rows.extend([getter(loads(p)) for p in payloads])
        except KeyError as exc:
            raise CosimError(f"log: a {self.topic} message has no field {exc.args[0]!r}") from None
        except TypeError:
            raise CosimError(f"log: a {self.topic} message is not a JSON object") from None
        except orjson.JSONDecodeError as exc:
            raise CosimError(f"log: a {self.topic} message is not valid JSON: {exc}") from None
        self.times.extend(times)

    def flush(self) -> None:
        m = len(self.rows)
        if not m:
            return
        if self.on_block is not None:
            t_ns = np.array(self.times, dtype=np.int64) - EPOCH_NS
            block = {"t_ns": t_ns, "t": t_ns * 1e-9}
            for j, name in enumerate(self.fields):
                block[name] = _as_array([r[j] for r in self.rows], f"{self.topic}.{name}")
            self.n += m
            self.rows, self.times = [], []
            self.on_block(self.topic, block)
            return
        if self.n + m > self.capacity:  # statistics smaller than the content: grow
            self.capacity = max(2 * self.capacity, self.n + m)
            self.t_ns = np.resize(self.t_ns, self.capacity)
            for k, col in self.columns.items():
                self.columns[k] = np.resize(col, (self.capacity, *col.shape[1:]))
        sl = slice(self.n, self.n + m)
        self.t_ns[sl] = self.times
        for j, name in enumerate(self.fields):
            block = _as_array([r[j] for r in self.rows], f"{self.topic}.{name}")
            col = self.columns.get(name)
            if col is None:
                col = self.columns[name] = np.zeros((self.capacity, *block.shape[1:]), dtype=block.dtype)
            elif col.shape[1:] != block.shape[1:]:
                raise CosimError(f"log: {self.topic}.{name} changes shape within the log")
            elif col.dtype == bool and block.dtype != bool:
                col = self.columns[name] = col.astype(float)
            col[sl] = block
        self.n += m
        self.rows, self.times = [], []

    def result(self) -> dict[str, np.ndarray]:
        self.flush()
        n = self.n
        t_ns = self.t_ns[:n] - EPOCH_NS
        out = {"t_ns": t_ns, "t": t_ns * 1e-9}
        order = None
        if n > 1 and np.any(np.diff(t_ns) < 0):  # chunks that overlap in time
            order = np.argsort(t_ns, kind="stable")
            out = {"t_ns": t_ns[order], "t": t_ns[order] * 1e-9}
        for name in self.fields:
            col = self.columns.get(name)
            if col is None:   # no message: an empty column of the catalogue's shape
                f = self.kinds.get(name)
                shape = (0,) if f is None or f.size is None else (0, f.size)
                col = np.zeros(shape, dtype=bool if f is not None and f.type == "boolean" else float)
            col = col[:n]
            out[name] = col[order] if order is not None else col
        return out


def _as_array(values: list, where: str) -> np.ndarray:
    first = values[0]
    if isinstance(first, bool):
        try:
            return np.array(values, dtype=bool) if all(isinstance(v, bool) for v in values) else \
                np.array([np.nan if v is None else float(v) for v in values])
        except (TypeError, ValueError):
            raise CosimError(f"log: {where} has non-boolean values") from None
    try:
        return np.array(values, dtype=float)
    except (TypeError, ValueError):
        pass
    try:  # nulls (NaN written as null), in scalars or arrays
        if isinstance(first, list) or any(isinstance(v, list) for v in values):
            return np.array([[np.nan if x is None else x for x in v] for v in values], dtype=float)
        return np.array([np.nan if v is None else v for v in values], dtype=float)
    except (TypeError, ValueError):
        raise CosimError(f"log: {where} is not numeric or has arrays of different lengths") from None


def read_columns(path: str | Path, wanted: Mapping[str, Sequence[str]]) -> dict[str, dict[str, np.ndarray]]:
    """{topic: {"t_ns", "t", field: array}} for the wanted fields of the wanted topics, one pass.

    Scalars give (n,) arrays, arrays of k give (n, k); numbers are float64 (null -> nan), booleans
    bool. A wanted topic that the log does not hold gives empty columns if it is in the catalogue,
    else an error; so does a field a message lacks.
    """
    by_topic = _scan(path, wanted, None)
    out = {}
    for topic, fields in wanted.items():
        parts = by_topic.get(topic)
        if not parts:
            out[topic] = _Sink(topic, fields, 0).result()
        elif len(parts) == 1:
            out[topic] = parts[0].result()
        else:  # one topic on several channels: merge in time order
            res = [p.result() for p in parts]
            t_ns = np.concatenate([r["t_ns"] for r in res])
            order = np.argsort(t_ns, kind="stable")
            out[topic] = {k: np.concatenate([r[k] for r in res])[order] for k in res[0]}
    return out


def stream_columns(path: str | Path, wanted: Mapping[str, Sequence[str]], on_block) -> dict[str, int]:
    """The same pass as read_columns, without keeping the columns: every chunk's rows of a wanted
    topic go to on_block(topic, {"t_ns", "t", field: array}) as soon as they are decoded, so the
    memory is one chunk's, whatever the log's length. Blocks come in file order (times increase
    within a block of our logs; chunks of other writers may overlap). Returns {topic: messages}."""
    by_topic = _scan(path, wanted, on_block)
    return {topic: sum(s.n for s in by_topic.get(topic, [])) for topic in wanted}


def _scan(path, wanted, on_block) -> dict[str, list[_Sink]]:
    with _open_log(path) as (f, reader):
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            raise CosimError(f"log: {path} has no summary section")
        counts = summary.statistics.channel_message_counts
        sinks: dict[int, _Sink] = {}
        by_topic: dict[str, list[_Sink]] = {}
        for cid, channel in summary.channels.items():
            if channel.topic in wanted:
                loads = (orjson.loads if channel.message_encoding == "json" else
                         message_decoder(summary.schemas.get(channel.schema_id), channel.message_encoding))
                sink = _Sink(channel.topic, wanted[channel.topic], 0 if on_block else counts.get(cid, 0), loads,
                             on_block)
                sinks[cid] = sink
                by_topic.setdefault(channel.topic, []).append(sink)
        for topic in wanted:
            if topic not in by_topic and topic not in TOPICS:
                raise CosimError(f"topic: {topic!r} is not in {path} nor in the topic catalogue")
        chunks = [ci for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
                  if not ci.message_index_offsets or not sinks.keys().isdisjoint(ci.message_index_offsets)]
        # Reading, decompressing and checking the next chunk (zstd, crc32 and pread release the GIL)
        # overlaps with decoding this one's messages in the main thread.
        fd = f.fileno()
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="mcap-read") as pool:
            ahead = pool.submit(_load_chunk, fd, chunks[0], path) if chunks else None
            for i, ci in enumerate(chunks):
                data, index = ahead.result()
                ahead = pool.submit(_load_chunk, fd, chunks[i + 1], path) if i + 1 < len(chunks) else None
                _decode_chunk(data, index, ci, sinks, path)
                for sink in sinks.values():
                    sink.flush()
    return by_topic


def _load_chunk(fd: int, ci, path) -> tuple[bytes, bytes]:
    """A chunk's records, decompressed and CRC-checked, and its message index records (raw)."""
    raw = os.pread(fd, ci.chunk_length, ci.chunk_start_offset)
    if len(raw) != ci.chunk_length:
        raise CosimError(f"log: {path} is truncated (a chunk ends past the end of the file)")
    opcode, length = _RECORD_HEAD.unpack_from(raw, 0)
    if opcode != _OP_CHUNK:
        raise CosimError(f"log: {path} is corrupt: no chunk at offset {ci.chunk_start_offset}")
    _, _, size, crc = _CHUNK_HEAD.unpack_from(raw, 9)
    pos = 9 + _CHUNK_HEAD.size
    (n,) = struct.unpack_from("<I", raw, pos)
    compression = raw[pos + 4: pos + 4 + n].decode("utf-8", "replace")
    pos += 4 + n
    (rec_len,) = struct.unpack_from("<Q", raw, pos)
    pos += 8
    data = _decompress(compression, raw[pos: pos + rec_len], size)
    if len(data) != size:
        raise CosimError(f"log: {path} is corrupt: a chunk at {ci.chunk_start_offset} has the wrong size")
    if crc and zlib.crc32(data) != crc:
        raise CosimError(f"log: {path} is corrupt: CRC mismatch in the chunk at {ci.chunk_start_offset}")
    index = b""
    if ci.message_index_offsets:
        index = os.pread(fd, ci.message_index_length, ci.chunk_start_offset + ci.chunk_length)
        if len(index) != ci.message_index_length:
            raise CosimError(f"log: {path} is truncated (a message index ends past the end of the file)")
    return data, index


def _decode_chunk(data: bytes, index: bytes, ci, sinks: dict[int, _Sink], path) -> None:
    """Hand the wanted channels' messages of one chunk to their sinks. The message index (which has
    no CRC) only says where the messages are: their times come from the records themselves, inside
    the CRC-checked chunk, and an index that does not point at messages of its channel (a flipped
    bit) is ignored for a scan of the chunk."""
    wanted = [c for c in ci.message_index_offsets if c in sinks]
    blocks = _indexed(data, index, ci, wanted) if ci.message_index_offsets else None
    if blocks is not None:
        for cid, (times, payloads) in blocks.items():
            sinks[cid].add_block(times, payloads)
        return
    # No (usable) message index: scan the chunk's records.
    pos, end = 0, len(data)
    while pos + 9 <= end:
        op, rlen = _RECORD_HEAD.unpack_from(data, pos)
        if op == _OP_MESSAGE:
            cid, _, log_time, _ = _MESSAGE_HEAD.unpack_from(data, pos + 9)
            sink = sinks.get(cid)
            if sink is not None:
                sink.add(log_time, data[pos + 31: pos + 9 + rlen])
        pos += 9 + rlen


def _index_records(index: bytes, ci) -> dict[int, tuple[int, int]] | None:
    """{channel: (where its entries start in `index`, how many)} for a chunk's message index
    records, or None unless they are whole MessageIndex records that tile the chunk's message index
    exactly, one per channel, at the offsets the (CRC-covered) chunk index gives. A flipped bit in
    a record's length or entry count breaks the tiling (messages would otherwise be left out)."""
    recs: dict[int, tuple[int, int]] = {}
    pos, end = 0, len(index)
    while pos < end:
        if pos + 15 > end:
            return None
        op, rlen = _RECORD_HEAD.unpack_from(index, pos)
        channel, body_len = struct.unpack_from("<HI", index, pos + 9)
        if (op != _OP_MESSAGE_INDEX or rlen != 6 + body_len or body_len % 16 or pos + 15 + body_len > end
                or channel in recs):
            return None
        recs[channel] = (pos + 15, body_len // 16)
        pos += 15 + body_len
    base = ci.chunk_start_offset + ci.chunk_length
    if {c: o - base for c, o in ci.message_index_offsets.items()} != {c: s - 15 for c, (s, _) in recs.items()}:
        return None
    return recs


def _indexed(data: bytes, index: bytes, ci, wanted: list[int]) -> dict | None:
    """{channel: (log times, payloads)} through the message index, or None if the index does not
    account for the chunk's messages exactly: every entry of every channel must point at a whole
    message record of its channel, and no two records may overlap (an offset with a flipped bit
    that lands on another message of its channel, or inside one, would repeat one message and
    leave out another)."""
    recs = _index_records(index, ci)
    if recs is None:
        return None
    if not recs:
        return {}
    raw_bytes = np.frombuffer(data, dtype=np.uint8)
    channels = list(recs)
    offsets = np.concatenate([np.frombuffer(index, dtype="<u8", count=2 * n, offset=at)[1::2]
                              for at, n in recs.values()]).astype(np.int64)
    owner = np.repeat(np.array(channels, dtype=np.int64), [n for _, n in recs.values()])
    if not len(offsets):
        return {cid: ([], []) for cid in wanted}
    if int(offsets.min()) < 0 or int(offsets.max()) + 31 > len(data):
        return None
    # A message record: opcode, length (u64), channel (u16), sequence (u32), log time (u64),
    # publish time, data. Gathered by numpy for all of them at once, from the checked chunk.
    head = raw_bytes[offsets[:, None] + _HEAD_BYTES]
    lengths = head[:, 1:9].copy().view("<u8")[:, 0]
    if np.any(head[:, 0] != _OP_MESSAGE) or np.any(lengths > len(data)):
        return None
    ends = offsets + 9 + lengths.astype(np.int64)
    if np.any(ends > len(data)) or np.any(head[:, 9:11].copy().view("<u2")[:, 0] != owner):
        return None
    order = np.argsort(offsets, kind="stable")
    if np.any(ends[order[:-1]] > offsets[order[1:]]):
        return None
    times = head[:, 15:23].copy().view("<u8")[:, 0]
    view = memoryview(data)
    out = {}
    for cid in wanted:
        sel = np.flatnonzero(owner == cid)
        out[cid] = (times[sel].tolist(),
                    [view[o: e] for o, e in zip((offsets[sel] + 31).tolist(), ends[sel].tolist())])
    return out


def envelope(t: np.ndarray, y: np.ndarray, bins: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """Decimate (t, y) to at most ~2 * bins points: per equal-count bin, its minimum and maximum in
    time order (NaN-aware). y may be (n,) or (n, k) (each column on its own). Short series are
    returned as they are."""
    t = np.asarray(t)
    y = np.asarray(y)
    n = len(t)
    if n <= 2 * bins:
        return t, y
    per = -(-n // bins)
    m = n // per * per
    if y.dtype == bool:
        y = y.astype(float)
    tb = t[:m].reshape(-1, per)
    yb = y[:m].reshape(-1, per, *y.shape[1:])
    with np.errstate(invalid="ignore"):
        filled_lo = np.where(np.isnan(yb), np.inf, yb)
        filled_hi = np.where(np.isnan(yb), -np.inf, yb)
    i_lo = filled_lo.argmin(axis=1)
    i_hi = filled_hi.argmax(axis=1)
    first = np.minimum(i_lo, i_hi)
    second = np.maximum(i_lo, i_hi)
    rows = np.arange(len(tb))
    if y.ndim == 1:
        tt = np.stack([tb[rows, first], tb[rows, second]], axis=1).ravel()
        yy = np.stack([yb[rows, first], yb[rows, second]], axis=1).ravel()
    else:  # one time axis for all columns: the bin's extremes of each column at the bin's start/end
        tt = np.stack([tb[:, 0], tb[:, -1]], axis=1).ravel()
        lo = np.take_along_axis(yb, i_lo[:, None, :], axis=1)[:, 0]
        hi = np.take_along_axis(yb, i_hi[:, None, :], axis=1)[:, 0]
        first_is_lo = i_lo <= i_hi
        a = np.where(first_is_lo, lo, hi)
        b = np.where(first_is_lo, hi, lo)
        yy = np.stack([a, b], axis=1).reshape(-1, *y.shape[1:])
    if m < n:  # the tail that did not fill a bin
        tt = np.concatenate([tt, t[m:]])
        yy = np.concatenate([yy, y[m:]])
    return tt, yy


class StreamEnvelope:
    """`envelope` for a series that arrives in blocks (`stream_columns`), in memory independent of
    its length: the minimum and the maximum of each of `bins` equal time bins of [t0, t1] (the
    log's span), each with its time, drawn in time order; NaN is skipped (a bin of NaN only is a
    gap). A series of at most 2 * bins points is kept as it is, as `envelope` does. Blocks may
    come in any time order; a time outside [t0, t1] counts in the first or last bin."""

    def __init__(self, t0: float, t1: float, bins: int = 2000):
        self.t0, self.bins = float(t0), int(bins)
        self.width = max(float(t1) - float(t0), 1e-9) / self.bins
        self.raw_t: list[np.ndarray] | None = []
        self.raw_y: list[np.ndarray] = []
        self.n = 0
        self.count = np.zeros(self.bins, dtype=np.int64)
        self.lo_key = np.full(self.bins, np.inf)
        self.hi_key = np.full(self.bins, np.inf)    # the minimum of -y
        self.lo_t = np.full(self.bins, np.inf)
        self.hi_t = np.full(self.bins, np.inf)
        self.lo_y = np.full(self.bins, np.nan)
        self.hi_y = np.full(self.bins, np.nan)

    def add(self, t, y) -> None:
        t = np.asarray(t, dtype=float)
        y = np.asarray(y, dtype=float)
        if not len(t):
            return
        self.n += len(t)
        if self.raw_t is not None:
            self.raw_t.append(t)
            self.raw_y.append(y)
            if self.n <= 2 * self.bins:
                return
            t, y = np.concatenate(self.raw_t), np.concatenate(self.raw_y)
            self.raw_t = self.raw_y = None
        b = np.clip(np.floor((t - self.t0) / self.width), 0, self.bins - 1).astype(np.int64)
        np.add.at(self.count, b, 1)
        nan = np.isnan(y)
        # the minimum of y, and the maximum as the minimum of -y; NaN never wins; ties: the earliest
        for key, best_key, best_t, best_y in ((np.where(nan, np.inf, y), self.lo_key, self.lo_t, self.lo_y),
                                              (np.where(nan, np.inf, -y), self.hi_key, self.hi_t, self.hi_y)):
            order = np.lexsort((t, key, b))           # by bin, then value, then time
            bins_, first = np.unique(b[order], return_index=True)
            pick = order[first]
            k, tk = key[pick], t[pick]
            cur = best_key[bins_]
            better = (k < cur) | ((k == cur) & (tk < best_t[bins_]))
            sel = bins_[better]
            best_key[sel] = k[better]
            best_t[sel] = tk[better]
            best_y[sel] = y[pick][better]

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        if self.raw_t is not None:   # a short series: as it is, in time order
            if not self.raw_t:
                return np.zeros(0), np.zeros(0)
            t, y = np.concatenate(self.raw_t), np.concatenate(self.raw_y)
            order = np.argsort(t, kind="stable")
            return t[order], y[order]
        used = np.flatnonzero(self.count)
        lo_t, hi_t = self.lo_t[used], self.hi_t[used]
        lo_y, hi_y = self.lo_y[used], self.hi_y[used]
        lo_first = lo_t <= hi_t
        tt = np.stack([np.where(lo_first, lo_t, hi_t), np.where(lo_first, hi_t, lo_t)], axis=1).ravel()
        yy = np.stack([np.where(lo_first, lo_y, hi_y), np.where(lo_first, hi_y, lo_y)], axis=1).ravel()
        return tt, yy   # a bin of NaN only: its first time, twice, with NaN (a gap in the line)


class StreamMarks:
    """The times of a boolean series' True samples, for dots: kept as they are up to `limit`, then
    one per 1/limit of [t0, t1] (all a figure can show), in memory independent of the length."""

    def __init__(self, t0: float, t1: float, limit: int = 4000):
        self.t0, self.limit = float(t0), int(limit)
        self.width = max(float(t1) - float(t0), 1e-3) / self.limit
        self.times: list[np.ndarray] | None = []
        self.kept = 0
        self.hit = np.zeros(self.limit + 1, dtype=bool)

    def add(self, t, flag) -> None:
        t = np.asarray(t, dtype=float)[np.asarray(flag, dtype=bool)]
        if not len(t):
            return
        np.put(self.hit, np.clip(np.floor((t - self.t0) / self.width), 0, self.limit).astype(np.int64), True)
        if self.times is not None:
            self.times.append(t)
            self.kept += len(t)
            if self.kept > self.limit:
                self.times = None

    def result(self) -> np.ndarray:
        if self.times is not None:
            return np.sort(np.concatenate(self.times)) if self.times else np.zeros(0)
        return self.t0 + np.flatnonzero(self.hit) * self.width
