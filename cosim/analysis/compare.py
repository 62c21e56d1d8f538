"""How good are the acceleration estimates and the slip detector of a
run, against the plant's ground truth, from the log alone (issue 5).

Per local axis (x, y; phi for the yaw acceleration) the RMS and peak error against /plant/truth of
  * the observer's acceleration (/observer a_local, phiddot),
  * the compensated accelerometer, recomputed offline from the raw /sensors/accelerometer f with a
    mount calibrated on the log itself (least squares on the observer's motion: observers.calibration;
    the reduced fit when the run has no rotation), and the master's logged a_body_x/y,
  * double differencing of the encoder counts (observers.odometry.double_difference, causal);
the observer's lag (the shift of its acceleration that best matches the truth); slip detection
(/observer slip_x/slip_y) against true wheel slip; the vision fusion's position error.

"True slip outside the stable region": max over the wheels of |slip| (/plant/wheels) above the
Burckhardt curve's peak slip lambda* = ln(c1 c2 / c3) / c2 of the log's own plant parameters
("parameters.plant" mu.c1..3; 0.170 for the defaults). Past lambda* the friction force falls with slip,
so that is where the wheel stops being stable; the report's fig. 1.2 reads ~0.2 off a generic curve.
An episode is a maximal run of such ticks (gaps < 50 ms merged). Latency = first flag (either axis)
within [onset - 100 ms, end + 100 ms] minus the onset; a flag run that meets no episode's window is a
false alarm.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.errors import CosimError
from cosim.config.physical import PLANT, burckhardt_peak

NEEDED = ("/plant/truth", "/plant/wheels", "/sensors/encoders", "/sensors/accelerometer", "/observer")
SKIP_S = 0.1          # start-up excluded from the error figures (double differencing needs 2 ticks)
MERGE_S, WINDOW_S = 0.05, 0.1
MAX_LAG = 60          # ticks searched for the observer's lag


@dataclass
class ErrorStats:
    rms: float
    peak: float


@dataclass
class SlipEpisode:
    t_start: float
    t_end: float
    peak_slip: float
    latency_s: float | None      # None: missed


@dataclass
class Comparison:
    log: str
    t: np.ndarray
    truth: dict[str, np.ndarray]                 # axis -> true acceleration (x, y local; phi)
    estimates: dict[str, dict[str, np.ndarray]]  # source -> axis -> estimate
    errors: dict[str, dict[str, ErrorStats]]     # source -> axis -> stats
    errors_grip: dict[str, dict[str, ErrorStats]]  # the same outside slip episodes (+- WINDOW_S)
    lag_s: dict[str, float]                      # axis -> observer lag
    calibration: str
    stable_slip: float
    true_slip: np.ndarray
    flags: np.ndarray                            # (n,) either axis
    episodes: list[SlipEpisode]
    false_alarms: list[tuple[float, float]]      # (start, end) of flag runs outside episodes
    pos_err: np.ndarray                          # (n, 2) observer - truth, global x, y
    vision_std: np.ndarray | None                # (2,) measured vision - truth std, x, y
    recovery_s: list[float | None] = field(default_factory=list)

    def ratio(self, axis: str, grip: bool = False) -> float:
        """RMS error of double differencing over the observer's (grip: outside slip episodes)."""
        e = self.errors_grip if grip else self.errors
        return e["double diff"][axis].rms / e["observer"][axis].rms

    def table(self) -> str:
        lines = [f"cosim compare: {self.log}", "",
                 f"acceleration error vs /plant/truth (t > {SKIP_S} s), RMS / peak, m/s^2 (phi: rad/s^2)",
                 f"  {'source':28s} {'x':>17s} {'y':>17s} {'phi':>17s}"]
        for src, per_axis in self.errors.items():
            cells = [f"{per_axis[a].rms:8.3f} /{per_axis[a].peak:7.2f}" if a in per_axis else f"{'-':>17s}"
                     for a in ("x", "y", "phi")]
            lines.append(f"  {src:28s} " + " ".join(cells))
        lines.append(f"  {'double diff / observer RMS':28s} "
                     + " ".join(f"{self.ratio(a):16.1f}x" for a in ("x", "y", "phi")))
        if self.episodes:
            lines.append(f"  outside slip episodes (+-{WINDOW_S} s; the observer tells the wheels' story):")
            for src, per_axis in self.errors_grip.items():
                cells = [f"{per_axis[a].rms:8.3f} /{per_axis[a].peak:7.2f}" if a in per_axis
                         else f"{'-':>17s}" for a in ("x", "y", "phi")]
                lines.append(f"  {src:28s} " + " ".join(cells))
            lines.append(f"  {'double diff / observer RMS':28s} "
                         + " ".join(f"{self.ratio(a, True):16.1f}x" for a in ("x", "y", "phi")))
        lines.append("  observer lag (best shift vs truth): "
                     + ", ".join(f"{a} {v * 1e3:.0f} ms" for a, v in self.lag_s.items()))
        lines.append(f"  accelerometer calibration on this log: {self.calibration}")
        lines += ["", f"slip: true = max_i |slip_i| > {self.stable_slip:.3f} (Burckhardt peak of the log's "
                      f"mu.c1..3); peak true |slip| {np.nanmax(self.true_slip):.3f}"]
        if not self.episodes:
            lines.append("  no true slip episode")
        for e in self.episodes:
            lat = "MISSED" if e.latency_s is None else f"detected {e.latency_s * 1e3:+.0f} ms"
            lines.append(f"  episode {e.t_start:.3f}..{e.t_end:.3f} s, peak |slip| {e.peak_slip:.2f}: {lat}")
        clean = sum(1 for a, b in self.false_alarms
                    if self.true_slip[(self.t >= a) & (self.t <= b)].max() < 0.05)
        lines.append(f"  false alarms (flag runs meeting no episode): {len(self.false_alarms)}, of which "
                     f"{clean} with true |slip| < 0.05 throughout"
                     + "".join(f"  [{a:.3f}..{b:.3f} s]" for a, b in self.false_alarms[:4]))
        rms = np.sqrt(np.mean(self.pos_err ** 2, axis=0))
        pk = np.abs(self.pos_err).max(axis=0)
        vis = ("n/a" if self.vision_std is None
               else f"{self.vision_std[0] * 1e3:.1f}, {self.vision_std[1] * 1e3:.1f} mm")
        lines += ["", f"position (observer - truth): RMS x {rms[0] * 1e3:.1f} mm, y {rms[1] * 1e3:.1f} mm; "
                      f"peak {pk[0] * 1e3:.1f}, {pk[1] * 1e3:.1f} mm; vision noise (measured) {vis}"]
        for e, rec in zip(self.episodes, self.recovery_s):
            txt = "not within the log" if rec is None else f"{rec:.2f} s"
            lines.append(f"  after the episode ending {e.t_end:.3f} s: back below the vision noise in {txt}")
        return "\n".join(lines)

    def plots(self, out_dir: str | Path) -> list[Path]:
        """Time series, error histograms, slip and position figures as PNGs in out_dir."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from cosim.logging.columns import envelope

        out = Path(out_dir)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CosimError(f"--out: cannot create {out}: {exc.strerror or exc}") from None
        paths, t = [], self.t
        fig, axs = plt.subplots(3, 1, figsize=(11, 9), sharex=True)
        for ax, axis in zip(axs, ("x", "y", "phi")):
            true = self.truth[axis]
            # Lines decimated to the min/max of ~2000 time bins: a long log draws in seconds.
            ax.plot(*envelope(t, true), "k", lw=1.2, label="truth")
            for src, est in self.estimates.items():
                if axis in est:
                    ax.plot(*envelope(t, est[axis]), lw=0.7, alpha=0.8, label=src)
            span = max(1.0, 1.5 * float(np.nanmax(np.abs(true))))
            ax.set_ylim(-span, span)          # double differencing's spikes would hide the rest
            ax.set_ylabel(f"a_{axis} local" if axis != "phi" else "phiddot")
            ax.grid(alpha=0.3)
        axs[0].legend(fontsize=7, ncol=5, loc="upper right")
        axs[-1].set_xlabel("t (s)")
        fig.suptitle(f"acceleration estimates vs truth: {Path(self.log).name}")
        paths.append(self._save(fig, out / "accel_timeseries.png"))
        fig, axs = plt.subplots(1, 3, figsize=(13, 4))
        for ax, axis in zip(axs, ("x", "y", "phi")):
            for src, est in self.estimates.items():
                if axis in est:
                    e = (est[axis] - self.truth[axis])[self._mask()]
                    ax.hist(e[np.isfinite(e)], bins=120, range=(-3, 3), histtype="step", label=src, log=True)
            ax.set_title(f"error {axis}")
            ax.set_xlabel("m/s^2" if axis != "phi" else "rad/s^2")
        axs[0].legend(fontsize=7)
        paths.append(self._save(fig, out / "accel_error_hist.png"))
        fig, axs = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
        axs[0].plot(*envelope(t, self.true_slip), "k", lw=0.8, label="max |wheel slip| (truth)")
        axs[0].axhline(self.stable_slip, color="r", ls="--", lw=0.8, label="Burckhardt peak slip")
        axs[0].legend(fontsize=8)
        axs[1].fill_between(*envelope(t, self.flags.astype(float)), 0, step="mid", alpha=0.5,
                            label="/observer slip (x or y)")
        axs[1].legend(fontsize=8)
        axs[1].set_xlabel("t (s)")
        paths.append(self._save(fig, out / "slip.png"))
        fig, ax = plt.subplots(figsize=(11, 4))
        ax.plot(*envelope(t, self.pos_err[:, 0] * 1e3), lw=0.8, label="x error")
        ax.plot(*envelope(t, self.pos_err[:, 1] * 1e3), lw=0.8, label="y error")
        if self.vision_std is not None:
            for s in (1, -1):
                ax.axhline(s * self.vision_std.max() * 1e3, color="k", ls=":", lw=0.8)
        ax.set_ylabel("mm")
        ax.set_xlabel("t (s)")
        ax.legend(fontsize=8)
        paths.append(self._save(fig, out / "position_error.png"))
        return paths

    def _mask(self):
        return self.t > SKIP_S

    @staticmethod
    def _save(fig, path: Path) -> Path:
        from cosim.analysis.figures import save_figure

        return save_figure(fig, path, dpi=100)


def _param(meta: dict, name: str, default: float) -> float:
    v = meta.get("parameters.plant", {}).get(name)
    try:
        return default if v is None else float(v)
    except ValueError:
        raise CosimError(f"log metadata: parameters.plant {name} = {v!r} is not a number") from None


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) index pairs, end exclusive, of the True runs of a boolean array."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _stats(err: np.ndarray, mask: np.ndarray) -> ErrorStats:
    e = err[mask]
    e = e[np.isfinite(e)]
    return ErrorStats(float(np.sqrt(np.mean(e * e))), float(np.abs(e).max()))


def _lag(est: np.ndarray, true: np.ndarray, mask: np.ndarray) -> int:
    """The shift (ticks) of est that best matches true: argmin RMS(est[k + lag] - true[k])."""
    n = len(true)
    best = min(range(MAX_LAG + 1), key=lambda L: float(np.mean(((est[L:] - true[:n - L])[mask[:n - L]]) ** 2)))
    return best


CAL_MAX_TICKS = 60_000   # ticks the mount calibration fits on at most (60 s at 1 kHz)
CAL_BLOCK = 500          # ... in contiguous blocks (the fitted lag pairs tick k with k + lag)


def _calibration_blocks(n: int) -> np.ndarray:
    """The ticks the mount calibration may use: all of a log up to CAL_MAX_TICKS; of a longer one,
    blocks of CAL_BLOCK ticks spread evenly over the whole log, CAL_MAX_TICKS in all. A 10-minute
    log's fit then costs what a 1-minute log's does (seconds, not a minute and a gigabyte) and still
    sees every part of the run."""
    keep = np.ones(n, dtype=bool)
    if n <= CAL_MAX_TICKS:
        return keep
    blocks = -(-n // CAL_BLOCK)
    every = -(-blocks * CAL_BLOCK // CAL_MAX_TICKS)
    block_of = np.arange(n) // CAL_BLOCK
    return block_of % every == 0


def _calibrated_accel(f, obs, g, r_nominal):
    from observers.accel_compensation import AccelCompensator, AccelMount
    from observers.calibration import calibrate_mount, calibrate_mount_reduced

    a, w, al, phi = obs["a_local"], obs["phidot"], obs["phiddot"], obs["phi"]
    skip = int(SKIP_S * 1000)
    # The observer tells the wheels' story: while they slip its motion is not the body's, so the fit
    # leaves out every tick within 100 ms of an observer slip flag (the log's own, not the truth).
    flagged = np.asarray(obs["slip_x"], dtype=bool) | np.asarray(obs["slip_y"], dtype=bool)
    use = ~(np.convolve(flagged.astype(float), np.ones(201), mode="same") > 0)
    use &= _calibration_blocks(len(use))
    try:
        cal = calibrate_mount(f, a, w, al, g=g, r_z=r_nominal[2], skip=skip, phi=phi, use=use)
        kind = "full (rotation, r_xy, bias)"
    except CosimError:
        cal = calibrate_mount_reduced(f, a, w, al, r_nominal, g=g, skip=skip, phi=phi, use=use)
        kind = "reduced (rotation from a and g, bias; r nominal: too little rotation for r)"
    comp = AccelCompensator(AccelMount(r=cal.r, rpy=cal.rpy, bias=tuple(cal.bias)), g=g)
    out = comp.compensate(f, w, al)
    desc = (f"{kind} on {cal.n} slip-free ticks, lag {cal.lag_ticks} ticks, fit residual {cal.residual_rms:.3f} m/s^2, "
            f"bias ({', '.join(f'{b:+.3f}' for b in cal.bias)}) m/s^2")
    return out[:, 0], out[:, 1], desc


def compare_log(log: str | Path) -> Comparison:
    """Read a log and compute every figure of `cosim compare` (see the module docstring)."""
    from cosim.logging.columns import read_columns
    from cosim.logging.reader import check_columns, log_summary
    from observers.noise_models import SensorModel
    from observers.odometry import double_difference

    summary = log_summary(log)
    present = {t.topic for t in summary.topics if t.count > 0}
    missing = [t for t in NEEDED if t not in present]
    if missing:
        raise CosimError(f"log: {log} has no messages on {', '.join(missing)}; `cosim compare` needs "
                         f"{', '.join(NEEDED)} (a run with estimator.kind = 'observer')")
    # One pass over the log for just the fields used (cosim.logging.columns): a 10-minute log in
    # ~10 s and ~300 MB instead of every field of every message as Python objects.
    wanted = {"/plant/truth": ["x", "y", "phi", "ax_local", "ay_local", "phiddot"],
              "/plant/wheels": ["slip"], "/sensors/encoders": ["counts"],
              "/sensors/accelerometer": ["f", "a_body_x", "a_body_y"],
              "/observer": ["x", "y", "phi", "phidot", "phiddot", "a_local", "slip_x", "slip_y"]}
    if "/sensors/vision" in present:
        wanted["/sensors/vision"] = ["x", "y", "t_taken"]
    if "/fused" in present:
        wanted["/fused"] = ["phi", "ax", "ay"]
    # a log of another shape (arrays of other lengths): one line naming topic and field
    d = {t: check_columns(log, t, cols) for t, cols in read_columns(log, wanted).items()}
    tr, wh, enc, acc, obs = (d[t] for t in NEEDED)
    t_ns = tr["t_ns"]
    for name, cols in (("/plant/wheels", wh), ("/sensors/encoders", enc),
                       ("/sensors/accelerometer", acc), ("/observer", obs)):
        if not np.array_equal(cols["t_ns"], t_ns):
            raise CosimError(f"log: {name} is not logged at the ticks of /plant/truth "
                             f"({len(cols['t_ns'])} vs {len(t_ns)} messages)")
    if len(t_ns) < 300:
        raise CosimError(f"log: {log} is too short to compare ({len(t_ns)} ticks, need >= 300)")
    for name, col in (("/plant/truth ax_local", tr["ax_local"]), ("/sensors/encoders counts", enc["counts"]),
                      ("/sensors/accelerometer f", acc["f"]), ("/observer a_local", obs["a_local"])):
        if col.dtype == object or not np.isfinite(col).all():
            raise CosimError(f"log: {name} has missing or non-numeric values")
    meta = summary.metadata
    r_wheel, g = _param(meta, "r_wheel", PLANT["r_wheel"]), _param(meta, "g", PLANT["g"])
    R = tuple(_param(meta, f"R[{i}]", PLANT[f"R[{i}]"]) for i in (1, 2, 3))
    c1, c2, c3 = (_param(meta, f"mu.c{i}", PLANT[f"mu.c{i}"]) for i in (1, 2, 3))
    if not (c1 > 0 and c2 > 0 and c3 > 0 and c1 * c2 > c3):
        raise CosimError(f"log metadata: mu.c1..3 = {c1}, {c2}, {c3} has no peak (need c1 c2 > c3 > 0)")
    stable = burckhardt_peak(c1, c2, c3)[0]
    dt = float(np.median(np.diff(t_ns))) * 1e-9
    model = SensorModel(dt=dt, r_wheel=r_wheel, R=R, g=g)

    t = tr["t"]
    mask = t > SKIP_S
    truth = {"x": tr["ax_local"], "y": tr["ay_local"], "phi": tr["phiddot"]}
    pose0 = (tr["x"][0], tr["y"][0], tr["phi"][0])
    dd_g, dd_l = double_difference(model, enc["counts"], pose0)
    ax_cal, ay_cal, cal_desc = _calibrated_accel(acc["f"], obs, g, model.acc_r)
    estimates = {"observer": {"x": obs["a_local"][:, 0], "y": obs["a_local"][:, 1], "phi": obs["phiddot"]},
                 "accelerometer (calibrated)": {"x": ax_cal, "y": ay_cal}}
    if np.isfinite(acc["a_body_x"]).any():
        estimates["accelerometer (logged)"] = {"x": acc["a_body_x"], "y": acc["a_body_y"]}
    if "/fused" in d and np.array_equal(d["/fused"]["t_ns"], t_ns):
        # the fused observer (observers.fused): compensated accelerometer, encoders gated per wheel
        fu = d["/fused"]
        c, s = np.cos(fu["phi"]), np.sin(fu["phi"])
        estimates["fused (acc + gated enc.)"] = {"x": c * fu["ax"] + s * fu["ay"], "y": -s * fu["ax"] + c * fu["ay"]}
    estimates["double diff"] = {"x": dd_l[:, 0], "y": dd_l[:, 1], "phi": dd_g[:, 2]}
    true_slip = np.abs(wh["slip"]).max(axis=1)
    flags = obs["slip_x"].astype(bool) | obs["slip_y"].astype(bool)
    episodes, windows = _episodes(t, true_slip, stable, flags)
    errors = {src: {a: _stats(v - truth[a], mask) for a, v in est.items()} for src, est in estimates.items()}
    grip = mask.copy()
    for lo, hi in windows:
        grip &= ~((t >= lo) & (t <= hi))
    errors_grip = {src: {a: _stats(v - truth[a], grip) for a, v in est.items()} for src, est in estimates.items()}
    lag_s = {a: _lag(estimates["observer"][a], truth[a], mask) * dt for a in ("x", "y", "phi")}

    false_alarms = [(float(t[a]), float(t[b - 1])) for a, b in _runs(flags)
                    if not any(t[a] <= hi and t[b - 1] >= lo for lo, hi in windows)]

    pos_err = np.column_stack([obs["x"] - tr["x"], obs["y"] - tr["y"]])
    vision_std = None
    if "/sensors/vision" in d and len(d["/sensors/vision"]["t_ns"]) >= 5:
        v = d["/sensors/vision"]
        tt = v["t_taken"]
        vision_std = np.array([np.std(v["x"] - np.interp(tt, t, tr["x"])),
                               np.std(v["y"] - np.interp(tt, t, tr["y"]))])
    recovery = []
    for e in episodes:
        if vision_std is None:
            recovery.append(None)
            continue
        after = (t > e.t_end) & (np.abs(pos_err) < vision_std).all(axis=1)
        k = np.flatnonzero(after)
        recovery.append(float(t[k[0]] - e.t_end) if len(k) else None)
    return Comparison(str(log), t, truth, estimates, errors, errors_grip, lag_s, cal_desc, stable, true_slip, flags,
                      episodes, false_alarms, pos_err, vision_std, recovery)


def _episodes(t, true_slip, stable, flags):
    runs = _runs(true_slip > stable)
    merged: list[list[int]] = []
    for a, b in runs:
        if merged and t[a] - t[merged[-1][1] - 1] < MERGE_S:
            merged[-1][1] = b
        else:
            merged.append([a, b])
    episodes, windows = [], []
    for a, b in merged:
        lo, hi = t[a] - WINDOW_S, t[b - 1] + WINDOW_S
        k = np.flatnonzero(flags & (t >= lo) & (t <= hi))
        episodes.append(SlipEpisode(float(t[a]), float(t[b - 1]), float(true_slip[a:b].max()),
                                    None if len(k) == 0 else float(t[k[0]] - t[a])))
        windows.append((lo, hi))
    return episodes, windows
