"""The traction controller of report ch. 7: slip detection (listing 7.2) and the safety-factor
controller (figure 7.2, listing 7.8) that scales a_max in [sf_min, 1].

Per tick the planner does, as listings 7.2-7.7 do:
  1. raw slip flags per axis, e.g. ``detect_slip(a_meas, a_in, eps)`` (or from an observer);
  2. ``TractionController.mask_slip`` ignores slip near v_max, using the previous tick's cases
     (3 or 5, or 21 within `roundmax` ticks of a 3/5) and updates the roundmax counters;
  3. ``TractionController.control(a_max, slip)`` once (x) and, only if that returned 0, again (y);
     each call multiplies a_max by the new safety factor.
Pure Python on floats; all state is in the object.
"""

from __future__ import annotations

from cosim.motion.options import TractionOptions


def detect_slip(a_meas: float, a_in: float, eps: float = 0.2, one_sided: bool = False) -> bool:
    """Listing 7.2: slip when the measured and commanded accelerations (m/s^2) differ by >= eps.

    one_sided (named fix, closed loop): only a shortfall counts, i.e. the body accelerates less than
    commanded in the commanded direction. A body accelerating *more* than a_in is the feedback
    catching up an earlier lag, not a wheel losing grip; the symmetric test flags it as slip.
    """
    if one_sided:
        return (a_in - a_meas if a_in >= 0.0 else a_meas - a_in) >= eps
    return abs(a_meas - a_in) >= eps


class TractionController:
    """State of the report's `struct traction` (listing 7.1) and the two routines acting on it.

    Attributes (the report's names): sf_last (safety factor of the last call), dif_sf_last (its last
    change), a_max_last (a_max after the last call, m/s^2), roundmax_x, roundmax_y (listing 7.2
    counters), hold (ticks left of the section 7.5 hold, only with options.hold).
    """

    __slots__ = ("opt", "sf_last", "dif_sf_last", "a_max_last", "roundmax_x", "roundmax_y", "hold",
                 "settle")

    def __init__(self, options: TractionOptions | None = None):
        self.opt = options if options is not None else TractionOptions()
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: safety factor 1, no correction going on."""
        self.sf_last = 1.0
        self.dif_sf_last = 0.0
        self.a_max_last = 0.0
        self.roundmax_x = 0
        self.roundmax_y = 0
        self.hold = 0
        self.settle = 0

    def mask_slip(self, slip_x: bool, slip_y: bool, case_x: int, case_y: int) -> tuple[bool, bool]:
        """Listing 7.2 after the threshold test: ignore slip while driving near v_max.

        case_x, case_y are the planner's cases of the previous tick. Cases 3 and 5 clear the flag and
        set roundmax; any other case decrements it (without floor, as the listing does); case 21
        with roundmax > 0 also clears the flag (21 alternates with 3/5 in the chatter of ch. 5).
        """
        n = self.opt.roundmax
        if case_x == 3 or case_x == 5:
            slip_x = False
            self.roundmax_x = n
        else:
            self.roundmax_x -= 1
        if case_y == 3 or case_y == 5:
            slip_y = False
            self.roundmax_y = n
        else:
            self.roundmax_y -= 1
        if case_x == 21 and self.roundmax_x > 0:
            slip_x = False
        if case_y == 21 and self.roundmax_y > 0:
            slip_y = False
        return slip_x, slip_y

    def control(self, a_max: float, slip: bool) -> tuple[float, int]:
        """Listing 7.8 `traction_control`: new safety factor from the last one, its last change and
        the slip flag; returns (safety_factor * a_max, ret).

        ret is the listing's return code: 0 no slip and factor near 1 (nothing done), 1 slip with the
        factor near 1, 2 no slip during a correction (factor raised), 3 slip during a correction.
        The planner treats ret != 0 as "controlled" and then skips the call for the other axis.
        """
        o = self.opt
        sf_last = self.sf_last
        dif = self.dif_sf_last
        if o.settle and self.settle > 0:  # a decrease is still taking effect: judge it later
            self.settle -= 1
            if slip:
                self.a_max_last = sf_last * a_max
                self.dif_sf_last = 0.0  # unchanged this tick, as sf - sf_last
                if o.hold:
                    self.hold = o.hold_ticks
                return self.a_max_last, 3
        if sf_last > 1.0 - o.eps_sf_last:  # previous factor near 1
            if slip:
                if dif >= o.eps_dsf_last:  # smaller positive correction
                    sf = 1.0 - abs(dif / 2.0)
                else:  # correction nearly 0: standard decrease
                    sf = 1.0 - o.eps_stand_val
                ret = 1
            else:
                sf = 1.0
                ret = 0
        elif slip:  # a correction is going on and the robot still slips
            if dif >= o.eps_dsf_last:
                sf = sf_last - abs(dif / 2.0)
            elif dif <= -o.eps_dsf_last:  # last decrease was too small: double it
                sf = sf_last - 2.0 * abs(dif)
            else:
                sf = sf_last - o.eps_stand_val
            ret = 3
        elif o.hold and self.hold > 0:  # section 7.5: wait before positive corrections
            sf = sf_last
            ret = 2
        else:  # no slip: raise the factor
            if dif >= o.eps_dsf_last:
                sf = sf_last + 2.0 * abs(dif)
            elif dif <= -o.eps_dsf_last:
                sf = sf_last + abs(dif / 2.0)
            else:  # standard positive correction: half the remaining way to 1
                sf = sf_last + abs((1.0 - sf_last) / 2.0)
            ret = 2
        if o.hold:
            if slip:
                self.hold = o.hold_ticks
            elif self.hold > 0:
                self.hold -= 1
        if sf > 1.0:
            sf = 1.0
        elif sf < o.sf_min:
            sf = o.sf_min
        if o.settle and sf < sf_last:
            self.settle = o.settle_ticks
        a_max = sf * a_max
        self.sf_last = sf
        self.dif_sf_last = sf - sf_last
        self.a_max_last = a_max
        return a_max, ret
