"""The MCAP log of a run, as an observer of the master: the target file (`OutputFile`: one writer,
atomic rename), the writer (`McapLog`), each tick's messages from the blocks' declarations
(`System.messages`), the frames world->robot (truth) and world->robot_estimate, the scene, the
events; and the end of the run: a last event saying why it ended, the finalization, the rename."""

from __future__ import annotations

import os
import threading
from functools import partial
from pathlib import Path

from cosim.errors import CosimError
from cosim.run.output import OutputFile


class RunLog:
    """`probe()` at construction of the run (refused before any work if another run writes the
    target), `open()` at its start, `observe()` every tick, `close()` at its end."""

    def __init__(self, path: Path, inputs: list):
        self.path = path
        self.output = OutputFile(path, inputs)   # never an input file, never a directory
        self.output.probe()
        self.log = None
        #: the file the run left: the target, or the partial log kept when nothing was finalized
        self.written = path
        #: held while a tick's messages or the end are written: the watchdog (cosim/run/watchdog.py)
        #: finalizes the log from its own thread while the main thread hangs inside an FMU, never
        #: in the middle of a tick's writes
        self.lock = threading.Lock()
        self.closed = False

    def open(self, metadata: dict, system, estimate_block, validate: bool, start_text: str) -> None:
        from cosim.logging import foxglove
        from cosim.logging.writer import EPOCH_NS, SCENE_PERIOD_NS, McapLog

        path = self.output.open()   # refuses a second writer on the same target
        self.log = McapLog(path, metadata, validate=validate, **_log_options())
        self.log.write_event(0, "info", start_text)
        b = system.blocks
        self._system = system
        self.messages = system.messages
        self.plant, self.inputs = b["plant"], b["inputs"]
        self.estimator = estimate_block
        L = self.log
        # The per-tick writer: each topic's payload encoded and logged at once, no per-message call of
        # McapLog's Python (a validating log, for the tests, goes message by message through write()).
        self._fast = not validate
        if self._fast:
            import orjson

            from cosim.logging.writer import _DUMPS_OPTIONS

            sinks = {topic: L.raw_sink(topic) for topic in system.topic_sources()}
            self._write_tick = system.log_writer(sinks, partial(orjson.dumps, option=_DUMPS_OPTIONS), L.write)
            self._tf = None   # registered at its first message, as write_tf would (the channels' order)
            self._tf_bytes = foxglove.frame_transform_bytes
            self._tf_robot = foxglove.frames_header("world", "robot")
            self._tf_estimate = foxglove.frames_header("world", "robot_estimate")
        self._epoch, self._scene_period = EPOCH_NS, SCENE_PERIOD_NS
        self._scene_t: int | None = None   # the last /scene check: time and target (x, y, phi, ...)
        self._scene_target = None

    def _unencodable(self, t_ns: int, exc: TypeError):
        """The tick's writer failed to encode: the topic named by encoding each message as
        McapLog.write does (which raises the CosimError), else the writer's own error."""
        from cosim.logging.writer import encode_payload

        for topic, msg in self.messages(t_ns):
            encode_payload(topic, msg)
        raise exc

    def topics(self) -> list[str]:
        """Every topic this run logs (the blocks' declarations, the frames, the scene, the events)."""
        seen = {}
        for blk in self._system.blocks.values():
            for topic in (*type(blk).topics, *type(blk).extra_topics):
                seen[topic] = None
        return [*seen, "/tf", "/scene", "/events"]

    def event(self, t_ns: int, text: str) -> None:
        with self.lock:
            self.log.write_event(t_ns, "info", text)

    def observe(self, t_ns: int) -> None:
        with self.lock:
            self._observe(t_ns)

    def _observe(self, t_ns: int) -> None:
        L = self.log
        p, est = self.plant, self.estimator.estimate
        if self._fast:
            L.advance(t_ns)
            T = self._epoch + t_ns
            try:
                self._write_tick(t_ns, T)
            except TypeError as exc:   # orjson's JSONEncodeError: name the topic, as McapLog.write does
                self._unencodable(t_ns, exc)
            tf, tf_bytes = self._tf or self._tf_sink(), self._tf_bytes   # the SDK's encoding, as bytes
            tf(tf_bytes(T, self._tf_robot, p.x, p.y, p.phi), T)
            tf(tf_bytes(T, self._tf_estimate, est.x, est.y, est.phi), T)
        else:
            for topic, msg in self.messages(t_ns):
                L.write(topic, t_ns, msg)
            L.write_tf(t_ns, "world", "robot", p.x, p.y, p.phi)
            L.write_tf(t_ns, "world", "robot_estimate", est.x, est.y, est.phi)
        target = self.inputs.target
        # /scene at 10 Hz and when the target changes: asked of write_scene only then
        if (self._scene_t is None or t_ns - self._scene_t >= self._scene_period
                or target != self._scene_target):
            tx, ty, tphi, _, _ = target
            L.write_scene(t_ns, (tx, ty, tphi))
            self._scene_t, self._scene_target = L._last_scene_ns, tuple(target)
        L.check()   # a write that failed in this tick (a full disk) stops the run here

    def _tf_sink(self):
        self._tf = self.log.raw_sink("/tf")
        return self._tf

    def abort(self) -> None:
        """The run did not start: close what was opened, remove the partial file."""
        try:
            if self.log is not None:
                self.log.close()
        finally:
            self.output.abort()

    def close(self, end_text: str, error: str | None) -> str | None:
        """The last event (`end_text`), finalize the log, move it onto its target; returns the run's
        error, with the log's own (a full disk: what fit is finalized, or the partial file kept). A
        log that could not be finalized stays as the partial file, for `cosim recover`, and the
        target is left untouched."""
        with self.lock:
            return self.close_locked(end_text, error)

    def close_locked(self, end_text: str, error: str | None) -> str | None:
        """`close` for a caller that holds `lock` (the watchdog)."""
        self.closed = True
        out, log = self.output, self.log
        try:
            if log is not None:
                try:
                    if not log.closed:
                        log.write_event(log.last_time_ns, "info" if error is None else "error", end_text)
                    log.close()
                except CosimError as exc:   # a full disk: its message says what was finalized
                    error = str(exc) if error is None or error.startswith("log:") else f"{error}; {exc}"
                if not log.finalized:
                    if out.locked:
                        kept = self.written = out.abandon()   # not finalized: kept for recovery
                        error = (f"{error or 'log: not finalized'}; {self.path} left as it was, the "
                                 f"partial log is kept: cosim recover {kept}")
                else:
                    out.commit()        # finalized, also with what fit on a full disk
                    if error:           # name the file the user will find
                        error = error.replace(str(out.partial), str(self.path))
        except BaseException:
            # Not finalized or not moved: the partial file stays for recovery.
            if out.locked:
                out.abandon()
            raise
        return error


def _log_options() -> dict:
    """McapLog options from the environment: COSIM_MCAP_CHUNK_SIZE (bytes, uncompressed) makes chunks
    smaller, e.g. for tests that must interrupt a run while a chunk is being written."""
    text = os.environ.get("COSIM_MCAP_CHUNK_SIZE")
    if not text:
        return {}
    if not text.isascii() or not text.isdigit() or not 1024 <= int(text) <= 1 << 30:
        raise CosimError(f"COSIM_MCAP_CHUNK_SIZE: expected a number of bytes in [1024, 2**30], got {text!r}")
    return {"chunk_size": int(text)}
