"""Cross-check of the physical bound (cosim/analysis/bound.py) against an independent time-optimal solution.

    .venv/bin/python benchmarks/bench_bound_check.py [--dt 0.001] [--dv 0.001] [--cases a,b]

The independent solution is a dynamic programme over (position, velocity) in time: the set of states
reachable at each step, stored per velocity node as the interval [s_min(v), s_max(v)] of positions,
propagated with every acceleration the limits allow over the step (constant acceleration within a
step, so s' = s + (v + v') dt / 2, exactly). The velocity nodes are a dv grid plus the exact ends of
the reachable velocity range (so the fastest trajectory is not rounded down to the grid each step);
between nodes s_max is linear, and the maximum over the velocities that can reach a node is taken
exactly for that piecewise-linear function. The minimum time is the first time the target at rest,
(D, 0), lies inside the reachable set (linear in time within the last step). It assumes nothing of the
solution's structure (no bang-bang, no switch, motion either way), and its limits are the direct
statement of the constraints (cosim.analysis.bound._Limits: "is this acceleration feasible?", bisected), not
the bound's closed-form tables. The floor changes at the surface events' times.

For the causal figure (time-optimal on the nominal floor until the event, then the best continuation)
the state at the event comes from a separate forward/backward integration of the nominal optimum
(fine RK2 steps on the bisected limits), and the continuation is the DP from that state; its
unavoidable overshoot from a fine integration of full braking from that state.

Prints each case: our bound, the independent solution, the difference in ms.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.analysis import bound as B  # noqa: E402
from cosim.config.scenario import variant  # noqa: E402


# ------------------------------------------------------------------------------------------------
# limits from the direct statement, tabulated per floor

class Limits:
    """a_plus(v), a_minus(v) >= 0: the largest acceleration along +u and along -u at signed speed v,
    from cosim.analysis.bound._Limits.max_accel (bisection of the feasibility test), on a table of step dv_tab
    over [-v_max, v_max], linear between."""

    def __init__(self, rb: B.Robot, u, v_max: float, dv_tab: float = 1e-3, v_min: float | None = None):
        self.lim = B._Limits(rb, u)
        self.v_max = v_max
        lo = -v_max if v_min is None else v_min
        n = int(round((v_max - lo) / dv_tab))
        self.v = np.linspace(lo, v_max, n + 1)
        self._tab: dict = {}

    def table(self, floor):
        key = tuple(floor)
        if key not in self._tab:
            ap = np.array([self.lim.max_accel(float(v), key, 1.0) for v in self.v])
            am = np.array([self.lim.max_accel(float(v), key, -1.0) for v in self.v])
            self._tab[key] = (ap, am)
        return self._tab[key]

    def at(self, v, floor):
        ap, am = self.table(floor)
        return np.interp(v, self.v, ap), np.interp(v, self.v, am)


# ------------------------------------------------------------------------------------------------
# the dynamic programme

def dp_min_time(limits: Limits, D: float, floor_at, s0: float = 0.0, v0: float = 0.0, t0: float = 0.0,
                dt: float = 1e-3, dv: float = 1e-3, v_min: float | None = None, t_max: float = 20.0) -> float:
    """Earliest t >= t0 at which (D, 0) is reachable from (s0, v0) at t0; floor_at(t) -> mu_scale."""
    vmax = limits.v_max
    vmin = -vmax if v_min is None else v_min
    V = np.array([v0], float)
    SMAX = np.array([s0], float)
    SMIN = np.array([s0], float)
    t = t0
    prev = None                                    # (s_min(0), s_max(0)) at the previous step

    def at_zero(V, SMIN, SMAX):
        if V[0] > 0.0 or V[-1] < 0.0:
            return None
        if len(V) == 1:
            return SMIN[0], SMAX[0]
        return float(np.interp(0.0, V, SMIN)), float(np.interp(0.0, V, SMAX))

    z = at_zero(V, SMIN, SMAX)
    if z and z[0] <= D <= z[1]:
        return t0
    prev = z
    while t - t0 < t_max:
        ap, am = limits.at(V, floor_at(t))
        phi_hi = np.minimum(V + ap * dt, vmax)
        phi_lo = np.maximum(V - am * dt, vmin)
        new_lo, new_hi = float(phi_lo.min()), float(phi_hi.max())
        k_lo, k_hi = math.floor(new_lo / dv) + 1, math.ceil(new_hi / dv) - 1
        grid = np.arange(k_lo, k_hi + 1) * dv
        VT = np.concatenate(([new_lo], grid[(grid > new_lo) & (grid < new_hi)], [new_hi]))
        VT = np.unique(VT)
        F_hi = SMAX + V * dt / 2.0
        F_lo = SMIN + V * dt / 2.0
        if len(V) == 1:
            ok = (VT >= phi_lo[0] - 1e-15) & (VT <= phi_hi[0] + 1e-15)
            VT = VT[ok]
            NMAX = np.full(len(VT), F_hi[0]) + VT * dt / 2.0
            NMIN = np.full(len(VT), F_lo[0]) + VT * dt / 2.0
        else:
            # sources of target v: phi_lo(v) <= vt <= phi_hi(v), i.e. v in [L, U] (phi's increasing)
            L = np.interp(VT, np.maximum.accumulate(phi_hi), V)
            U = np.interp(VT, np.maximum.accumulate(phi_lo), V)
            L = np.clip(L, V[0], V[-1])
            U = np.clip(np.maximum(U, L), V[0], V[-1])
            NMAX = np.maximum(np.interp(L, V, F_hi), np.interp(U, V, F_hi))
            NMIN = np.minimum(np.interp(L, V, F_lo), np.interp(U, V, F_lo))
            i0 = np.searchsorted(V, L, side="right")
            i1 = np.searchsorted(V, U, side="left")          # nodes i0 .. i1-1 lie strictly inside
            width = int((i1 - i0).max()) if len(VT) else 0
            for o in range(width):
                idx = i0 + o
                inside = idx < i1
                idc = np.minimum(idx, len(V) - 1)
                NMAX = np.where(inside, np.maximum(NMAX, F_hi[idc]), NMAX)
                NMIN = np.where(inside, np.minimum(NMIN, F_lo[idc]), NMIN)
            NMAX = NMAX + VT * dt / 2.0
            NMIN = NMIN + VT * dt / 2.0
        V, SMAX, SMIN = VT, NMAX, NMIN
        t += dt
        z = at_zero(V, SMIN, SMAX)
        if z and z[0] <= D <= z[1]:
            if prev is None:
                return t
            # linear in time within the step, on the side D was entered from
            if D > prev[1]:
                return t - dt + dt * (D - prev[1]) / max(z[1] - prev[1], 1e-15)
            if D < prev[0]:
                return t - dt + dt * (prev[0] - D) / max(prev[0] - z[0], 1e-15)
            return t
        prev = z
    return math.inf


# ------------------------------------------------------------------------------------------------
# the nominal optimum's state in time, by a separate forward/backward integration

def nominal_trajectory(limits: Limits, D: float, floor, v_max: float, h: float = 1e-4):
    """(T, state(t)) of the rest-to-rest optimum on one floor: full driving (RK2) until it meets the
    full-braking curve integrated backward in time from (D, 0), cruising at v_max between."""
    def acc(v):
        return float(limits.at(v, floor)[0])

    def brk(v):
        return float(limits.at(v, floor)[1])
    # backward from the target: tau = time before arrival
    bt, bs, bv = [0.0], [D], [0.0]
    while bv[-1] < v_max and bs[-1] > 0.0:
        v = bv[-1]
        k1 = brk(v)
        k2 = brk(min(v + h * k1, v_max))
        v_new = min(v + 0.5 * h * (k1 + k2), v_max)
        bs.append(bs[-1] - 0.5 * (v + v_new) * h)
        bv.append(v_new)
        bt.append(bt[-1] + h)
    bt, bs, bv = np.array(bt), np.array(bs), np.array(bv)
    ft, fs, fv = [0.0], [0.0], [0.0]
    while True:
        v, s = fv[-1], fs[-1]
        vb = np.interp(s, bs[::-1], bv[::-1]) if s >= bs[-1] else v_max
        if v >= vb or v >= v_max - 1e-12:
            break
        k1 = acc(v)
        k2 = acc(min(v + h * k1, v_max))
        v_new = min(v + 0.5 * h * (k1 + k2), v_max)
        fs.append(s + 0.5 * (v + v_new) * h)
        fv.append(v_new)
        ft.append(ft[-1] + h)
    ft, fs, fv = np.array(ft), np.array(fs), np.array(fv)
    s_meet, v_meet = fs[-1], fv[-1]
    if v_meet >= v_max - 1e-12 and s_meet < bs[-1]:      # cruise to the braking curve's top
        cruise = (bs[-1] - s_meet) / v_max
        s_brake = bs[-1]
    else:
        cruise, s_brake = 0.0, s_meet
    tau_meet = float(np.interp(s_brake, bs[::-1], bt[::-1]))
    T = ft[-1] + cruise + tau_meet

    def state(t):
        if t <= ft[-1]:
            return float(np.interp(t, ft, fs)), float(np.interp(t, ft, fv))
        if t <= ft[-1] + cruise:
            return s_meet + v_max * (t - ft[-1]), v_max
        tau = T - t
        return float(np.interp(tau, bt, bs)), float(np.interp(tau, bt, bv))
    return T, state


def stop_distance(limits: Limits, v: float, floor, h: float = 1e-5) -> float:
    s = 0.0
    while v > 0.0:
        a = float(limits.at(v, floor)[1])
        v_new = max(v - a * h, 0.0)
        s += 0.5 * (v + v_new) * h
        v = v_new
    return s


# ------------------------------------------------------------------------------------------------
# the cases

_sc = variant


def loss(t, scale=0.4, wheels=(1, 2, 3)):
    return {"t": t, "surface": {"wheels": list(wheels), "mu_scale": scale}}


CASES = {
    "sprint": lambda: _sc("sprint"),
    "wet-patch": lambda: _sc("wet-patch"),
    "grip loss x0.4 at 1.9 s (braking)": lambda: _sc("sprint", events=[loss(1.9)]),
    "grip loss x0.4 at 1.9-2.0 s": lambda: _sc("sprint", events=[loss(1.9), loss(2.0, 1.0)]),
    "mu-split (wheel 3 x0.35)": lambda: _sc("sprint", events=[loss(0.0, 0.35, (3,))]),
    "low floor (mu.c1 0.4)": lambda: _sc("sprint", ["plant.mu.c1=0.4"]),
}


def check(name: str, sc, dt: float, dv: float, dv_tab: float = 1e-3, quiet: bool = False):
    """[(figure, ours, independent)] for one scenario."""
    mv, t_ev = B.move_from_scenario(sc)
    b = B.bounds(sc)
    lim = Limits(mv.rb, mv.u, mv.v_max, dv_tab)

    def floor_at(t):
        return B._surface_at(sc.events, t)
    out = []
    vmin = 0.0 if b.unannounced_events == 0 else None
    presc = t_ev + dp_min_time(lim, mv.D, floor_at, t0=t_ev, dt=dt, dv=dv, v_min=vmin) - t_ev
    out.append(("prescient" if b.unannounced_events else "nominal", b.prescient_s, presc))
    if b.unannounced_events == 1:
        te = mv.pieces[1][0]
        T, state = nominal_trajectory(lim, mv.D, mv.nominal_floor, mv.v_max)
        if te - t_ev < T:
            s_e, v_e = state(te - t_ev)
            new = mv.pieces[1][1]
            rest = dp_min_time(lim, mv.D, lambda t: new, s0=s_e, v0=v_e, t0=te, dt=dt, dv=dv)
            out.append(("causal", b.causal_s, rest))
            out.append(("overshoot (m)", b.overshoot_m, max(0.0, s_e + stop_distance(lim, v_e, new) - mv.D)))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dt", type=float, default=1e-3, help="DP time step (s)")
    ap.add_argument("--dv", type=float, default=1e-3, help="DP velocity grid (m/s)")
    ap.add_argument("--cases", default="", help="comma-separated substrings of case names")
    args = ap.parse_args(argv)
    names = [n for n in CASES if not args.cases or any(c in n for c in args.cases.split(","))]
    print(f"bound vs an independent DP over (s, v) (dt {args.dt * 1e3:g} ms, dv {args.dv * 1e3:g} mm/s)")
    print(f"{'case':38s} {'figure':14s} {'ours':>9s} {'DP':>9s} {'diff':>9s}")
    worst = 0.0
    for name in names:
        t0 = time.perf_counter()
        rows = check(name, CASES[name](), args.dt, args.dv)
        for fig, ours, ref in rows:
            if fig.startswith("overshoot"):
                print(f"{name:38s} {fig:14s} {ours:9.4f} {ref:9.4f} {1000 * (ours - ref):+7.2f} mm")
            else:
                worst = max(worst, abs(ours - ref))
                print(f"{name:38s} {fig:14s} {ours:9.4f} {ref:9.4f} {1000 * (ours - ref):+7.2f} ms")
        print(f"{'':38s} ({time.perf_counter() - t0:.1f} s)", flush=True)
    print(f"largest time difference: {worst * 1000:.2f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
