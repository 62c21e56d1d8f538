"""A run whose FMU never returns: Ctrl-C, SIGTERM, SIGHUP and `--step-timeout` still end it.

While the main thread is inside a foreign call (fmi2DoStep through ctypes, or waiting on the FMU
process of `--isolate-fmus`), Python's signal handlers cannot run: CPython only sets a flag that the
main thread would look at when it next runs Python code. Two things still work, because ctypes
releases the GIL during the call: a C-level signal handler writes the signal number to the file of
`signal.set_wakeup_fd`, and another thread can run. `Watchdog` is that thread. It wakes on a stop
signal (or every step-timeout/4 with a timeout), looks at the main thread's stack
(`sys._current_frames`) and, if the main thread has stayed in the same FMU call for the grace time
after a signal (0.3 s; at once on a second signal) or for the step timeout, it finalizes the log
itself (under `RunLog.lock`: the main thread is between a tick's writes, so the log ends at a tick
boundary), says in one line which FMU hangs in which call, kills the FMU process if any, and ends
the process (`os._exit`: the main thread can never be got back): 128 + signal, or 1 for a timeout.

The thread costs nothing per tick: it sleeps in select() and reads only the tick counter.
"""

from __future__ import annotations

import os
import select
import signal
import sys
import threading
import time

from cosim.run.signals import NAMES, STOP_SIGNALS

GRACE_S = 0.3   # a healthy tick returns from any FMU call within microseconds


def _fmu_call_codes() -> dict:
    """{code object: method name} of every method that calls into an FMU (in-process or isolated)."""
    from cosim.fmu.compiled import StepGroup
    from cosim.fmu.instance import FmuInstance
    from cosim.fmu.isolated import IsolatedFmu

    codes = {}
    for cls in (FmuInstance, IsolatedFmu, StepGroup):
        for name, f in vars(cls).items():
            code = getattr(f, "__code__", None)
            if code is not None and not name.startswith("__"):
                codes[code] = name
    return codes


class Watchdog:
    """Started by `Simulation.run` in the main thread; `stop()` at the end of the run."""

    def __init__(self, sim, step_timeout: float | None = None):
        self.sim, self.step_timeout = sim, step_timeout
        self._thread = None

    def start(self) -> Watchdog:
        if threading.current_thread() is not threading.main_thread():
            return self   # a run in another thread: its signals are the main thread's business
        self._codes = _fmu_call_codes()
        self._main = threading.main_thread().ident
        self._sig_r, self._sig_w = os.pipe()
        self._stop_r, self._stop_w = os.pipe()
        for fd in (self._sig_r, self._sig_w, self._stop_w):
            os.set_blocking(fd, False)
        try:
            self._previous_fd = signal.set_wakeup_fd(self._sig_w, warn_on_full_buffer=False)
        except ValueError:
            self._close_fds()
            return self
        self._thread = threading.Thread(target=self._watch, name="cosim-watchdog", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        if self._thread is None:
            return
        thread, self._thread = self._thread, None
        signal.set_wakeup_fd(self._previous_fd)
        try:
            os.write(self._stop_w, b"x")
        except OSError:
            pass
        thread.join(timeout=1.0)
        self._close_fds()

    def _close_fds(self) -> None:
        for fd in (self._sig_r, self._sig_w, self._stop_r, self._stop_w):
            try:
                os.close(fd)
            except OSError:
                pass

    # ------------------------------------------------------------------ the thread
    def _watch(self) -> None:
        signals: list[int] = []
        seen, since = None, 0.0
        while True:
            if signals:
                poll = 0.05
            elif self.step_timeout:
                poll = min(max(self.step_timeout / 4, 0.005), 0.25)
            else:
                poll = None
            ready, _, _ = select.select([self._sig_r, self._stop_r], [], [], poll)
            if self._stop_r in ready:
                return
            if self._sig_r in ready:
                try:
                    data = os.read(self._sig_r, 64)
                except OSError:
                    data = b""
                self._forward(data)
                new = [b for b in data if b in STOP_SIGNALS]
                if new and not signals:
                    seen = None   # the grace time counts from the first signal
                signals += new
            call = self._current_call()
            now = time.monotonic()
            if call is None:
                seen = None
                continue
            if call[0] != seen:   # a new call: healthy ones never show twice
                seen, since = call[0], now
                continue
            stuck = now - since
            if signals and (stuck >= GRACE_S or len(signals) >= 2):
                self._end(call[1], signals[0], None)
            elif self.step_timeout and stuck >= self.step_timeout:
                self._end(call[1], None, stuck)

    def _forward(self, data: bytes) -> None:
        """Another user of the wakeup fd (an asyncio loop in the main thread) still gets its bytes."""
        if data and self._previous_fd not in (-1, None):
            try:
                os.write(self._previous_fd, data)
            except OSError:
                pass

    def _current_call(self):
        """(key, frame) of the FMU call the main thread is in, or None. The key changes with every
        call (tick, method, position), so the same key over time means the same call."""
        frame = sys._current_frames().get(self._main)
        k = getattr(self.sim, "k", -1)
        while frame is not None:
            name = self._codes.get(frame.f_code)
            if name is not None:
                progress = getattr(frame.f_locals.get("self"), "progress", None)
                if progress is None:
                    return (k, frame.f_code, frame.f_lasti, id(frame)), frame
                at = progress()   # a compiled group: which of its FMI calls, if any
                return None if at is None else ((k, frame.f_code, id(frame), at), frame)
            frame = frame.f_back
        return None

    def _end(self, frame, signum: int | None, stuck: float | None) -> None:
        """Finalize the log, one line, kill the FMU process, end this process."""
        sim = self.sim
        where = _describe(frame)
        t = getattr(sim, "k", 0) * 1e-3
        if signum is not None:
            name = NAMES.get(signum, f"signal {signum}")
            reason = f"interrupted ({name}) while {where} did not return"
            head, code = f"cosim: interrupted by {name} at {t:.3f} s", 128 + signum
        else:
            reason = f"{where} did not return within {self.step_timeout:g} s (--step-timeout)"
            head, code = f"cosim: error: run stopped at {t:.3f} s", 1
        tail = ""
        rl = getattr(sim, "run_log", None)
        if rl is not None and getattr(rl, "log", None) is not None and rl.lock.acquire(timeout=2.0):
            if not rl.closed:   # never released: the main thread must not write after this
                try:
                    error = rl.close_locked(f"run end at {t:.3f} s: {reason}", reason)
                except BaseException as exc:  # noqa: BLE001 - the process ends either way
                    error = f"{reason}; log: {exc}"
                if error and error != reason:
                    reason = error   # the log's own trouble (a full disk) and what it kept
                elif rl.log.finalized:
                    tail = f"; log finalized: {rl.written}"
        net = getattr(getattr(sim, "context", None), "network", None)
        for f in (net.instances() if net is not None else ()):
            kill = getattr(f, "kill", None)
            if kill:
                kill()
        try:
            sys.stdout.flush()
        except (OSError, ValueError):
            pass
        if signum is not None and reason.startswith("interrupted ("):
            line = f"{head} while {where} did not return{tail}"   # the head says the signal
        else:
            line = f"{head}: {reason}{tail}"
        try:
            os.write(2, f"{line}\n".encode("utf-8", "replace"))
        except OSError:
            pass
        os._exit(code)


def _describe(frame) -> str:
    """"plant (TurtlePlant) in fmi2DoStep(t=0.123 s, h=0.001 s)" from the frame of the FMU call."""
    try:
        loc = frame.f_locals
        inst = loc.get("self")
        describe = getattr(inst, "describe_wait", None)
        if describe is not None:
            return describe(frame.f_code.co_name, loc)
        call = _CALLS.get(frame.f_code.co_name, frame.f_code.co_name)
        if frame.f_code.co_name in ("do_step", "step_with"):   # step_with's own frame: its doStep
            # (its set and get are frames of their own)
            call = f"fmi2DoStep(t={loc.get('t', float('nan')):.3f} s, h={loc.get('h', float('nan')):g} s)"
        return f"{inst.name} ({inst.model_identifier}) in {call}"
    except Exception:  # noqa: BLE001 - a line without details beats no line
        return "an FMU"


_CALLS = {"get": "fmi2GetReal", "get_into": "fmi2GetReal", "set": "fmi2SetReal", "enter_initialization": "fmi2EnterInitializationMode",
          "exit_initialization": "fmi2ExitInitializationMode", "terminate": "fmi2Terminate",
          "free": "fmi2FreeInstance", "reset": "fmi2Reset", "get_state": "fmi2GetFMUstate",
          "set_state": "fmi2SetFMUstate", "__init__": "fmi2Instantiate"}
