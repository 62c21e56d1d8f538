"""The `cosim` command. Each subcommand lives in its own module, which provides
`register(subparsers)` adding a parser whose `func(args) -> int` does the work.

Exit codes: 0 done; 2 bad input (a CosimError: one line `cosim: error: ...`, no traceback; argparse's
usage errors too); 1 a run that started and failed (an FMU error); 130 Ctrl-C; 143 SIGTERM (both
leave a finalized log and print the run's summary so far).
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys

from cosim import __version__
from cosim.errors import CosimError

# Modules that register a subcommand, in the order --help lists them.
COMMAND_MODULES = [
    "cosim.build_fmus",
    "cosim.info",
    "cosim.recover_cli",
    "cosim.run_cli",
    "cosim.plot",
    "cosim.report_figures",
    "cosim.compare",
    "cosim.bound_cli",
    "cosim.sweep_cli",
    "cosim.ssp",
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


EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 1, 2, 130, 143

_interrupted = False


def _terminate(signum, frame):
    # SIGTERM (a CI timeout, `kill`) ends a run like Ctrl-C: the log is finalized on the way out.
    raise KeyboardInterrupt("SIGTERM")


def _interrupt_once(signum, frame):
    # The program's handler for SIGINT and SIGTERM: the first one ends the command (the run's log is
    # finalized on the way out); later ones are ignored, so that pressing Ctrl-C twice cannot cut the
    # finalization or the interpreter's exit short (SIGKILL still ends the process). The
    # KeyboardInterrupt carries the signal's name: SIGTERM exits 143, SIGINT 130.
    global _interrupted
    if _interrupted:
        return
    _interrupted = True
    raise KeyboardInterrupt(signal.Signals(signum).name)


def main(argv: list[str] | None = None) -> int:
    """The `cosim` program (argv None: sys.argv, as the console script and `python -m cosim.cli` call
    it, with the program's signal handling) or a command run in-process (argv given: the caller's
    SIGINT handling is kept, SIGTERM acts like Ctrl-C)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if argv is None:
        for name in ("SIGINT", "SIGTERM"):
            if hasattr(signal, name):
                signal.signal(getattr(signal, name), _interrupt_once)
    elif hasattr(signal, "SIGTERM"):
        signal.signal(signal.SIGTERM, _terminate)
    try:
        return int(args.func(args) or 0)
    except CosimError as exc:
        print(f"cosim: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as exc:  # named by the handlers (and cosim.interrupts): SIGINT or SIGTERM
        if str(exc) == "SIGTERM":
            print("cosim: terminated (SIGTERM)", file=sys.stderr)
            return EXIT_TERMINATED
        print("cosim: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # `cosim info LOG | head`: the reader left; not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    finally:
        if argv is None:
            # The command is done (its log finalized): a late SIGINT/SIGTERM must not kill the
            # interpreter's exit either. Python restores SIG_DFL for the handlers it installed when it
            # finalizes, but leaves SIG_IGN alone (measured: a third quick Ctrl-C killed the process
            # by SIGINT during the exit, after "cosim: interrupted").
            for name in ("SIGINT", "SIGTERM"):
                if hasattr(signal, name):
                    signal.signal(getattr(signal, name), signal.SIG_IGN)


if __name__ == "__main__":
    sys.exit(main())
