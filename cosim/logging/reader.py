"""Reading run logs back: decoded messages, per-topic numpy arrays, and the log summary.

Uses the official `mcap` reader (with chunk CRC validation). Times are returned as simulated time
in ns (log_time minus the writer's fixed epoch). JSON messages decode with orjson; the Protobuf ones
of the SDK's typed channels (/tf, /scene, /events) decode through the schema's own descriptors into
the same plain shape (fields by their names, all present, timestamps {"sec", "nsec"}, enums as
integers). A missing, malformed or truncated file raises CosimError with a one-line message (a
file without a footer points to `cosim recover`).
"""

from __future__ import annotations

import os
import stat
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import numpy as np
import orjson
from mcap.reader import SeekingReader

from cosim.config.dotted import flatten as _flatten  # nested objects (/tf translation) -> "translation.x"
from cosim.errors import CosimError
from cosim.logging.topics import TOPICS
from cosim.logging.writer import EPOCH_NS


MAGIC = b"\x89MCAP0\r\n"


class UnfinalizedLog(CosimError):
    """A log without its footer: the run was killed before the writer closed (`cosim recover`)."""


def protobuf_pool(data: bytes, name: str):
    """A descriptor pool holding a Protobuf schema `name` as MCAP stores it (a FileDescriptorSet)."""
    from google.protobuf import descriptor_pb2, descriptor_pool

    pool = descriptor_pool.DescriptorPool()
    files = list(descriptor_pb2.FileDescriptorSet.FromString(data).file)
    while files:  # dependencies first, in whatever order the set lists them
        left = []
        for f in files:
            try:
                pool.Add(f)
            except (TypeError, KeyError):
                left.append(f)
        if len(left) == len(files):
            raise CosimError(f"log: schema {name}: unresolvable Protobuf descriptors")
        files = left
    return pool


def _protobuf_decoder(schema) -> Callable[[bytes], dict]:
    """A decoder of one Protobuf schema (a FileDescriptorSet, as MCAP stores it) into plain dicts."""
    from google.protobuf import message_factory

    pool = protobuf_pool(schema.data, schema.name)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
    return lambda data: _proto_dict(cls.FromString(data))


_TIME_TYPES = ("google.protobuf.Timestamp", "google.protobuf.Duration")


def _proto_value(field, value):
    if field.message_type is not None:
        if field.message_type.full_name in _TIME_TYPES:
            return {"sec": value.seconds, "nsec": value.nanos}
        return _proto_dict(value)
    return value


def _proto_dict(message) -> dict:
    out = {}
    for field in message.DESCRIPTOR.fields:  # every field, defaults included, like our JSON
        value = getattr(message, field.name)
        if field.is_repeated:
            out[field.name] = [_proto_value(field, v) for v in value]
        else:
            out[field.name] = _proto_value(field, value)
    return out


def message_decoder(schema, message_encoding: str) -> Callable[[bytes], dict]:
    """The decoder of a channel's messages: orjson for JSON, the schema's descriptors for Protobuf."""
    if message_encoding == "json":
        return orjson.loads
    if message_encoding == "protobuf" and schema is not None:
        return _protobuf_decoder(schema)
    raise CosimError(f"log: cannot decode message encoding {message_encoding!r}")


def check_log_file(path: str | Path, what: str = "log") -> None:
    """Refuse, without opening it, a log path that is not a regular file: a FIFO or a pipe (`cosim
    info /dev/stdin`, `<(cat x.mcap)`) would block open() or fail the readers' seeks, a directory
    is not a log. FileNotFoundError and other OSErrors of stat() pass to the caller."""
    st = os.stat(path)
    if stat.S_ISDIR(st.st_mode):
        raise CosimError(f"{what}: cannot open {path}: it is a directory, not an MCAP file")
    if not stat.S_ISREG(st.st_mode):
        kind = "a pipe (FIFO)" if stat.S_ISFIFO(st.st_mode) else "not a regular file"
        raise CosimError(f"{what}: {path} is {kind}; logs are read by seeking to their summary, so a "
                         f"regular file is needed (save the stream to a file first)")


@contextmanager
def _open_log(path: str | Path) -> Iterator[tuple[BinaryIO, SeekingReader]]:
    """Open and check a log file; translate every failure into a one-line CosimError."""
    path = Path(path)
    try:
        check_log_file(path)
        f = open(path, "rb")
    except FileNotFoundError:
        partial = path.with_name(path.name + ".partial")
        hint = (f" (a run killed before it finished left {partial}, which Foxglove cannot open: "
                f"`cosim recover {partial}`)"
                if partial.is_file() else "")
        raise CosimError(f"log: no such file: {path}{hint}") from None
    except OSError as exc:
        raise CosimError(f"log: cannot open {path}: {exc.strerror or exc}") from None
    with f:
        size = os.fstat(f.fileno()).st_size
        head = f.read(len(MAGIC))
        if head != MAGIC[: len(head)] or size < len(MAGIC):
            raise CosimError(f"log: {path} is not an MCAP file (bad magic bytes)")
        f.seek(max(size - len(MAGIC), 0))
        if size < 2 * len(MAGIC) or f.read(len(MAGIC)) != MAGIC:
            raise UnfinalizedLog(f"log: {path} is truncated or was not finalized (no MCAP footer); "
                             f"`cosim recover {path}` rebuilds a log from its complete chunks")
        f.seek(0)
        try:
            yield f, SeekingReader(f, validate_crcs=True)
        except CosimError:
            raise
        except Exception as exc:  # mcap, zstd, struct and JSON errors alike: the file is corrupt
            raise CosimError(f"log: {path} is corrupt: {type(exc).__name__}: {exc}") from None


def read_messages(path: str | Path, topics: Iterable[str] | None = None
                  ) -> Iterator[tuple[str, int, dict]]:
    """Yield (topic, t_ns, payload) for every message (or those of `topics`), in time order.

    t_ns is the simulated time in ns; payload is the decoded message as a dict.
    """
    wanted = None if topics is None else list(topics)
    with _open_log(path) as (_, reader):
        if reader.get_summary() is None:
            raise CosimError(f"log: {path} has no summary section")
        decoders: dict[int, Callable[[bytes], dict]] = {}
        for schema, channel, message in reader.iter_messages(topics=wanted):
            decode = decoders.get(channel.id)
            if decode is None:
                decode = decoders[channel.id] = message_decoder(schema, channel.message_encoding)
            yield channel.topic, message.log_time - EPOCH_NS, decode(message.data)


def _column(values: list) -> np.ndarray:
    """A numpy column: float (None -> nan), bool, 2-D float for equal-length arrays, else object."""
    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        if len(present) == len(values):
            return np.array(values, dtype=bool)
        return np.array([np.nan if v is None else float(v) for v in values])
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return np.array([np.nan if v is None else v for v in values], dtype=float)
    if all(isinstance(v, list) for v in present) and present:
        sizes = {len(v) for v in present}
        numeric = all(x is None or (isinstance(x, (int, float)) and not isinstance(x, bool))
                      for v in present for x in v)
        if len(sizes) == 1 and numeric:
            n = sizes.pop()
            return np.array([[np.nan] * n if v is None else [np.nan if x is None else x for x in v]
                             for v in values], dtype=float).reshape(len(values), n)
    return np.array(values, dtype=object)


def read_topic_arrays(path: str | Path, topic: str) -> dict[str, np.ndarray]:
    """All messages of one topic as columns: {"t_ns": int64 ns, "t": float s, field: array, ...}.

    Scalars give 1-D arrays (null -> nan; booleans stay bool unless a null occurs), arrays of n give
    shape (len, n), strings give object arrays; nested objects give dotted names ("translation.x").
    Catalogue fields come first, in catalogue order. A catalogue topic with no messages gives empty
    columns; a topic neither in the log nor in the catalogue is an error.
    """
    return read_topics_arrays(path, [topic])[topic]


def read_topics_arrays(path: str | Path, topics: Iterable[str]) -> dict[str, dict[str, np.ndarray]]:
    """`read_topic_arrays` for several topics in one pass over the file: {topic: columns}."""
    topics = list(dict.fromkeys(topics))
    times: dict[str, list[int]] = {t: [] for t in topics}
    rows: dict[str, list[dict]] = {t: [] for t in topics}
    for topic, t_ns, payload in read_messages(path, topics):
        times[topic].append(t_ns)
        rows[topic].append(_flatten(payload))
    return {topic: _columns(path, topic, times[topic], rows[topic]) for topic in topics}


def _columns(path, topic: str, times: list[int], rows: list[dict]) -> dict[str, np.ndarray]:
    entry = TOPICS.get(topic)
    if not rows and entry is None:
        raise CosimError(f"topic: {topic!r} is not in {path} nor in the topic catalogue")
    names = list(entry.field_names()) if entry is not None else []
    for row in rows:
        names.extend(k for k in row if k not in names)
    t_ns = np.array(times, dtype=np.int64)
    columns: dict[str, np.ndarray] = {"t_ns": t_ns, "t": t_ns * 1e-9}
    for name in names:
        columns[name] = _column([row.get(name) for row in rows])
    return columns


@dataclass(frozen=True)
class TopicSummary:
    """One topic of a log: schema, message count and mean rate over the log's duration."""

    topic: str
    schema_name: str
    message_encoding: str
    count: int
    rate_hz: float


@dataclass(frozen=True)
class LogSummary:
    """What `cosim info` prints: times are simulated (ns since the run's start epoch)."""

    path: str
    library: str
    profile: str
    start_ns: int
    end_ns: int
    message_count: int
    chunk_count: int
    file_size: int
    topics: tuple[TopicSummary, ...]
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) * 1e-9


def log_summary(path: str | Path) -> LogSummary:
    """Read the summary section of a log: duration, per-topic schema/count/rate, metadata."""
    with _open_log(path) as (f, reader):
        header = reader.get_header()
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            raise CosimError(f"log: {path} has no summary statistics")
        stats = summary.statistics
        start = stats.message_start_time - EPOCH_NS if stats.message_count else 0
        end = stats.message_end_time - EPOCH_NS if stats.message_count else 0
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        # Rates over the time the log covers: first to last message plus one step of the run (a
        # 1 kHz topic with n messages spans (n - 1) ms), when the log says what its step was.
        try:
            step = float(metadata.get("run", {}).get("step_s", 0.0))
        except ValueError:
            step = 0.0
        span = (end - start) * 1e-9 + step
        topics = []
        for channel_id, channel in sorted(summary.channels.items(), key=lambda kv: kv[1].topic):
            schema = summary.schemas.get(channel.schema_id)
            count = stats.channel_message_counts.get(channel_id, 0)
            topics.append(TopicSummary(channel.topic, schema.name if schema else "",
                                       channel.message_encoding, count,
                                       count / span if span > 0 else 0.0))
        size = os.fstat(f.fileno()).st_size
    return LogSummary(str(path), header.library, header.profile, start, end, stats.message_count,
                      stats.chunk_count, size, tuple(topics), metadata)


def check_columns(path: str | Path, topic: str, columns: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The columns of a catalogue topic, checked against the catalogue: every number field a float
    (or bool) column of one value per message, every array field one of `size` numbers per message.
    A log written by someone else (or damaged) with other lengths or types raises CosimError naming
    topic.field, instead of an IndexError or TypeError further on. Returns the columns."""
    entry = TOPICS.get(topic)
    if entry is None or not entry.is_custom:
        return columns
    n = len(columns["t_ns"])
    for f in entry.fields:
        col = columns.get(f.name)
        if col is None or f.type == "string":
            continue
        want = (n,) if f.size is None else (n, f.size)
        # booleans: arrays of them come back as objects (True/False per element); the shape counts
        numeric_ok = f.type == "boolean" or col.dtype != object
        if not numeric_ok or col.shape != want:
            kind = "boolean" if f.type == "boolean" else "number"
            shape = f"one {kind}" if f.size is None else f"arrays of {f.size} {kind}s"
            raise CosimError(f"log: {path}: {topic} {f.name} is not {shape} per message "
                             f"(got shape {col.shape}, {col.dtype}); not a log this version can read")
    return columns
