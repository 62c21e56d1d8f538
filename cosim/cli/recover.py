"""`cosim recover BROKEN.mcap [--out FIXED.mcap]`: a finalized log from the complete chunks (and the
whole messages of the cut-off chunk) of a log left by a run that was killed hard
(cosim.logging.recover). A file with no whole message: exit 2, nothing written."""

from __future__ import annotations

from pathlib import Path

from cosim.errors import CosimError


def cmd_recover(args) -> int:
    from cosim.logging.recover import recover, scan_log

    src = Path(args.log)
    scan = scan_log(src)
    if scan.finalized:
        print(f"cosim recover: {src} is finalized; nothing to recover ({scan.messages} messages)")
        return 0
    # A killed run's file is TARGET.mcap.partial (cosim.run.output): the default is TARGET.recovered.mcap.
    name = src.name.removesuffix(".partial")
    out = Path(args.out) if args.out else src.with_name(Path(name).stem + ".recovered.mcap")
    if scan.messages == 0:   # checked before anything is written
        raise CosimError(f"recover: {src} holds no whole message ({scan.describe()}); nothing to "
                         f"recover, nothing written")
    if out.exists() and not args.force and out.resolve() != src.resolve():
        raise CosimError(f"recover: {out} exists (use --force to replace it)")
    result = recover(src, out)
    print(f"cosim recover: {src}: {result.describe()}")
    print(f"  wrote {out} ({out.stat().st_size / 1e6:.2f} MB, finalized and indexed)")
    return 0


def register(sub) -> None:
    p = sub.add_parser("recover", help="rebuild a finalized log from a log left by a killed run",
                       description="Read every complete chunk of an MCAP log that was never finalized "
                                   "(the run was killed) and write them to a finalized, indexed log.")
    p.add_argument("log", help="the broken .mcap file")
    p.add_argument("--out", help="the log to write (default beside it: NAME.recovered.mcap, for NAME.mcap "
                                 "or NAME.mcap.partial)")
    p.add_argument("--force", action="store_true", help="replace --out if it exists")
    p.set_defaults(func=cmd_recover)
