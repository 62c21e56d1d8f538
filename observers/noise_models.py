"""Sensor models (design.md 5) and the Kalman noise matrices derived from them.

Measurement noise comes from the sensors, not from tuning:
  * encoders: counts = floor(angle * N / 2pi). Reading a count back at the middle of its bin
    (counts + 1/2) removes the floor's half-count bias and leaves a uniform error of one step q, i.e.
    a variance q^2 / 12 per wheel angle, white once the wheel moves more than a count per tick. Through
    T_out this gives the variance of the odometry pose (x, y, phi).
  * vision: Gaussian, the stated std.
Process noise is a motion model (white jerk) whose spectral density, and the random walk of the
odometry offset, are set from two stated design figures (see `ObserverTuning`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim.config.fields import setting, validate
from cosim.config.physical import PLANT, plant_vec3
from cosim.motion.kinematics import Kinematics

#: Default accelerometer mount, the plant FMU's acc.r and acc.rpy: 0.12 m forward, 0.05 m right,
#: 0.10 m up. As on the real robot (report ch. 3) the sensor's x axis points along the body's z axis:
#: pitch = -90 deg puts sensor x on body +z; the 0.3 rad roll then turns the sensor's y/z axes about
#: body z. At pitch = -90 deg roll and yaw are not separable (gimbal lock), so compare mounts by their
#: DCM, not by rpy.
DEFAULT_ACC_R = plant_vec3("acc.r")
DEFAULT_ACC_RPY = plant_vec3("acc.rpy")


@dataclass(frozen=True)
class SensorModel:
    """The sensor models of design.md 5, with their defaults. Validated on construction."""

    dt: float = setting(1e-3, "s", gt=0, doc="encoder / accelerometer / observer period")
    counts_per_rev: float = setting(24000.0, gt=0, doc="encoder counts per wheel turn (2000 per motor turn x 12)")
    r_wheel: float = setting(PLANT["r_wheel"], "m", gt=0)
    R: tuple[float, float, float] = setting(plant_vec3("R"), "m", gt=0, doc="wheel distances to the centre")
    vision_std_xy: float = setting(0.010, "m", gt=0)
    vision_std_phi: float = setting(math.radians(0.5), "rad", gt=0)
    vision_latency: float = setting(0.070, "s", ge=0, doc="nominal; each sample carries its own t_taken")
    vision_rate: float = setting(30.0, "Hz", gt=0)
    acc_noise_std: float = setting(0.05, "m/s^2", ge=0, doc="per sample, per axis")
    acc_bias_std: float = setting(0.10, "m/s^2", ge=0, doc="std of the constant per-axis bias")
    acc_r: tuple[float, float, float] = setting(DEFAULT_ACC_R, "m", doc="mount position in the local frame")
    acc_rpy: tuple[float, float, float] = setting(DEFAULT_ACC_RPY, "rad", doc="mount rotation (roll, pitch, yaw)")
    g: float = setting(PLANT["g"], "m/s^2", gt=0)

    def __post_init__(self):
        validate(self, "")   # cosim.config.fields: the ranges above, three numbers where a tuple

    @property
    def rim_step(self) -> float:
        """Rim travel of one encoder count (m)."""
        return 2.0 * math.pi * self.r_wheel / self.counts_per_rev

    @property
    def kinematics(self) -> Kinematics:
        return Kinematics(self.R)


def odometry_pose_var(model: SensorModel) -> np.ndarray:
    """Variance of the encoder pose (x, y, phi) from count quantization: T_out diag(q^2/12) T_out^T.

    The x/y part is rotated into the global frame by the heading; both axes get the larger eigenvalue
    of the local 2x2 block (exact for equal R, where the block is isotropic; conservative otherwise).
    """
    var_rim = model.rim_step**2 / 12.0
    T = model.kinematics.M_inv
    cov = var_rim * (T @ T.T)
    xy = float(np.linalg.eigvalsh(cov[:2, :2]).max())
    return np.array([xy, xy, cov[2, 2]])


def vision_var(model: SensorModel) -> np.ndarray:
    """Variance of a vision pose sample (x, y, phi)."""
    return np.array([model.vision_std_xy**2, model.vision_std_xy**2, model.vision_std_phi**2])


@dataclass(frozen=True)
class ObserverTuning:
    """The two motion-model figures (everything else follows from `SensorModel`).

    jerk_psd: spectral density q of the white jerk per axis (x, y in m^2/s^5, phi in rad^2/s^5).
        It trades the encoder quantization noise against lag. With the default encoders:
            q      1      3      10     30   m^2/s^5
            lag    11     10     8      7    ms (63 % of an acceleration step)
            noise  0.039  0.062  0.10   0.16 m/s^2 (white-quantization model)
            bound  0.67   0.97   1.44   2.11 m/s^2 (worst case of the real, correlated quantization)
        q = 1 is the default: the bound is what the slip threshold must clear (a wheel turning at a
        near-integer count rate makes a slow sawtooth that the white model does not cover), and 11 ms
        lag still leaves slip detection well inside 20 ms (see `steady_state_design`).
        Phi uses q scaled by its larger quantization variance (x12.5), which gives the same lag.
    offset_recovery_time: time (s) within which vision pulls a jump of the odometry offset (slip)
        back to under 5 % (three time constants). Sets the offset's random walk; see `offset_q`.
    """

    jerk_psd: tuple[float, float, float] = setting((1.0, 1.0, 12.5), gt=0, doc="white jerk density x, y, phi")
    offset_recovery_time: float = setting(0.5, "s", gt=0)

    def __post_init__(self):
        validate(self, "")


def jerk_q(dt: float, q: float) -> np.ndarray:
    """3x3 discrete process noise of (position, velocity, acceleration) for white jerk of density q
    (filterpy's Q_continuous_white_noise: [[dt^5/20, dt^4/8, dt^3/6], ...] * q)."""
    from cosim.results_cache import cached, key_of

    def compute():
        from filterpy.common import Q_continuous_white_noise   # imports scipy.stats: ~1 s

        return Q_continuous_white_noise(dim=3, dt=dt, spectral_density=q)

    return cached("jerk-q", key_of(dt, q), compute).copy()


def offset_q(model: SensorModel, tuning: ObserverTuning) -> np.ndarray:
    """Per-tick random-walk variance of the odometry offset (x, y, phi), from the vision noise.

    A random walk of variance Qv per frame observed with variance Rv has the steady-state gain K with
    K^2 / (1 - K) = Qv / Rv. Choosing the time constant tau = recovery_time / 3 fixes
    K = 1 - exp(-T_frame / tau), hence Qv, and Q per tick = Qv * dt / T_frame.
    """
    t_frame = 1.0 / model.vision_rate
    tau = tuning.offset_recovery_time / 3.0
    K = 1.0 - math.exp(-t_frame / tau)
    ratio = K * K / (1.0 - K)
    return vision_var(model) * ratio * model.dt / t_frame
