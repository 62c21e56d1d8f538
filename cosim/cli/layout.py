"""`cosim layout LOG [--out FILE]`: the Foxglove layout for a log, chosen by its content so that no
panel is empty (cosim.logging.layout.for_topics: the wheel method's layout when the log has
/traction/wheels, else the one every run fills)."""

from __future__ import annotations

from pathlib import Path

from cosim.errors import CosimError
from cosim.run.output import replacing


def cmd_layout(args) -> int:
    from cosim.logging import layout
    from cosim.logging.reader import log_summary

    summary = log_summary(args.log)
    topics = {t.topic for t in summary.topics if t.count > 0}
    try:
        variant = layout.for_topics(topics)
    except ValueError as exc:
        raise CosimError(f"layout: {args.log}: {exc}") from None
    src = Path(args.log)
    out = Path(args.out) if args.out else src.with_name(src.name.removesuffix(".mcap") + ".layout.json")
    if out.resolve() == src.resolve():
        raise CosimError(f"--out: {out} is the log itself; choose another file")
    try:
        with replacing(out) as target:   # whole or not at all (a full disk)
            target.write_text(layout.layout_text(variant))
    except OSError as exc:
        raise CosimError(f"--out: cannot write {out}: {exc.strerror or exc}") from None
    n = len(layout.panels(variant))
    print(f"cosim layout: {src}: {n} panels, each with data in this log "
          f"(the same as {layout.LAYOUT_FILES[variant].relative_to(layout.LAYOUT_DIR.parent)}); wrote {out} "
          f"(Foxglove: Layout > Import from file)")
    return 0


def register(sub) -> None:
    p = sub.add_parser("layout", help="write the Foxglove layout that fits a log (no empty panel)",
                       description="Write the Foxglove layout (configById format: Foxglove, Studio, "
                                   "Lichtblick) whose every panel has data in LOG: with the wheel "
                                   "method's per-wheel traction panel if the log has /traction/wheels.")
    p.add_argument("log", help="a finalized .mcap log")
    p.add_argument("--out", help="the layout file to write (default beside the log: NAME.layout.json)")
    p.set_defaults(func=cmd_layout)
