"""Load every block's modules and compiled cores once: two ticks of each traction method without a
log. The sweep pool runs it before it forks its workers (they inherit everything loaded); `make` runs
it after building the FMUs (`python -m cosim.run.warm_up`), so that the first run of a fresh clone does not
compile the cores (~20 s, once; cached on disk, cosim/jit.py) inside its timed loop."""

from __future__ import annotations

import os
import sys


def warm_up(fmu_paths=None) -> None:
    from cosim.fmu.build import ensure_fmus
    from cosim.master import Simulation
    from cosim.config.scenario import apply_overrides, load

    _drop_old_caches()
    paths = fmu_paths or ensure_fmus()
    # The report method and the wheel method, 0.2 s each: long enough for the first vision frames
    # (70 ms late), whose cores (observers.fused, observers.kalman) compile at their first frame. Two
    # ticks (as before issue 18) left them to compile inside the first real run's loop: a fresh
    # clone's first `make run` ran at 0.67x real time, its second at 3.8x.
    for name in ("x-move", "wet-patch"):
        Simulation(apply_overrides(load(name), ["duration=0.2"]), fmu_paths=paths).run()
    from cosim.jit import save_signatures

    save_signatures()   # what the master's start loads before its timed loop (cosim.jit.preload)


def _drop_old_caches() -> None:
    """Compiled cores of other versions of the code (cosim.jit) are never loaded again."""
    import shutil

    import numba

    from cosim.jit import CACHE_ROOT

    current = os.path.realpath(numba.config.CACHE_DIR)
    if CACHE_ROOT.is_dir() and os.path.dirname(current) == os.path.realpath(CACHE_ROOT):
        for d in CACHE_ROOT.iterdir():
            if d.is_dir() and os.path.realpath(d) != current:
                shutil.rmtree(d, ignore_errors=True)


if __name__ == "__main__":
    warm_up()
    print("cosim: compiled cores loaded (cached in .numba-cache/)")
    sys.exit(0)
