"""Where a run's log goes: sanitized default names, one writer per target, atomic replacement.

`OutputFile(target, inputs)` is what the master uses around `McapLog` (it wraps the path, not the
writer):

    out = OutputFile("logs/sprint.mcap", inputs=[scenario_file, *fmu_files])
    out.open()                 # lock the target; refuse a second writer; out.partial is the path to write
    ... McapLog(out.partial) ... log.close()
    out.commit()               # fsync, rename logs/sprint.mcap.partial -> logs/sprint.mcap, unlock
    # or out.abort()           # nothing worth keeping: remove the partial file, unlock
    # or out.abandon()         # the log could not be finalized: unlock, keep the partial file

- One writer per target: `open()` takes an exclusive lock (flock) on `TARGET.lock` beside the target
  and refuses, with one line naming the other run's pid, when another process holds it. The kernel
  drops the lock of a process that dies (even by SIGKILL), so a stale lock file never blocks a later
  run; the lock file is removed when the writer ends.
- Atomic: the log is written to `TARGET.partial` and renamed onto the target only once finalized (also
  after Ctrl-C, SIGTERM or an FMU error: the finalized log says in its /events why the run ended). A
  reader never sees a half-written target, and a run that is killed outright leaves the previous
  target untouched and its data in `TARGET.partial` (replaced by the next run on the same target).
- Never an input: a target that is one of the run's input files (the scenario file, an FMU) is refused.
- A target that exists and is not a regular file (`/dev/null`, `/dev/full`, a FIFO) is written in
  place: a device is never replaced by a rename.
"""

from __future__ import annotations

import errno
import contextlib
import os
import re
import stat
from collections.abc import Iterable
from pathlib import Path

from cosim.errors import CosimError

_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]+")


def safe_log_name(name: str, suffix: str = ".mcap") -> str:
    """A file name (no folder) derived from a scenario name: every character outside
    [A-Za-z0-9._+-] (path separators included) becomes "_", leading dots are dropped, so the result
    stays in the output folder ("../../x" -> "_.._x.mcap"); an empty result becomes "run"."""
    stem = _UNSAFE.sub("_", str(name)).lstrip(".")[:120] or "run"
    return stem + suffix


def default_log_path(scenario_name: str, folder: str | Path = "logs") -> Path:
    """`folder/NAME.mcap` for a scenario name, always inside `folder`."""
    folder = Path(folder)
    path = folder / safe_log_name(scenario_name)
    # Belt and braces: the sanitized name has no separator, so this cannot leave the folder.
    if os.path.dirname(os.path.normpath(path)) != os.path.normpath(folder):
        raise CosimError(f"name: {scenario_name!r} gives a log path outside {folder}/")
    return path


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


class OutputFile:
    """A log target written atomically by one process at a time (see the module docstring).

    target: the path the user asked for. inputs: files the run reads (refused as target).
    what: how the error messages name the target (the CLI's `--out`).
    """

    def __init__(self, target: str | Path, inputs: Iterable[str | Path] = (), what: str = "--out"):
        self.requested = Path(target)
        self.what = what
        # A symlink is followed: the log replaces the file it points to, not the link.
        self.target = Path(os.path.realpath(self.requested))
        self.direct = False
        self.lock_path = self.target.with_name(self.target.name + ".lock")
        self.partial = self.target.with_name(self.target.name + ".partial")
        self._lock_fd: int | None = None
        self._check(list(inputs))

    def _check(self, inputs: list) -> None:
        t, what = self.target, self.what
        for inp in inputs:
            if inp is not None and Path(inp).exists() and _same_file(t, Path(inp)):
                raise CosimError(f"{what}: {self.requested} is an input of the run ({inp}); "
                                 f"choose another output file")
        try:
            st = os.stat(t)
        except (FileNotFoundError, NotADirectoryError):
            return   # created by open() (whose error names the folder that cannot be made)
        except OSError as exc:
            raise CosimError(f"{what}: cannot use {self.requested}: {exc.strerror or exc}") from None
        if stat.S_ISDIR(st.st_mode):
            raise CosimError(f"{what}: {self.requested} is a directory; give a file name, "
                             f"e.g. {self.requested / 'run.mcap'}")
        if stat.S_ISFIFO(st.st_mode):
            # open() would block until a reader comes, deaf to Ctrl-C, and a pipe's reader that
            # goes away loses the log: refused before it is opened (issue 21)
            raise CosimError(f"{what}: {self.requested} is a pipe (FIFO); write the log to a regular file")
        if not stat.S_ISREG(st.st_mode):
            self.direct = True  # /dev/null, /dev/full: written in place, never renamed over

    # ------------------------------------------------------------------ life cycle
    @property
    def write_path(self) -> Path:
        """The path the writer opens: the partial file (or the target itself if written in place)."""
        return self.target if self.direct else self.partial

    def open(self) -> Path:
        """Take the target's lock (refusing a second writer) and return the path to write."""
        if self.direct:
            return self.target
        try:
            self.target.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CosimError(f"{self.what}: cannot create {self.target.parent}: {exc.strerror or exc}") from None
        self._lock_fd = self._acquire()
        try:  # a partial file left by a killed run on this target: replaced now
            self.partial.unlink(missing_ok=True)
        except OSError as exc:
            self._release()
            raise CosimError(f"{self.what}: cannot remove {self.partial}: {exc.strerror or exc}") from None
        return self.partial

    def probe(self) -> None:
        """Refuse now, before any work, if another run is writing the target (the lock is taken
        for real by `open()`)."""
        if self.direct or self._lock_fd is not None or not self.lock_path.exists():
            return
        self._release_fd(self._acquire(write_pid=False), unlink=False)

    def _acquire(self, write_pid: bool = True) -> int:
        for _ in range(20):
            try:   # never through a link: a symlinked lock would truncate the file it points to
                fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW, 0o644)
            except OSError as exc:
                if exc.errno == errno.ELOOP:
                    raise CosimError(f"{self.what}: the lock file {self.lock_path} is a symbolic link; "
                                     f"remove it (a run's lock is a plain file)") from None
                raise CosimError(f"{self.what}: cannot create the lock file {self.lock_path}: "
                                 f"{exc.strerror or exc}") from None
            try:
                _flock(fd, retries=5 if write_pid else 0)
            except BlockingIOError:
                other = _read_pid(fd)
                os.close(fd)
                raise CosimError(f"{self.what}: {self.requested} is being written by another run"
                                 f"{f' (pid {other})' if other else ''}; wait for it to end or choose "
                                 f"another --out") from None
            except OSError:
                # A filesystem without flock (some network or FUSE mounts): the run goes ahead,
                # still atomic, but a second writer cannot be detected there.
                return fd
            # The holder we raced with may have removed the file after we opened it: then our lock is
            # on a deleted inode, which nobody else would see. Retry on the current file.
            try:
                same = os.stat(self.lock_path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                if write_pid:
                    os.ftruncate(fd, 0)
                    os.write(fd, f"{os.getpid()}\n".encode())
                return fd
            os.close(fd)
        raise CosimError(f"{self.what}: cannot lock {self.lock_path}: it keeps changing")

    def _release(self) -> None:
        fd, self._lock_fd = self._lock_fd, None
        if fd is not None:
            self._release_fd(fd, unlink=True)

    def _release_fd(self, fd: int, unlink: bool) -> None:
        if unlink:
            try:
                os.unlink(self.lock_path)  # while still holding the lock (see _acquire)
            except OSError:
                pass
        os.close(fd)

    def commit(self) -> Path:
        """Make the finalized partial file the target (atomic rename) and release the lock."""
        if self.direct:
            return self.target
        if self._lock_fd is None:
            raise CosimError(f"{self.what}: {self.target} is not open for writing")
        try:
            fd = os.open(self.partial, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(self.partial, self.target)
        except OSError as exc:
            raise CosimError(f"{self.what}: cannot move the finalized log {self.partial} to "
                             f"{self.target}: {exc.strerror or exc}") from None
        finally:
            self._release()
        return self.target

    def abort(self) -> None:
        """Drop the partial file (nothing worth keeping was written) and release the lock. Does
        nothing unless this process holds the lock: the partial file may be another run's."""
        if self.direct or self._lock_fd is None:
            return
        try:
            self.partial.unlink(missing_ok=True)
        except OSError:
            pass
        finally:
            self._release()

    def abandon(self) -> Path:
        """Release the lock and leave the partial file where it is: the log could not be finalized
        (e.g. the disk is full) and what it holds may still be recovered. Returns its path."""
        self._release()
        return self.write_path

    @property
    def locked(self) -> bool:
        return self._lock_fd is not None


def _flock(fd: int, retries: int) -> None:
    """An exclusive, non-blocking flock; a few short retries ride out another process's `probe()`,
    which holds the lock for microseconds."""
    import fcntl
    import time

    for attempt in range(retries + 1):
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except BlockingIOError:
            if attempt == retries:
                raise
            time.sleep(0.01)


def _read_pid(fd: int) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        return int(text) if text.isdigit() else None
    except OSError:
        return None


# Output files other than the log (figures, SSP archives, layouts).
@contextlib.contextmanager
def replacing(path: str | Path):
    """Output files written whole or not at all: `replacing(path)` gives a temporary path beside
    `path`; when the block ends it is flushed to disk and renamed onto `path`, and on any error it is
    removed, so a write that fails (a full disk) leaves neither a half-written file nor a damaged
    older one. A device (`/dev/stdout`, `/dev/full`) or a symbolic link is written as it is."""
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
