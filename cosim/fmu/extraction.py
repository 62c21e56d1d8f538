"""Where extracted FMUs live: one folder per extraction in TMPDIR, owned (flock) by the process that
made it, removed at its exit; the folders of killed processes are removed by the next one."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

_TMPDIRS: list[tuple[str, int]] = []   # (extraction folder, fd of its owner lock)
#: Extracted FMUs live in TMPDIR/cosim-fmu-MODEL-XXXXXXXX/, each with an `.owner.lock` that its
#: process holds (flock) for its lifetime. The folders are removed at exit; those of a process that
#: was killed (SIGKILL, a crash: no exit handler ran) are found by their free lock and removed by the
#: next process that extracts an FMU. A folder without a lock file is only touched once it is older
#: than STALE_UNLOCKED_S (it may be in the microseconds between its creation and its lock).
TMP_PREFIX = "cosim-fmu-"
OWNER_LOCK = ".owner.lock"
STALE_UNLOCKED_S = 600.0
_stale_cleaned = False


@atexit.register
def _cleanup() -> None:
    while _TMPDIRS:
        d, fd = _TMPDIRS.pop()
        shutil.rmtree(d, ignore_errors=True)
        try:
            os.close(fd)
        except OSError:
            pass


def clean_stale_extractions(tmpdir: str | None = None) -> list[str]:
    """Remove the FMU extraction folders of dead processes (see TMP_PREFIX); returns them."""
    import fcntl
    import time

    removed = []
    root = Path(tmpdir or tempfile.gettempdir())
    try:
        candidates = [p for p in root.iterdir() if p.name.startswith(TMP_PREFIX)]
    except OSError:
        return removed
    mine = {d for d, _ in _TMPDIRS}
    for d in candidates:
        if str(d) in mine:
            continue
        try:
            fd = os.open(d / OWNER_LOCK, os.O_RDWR | os.O_CLOEXEC)
        except FileNotFoundError:
            try:
                if d.is_dir() and time.time() - d.stat().st_mtime > STALE_UNLOCKED_S:
                    shutil.rmtree(d, ignore_errors=True)
                    removed.append(str(d))
            except OSError:
                pass
            continue
        except OSError:
            continue   # not ours to judge (permissions)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)   # its process is alive
            continue
        shutil.rmtree(d, ignore_errors=True)
        removed.append(str(d))
        os.close(fd)
    return removed


def extraction_dir(identifier: str) -> str:
    """A fresh folder for an extracted FMU, locked by this process until it exits."""
    import fcntl

    global _stale_cleaned
    if not _stale_cleaned:
        _stale_cleaned = True
        clean_stale_extractions()
    tmp = tempfile.mkdtemp(prefix=f"{TMP_PREFIX}{identifier}-")
    # The lock is taken before the lock file gets its name, so a clean-up never sees it unlocked.
    staging = os.path.join(tmp, OWNER_LOCK + ".new")
    fd = os.open(staging, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
    _TMPDIRS.append((tmp, fd))
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:  # a temp filesystem without flock: the folder is still removed at exit
        pass
    os.rename(staging, os.path.join(tmp, OWNER_LOCK))
    return tmp

