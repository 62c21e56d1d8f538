"""Wheel encoders: Maxon HEDL 5540, 500 CPT quadrature (x4 = 2000 counts per motor turn) on the motor
shaft, times the 12:1 gearhead = 24 000 counts per wheel turn, sampled at 1 kHz (design.md 5)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class EncoderParams:
    counts_per_motor_rev: int = 2000
    gear_ratio: float = 12.0

    @property
    def counts_per_wheel_rev(self) -> float:
        return self.counts_per_motor_rev * self.gear_ratio

    @property
    def rad_per_count(self) -> float:
        """Wheel angle of one count (rad); quantization step of the measurement."""
        return 2.0 * math.pi / self.counts_per_wheel_rev


class Encoders:
    """counts_i = floor(angle_i * counts_per_wheel_rev / 2 pi): ideal quantization, no noise."""

    def __init__(self, params: EncoderParams = EncoderParams()):
        self.params = params
        self._scale = params.counts_per_wheel_rev / (2.0 * math.pi)

    def sample(self, angles) -> list[int]:
        s = self._scale
        return [math.floor(a * s) for a in angles]
