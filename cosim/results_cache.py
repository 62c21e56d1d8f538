"""Results of slow, pure set-up computations kept on disk (issue 18: start-up).

A run's set-up solves the same small problems every time: the local controller's margins
(python-control, cosim.control.design), the Kalman observer's steady-state gains (control.dlqe), its
process noise (filterpy). Importing python-control (it imports matplotlib.pyplot) and filterpy (it
imports scipy.stats) costs ~1.5-3 s, more than a 1 s run. Their results are kept here, beside the
compiled cores (cosim.jit: `.numba-cache/CODE_HASH/results/`, so a change of the code starts
afresh), keyed by the exact inputs (the repr of the numbers, the bytes of the arrays) and the
versions of python-control, filterpy, scipy and numpy: a later run reads the same bits back (pickle)
and never imports the libraries. Any failure to read or write the cache only means computing again.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import tempfile
from pathlib import Path
from typing import Callable, TypeVar

T = TypeVar("T")
_VERSIONS: tuple | None = None


def _versions() -> tuple:
    global _VERSIONS
    if _VERSIONS is None:
        from importlib import metadata

        out = []
        for dist in ("control", "filterpy", "scipy", "numpy"):
            try:
                out.append((dist, metadata.version(dist)))
            except metadata.PackageNotFoundError:
                out.append((dist, None))
        _VERSIONS = tuple(out)
    return _VERSIONS


def _folder() -> Path:
    import numba

    import cosim.jit  # noqa: F401 - sets numba's cache folder for this version of the code

    return Path(numba.config.CACHE_DIR) / "results"


def key_of(*parts) -> str:
    """A stable text for numbers, strings, tuples and numpy arrays (dtype, shape and bytes)."""
    h = hashlib.sha256()
    for part in parts:
        if hasattr(part, "tobytes") and hasattr(part, "dtype"):
            h.update(f"array {part.dtype.str} {part.shape}".encode() + part.tobytes())
        else:
            h.update(repr(part).encode())
        h.update(b"\0")
    return h.hexdigest()[:32]


def cached(kind: str, key: str, compute: Callable[[], T]) -> T:
    """compute()'s result for `key` (key_of(inputs)), from disk if an earlier run computed it."""
    if os.environ.get("COSIM_NO_RESULTS_CACHE"):
        return compute()
    try:
        from cosim.code_version import code_hash

        # the code's hash too: a user's NUMBA_CACHE_DIR replaces the per-version folder
        path = _folder() / f"{kind}-{key_of(key, _versions(), code_hash())}.pkl"
        return pickle.loads(path.read_bytes())
    except Exception:  # noqa: BLE001 - missing, unreadable, from another library version: compute
        pass
    value = compute()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{kind}-")
        with os.fdopen(fd, "wb") as f:
            pickle.dump(value, f, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, path)   # atomic: another process reads the whole file or none
    except Exception:  # noqa: BLE001 - a read-only folder: the result is still right, only not kept
        try:
            os.unlink(tmp)
        except Exception:  # noqa: BLE001
            pass
    return value
