"""The MCAP writer on a disk that fills up (issue 12): whatever the moment the writes start to fail,
`salvage` leaves a finalized file that the official reader opens, holding every message of the
chunks that are completely on disk, and dropping whole chunks when even the summary does not fit."""

from __future__ import annotations

import io

import pytest
from mcap.reader import make_reader

from cosim.logging._mcap import McapStreamWriter


class SmallDisk(io.BytesIO):
    """A file on a disk with `room` bytes: a write past it stores what fits and fails (ENOSPC)."""

    def __init__(self, room: int):
        super().__init__()
        self.room = room

    def write(self, data) -> int:
        data = bytes(data)
        free = self.room - self.tell()
        if free <= 0:
            raise OSError(28, "No space left on device")
        return super().write(data[:free])   # a short write, like a raw file on a full disk


def _writer(stream) -> tuple[McapStreamWriter, int]:
    w = McapStreamWriter(stream, chunk_size=4096)
    w.add_metadata("run", {"seed": "1"})
    sid = w.register_schema("s", "jsonschema", b"{}")
    return w, w.register_channel("/t", "json", sid)


def _fill(w, ch, n_messages: int) -> None:
    for k in range(n_messages):
        w.add_message(ch, k * 1000, b'{"k": %d, "pad": "%s"}' % (k, b"x" * 40), k * 1000)


def _read(data: bytes) -> list[int]:
    reader = make_reader(io.BytesIO(data))
    return [m.log_time for _, _, m in reader.iter_messages()]


@pytest.mark.parametrize("room", [3_000, 9_000, 20_000, 33_333, 60_000])
def test_salvage_keeps_the_complete_chunks(room):
    disk = SmallDisk(room)
    w, ch = _writer(disk)
    try:
        _fill(w, ch, 3000)
        w.finish()
        pytest.fail("the disk should have filled up")
    except OSError:
        pass
    kept = w.salvage()
    data = disk.getvalue()
    assert len(data) <= room
    assert kept or room < 5_000   # only a disk too small for even the summary keeps nothing
    if not kept:
        return
    times = _read(data)
    assert times == [k * 1000 for k in range(len(times))]   # a prefix, no gap
    assert len(times) == w.messages_written
    reader = make_reader(io.BytesIO(data))
    assert reader.get_summary().statistics.message_count == len(times)
    assert [m.name for m in reader.iter_metadata()] == ["run"]


def test_a_disk_with_room_for_everything_is_not_touched():
    disk = SmallDisk(10**9)
    w, ch = _writer(disk)
    _fill(w, ch, 500)
    w.finish()
    assert _read(disk.getvalue()) == [k * 1000 for k in range(500)]
