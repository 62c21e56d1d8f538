"""The phimaker (report ch. 3): the heading trajectory, on the same principle as the planner.

One axis, no synchronisation: the heading error is wrapped to (-pi, pi] (the short way round) and
fed to the planner's `calculate_time`, with the planner's convergence test in rad and rad/s. The
report gives no code for it; the thresholds are the planner's (eps_position 0.005 rad = 0.29 deg,
eps_velocity2 0.3 rad/s for "converged") and the same options (clamp, hysteresis) apply.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cosim.errors import CosimError, require_finite
from cosim.motion.options import PlannerOptions
from cosim.motion.kinematics import wrap_angle
from cosim.motion.planner import calculate_time



@dataclass(slots=True)
class PhiOutput:
    """One tick of the phimaker: angular acceleration (rad/s^2), case (report numbers, -1 when
    converged), overshootflag (0..3, for the parking brake) and ETA (s)."""

    phiddot: float
    case: int
    overshoot: int
    eta: float


class PhiMaker:
    """Heading trajectory generator; state (last case, for the hysteresis option) in the object."""

    def __init__(self, options: PlannerOptions | None = None):
        self.opt = options if options is not None else PlannerOptions()
        self.case = -1

    def step(self, phi_ref: float, phi: float, phidot: float, w_max: float, dw_max: float,
             phidot_ref: float = 0.0) -> PhiOutput:
        """Target heading phi_ref (rad) and final rate phidot_ref (rad/s), current phi and phidot,
        limits w_max (rad/s) and dw_max (rad/s^2) -> PhiOutput. Raises CosimError on bad input."""
        if not math.isfinite(phi_ref + phi + phidot + w_max + dw_max + phidot_ref):
            for name, v in (("phi_ref", phi_ref), ("phi", phi), ("phidot", phidot), ("w_max", w_max),
                            ("dw_max", dw_max), ("phidot_ref", phidot_ref)):
                require_finite(f"phimaker.{name}", v)
        if not (w_max > 0.0 and dw_max > 0.0):
            raise CosimError(f"phimaker: w_max and dw_max must be > 0, got w_max={w_max!r}, dw_max={dw_max!r}")
        o = self.opt
        err = wrap_angle(phi_ref - phi)
        if abs(err) <= o.eps_position and abs(phidot_ref - phidot) < o.eps_velocity2:
            q = (phidot_ref - phidot) / o.sample_time
            q = dw_max if q > dw_max else (-dw_max if q < -dw_max else q)
            self.case = -1
            return PhiOutput(q, -1, 0, abs(phidot_ref - phidot) / dw_max)
        h = o.hysteresis_band if (o.hysteresis and self.case == 3) else 0.0
        eta, q, flag, case, _ = calculate_time(err, phidot, phidot_ref, w_max, dw_max, o.eps_position,
                                               o.eps_velocity, o.sample_time, h, o.eta_unconverged,
                                               not o.no_cruise_overshoot)
        if o.clamp_accel:
            q = dw_max if q > dw_max else (-dw_max if q < -dw_max else q)
        self.case = case
        return PhiOutput(q, case, flag, eta)
