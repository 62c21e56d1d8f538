"""Finalizing, in place, a log whose writer failed (a full disk, a file-size limit).

When a write fails the file holds the header, the metadata and every chunk written so far, then the
start of the chunk the writer was streaming. `seal(path)` keeps every complete chunk whose message
indexes are all there (CRCs checked), cuts the rest off, and writes the summary (schemas, channels,
statistics, chunk and metadata indexes, summary offsets) and the footer where the cut-off chunk was:
the result is a finalized, indexed log of what fit. The summary is written over the cut-off chunk's
bytes first, so on a full disk it needs no new space unless it is larger than them. If it does not
fit, the file is cut back to its complete chunks (still a log `cosim recover` reads) and `seal`
returns None, as it does when no complete chunk holds a message.
"""

from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

_MAGIC = b"\x89MCAP0\r\n"


@dataclass
class Sealed:
    """What the finalized log holds (log times in ns since the Unix epoch)."""

    messages: int = 0
    start_time: int = 0
    end_time: int = 0


@dataclass
class _Walk:
    keep: int = len(_MAGIC)   # bytes up to the end of the last committed record
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    chunks: list = field(default_factory=list)
    metadata: list = field(default_factory=list)
    counts: dict = field(default_factory=dict)
    start: int | None = None
    end: int | None = None


def _walk(f) -> _Walk:
    """The committed part of the file: every record up to the last complete chunk whose message
    indexes are all present."""
    from mcap import records as r
    from mcap.stream_reader import StreamReader, breakup_chunk

    w = _Walk()
    pending = None   # (ChunkIndex, channel ids still without an index, its messages' counts, items)
    reader = StreamReader(f, emit_chunks=True, validate_crcs=True)
    it, at = reader.records, len(_MAGIC)
    while True:
        try:
            record = next(it)
        except Exception:  # noqa: BLE001 - the end, or the cut: stop at the last committed record
            break
        end = f.tell()
        start, at = at, end
        if isinstance(record, r.Chunk):
            if pending is not None:
                break   # the previous chunk's indexes are incomplete
            try:
                items = breakup_chunk(record, validate_crc=True)
            except Exception:  # noqa: BLE001
                break
            counts: dict[int, int] = {}
            for item in items:
                if isinstance(item, r.Message):
                    counts[item.channel_id] = counts.get(item.channel_id, 0) + 1
            index = r.ChunkIndex(message_start_time=record.message_start_time,
                                 message_end_time=record.message_end_time, chunk_start_offset=start,
                                 chunk_length=end - start, message_index_offsets={}, message_index_length=0,
                                 compression=record.compression, compressed_size=len(record.data),
                                 uncompressed_size=record.uncompressed_size)
            pending = (index, set(counts), counts, items)
        elif isinstance(record, r.MessageIndex) and pending is not None:
            index, need, _, _ = pending
            index.message_index_offsets[record.channel_id] = start
            index.message_index_length += end - start
            need.discard(record.channel_id)
        elif isinstance(record, r.Metadata) and pending is None:
            w.metadata.append(r.MetadataIndex(offset=start, length=end - start, name=record.name))
        elif isinstance(record, (r.Schema, r.Channel)) and pending is None:
            _add(w, [record])
        elif not isinstance(record, r.Header):
            break   # DataEnd, a summary record or anything unexpected: not a data section to extend
        if pending is not None and not pending[1]:
            index, _, counts, items = pending
            _add(w, items)
            w.chunks.append(index)
            for cid, n in counts.items():
                w.counts[cid] = w.counts.get(cid, 0) + n
            if counts:
                w.start = index.message_start_time if w.start is None else min(w.start, index.message_start_time)
                w.end = index.message_end_time if w.end is None else max(w.end, index.message_end_time)
            pending = None
        if pending is None:
            w.keep = end
    return w


def _add(w: _Walk, items) -> None:
    from mcap import records as r

    for item in items:
        if isinstance(item, r.Schema):
            w.schemas.setdefault(item.id, item)
        elif isinstance(item, r.Channel):
            w.channels.setdefault(item.id, item)


def _summary(w: _Walk) -> bytes:
    """DataEnd, the summary section, the footer and the closing magic, for a file cut at w.keep."""
    from mcap import records as r
    from mcap.data_stream import RecordBuilder

    head = RecordBuilder()
    r.DataEnd(data_section_crc=0).write(head)
    start = w.keep + head.count
    stats = r.Statistics(message_count=sum(w.counts.values()), schema_count=len(w.schemas),
                         channel_count=len(w.channels), attachment_count=0, metadata_count=len(w.metadata),
                         chunk_count=len(w.chunks), message_start_time=w.start or 0,
                         message_end_time=w.end or 0, channel_message_counts=dict(w.counts))
    groups = [(r.Opcode.SCHEMA, list(w.schemas.values())), (r.Opcode.CHANNEL, list(w.channels.values())),
              (r.Opcode.STATISTICS, [stats]), (r.Opcode.CHUNK_INDEX, w.chunks),
              (r.Opcode.METADATA_INDEX, w.metadata)]
    body = RecordBuilder()
    offsets = []
    for opcode, records in groups:
        if records:
            at = body.count
            for rec in records:
                rec.write(body)
            offsets.append(r.SummaryOffset(group_opcode=opcode, group_start=start + at,
                                           group_length=body.count - at))
    offset_start = start + body.count
    for offset in offsets:
        offset.write(body)
    summary = body.end()
    crc = zlib.crc32(struct.pack("<BQQQ", r.Opcode.FOOTER, 20, start, offset_start), zlib.crc32(summary))
    tail = RecordBuilder()
    r.Footer(summary_start=start, summary_offset_start=offset_start, summary_crc=crc).write(tail)
    return head.end() + summary + tail.end() + _MAGIC


def seal(path: str | Path) -> Sealed | None:
    """Finalize the unfinished log at `path` in place (see the module docstring); None if nothing
    could be finalized (no complete chunk with a message, or no room for the summary)."""
    with open(path, "r+b") as f:
        w = _walk(f)
        if not w.counts:
            return None
        data = _summary(w)
        try:
            f.seek(w.keep)
            f.write(data)
            f.truncate(w.keep + len(data))
            f.flush()
            os.fsync(f.fileno())
        except OSError:
            try:
                f.truncate(w.keep)   # the complete chunks stay, for `cosim recover`
            except OSError:
                pass
            return None
    return Sealed(sum(w.counts.values()), w.start, w.end)
