"""Interrupts that land between ticks, never inside one.

Python raises KeyboardInterrupt at whatever bytecode the main thread is running when SIGINT arrives.
Inside the MCAP writer that can be the middle of a chunk hand-off: measured on a 600 s sprint, one
Ctrl-C gave a finalized log whose statistics counted a chunk (0.28 s, 3610 messages) that the
file did not hold, or one message more than the index. `DeferredInterrupts` closes that hole for a
whole class of writers at once: while `critical` is set (the master sets it for each tick, for the
start-up and for the finalization of the log), SIGINT and SIGTERM are only recorded; `check()` at the
end of the tick raises KeyboardInterrupt there. Outside a critical section the previous handler acts
at once, so a script that steps the simulation by hand keeps its normal Ctrl-C between ticks.

A further SIGINT/SIGTERM while one is already pending is recorded too: finalizing the log takes a
few milliseconds and a second Ctrl-C must not cut it short (SIGKILL still ends the process).
Handlers can only be installed from the main thread; elsewhere `install()` does nothing.
"""

from __future__ import annotations

import signal
import threading

# SIGHUP too: a closed terminal or a dropped ssh session ends a run like Ctrl-C, with a finalized log.
_SIGNALS = tuple(s for s in (getattr(signal, "SIGINT", None), getattr(signal, "SIGTERM", None),
                             getattr(signal, "SIGHUP", None)) if s)


class DeferredInterrupts:
    def __init__(self) -> None:
        self.critical = False
        self.pending: int | None = None
        self._previous: dict[int, object] = {}

    def install(self) -> DeferredInterrupts:
        if threading.current_thread() is not threading.main_thread() or self._previous:
            return self
        for s in _SIGNALS:
            # an ignored signal stays so (nohup's SIGHUP, a sweep worker's SIGINT): no handler,
            # so the watchdog's wakeup fd never hears of it either
            if signal.getsignal(s) != signal.SIG_IGN:
                self._previous[s] = signal.signal(s, self._handler)
        return self

    def restore(self) -> None:
        previous, self._previous = self._previous, {}
        if previous:
            self._restored = previous   # what a signal still pending after the restore acts like
        for s, handler in previous.items():
            signal.signal(s, handler)

    def _handler(self, signum, frame) -> None:
        if self.critical:
            if self.pending is None:
                self.pending = signum
            return
        self._act(signum, frame)

    def _act(self, signum, frame) -> None:
        """What the previous handler does; a KeyboardInterrupt carries the signal's name."""
        name = signal.Signals(signum).name
        prev = self._previous.get(signum, getattr(self, "_restored", {}).get(signum))
        if callable(prev):
            try:
                prev(signum, frame)
            except KeyboardInterrupt:
                raise KeyboardInterrupt(name) from None
            return
        if prev == signal.SIG_IGN:
            return
        raise KeyboardInterrupt(name)

    def check(self) -> None:
        """End a critical section: raise KeyboardInterrupt if a signal came during it."""
        self.critical = False
        signum, self.pending = self.pending, None
        if signum is not None:
            self._act(signum, None)
