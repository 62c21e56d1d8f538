"""The version of this installation's Python code, as a hash of its sources."""

from __future__ import annotations

import hashlib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def code_hash() -> str:
    """sha256 (16 hex) of this installation's Python sources (cosim/, observers/): a Dask worker
    running other code than the client would give another table (cosim.sweep.executors), and the
    compiled cores are cached per version (cosim.jit)."""
    h = hashlib.sha256()
    for pkg in ("cosim", "observers"):
        for f in sorted((ROOT / pkg).rglob("*.py")):
            h.update(str(f.relative_to(ROOT)).encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:16]
