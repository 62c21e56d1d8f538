"""Start-up (issue 18): the warm-up loads every core a run calls, the master loads them before its
timed loop, and a run with warm caches imports neither python-control nor filterpy (the set-up
results they compute are kept on disk, cosim.results_cache, and read back bit for bit)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _child(code: str) -> dict:
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


_UNCOMPILED = """
import sys
def uncompiled():
    from numba.core.registry import CPUDispatcher
    out = set()
    for name, mod in list(sys.modules.items()):
        if name.split('.')[0] in ('cosim', 'observers'):
            for v in vars(mod).values():
                if isinstance(v, CPUDispatcher) and not v.signatures:
                    out.add(v.py_func.__module__ + '.' + v.__name__)
    return out
"""


def test_the_warm_up_loads_every_core_the_runs_call(fmus, tmp_path):
    # In a fresh process: after the warm-up, a logged run of each method calls no core that the
    # warm-up left unloaded (before issue 18 the vision cores compiled inside the first run's loop).
    got = _child(_UNCOMPILED + f"""
import json
from cosim.run.warm_up import warm_up
warm_up()
after_warm_up = uncompiled()
from cosim.api import Simulation, load_scenario, override
for name in ('wet-patch', 'x-move', 'keeper'):
    s = Simulation(override(load_scenario(name), ['duration=0.6']), {str(tmp_path)!r} + '/' + name + '.mcap').run()
    assert s.completed, s.error
print(json.dumps({{"warm_up": sorted(after_warm_up), "runs": sorted(uncompiled())}}))
""")
    assert got["warm_up"] == got["runs"], set(got["warm_up"]) - set(got["runs"])


def test_the_cores_are_loaded_before_the_timed_loop(fmus):
    got = _child(_UNCOMPILED + """
import json
from cosim.run.warm_up import warm_up
warm_up()   # records the signatures; this process has them loaded anyway: check a second process
print(json.dumps({}))
""")
    assert got == {}
    got = _child(_UNCOMPILED + """
import json
from cosim.api import Simulation, load_scenario, override
sim = Simulation(override(load_scenario('wet-patch'), ['duration=0.01']), None)
before = uncompiled()
sim.start()   # the master's start loads the recorded cores (cosim.jit.preload)
after = uncompiled()
sim.finish()
print(json.dumps({"before": len(before), "after": sorted(after)}))
""")
    assert got["before"] > 20
    assert got["after"] == ["cosim.control.allocation.voltages_core"]   # only the Python-limiter path's


def test_a_warm_run_imports_neither_python_control_nor_filterpy(fmus, tmp_path):
    code = f"""
import json, sys
from cosim.api import Simulation, load_scenario, override
for name in ('x-move', 'wet-patch'):
    s = Simulation(override(load_scenario(name), ['duration=0.05']), {str(tmp_path)!r} + '/' + name + '.mcap').run()
    assert s.completed, s.error
print(json.dumps(sorted(m for m in ('control', 'filterpy', 'scipy.stats', 'matplotlib') if m in sys.modules)))
"""
    _child(code)                    # fills the results cache if a test before did not
    assert _child(code) == []


def test_the_kept_results_are_the_computed_ones_bit_for_bit():
    from filterpy.common import Q_continuous_white_noise

    from cosim.control import design as d
    from observers import noise_models
    from observers.kalman import design as kalman_design

    for args in ((5.0, 0.8, 0.2, 4, 0.082e-3 / 0.299, 1e-3), (3.3, 1.1, 0.25, 6, 2.5e-4, 1e-3)):
        d.design.cache_clear()
        assert d.design(*args) == d._design(*args)          # read back from disk the second time
        assert d.design(*args) == d._design(*args)
    for dt, q in ((1e-3, 1.0), (1e-3, 12.5), (2e-3, 0.37)):
        for _ in range(2):
            got = noise_models.jerk_q(dt, q)
            assert np.array_equal(got, Q_continuous_white_noise(dim=3, dt=dt, spectral_density=q))
    import control

    F = np.array([[1.0, 1e-3, 5e-7], [0.0, 1.0, 1e-3], [0.0, 0.0, 1.0]])
    H = np.array([[1.0, 0.0, 0.0]])
    Q = noise_models.jerk_q(1e-3, 1.0)
    R = np.array([[3.1e-10]])
    L0, P0, _ = control.dlqe(F, np.eye(3), H, Q, R)
    for _ in range(2):
        L, P = kalman_design._dlqe(F, H, Q, R)
        assert np.array_equal(L, np.asarray(L0)) and np.array_equal(P, np.asarray(P0))
