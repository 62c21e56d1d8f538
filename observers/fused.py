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
from dataclasses import dataclass


import numpy as np

from cosim.config.fields import setting, validate
from cosim.config.physical import PLANT, plant_vec3
from cosim.jit import layout, njit
from cosim.motion.kinematics import DRIVE_DIRECTIONS, wrap_angle_jit
from observers.kalman import Estimate


@dataclass(frozen=True)
class FusedParams:
    """Tuning of the fused observer. Noise figures are the sensors' (design.md 5); the rest chosen."""

    dt: float = setting(1e-3, "s", gt=0, settable="the run's step")
    r_wheel: float = setting(PLANT["r_wheel"], "m", gt=0, settable="the plant's value, plant.r_wheel")
    R: tuple[float, float, float] = setting(plant_vec3("R"), "m", gt=0, settable="the plant's values, plant.R[i]")
    counts_per_rev: float = setting(24000.0, "", gt=0, settable="the encoders' value")
    acc_noise_std: float = setting(0.05, "m/s^2", gt=0, doc="per sample")
    acc_model_std: float = setting(0.03, "m/s^2", ge=0, doc="mount/lever-arm/bias residual, treated as white")
    # error of the yaw model (contact-force moment); 0.5 until issue 17 let the pushing wheels' slip
    # (a bias of ~0.1 m/s, not noise) pull phidot: heading errors of 5-9 deg with the control on truth
    # (bench_fused_heading.py)
    phiddot_std: float = setting(0.1, "rad/s^2", gt=0, doc="error of the yaw model")
    gate_sigma: float = setting(4.0, "", gt=0, doc="innovation gate, in sigmas")
    gate_abs: float = setting(0.01, "m/s", ge=0, doc="added to the gate: tyre micro-slip is not slip")
    rejoin_ticks: int = setting(20, "ticks", ge=0, doc="a gated wheel stays inside the gate this long to rejoin")
    # per s a wheel has been out: a wheel that disagrees steadily (not spinning) rejoins; the estimate
    # can't get lost
    gate_growth: float = setting(0.2, "m/s^2", ge=0, doc="growth of the gate while a wheel is out")
    # rim-speed uncertainty slip_per_mu * max(0, mu_used - slip_mu0) * |rim|: a wheel that pushes slips
    # (a bias, not noise), little at low load, so a loaded wheel hardly moves the estimate (the
    # accelerometer carries it) and a light one does
    slip_per_mu: float = setting(1.0, "", ge=0, doc="rim-speed uncertainty per unit of friction used")
    slip_mu0: float = setting(0.0, "", ge=0, doc="friction used below which a wheel counts as not slipping")
    # per frame, offset low-pass: the heading must follow vision closely, it rotates the accelerometer
    vision_gain: float = setting(0.15, "", gt=0, le=1, doc="per frame, offset low-pass")
    vision_vel_gain: float = setting(0.01, "", ge=0, doc="per frame: the offset's drift corrects the velocities")
    vision_std_xy: float = setting(0.010, "m", gt=0, doc="for the pose variance only")
    vision_rate: float = setting(30.0, "Hz", gt=0)
    buffer_time: float = setting(0.3, "s", gt=0, doc="dead-reckoned pose kept for late frames")
    rim_filter_s: float = setting(0.004, "s", ge=0, doc="low-pass of the rim speeds for the slip ratio")
    # slip denominator floor: below it slip is measured as a speed difference (quantization,
    # standstill); 0.3 until issue 17, which hid a spin below 0.3 m/s (true slip 0.6 read as 0.1): the
    # plant's own is 0.02
    slip_v_eps: float = setting(0.05, "m/s", gt=0, doc="slip denominator floor")
    yaw_model_gain: float = setting(1.0, "", ge=0, doc="1: phidot predicted from the contact-force moment; 0: none")
    J_wheel: float = setting(PLANT["J_wheel"], "kg m^2", gt=0, doc="wheel + reflected rotor (the plant's model)")
    J_z: float = setting(PLANT["J_z"], "kg m^2", gt=0)
    initial_pose: tuple[float, float, float] = setting((0.0, 0.0, 0.0), "m, m, rad", settable="robot.x0, y0, phi0")

    def __post_init__(self):
        validate(self, "fused")


@dataclass(slots=True)
class FusedEstimate(Estimate):
    """One tick of the fused observer: the Kalman observer's `Estimate` (so either can drive the
    master; var, a_local, var_a_local and offset as tuples here), and the per-wheel figures."""

    rim: tuple = ()          # (3,) measured rim speeds, low-passed (m/s)
    ground: tuple = ()       # (3,) contact-point speeds along the drive directions (m/s)
    slip: tuple = ()         # (3,) slip ratios
    gated: tuple = ()        # (3,) True: the wheel is out of the velocity update
    innovation: tuple = ()   # (3,) m/s, this tick's innovations
    force: tuple = ()        # (3,) N, drive-direction contact forces from the motor torques


# State layout of the compiled core (`_fused_step`, `_fused_vision`): one float64 and one int64 array.
_FS = layout("fused observer floats", X=3, P=9, DR=3, OFF=3, CNT=3, RIMF=3, GNDF=3, RIMA=3, FORCE=3,
             WPREV=1, WDD=1, AG=2)
_NS = layout("fused observer ints", TICK=1, T0=1, GATED=3, INSIDE=3, OUT=3, GTICKS=3, VUSED=1, VREJ=1)
# parameters (float64 array)
_K = layout("fused observer parameters", DT=1, RW=1, R=3, Q=1, RMEAS=1, QV=1, QW=1, MU0=1, SPM=1, GS=1,
            GA=1, GG=1, REJ=1, GRIM=1, YAW=1, JW=1, JZ=1, D=6, VG=1, VVG=1, VRATE=1, EPS=1, DTNS=1, VAR=3)


@njit
def _fused_step(f, n, hist, k, t_ns, c0, c1, c2, ax_l, ay_l, mu0, mu1, mu2, has_tau, tau0, tau1, tau2, out,
                estimate):
    """One tick of the fused observer on its state (f floats, n ints, hist the dead-reckoning ring);
    writes this tick's innovations and, if `estimate` (no vision frame to apply first), the estimate
    into out (`_fused_estimate`'s layout). See the module docstring for the equations."""
    dt = k[_K.DT]
    if n[_NS.TICK] < 0:
        n[_NS.T0], n[_NS.TICK] = t_ns, 0
        f[_FS.CNT], f[_FS.CNT + 1], f[_FS.CNT + 2] = c0, c1, c2
        innov0 = innov1 = innov2 = 0.0
    else:
        n[_NS.TICK] += 1
        phi = f[_FS.DR + 2] - f[_FS.OFF + 2]
        c, s = math.cos(phi), math.sin(phi)
        agx, agy = c * ax_l - s * ay_l, s * ax_l + c * ay_l
        # predict
        f[_FS.X] += agx * dt
        f[_FS.X + 1] += agy * dt
        if has_tau:
            r, Jw = k[_K.RW], k[_K.JW]
            alpha = 0.0
            for i in range(3):
                tau = tau0 if i == 0 else (tau1 if i == 1 else tau2)
                F = (tau - Jw * f[_FS.RIMA + i] / r) / r
                f[_FS.FORCE + i] = F
                alpha += k[_K.R + i] * F
            f[_FS.X + 2] += k[_K.YAW] * alpha / k[_K.JZ] * dt
        f[_FS.P] += k[_K.QV]
        f[_FS.P + 4] += k[_K.QV]
        f[_FS.P + 8] += k[_K.QW]
        # rim speeds over the tick, compared at mid-tick
        qd = k[_K.Q] / dt
        z0, z1, z2 = (c0 - f[_FS.CNT]) * qd, (c1 - f[_FS.CNT + 1]) * qd, (c2 - f[_FS.CNT + 2]) * qd
        f[_FS.CNT], f[_FS.CNT + 1], f[_FS.CNT + 2] = c0, c1, c2
        half = 0.5 * dt
        vmx, vmy = f[_FS.X] - agx * half, f[_FS.X + 1] - agy * half
        innov0 = innov1 = innov2 = 0.0
        g = k[_K.GRIM]
        for i in range(3):
            zi = z0 if i == 0 else (z1 if i == 1 else z2)
            mu = mu0 if i == 0 else (mu1 if i == 1 else mu2)
            dx, dy = k[_K.D + 2 * i], k[_K.D + 2 * i + 1]
            h0, h1, h2 = dx * c - dy * s, dx * s + dy * c, k[_K.R + i]
            nu = zi - (h0 * vmx + h1 * vmy + h2 * f[_FS.X + 2])
            Ph0 = f[_FS.P] * h0 + f[_FS.P + 1] * h1 + f[_FS.P + 2] * h2
            Ph1 = f[_FS.P + 3] * h0 + f[_FS.P + 4] * h1 + f[_FS.P + 5] * h2
            Ph2 = f[_FS.P + 6] * h0 + f[_FS.P + 7] * h1 + f[_FS.P + 8] * h2
            u = mu - k[_K.MU0]
            ls = k[_K.SPM] * u * zi if u > 0.0 else 0.0
            S = h0 * Ph0 + h1 * Ph1 + h2 * Ph2 + k[_K.RMEAS] + ls * ls
            if i == 0:
                innov0 = nu
            elif i == 1:
                innov1 = nu
            else:
                innov2 = nu
            rf = f[_FS.RIMF + i] + g * (zi - f[_FS.RIMF + i])
            f[_FS.RIMA + i] += g * ((rf - f[_FS.RIMF + i]) / dt - f[_FS.RIMA + i])
            f[_FS.RIMF + i] = rf
            gate = k[_K.GS] * math.sqrt(S) + k[_K.GA] + k[_K.GG] * n[_NS.OUT + i] * dt
            if abs(nu) <= gate:
                n[_NS.INSIDE + i] += 1
                if n[_NS.GATED + i] != 0 and n[_NS.INSIDE + i] >= k[_K.REJ]:
                    n[_NS.GATED + i] = 0
            else:
                n[_NS.INSIDE + i] = 0
                n[_NS.GATED + i] = 1
            if n[_NS.GATED + i] != 0:
                n[_NS.GTICKS + i] += 1
                n[_NS.OUT + i] += 1
                continue
            n[_NS.OUT + i] = 0
            K0, K1, K2 = Ph0 / S, Ph1 / S, Ph2 / S
            f[_FS.X] += K0 * nu
            f[_FS.X + 1] += K1 * nu
            f[_FS.X + 2] += K2 * nu
            vmx += K0 * nu
            vmy += K1 * nu
            for a in range(3):
                Ka = K0 if a == 0 else (K1 if a == 1 else K2)
                f[_FS.P + 3 * a] -= Ka * Ph0
                f[_FS.P + 3 * a + 1] -= Ka * Ph1
                f[_FS.P + 3 * a + 2] -= Ka * Ph2
        # dead reckoning
        f[_FS.DR] += f[_FS.X] * dt
        f[_FS.DR + 1] += f[_FS.X + 1] * dt
        f[_FS.DR + 2] += f[_FS.X + 2] * dt
        f[_FS.WDD] += 0.02 * ((f[_FS.X + 2] - f[_FS.WPREV]) / dt - f[_FS.WDD])
        f[_FS.WPREV] = f[_FS.X + 2]
        f[_FS.AG], f[_FS.AG + 1] = agx, agy
    j = n[_NS.TICK] % hist.shape[0]
    hist[j, 0], hist[j, 1], hist[j, 2] = f[_FS.DR], f[_FS.DR + 1], f[_FS.DR + 2]
    out[_E.INNOV], out[_E.INNOV + 1], out[_E.INNOV + 2] = innov0, innov1, innov2
    if estimate:
        _fused_estimate(f, n, k, out)


# Output layout of `_fused_estimate` (float64): x y phi vx vy phidot ax ay phiddot, var (9),
# a_local (2), var_a_local (2), offset (3), rim (3), ground (3), slip (3), gated (3), innovation (3),
# force (3).
_E = layout("fused estimate", STATE=9, VAR=9, AL=2, VAL=2, OFF=3, RIM=3, GND=3, SLIP=3, GATED=3, INNOV=3,
            FORCE=3)


@njit
def _fused_estimate(f, n, k, out):
    """The estimate from the state into out (also steps the contact-point speeds' low-pass)."""
    phi = f[_FS.DR + 2] - f[_FS.OFF + 2]
    c, s = math.cos(phi), math.sin(phi)
    g = k[_K.GRIM]
    for i in range(3):
        dx, dy = k[_K.D + 2 * i], k[_K.D + 2 * i + 1]
        vi = (dx * c - dy * s) * f[_FS.X] + (dx * s + dy * c) * f[_FS.X + 1] + k[_K.R + i] * f[_FS.X + 2]
        rim = f[_FS.RIMF + i]
        out[_E.GND + i] = vi
        gf = f[_FS.GNDF + i] + g * (vi - f[_FS.GNDF + i])
        f[_FS.GNDF + i] = gf
        out[_E.SLIP + i] = (rim - gf) / max(abs(rim), abs(gf), k[_K.EPS])
        out[_E.RIM + i] = rim
        out[_E.GATED + i] = n[_NS.GATED + i]
        out[_E.FORCE + i] = f[_FS.FORCE + i]
        out[_E.OFF + i] = f[_FS.OFF + i]
    agx, agy = f[_FS.AG], f[_FS.AG + 1]
    va, vxy, vphi = k[_K.VAR], k[_K.VAR + 1], k[_K.VAR + 2]
    out[0], out[1], out[2] = f[_FS.DR] - f[_FS.OFF], f[_FS.DR + 1] - f[_FS.OFF + 1], phi
    out[3], out[4], out[5] = f[_FS.X], f[_FS.X + 1], f[_FS.X + 2]
    out[6], out[7], out[8] = agx, agy, f[_FS.WDD]
    out[_E.VAR], out[_E.VAR + 1], out[_E.VAR + 2] = vxy, vxy, vphi
    out[_E.VAR + 3], out[_E.VAR + 4], out[_E.VAR + 5] = f[_FS.P], f[_FS.P + 4], f[_FS.P + 8]
    out[_E.VAR + 6], out[_E.VAR + 7], out[_E.VAR + 8] = va, va, 1.0
    out[_E.AL], out[_E.AL + 1] = c * agx + s * agy, -s * agx + c * agy
    out[_E.VAL], out[_E.VAL + 1] = va, va


@njit
def _fused_vision(f, n, hist, k, x, y, phi, t_taken_ns):
    """A frame taken at t_taken_ns: the offset's alpha-beta update against the dead reckoning then.
    Returns False if the frame is outside the buffer (rejected)."""
    j = (t_taken_ns - n[_NS.T0]) // int(k[_K.DTNS])
    nh = hist.shape[0]
    if j < 0 or j <= n[_NS.TICK] - nh or j > n[_NS.TICK]:
        n[_NS.VREJ] += 1
        return False
    jj = j % nh
    g = k[_K.VG]
    e0 = (hist[jj, 0] - x) - f[_FS.OFF]
    e1 = (hist[jj, 1] - y) - f[_FS.OFF + 1]
    e2 = wrap_angle_jit((hist[jj, 2] - phi) - f[_FS.OFF + 2])
    # alpha-beta on the offset: a steadily growing offset is a velocity error
    gv = k[_K.VVG] * k[_K.VRATE]
    f[_FS.OFF] += g * e0
    f[_FS.X] -= gv * e0
    f[_FS.OFF + 1] += g * e1
    f[_FS.X + 1] -= gv * e1
    f[_FS.OFF + 2] += g * e2
    f[_FS.X + 2] -= gv * e2
    n[_NS.VUSED] += 1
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
        k = np.zeros(_K.size)
        k[_K.DT], k[_K.RW], k[_K.R:_K.R + 3], k[_K.Q], k[_K.RMEAS] = p.dt, p.r_wheel, p.R, q, r_meas
        k[_K.QV], k[_K.QW] = qa, (p.phiddot_std * p.dt) ** 2   # (rad/s)^2 per tick
        k[_K.MU0], k[_K.SPM], k[_K.GS], k[_K.GA], k[_K.GG] = (p.slip_mu0, p.slip_per_mu, p.gate_sigma,
                                                              p.gate_abs, p.gate_growth)
        k[_K.REJ], k[_K.GRIM] = p.rejoin_ticks, p.dt / (p.rim_filter_s + p.dt)
        k[_K.YAW], k[_K.JW], k[_K.JZ] = p.yaw_model_gain, p.J_wheel, p.J_z
        k[_K.D:_K.D + 6] = [float(v) for row in DRIVE_DIRECTIONS for v in row]
        k[_K.VG], k[_K.VVG], k[_K.VRATE], k[_K.EPS] = p.vision_gain, p.vision_vel_gain, p.vision_rate, p.slip_v_eps
        k[_K.DTNS] = round(p.dt * 1e9)
        k[_K.VAR:_K.VAR + 3] = (p.acc_noise_std ** 2 + p.acc_model_std ** 2,
                                p.vision_std_xy ** 2 * p.vision_gain / 2.0,
                                math.radians(0.5) ** 2 * p.vision_gain / 2.0)
        self._k = k
        self._f = f = np.zeros(_FS.size)
        f[_FS.P:_FS.P + 9] = (1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-3)
        f[_FS.DR:_FS.DR + 3] = p.initial_pose      # dead-reckoned pose
        self._n = n = np.zeros(_NS.size, dtype=np.int64)
        n[_NS.TICK] = -1
        nh = max(2, int(round(p.buffer_time / p.dt)) + 1)
        self._hist = np.empty((nh, 3))
        self._hist[:] = p.initial_pose
        self._out = np.zeros(_E.size)

    # views of the state, for the master and the tests (plain lists)
    @property
    def _rim_f(self) -> list:
        return self._f[_FS.RIMF:_FS.RIMF + 3].tolist()

    @property
    def vision_used(self) -> int:
        return int(self._n[_NS.VUSED])

    @property
    def vision_rejected(self) -> int:
        return int(self._n[_NS.VREJ])

    @property
    def gated_ticks(self) -> list:
        return self._n[_NS.GTICKS:_NS.GTICKS + 3].tolist()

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
            int(t_ns), e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7], e[8], tuple(e[_E.VAR:_E.AL]),
            (e[_E.AL], e[_E.AL + 1]), (e[_E.VAL], e[_E.VAL + 1]), (e[_E.OFF], e[_E.OFF + 1], e[_E.OFF + 2]),
            (e[_E.RIM], e[_E.RIM + 1], e[_E.RIM + 2]), (e[_E.GND], e[_E.GND + 1], e[_E.GND + 2]),
            (e[_E.SLIP], e[_E.SLIP + 1], e[_E.SLIP + 2]),
            (e[_E.GATED] != 0.0, e[_E.GATED + 1] != 0.0, e[_E.GATED + 2] != 0.0),
            (e[_E.INNOV], e[_E.INNOV + 1], e[_E.INNOV + 2]), (e[_E.FORCE], e[_E.FORCE + 1], e[_E.FORCE + 2]))
