"""The trajectory preprocessor (report ch. 3, figure 3.1): the limits the planner and phimaker get,
per mode (driving or dribbling).

Where the numbers come from. The report gives no table; its simulations use a_max = 1 m/s^2 and
v_max = 1 m/s (ch. 4: case 3 starts at 1 s with a_max 1) and v_max = 0.5 m/s (7.4.4); design.md 7
puts the planner's range at a_max 1, v_max 0.5..2. Hence driving: v_max 2.0 m/s, a_max 1.0 m/s^2;
dribbling ("other maximal values", ch. 3, numbers not given): v_max 0.5 m/s and, our assumption, half
the acceleration, 0.5 m/s^2, so the ball stays at the robot. Both are well under the traction
limit of design.md 7 (about 0.5 mu g = 3.9 m/s^2). Rotation (phimaker) limits are not in the report
either: 4 rad/s and 8 rad/s^2 driving, 2 rad/s and 4 rad/s^2 dribbling (assumptions).
The traction controller scales a_max after this block (report 7.1), inside the planner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.errors import CosimError


@dataclass(frozen=True, slots=True)
class MotionLimits:
    """Limits of one mode: v_max (m/s), a_max (m/s^2), w_max (rad/s), dw_max (rad/s^2)."""

    v_max: float
    a_max: float
    w_max: float
    dw_max: float

    def __post_init__(self):
        for name in ("v_max", "a_max", "w_max", "dw_max"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise CosimError(f"limits.{name}: expected a finite value > 0, got {v!r}")


DRIVING = MotionLimits(v_max=2.0, a_max=1.0, w_max=4.0, dw_max=8.0)
DRIBBLING = MotionLimits(v_max=0.5, a_max=0.5, w_max=2.0, dw_max=4.0)


class TrajectoryPreprocessor:
    """Chooses the limits of the current mode; `limits(dribbling)` per tick."""

    def __init__(self, driving: MotionLimits = DRIVING, dribbling: MotionLimits = DRIBBLING):
        self.driving = driving
        self.dribbling = dribbling

    def limits(self, dribbling: bool = False) -> MotionLimits:
        """The limits for the mode: dribbling (the report's turn flag = 1) or driving."""
        return self.dribbling if dribbling else self.driving
