"""Fused observer: the body's velocity from the compensated accelerometer, kept honest by the wheel
encoders that agree with it and by late vision; the per-wheel slip follows from it.

Why: the wheel-only observer (`observers.kalman`) tells the wheels' story. When a wheel spins or locks
its encoder no longer measures the body, and every estimate built on it (pose, velocity, slip test)
follows the spinning wheel. Three wheels give exactly the three velocities (vx, vy, phidot): there is
no redundancy among them, so a faulty wheel cannot be voted out. The accelerometer supplies it.

Velocity filter (global frame), state X = (vx, vy, phidot), per 1 ms tick:
  predict   (vx, vy) += Rot(phi) a_acc dt,   phidot += alpha dt;
            a_acc = the accelerometer compensated for mount rotation, lever arm and bias
            (`AccelCompensator.compensate_one`), i.e. the body's own acceleration; alpha the yaw
            acceleration of the contact forces, sum R_i F_i / J_z, with F_i = (tau_i - J_wheel
            rim_acc_i / r) / r from the motor torques (the amplifiers' measured currents) and the
            encoders: there is no gyro, and while the wheels push hard their slip biases phidot as
            much as the velocities, but a wheel that loses grip loses its force, which this sees;
  update    each wheel's rim speed over the tick, r * (count difference) * q / dt, measures
            h_i . X with h_i = (d_ix c - d_iy s, d_ix s + d_iy c, R_i) (design.md 3, eq. 2.1),
            evaluated at the middle of the tick; noise: the quantization of two counts.
            Each wheel is gated by its own innovation: |nu_i| > gate_sigma * sqrt(S_i) + gate_abs
            takes it out (it slips: its rim no longer runs with the ground), and it comes back only
            after `rejoin_ticks` ticks inside the gate. A gated wheel does not move the estimate.
Pose: dead reckoning of the fused velocity, with a vision offset: a frame taken at t_taken is
compared with the dead-reckoned pose at t_taken (a ring buffer of `buffer_time`), and the offset is
low-passed per frame (gain `vision_gain`). The pose estimate is dead reckoning minus the offset, as
the wheel-only observer's p = o - b, so the master treats both alike.
Slip of wheel i: (rim_i - v_i) / max(|rim_i|, |v_i|, slip_v_eps) with v_i = h_i . X the contact point's
speed along the drive direction (the plant's unified slip, design.md 4), rim_i low-passed over
`rim_filter_s` against the counts' quantization.

Per tick: one compiled core on the state arrays (cosim.jit); the filter has 3 states and 3 scalar updates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields


import numpy as np

from cosim.errors import CosimError, require_finite
from cosim.config.physical import PLANT, plant_vec3
from cosim.jit import njit
from cosim.motion.kinematics import DRIVE_DIRECTIONS, wrap_angle_jit


@dataclass(frozen=True)
class FusedParams:
    """Tuning of the fused observer. Noise figures are the sensors' (design.md 5); the rest chosen."""

    dt: float = 1e-3                      # s
    r_wheel: float = PLANT["r_wheel"]     # m
    R: tuple[float, float, float] = plant_vec3("R")
    counts_per_rev: float = 24000.0
    acc_noise_std: float = 0.05           # m/s^2 per sample
    acc_model_std: float = 0.03           # m/s^2: mount/lever-arm/bias residual, treated as white
    phiddot_std: float = 0.1              # rad/s^2: error of the yaw model (contact-force moment); 0.5
                                          # until issue 17 let the pushing wheels' slip (a bias of
                                          # ~0.1 m/s, not noise) pull phidot: heading errors of 5-9
                                          # deg with the control on truth (bench_fused_heading.py)
    gate_sigma: float = 4.0               # innovation gate, in sigmas
    gate_abs: float = 0.01                # m/s added to the gate: tyre micro-slip is not slip
    rejoin_ticks: int = 20                # ticks a gated wheel must stay inside the gate to rejoin
    gate_growth: float = 0.2              # m/s per s a wheel has been out: a wheel that disagrees
                                          # steadily (not spinning) rejoins; the estimate can't get lost
    slip_per_mu: float = 1.0              # rim-speed uncertainty slip_per_mu * max(0, mu_used - slip_mu0)
    slip_mu0: float = 0.0                 # * |rim|: a wheel that pushes slips (a bias, not noise), little
                                          # at low load, so a loaded wheel hardly moves the estimate (the
                                          # accelerometer carries it) and a light one does
    vision_gain: float = 0.15             # per frame, offset low-pass: the heading must follow
                                          # vision closely, it rotates the accelerometer
    vision_vel_gain: float = 0.01         # per frame: the offset's drift corrects the velocities
    vision_std_xy: float = 0.010          # m (for the pose variance only)
    vision_rate: float = 30.0             # Hz
    buffer_time: float = 0.3              # s of dead-reckoned pose kept for late frames
    rim_filter_s: float = 0.004           # s, low-pass of the rim speeds for the slip ratio
    slip_v_eps: float = 0.05              # m/s, slip denominator floor: below it slip is measured
                                          # as a speed difference (quantization, standstill); 0.3
                                          # until issue 17, which hid a spin below 0.3 m/s (true
                                          # slip 0.6 read as 0.1): the plant's own is 0.02
    yaw_model_gain: float = 1.0           # 1: phidot predicted from the contact-force moment; 0: none
    J_wheel: float = PLANT["J_wheel"]     # kg m^2, wheel + reflected rotor (the plant's model)
    J_z: float = PLANT["J_z"]             # kg m^2
    initial_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("R", "initial_pose"):
                try:
                    vals = tuple(require_finite(f"fused.{f.name}[{i + 1}]", x) for i, x in enumerate(v))
                except TypeError:
                    raise CosimError(f"fused.{f.name}: expected three numbers, got {v!r}") from None
                if len(vals) != 3 or (f.name == "R" and min(vals) <= 0):
                    raise CosimError(f"fused.{f.name}: expected three numbers (R > 0), got {v!r}")
                object.__setattr__(self, f.name, vals)
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise CosimError(f"fused.{f.name}: expected a number, got {v!r}")
            require_finite(f"fused.{f.name}", v)
            if f.name == "rejoin_ticks":
                if int(v) != v or v < 0:
                    raise CosimError(f"fused.rejoin_ticks: expected an integer >= 0, got {v!r}")
            elif f.name in ("acc_model_std", "gate_abs", "rim_filter_s", "vision_vel_gain", "gate_growth", "slip_per_mu", "slip_mu0",
                            "yaw_model_gain"):
                if v < 0:
                    raise CosimError(f"fused.{f.name}: must be >= 0, got {v!r}")
            elif f.name == "vision_gain":
                if not 0 < v <= 1:
                    raise CosimError(f"fused.vision_gain: must be in (0, 1], got {v!r}")
            elif v <= 0:
                raise CosimError(f"fused.{f.name}: must be > 0, got {v!r}")


@dataclass(slots=True)
class FusedEstimate:
    """One tick of the fused observer (global frame unless named local). The first fields match
    `observers.kalman.Estimate`, so either can drive the master."""

    t_ns: int
    x: float
    y: float
    phi: float
    vx: float
    vy: float
    phidot: float
    ax: float
    ay: float
    phiddot: float
    var: tuple               # (9,) variances of x, y, phi, vx, vy, phidot, ax, ay, phiddot
    a_local: tuple           # (2,)
    var_a_local: tuple       # (2,)
    offset: tuple            # (3,) dead reckoning minus the pose estimate
    rim: tuple = ()          # (3,) measured rim speeds, low-passed (m/s)
    ground: tuple = ()       # (3,) contact-point speeds along the drive directions (m/s)
    slip: tuple = ()         # (3,) slip ratios
    gated: tuple = ()        # (3,) True: the wheel is out of the velocity update
    innovation: tuple = ()   # (3,) m/s, this tick's innovations
    force: tuple = ()        # (3,) N, drive-direction contact forces from the motor torques


# State layout of the compiled core (`_fused_step`, `_fused_vision`): one float64 and one int64 array.
_X, _P, _DR, _OFF, _CNT, _RIMF, _GNDF, _RIMA, _FORCE = 0, 3, 12, 15, 18, 21, 24, 27, 30
_WPREV, _WDD, _AG, _NF = 33, 34, 35, 37
_TICK, _T0, _GATED, _INSIDE, _OUT, _GTICKS, _VUSED, _VREJ, _NI = 0, 1, 2, 5, 8, 11, 14, 15, 16
# parameters (float64 array)
(_K_DT, _K_RW, _K_R, _K_Q, _K_RMEAS, _K_QV, _K_QW, _K_MU0, _K_SPM, _K_GS, _K_GA, _K_GG, _K_REJ, _K_GRIM,
 _K_YAW, _K_JW, _K_JZ, _K_D, _K_VG, _K_VVG, _K_VRATE, _K_EPS, _K_DTNS, _K_VAR, _NK) = (
    0, 1, 2, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 25, 26, 27, 28, 29, 30, 33)


@njit
def _fused_step(f, n, hist, k, t_ns, c0, c1, c2, ax_l, ay_l, mu0, mu1, mu2, has_tau, tau0, tau1, tau2, out,
                estimate):
    """One tick of the fused observer on its state (f floats, n ints, hist the dead-reckoning ring);
    writes this tick's innovations and, if `estimate` (no vision frame to apply first), the estimate
    into out (`_fused_estimate`'s layout). See the module docstring for the equations."""
    dt = k[_K_DT]
    if n[_TICK] < 0:
        n[_T0], n[_TICK] = t_ns, 0
        f[_CNT], f[_CNT + 1], f[_CNT + 2] = c0, c1, c2
        innov0 = innov1 = innov2 = 0.0
    else:
        n[_TICK] += 1
        phi = f[_DR + 2] - f[_OFF + 2]
        c, s = math.cos(phi), math.sin(phi)
        agx, agy = c * ax_l - s * ay_l, s * ax_l + c * ay_l
        # predict
        f[_X] += agx * dt
        f[_X + 1] += agy * dt
        if has_tau:
            r, Jw = k[_K_RW], k[_K_JW]
            alpha = 0.0
            for i in range(3):
                tau = tau0 if i == 0 else (tau1 if i == 1 else tau2)
                F = (tau - Jw * f[_RIMA + i] / r) / r
                f[_FORCE + i] = F
                alpha += k[_K_R + i] * F
            f[_X + 2] += k[_K_YAW] * alpha / k[_K_JZ] * dt
        f[_P] += k[_K_QV]
        f[_P + 4] += k[_K_QV]
        f[_P + 8] += k[_K_QW]
        # rim speeds over the tick, compared at mid-tick
        qd = k[_K_Q] / dt
        z0, z1, z2 = (c0 - f[_CNT]) * qd, (c1 - f[_CNT + 1]) * qd, (c2 - f[_CNT + 2]) * qd
        f[_CNT], f[_CNT + 1], f[_CNT + 2] = c0, c1, c2
        half = 0.5 * dt
        vmx, vmy = f[_X] - agx * half, f[_X + 1] - agy * half
        innov0 = innov1 = innov2 = 0.0
        g = k[_K_GRIM]
        for i in range(3):
            zi = z0 if i == 0 else (z1 if i == 1 else z2)
            mu = mu0 if i == 0 else (mu1 if i == 1 else mu2)
            dx, dy = k[_K_D + 2 * i], k[_K_D + 2 * i + 1]
            h0, h1, h2 = dx * c - dy * s, dx * s + dy * c, k[_K_R + i]
            nu = zi - (h0 * vmx + h1 * vmy + h2 * f[_X + 2])
            Ph0 = f[_P] * h0 + f[_P + 1] * h1 + f[_P + 2] * h2
            Ph1 = f[_P + 3] * h0 + f[_P + 4] * h1 + f[_P + 5] * h2
            Ph2 = f[_P + 6] * h0 + f[_P + 7] * h1 + f[_P + 8] * h2
            u = mu - k[_K_MU0]
            ls = k[_K_SPM] * u * zi if u > 0.0 else 0.0
            S = h0 * Ph0 + h1 * Ph1 + h2 * Ph2 + k[_K_RMEAS] + ls * ls
            if i == 0:
                innov0 = nu
            elif i == 1:
                innov1 = nu
            else:
                innov2 = nu
            rf = f[_RIMF + i] + g * (zi - f[_RIMF + i])
            f[_RIMA + i] += g * ((rf - f[_RIMF + i]) / dt - f[_RIMA + i])
            f[_RIMF + i] = rf
            gate = k[_K_GS] * math.sqrt(S) + k[_K_GA] + k[_K_GG] * n[_OUT + i] * dt
            if abs(nu) <= gate:
                n[_INSIDE + i] += 1
                if n[_GATED + i] != 0 and n[_INSIDE + i] >= k[_K_REJ]:
                    n[_GATED + i] = 0
            else:
                n[_INSIDE + i] = 0
                n[_GATED + i] = 1
            if n[_GATED + i] != 0:
                n[_GTICKS + i] += 1
                n[_OUT + i] += 1
                continue
            n[_OUT + i] = 0
            K0, K1, K2 = Ph0 / S, Ph1 / S, Ph2 / S
            f[_X] += K0 * nu
            f[_X + 1] += K1 * nu
            f[_X + 2] += K2 * nu
            vmx += K0 * nu
            vmy += K1 * nu
            for a in range(3):
                Ka = K0 if a == 0 else (K1 if a == 1 else K2)
                f[_P + 3 * a] -= Ka * Ph0
                f[_P + 3 * a + 1] -= Ka * Ph1
                f[_P + 3 * a + 2] -= Ka * Ph2
        # dead reckoning
        f[_DR] += f[_X] * dt
        f[_DR + 1] += f[_X + 1] * dt
        f[_DR + 2] += f[_X + 2] * dt
        f[_WDD] += 0.02 * ((f[_X + 2] - f[_WPREV]) / dt - f[_WDD])
        f[_WPREV] = f[_X + 2]
        f[_AG], f[_AG + 1] = agx, agy
    j = n[_TICK] % hist.shape[0]
    hist[j, 0], hist[j, 1], hist[j, 2] = f[_DR], f[_DR + 1], f[_DR + 2]
    out[_E_INNOV], out[_E_INNOV + 1], out[_E_INNOV + 2] = innov0, innov1, innov2
    if estimate:
        _fused_estimate(f, n, k, out)


# Output layout of `_fused_estimate` (float64): x y phi vx vy phidot ax ay phiddot, var (9),
# a_local (2), var_a_local (2), offset (3), rim (3), ground (3), slip (3), gated (3), innovation (3),
# force (3).
_E_VAR, _E_AL, _E_VAL, _E_OFF, _E_RIM, _E_GND, _E_SLIP, _E_GATED, _E_INNOV, _E_FORCE, _NE = (
    9, 18, 20, 22, 25, 28, 31, 34, 37, 40, 43)


@njit
def _fused_estimate(f, n, k, out):
    """The estimate from the state into out (also steps the contact-point speeds' low-pass)."""
    phi = f[_DR + 2] - f[_OFF + 2]
    c, s = math.cos(phi), math.sin(phi)
    g = k[_K_GRIM]
    for i in range(3):
        dx, dy = k[_K_D + 2 * i], k[_K_D + 2 * i + 1]
        vi = (dx * c - dy * s) * f[_X] + (dx * s + dy * c) * f[_X + 1] + k[_K_R + i] * f[_X + 2]
        rim = f[_RIMF + i]
        out[_E_GND + i] = vi
        gf = f[_GNDF + i] + g * (vi - f[_GNDF + i])
        f[_GNDF + i] = gf
        out[_E_SLIP + i] = (rim - gf) / max(abs(rim), abs(gf), k[_K_EPS])
        out[_E_RIM + i] = rim
        out[_E_GATED + i] = n[_GATED + i]
        out[_E_FORCE + i] = f[_FORCE + i]
        out[_E_OFF + i] = f[_OFF + i]
    agx, agy = f[_AG], f[_AG + 1]
    va, vxy, vphi = k[_K_VAR], k[_K_VAR + 1], k[_K_VAR + 2]
    out[0], out[1], out[2] = f[_DR] - f[_OFF], f[_DR + 1] - f[_OFF + 1], phi
    out[3], out[4], out[5] = f[_X], f[_X + 1], f[_X + 2]
    out[6], out[7], out[8] = agx, agy, f[_WDD]
    out[_E_VAR], out[_E_VAR + 1], out[_E_VAR + 2] = vxy, vxy, vphi
    out[_E_VAR + 3], out[_E_VAR + 4], out[_E_VAR + 5] = f[_P], f[_P + 4], f[_P + 8]
    out[_E_VAR + 6], out[_E_VAR + 7], out[_E_VAR + 8] = va, va, 1.0
    out[_E_AL], out[_E_AL + 1] = c * agx + s * agy, -s * agx + c * agy
    out[_E_VAL], out[_E_VAL + 1] = va, va


@njit
def _fused_vision(f, n, hist, k, x, y, phi, t_taken_ns):
    """A frame taken at t_taken_ns: the offset's alpha-beta update against the dead reckoning then.
    Returns False if the frame is outside the buffer (rejected)."""
    j = (t_taken_ns - n[_T0]) // int(k[_K_DTNS])
    nh = hist.shape[0]
    if j < 0 or j <= n[_TICK] - nh or j > n[_TICK]:
        n[_VREJ] += 1
        return False
    jj = j % nh
    g = k[_K_VG]
    e0 = (hist[jj, 0] - x) - f[_OFF]
    e1 = (hist[jj, 1] - y) - f[_OFF + 1]
    e2 = wrap_angle_jit((hist[jj, 2] - phi) - f[_OFF + 2])
    # alpha-beta on the offset: a steadily growing offset is a velocity error
    gv = k[_K_VVG] * k[_K_VRATE]
    f[_OFF] += g * e0
    f[_X] -= gv * e0
    f[_OFF + 1] += g * e1
    f[_X + 1] -= gv * e1
    f[_OFF + 2] += g * e2
    f[_X + 2] -= gv * e2
    n[_VUSED] += 1
    return True


class FusedObserver:
    """Call `step(t_ns, counts, vision, a_local_acc)` once per tick; returns a `FusedEstimate`.

    a_local_acc is the compensated accelerometer (ax, ay) in the local frame (m/s^2); vision an
    iterable of samples with x, y, phi, t_taken_ns that arrived this tick. The state lives in arrays
    and one compiled core (`_fused_step`, cosim.jit) does the tick's work."""

    def __init__(self, p: FusedParams | None = None):
        self.p = p = p if p is not None else FusedParams()
        q = 2.0 * math.pi * p.r_wheel / p.counts_per_rev     # rim length of one count (m)
        r_meas = 2.0 * (q / p.dt) ** 2 / 12.0                 # two quantized counts per speed
        qa = (p.acc_noise_std ** 2 + p.acc_model_std ** 2) * p.dt * p.dt
        k = np.zeros(_NK)
        k[_K_DT], k[_K_RW], k[_K_R:_K_R + 3], k[_K_Q], k[_K_RMEAS] = p.dt, p.r_wheel, p.R, q, r_meas
        k[_K_QV], k[_K_QW] = qa, (p.phiddot_std * p.dt) ** 2   # (rad/s)^2 per tick
        k[_K_MU0], k[_K_SPM], k[_K_GS], k[_K_GA], k[_K_GG] = (p.slip_mu0, p.slip_per_mu, p.gate_sigma,
                                                              p.gate_abs, p.gate_growth)
        k[_K_REJ], k[_K_GRIM] = p.rejoin_ticks, p.dt / (p.rim_filter_s + p.dt)
        k[_K_YAW], k[_K_JW], k[_K_JZ] = p.yaw_model_gain, p.J_wheel, p.J_z
        k[_K_D:_K_D + 6] = [float(v) for row in DRIVE_DIRECTIONS for v in row]
        k[_K_VG], k[_K_VVG], k[_K_VRATE], k[_K_EPS] = p.vision_gain, p.vision_vel_gain, p.vision_rate, p.slip_v_eps
        k[_K_DTNS] = round(p.dt * 1e9)
        k[_K_VAR:_K_VAR + 3] = (p.acc_noise_std ** 2 + p.acc_model_std ** 2,
                                p.vision_std_xy ** 2 * p.vision_gain / 2.0,
                                math.radians(0.5) ** 2 * p.vision_gain / 2.0)
        self._k = k
        self._f = f = np.zeros(_NF)
        f[_P:_P + 9] = (1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-3)
        f[_DR:_DR + 3] = p.initial_pose      # dead-reckoned pose
        self._n = n = np.zeros(_NI, dtype=np.int64)
        n[_TICK] = -1
        nh = max(2, int(round(p.buffer_time / p.dt)) + 1)
        self._hist = np.empty((nh, 3))
        self._hist[:] = p.initial_pose
        self._out = np.zeros(_NE)

    # views of the state, for the master and the tests (plain lists)
    @property
    def _rim_f(self) -> list:
        return self._f[_RIMF:_RIMF + 3].tolist()

    @property
    def vision_used(self) -> int:
        return int(self._n[_VUSED])

    @property
    def vision_rejected(self) -> int:
        return int(self._n[_VREJ])

    @property
    def gated_ticks(self) -> list:
        return self._n[_GTICKS:_GTICKS + 3].tolist()

    def step(self, t_ns: int, counts, vision, a_local_acc, mu_used=(0.0, 0.0, 0.0),
             tau_wheel=None) -> FusedEstimate:
        """mu_used: per wheel, the friction its force uses (|f_i| / N_i, from the last command); its
        expected slip widens that wheel's measurement noise (`slip_per_mu`). tau_wheel: the wheel
        torques (N m) of the last step, from the measured motor currents (None: no yaw model)."""
        t = tau_wheel if tau_wheel is not None else (0.0, 0.0, 0.0)
        f, n, out = self._f, self._n, self._out
        _fused_step(f, n, self._hist, self._k, int(t_ns), float(counts[0]), float(counts[1]), float(counts[2]),
                    float(a_local_acc[0]), float(a_local_acc[1]), float(mu_used[0]), float(mu_used[1]),
                    float(mu_used[2]), tau_wheel is not None, float(t[0]), float(t[1]), float(t[2]), out, not vision)
        if vision:
            for v in vision:
                _fused_vision(f, n, self._hist, self._k, float(v.x), float(v.y), float(v.phi), int(v.t_taken_ns))
            _fused_estimate(f, n, self._k, out)   # the estimate after the frames (offset, velocity)
        e = out.tolist()
        return FusedEstimate(
            int(t_ns), e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7], e[8], tuple(e[_E_VAR:_E_AL]),
            (e[_E_AL], e[_E_AL + 1]), (e[_E_VAL], e[_E_VAL + 1]), (e[_E_OFF], e[_E_OFF + 1], e[_E_OFF + 2]),
            (e[_E_RIM], e[_E_RIM + 1], e[_E_RIM + 2]), (e[_E_GND], e[_E_GND + 1], e[_E_GND + 2]),
            (e[_E_SLIP], e[_E_SLIP + 1], e[_E_SLIP + 2]),
            (e[_E_GATED] != 0.0, e[_E_GATED + 1] != 0.0, e[_E_GATED + 2] != 0.0),
            (e[_E_INNOV], e[_E_INNOV + 1], e[_E_INNOV + 2]), (e[_E_FORCE], e[_E_FORCE + 1], e[_E_FORCE + 2]))
