"""Accelerometer: the plant's ideal specific force `acc.f` at the mount (sensor frame, gravity
included) plus white noise and a constant per-axis bias drawn once per run (design.md 5).
Defaults: a MEMS part of the ADXL-class, ~0.05 m/s^2 rms noise per 1 kHz sample, bias ~0.1 m/s^2."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim.config.fields import setting


@dataclass(frozen=True)
class AccelerometerParams:
    """[sensors] accelerometer.*: white noise per sample and axis, the std of the constant bias drawn
    per run."""

    noise_std: float = setting(0.05, "m/s^2", ge=0, le=100, plausible=(0.0, 10.0, "accelerometer noise"))
    bias_std: float = setting(0.10, "m/s^2", ge=0, le=100, plausible=(0.0, 10.0, "accelerometer bias"))


class Accelerometer:
    BLOCK = 1000   # noise samples drawn at once: one numpy call a second instead of one a tick

    def __init__(self, rng: np.random.Generator, params: AccelerometerParams = AccelerometerParams()):
        if params.noise_std < 0 or params.bias_std < 0:
            raise ValueError(f"accelerometer: noise_std and bias_std must be >= 0, got {params}")
        self.params = params
        self._rng = rng
        self.bias = rng.normal(0.0, params.bias_std, 3)
        self._b = tuple(float(v) for v in self.bias)
        self._noise: list = []
        self._next = 0

    def sample(self, f_true) -> list[float]:
        if self._next >= len(self._noise):
            self._noise = self._rng.normal(0.0, self.params.noise_std, (self.BLOCK, 3)).tolist()
            self._next = 0
        n = self._noise[self._next]
        self._next += 1
        b = self._b
        return [f_true[0] + b[0] + n[0], f_true[1] + b[1] + n[1], f_true[2] + b[2] + n[2]]
