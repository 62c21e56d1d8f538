"""Numba for the per-tick cores (issue 11): one decorator, the same options everywhere.

The cores are plain functions on floats and float64/int64 arrays. Each exists once: the class that
owns the state (observers.fused.FusedObserver, observers.kalman.KalmanObserver, the controller, the
wheel traction method, the planner, the slip detector) keeps its state in arrays and calls its core
once per tick. `njit` compiles lazily on first call and caches the machine code beside the source
(`__pycache__/*.nbi|*.nbc`, git-ignored), so only the first run of a fresh clone compiles.

No fastmath: the compiled cores do the same IEEE operations in the same order as the Python they
replaced, and the built-in scenarios' results are unchanged (benchmarks/check_same_results.py).
NUMBA_DISABLE_JIT=1 runs every core as the plain Python it is written in (a debugger can step it);
tests/test_jit_cores.py checks that the closed loop gives the same log either way.
"""

from __future__ import annotations

import numba


def njit(fn):
    """Compile `fn` (lazily, cached on disk) with the project's options."""
    return numba.njit(cache=True, nogil=True)(fn)
