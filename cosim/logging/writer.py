"""`McapLog`: the run's MCAP log (design.md section 6), written with Foxglove's SDK (foxglove-sdk).

Time: `t_ns` is the integer simulated time in ns. Each message gets
log_time = publish_time = EPOCH_NS + t_ns, with the fixed epoch 2026-01-01T00:00:00Z, so Foxglove
shows a run starting at that date and every run of a scenario has identical timestamps. Messages
must come in non-decreasing time; going backwards is an error.

Encoding: custom topics are JSON encoded by orjson (numpy arrays and scalars accepted) with the
catalogue's JSON Schemas (cosim.logging.topics), logged as raw bytes into the SDK's channels (the
SDK's own dict path goes through the standard library's json, ~9 us a message). /tf, /scene and
/events go through the SDK's typed channels: Foxglove's own Protobuf schemas.

Writer: the SDK's Rust MCAP writer (zstd chunks, message indexes, summary, CRCs), one
`foxglove.Context` per log so that several logs (and a live WebSocket view, `serve()`) coexist in a
process. The file is finalized by `close()`, which is idempotent and runs when the `with` block ends
for any reason, an exception or Ctrl-C included; an /events error message records why a run ended
early. Memory stays bounded: chunks of `chunk_size` bytes are written as they fill. A process killed
hard leaves the complete chunks on disk: `cosim recover` rebuilds a finalized log from them.

Cost: about 2 us per message (benchmarks/bench_logging.py).
"""

from __future__ import annotations

import logging
import math
import numbers
from pathlib import Path
from typing import Any

import foxglove as fg
import numpy as np
import orjson
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

from cosim.errors import CosimError, RunError, require_finite
from cosim.logging import foxglove
from cosim.logging.topics import TOPICS, Topic, get_topic

EPOCH_NS = 1_767_225_600 * 1_000_000_000  # 2026-01-01T00:00:00Z in ns since the Unix epoch
EPOCH_ISO = "2026-01-01T00:00:00Z"
SCENE_PERIOD_NS = 100_000_000  # /scene at 10 Hz (and on change of the target)

_DUMPS_OPTIONS = orjson.OPT_SERIALIZE_NUMPY


def encode_payload(topic: str, payload: dict) -> bytes:
    """A custom topic's message as the JSON bytes the log holds; CosimError naming the topic if JSON
    cannot hold it (an integer beyond 64 bits, an object)."""
    try:
        return orjson.dumps(payload, option=_DUMPS_OPTIONS)
    except TypeError as exc:  # orjson.JSONEncodeError is a TypeError
        raise CosimError(f"{topic}: payload cannot be encoded as JSON: {exc}") from None
_LATCH_MAX = 10_000  # latched messages kept for live clients (events: a few a run)


def _as_time_ns(t_ns: Any) -> int:
    # Integer time is a design rule: a float here means time was accumulated somewhere.
    if isinstance(t_ns, bool) or not hasattr(t_ns, "__index__"):
        raise CosimError(f"t_ns: expected an integer number of nanoseconds, got {t_ns!r}")
    value = int(t_ns)
    if value < 0:
        raise CosimError(f"t_ns: expected a time >= 0 ns, got {value}")
    return value


def _check_metadata(metadata: dict) -> dict[str, dict[str, str]]:
    if not isinstance(metadata, dict):
        raise CosimError(f"metadata: expected a dict of records, got {type(metadata).__name__}")
    for name, record in metadata.items():
        if not isinstance(name, str) or not name:
            raise CosimError(f"metadata: record names must be non-empty strings, got {name!r}")
        if not isinstance(record, dict):
            raise CosimError(f"metadata[{name!r}]: expected a dict of str -> str, got {record!r}")
        for key, value in record.items():
            if not isinstance(key, str) or not isinstance(value, str):
                raise CosimError(f"metadata[{name!r}][{key!r}]: keys and values must be strings, "
                                 f"got {value!r}")
            try:
                key.encode("utf-8")
                value.encode("utf-8")
            except UnicodeEncodeError:
                raise CosimError(f"metadata[{name!r}][{key!r}]: not valid UTF-8 text: {value!r}") from None
    return metadata


class _FileSink:
    """The file the SDK's writer writes through (a file-like object: measured ~600 writes for
    100,000 messages, no cost). The first failed write (ENOSPC, EFBIG past `ulimit -f`) is kept in
    `error` and every later write fails at once: the SDK only logs its write errors (once a message,
    ~21,000 lines on a full disk), `McapLog.check()` raises it."""

    def __init__(self, path: Path):
        self.file = open(path, "wb", buffering=0)   # noqa: SIM115 - closed by close()
        self.error: BaseException | None = None

    def write(self, data) -> int:
        if self.error is not None:
            raise self.error
        try:
            return self.file.write(data)
        except OSError as exc:
            self.error = exc
            raise

    def seek(self, offset: int, whence: int = 0) -> int:
        return self.file.seek(offset, whence)

    def flush(self) -> None:
        pass   # unbuffered

    def close(self) -> None:
        try:
            self.file.close()
        except OSError as exc:   # a network filesystem reports a failed write at close
            self.error = self.error or exc

    def reason(self, exc: BaseException) -> str:
        """The first failed write's reason ("No space left on device"), else the SDK's error."""
        first = self.error or exc
        return getattr(first, "strerror", None) or str(first)


class _SinkErrors(logging.Filter):
    """Drops the SDK's log lines about a failed write to the file: McapLog reports it, in one line."""

    def filter(self, record: logging.LogRecord) -> bool:
        text = record.getMessage()
        return not ("McapError(Io" in text or "MCAP writer" in text)


for _name in ("foxglove.log_sink_set", "foxglove_py.mcap"):   # the SDK's Rust log targets
    logging.getLogger(_name).addFilter(_SinkErrors())


class McapLog:
    """A run's MCAP log file; use as a context manager.

    path: the .mcap file to create (parent folders are created; an existing file is replaced).
    metadata: MCAP metadata records, name -> {key: value} with string values (scenario, parameters,
    seed, FMU hashes, version...). validate: check every custom payload against the catalogue (for
    tests; costs time). chunk_size: uncompressed bytes per chunk.
    """

    def __init__(self, path: str | Path, metadata: dict[str, dict[str, str]] | None = None, *,
                 validate: bool = False, chunk_size: int = 1 << 20):
        self.path = Path(path)
        metadata = _check_metadata(metadata or {})
        self.context = fg.Context()
        # zstd in the calling thread: measured faster a message than the SDK's default thread pool on
        # a 2-core machine that also runs the simulation. Level 1: on the run's JSON messages it costs
        # 1.7 instead of 2.6 us a message (the SDK's default level) and the file is ~10 % smaller
        # (measured on a wet-patch run's messages for issue 11, SPEED-NOTES.md).
        options = MCAPWriteOptions(compression=MCAPCompression.Zstd, chunk_size=chunk_size, profile="",
                                   compression_threads=0, compression_level=1)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._sink = _FileSink(self.path)
        except OSError as exc:
            raise CosimError(f"log: cannot create {self.path}: {exc.strerror or exc}") from None
        try:
            self._writer = fg.open_mcap(self._sink, context=self.context, writer_options=options)
        except (OSError, RuntimeError, ValueError) as exc:
            self._sink.close()
            raise RunError(f"log: cannot write {self.path}: {self._sink.reason(exc)}") from None
        #: whether close() left a finalized log at `path` (also one of what fit, after a failed write)
        self.finalized = False
        self._channels: dict[str, Any] = {}  # custom JSON topics (write)
        self._typed: dict[str, Any] = {}     # Foxglove topics (write_tf, write_scene, write_event)
        self._validate = validate
        self._last_ns = 0
        self._last_scene_ns: int | None = None
        self._last_target: tuple | None = None
        self._servers: list = []
        #: every message of the latched topics (/events), (log_time, data): a live client that
        #: subscribes later gets them first (cosim.run.live)
        self.latched: dict[str, list[tuple[int, bytes]]] = {"/events": []}
        self._wrappers: list = []  # the SDK's Channel objects, released at close
        self._tf_headers: dict[tuple[str, str], bytes] = {}
        try:
            for name, record in metadata.items():
                if record:
                    self._writer.write_metadata(name, record)
        except (OSError, RuntimeError) as exc:   # a full disk (/dev/full): the run failed, exit 1
            self.close_after_failure(exc)

    # ------------------------------------------------------------------ core
    def write(self, topic: str, t_ns: int, payload: dict) -> None:
        """Log one message: payload (a dict of the topic's fields) at simulated time t_ns (int ns)."""
        if type(t_ns) is not int:
            t_ns = _as_time_ns(t_ns)
        if t_ns < self._last_ns:
            self._backwards(topic, t_ns)
        channel = self._channels.get(topic)
        if channel is None:
            channel = self._register(topic, typed=False)
        if self._validate:
            validate_payload(topic, payload)
        channel.log(encode_payload(topic, payload), EPOCH_NS + t_ns)   # a failed write is kept by the sink: check()
        self._last_ns = t_ns

    def _log_typed(self, topic: str, t_ns: int, message) -> None:
        """Log an SDK message object on a well-known topic (its typed channel encodes it)."""
        if t_ns < self._last_ns:
            self._backwards(topic, t_ns)
        channel = self._typed.get(topic)
        if channel is None:
            channel = self._register(topic, typed=True)
        self.check()
        data = message.encode()
        latched = self.latched.get(topic)
        if latched is not None and len(latched) < _LATCH_MAX:   # for a live client that comes later
            latched.append((EPOCH_NS + t_ns, data))
        channel.log(data, EPOCH_NS + t_ns)
        self._last_ns = t_ns

    # ------------------------------------------------------------------ the master's per-tick path
    def advance(self, t_ns: int) -> None:
        """The time of the messages that follow (a tick's), checked once for all of them: the
        per-tick writer of the run (`cosim.logging.run_log`) logs them through `raw_sink`."""
        if type(t_ns) is not int:
            t_ns = _as_time_ns(t_ns)
        if t_ns < self._last_ns:
            self._backwards("the tick", t_ns)
        self._last_ns = t_ns

    def raw_sink(self, topic: str):
        """`log(data, log_time)` of the topic's channel (registered now if new): bytes logged as
        they are, with log_time = EPOCH_NS + t_ns. For the per-tick writer: no time check (`advance`
        does it once a tick), no validation (a validating log is written through `write`)."""
        channel = self._channels.get(topic) or self._typed.get(topic)
        if channel is None:
            channel = self._register(topic, typed=not get_topic(topic).is_custom)
        return channel.log

    def _backwards(self, topic: str, t_ns: int) -> None:
        _as_time_ns(t_ns)  # a negative time gets its own message
        raise CosimError(f"t_ns: {topic} at {t_ns} ns is earlier than the last message "
                         f"({self._last_ns} ns); messages must be written in time order")

    def _register(self, topic: str, typed: bool):
        if self._writer is None:
            raise CosimError(f"log: {self.path} is closed; cannot write {topic}")
        entry = get_topic(topic)
        if entry.is_custom == typed:
            raise CosimError(f"{topic}: a Foxglove topic ({entry.schema_name}); log it with write_tf, "
                             f"write_scene or write_event" if typed is False else
                             f"{topic}: a custom JSON topic; log it with write()")
        if entry.is_custom:
            schema = fg.Schema(name=entry.schema_name, encoding="jsonschema",
                               data=orjson.dumps(entry.json_schema()))
            # The raw channel: bytes in, as they are (BaseChannel.log(data, log_time)).
            channel = self._channel(topic, schema, "json")
        else:
            # The SDK's own schema and encoder for the message type; logged through the raw channel
            # as the typed channel would (measured: 0.8 instead of 1.4 us a message).
            channel = self._channel(topic, entry.foxglove_type.get_schema(), "protobuf")
        (self._typed if typed else self._channels)[topic] = channel
        return channel

    def _channel(self, topic: str, schema, encoding: str):
        wrapper = fg.Channel(topic, schema=schema, message_encoding=encoding, context=self.context)
        self._wrappers.append(wrapper)
        return wrapper.base

    # ------------------------------------------------------------------ helpers for foxglove topics
    def write_tf(self, t_ns: int, parent: str, child: str, x: float, y: float, phi: float) -> None:
        """Log a planar transform on /tf (e.g. "world" -> "robot" or -> "robot_estimate")."""
        if type(t_ns) is not int:
            t_ns = _as_time_ns(t_ns)
        if t_ns < self._last_ns:
            self._backwards("/tf", t_ns)
        channel = self._typed.get("/tf") or self._register("/tf", typed=True)
        self.check()
        header = self._tf_headers.get((parent, child))
        if header is None:
            header = self._tf_headers[(parent, child)] = foxglove.frames_header(parent, child)
        # the SDK's encoding of the FrameTransform, written without its message objects (foxglove.py)
        channel.log(foxglove.frame_transform_bytes(EPOCH_NS + t_ns, header, x, y, phi), EPOCH_NS + t_ns)
        self._last_ns = t_ns

    def write_scene(self, t_ns: int, target: tuple[float, ...] | None = None, *,
                    with_estimate: bool = True, force: bool = False) -> bool:
        """Log /scene (field, robot, estimate outline, target) if due; returns True if written.

        Call it every tick: it writes at SCENE_PERIOD_NS (10 Hz), on the first call, when the target
        (x, y) or (x, y, phi) changes, or when force is true. The robot is drawn in the `robot` frame
        (and the outline in `robot_estimate`), so it moves with /tf between scene messages.
        """
        if type(t_ns) is not int:
            t_ns = _as_time_ns(t_ns)
        if target is not None:
            target = tuple(target)
        if (not force and self._last_scene_ns is not None and target == self._last_target
                and t_ns - self._last_scene_ns < SCENE_PERIOD_NS):
            return False  # the common, cheap case: called every tick, writes at 10 Hz
        if target is not None:
            if len(target) not in (2, 3):
                raise CosimError(f"target: expected (x, y) or (x, y, phi), got {target!r}")
            target = tuple(require_finite(f"target[{i}]", v) for i, v in enumerate(target))
        time = EPOCH_NS + t_ns
        entities = [foxglove.field_entity(time), foxglove.robot_entity(time)]
        if with_estimate:
            entities.append(foxglove.robot_entity(time, "robot_estimate", estimate=True))
        if target is not None:
            phi = target[2] if len(target) == 3 else None
            entities.append(foxglove.target_entity(time, target[0], target[1], phi))
        self._log_typed("/scene", t_ns, foxglove.scene_update(entities))
        self._last_scene_ns, self._last_target = t_ns, target
        return True

    def write_event(self, t_ns: int, level: str | int, message: str, name: str = "cosim") -> None:
        """Log a foxglove.Log event on /events; level is debug|info|warning|error|fatal or 0..5."""
        if isinstance(level, str) and level.lower() in foxglove.LOG_LEVELS:
            level = foxglove.LOG_LEVELS[level.lower()]
        elif not (isinstance(level, int) and not isinstance(level, bool) and 0 <= level <= 5):
            raise CosimError(f"level: expected one of {', '.join(foxglove.LOG_LEVELS)} or 0..5, "
                             f"got {level!r}")
        t_ns = _as_time_ns(t_ns)
        self._log_typed("/events", t_ns, foxglove.log_message(EPOCH_NS + t_ns, level, str(message), name))

    # ------------------------------------------------------------------ lifecycle
    @property
    def closed(self) -> bool:
        return self._writer is None

    @property
    def last_time_ns(self) -> int:
        """Simulated time of the latest message written (0 before any)."""
        return self._last_ns

    def declare(self, topics) -> None:
        """Create the channels of `topics` now, before their first message, so that a live client sees
        them advertised from the start (and can subscribe before the run's first tick)."""
        for topic in topics:
            if topic not in self._channels and topic not in self._typed:
                self._register(topic, typed=not get_topic(topic).is_custom)

    def serve(self, host: str = "127.0.0.1", port: int = 8765, name: str = "turtle-cosim", live=None):
        """Also stream every message of this log live over the Foxglove WebSocket protocol: the SDK's
        server on this log's context, behind the relay of `cosim.run.live` (both subprotocols, latched
        /events, counts of what a slow client lost). `live`: a `cosim.run.live.LiveServer` bound earlier
        (the CLI binds the port before anything is built); else one is made on host:port. Returns it
        (its `port` is the one bound, useful with port=0). Stopped by `close()`."""
        from cosim.run.live import LiveServer

        if live is None:
            live = LiveServer(port=port, host=host)
        self._servers.append(live)
        live.start(self.context, latched=lambda topic: list(self.latched.get(topic, ())), name=name)
        return live

    def check(self) -> None:
        """Raise RunError, with the log finalized with what fit, if a write to the file has failed
        (a full disk): the SDK's writer only logs its write errors, the sink keeps the first one. The
        master calls it after every tick, so a run stops at the first failed write."""
        if self._sink.error is not None and self._writer is not None:
            self.close_after_failure(self._sink.error)

    def close(self) -> None:
        """Finalize the file (last chunk, summary, footer) and close it. Safe to call twice. A
        write that failed (a full disk): RunError, with what fit finalized (`close_after_failure`)."""
        writer, self._writer = self._writer, None
        if writer is None:
            return
        for server in self._servers:
            server.stop()
        self._servers = []
        failure = self._sink.error
        try:
            writer.close()
        except (OSError, RuntimeError) as exc:
            failure = failure or exc
        finally:
            self._release_channels()
            self._sink.close()
        if failure is None:
            self.finalized = True
            return
        raise RunError(self._sealed(failure))

    def close_after_failure(self, exc: BaseException) -> None:
        """A write failed: stop writing, finalize in place what reached the file, raise RunError."""
        self._sink.error = self._sink.error or exc
        self.close()

    def _sealed(self, exc: BaseException) -> str:
        """The message for a failed write, after finalizing in place what fit (cosim.logging.seal);
        a device (/dev/full) or a file with no complete chunk stays as it is."""
        import os
        import stat

        from cosim.logging.seal import seal

        text = f"log: cannot write {self.path}: {self._sink.reason(exc)}"
        try:
            regular = stat.S_ISREG(os.stat(self.path).st_mode)
            sealed = seal(self.path) if regular else None
        except OSError:
            regular, sealed = False, None
        if sealed is not None:
            self.finalized = True
            return (f"{text}; finalized with what fit: {sealed.messages} messages up to "
                    f"{(sealed.end_time - EPOCH_NS) * 1e-9:.3f} s")
        return f"{text}; not finalized (no complete chunk fit)" if regular else text

    def _release_channels(self) -> None:
        for channel in (*self._channels.values(), *self._typed.values()):
            channel.close()
        self._channels, self._typed = {}, {}
        # The SDK keeps every Channel it made in a module-level table by id (for foxglove.log()); a
        # process that runs many simulations would keep all their closed channels (and schemas).
        registry = getattr(getattr(fg, "channel", None), "_channels_by_id", None)
        for wrapper in self._wrappers:
            if isinstance(registry, dict):
                registry.pop(wrapper.id(), None)
        self._wrappers = []

    def __enter__(self) -> McapLog:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is not None and self._writer is not None:
            try:  # record why the run stopped; never mask the original exception
                text = f"{exc_type.__name__}: {exc}" if str(exc) else exc_type.__name__
                self.write_event(self._last_ns, "error", f"run aborted: {text}")
            except Exception:  # noqa: BLE001
                pass
        self.close()
        return False


# ---------------------------------------------------------------------- validation (tests)
def validate_payload(topic: str, payload: dict) -> None:
    """Check a payload against the catalogue: every field present, no unknown field, right JSON
    types and array sizes. Raises CosimError naming topic.field and the value. Foxglove topics
    are only checked to be dicts."""
    entry: Topic = get_topic(topic)
    if not isinstance(payload, dict):
        raise CosimError(f"{topic}: payload must be a dict, got {type(payload).__name__}")
    if not entry.is_custom:
        return
    names = entry.field_names()
    missing = [n for n in names if n not in payload]
    unknown = [k for k in payload if k not in names]
    if missing:
        raise CosimError(f"{topic}: missing field(s) {', '.join(missing)}")
    if unknown:
        raise CosimError(f"{topic}: unknown field(s) {', '.join(map(str, unknown))} "
                         f"(add them to cosim/logging/topics.py)")
    for f in entry.fields:
        value = payload[f.name]
        if f.size is None:
            _check_value(f"{topic}.{f.name}", f.type, value)
            continue
        try:
            items = list(value)
        except TypeError:
            raise CosimError(f"{topic}.{f.name}: expected an array of {f.size}, got {value!r}") from None
        if len(items) != f.size:
            raise CosimError(f"{topic}.{f.name}: expected {f.size} elements, got {len(items)}")
        for i, item in enumerate(items):
            _check_value(f"{topic}.{f.name}[{i}]", f.type, item)


def _check_value(where: str, kind: str, value: Any) -> None:
    # One JSON type per field and no null (Foxglove's parser): None and non-finite numbers (which
    # JSON can only write as null) are errors.
    if kind == "boolean":
        ok = isinstance(value, (bool, np.bool_))
    elif kind == "string":
        ok = isinstance(value, str)
    elif kind == "integer":
        ok = isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))
    else:
        ok = (isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
              and math.isfinite(value))
    if not ok:
        raise CosimError(f"{where}: expected a {kind}, got {value!r}")


__all__ = ["EPOCH_NS", "EPOCH_ISO", "McapLog", "validate_payload", "TOPICS"]
