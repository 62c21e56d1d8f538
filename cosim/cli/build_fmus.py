"""`cosim build-fmus`: build fmus/build/*.fmu from the C sources (cosim.fmu.build), only if changed."""

from __future__ import annotations

from cosim.fmu.build import MODELS, ROOT, _ensure, fmu_hashes


def _main(args) -> int:
    paths, built = _ensure(args.force, MODELS)
    hashes = fmu_hashes()
    for model, path in paths.items():
        what = "built" if model in built else "up to date"
        print(f"{model:12s} {what:10s} {path.relative_to(ROOT)}  sha256 {hashes[model][:12]}")
    return 0


def register(subparsers) -> None:
    """Add the `build-fmus` subcommand."""
    p = subparsers.add_parser("build-fmus", help="build fmus/build/*.fmu from the C sources (only if changed)")
    p.add_argument("--force", action="store_true", help="rebuild even if the sources did not change")
    p.set_defaults(func=_main)
