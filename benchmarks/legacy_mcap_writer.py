"""The project's former hand-written MCAP writer, kept only so that benchmarks/bench_logging.py can
measure the foxglove-sdk writer that replaced it side by side. Not used by cosim.

A small streaming MCAP writer (spec: mcap.dev/spec), tuned for many small messages.

Why not `mcap.writer.Writer`: it costs about 5 us per message (a dataclass and several struct calls
per record); at ~14 messages per 1 ms tick that alone would eat a third of the real-time budget of
the closed loop. This writer packs a message with one struct call into the open chunk (about 0.7 us
including the amortized chunk hand-off; zstd runs in a background thread) and otherwise writes the
same file layout as the reference writer: zstd chunks with uncompressed CRC, message indexes after
each chunk, and a summary (schemas, channels, statistics, chunk and metadata indexes, summary
offsets, summary CRC). The tests read every file back with the official reader.

Messages must be added in non-decreasing log_time (the caller, `McapLog`, enforces it), so a chunk's
time range is its first and last message.
"""

from __future__ import annotations

import struct
import zlib
from concurrent.futures import ThreadPoolExecutor
from typing import BinaryIO

import zstandard

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_METADATA = 0x07, 0x08, 0x0B, 0x0C
OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0D, 0x0E, 0x0F

_RECORD_HEAD = struct.Struct("<BQ")
# opcode, record length, channel id, sequence, log time, publish time; the data follows.
_pack_message_head = struct.Struct("<BQHIQQ").pack
_MESSAGE_FIXED = 2 + 4 + 8 + 8


def _string(s: str) -> bytes:
    b = s.encode("utf-8")
    return struct.pack("<I", len(b)) + b


def _string_map(d: dict[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in d.items())
    return struct.pack("<I", len(body)) + body


def _record(opcode: int, content: bytes) -> bytes:
    return _RECORD_HEAD.pack(opcode, len(content)) + content


class McapStreamWriter:
    """Writes an MCAP file to a binary stream, keeping only the open chunk and the summary in memory.

    chunk_size bounds the uncompressed size of a chunk (bytes); a chunk is compressed and written as
    soon as it reaches it.
    """

    def __init__(self, stream: BinaryIO, profile: str = "", library: str = "",
                 chunk_size: int = 1 << 20, zstd_level: int = 3):
        self._stream = stream
        self._pos = 0
        self._chunk_size = chunk_size
        self._zstd = zstandard.ZstdCompressor(level=zstd_level)
        self._chunk = bytearray()
        self._chunk_start = self._chunk_end = 0
        self._compressor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mcap-zstd")
        self._pending: tuple | None = None
        self._chunk_index: dict[int, list[int]] = {}  # channel -> flat [log_time, offset, ...]
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._counts: dict[int, int] = {}
        self._first_time: int | None = None
        self._last_time = 0
        self._finished = False
        self._write(MAGIC + _record(OP_HEADER, _string(profile) + _string(library)))

    def _write(self, data: bytes) -> None:
        self._stream.write(data)
        self._pos += len(data)

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Add a Schema record (into the open chunk and the summary); returns its id (1, 2, ...)."""
        schema_id = len(self._schemas) + 1
        rec = _record(OP_SCHEMA, struct.pack("<H", schema_id) + _string(name) + _string(encoding)
                      + struct.pack("<I", len(data)) + data)
        self._schemas.append(rec)
        self._chunk += rec
        return schema_id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str] | None = None) -> int:
        """Add a Channel record (into the open chunk and the summary); returns its id (1, 2, ...)."""
        channel_id = len(self._channels) + 1
        rec = _record(OP_CHANNEL, struct.pack("<HH", channel_id, schema_id) + _string(topic)
                      + _string(message_encoding) + _string_map(metadata or {}))
        self._channels.append(rec)
        self._counts[channel_id] = 0
        self._chunk += rec
        return channel_id

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int) -> None:
        """Append one Message record to the open chunk (log_time must not decrease)."""
        chunk = self._chunk
        offset = len(chunk)
        chunk += _pack_message_head(OP_MESSAGE, _MESSAGE_FIXED + len(data), channel_id, 0,
                                    log_time, publish_time)
        chunk += data
        index = self._chunk_index.get(channel_id)
        if index is None:
            self._first_in_chunk(channel_id, log_time, offset)
        else:
            index += (log_time, offset)
        self._chunk_end = log_time
        if len(chunk) >= self._chunk_size:
            self.flush_chunk()

    def _first_in_chunk(self, channel_id: int, log_time: int, offset: int) -> None:
        # The first message of a channel in this chunk (and maybe the chunk's first message).
        if not self._chunk_index:
            self._chunk_start = log_time
            if self._first_time is None:
                self._first_time = log_time
        self._chunk_index[channel_id] = [log_time, offset]

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write a Metadata record (outside chunks, as the spec requires) and index it."""
        rec = _record(OP_METADATA, _string(name) + _string_map(data))
        self._metadata_indexes.append(_record(
            OP_METADATA_INDEX, struct.pack("<QQ", self._pos, len(rec)) + _string(name)))
        self._write(rec)

    def flush_chunk(self) -> None:
        """Close the open chunk and hand it to the compression thread.

        zstd releases the GIL, so compression overlaps the simulation; at most one chunk is being
        compressed while the next one fills (memory stays bounded by about two chunks).
        """
        if not self._chunk:
            return
        self._write_pending()
        index, self._chunk_index = self._chunk_index, {}
        for channel_id, entries in index.items():
            self._counts[channel_id] += len(entries) // 2
        if index:
            self._last_time = self._chunk_end
        else:  # only schema/channel records: no time range
            self._chunk_start = self._chunk_end = 0
        raw = bytes(self._chunk)
        self._chunk = bytearray()
        self._pending = (self._compressor.submit(self._zstd.compress, raw), raw,
                         self._chunk_start, self._chunk_end, index)

    def _write_pending(self) -> None:
        """Write the chunk being compressed (if any), then its message indexes."""
        if self._pending is None:
            return
        future, raw, start, end, index = self._pending
        self._pending = None
        compressed = future.result()
        chunk_offset = self._pos
        head = (struct.pack("<QQQI", start, end, len(raw), zlib.crc32(raw))
                + _string("zstd") + struct.pack("<Q", len(compressed)))
        self._write(_RECORD_HEAD.pack(OP_CHUNK, len(head) + len(compressed)) + head)
        self._write(compressed)
        chunk_length = self._pos - chunk_offset
        index_start = self._pos
        offsets = bytearray()
        for channel_id in sorted(index):
            entries = index[channel_id]
            body = struct.pack(f"<{len(entries)}Q", *entries)
            offsets += struct.pack("<HQ", channel_id, self._pos)
            self._write(_record(OP_MESSAGE_INDEX, struct.pack("<HI", channel_id, len(body)) + body))
        self._chunk_indexes.append(_record(OP_CHUNK_INDEX, (
            struct.pack("<QQQQ", start, end, chunk_offset, chunk_length)
            + struct.pack("<I", len(offsets)) + bytes(offsets)
            + struct.pack("<Q", self._pos - index_start) + _string("zstd")
            + struct.pack("<QQ", len(compressed), len(raw)))))
        self._stream.flush()

    def finish(self) -> None:
        """Write the last chunk, the data end, the summary and the footer. Idempotent."""
        if self._finished:
            return
        self._finished = True
        try:
            self.flush_chunk()
            self._write_pending()
        finally:
            self._compressor.shutdown(wait=True)
        self._write(_record(OP_DATA_END, struct.pack("<I", 0)))  # 0: no data-section CRC
        summary_start = self._pos
        summary = bytearray()
        offsets = bytearray()
        counts = b"".join(struct.pack("<HQ", c, n) for c, n in sorted(self._counts.items()))
        statistics = _record(OP_STATISTICS, struct.pack(
            "<QHIIIIQQ", sum(self._counts.values()), len(self._schemas), len(self._channels), 0,
            len(self._metadata_indexes), len(self._chunk_indexes), self._first_time or 0,
            self._last_time) + struct.pack("<I", len(counts)) + counts)
        for opcode, records in ((OP_SCHEMA, self._schemas), (OP_CHANNEL, self._channels),
                                (OP_STATISTICS, [statistics]), (OP_CHUNK_INDEX, self._chunk_indexes),
                                (OP_METADATA_INDEX, self._metadata_indexes)):
            if records:
                group = b"".join(records)
                offsets += _record(OP_SUMMARY_OFFSET, struct.pack(
                    "<BQQ", opcode, summary_start + len(summary), len(group)))
                summary += group
        summary_offset_start = summary_start + len(summary)
        summary += offsets
        summary += _RECORD_HEAD.pack(OP_FOOTER, 20) + struct.pack("<QQ", summary_start, summary_offset_start)
        summary += struct.pack("<I", zlib.crc32(summary))
        self._write(bytes(summary) + MAGIC)
        self._stream.flush()
