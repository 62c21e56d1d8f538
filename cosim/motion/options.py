"""Named options of the motion stack: "report" mode (the legacy behaviour, anomalies included) and
"fixed" mode (every fix on), plus the thresholds of the report with its values as defaults.

A scenario fills these from key=value overrides, e.g. ``planner.clamp_accel=true`` or
``traction.eps_slip=0.3``, through `apply_overrides`. Every field is a plain number or bool so the
options can be logged as metadata.

Fixes the report itself asks for (default off in report mode):
  planner.clamp_accel        listing 4.1: clamp the planner's output to [-a_max, a_max]
  planner.hysteresis         ch. 5 / "Future work": a wider velocity band while cruising, against
                             the 3/5/21 chatter (width planner.hysteresis_band, m/s)
  traction.hold              section 7.5: hold the safety factor for traction.hold_ticks ticks after
                             a slip before positive corrections resume
Fixes of bugs found in appendix C / ch. 7 while porting (default off in report mode):
  planner.eta_unconverged    calculate_time returns ETA 0 when its 10-step estimate does not converge;
                             the fix returns the time accumulated so far instead
  planner.reset_overshoot    the C never writes the overshootflag in a converged (or zeroed) axis, so
                             a stale flag 3 keeps the parking brake amplifying; the fix writes 0 there
  planner.rescale_after_snap  the 0.3 m/s snap of the final velocities can push their speed past
                             0.8 v_max again (e.g. (0.66, -0.23) -> (0.657, -0.3) m/s at v_max 0.87);
                             the C keeps it (and divides by zero only if a component reaches v_max,
                             where report mode rescales too); the fix rescales to 0.8 v_max
  planner.no_cruise_overshoot  a case-3 cruise correction with v just above v_max raises
                             overshootflag 3 (the next estimate step, case 4, never converges), so
                             the parking brake triples it; the fix raises no flag in case 3
  traction.settle            closed-loop fix (ours): after a decrease of the safety factor, slip flags
                             are ignored for traction.settle_ticks ticks, the time the measured
                             acceleration needs to show the effect of the new a_max (slip filter +
                             loop response); without it the report's doubling decrements run the
                             factor to sf_min on the detection delay alone
  traction.merge_slip        listings 7.4-7.7 call traction_control for y only when the x call
                             returned 0, so y slip is ignored while the factor recovers; the fix makes
                             one call per tick with slip = slip_x or slip_y
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from cosim.errors import CosimError

#: The two modes: "report" reproduces the report, "fixed" switches every fix on.
MODES = ("report", "fixed")


@dataclass
class PlannerOptions:
    """Options and thresholds of the trajectory planner and phimaker (appendix C values)."""

    clamp_accel: bool = False
    hysteresis: bool = False
    hysteresis_band: float = 0.05  # m/s; chosen: 20x the report's 2.5 mm/s band, ~2.5 % of 2 m/s
    eta_unconverged: bool = False
    reset_overshoot: bool = False
    no_cruise_overshoot: bool = False
    rescale_after_snap: bool = False
    sample_time: float = 0.001  # s, SAMPLE_TIME of the listing
    eps_position: float = 0.005  # m, EPSILON_POSITION_CONVERGED
    eps_velocity: float = 0.0025  # m/s, EPSILON_VELOCITY_CONVERGED (0.001*2.5) in check_case
    eps_velocity2: float = 0.3  # m/s, EPSILON_VELOCITY_CONVERGED2 in mdlOutputs
    sync_precision: float = 0.001  # s, SYNC_TIME_PRECISION1 and 2
    parking_gain: float = 3.0  # parking brake amplification at overshootflag 3


@dataclass
class TractionOptions:
    """Options and thresholds of the traction controller (listings 7.2 and 7.8).

    The report never gives EPSILON_SLIP a value (listing 7.2 uses it undefined); 0.2 m/s^2 is our
    assumption: well above accelerometer/observer noise, ~20 % of the report's a_max of 1 m/s^2.
    """

    eps_slip: float = 0.2  # m/s^2, EPSILON_SLIP (assumed, see docstring)
    eps_sf_last: float = 0.005  # EPSILON_SF_LAST
    eps_dsf_last: float = 0.05  # EPSILON_dSF_LAST
    eps_stand_val: float = 0.1  # EPSILON_STAND_VAL, the standard correction
    sf_min: float = 0.1  # lower clamp of the safety factor
    roundmax: int = 5  # ticks the "near v_max" memory of listing 7.2 lasts
    hold: bool = False
    hold_ticks: int = 100  # ticks (100 ms at 1 kHz); chosen, untested on hardware like the rest
    merge_slip: bool = False
    settle: bool = False
    settle_ticks: int = 30  # ticks (30 ms): ~ traction.filter_s (20 ms) + the loop's response


@dataclass
class MotionOptions:
    """All motion-stack options; `MotionOptions.from_mode("fixed")` switches every fix on."""

    mode: str = "report"
    planner: PlannerOptions = field(default_factory=PlannerOptions)
    traction: TractionOptions = field(default_factory=TractionOptions)

    @classmethod
    def from_mode(cls, mode: str = "report") -> MotionOptions:
        """Options of a mode: "report" (all fixes off) or "fixed" (all fixes on)."""
        if mode not in MODES:
            raise CosimError(f"mode: expected one of {', '.join(MODES)}, got {mode!r}")
        opts = cls(mode=mode)
        if mode == "fixed":
            p, t = opts.planner, opts.traction
            p.clamp_accel = p.hysteresis = p.eta_unconverged = p.reset_overshoot = True
            p.no_cruise_overshoot = p.rescale_after_snap = True
            t.hold = t.merge_slip = t.settle = True
        return opts

    def as_dict(self) -> dict:
        """Flat {"planner.clamp_accel": False, ...} view, for metadata."""
        out = {"mode": self.mode}
        for group in ("planner", "traction"):
            for k, v in dataclasses.asdict(getattr(self, group)).items():
                out[f"{group}.{k}"] = v
        return out


#: Fields a scenario may not set: the planner's SAMPLE_TIME is the master's tick (1 ms), not a knob
#: (planner.sample_time = 1e-300 ran with overflow warnings to a robot at 3.7 m/s with v_max 1).
NOT_SETTABLE = {"planner.sample_time": "it is the master's 1 ms tick"}

#: Sane ranges of the thresholds a scenario may set: (low, high, unit), both ends included. They keep
#: each threshold within a factor of ~10-100 of the report's value and inside what its role allows
#: (a factor in (0, 1], a gain >= 1, a tick count that fits in a run).
RANGES = {
    "planner.hysteresis_band": (0.0, 1.0, "m/s"),
    "planner.eps_position": (1e-4, 0.1, "m"),
    "planner.eps_velocity": (1e-4, 0.5, "m/s"),
    "planner.eps_velocity2": (1e-3, 2.0, "m/s"),
    "planner.sync_precision": (1e-4, 0.1, "s"),
    "planner.parking_gain": (1.0, 10.0, ""),
    "traction.eps_slip": (0.01, 10.0, "m/s^2"),
    "traction.eps_sf_last": (1e-4, 0.5, ""),
    "traction.eps_dsf_last": (1e-4, 0.5, ""),
    "traction.eps_stand_val": (0.01, 0.5, ""),
    "traction.sf_min": (0.01, 1.0, ""),
    "traction.roundmax": (0, 1000, "ticks"),
    "traction.hold_ticks": (0, 100_000, "ticks"),
    "traction.settle_ticks": (0, 100_000, "ticks"),
}


def _parse(key: str, value, kind):
    """A value of the field's own type: true/false for a bool, an integer for an int, a number (an
    integer or a float, never a string such as "6") for a float."""
    if kind is bool:
        if isinstance(value, bool):
            return value
        raise CosimError(f"{key}: expected true or false, got {value!r}")
    if kind is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise CosimError(f"{key}: expected an integer, got {value!r}")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CosimError(f"{key}: expected a number, got {value!r}")
    value = float(value)
    if value != value or value in (float("inf"), float("-inf")):
        raise CosimError(f"{key}: expected a finite number, got {value!r}")
    return value


def apply_overrides(options: MotionOptions, overrides: dict) -> MotionOptions:
    """Set fields from {"planner.clamp_accel": True, "mode": "fixed", ...} (values of the fields'
    types, as TOML gives them: no strings for numbers or flags).

    "mode" is applied first (it resets every fix), then the other keys. Unknown keys, wrong types
    and out-of-range values raise CosimError naming the key and value. Returns `options`.
    """
    overrides = dict(overrides)
    if "mode" in overrides:
        fresh = MotionOptions.from_mode(str(overrides.pop("mode")))
        options.mode, options.planner, options.traction = fresh.mode, fresh.planner, fresh.traction
    for key, text in overrides.items():
        group, _, name = key.partition(".")
        target = getattr(options, group, None) if group in ("planner", "traction") else None
        fields = {f.name: f for f in dataclasses.fields(target)} if target is not None else {}
        if name not in fields:
            raise CosimError(f"{key}: unknown motion option (known: {', '.join(options.as_dict())})")
        if key in NOT_SETTABLE:
            raise CosimError(f"{key}: not settable ({NOT_SETTABLE[key]})")
        kind = type(getattr(target, name))
        value = _parse(key, text, kind)
        if kind is not bool and value < 0:
            raise CosimError(f"{key}: expected a value >= 0, got {text!r}")
        if key in RANGES:
            lo, hi, unit = RANGES[key]
            if not lo <= value <= hi:
                raise CosimError(f"{key}: must be in [{lo:g}, {hi:g}]{' ' + unit if unit else ''}, "
                                 f"got {text!r}")
        setattr(target, name, value)
    validate(options)
    return options


def validate(options: MotionOptions) -> None:
    """Raise CosimError if a threshold is outside its meaningful range."""
    p, t = options.planner, options.traction
    for name in ("sample_time", "eps_position", "eps_velocity", "eps_velocity2", "sync_precision"):
        if not getattr(p, name) > 0:
            raise CosimError(f"planner.{name}: expected a value > 0, got {getattr(p, name)!r}")
    if not 0.0 < t.sf_min <= 1.0:
        raise CosimError(f"traction.sf_min: expected 0 < value <= 1, got {t.sf_min!r}")
