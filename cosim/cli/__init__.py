"""The `cosim` command (the package of the command-line modules; the core imports nothing from it).
Each subcommand lives in its own module here, which provides
`register(subparsers)` adding a parser whose `func(args) -> int` does the work.

Exit codes: 0 done; 2 bad input (a CosimError: one line `cosim: error: ...` naming the field);
1 the run failed (a RunError: an FMU error, a full disk; the log is finalized with what it kept);
128 + signal for a stop signal: 130 Ctrl-C (SIGINT), 143 SIGTERM, 129 SIGHUP (`cosim.run.signals`).
No traceback reaches the user.
"""

from __future__ import annotations

# Stop signals first, before any heavy import: Ctrl-C during start-up gives the one-line message.
import sys

from cosim.run import signals as _signals

# the process's entry point: the `cosim` script, or `python -m cosim.cli` (argv[0] is "-m" while the
# package is located and imported)
if sys.argv[0] in ("-m",) or sys.argv[0].rsplit("/", 1)[-1] == "cosim":
    # handlers in place at once, but only recording until main() is inside its try (a signal during
    # the imports below would otherwise raise outside it, with a traceback)
    _signals.inherit()   # a signal the process was started ignoring (nohup: SIGHUP) stays ignored
    _signals.install(defer=True)

import argparse  # noqa: E402
import importlib  # noqa: E402
import os  # noqa: E402

from cosim import __version__  # noqa: E402
from cosim.errors import CosimError, RunError  # noqa: E402

# Modules that register a subcommand, in the order --help lists them.
COMMAND_MODULES = [
    "cosim.cli.build_fmus",
    "cosim.cli.info",
    "cosim.cli.recover",
    "cosim.cli.layout",
    "cosim.cli.run",
    "cosim.cli.plot",
    "cosim.cli.report_figures",
    "cosim.cli.compare",
    "cosim.cli.bound",
    "cosim.cli.sweep",
    "cosim.cli.export_ssp",
    "cosim.cli.system",
    "cosim.cli.config",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cosim",
        description="Co-simulation of the Turtle omniwheel robot (FMI plant + report's motion software).",
    )
    parser.add_argument("-V", "--version", action="version", version=f"turtle-cosim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


_CONTROL = {c: f"\\x{c:02x}" for c in (*range(0x20), 0x7F) if c != 0x0A}


def _error(exc: BaseException) -> str:
    """`cosim: error: ...` on one line: a name or value from the input may hold control characters
    (a TOML key "\r"), which are escaped; only a compiler's output (build-fmus) keeps its lines."""
    text = str(exc).translate(_CONTROL)
    if "build-fmus:" not in text.split("\n", 1)[0]:
        text = text.replace("\n", "\\n")
    return f"cosim: error: {text}"


def _say(text: str) -> None:
    """One line on stderr; a closed terminal (SIGHUP, ssh gone) must not turn it into a traceback."""
    try:
        print(text, file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass


def main(argv: list[str] | None = None) -> int:
    """The command line (argv None: the process's own, and this is its entry point); returns the
    exit code. Called with an argv list (tests, scripts), the caller's signal handlers are kept."""
    entry = argv is None
    previous = _signals.install(keep=entry)   # the entry point keeps what came during its imports
    try:
        return _main(argv)
    finally:
        if entry:
            _signals.quiet()  # a signal during interpreter shutdown (atexit hooks) is only recorded
            # The interpreter's exit would walk every object of a run (numba's, fmpy's) for cycles:
            # measured 0.47 s after a run, against 0.05 s with the objects frozen first. Every file
            # of ours is closed by now (the log is finalized, stdout flushed below); atexit hooks
            # (the FMUs' temporary folders) still run. A stop signal's exit within ~0.1 s needs it.
            import gc

            gc.freeze()
        else:
            _signals.restore(previous)
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):  # the reader left (`| head`) or the terminal closed
                try:
                    os.dup2(os.open(os.devnull, os.O_WRONLY), stream.fileno())
                except (OSError, ValueError):
                    pass


def _main(argv: list[str] | None) -> int:
    try:
        _signals.go()   # from here a stop signal raises (once); one that came already raises now
        if argv is not None:   # (a process's own arguments cannot hold one: only a caller's list can)
            bad = next((a for a in argv if isinstance(a, str) and "\0" in a), None)
            if bad is not None:
                raise CosimError(f"argument {bad!r}: holds a NUL character (no file name or value can)")
        parser = build_parser()
        args = parser.parse_args(argv)
        for name in ("out", "log", "storage", "logs"):   # an empty path: never "the default" silently
            if getattr(args, name, None) == "":
                raise CosimError(f"{'--' * (name != 'log')}{name}: an empty path; give a file name"
                                 f"{' or leave the option out for the default' if name != 'log' else ''}")
        code = int(args.func(args) or 0)
        lost = _signals.swallowed()   # a stop signal that library code caught and dropped
        if lost is not None:
            raise _signals.Interrupted(lost)
        return code
    except SystemExit as exc:   # argparse: --help (0) or a usage error (2)
        return exc.code if isinstance(exc.code, int) else 2
    except RunError as exc:     # the input was fine, the run failed (an FMU error, a full disk)
        _say(_error(exc))
        return 1
    except CosimError as exc:   # bad input
        _say(_error(exc))
        return 2
    except KeyboardInterrupt as exc:
        signum = getattr(exc, "signum", None) or _signals.received() or 2
        where = ""
        summary = getattr(exc, "summary", None)
        if summary is not None:
            where = f" at {summary.sim_time_s:.3f} s" + (f"; log finalized: {summary.log_path}"
                                                          if summary.log_path else "")
        _say(f"cosim: interrupted by {_signals.NAMES.get(signum, f'signal {signum}')}{where}")
        return 128 + int(signum)
    except BrokenPipeError:  # `cosim info LOG | head`: the reader left; not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except RecursionError:
        _say("cosim: error: input nested too deeply")
        return 2
    except MemoryError:
        _say("cosim: error: out of memory")
        return 1
    except BaseException as exc:  # noqa: BLE001 - the last line of defence: one line, never a traceback
        signum = _signals.received()
        if signum is not None:
            # a stop signal that library code turned into another exception (numpy's import, say,
            # re-raises an interrupted extension import as an ImportError)
            _say(f"cosim: interrupted by {_signals.NAMES.get(signum, f'signal {signum}')}")
            return 128 + int(signum)
        if isinstance(exc, OSError):  # a file we could not read or write that no command caught
            where = exc.filename if getattr(exc, "filename", None) else "cannot write the output"
            _say(f"cosim: error: {where}: {exc.strerror or exc}")
            return 1
        if os.environ.get("COSIM_DEBUG"):
            raise
        _say(_error(f"internal error (a bug in cosim, please report it): {type(exc).__name__}: {exc}; "
                    "COSIM_DEBUG=1 shows the traceback"))
        return 1

