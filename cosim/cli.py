"""The `cosim` command. Each subcommand lives in its own module, which provides
`register(subparsers)` adding a parser whose `func(args) -> int` does the work.

Errors: a CosimError (bad input, failed run) prints one line `cosim: error: ...` and exits 2;
Ctrl-C exits 130. No traceback reaches the user.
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
    "cosim.run_cli",
    "cosim.plot",
    "cosim.report_figures",
    "cosim.compare",
    "cosim.bound_cli",
    "cosim.sweep_cli",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cosim",
        description="Co-simulation of the Turtle omniwheel robot (FMI plant + report's motion software).",
    )
    parser.add_argument("--version", action="version", version=f"turtle-cosim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


_interrupted = False


def _terminate(signum, frame):
    # SIGTERM (a CI timeout, `kill`) ends a run like Ctrl-C: the log is finalized on the way out.
    raise KeyboardInterrupt


def _interrupt_once(signum, frame):
    # The program's handler for SIGINT and SIGTERM: the first one ends the command (the run's log is
    # finalized on the way out); later ones are ignored, so that pressing Ctrl-C twice cannot cut the
    # finalization or the interpreter's exit short (SIGKILL still ends the process).
    global _interrupted
    if _interrupted:
        return
    _interrupted = True
    raise KeyboardInterrupt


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
        return 2
    except KeyboardInterrupt:
        print("cosim: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `cosim info LOG | head`: the reader left; not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
