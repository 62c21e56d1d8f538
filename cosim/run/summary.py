"""What a run reports: the `Summary` (time to target, errors, slip, motion quality, speed) and the
observer that gathers it tick by tick from the blocks' outputs (ground truth, never for control)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.analysis.quality import MotionQuality


@dataclass
class Summary:
    scenario: str
    seed: int
    sim_time_s: float
    wall_time_s: float
    time_to_target_s: float | None
    final_error_m: float
    peak_wheel_slip: float
    lowest_safety_factor: float
    completed: bool
    log_path: str | None
    error: str | None = None
    overshoot_m: float = 0.0            # past the target along the line to it (cosim.analysis.quality)
    max_lateral_m: float = 0.0          # off that line
    heading_excursion_rad: float = 0.0  # largest |phi - phi_ref|
    peak_slip_after_50ms: float = 0.0   # true wheel slip, after the first 50 ms
    given_back_m: float = 0.0           # largest retreat along the line (e.g. to a push)
    longest_spin_s: float = 0.0         # longest spin or lock (|true slip| > 0.5), 50 ms after the start
                                        # and after each change of the floor (cosim.analysis.quality)

    @property
    def real_time_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else float("inf")

    def rows(self) -> list[tuple[str, str]]:
        ttt = "not reached" if self.time_to_target_s is None else f"{self.time_to_target_s:.3f} s"
        return [
            ("scenario", f"{self.scenario} (seed {self.seed})"),
            ("simulated", f"{self.sim_time_s:.3f} s" + ("" if self.completed else " (stopped early)")),
            ("time to target", ttt),
            ("final position error", f"{self.final_error_m * 1000:.1f} mm"),
            ("peak wheel slip", f"{self.peak_wheel_slip:.3f}"),
            ("lowest safety factor", f"{self.lowest_safety_factor:.2f}"),
            ("overshoot / max |lateral|", f"{self.overshoot_m * 1000:.1f} mm / {self.max_lateral_m * 1000:.1f} mm"),
            ("heading excursion", f"{math.degrees(self.heading_excursion_rad):.2f} deg"),
            ("longest spin or lock", f"{self.longest_spin_s * 1000:.0f} ms"),
            ("real-time factor", f"{self.real_time_factor:.3g}x"),
            ("log", self.log_path or "(none)"),
        ]

    def as_dict(self, description: str = "") -> dict:
        """The summary as `cosim run --json` prints it."""
        return {"scenario": self.scenario, "description": description, "seed": self.seed,
                "simulated_s": self.sim_time_s, "wall_s": self.wall_time_s,
                "real_time_factor": self.real_time_factor, "completed": self.completed,
                "time_to_target_s": self.time_to_target_s, "final_error_m": self.final_error_m,
                "peak_wheel_slip": self.peak_wheel_slip, "lowest_safety_factor": self.lowest_safety_factor,
                "log": self.log_path, "error": self.error}

    def table(self) -> str:
        w = max(len(k) for k, _ in self.rows())
        return "\n".join(f"  {k:<{w}}  {v}" for k, v in self.rows())


class SummaryObserver:
    """Per tick: peak wheel slip, lowest safety factor, motion quality (cosim.analysis.quality), and the time
    the robot reached its target (within 1 cm and 5 cm/s, and stayed)."""

    def __init__(self, blocks):
        self.plant, self.inputs = blocks["plant"], blocks["inputs"]
        self.planner, self.drift = blocks["planner"], blocks["drift"]
        self.peak_slip = 0.0
        self.min_safety_factor = 1.0
        self.quality = MotionQuality()
        self.t_target: int | None = None
        self._mu_scale = tuple(self.inputs.mu_scale)

    def observe(self, t_ns: int) -> None:
        p = self.plant
        x, y, slip = p.x, p.y, p.slip
        tx, ty = self.inputs.target[0], self.inputs.target[1]
        self.peak_slip = max(self.peak_slip, max(abs(v) for v in slip))
        self.min_safety_factor = min(self.min_safety_factor, self.planner.out.safety_factor)
        ms = self.inputs.mu_scale
        if ms[0] != self._mu_scale[0] or ms[1] != self._mu_scale[1] or ms[2] != self._mu_scale[2]:
            self._mu_scale = tuple(ms)
            self.quality.surface_changed(t_ns)
        self.quality.update(t_ns, x, y, p.phi, (tx, ty), self.drift.ref_p[2], slip)
        on_target = math.hypot(x - tx, y - ty) < 0.01 and math.hypot(p.vx, p.vy) < 0.05
        if on_target and self.t_target is None:
            self.t_target = t_ns
        elif not on_target:
            self.t_target = None
