"""Numba for the per-tick cores (issue 11): one decorator, the same options everywhere.

The cores are plain functions on floats and float64/int64 arrays. Each exists once: the class that
owns the state (observers.fused.FusedObserver, observers.kalman.KalmanObserver, the controller, the
wheel traction method, the planner, the slip detector) keeps its state in arrays and calls its core
once per tick. `njit` compiles lazily on first call and caches the machine code in
`.numba-cache/CODE_HASH/` (git-ignored; cosim.code_version), so only the first run of a fresh clone
compiles. The cache is per version of the whole code, not numba's per file: numba checks only the
file that defines a core, so a core that calls a core of another module (the controller calls the
wheel method's limiter) kept running the callee's old machine code after the callee's file changed.
NUMBA_CACHE_DIR set by the user wins.

No fastmath: the compiled cores do the same IEEE operations in the same order as the Python they
replaced, and the built-in scenarios' results are unchanged (benchmarks/check_same_results.py).
NUMBA_DISABLE_JIT=1 runs every core as the plain Python it is written in (a debugger can step it);
tests/test_jit_cores.py checks that the closed loop gives the same log either way.
"""

from __future__ import annotations

import os

import numba

from cosim.code_version import ROOT, code_hash

CACHE_ROOT = ROOT / ".numba-cache"
if not os.environ.get("NUMBA_CACHE_DIR"):
    numba.config.CACHE_DIR = str(CACHE_ROOT / code_hash())


#: every core made by `njit`, for `save_signatures` and `preload`
_CORES: list = []


def njit(fn):
    """Compile `fn` (lazily, cached on disk) with the project's options. With no folder numba can
    write its cache to (neither the checkout nor $HOME writable: numba's "no locator available"),
    the cores are compiled uncached, in every process, after one line saying what to set."""
    try:
        core = numba.njit(cache=True, nogil=True)(fn)
    except RuntimeError as exc:
        if "no locator available" not in str(exc):
            raise
        _say_uncached()
        core = numba.njit(cache=False, nogil=True)(fn)
    _CORES.append(core)
    return core


def _say_uncached() -> None:
    global _SAID
    if not _SAID:
        _SAID = True
        import sys

        print(f"cosim: note: no writable folder for the compiled cores' cache ({CACHE_ROOT} nor $HOME); "
              "they are compiled in every run (~20 s): set NUMBA_CACHE_DIR to a writable folder",
              file=sys.stderr, flush=True)


_SAID = False


# The loading of the cached machine code (issue 18). A core's code is loaded from the cache at its
# first call, inside the first tick of every process (~0.3-0.5 s for the ~35 cores, LLVM's set-up
# included): the run's own first tick, counted in its real-time factor. The warm-up
# (cosim.run.warm_up) records the signatures the runs call the cores with; `preload`, called by the
# master before its timed loop, loads exactly those from the cache. A core whose signature was not
# recorded still loads (or compiles) at its first call, as before.
def _names(core) -> str:
    return f"{core.py_func.__module__}.{core.py_func.__qualname__}"


def _signature_file():
    from pathlib import Path

    return Path(numba.config.CACHE_DIR) / "signatures.pkl"


def save_signatures() -> None:
    """Record the signatures every core of this process was called with (after the warm-up)."""
    import pickle
    import tempfile

    path = _signature_file()
    # kept with those recorded before: in a process whose cores came from the cache, a core called
    # only from other cores (planner._check_case, ...) is not loaded and has no signature to record
    try:
        sigs = pickle.loads(path.read_bytes())
    except Exception:  # noqa: BLE001 - none recorded yet, or unreadable: start afresh
        sigs = {}
    for c in _CORES:
        for sig in getattr(c, "signatures", None) or ():
            if sig not in sigs.setdefault(_names(c), []):
                sigs[_names(c)].append(sig)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".signatures-")
        with os.fdopen(fd, "wb") as f:
            pickle.dump(sigs, f)
        os.replace(tmp, path)
    except OSError:   # a read-only cache: the cores load at their first call
        pass


def preload() -> None:
    """Load the recorded signatures of the imported cores from the cache now (cheap if loaded)."""
    global _preloaded
    if _preloaded == len(_CORES) or not hasattr(_CORES[0], "compile"):   # NUMBA_DISABLE_JIT=1
        return
    import pickle

    try:
        sigs = pickle.loads(_signature_file().read_bytes())
    except Exception:  # noqa: BLE001 - none recorded (no warm-up yet), or another numba: lazy loading
        return
    for core in _CORES[_preloaded:]:   # those imported since the last preload
        for sig in sigs.get(_names(core), ()):
            if sig not in core.signatures:
                try:
                    core.compile(sig)
                except Exception:  # noqa: BLE001 - a stale signature: the first call decides
                    pass
    _preloaded = len(_CORES)


_preloaded = 0


def layout(doc: str, **sizes: int):
    """The layout of one state or parameter array of a compiled core, declared once as names and
    sizes in order: layout("fused observer floats", X=3, P=9) gives a named tuple of the offsets
    (X=0, P=3) and `size` (12), the array's length. The cores index with it (`s[L.P + i]`); numba
    freezes a global named tuple as constants, so it costs what hand-numbered offsets did, and adding
    a field cannot shift another one by mistake."""
    from collections import namedtuple

    offsets, n = [], 0
    for name, size in sizes.items():
        if not isinstance(size, int) or isinstance(size, bool) or size < 1:
            raise ValueError(f"layout {doc!r}: field {name} needs a size >= 1, got {size!r}")
        offsets.append(n)
        n += size
    return namedtuple("Layout", [*sizes, "size"])(*offsets, n)


def pack(lay, **values):
    """A float64 array of layout `lay` from every field by name (a number, or a sequence of the
    field's size): a field missing, unknown or of the wrong size is a ValueError, never a shifted
    array."""
    import numpy as np

    names = lay._fields[:-1]
    missing, unknown = [n for n in names if n not in values], [n for n in values if n not in names]
    if missing or unknown:
        raise ValueError(f"pack: missing {missing}, unknown {unknown}")
    out = np.zeros(lay.size)
    ends = [*lay[1:-1], lay.size]
    for name, start, end in zip(names, lay[:-1], ends):
        v = np.asarray(values[name], dtype=float).ravel()
        if v.size != end - start:
            raise ValueError(f"pack: {name} has {v.size} values, its field {end - start}")
        out[start:end] = v
    return out
