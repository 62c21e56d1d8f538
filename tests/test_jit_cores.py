"""The compiled per-tick cores (issue 11, cosim/jit.py) against the Python they are written in.

Each core exists once, as Python that numba compiles. NUMBA_DISABLE_JIT=1 runs that same Python
interpreted: the closed loop must then give the same log, message for message (the compiled code
does the same IEEE operations in the same order). The paths that only some callers take (a limiter
of the caller's own, many vision frames on one tick) are checked against the native path and the
filterpy reference here too.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

# A short run of each traction method and of the keeper (robot 1: the planner's unsynchronised axes),
# every message decoded; numbers flattened in message order.
_DUMP = r"""
import json, sys, tempfile
from pathlib import Path
from cosim.api import Simulation, load_scenario, override
from cosim.logging.reader import read_messages
out = {}
for name, dur in (("wet-patch", "0.25"), ("x-move", "0.25"), ("keeper", "0.15")):
    path = Path(tempfile.mkdtemp()) / "run.mcap"
    s = Simulation(override(load_scenario(name), [f"duration={dur}"]), path).run()
    assert s.completed, s.error
    vals = []
    def flat(v):
        if isinstance(v, dict):
            for x in v.values(): flat(x)
        elif isinstance(v, (list, tuple)):
            for x in v: flat(x)
        elif isinstance(v, (bool, int, float)):
            vals.append(float(v))
    for topic, t, payload in read_messages(path):
        if topic != "/events":
            flat(payload)
    out[name] = [s.time_to_target_s, s.final_error_m, s.peak_wheel_slip, s.lowest_safety_factor, vals]
json.dump(out, sys.stdout)
"""


def _dump(disable_jit: bool) -> dict:
    env = dict(os.environ, NUMBA_DISABLE_JIT="1" if disable_jit else "0")
    res = subprocess.run([sys.executable, "-c", _DUMP], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    return json.loads(res.stdout)


def test_compiled_cores_give_the_same_closed_loop_as_their_python(fmus):
    compiled, interpreted = _dump(False), _dump(True)
    for name in compiled:
        a, b = compiled[name], interpreted[name]
        assert a[:4] == b[:4], name
        assert len(a[4]) == len(b[4]) > 1000, name
        va, vb = np.array(a[4]), np.array(b[4])
        np.testing.assert_allclose(va, vb, rtol=1e-12, atol=1e-300, err_msg=name)


def test_a_limiter_in_python_gives_what_the_native_wheel_limiter_gives():
    from cosim.control.allocation import Allocation, AllocationParams
    from cosim.control.design import design
    from cosim.control.local_controller import LocalController
    from cosim.control.wheel_traction import WheelTraction, WheelTractionParams

    alloc = Allocation(AllocationParams())
    gains = design(5.0, 0.8, tau_e=1e-3).gains
    native, custom = LocalController(gains, alloc), LocalController(gains, alloc, accel_limit=0.0)
    wa, wb = (WheelTraction(WheelTractionParams(), alloc) for _ in range(2))
    native.limiter = wa.limit
    custom.limiter = lambda a_cmd, w_ref: wb.limit(a_cmd, w_ref)   # not the bound method: the Python path
    rng = np.random.default_rng(5)
    limited = 0
    for k in range(400):
        slip = rng.normal(0.0, 0.15, 3)
        acc = rng.normal(0.0, 2.0, 2)
        force = rng.normal(0.0, 40.0, 3)
        for w in (wa, wb):
            w.update(slip, acc, force)
        ref = [rng.normal(0.0, 0.3, 3) * (10 if k % 3 == 0 else 0.2) for _ in range(3)]
        est = [r + rng.normal(0.0, 0.05 if k % 3 == 0 else 1e-4, 3) for r in ref[:2]]
        w_meas = list(rng.normal(0.0, 1.0, 3)) if k % 2 else None
        a = native.step(*ref, *est, w_meas)
        b = custom.step(*ref, *est, w_meas)
        assert a == b, k
        assert native.last_limit == custom.last_limit, k
        assert native._int == custom._int, k
        limited += native.last_limit.scale < 1.0
    assert 20 < limited < 380      # both the limited and the free path were taken


def test_many_frames_on_one_tick_grow_the_buffer_and_agree_with_filterpy():
    from observers.kalman import KalmanObserver, ObserverParams, VisionSample

    obs = {b: KalmanObserver(ObserverParams(backend=b)) for b in ("lean", "filterpy")}
    est = {}
    for k in range(120):
        t = k * 1_000_000
        vision = None
        if k == 100:   # seven frames, all taken at tick 90: more than the buffer's first room
            vision = [VisionSample(0.001 * i, -0.002 * i, 0.01 * i, 90_000_000 + 1000 * i) for i in range(7)]
        for b, o in obs.items():
            est[b] = o.step(t, [k, 2 * k, -k], vision)
    a, b = est["lean"], est["filterpy"]
    assert obs["lean"].vision_used == obs["filterpy"].vision_used == 7
    for f in ("x", "y", "phi", "vx", "vy", "phidot", "ax", "ay", "phiddot"):
        assert math.isclose(getattr(a, f), getattr(b, f), rel_tol=1e-9, abs_tol=1e-12), f
    np.testing.assert_allclose(a.var, b.var, rtol=1e-6)


def test_every_core_is_cached_on_disk():
    """cache=True on every core: a warm start loads machine code instead of compiling."""
    import importlib

    from numba.core.registry import CPUDispatcher

    n = 0
    for mod in ("observers.fused", "observers.kalman", "observers.slip_detection", "cosim.control.allocation",
                "cosim.control.wheel_traction", "cosim.control.local_controller", "cosim.motion.planner",
                "cosim.motion.traction", "cosim.motion.kinematics"):
        for obj in vars(importlib.import_module(mod)).values():
            if isinstance(obj, CPUDispatcher) and obj.__module__ == mod:
                assert obj._cache is not None and type(obj._cache).__name__ == "FunctionCache", obj
                n += 1
    assert n >= 20


def test_state_layouts_are_declared_once_and_checked():
    """The compiled cores' arrays follow layouts declared as names and sizes (cosim.jit.layout): the
    offsets are consecutive, the arrays the classes allocate have the layout's size, and `pack`
    refuses a missing, unknown or wrongly sized field instead of shifting the array."""
    import importlib

    from cosim.jit import layout, pack

    lay = layout("test", A=3, B=1, C=2)
    assert (lay.A, lay.B, lay.C, lay.size) == (0, 3, 4, 6)
    assert pack(lay, A=(1, 2, 3), B=4, C=[5, 6]).tolist() == [1, 2, 3, 4, 5, 6]
    for bad in ({"A": (1, 2, 3), "B": 4}, {"A": (1, 2, 3), "B": 4, "C": (5, 6), "D": 0}, {"A": (1, 2), "B": 4, "C": (5, 6)}):
        with pytest.raises(ValueError, match="pack"):
            pack(lay, **bad)
    with pytest.raises(ValueError, match="size >= 1"):
        layout("test", A=0)
    for mod, names in (("observers.fused", ("_FS", "_NS", "_K", "_E")), ("observers.kalman.core", ("_I", "_F", "_H")),
                       ("observers.slip_detection", ("_K", "_S")), ("cosim.control.allocation", ("_K",)),
                       ("cosim.control.local_controller", ("_OUT",)), ("cosim.motion.traction", ("_FS", "_NS", "_OPT"))):
        m = importlib.import_module(mod)
        for name in names:
            lay = getattr(m, name)
            offsets = list(lay)
            assert offsets[0] == 0 and offsets == sorted(offsets) and len(set(offsets)) == len(offsets), (mod, name)
    from cosim.control.allocation import Allocation, AllocationParams
    from observers.fused import _FS, _K, _NS, FusedObserver, FusedParams
    from observers.slip_detection import SlipDetector

    obs = FusedObserver(FusedParams())
    assert (obs._f.size, obs._n.size, obs._k.size) == (_FS.size, _NS.size, _K.size)
    import observers.slip_detection as sd
    det = SlipDetector()
    assert (det._k.size, det._st.size) == (sd._K.size, sd._S.size)
    import cosim.control.allocation as al
    assert Allocation(AllocationParams()).k.size == al._K.size
