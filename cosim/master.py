"""The co-simulation master: builds the system of blocks a scenario asks for (cosim/system/table.py:
the FMUs, the sensors, the estimators, the report's motion software), runs it at 1 kHz on integer
time, and hands every tick to its observers (the MCAP log, the summary, a user callback), after the
manipulators (the scenario's events) have acted on the run's inputs.

    tick k (t_k = k * 1 ms):  events -> plant outputs at t_k -> software blocks in table order ->
                              observers -> FMUs stepped t_k -> t_k+1 (motors, then plant)

Every FMI status is checked by `cosim.fmu`; signals act only between ticks (`cosim.run.interrupts`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from cosim import __version__
from cosim.errors import CosimError
from cosim.run.interrupts import DeferredInterrupts
from cosim.run.manipulators import Manipulators, RunInputs
from cosim.logging.run_log import RunLog
from cosim.config.scenario import Scenario, scenario_file
from cosim.run.summary import Summary, SummaryObserver
from cosim.system.fmu_blocks import PLANT_OUTPUTS

TICK_NS = 1_000_000
TS = 1e-3

__all__ = ["Simulation", "Summary", "TickState", "run_scenario", "TICK_NS", "TS"]


@dataclass
class TickState:
    """What the loop computed at one tick; handed to the per-tick callback of `run()`."""
    k: int
    t_ns: int
    plant: dict[str, float]
    estimate: object
    planner: object
    a_ref: tuple[float, float, float]
    U: list[float]
    log: dict[str, dict] = field(default_factory=dict)


class Simulation:
    """One run of a scenario. Build it, then `run()`; or drive it yourself with `start()`, `step()`
    and `finish()` (what `run()` does), e.g. to change `inputs` from a script between ticks. Ctrl-C,
    SIGTERM and SIGHUP act only between ticks (cosim.run.interrupts), also in a loop of your own.
    allow_unphysical: run values outside the physical ranges of cosim/config/plausibility.py.
    A hanging FMU (cosim/run/watchdog.py): a stop signal, or a call longer than step_timeout (s),
    finalizes the log, prints one line and ends the process. isolate_fmus: the FMUs run in a
    process of their own (cosim/fmu/isolated.py), so that one that crashes ends the run, not the
    process."""

    def __init__(self, scenario: Scenario, log_path: str | Path | None = None,
                 fmu_paths: dict[str, Path] | None = None, validate_log: bool = False,
                 allow_unphysical: bool = False, step_timeout: float | None = None,
                 isolate_fmus: bool = False):
        from cosim.fmu.build import file_sha256, fmu_hashes
        from cosim.system.build import build_system
        from cosim.system.fmu_blocks import KINDS, run_fmus

        self.scenario = sc = scenario
        self.allow_unphysical = bool(allow_unphysical)
        if not self.allow_unphysical:  # values no robot like the Turtle has (cosim/config/plausibility.py)
            from cosim.config.plausibility import check as check_plausible

            check_plausible(sc)
        self.log_path = Path(log_path) if log_path else None
        self.validate_log = validate_log
        self.fmu_paths = run_fmus(sc, fmu_paths)   # the build, or the scenario's [fmus] (checked)
        # The log target: checked now (never an input file; another run writing it: refused before
        # any work), locked and opened in start().
        self.run_log = RunLog(self.log_path, [scenario_file(sc), *self.fmu_paths.values()]) if self.log_path else None
        self._interrupts = DeferredInterrupts()
        self.fmu_hashes = fmu_hashes()
        for kind in sc.section("fmus"):   # a user's FMU: its file's checksum, not our sources' digest
            self.fmu_hashes[KINDS[kind]] = f"file sha256 {file_sha256(self.fmu_paths[KINDS[kind]])}"
        self.rng = np.random.default_rng(sc.seed)
        self.n_ticks = round(sc.duration_s * 1e9) // TICK_NS
        run_inputs = RunInputs()
        try:
            self.context, self.system = build_system(sc, self.fmu_paths, run_inputs, self.rng, TS,
                                                     logged=self.log_path is not None)
        except ValueError as exc:  # the blocks' own checks name the field; make them user errors
            raise CosimError(str(exc)) from None
        self.blocks = self.system.blocks
        self.inputs.target = (*self.context.robot.pose0, 0.0, 0.0)
        #: the estimate the log's robot_estimate frame and the callback's TickState show
        self.estimate_block = self.blocks.get("estimator") or self.blocks["fused"]
        self.manipulators = Manipulators(sc.events)
        self.context.fmu_network().isolate = bool(isolate_fmus)
        from cosim.run.watchdog import Watchdog

        self._watchdog = Watchdog(self, step_timeout)
        self.plant_params = self.context.plant_params
        self.motor_params = self.context.motor_params

    @property
    def inputs(self) -> RunInputs:
        """The run's inputs (goal, surface, push, imposed error): the scenario's events change them,
        and so may a script between ticks, in place or by assigning a new `RunInputs`."""
        return self.blocks["inputs"].run_inputs

    @inputs.setter
    def inputs(self, value: RunInputs) -> None:
        if not isinstance(value, RunInputs):
            raise CosimError(f"inputs: expected a cosim.run.manipulators.RunInputs, got {type(value).__name__}")
        self.blocks["inputs"].run_inputs = self.context.run_inputs = value

    # The FMU instances (e.g. for tests that check they are freed), the wheel method's state.
    plant = property(lambda self: self.context.network.plant)
    motors = property(lambda self: self.context.network.motors)
    wheel_tc = property(lambda self: getattr(self.blocks.get("wheel_traction"), "tc", None))

    def metadata(self) -> dict[str, dict[str, str]]:
        """The log's metadata records: scenario, run, parameters, FMU hashes, calibration."""
        return self.context.metadata(__version__, TS, self.fmu_hashes, self.allow_unphysical)

    # ------------------------------------------------------------------ start
    def start(self) -> None:
        """Instantiate and initialize the FMUs, open the log. On failure nothing is left allocated.
        A Simulation runs once: its sensors, estimator and motion stack carry the run's state."""
        if getattr(self, "_started", False):
            raise CosimError("Simulation: already run; build a new Simulation for another run")
        self._started = True
        self.log = None
        # Signals wait for the end of the start-up and of each tick (cosim.run.interrupts): a Ctrl-C never
        # lands inside the log writer, so every finalized log's statistics, index and content agree.
        intr = self._interrupts.install()
        intr.critical = True
        self._watchdog.start()
        try:
            self._start()
        except BaseException:
            self._watchdog.stop()
            self.context.network.free()
            try:
                if self.run_log is not None:
                    self.run_log.abort()
            finally:
                intr.restore()
            raise
        from cosim.run import signals

        try:
            intr.check()
            lost = signals.swallowed()   # a Ctrl-C before the start that library code caught
            if lost is not None:
                raise signals.Interrupted(lost)
        except KeyboardInterrupt as exc:   # the log's last event: "run end at T s: interrupted (SIGINT)"
            from cosim.run.signals import Interrupted

            summary = self.finish(f"interrupted ({exc})" if str(exc) else "interrupted")
            raise Interrupted(_signum(exc), summary) from None

    def _start(self) -> None:
        net = self.context.network
        net.instantiate()
        net.initialize()
        self.k = 0
        self.summary_observer = SummaryObserver(self.blocks)
        self.observers = [self.summary_observer]
        from cosim.jit import preload

        preload()   # the compiled cores' machine code from the cache, before the timed loop
        self._wall0 = time.perf_counter()
        if self.run_log is not None:
            self.run_log.open(self.metadata(), self.system, self.estimate_block, self.validate_log,
                              f"run start: {self.scenario.name}, seed {self.scenario.seed}")
            self.log = self.run_log.log
            self.observers.append(self.run_log)

    # ------------------------------------------------------------------ one tick
    def step(self, on_tick: Callable[[TickState], None] | None = None) -> TickState | None:
        """One 1 ms tick: events -> plant outputs at t_k -> blocks -> observers -> FMUs to t_k+1."""
        k, t_ns = self.k, self.k * TICK_NS
        self._interrupts.critical = True
        for text in self.manipulators.apply_due(t_ns, self.inputs):
            if self.log:
                self.run_log.event(t_ns, text)
        plant = self.blocks["plant"]
        plant.read()
        self.system.tick(t_ns)
        for obs in self.observers:
            obs.observe(t_ns)
        state = None
        if on_tick:   # built only for a callback: the dict of 27 outputs costs ~3 us a tick
            b = self.blocks
            state = TickState(k, t_ns, dict(zip(PLANT_OUTPUTS, plant.out)), self.estimate_block.estimate,
                              b["planner"].out, b["drift"].a_ref, b["controller"].U)
            on_tick(state)
        self.system.communicate(t_ns)
        self.k += 1
        self._interrupts.check()   # a signal that came during the tick acts now, between ticks
        return state

    def finish(self, error: str | None = None) -> Summary:
        """End the run: finalize the log and move it onto its target (also after an error or an
        interrupt; the log's last /events message says why it ended), free the FMUs. A further
        Ctrl-C waits until the log is finalized. If the log cannot be written or finalized (a full
        disk), the summary's error says so and how much it kept."""
        intr = self._interrupts
        intr.critical = True   # a further Ctrl-C waits until the log is finalized
        try:
            summary = self._finish(error)
        finally:
            self._watchdog.stop()
            intr.restore()
        try:
            intr.check()
        except KeyboardInterrupt as exc:   # a signal during the finalization acts now, with the summary
            from cosim.run.signals import Interrupted

            raise Interrupted(_signum(exc), summary) from None
        return summary

    def _finish(self, error: str | None) -> Summary:
        wall = time.perf_counter() - self._wall0
        tx, ty = self.inputs.target[0], self.inputs.target[1]
        net = self.context.network
        try:
            out = net.plant.get(net.vr_plant_out)
            final_err = math.hypot(out[0] - tx, out[1] - ty)
        except Exception:  # noqa: BLE001 - the plant may be the reason we stop
            final_err = float("nan")
        try:
            if self.log:
                end = f"run end at {self.k * TS:.3f} s" + (f": {error}" if error else "")
                error = self.run_log.close(end, error)
        finally:
            net.free()
        so = self.summary_observer
        q = so.quality
        return Summary(self.scenario.name, self.scenario.seed, self.k * TS, wall,
                       None if so.t_target is None else so.t_target * 1e-9, final_err,
                       so.peak_slip, so.min_safety_factor, self.k >= self.n_ticks and error is None,
                       str(self.run_log.written) if self.log_path else None, error,
                       q.overshoot_m, q.max_lateral_m, q.heading_excursion_rad, q.peak_slip, q.given_back_m,
                       q.longest_spin_s)

    def run(self, on_tick: Callable[[TickState], None] | None = None,
            progress: Callable[[int, int], None] | None = None,
            on_start: Callable[[Simulation], None] | None = None) -> Summary:
        """Run the whole scenario. A CosimError (e.g. an FMU error, a full disk) ends the run early
        with a finalized log; the error is in the summary. SIGINT (Ctrl-C), SIGTERM and SIGHUP stop
        the run between two ticks (cosim.run.interrupts): the log keeps every tick up to the stop, is
        finalized, and `cosim.run.signals.Interrupted` (a KeyboardInterrupt carrying the signal and the
        summary) is raised. Any other exception (from on_tick, say) finalizes the log and is re-raised.
        on_start(sim): called once the run has started (the log open), before the first tick (the
        live view starts its server there); signals act at once during it."""
        from cosim.run.signals import Interrupted

        self.start()
        error = None
        try:
            if on_start:
                on_start(self)
                self._wall0 = time.perf_counter()   # waiting for a viewer is not run time
            n = self.n_ticks
            every = max(1, n // 100)
            for _ in range(n):
                self.step(on_tick)
                if progress and self.k % every == 0:
                    progress(self.k, n)
        except CosimError as exc:
            error = str(exc)
        except KeyboardInterrupt as exc:   # the log's last event: "run end at T s: interrupted (SIGINT)"
            # kept for the caller (the CLI prints it) and carried by the Interrupted
            self.summary = summary = self.finish(f"interrupted ({exc})" if str(exc) else "interrupted")
            raise Interrupted(_signum(exc), summary) from None
        except BaseException as exc:
            self.finish(f"{type(exc).__name__}: {exc}")
            raise
        return self.finish(error)


def _signum(exc: KeyboardInterrupt) -> int:
    """The signal a KeyboardInterrupt stands for: its own, the name cosim.run.interrupts gives it, or
    SIGINT (a plain Ctrl-C or a KeyboardInterrupt raised by a callback)."""
    import signal

    if getattr(exc, "signum", None):
        return int(exc.signum)
    try:
        return int(signal.Signals[str(exc)])
    except KeyError:
        return int(signal.SIGINT)


def run_scenario(scenario: Scenario, log_path: str | Path | None = None, **kw) -> Summary:
    """Convenience: build a Simulation and run it."""
    return Simulation(scenario, log_path, **kw).run()
