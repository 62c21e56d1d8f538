"""Vision: the global pose (x, y, phi) from the overhead/omni camera at 30 Hz, with Gaussian noise,
a fixed latency and occasional dropped frames (design.md 5). Each sample carries the time the
frame was taken; it is delivered `latency` later."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from cosim.config.fields import setting


@dataclass(frozen=True)
class VisionParams:
    """[sensors] vision.*: the camera's rate, latency, noise and frame loss (design.md 5)."""

    rate_hz: float = setting(30.0, "Hz", gt=0, le=1000, plausible=(1.0, 1000.0, "vision frame rate"))
    latency_s: float = setting(0.070, "s", ge=0, le=10, plausible=(0.0, 1.0, "vision latency"))
    sigma_xy: float = setting(0.010, "m", ge=0, le=10, plausible=(0.0, 1.0, "vision position noise"))
    sigma_phi: float = setting(math.radians(0.5), "rad", ge=0, le=3.2,
                               plausible=(0.0, math.pi, "vision heading noise"))
    drop_probability: float = setting(0.05, "", ge=0, le=0.999, plausible=(0.0, 0.99, "share of frames lost"))


@dataclass(frozen=True)
class VisionSample:
    x: float
    y: float
    phi: float
    t_taken_ns: int
    latency_ns: int


class Vision:
    """Call `step(t_ns, x, y, phi)` every tick with the true pose; it returns the samples that arrive
    at this tick (a list, usually empty). Frames are taken on a fixed 30 Hz grid in integer ns."""

    def __init__(self, rng: np.random.Generator, params: VisionParams = VisionParams()):
        if not (params.rate_hz > 0 and params.latency_s >= 0 and 0 <= params.drop_probability < 1):
            raise ValueError(f"vision: invalid parameters {params}")
        self.params = params
        self._rng = rng
        self._period_ns = round(1e9 / params.rate_hz)
        self._latency_ns = round(params.latency_s * 1e9)
        self._next_frame_ns = 0
        self._in_flight: deque[VisionSample] = deque()

    def step(self, t_ns: int, x: float, y: float, phi: float) -> list[VisionSample]:
        p = self.params
        if t_ns >= self._next_frame_ns:
            # Draw the noise even for a dropped frame, so that one drop does not shift all later noise.
            nx, ny, nphi = self._rng.normal(0.0, 1.0, 3)
            dropped = self._rng.random() < p.drop_probability
            if not dropped:
                self._in_flight.append(
                    VisionSample(x + p.sigma_xy * nx, y + p.sigma_xy * ny, phi + p.sigma_phi * nphi,
                                 t_ns, self._latency_ns))
            self._next_frame_ns += self._period_ns
        out = []
        while self._in_flight and self._in_flight[0].t_taken_ns + self._latency_ns <= t_ns:
            out.append(self._in_flight.popleft())
        return out
