"""The traction controller of report ch. 7: slip detection (listing 7.2) and the safety-factor
controller (figure 7.2, listing 7.8) that scales a_max in [sf_min, 1].

Per tick the planner does, as listings 7.2-7.7 do:
  1. raw slip flags per axis, e.g. ``detect_slip(a_meas, a_in, eps)`` (or from an observer);
  2. ``TractionController.mask_slip`` ignores slip near v_max, using the previous tick's cases
     (3 or 5, or 21 within `roundmax` ticks of a 3/5) and updates the roundmax counters;
  3. ``TractionController.control(a_max, slip)`` once (x) and, only if that returned 0, again (y);
     each call multiplies a_max by the new safety factor.
All state is in the object (two small arrays); the routines are compiled (cosim.jit).
"""

from __future__ import annotations

import numpy as np

from cosim.jit import layout, njit, pack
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


# State of the compiled routines: floats (sf_last, dif_sf_last, a_max_last), ints (roundmax_x,
# roundmax_y, hold, settle); options as one float array.
_FS = layout("report traction floats", SF=1, DSF=1, AML=1)
_NS = layout("report traction ints", RX=1, RY=1, HOLD=1, SETTLE=1)
_OPT = layout("report traction options", ESF=1, EDSF=1, ESTD=1, SFMIN=1, RMAX=1, HOLD=1, HOLDT=1, SETTLE=1,
              SETTLET=1, MERGE=1)


def options_array(o: TractionOptions) -> np.ndarray:
    """The options the compiled routines read, as one array."""
    return pack(_OPT, ESF=o.eps_sf_last, EDSF=o.eps_dsf_last, ESTD=o.eps_stand_val, SFMIN=o.sf_min, RMAX=o.roundmax,
                HOLD=bool(o.hold), HOLDT=o.hold_ticks, SETTLE=bool(o.settle), SETTLET=o.settle_ticks,
                MERGE=bool(o.merge_slip))


@njit
def mask_slip_core(ti, to, slip_x, slip_y, case_x, case_y):
    """`TractionController.mask_slip` on the state arrays."""
    n = int(to[_OPT.RMAX])
    if case_x == 3 or case_x == 5:
        slip_x = False
        ti[_NS.RX] = n
    else:
        ti[_NS.RX] -= 1
    if case_y == 3 or case_y == 5:
        slip_y = False
        ti[_NS.RY] = n
    else:
        ti[_NS.RY] -= 1
    if case_x == 21 and ti[_NS.RX] > 0:
        slip_x = False
    if case_y == 21 and ti[_NS.RY] > 0:
        slip_y = False
    return slip_x, slip_y


@njit
def control_core(ts, ti, to, a_max, slip):
    """`TractionController.control` on the state arrays: (safety_factor * a_max, ret)."""
    sf_last = ts[_FS.SF]
    dif = ts[_FS.DSF]
    hold, settle = to[_OPT.HOLD] != 0.0, to[_OPT.SETTLE] != 0.0
    if settle and ti[_NS.SETTLE] > 0:  # a decrease is still taking effect: judge it later
        ti[_NS.SETTLE] -= 1
        if slip:
            ts[_FS.AML] = sf_last * a_max
            ts[_FS.DSF] = 0.0  # unchanged this tick, as sf - sf_last
            if hold:
                ti[_NS.HOLD] = int(to[_OPT.HOLDT])
            return ts[_FS.AML], 3
    e_dsf = to[_OPT.EDSF]
    if sf_last > 1.0 - to[_OPT.ESF]:  # previous factor near 1
        if slip:
            if dif >= e_dsf:  # smaller positive correction
                sf = 1.0 - abs(dif / 2.0)
            else:  # correction nearly 0: standard decrease
                sf = 1.0 - to[_OPT.ESTD]
            ret = 1
        else:
            sf = 1.0
            ret = 0
    elif slip:  # a correction is going on and the robot still slips
        if dif >= e_dsf:
            sf = sf_last - abs(dif / 2.0)
        elif dif <= -e_dsf:  # last decrease was too small: double it
            sf = sf_last - 2.0 * abs(dif)
        else:
            sf = sf_last - to[_OPT.ESTD]
        ret = 3
    elif hold and ti[_NS.HOLD] > 0:  # section 7.5: wait before positive corrections
        sf = sf_last
        ret = 2
    else:  # no slip: raise the factor
        if dif >= e_dsf:
            sf = sf_last + 2.0 * abs(dif)
        elif dif <= -e_dsf:
            sf = sf_last + abs(dif / 2.0)
        else:  # standard positive correction: half the remaining way to 1
            sf = sf_last + abs((1.0 - sf_last) / 2.0)
        ret = 2
    if hold:
        if slip:
            ti[_NS.HOLD] = int(to[_OPT.HOLDT])
        elif ti[_NS.HOLD] > 0:
            ti[_NS.HOLD] -= 1
    if sf > 1.0:
        sf = 1.0
    elif sf < to[_OPT.SFMIN]:
        sf = to[_OPT.SFMIN]
    if settle and sf < sf_last:
        ti[_NS.SETTLE] = int(to[_OPT.SETTLET])
    a_max = sf * a_max
    ts[_FS.SF] = sf
    ts[_FS.DSF] = sf - sf_last
    ts[_FS.AML] = a_max
    return a_max, ret


def _state(kind, i, doc):
    if kind == "f":
        return property(lambda self: float(self._ts[i]), lambda self, v: self._ts.__setitem__(i, v), doc=doc)
    return property(lambda self: int(self._ti[i]), lambda self, v: self._ti.__setitem__(i, v), doc=doc)


class TractionController:
    """State of the report's `struct traction` (listing 7.1) and the two routines acting on it.

    Attributes (the report's names): sf_last (safety factor of the last call), dif_sf_last (its last
    change), a_max_last (a_max after the last call, m/s^2), roundmax_x, roundmax_y (listing 7.2
    counters), hold (ticks left of the section 7.5 hold, only with options.hold). They are views of
    two small arrays, which the compiled routines (`mask_slip_core`, `control_core`, cosim.jit) and
    the planner's compiled core work on. The options are read when the controller is made.
    """

    __slots__ = ("opt", "_ts", "_ti", "_to")

    sf_last = _state("f", _FS.SF, "safety factor of the last call")
    dif_sf_last = _state("f", _FS.DSF, "its last change")
    a_max_last = _state("f", _FS.AML, "a_max after the last call (m/s^2)")
    roundmax_x = _state("i", _NS.RX, "listing 7.2 counter, x")
    roundmax_y = _state("i", _NS.RY, "listing 7.2 counter, y")
    hold = _state("i", _NS.HOLD, "ticks left of the section 7.5 hold")
    settle = _state("i", _NS.SETTLE, "ticks left before a decrease is judged")

    def __init__(self, options: TractionOptions | None = None):
        self.opt = options if options is not None else TractionOptions()
        self._ts = np.zeros(_FS.size)
        self._ti = np.zeros(_NS.size, dtype=np.int64)
        self._to = options_array(self.opt)
        self.reset()

    def reset(self) -> None:
        """Back to the initial state: safety factor 1, no correction going on."""
        self._to = options_array(self.opt)
        self._ts[:] = (1.0, 0.0, 0.0)
        self._ti[:] = 0

    def mask_slip(self, slip_x: bool, slip_y: bool, case_x: int, case_y: int) -> tuple[bool, bool]:
        """Listing 7.2 after the threshold test: ignore slip while driving near v_max.

        case_x, case_y are the planner's cases of the previous tick. Cases 3 and 5 clear the flag and
        set roundmax; any other case decrements it (without floor, as the listing does); case 21
        with roundmax > 0 also clears the flag (21 alternates with 3/5 in the chatter of ch. 5).
        """
        return mask_slip_core(self._ti, self._to, bool(slip_x), bool(slip_y), int(case_x), int(case_y))

    def control(self, a_max: float, slip: bool) -> tuple[float, int]:
        """Listing 7.8 `traction_control`: new safety factor from the last one, its last change and
        the slip flag; returns (safety_factor * a_max, ret).

        ret is the listing's return code: 0 no slip and factor near 1 (nothing done), 1 slip with the
        factor near 1, 2 no slip during a correction (factor raised), 3 slip during a correction.
        The planner treats ret != 0 as "controlled" and then skips the call for the other axis.
        """
        return control_core(self._ts, self._ti, self._to, float(a_max), bool(slip))
