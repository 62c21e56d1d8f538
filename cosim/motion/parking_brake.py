"""The parking brake after the trajectory planner (report ch. 3 and section 4.2.1).

It passes the planner's accelerations through and multiplies an axis by `gain` (3 in the report)
when that axis's overshootflag is 3: the planner's estimate says the robot will overshoot, so it
brakes harder than a_max. Flags 0, 1 and 2 pass unchanged. `enable` is the Simulink model's
"control enable" input (appendix B sets it to 1).
"""

from __future__ import annotations


def parking_brake(
    ax: float, ay: float, overshoot_x: int, overshoot_y: int, gain: float = 3.0, enable: bool = True
) -> tuple[float, float]:
    """Return (ax, ay) in m/s^2 after the parking brake: an axis with overshootflag 3 is amplified."""
    if enable:
        if overshoot_x == 3:
            ax = gain * ax
        if overshoot_y == 3:
            ay = gain * ay
    return ax, ay
