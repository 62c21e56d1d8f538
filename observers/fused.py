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

Plain floats per tick (no numpy): the filter has 3 states and 3 scalar updates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields


from cosim.errors import CosimError, require_finite
from cosim.motion.kinematics import DRIVE_DIRECTIONS, wrap_angle


@dataclass(frozen=True)
class FusedParams:
    """Tuning of the fused observer. Noise figures are the sensors' (design.md 5); the rest chosen."""

    dt: float = 1e-3                      # s
    r_wheel: float = 0.05                 # m
    R: tuple[float, float, float] = (0.20, 0.20, 0.20)
    counts_per_rev: float = 24000.0
    acc_noise_std: float = 0.05           # m/s^2 per sample
    acc_model_std: float = 0.03           # m/s^2: mount/lever-arm/bias residual, treated as white
    phiddot_std: float = 0.5              # rad/s^2: error of the yaw model (contact-force moment)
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
    slip_v_eps: float = 0.3               # m/s, slip denominator floor: below it slip is measured
                                          # as a speed difference (quantization, standstill)
    yaw_model_gain: float = 1.0           # 1: phidot predicted from the contact-force moment; 0: none
    J_wheel: float = 0.002545             # kg m^2, wheel + reflected rotor (the plant's model)
    J_z: float = 0.5                      # kg m^2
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


class FusedObserver:
    """Call `step(t_ns, counts, vision, a_local_acc)` once per tick; returns a `FusedEstimate`.

    a_local_acc is the compensated accelerometer (ax, ay) in the local frame (m/s^2); vision an
    iterable of samples with x, y, phi, t_taken_ns that arrived this tick."""

    def __init__(self, p: FusedParams | None = None):
        self.p = p = p if p is not None else FusedParams()
        self._q = 2.0 * math.pi * p.r_wheel / p.counts_per_rev     # rim length of one count (m)
        self._r_meas = 2.0 * (self._q / p.dt) ** 2 / 12.0           # two quantized counts per speed
        qa = (p.acc_noise_std ** 2 + p.acc_model_std ** 2) * p.dt * p.dt
        self._Qv = qa
        self._Qw = (p.phiddot_std * p.dt) ** 2                      # (rad/s)^2 per tick
        self._X = [0.0, 0.0, 0.0]
        self._P = [[1e-4, 0.0, 0.0], [0.0, 1e-4, 0.0], [0.0, 0.0, 1e-3]]
        self._dr = list(p.initial_pose)     # dead-reckoned pose
        self._off = [0.0, 0.0, 0.0]
        self._n = max(2, int(round(p.buffer_time / p.dt)) + 1)
        self._hist = [tuple(p.initial_pose)] * self._n
        self._tick = -1
        self._t0 = 0
        self._dt_ns = round(p.dt * 1e9)
        self._counts = None
        self._rim_f = [0.0, 0.0, 0.0]
        self._gnd_f = [0.0, 0.0, 0.0]
        self._rim_acc = [0.0, 0.0, 0.0]
        self._force = [0.0, 0.0, 0.0]   # contact forces from the motor torques (N)   # contact-point speeds through the same low-pass as the rims
        self._g_rim = p.dt / (p.rim_filter_s + p.dt)
        self._gated = [False, False, False]
        self._inside = [0, 0, 0]
        self._out_ticks = [0, 0, 0]
        self._w_prev = 0.0
        self._wdd = 0.0
        self._a_g = (0.0, 0.0)
        self._d = tuple((float(a), float(b)) for a, b in DRIVE_DIRECTIONS)
        self._var_const = (p.acc_noise_std ** 2 + p.acc_model_std ** 2, p.vision_std_xy ** 2 * p.vision_gain / 2.0,
                           math.radians(0.5) ** 2 * p.vision_gain / 2.0)
        self.vision_used = 0
        self.vision_rejected = 0
        self.gated_ticks = [0, 0, 0]

    def step(self, t_ns: int, counts, vision, a_local_acc, mu_used=(0.0, 0.0, 0.0),
             tau_wheel=None) -> FusedEstimate:
        """mu_used: per wheel, the friction its force uses (|f_i| / N_i, from the last command); its
        expected slip widens that wheel's measurement noise (`slip_per_mu`). tau_wheel: the wheel
        torques (N m) of the last step, from the measured motor currents (None: no yaw model)."""
        p, X, P = self.p, self._X, self._P
        dt = p.dt
        if self._tick < 0:
            self._t0, self._tick = int(t_ns), 0
            self._counts = [float(c) for c in counts]
            innov = (0.0, 0.0, 0.0)
        else:
            self._tick += 1
            phi = self._dr[2] - self._off[2]
            c, s = math.cos(phi), math.sin(phi)
            ax_l, ay_l = float(a_local_acc[0]), float(a_local_acc[1])
            agx, agy = c * ax_l - s * ay_l, s * ax_l + c * ay_l
            # predict
            X[0] += agx * dt
            X[1] += agy * dt
            if tau_wheel is not None:
                r, Jw = p.r_wheel, p.J_wheel
                alpha = 0.0
                for i in range(3):
                    F = self._force[i] = (tau_wheel[i] - Jw * self._rim_acc[i] / r) / r
                    alpha += p.R[i] * F
                X[2] += p.yaw_model_gain * alpha / p.J_z * dt
            P[0][0] += self._Qv
            P[1][1] += self._Qv
            P[2][2] += self._Qw
            # rim speeds over the tick, compared at mid-tick
            qd = self._q / dt
            prev = self._counts
            z = [(float(counts[i]) - prev[i]) * qd for i in range(3)]
            self._counts = [float(v) for v in counts]
            half = 0.5 * dt
            vmx, vmy = X[0] - agx * half, X[1] - agy * half
            innov = [0.0, 0.0, 0.0]
            g = self._g_rim
            for i in range(3):
                dx, dy = self._d[i]
                h0, h1, h2 = dx * c - dy * s, dx * s + dy * c, p.R[i]
                nu = z[i] - (h0 * vmx + h1 * vmy + h2 * X[2])
                Ph0 = P[0][0] * h0 + P[0][1] * h1 + P[0][2] * h2
                Ph1 = P[1][0] * h0 + P[1][1] * h1 + P[1][2] * h2
                Ph2 = P[2][0] * h0 + P[2][1] * h1 + P[2][2] * h2
                u = mu_used[i] - p.slip_mu0
                ls = p.slip_per_mu * u * z[i] if u > 0.0 else 0.0
                S = h0 * Ph0 + h1 * Ph1 + h2 * Ph2 + self._r_meas + ls * ls
                innov[i] = nu
                rf = self._rim_f[i] + g * (z[i] - self._rim_f[i])
                self._rim_acc[i] += g * ((rf - self._rim_f[i]) / dt - self._rim_acc[i])
                self._rim_f[i] = rf
                gate = p.gate_sigma * math.sqrt(S) + p.gate_abs + p.gate_growth * self._out_ticks[i] * dt
                inside = abs(nu) <= gate
                if inside:
                    self._inside[i] += 1
                    if self._gated[i] and self._inside[i] >= p.rejoin_ticks:
                        self._gated[i] = False
                else:
                    self._inside[i] = 0
                    self._gated[i] = True
                if self._gated[i]:
                    self.gated_ticks[i] += 1
                    self._out_ticks[i] += 1
                    continue
                self._out_ticks[i] = 0
                K0, K1, K2 = Ph0 / S, Ph1 / S, Ph2 / S
                X[0] += K0 * nu
                X[1] += K1 * nu
                X[2] += K2 * nu
                vmx += K0 * nu
                vmy += K1 * nu
                Kv = (K0, K1, K2)
                Ph = (Ph0, Ph1, Ph2)
                for a in range(3):
                    Pa = P[a]
                    for b in range(3):
                        Pa[b] -= Kv[a] * Ph[b]
            # dead reckoning
            self._dr[0] += X[0] * dt
            self._dr[1] += X[1] * dt
            self._dr[2] += X[2] * dt
            self._wdd += 0.02 * ((X[2] - self._w_prev) / dt - self._wdd)
            self._w_prev = X[2]
            self._a_g = (agx, agy)
        self._hist[self._tick % self._n] = (self._dr[0], self._dr[1], self._dr[2])
        for v in vision or ():
            self._vision(v)
        return self._estimate(int(t_ns), innov)

    def _vision(self, v) -> None:
        j = (int(v.t_taken_ns) - self._t0) // self._dt_ns
        if j < 0 or j <= self._tick - self._n or j > self._tick:
            self.vision_rejected += 1
            return
        dr = self._hist[j % self._n]
        g = self.p.vision_gain
        o = self._off
        e = ((dr[0] - v.x) - o[0], (dr[1] - v.y) - o[1], wrap_angle((dr[2] - v.phi) - o[2]))
        # alpha-beta on the offset: a steadily growing offset is a velocity error
        gv = self.p.vision_vel_gain * self.p.vision_rate
        for k in range(3):
            o[k] += g * e[k]
            self._X[k] -= gv * e[k]
        self.vision_used += 1

    def _estimate(self, t_ns: int, innov) -> FusedEstimate:
        p, X, o = self.p, self._X, self._off
        phi = self._dr[2] - o[2]
        c, s = math.cos(phi), math.sin(phi)
        ground, slip = [0.0] * 3, [0.0] * 3
        for i in range(3):
            dx, dy = self._d[i]
            vi = (dx * c - dy * s) * X[0] + (dx * s + dy * c) * X[1] + p.R[i] * X[2]
            rim = self._rim_f[i]
            ground[i] = vi
            gf = self._gnd_f[i] = self._gnd_f[i] + self._g_rim * (vi - self._gnd_f[i])
            slip[i] = (rim - gf) / max(abs(rim), abs(gf), p.slip_v_eps)
        agx, agy = self._a_g
        va, vxy, vphi = self._var_const
        P = self._P
        # plain tuples, not numpy arrays: this runs every tick (~10 us of numpy otherwise)
        return FusedEstimate(
            t_ns, self._dr[0] - o[0], self._dr[1] - o[1], phi, X[0], X[1], X[2], agx, agy, self._wdd,
            (vxy, vxy, vphi, P[0][0], P[1][1], P[2][2], va, va, 1.0),
            (c * agx + s * agy, -s * agx + c * agy), (va, va), (o[0], o[1], o[2]),
            tuple(self._rim_f), tuple(ground), tuple(slip), tuple(self._gated), tuple(innov),
            tuple(self._force))
