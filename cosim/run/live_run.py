"""A run served live and paced to wall-clock time (`cosim run --live [--speed S] [--wait]`), usable
from a script too:

    live = LiveRun(port=8765, speed=1.0, wait=False)   # binds the port now (busy: CosimError)
    try:
        summary = sim.run(on_tick=live, on_start=live.on_start)
    finally:
        live.close()
"""

from __future__ import annotations

import sys
import time


class LiveRun:
    """`cosim run --live`: serve the run's log over the Foxglove WebSocket protocol (cosim.run.live: the SDK's server
    behind a relay for both subprotocols) from before the first tick, and pace the loop to wall-clock
    time times `speed`. The port is bound at construction, before anything is built. With `wait`, the
    run starts when the first client subscribes. The pacing sleeps in short slices that a stop signal
    cuts short, so Ctrl-C and SIGTERM act within a few ms at any speed (even 1e-9)."""

    SLICE_S = 0.01

    def __init__(self, port: int, speed: float, wait: bool):
        from cosim.run.live import LiveServer

        self.server = LiveServer(port=port)   # a busy port: one line, exit 2, nothing built
        self.speed, self.wait = speed, wait
        self.sim = None
        self.t0 = None

    def on_start(self, sim) -> None:
        """After the log is opened, before the first tick: every channel advertised, the server on."""
        self.sim = sim
        log = sim.log
        log.declare(sim.run_log.topics())
        log.serve(live=self.server)
        from cosim.logging.layout import LAYOUT_FILES, for_topics

        try:
            layout = LAYOUT_FILES[for_topics(sim.run_log.topics())]
            layout = f"; layout {layout.relative_to(layout.parent.parent)}"
        except ValueError:
            layout = ""
        print(f"cosim run: live on ws://127.0.0.1:{self.server.port} (Foxglove or Lichtblick: Open "
              f"connection > Foxglove WebSocket{layout}), {self.speed:g}x real time",
              file=sys.stderr, flush=True)
        if self.wait:
            print("cosim run: waiting for a client to subscribe (--wait); Ctrl-C to stop",
                  file=sys.stderr, flush=True)
            self.server.wait_for_subscriber()
        self.t0 = time.perf_counter()

    def close(self) -> None:
        self.server.stop(flush_s=0.0)

    def __call__(self, state) -> None:
        if state.k % 10 == 0:  # pace every 10 ms of simulated time
            intr = self.sim._interrupts
            end = self.t0 + state.t_ns * 1e-9 / self.speed
            while intr.pending is None:
                ahead = end - time.perf_counter()
                if ahead <= 0:
                    break
                time.sleep(min(ahead, self.SLICE_S))
