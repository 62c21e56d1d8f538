"""`cosim run SCENARIO` and `cosim scenarios`."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from cosim.cli.scenario_args import add_options, scenario_from_args, simulation
from cosim.errors import CosimError
from cosim.run.live_run import LiveRun
from cosim.run.output import default_log_path


PROGRESS_MIN_S = 2.0  # runs at least this long (simulated) show a progress line on a terminal


def _clock(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    return f"{seconds // 60}:{seconds % 60:02d}"


def _progress(stream):
    """A one-line progress bar with elapsed time, ETA and speed (x real time); `show.done()` ends the
    line (the master reports at most every 1 %, so the last report may come before the end, or never,
    if the run stops early)."""
    state = {"open": False, "t0": time.perf_counter()}

    def show(k: int, n: int) -> None:
        frac = k / n
        elapsed = time.perf_counter() - state["t0"]
        speed = (k / 1000) / elapsed if elapsed > 0 else 0.0
        eta = (n - k) / 1000 / speed if speed > 0 else 0.0
        bar = "#" * int(30 * frac)
        stream.write(f"\r  [{bar:<30}] {100 * frac:5.1f} %  {k / 1000:.2f} / {n / 1000:.2f} s  "
                     f"elapsed {_clock(elapsed)}  ETA {_clock(eta)}  {speed:.1f}x ")
        state["open"] = True
        stream.flush()

    def done() -> None:
        if state["open"]:
            stream.write("\n")
            stream.flush()
            state["open"] = False

    show.done = done
    return show


def _positive_number(name: str, text: str, low: float, high: float) -> float:
    try:
        value = float(text)
    except ValueError:
        raise CosimError(f"{name}: expected a number, got {text!r}") from None
    if not low < value <= high:
        raise CosimError(f"{name}: must be in ({low:g}, {high:g}], got {text!r}")
    return value


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise CosimError(f"--port: expected an integer 0..65535, got {text!r}") from None
    if not 0 <= port <= 65535:
        raise CosimError(f"--port: expected an integer 0..65535, got {text!r}")
    return port


def cmd_run(args) -> int:
    sc = scenario_from_args(args)
    speed = _positive_number("--speed", args.speed, 0.0, 1000.0) if args.speed is not None else 1.0
    port = _port(args.port) if args.port is not None else 8765
    if (args.speed is not None or args.port is not None) and not args.live:
        raise CosimError("--speed and --port go with --live")
    if args.wait and not args.live:
        raise CosimError("--wait goes with --live")
    # --live: the port is bound now, before anything is built (a busy port: one line, nothing on disk)
    live = LiveRun(port, speed, args.wait) if args.live else None
    # The default name comes from the scenario's name, sanitized so that it stays in logs/.
    out = Path(args.out) if args.out else default_log_path(sc.name)
    timeout = (_positive_number("--step-timeout", args.step_timeout, 0.0, 86400.0)
               if args.step_timeout is not None else None)
    try:
        sim = simulation(sc, out, args.allow_unphysical, step_timeout=timeout, isolate_fmus=args.isolate_fmus)
    except BaseException:
        if live:
            live.close()
        raise
    show = args.progress or (sc.duration_s >= PROGRESS_MIN_S and sys.stderr.isatty())
    progress = _progress(sys.stderr) if show and not args.quiet else None
    interrupted = None
    try:
        summary = sim.run(on_tick=live, progress=progress, on_start=live.on_start if live else None)
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM: the log is finalized; print what ran
        interrupted = exc
        summary = getattr(sim, "summary", None)
    finally:
        if progress:
            progress.done()
        if live:
            live.close()
    if summary is not None:
        if args.json:
            print(json.dumps(summary.as_dict(sc.description), indent=2))
        else:
            print(f"cosim run: {sc.name} - {sc.description}")
            print(summary.table())
    if interrupted is not None:
        raise interrupted
    if summary.error:
        # The run failed (an FMU error, a full disk): one line, exit 1 (cosim.cli); the summary of
        # what ran and the finalized log are there.
        from cosim.cli import _error

        print(_error(f"run stopped at {summary.sim_time_s:.3f} s: {summary.error}"), file=sys.stderr)
        return 1
    return 0


def cmd_scenarios(args) -> int:
    from cosim.config import scenario as scn

    names = scn.builtin_names()
    width = max(len(n) for n in names)
    for n in names:
        sc = scn.load(n)
        print(f"  {n:<{width}}  {sc.duration_s:4.1f} s  {sc.description}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("run", help="run a scenario and write its MCAP log",
                       description="Run a built-in scenario (by name) or a TOML file, write the MCAP log, "
                                   "print a summary table. Exit 0 done, 1 run failed (FMU error), 2 bad "
                                   "input, 130 Ctrl-C, 143 SIGTERM (the log is finalized in every case).")
    p.add_argument("scenario", help="built-in name (see `cosim scenarios`) or path to a .toml file")
    p.add_argument("--out", help="MCAP log to write (default logs/NAME.mcap)")
    p.add_argument("--seed", help="override the scenario's seed (a non-negative integer)")
    p.add_argument("--duration", help="override the simulated duration (s)")
    add_options(p)
    p.add_argument("--live", action="store_true",
                   help="also serve the run live over the Foxglove WebSocket protocol, paced to wall-clock "
                        "time (Foxglove: Open connection > Foxglove WebSocket > ws://127.0.0.1:PORT)")
    p.add_argument("--port", help="with --live: the port on 127.0.0.1 (default 8765; 0 picks a free one)")
    p.add_argument("--speed", help="with --live: simulated seconds per wall-clock second (default 1)")
    p.add_argument("--wait", action="store_true",
                   help="with --live: start the run when the first client subscribes (see it from t = 0)")
    p.add_argument("--step-timeout", metavar="S",
                   help="end the run (exit 1, log finalized) when one FMU call takes longer than S seconds")
    p.add_argument("--isolate-fmus", action="store_true",
                   help="run the FMUs in a process of their own: an FMU that crashes ends the run with one "
                        "line and a finalized log (exit 1) instead of ending cosim; slower")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--progress", action="store_true", help="show the progress line even without a terminal")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=cmd_run)
    q = sub.add_parser("scenarios", help="list the built-in scenarios")
    q.set_defaults(func=cmd_scenarios)
