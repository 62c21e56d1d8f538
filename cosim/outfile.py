"""Output files written whole or not at all: `replacing(path)` gives a temporary path beside
`path`; when the block ends it is flushed to disk and renamed onto `path`, and on any error it is
removed, so a write that fails (a full disk) leaves neither a half-written file nor a damaged
older one. A device (`/dev/stdout`, `/dev/full`) or a symbolic link is written as it is."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path


@contextlib.contextmanager
def replacing(path: str | Path):
    path = Path(path)
    if path.is_symlink() or (path.exists() and not path.is_file()):
        yield path
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
