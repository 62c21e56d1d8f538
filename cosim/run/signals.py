"""Stop signals (Ctrl-C = SIGINT, SIGTERM, SIGHUP) at the level of the `cosim` program: one line and
the exit code 128 + signal (130 Ctrl-C, 143 SIGTERM, 129 SIGHUP), never a traceback.

Inside a run, `cosim.run.interrupts` holds a signal until the end of the tick (or of the start-up, or
of the log's finalization) and the master then raises `Interrupted`, which carries the signal and
the run's summary. This module is the handler underneath (`install()`, from the CLI's entry point
on): the first stop signal raises `Interrupted` once; later ones are only recorded, so a second
Ctrl-C cannot cut a finalization or the interpreter's exit short (SIGKILL, or Ctrl-\\, still ends a
process that hangs). It never raises inside an import (module code or importlib's callbacks: an
interrupted numpy import can crash the process at exit): there the signal is sent again 20 ms
later. At the very end, `quiet()` ignores stop signals (CPython would put back their default action
while it finalizes). `deferred()` records signals only, for a block of code of one's own.

A stop signal the process was started ignoring stays ignored (`inherit()`, at the entry point):
`nohup cosim run ...` goes on when the terminal closes (SIGHUP), and so does a background job of a
shell script with no job control at a Ctrl-C (SIGINT), as with any other program.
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
    ignored: frozenset = frozenset()   # stop signals the process was started ignoring (inherit())


_state = _State()


def received() -> int | None:
    """The first stop signal received since `install()` / the start of `deferred()` (or None)."""
    return _state.received


def _in_import(frame) -> bool:
    """Whether the interrupted code runs inside an import (any module's top-level code, importlib's
    own callbacks) or a finalizer (`__del__`). An exception raised there can leave a C extension half-initialized (measured: a
    SIGSEGV at exit after numpy's import was cut) or be printed as "Exception ignored" with a
    traceback by importlib."""
    while frame is not None:
        code = frame.f_code
        # a finalizer too: an exception raised in a __del__ is printed with a traceback and dropped
        if code.co_filename.startswith("<frozen importlib") or code.co_name == "__del__":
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


def swallowed() -> int | None:
    """A stop signal whose `Interrupted` was raised but never reached the CLI: library code caught
    it (an exception raised inside a `__del__`, a ctypes callback or a weakref callback is printed
    as "Exception ignored" and dropped; measured: 3 Ctrl-C in 94 during start-up, the run then went
    on to exit 0). The master checks it at the end of its start-up, the CLI after every command."""
    return _state.received if _state.raised else None


def inherit() -> None:
    """At the process's entry point, before `install`: the stop signals it was started ignoring
    (SIG_IGN survives exec: `nohup` ignores SIGHUP, a shell without job control ignores SIGINT in
    a background job) stay ignored; `install` leaves them alone."""
    if threading.current_thread() is threading.main_thread():
        _state.ignored = frozenset(s for s in STOP_SIGNALS if signal.getsignal(s) == signal.SIG_IGN)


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
        if sig not in _state.ignored:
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
