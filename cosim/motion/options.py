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

from cosim.config.fields import parse, setting, spec_of, validate as check
from cosim.errors import CosimError

#: The two modes: "report" reproduces the report, "fixed" switches every fix on.
MODES = ("report", "fixed")


@dataclass
class PlannerOptions:
    """Options and thresholds of the trajectory planner and phimaker (appendix C values). The ranges
    keep each threshold within a factor of ~10-100 of the report's value and inside what its role
    allows (a factor in (0, 1], a gain >= 1, a tick count that fits in a run)."""

    clamp_accel: bool = setting(False, doc="listing 4.1: clamp the output to [-a_max, a_max]")
    hysteresis: bool = setting(False, doc="ch. 5: a wider velocity band while cruising")
    # chosen: 20x the report's 2.5 mm/s band, ~2.5 % of 2 m/s
    hysteresis_band: float = setting(0.05, "m/s", ge=0.0, le=1.0, doc="width of the hysteresis band")
    eta_unconverged: bool = setting(False, doc="ETA = time so far when the estimate does not converge")
    reset_overshoot: bool = setting(False, doc="write overshootflag 0 in a converged axis")
    no_cruise_overshoot: bool = setting(False, doc="no overshootflag in case 3")
    rescale_after_snap: bool = setting(False, doc="rescale to 0.8 v_max after the 0.3 m/s snap")
    sample_time: float = setting(0.001, "s", gt=0, settable="it is the master's 1 ms tick",
                                 doc="SAMPLE_TIME of the listing")
    eps_position: float = setting(0.005, "m", ge=1e-4, le=0.1, doc="EPSILON_POSITION_CONVERGED")
    eps_velocity: float = setting(0.0025, "m/s", ge=1e-4, le=0.5,
                                  doc="EPSILON_VELOCITY_CONVERGED (0.001*2.5) in check_case")
    eps_velocity2: float = setting(0.3, "m/s", ge=1e-3, le=2.0, doc="EPSILON_VELOCITY_CONVERGED2 in mdlOutputs")
    sync_precision: float = setting(0.001, "s", ge=1e-4, le=0.1, doc="SYNC_TIME_PRECISION1 and 2")
    parking_gain: float = setting(3.0, "", ge=1.0, le=10.0, doc="parking brake amplification at overshootflag 3")


@dataclass
class TractionOptions:
    """Options and thresholds of the traction controller (listings 7.2 and 7.8).

    The report never gives EPSILON_SLIP a value (listing 7.2 uses it undefined); 0.2 m/s^2 is our
    assumption: well above accelerometer/observer noise, ~20 % of the report's a_max of 1 m/s^2.
    """

    eps_slip: float = setting(0.2, "m/s^2", ge=0.01, le=10.0, doc="EPSILON_SLIP (assumed, see the docstring)")
    eps_sf_last: float = setting(0.005, "", ge=1e-4, le=0.5, doc="EPSILON_SF_LAST")
    eps_dsf_last: float = setting(0.05, "", ge=1e-4, le=0.5, doc="EPSILON_dSF_LAST")
    eps_stand_val: float = setting(0.1, "", ge=0.01, le=0.5, doc="EPSILON_STAND_VAL, the standard correction")
    sf_min: float = setting(0.1, "", ge=0.01, le=1.0, doc="lower clamp of the safety factor")
    roundmax: int = setting(5, "ticks", ge=0, le=1000, doc="ticks the near-v_max memory of listing 7.2 lasts")
    hold: bool = setting(False, doc="section 7.5: hold the factor after a slip")
    # 100 ms at 1 kHz; chosen, untested on hardware like the rest
    hold_ticks: int = setting(100, "ticks", ge=0, le=100_000, doc="how long the hold lasts")
    merge_slip: bool = setting(False, doc="one call per tick with slip = slip_x or slip_y")
    settle: bool = setting(False, doc="ignore slip flags for settle_ticks after a decrease")
    # 30 ms: ~ traction.filter_s (20 ms) + the loop's response
    settle_ticks: int = setting(30, "ticks", ge=0, le=100_000, doc="how long the settling lasts")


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
        s = spec_of(fields[name])
        if s.settable is not True:
            raise CosimError(f"{key}: not settable ({s.settable})")
        setattr(target, name, parse(key, text, fields[name].default, s))
    validate(options)
    return options


def validate(options: MotionOptions) -> None:
    """Raise CosimError if an option (set in code) is not of its type or outside its range."""
    check(options.planner, "planner")
    check(options.traction, "traction")
