"""Stopping signals (Ctrl-C = SIGINT, SIGTERM, SIGHUP) without a lost log or a traceback.

A Python signal handler runs between two bytecodes of the main thread, wherever it happens to be: a
KeyboardInterrupt raised there can cut a log record in half (a message header without its data) or
stop the finalization of the file half-way. So while a run is going, and while its log is being
finalized, a signal only sets a flag (`deferred()`); the loop looks at the flag once per tick and
stops between two ticks, the log keeps every tick up to the stop, and the finalization runs to its
end. Further signals during that time are recorded and ignored: pressing Ctrl-C twice cannot
corrupt the file. (SIGKILL, or Ctrl-\\ = SIGQUIT, still end a process that hangs.)

Outside `deferred()` (start-up, building FMUs, drawing figures) the CLI's handler raises
`Interrupted`, a KeyboardInterrupt that knows its signal, once; `cosim.cli` turns it into one line and
the exit code 128 + signal number (130 Ctrl-C, 143 SIGTERM, 129 SIGHUP).
"""

from __future__ import annotations

import contextlib
import signal
import threading

#: The signals that stop a run (the ones the platform has).
STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))
NAMES = {getattr(signal, n): n for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n)}


class Interrupted(KeyboardInterrupt):
    """A stop signal arrived; `signum` says which (SIGINT for a plain KeyboardInterrupt)."""

    def __init__(self, signum: int = signal.SIGINT, summary=None):
        super().__init__(NAMES.get(signum, f"signal {signum}"))
        self.signum = signum
        self.summary = summary  # the run's Summary, when a run was stopped

    @property
    def exit_code(self) -> int:
        return 128 + int(self.signum)


class _State:
    received: int | None = None   # the first stop signal seen (None: none yet)
    depth = 0                     # > 0 while deferred
    raised = False                # the CLI's handler raises at most once


_state = _State()


def received() -> int | None:
    """The first stop signal received since `install()` / the start of `deferred()` (or None)."""
    return _state.received


def _in_import(frame) -> bool:
    """Whether the interrupted code runs inside an import (any module's top-level code, importlib's
    own callbacks). An exception raised there can leave a C extension half-initialized (measured: a
    SIGSEGV at exit after numpy's import was cut) or be printed as "Exception ignored" with a
    traceback by importlib."""
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib"):
            return True
        frame = frame.f_back
    return False


def _redeliver(signum: int) -> None:
    """Send the signal to this process again in 20 ms, to land outside the import."""
    import os
    import time

    def again():
        time.sleep(0.02)
        try:
            os.kill(os.getpid(), signum)
        except OSError:
            pass

    threading.Thread(target=again, name="cosim-signal-redeliver", daemon=True).start()


def _handler(signum, frame):
    if _state.received is None:
        _state.received = signum
    if _state.depth == 0 and not _state.raised:
        if _in_import(frame):
            _redeliver(_state.received)
            return
        _state.raised = True
        raise Interrupted(_state.received)
    # deferred (a run or a finalization is going) or already raised once: recorded, nothing else


def install(defer: bool = False, keep: bool = False) -> dict:
    """The CLI's handlers for SIGINT, SIGTERM and SIGHUP (main thread only; else a no-op); a fresh
    state (keep: the signals received so far are kept). defer: only record signals until `go()`.
    Returns the previous handlers, for `restore`."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    if not keep:
        reset()
        _state.depth = 1 if defer else 0
    extra = (signal.SIGXFSZ,) if hasattr(signal, "SIGXFSZ") else ()
    previous = {sig: signal.getsignal(sig) for sig in (*STOP_SIGNALS, *extra)}
    for sig in STOP_SIGNALS:
        signal.signal(sig, _handler)
    if extra:
        # `ulimit -f`: a write past the file-size limit fails with EFBIG (a clear "log: cannot write"
        # and a finalized log) instead of the default action, killing the process.
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    return previous


def restore(previous: dict) -> None:
    """Put back the handlers `install` replaced."""
    if threading.current_thread() is not threading.main_thread():
        return
    for sig, h in previous.items():
        signal.signal(sig, h if h is not None else signal.SIG_DFL)
    reset()


def go() -> None:
    """End the deferral of `install(defer=True)`: from now on the first stop signal raises
    `Interrupted`; one that came during the deferral raises it now."""
    _state.depth = 0
    if _state.received is not None and not _state.raised and _state.depth == 0:
        _state.raised = True
        raise Interrupted(_state.received)


def quiet() -> None:
    """From now on stop signals are ignored: the CLI's last act. A signal during interpreter
    shutdown must neither print a traceback from an atexit hook nor change the exit code (CPython
    puts back the default action of every signal with a Python handler when it finalizes, so the
    process would die of it: SIG_IGN is the one setting that lasts)."""
    _state.depth += 1
    if threading.current_thread() is threading.main_thread():
        for sig in STOP_SIGNALS:
            signal.signal(sig, signal.SIG_IGN)


@contextlib.contextmanager
def deferred():
    """While inside, SIGINT/SIGTERM/SIGHUP only set the flag `received()`; nested use is fine.

    Outside the CLI (a script calling `Simulation.run`), the previous handlers are put back on the
    way out; a signal that arrived inside is then re-raised as `Interrupted` by the caller
    (`Simulation.run`) once the log is finalized.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {}
    outer = _state.depth == 0
    if outer:
        if not _state.raised:
            _state.received = None   # a fresh run: only signals from now on stop it
        for sig in STOP_SIGNALS:
            h = signal.getsignal(sig)
            if h is not _handler:
                previous[sig] = h
                signal.signal(sig, _handler)
    _state.depth += 1
    try:
        yield
    finally:
        _state.depth -= 1
        for sig, h in previous.items():
            signal.signal(sig, h if h is not None else signal.SIG_DFL)


def reset() -> None:
    """Forget a received signal (tests; a script that handles one and runs again)."""
    _state.received = None
    _state.raised = False
