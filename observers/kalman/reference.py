"""The reference backend: the core's tick and vision replay (`_lean_step`, `_lean_vision`, one source)
run as Python, with filterpy's KalmanFilter doing the predict and update steps on the full matrices
instead of the compiled kernels. Imported only when chosen (filterpy imports scipy.stats)."""

from __future__ import annotations

import numpy as np
from filterpy.kalman import KalmanFilter

from cosim.motion.kinematics import wrap_angle
from observers.kalman.core import _UPPER, _lean_step, _lean_vision, _views


_KF = KalmanFilter(dim_x=4, dim_z=1)


def _full(p):
    P = np.empty((4, 4))
    for n, (i, j) in enumerate(_UPPER):
        P[i, j] = P[j, i] = p[n]
    return P


def _fp_update(X, P, k, h, z, r, wrap=False):
    H = np.asarray(h, dtype=float).reshape(1, 4)
    _KF.x, _KF.P = X[k].reshape(4, 1).copy(), _full(P[k])
    pred = (H @ _KF.x).item()
    innov = wrap_angle(z - pred) if wrap else z - pred
    _KF.update(np.array([[pred + innov]]), R=np.array([[r]]), H=H)
    X[k] = _KF.x.reshape(4)
    P[k] = [_KF.P[i, j] for i, j in _UPPER]


def _fp_predict(X, P, Q, T, h):
    _KF.F = np.array([[1.0, T, h, 0.0], [0.0, 1.0, T, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    for k in range(3):
        _KF.x, _KF.P, _KF.Q = X[k].reshape(4, 1).copy(), _full(P[k]), _full(Q[k])
        _KF.predict()
        X[k] = _KF.x.reshape(4)
        P[k] = [_KF.P[i, j] for i, j in _UPPER]


def _fp_update_odometry(X, P, z0, z1, z2, r):
    for k, z in enumerate((z0, z1, z2)):
        _fp_update(X, P, k, (1.0, 0.0, 0.0, 0.0), z, r[k])


def _fp_apply_vision(X, P, r_vis, z0, z1, z2, tau):
    h = (1.0, tau, 0.5 * tau * tau, -1.0)   # p(t_taken) = o + v tau + a tau^2/2 - b
    for k, z in enumerate((z0, z1, z2)):
        _fp_update(X, P, k, h, z, r_vis[k], wrap=(k == 2))


def _python(fn, **kernels):
    """`fn`'s Python source run with other kernels in place of the named globals."""
    import types

    fn = getattr(fn, "py_func", fn)
    return types.FunctionType(fn.__code__, {**fn.__globals__, **kernels}, fn.__name__, fn.__defaults__)


_FP = {"_predict": _fp_predict, "_update_odometry": _fp_update_odometry, "_apply_vision": _fp_apply_vision,
       "_views": getattr(_views, "py_func", _views)}
_fp_step, _fp_vision = _python(_lean_step, **_FP), _python(_lean_vision, **_FP)
