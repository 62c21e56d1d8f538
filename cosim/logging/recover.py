"""Recovering the log of a run that was killed hard (kill -9, power loss, out of memory).

A log is finalized (last chunk, summary, footer) only when its writer closes; a process killed hard
leaves the header, the metadata and every chunk written so far, then the chunk it was writing. Each
complete chunk is self-contained (schemas and channels are repeated in it, its CRC covers its
content), so the complete chunks can be read back in order and written again to a finalized,
indexed log. The foxglove-sdk writer streams the chunk it is filling to the file as zstd blocks,
behind a placeholder header (length and CRC all 0xff, filled in when the chunk closes): the blocks
that reached the disk decompress, and every whole record in them is recovered too (with no CRC to
check them against; zstd decodes only complete blocks). The same holds for a finalized log cut short
(a copy, a full disk): the cut-off chunk's whole records are recovered through the streaming decoder.
What is lost is what was still in the compressor's and the file's buffers. A file with no whole
message is refused (`NothingToRecover`) and nothing is written.

    scan = scan_log("logs/run.mcap")          # what a broken file holds, without writing
    result = recover("logs/run.mcap", "logs/run.fixed.mcap")
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from cosim.errors import CosimError
from cosim.logging.reader import check_log_file

_EPOCH_NS = 1_767_225_600 * 1_000_000_000
_UNSET8 = 0xFFFF_FFFF_FFFF_FFFF


@dataclass
class Recovery:
    """What the complete part of a log holds (times are simulated, s)."""

    path: str
    file_size: int
    chunks: int = 0
    messages: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    used_bytes: int = 0           # bytes up to the end of the last complete record
    partial_messages: int = 0     # of `messages`, those from the chunk that was being written
    finalized: bool = False       # the file had its footer (nothing to recover)
    stop_reason: str = ""
    counts: dict[str, int] = field(default_factory=dict)   # messages per topic
    _topics: dict[int, str] = field(default_factory=dict, repr=False)  # channel id -> topic

    @property
    def lost_bytes(self) -> int:
        return self.file_size - self.used_bytes

    def describe(self) -> str:
        span = (f"{self.start_ns * 1e-9:.3f} .. {self.end_ns * 1e-9:.3f} s simulated"
                if self.messages else "no messages")
        partial = (f", {self.partial_messages} of them from the cut-off chunk"
                   if self.partial_messages else "")
        return (f"{self.chunks} complete chunks and the cut-off chunk hold {self.messages} messages "
                f"({span}{partial})" if self.partial_messages else
                f"{self.chunks} complete chunks hold {self.messages} messages ({span})")


def _records(path: Path, rec: Recovery, on_schema=None, on_channel=None, on_message=None,
             on_metadata=None) -> None:
    """Walk the records of a possibly truncated file, chunk by chunk, calling the handlers for the
    content of every complete, CRC-valid chunk; stops at the first incomplete or bad record."""
    from mcap import records as r
    from mcap.stream_reader import StreamReader, breakup_chunk

    with open(path, "rb") as f:
        reader = StreamReader(f, emit_chunks=True, validate_crcs=True)
        it = reader.records
        while True:
            try:
                record = next(it)
            except StopIteration:
                rec.stop_reason = "end of file"
                break
            except Exception as exc:  # noqa: BLE001 - truncated or corrupt: this is where we stop
                rec.stop_reason = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
                _partial_chunk(path, rec, on_schema, on_channel, on_message)
                break
            if isinstance(record, r.Chunk):
                try:
                    content = breakup_chunk(record, validate_crc=True)
                except Exception as exc:  # noqa: BLE001
                    rec.stop_reason = f"bad chunk: {type(exc).__name__}: {exc}"
                    break
                rec.chunks += 1
                for item in content:
                    _dispatch(item, rec, on_schema, on_channel, on_message)
            elif isinstance(record, r.Metadata):
                if on_metadata:
                    on_metadata(record)
            elif isinstance(record, (r.Schema, r.Channel, r.Message)):
                _dispatch(record, rec, on_schema, on_channel, on_message)
            elif isinstance(record, r.Footer):
                # finalized only with the closing magic bytes too: a file cut 1-8 bytes short is
                # not (info and plot refuse it; recover rewrites it)
                rec.finalized = _ends_with_magic(f, rec.file_size)
            rec.used_bytes = f.tell()
            if isinstance(record, r.DataEnd):
                rec.used_bytes = rec.file_size  # the summary follows: the data section is complete
        if rec.finalized:
            rec.used_bytes = rec.file_size


def _ends_with_magic(f, size: int) -> bool:
    at = f.tell()
    try:
        f.seek(size - 8)
        return size >= 16 and f.read(8) == b"\x89MCAP0\r\n"
    finally:
        f.seek(at)


def _partial_chunk(path: Path, rec: Recovery, on_schema, on_channel, on_message) -> None:
    """The chunk that was cut off: the one the writer was streaming when the process died (a
    placeholder header, its length and CRC all 0xff) or a complete chunk of which only the start
    reached the file (a copy or a disk cut short). Its compressed records go through a streaming zstd
    decoder, which gives every complete zstd block; every whole Schema, Channel and Message record in
    them is handed on (no CRC to check them against)."""
    import io
    import struct

    import zstandard
    from mcap import records as r
    from mcap.data_stream import ReadDataStream

    with open(path, "rb") as f:
        f.seek(rec.used_bytes)
        data = f.read()
    # Chunk: opcode, record length, start/end time, uncompressed size, CRC, compression, records length
    if len(data) < 9 + 28 + 4 or data[0] != 0x06:
        return  # the cut is not inside a chunk (or inside its header)
    pos = 9 + 28
    (clen,) = struct.unpack_from("<I", data, pos)
    if clen > 64 or len(data) < pos + 4 + clen + 8:
        return
    compression = bytes(data[pos + 4:pos + 4 + clen])
    (records_len,) = struct.unpack_from("<Q", data, pos + 4 + clen)
    pos += 4 + clen + 8
    body = data[pos:] if records_len == _UNSET8 else data[pos:pos + records_len]
    if compression == b"zstd":
        try:
            raw = zstandard.ZstdDecompressor().decompressobj().decompress(body)
        except zstandard.ZstdError:
            return
    elif compression == b"":
        raw = body
    else:
        return  # lz4: not written by our writer
    stream, end, at = ReadDataStream(io.BytesIO(raw)), len(raw), 0
    found = 0
    while at + 9 <= end:
        opcode, length = struct.unpack_from("<BQ", raw, at)
        if at + 9 + length > end:
            break  # the record the compressor had not yet flushed
        stream.read(9)
        if opcode == r.Opcode.SCHEMA:
            item = r.Schema.read(stream)
        elif opcode == r.Opcode.CHANNEL:
            item = r.Channel.read(stream)
        elif opcode == r.Opcode.MESSAGE:
            item = r.Message.read(stream, length)
            found += 1
        else:
            stream.read(length)
            item = None
        at += 9 + length
        if item is not None:
            _dispatch(item, rec, on_schema, on_channel, on_message)
    rec.partial_messages = found


def _dispatch(item, rec: Recovery, on_schema, on_channel, on_message) -> None:
    from mcap import records as r

    if isinstance(item, r.Schema):
        if on_schema:
            on_schema(item)
    elif isinstance(item, r.Channel):
        rec.counts.setdefault(item.topic, 0)
        rec._topics[item.id] = item.topic
        if on_channel:
            on_channel(item)
    elif isinstance(item, r.Message):
        rec.messages += 1
        t = item.log_time - _EPOCH_NS
        if rec.start_ns is None:
            rec.start_ns = t
        rec.end_ns = t if rec.end_ns is None else max(rec.end_ns, t)
        topic = rec._topics.get(item.channel_id)
        if topic is not None:
            rec.counts[topic] += 1
        if on_message:
            on_message(item)


def _new(path: Path) -> Recovery:
    try:
        check_log_file(path)   # a FIFO would block the open below; a directory is not a log
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            head = f.read(8)
    except FileNotFoundError:
        raise CosimError(f"log: no such file: {path}") from None
    except OSError as exc:
        raise CosimError(f"log: cannot read {path}: {exc.strerror or exc}") from None
    if head != b"\x89MCAP0\r\n":
        raise CosimError(f"log: {path} is not an MCAP file (bad magic bytes)")
    return Recovery(str(path), size)


def scan_log(path: str | Path) -> Recovery:
    """What the complete chunks of a (possibly broken) log hold, without writing anything."""
    path = Path(path)
    rec = _new(path)
    _records(path, rec)
    return rec


class NothingToRecover(CosimError):
    """The file holds no whole message (it was cut inside its first chunk's first block)."""


def _disk_full(out: Path) -> bool:
    """Whether the filesystem of `out` has no room left (the SDK's error does not say why)."""
    try:
        st = os.statvfs(out.parent)
    except OSError:
        return False
    return st.f_bavail * st.f_frsize < 1 << 20


def recover(path: str | Path, out: str | Path) -> Recovery:
    """Rewrite every complete chunk of `path` and the whole records of the cut-off one (messages,
    schemas, channels, metadata, byte for byte) into a finalized, indexed log at `out` (with the
    foxglove-sdk writer McapLog uses). Written to `out`.tmp and renamed once finalized; with no whole
    message, nothing is left at `out` and NothingToRecover is raised."""
    import foxglove as fg
    from foxglove.mcap import MCAPCompression, MCAPWriteOptions

    path, out = Path(path), Path(out)
    if out.resolve() == path.resolve():
        raise CosimError(f"recover: --out must differ from the broken file {path}")
    rec = _new(path)
    tmp = out.with_name(out.name + ".tmp")
    context = fg.Context()
    schemas: dict[int, object] = {}
    channels: dict[int, object] = {}
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        writer = fg.open_mcap(tmp, allow_overwrite=True, context=context, writer_options=MCAPWriteOptions(
            compression=MCAPCompression.Zstd, profile="", compression_threads=0))
    except (OSError, RuntimeError, ValueError) as exc:
        raise CosimError(f"recover: cannot create {out}: {exc}") from None

    def on_schema(s):
        schemas.setdefault(s.id, fg.Schema(name=s.name, encoding=s.encoding, data=bytes(s.data)))

    wrappers = []

    def on_channel(c):
        if c.id not in channels:
            wrapper = fg.Channel(c.topic, schema=schemas.get(c.schema_id), message_encoding=c.message_encoding,
                                 context=context, metadata=dict(c.metadata))
            wrappers.append(wrapper)
            channels[c.id] = wrapper.base

    def on_message(m):
        channels[m.channel_id].log(bytes(m.data), m.log_time)

    def on_metadata(md):
        if md.metadata:
            writer.write_metadata(md.name, dict(md.metadata))

    failed = None
    try:
        try:
            _records(path, rec, on_schema, on_channel, on_message, on_metadata)
        finally:
            writer.close()
    except (OSError, RuntimeError) as exc:   # the SDK's writer on a full disk: FoxgloveError
        failed = exc
    finally:
        registry = getattr(getattr(fg, "channel", None), "_channels_by_id", None)
        for wrapper in wrappers:  # as McapLog.close: the SDK's table of channels lets them go
            wrapper.close()
            if isinstance(registry, dict):
                registry.pop(wrapper.id(), None)
        if rec.messages == 0 or failed is not None:
            tmp.unlink(missing_ok=True)
    if failed is not None:
        text = getattr(failed, "strerror", None) or str(failed)
        if "I/O error" in text and _disk_full(out):
            text = "No space left on device"
        raise CosimError(f"recover: cannot write {out}: {text}; nothing written") from None
    if rec.messages == 0:
        raise NothingToRecover(f"recover: {path} holds no whole message (it ends inside its first "
                               f"chunk's first compressed block); nothing to recover, nothing written")
    try:
        os.replace(tmp, out)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise CosimError(f"recover: cannot write {out}: {exc.strerror or exc}") from None
    return rec
