"""The observer's compiled core: its state in arrays (layouts `_I`, `_F`, `_H`), the predict and
update kernels, the per-tick step and the vision replay (one source for both backends)."""

from __future__ import annotations

import math

import numpy as np

from cosim.jit import layout, njit
from cosim.motion.kinematics import wrap_angle_jit
from observers.kalman.params import _O
from observers.odometry import rotate_increment

# State per axis (o, v, a, b).

_UPPER = tuple((i, j) for i in range(4) for j in range(i, 4))   # P's upper triangle, row-major


@njit
def _predict(X, P, Q, T, h):
    """x' = F x, P' = F P F^T + Q on the three axes (P, Q: upper triangles, see `_UPPER`)."""
    for k in range(3):
        o, v, a = X[k, 0], X[k, 1], X[k, 2]
        oo, ov, oa, ob, vv, va, vb, aa, ab, bb = (P[k, 0], P[k, 1], P[k, 2], P[k, 3], P[k, 4], P[k, 5],
                                                  P[k, 6], P[k, 7], P[k, 8], P[k, 9])
        X[k, 0], X[k, 1] = o + T * v + h * a, v + T * a
        # u_i = P f_i for the rows f_o = (1, T, h, 0), f_v = (0, 1, T, 0) of F; P' = F P F^T.
        uo_o, uo_v, uo_a = oo + T * ov + h * oa, ov + T * vv + h * va, oa + T * va + h * aa
        uv_o, uv_v, uv_a = ov + T * oa, vv + T * va, va + T * aa
        P[k, 0] = uo_o + T * uo_v + h * uo_a + Q[k, 0]
        P[k, 1] = uv_o + T * uv_v + h * uv_a + Q[k, 1]
        P[k, 2] = oa + T * va + h * aa + Q[k, 2]
        P[k, 3] = ob + T * vb + h * ab + Q[k, 3]
        P[k, 4] = uv_v + T * uv_a + Q[k, 4]
        P[k, 5] = va + T * aa + Q[k, 5]
        P[k, 6] = vb + T * ab + Q[k, 6]
        P[k, 7] = aa + Q[k, 7]
        P[k, 8] = ab + Q[k, 8]
        P[k, 9] = bb + Q[k, 9]


@njit
def _update_odometry(X, P, z0, z1, z2, r):
    """Scalar measurement of o per axis: c = P e_o, K = c / (c_o + r), P -= c c^T / s."""
    for k in range(3):
        zk = z0 if k == 0 else (z1 if k == 1 else z2)
        o, v, a, b = X[k, 0], X[k, 1], X[k, 2], X[k, 3]
        oo, ov, oa, ob, vv, va, vb, aa, ab, bb = (P[k, 0], P[k, 1], P[k, 2], P[k, 3], P[k, 4], P[k, 5],
                                                  P[k, 6], P[k, 7], P[k, 8], P[k, 9])
        s = oo + r[k]
        g = (zk - o) / s
        X[k, 0], X[k, 1], X[k, 2], X[k, 3] = o + oo * g, v + ov * g, a + oa * g, b + ob * g
        ko, kv, ka, kb = oo / s, ov / s, oa / s, ob / s
        P[k, 0], P[k, 1], P[k, 2], P[k, 3] = oo - ko * oo, ov - ko * ov, oa - ko * oa, ob - ko * ob
        P[k, 4], P[k, 5], P[k, 6] = vv - kv * ov, va - kv * oa, vb - kv * ob
        P[k, 7], P[k, 8], P[k, 9] = aa - ka * oa, ab - ka * ob, bb - kb * ob


@njit
def _update_axis(X, P, k, h0, h1, h2, h3, z, r, wrap):
    """One scalar measurement h . x of axis k (wrap: the innovation is an angle)."""
    oo, ov, oa, ob, vv, va, vb, aa, ab, bb = (P[k, 0], P[k, 1], P[k, 2], P[k, 3], P[k, 4], P[k, 5],
                                              P[k, 6], P[k, 7], P[k, 8], P[k, 9])
    c0 = oo * h0 + ov * h1 + oa * h2 + ob * h3
    c1 = ov * h0 + vv * h1 + va * h2 + vb * h3
    c2 = oa * h0 + va * h1 + aa * h2 + ab * h3
    c3 = ob * h0 + vb * h1 + ab * h2 + bb * h3
    s = h0 * c0 + h1 * c1 + h2 * c2 + h3 * c3 + r
    innov = z - (h0 * X[k, 0] + h1 * X[k, 1] + h2 * X[k, 2] + h3 * X[k, 3])
    if wrap:
        innov = wrap_angle_jit(innov)
    g = innov / s
    X[k, 0] += c0 * g
    X[k, 1] += c1 * g
    X[k, 2] += c2 * g
    X[k, 3] += c3 * g
    n = 0
    for i in range(4):
        ci = c0 if i == 0 else (c1 if i == 1 else (c2 if i == 2 else c3))
        for j in range(i, 4):
            cj = c0 if j == 0 else (c1 if j == 1 else (c2 if j == 2 else c3))
            P[k, n] = P[k, n] - ci * cj / s
            n += 1


@njit
def _apply_vision(X, P, r_vis, z0, z1, z2, tau):
    h2 = 0.5 * tau * tau                    # p(t_taken) = o + v tau + a tau^2/2 - b
    _update_axis(X, P, 0, 1.0, tau, h2, -1.0, z0, r_vis[0], False)
    _update_axis(X, P, 1, 1.0, tau, h2, -1.0, z1, r_vis[1], False)
    _update_axis(X, P, 2, 1.0, tau, h2, -1.0, z2, r_vis[2], True)


# Integer state of the compiled observer: last tick, t0 (ns), frames rejected and used.
_I = layout("Kalman observer ints", TICK=1, T0=1, REJ=1, USED=1)
# Its float state, one array F: X (3x4), P (3x10), Q (3x10), r_enc, r_vis, counts -> local increment
# (3x3), the odometry pose, the last counts. The ring buffer H, one row a tick: X, P, the odometry
# pose fed to the filter, the local increment.
_F = layout("Kalman observer floats", X=12, P=30, Q=30, RENC=3, RVIS=3, MINV=9, ODO=3, CNT=3)
_H = layout("Kalman observer history row", XP=42, Z=3, D=3)


@njit
def _views(F):
    return (F[_F.X:_F.P].reshape((3, 4)), F[_F.P:_F.Q].reshape((3, 10)), F[_F.Q:_F.RENC].reshape((3, 10)),
            F[_F.RENC:_F.RVIS], F[_F.RVIS:_F.MINV], F[_F.MINV:_F.ODO].reshape((3, 3)))


@njit
def _lean_step(F, st, H, hnv, T, h, dt_ns, t_ns, c0, c1, c2):
    """One tick of the compiled ("lean") observer: odometry increment, predict, update, ring buffer.
    Returns False (and changes nothing) when t_ns is not the next tick."""
    X, P, Q, r_enc, _, Minv = _views(F)
    n = H.shape[0]
    odo, cnt = _F.ODO, _F.CNT
    if st[_I.TICK] < 0:
        st[_I.T0] = t_ns
        F[cnt], F[cnt + 1], F[cnt + 2] = c0, c1, c2
        st[_I.TICK] = 0
        i = 0
        d_l0 = d_l1 = d_l2 = 0.0
    else:
        expected = st[_I.T0] + (st[_I.TICK] + 1) * dt_ns
        if t_ns != expected:
            return False
        d0, d1, d2 = c0 - F[cnt], c1 - F[cnt + 1], c2 - F[cnt + 2]
        d_l0 = Minv[0, 0] * d0 + Minv[0, 1] * d1 + Minv[0, 2] * d2
        d_l1 = Minv[1, 0] * d0 + Minv[1, 1] * d1 + Minv[1, 2] * d2
        d_l2 = Minv[2, 0] * d0 + Minv[2, 1] * d1 + Minv[2, 2] * d2
        F[cnt], F[cnt + 1], F[cnt + 2] = c0, c1, c2
        dx, dy, dphi = rotate_increment(d_l0, d_l1, d_l2, X[2, 0] - X[2, 3])
        F[odo], F[odo + 1], F[odo + 2] = F[odo] + dx, F[odo + 1] + dy, F[odo + 2] + dphi
        st[_I.TICK] += 1
        _predict(X, P, Q, T, h)
        _update_odometry(X, P, F[odo], F[odo + 1], F[odo + 2], r_enc)
        i = st[_I.TICK] % n
    H[i, 0:_H.Z] = F[0:_F.Q]
    H[i, _H.Z], H[i, _H.Z + 1], H[i, _H.Z + 2] = F[odo], F[odo + 1], F[odo + 2]
    H[i, _H.D], H[i, _H.D + 1], H[i, _H.D + 2] = d_l0, d_l1, d_l2
    hnv[i] = 0
    return True


@njit
def _lean_vision(F, st, H, hv, hnv, T, h, dt_ns, z0, z1, z2, t_taken):
    """A frame taken at t_taken: roll back to the stored tick just before it, apply it there, re-run
    the filter to now (rotating the stored increments with the corrected heading, re-applying other
    frames on the way). Returns 1 used, 0 rejected (too old), -1 no room for it in the buffer."""
    X, P, Q, r_enc, r_vis, _ = _views(F)
    n = H.shape[0]
    t0, tick = st[_I.T0], st[_I.TICK]
    j = (t_taken - t0) // dt_ns          # stored tick at or just before t_taken
    if j < 0 or j <= tick - n:
        st[_I.REJ] += 1                  # too old: keep running without it
        return 0
    i = j % n
    m = hnv[i]
    if m >= hv.shape[1]:
        return -1
    tau = (t_taken - t0 - j * dt_ns) * 1e-9
    hv[i, m, 0], hv[i, m, 1], hv[i, m, 2], hv[i, m, 3] = z0, z1, z2, tau
    hnv[i] = m + 1
    F[0:_F.Q] = H[i, 0:_H.Z]
    _apply_vision(X, P, r_vis, z0, z1, z2, tau)
    H[i, 0:_H.Z] = F[0:_F.Q]
    ox, oy, ophi = H[i, _H.Z], H[i, _H.Z + 1], H[i, _H.Z + 2]
    for k in range(j + 1, tick + 1):
        ik = k % n
        # The frame changed the heading: rotate the stored local increments again with it,
        # so that the replay is the filter that had the frame on time.
        dx, dy, dphi = rotate_increment(H[ik, _H.D], H[ik, _H.D + 1], H[ik, _H.D + 2], X[2, 0] - X[2, 3])
        ox, oy, ophi = ox + dx, oy + dy, ophi + dphi
        H[ik, _H.Z], H[ik, _H.Z + 1], H[ik, _H.Z + 2] = ox, oy, ophi
        _predict(X, P, Q, T, h)
        _update_odometry(X, P, ox, oy, ophi, r_enc)
        for e in range(hnv[ik]):
            _apply_vision(X, P, r_vis, hv[ik, e, 0], hv[ik, e, 1], hv[ik, e, 2], hv[ik, e, 3])
        H[ik, 0:_H.Z] = F[0:_F.Q]
    F[_F.ODO], F[_F.ODO + 1], F[_F.ODO + 2] = ox, oy, ophi
    st[_I.USED] += 1
    return 1


@njit
def _lean_estimate(F, out):
    """x y phi vx vy phidot ax ay phiddot, var (9), a_local (2), var_a_local (2), offset (3)."""
    X, P = F[_F.X:_F.P].reshape((3, 4)), F[_F.P:_F.Q].reshape((3, 10))
    for k in range(3):
        out[k] = X[k, 0] - X[k, 3]
        out[3 + k] = X[k, 1]
        out[6 + k] = X[k, 2]
        # upper-triangle indices: oo 0, ob 3, vv 4, aa 7, bb 9
        out[9 + k] = P[k, 0] + P[k, 9] - 2.0 * P[k, 3]
        out[12 + k] = P[k, 4]
        out[15 + k] = P[k, 7]
        out[22 + k] = X[k, 3]
    c, s = math.cos(out[2]), math.sin(out[2])
    ax, ay = X[0, 2], X[1, 2]
    vxx, vyy = out[15], out[16]
    out[18], out[19] = c * ax + s * ay, -s * ax + c * ay
    out[20], out[21] = c * c * vxx + s * s * vyy, s * s * vxx + c * c * vyy


class _Core:
    """The observer's state in arrays, the same for both backends: F (see `_F`) holds X (3, 4) (o, v,
    a, b) and P (3, 10), the upper triangles (oo, ov, oa, ob, vv, va, vb, aa, ab, bb); H is the ring
    buffer of the vision replay, hv / hnv the frames stored per tick."""

    def __init__(self, F, Q, X0, P0, n, r_enc, r_vis, M_inv_step):
        self.T, self.h = float(F[0, 1]), float(F[0, 2])
        self.F = np.zeros(_F.size)
        self.X = self.F[_F.X:_F.P].reshape(3, 4)
        self.P = self.F[_F.P:_F.Q].reshape(3, 10)
        self.X[:] = X0
        self.P[:] = [[p[i, j] for i, j in _UPPER] for p in P0]
        self.F[_F.Q:_F.RENC] = [q[i, j] for q in Q for i, j in _UPPER]
        self.F[_F.RENC:_F.RVIS], self.F[_F.RVIS:_F.MINV] = r_enc, r_vis
        self.F[_F.MINV:_F.ODO] = np.ravel(M_inv_step)
        self.F[_F.ODO:_F.CNT] = X0[:, _O]
        self.H = np.zeros((n, _H.size))
        self.hv, self.hnv = np.zeros((n, 2, 4)), np.zeros(n, dtype=np.int64)   # frames stored per tick

    def get(self):
        P = np.empty((3, 4, 4))
        for k, p in enumerate(self.P):
            for n, (i, j) in enumerate(_UPPER):
                P[k, i, j] = P[k, j, i] = p[n]
        return self.X.copy(), P

    def set(self, X, P):
        self.X[:] = X
        self.P[:] = [[p[i, j] for i, j in _UPPER] for p in P]
