"""`cosim info LOG`: what a run log holds (duration, topics, schemas, counts, rates, metadata)."""

from __future__ import annotations

import argparse
import json

from cosim.errors import CosimError
from cosim.logging.reader import LogSummary, UnfinalizedLog, log_summary
from cosim.logging.writer import EPOCH_ISO

_MAX_VALUE = 100  # characters of a metadata value shown; parameter dumps can be long


def format_summary(s: LogSummary) -> str:
    """The human-readable summary printed by `cosim info`."""
    lines = [
        f"log:       {s.path}  ({s.file_size / 1e6:.2f} MB, {s.chunk_count} chunks)",
        f"writer:    {s.library or '?'}" + (f"  profile {s.profile}" if s.profile else ""),
        f"time:      {s.start_ns * 1e-9:.3f} s .. {s.end_ns * 1e-9:.3f} s simulated "
        f"(duration {s.duration_s:.3f} s; log time = {EPOCH_ISO} + simulated time)",
        f"messages:  {s.message_count}",
        "",
    ]
    width = max([len(t.topic) for t in s.topics] + [5])
    schema_width = max([len(t.schema_name) for t in s.topics] + [6])
    lines.append(f"{'topic':<{width}}  {'schema':<{schema_width}}  {'count':>8}  {'rate':>10}")
    for t in s.topics:
        lines.append(f"{t.topic:<{width}}  {t.schema_name:<{schema_width}}  {t.count:>8}  "
                     f"{t.rate_hz:>7.1f} Hz")
    if s.metadata:
        lines += ["", "metadata:"]
        for name, record in s.metadata.items():
            lines.append(f"  {name}:")
            for key, value in record.items():
                shown = value if len(value) <= _MAX_VALUE else value[: _MAX_VALUE - 3] + "..."
                lines.append(f"    {key} = {shown}")
    return "\n".join(lines)


def _run(args: argparse.Namespace) -> int:
    try:
        summary = log_summary(args.log)
    except UnfinalizedLog:
        from cosim.logging.recover import scan_log

        scan = scan_log(args.log)
        fix = (f"`cosim recover {args.log}` writes them to a finalized log that Foxglove opens"
               if scan.messages else "nothing in it can be recovered")
        raise CosimError(f"log: {args.log} was not finalized (the run was killed?): {scan.describe()}; "
                         f"Foxglove cannot open it as it is (no footer, and the chunk being written "
                         f"has a placeholder length); {fix}") from None
    if getattr(args, "json", False):
        print(json.dumps(summary_dict(summary), indent=2))
    else:
        print(format_summary(summary))
    return 0


def summary_dict(s: LogSummary) -> dict:
    """The summary as plain data (`cosim info --json`)."""
    return {"path": s.path, "file_size": s.file_size, "library": s.library, "chunks": s.chunk_count,
            "start_s": s.start_ns * 1e-9, "end_s": s.end_ns * 1e-9, "duration_s": s.duration_s,
            "messages": s.message_count,
            "topics": [{"topic": t.topic, "schema": t.schema_name, "encoding": t.message_encoding,
                        "count": t.count, "rate_hz": t.rate_hz} for t in s.topics],
            "metadata": s.metadata}


def register(subparsers) -> None:
    """Add the `info` subcommand to the `cosim` CLI."""
    parser = subparsers.add_parser("info", help="summarise an MCAP run log",
                                   description="Print a run log's duration, topics (schema, message "
                                               "count, rate) and metadata.")
    parser.add_argument("log", help="path of the .mcap file")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.set_defaults(func=_run)
