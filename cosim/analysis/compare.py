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

The log is streamed (cosim.logging.columns.stream_columns), twice, in segments of SEGMENT ticks, so the
memory does not grow with the log's length: the first pass finds the slip and flag runs, the vision
noise and the ticks the mount calibration fits on (at most CAL_MAX_TICKS); the second computes the
estimates segment by segment (each carrying the last MAX_LAG ticks of the one before) into running
sums (RMS, peak, the lag's squared errors), histograms and min/max envelopes for the figures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim.config.physical import PLANT, burckhardt_peak
from cosim.errors import CosimError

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
    errors: dict[str, dict[str, ErrorStats]]     # source -> axis -> stats
    errors_grip: dict[str, dict[str, ErrorStats]]  # the same outside slip episodes (+- WINDOW_S)
    lag_s: dict[str, float]                      # axis -> observer lag
    calibration: str
    stable_slip: float
    peak_true_slip: float
    episodes: list[SlipEpisode]
    false_alarms: list[tuple[float, float]]      # (start, end) of flag runs outside episodes
    clean_false_alarms: int                      # ... of which with true |slip| < 0.05 throughout
    pos_rms: np.ndarray                          # (2,) observer - truth, global x, y
    pos_peak: np.ndarray                         # (2,)
    vision_std: np.ndarray | None                # (2,) measured vision - truth std, x, y
    recovery_s: list[float | None] = field(default_factory=list)
    figures: "_Figures | None" = None            # what plots() draws (envelopes, histograms)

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
                      f"mu.c1..3); peak true |slip| {self.peak_true_slip:.3f}"]
        if not self.episodes:
            lines.append("  no true slip episode")
        for e in self.episodes:
            lat = "MISSED" if e.latency_s is None else f"detected {e.latency_s * 1e3:+.0f} ms"
            lines.append(f"  episode {e.t_start:.3f}..{e.t_end:.3f} s, peak |slip| {e.peak_slip:.2f}: {lat}")
        lines.append(f"  false alarms (flag runs meeting no episode): {len(self.false_alarms)}, of which "
                     f"{self.clean_false_alarms} with true |slip| < 0.05 throughout"
                     + "".join(f"  [{a:.3f}..{b:.3f} s]" for a, b in self.false_alarms[:4]))
        rms, pk = self.pos_rms, self.pos_peak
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

        out = Path(out_dir)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CosimError(f"--out: cannot create {out}: {exc.strerror or exc}") from None
        fg = self.figures
        paths = []
        fig, axs = plt.subplots(3, 1, figsize=(11, 9), sharex=True)
        for ax, axis in zip(axs, ("x", "y", "phi")):
            # Lines are the min/max of ~2000 time bins, built while the log streamed by.
            ax.plot(*fg.curve("truth", axis), "k", lw=1.2, label="truth")
            for src in fg.sources:
                if (src, axis) in fg.env:
                    ax.plot(*fg.curve(src, axis), lw=0.7, alpha=0.8, label=src)
            span = max(1.0, 1.5 * fg.truth_peak[axis])
            ax.set_ylim(-span, span)          # double differencing's spikes would hide the rest
            ax.set_ylabel(f"a_{axis} local" if axis != "phi" else "phiddot")
            ax.grid(alpha=0.3)
        axs[0].legend(fontsize=7, ncol=5, loc="upper right")
        axs[-1].set_xlabel("t (s)")
        fig.suptitle(f"acceleration estimates vs truth: {Path(self.log).name}")
        paths.append(self._save(fig, out / "accel_timeseries.png"))
        fig, axs = plt.subplots(1, 3, figsize=(13, 4))
        for ax, axis in zip(axs, ("x", "y", "phi")):
            for src in fg.sources:
                if (src, axis) in fg.hist:
                    counts = fg.hist[(src, axis)]
                    if counts.any():
                        ax.stairs(counts, HIST_EDGES, label=src)
            ax.set_yscale("log")
            ax.set_title(f"error {axis}")
            ax.set_xlabel("m/s^2" if axis != "phi" else "rad/s^2")
        axs[0].legend(fontsize=7)
        paths.append(self._save(fig, out / "accel_error_hist.png"))
        fig, axs = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
        axs[0].plot(*fg.curve("slip", "true"), "k", lw=0.8, label="max |wheel slip| (truth)")
        axs[0].axhline(self.stable_slip, color="r", ls="--", lw=0.8, label="Burckhardt peak slip")
        axs[0].legend(fontsize=8)
        axs[1].fill_between(*fg.curve("slip", "flags"), 0, step="mid", alpha=0.5,
                            label="/observer slip (x or y)")
        axs[1].legend(fontsize=8)
        axs[1].set_xlabel("t (s)")
        paths.append(self._save(fig, out / "slip.png"))
        fig, ax = plt.subplots(figsize=(11, 4))
        ax.plot(*fg.curve("position", "x"), lw=0.8, label="x error")
        ax.plot(*fg.curve("position", "y"), lw=0.8, label="y error")
        if self.vision_std is not None:
            for s in (1, -1):
                ax.axhline(s * self.vision_std.max() * 1e3, color="k", ls=":", lw=0.8)
        ax.set_ylabel("mm")
        ax.set_xlabel("t (s)")
        ax.legend(fontsize=8)
        paths.append(self._save(fig, out / "position_error.png"))
        return paths

    @staticmethod
    def _save(fig, path: Path) -> Path:
        from cosim.analysis.figures import save_figure

        return save_figure(fig, path, dpi=100)


HIST_EDGES = np.linspace(-3.0, 3.0, 121)   # the error histograms: 120 bins over +-3


class _Figures:
    """Envelopes (min/max of time bins), error histograms and the truth's peaks, filled per segment."""

    def __init__(self, t0: float, t1: float):
        from cosim.logging.columns import StreamEnvelope

        self._new = lambda: StreamEnvelope(t0, t1)
        self.env: dict[tuple[str, str], object] = {}
        self.hist: dict[tuple[str, str], np.ndarray] = {}
        self.sources: list[str] = []
        self.truth_peak = {"x": 0.0, "y": 0.0, "phi": 0.0}

    def add(self, group: str, name: str, t, y) -> None:
        if (group, name) not in self.env:
            self.env[(group, name)] = self._new()
        self.env[(group, name)].add(t, y)

    def add_hist(self, src: str, axis: str, err) -> None:
        counts, _ = np.histogram(err[np.isfinite(err)], bins=HIST_EDGES)
        self.hist[(src, axis)] = self.hist.get((src, axis), 0) + counts

    def curve(self, group: str, name: str):
        return self.env[(group, name)].result()


def _param(meta: dict, name: str, default: float) -> float:
    v = meta.get("parameters.plant", {}).get(name)
    try:
        return default if v is None else float(v)
    except ValueError:
        raise CosimError(f"log metadata: parameters.plant {name} = {v!r} is not a number") from None


class _Acc:
    """Running RMS and peak of an error (the finite values only)."""

    def __init__(self):
        self.sq, self.n, self.peak = 0.0, 0, 0.0

    def add(self, err: np.ndarray) -> None:
        e = err[np.isfinite(err)]
        if len(e):
            self.sq += float(np.dot(e, e))
            self.n += len(e)
            self.peak = max(self.peak, float(np.abs(e).max()))

    def stats(self) -> ErrorStats:
        if not self.n:
            return ErrorStats(math.nan, math.nan)
        return ErrorStats(math.sqrt(self.sq / self.n), self.peak)


class _RunTracker:
    """The True runs of a boolean series that arrives in segments: (start tick, end tick exclusive,
    time of the first, time of the last, max of `value` over the run)."""

    def __init__(self):
        self.runs: list[list] = []
        self.open: list | None = None

    def add(self, k0: int, mask: np.ndarray, t: np.ndarray, value: np.ndarray) -> None:
        if self.open is not None and len(mask) and not mask[0]:   # the open run ended with the last segment
            self.runs.append(self.open)
            self.open = None
        d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
        for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
            peak = float(np.max(value[a:b]))
            if a == 0 and self.open is not None:      # goes on from the segment before
                run = self.open
                run[1], run[3], run[4] = k0 + b, float(t[b - 1]), max(run[4], peak)
            else:
                run = [k0 + a, k0 + b, float(t[a]), float(t[b - 1]), peak]
            if b == len(mask):
                self.open = run
            else:
                self.runs.append(run)
                self.open = None

    def finish(self) -> list[list]:
        if self.open is not None:
            self.runs.append(self.open)
            self.open = None
        return self.runs


class _Joiner:
    """The per-tick topics of a log, joined tick by tick as their chunks stream by, handed on in
    segments of at least `size` ticks ({topic: columns}, global tick index of the first)."""

    def __init__(self, topics, counts: dict[str, int], process, size: int):
        self.topics, self.counts, self.process, self.size = list(topics), counts, process, size
        self.blocks: dict[str, list[dict]] = {t: [] for t in self.topics}
        self.avail = dict.fromkeys(self.topics, 0)
        self.k0 = 0

    def push(self, topic: str, block: dict) -> None:
        self.blocks[topic].append(block)
        self.avail[topic] += len(block["t_ns"])
        m = min(self.avail.values())
        if m >= self.size:
            self._emit(m)

    def _take(self, topic: str, m: int) -> dict:
        blocks = self.blocks[topic]
        cols = {k: np.concatenate([b[k] for b in blocks]) for k in blocks[0]} if len(blocks) > 1 else blocks[0]
        rest = {k: v[m:].copy() for k, v in cols.items()}   # not views: they would keep cols alive
        self.blocks[topic] = [rest] if len(rest["t_ns"]) else []
        self.avail[topic] -= m
        return {k: v[:m] for k, v in cols.items()}

    def _emit(self, m: int) -> None:
        seg = {t: self._take(t, m) for t in self.topics}
        t_ns = seg[self.topics[0]]["t_ns"]
        for name in self.topics[1:]:
            if not np.array_equal(seg[name]["t_ns"], t_ns):
                raise CosimError(f"log: {name} is not logged at the ticks of {self.topics[0]} "
                                 f"({self.counts[name]} vs {self.counts[self.topics[0]]} messages)")
        self.process(self.k0, seg)
        self.k0 += m

    def finish(self) -> None:
        m = min(self.avail.values())
        if m:
            self._emit(m)
        if any(self.avail.values()):
            raise CosimError(f"log: the per-tick topics have different numbers of messages "
                             f"({', '.join(f'{t} {self.counts[t]}' for t in self.topics)})")


SEGMENT = 20_000         # ticks handled at a time (20 s at 1 kHz): what the memory is sized by
CAL_MAX_TICKS = 60_000   # ticks the mount calibration fits on at most (60 s at 1 kHz)
CAL_BLOCK = 500          # ... in contiguous blocks (the fitted lag pairs tick k with k + lag)
CAL_MAX_LAG = 30         # the calibration's lag search (observers.calibration.calibrate_mount)
FLAG_HALF = 100          # ticks either side of an observer slip flag left out of the fit


def _calibration_blocks(n: int) -> list[tuple[int, int]]:
    """The tick ranges [start, end) the mount calibration may use: all of a log up to CAL_MAX_TICKS;
    of a longer one, blocks of CAL_BLOCK ticks spread evenly over the whole log, CAL_MAX_TICKS in
    all. A 10-minute log's fit then costs what a 1-minute log's does (seconds, not a minute and a
    gigabyte) and still sees every part of the run."""
    if n <= CAL_MAX_TICKS:
        return [(0, n)]
    blocks = -(-n // CAL_BLOCK)
    every = -(-blocks * CAL_BLOCK // CAL_MAX_TICKS)
    return [(b * CAL_BLOCK, min(n, (b + 1) * CAL_BLOCK)) for b in range(0, blocks, every)]


class _CalibrationData:
    """Pass 1's share of the calibration: the motion and raw accelerometer of the calibration blocks
    (each followed by CAL_MAX_LAG ticks the fit may pair with but not use), and the observer's slip
    flags FLAG_HALF ticks around them (the fit leaves out every tick within 100 ms of a flag)."""

    def __init__(self, n: int):
        self.n = n
        self.blocks = _calibration_blocks(n)
        self.single = len(self.blocks) == 1
        self.data: list[tuple[np.ndarray, dict]] = []     # (global ticks, columns)
        self.flags: list[tuple[np.ndarray, np.ndarray]] = []

    def add(self, k0: int, obs: dict, acc: dict, flagged: np.ndarray) -> None:
        k1 = k0 + len(flagged)
        for s, e in self.blocks:
            lo, hi = max(k0, s - FLAG_HALF), min(k1, e + (0 if self.single else CAL_MAX_LAG) + FLAG_HALF)
            if lo < hi:
                # copies: a view would keep the whole segment alive (memory growing with the log)
                self.flags.append((np.arange(lo, hi), flagged[lo - k0: hi - k0].copy()))
            lo, hi = max(k0, s), min(k1, e + (0 if self.single else CAL_MAX_LAG))
            if lo < hi:
                sl = slice(lo - k0, hi - k0)
                cols = {"f": acc["f"][sl].copy(), "a": obs["a_local"][sl].copy(), "w": obs["phidot"][sl].copy(),
                        "al": obs["phiddot"][sl].copy(), "phi": obs["phi"][sl].copy()}
                self.data.append((np.arange(lo, hi), cols))

    def arrays(self):
        ticks = np.concatenate([d[0] for d in self.data])
        cols = {k: np.concatenate([d[1][k] for d in self.data]) for k in self.data[0][1]}
        f_ticks = np.concatenate([f[0] for f in self.flags])
        f_vals = np.concatenate([f[1] for f in self.flags])
        # near[k]: a flag within FLAG_HALF ticks (as np.convolve(..., ones(201), "same") > 0 did); the
        # flag ticks are increasing and hold every tick within FLAG_HALF of a data tick
        c = np.concatenate([[0], np.cumsum(f_vals, dtype=np.int64)])
        near = (c[np.searchsorted(f_ticks, ticks + FLAG_HALF + 1)] - c[np.searchsorted(f_ticks, ticks - FLAG_HALF)]) > 0
        in_block = np.zeros(len(ticks), dtype=bool)
        for s, e in self.blocks:
            in_block |= (ticks >= s) & (ticks < e)
        return cols, ~near & in_block


def _calibrate(cal: _CalibrationData, g, r_nominal):
    from observers.accel_compensation import AccelCompensator, AccelMount
    from observers.calibration import calibrate_mount, calibrate_mount_reduced

    cols, use = cal.arrays()
    f, a, w, al, phi = cols["f"], cols["a"], cols["w"], cols["al"], cols["phi"]
    skip = int(SKIP_S * 1000)
    try:
        mount = calibrate_mount(f, a, w, al, g=g, r_z=r_nominal[2], skip=skip, phi=phi, use=use)
        kind = "full (rotation, r_xy, bias)"
    except CosimError:
        mount = calibrate_mount_reduced(f, a, w, al, r_nominal, g=g, skip=skip, phi=phi, use=use)
        kind = "reduced (rotation from a and g, bias; r nominal: too little rotation for r)"
    comp = AccelCompensator(AccelMount(r=mount.r, rpy=mount.rpy, bias=tuple(mount.bias)), g=g)
    desc = (f"{kind} on {mount.n} slip-free ticks, lag {mount.lag_ticks} ticks, fit residual "
            f"{mount.residual_rms:.3f} m/s^2, bias ({', '.join(f'{b:+.3f}' for b in mount.bias)}) m/s^2")
    return comp, desc


class _VisionNoise:
    """The vision's error against the truth interpolated at the frames' t_taken (np.interp on the
    truth's ticks), streamed: a frame waits until the truth has passed its t_taken and is then
    interpolated on the truth's last TAIL ticks (np.interp's two neighbours: the same numbers); the
    std of x and y from running sums (Chan's parallel update)."""

    TAIL = 5000   # ticks of truth kept for frames that arrive late (a vision latency up to 5 s)

    def __init__(self):
        self.pending: list[dict] = []
        self.tail: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.n, self.mean, self.m2 = 0, np.zeros(2), np.zeros(2)

    def push(self, block: dict) -> None:
        self.pending.append(block)

    def truth(self, t, x, y) -> None:
        if self.tail is not None:
            t, x, y = (np.concatenate([p, q]) for p, q in zip(self.tail, (t, x, y)))
        self.tail = (t[-self.TAIL:].copy(), x[-self.TAIL:].copy(), y[-self.TAIL:].copy())
        self._interpolate(t, x, y, last=False)

    def finish(self) -> np.ndarray | None:
        if self.pending and self.tail is not None:
            self._interpolate(*self.tail, last=True)
        return None if self.n < 5 else np.sqrt(self.m2 / self.n)

    def _interpolate(self, t, x, y, last: bool) -> None:
        if not self.pending:
            return
        v = {k: np.concatenate([b[k] for b in self.pending]) for k in ("x", "y", "t_taken")}
        ready = np.ones(len(v["t_taken"]), dtype=bool) if last else v["t_taken"] <= t[-1]
        tt = v["t_taken"][ready]
        self._add(np.column_stack([v["x"][ready] - np.interp(tt, t, x), v["y"][ready] - np.interp(tt, t, y)]))
        keep = ~ready
        self.pending = [{k: c[keep] for k, c in v.items()}] if keep.any() else []

    def _add(self, d: np.ndarray) -> None:
        m = len(d)
        if not m:
            return
        mean_b = d.mean(axis=0)
        m2_b = ((d - mean_b) ** 2).sum(axis=0)
        n = self.n + m
        delta = mean_b - self.mean
        self.mean = self.mean + delta * m / n
        self.m2 = self.m2 + m2_b + delta ** 2 * self.n * m / n
        self.n = n


def compare_log(log: str | Path, segment: int | None = None) -> Comparison:
    """Read a log and compute every figure of `cosim compare` (see the module docstring)."""
    from cosim.logging.columns import stream_columns
    from cosim.logging.reader import check_columns, log_summary
    from observers.noise_models import SensorModel
    from observers.odometry import dead_reckon

    size = segment or SEGMENT
    summary = log_summary(log)
    counts = {t.topic: t.count for t in summary.topics}
    present = {t for t, c in counts.items() if c > 0}
    missing = [t for t in NEEDED if t not in present]
    if missing:
        raise CosimError(f"log: {log} has no messages on {', '.join(missing)}; `cosim compare` needs "
                         f"{', '.join(NEEDED)} (a run with estimator.kind = 'observer')")
    n = counts["/plant/truth"]
    for name in NEEDED[1:]:
        if counts[name] != n:
            raise CosimError(f"log: {name} is not logged at the ticks of /plant/truth "
                             f"({counts[name]} vs {n} messages)")
    if n < 300:
        raise CosimError(f"log: {log} is too short to compare ({n} ticks, need >= 300)")
    meta = summary.metadata
    r_wheel, g = _param(meta, "r_wheel", PLANT["r_wheel"]), _param(meta, "g", PLANT["g"])
    R = tuple(_param(meta, f"R[{i}]", PLANT[f"R[{i}]"]) for i in (1, 2, 3))
    c1, c2, c3 = (_param(meta, f"mu.c{i}", PLANT[f"mu.c{i}"]) for i in (1, 2, 3))
    if not (c1 > 0 and c2 > 0 and c3 > 0 and c1 * c2 > c3):
        raise CosimError(f"log metadata: mu.c1..3 = {c1}, {c2}, {c3} has no peak (need c1 c2 > c3 > 0)")
    stable = burckhardt_peak(c1, c2, c3)[0]
    with_fused = counts.get("/fused", 0) == n
    with_vision = counts.get("/sensors/vision", 0) >= 5
    joined = list(NEEDED) + (["/fused"] if with_fused else [])

    def checked(seg: dict) -> dict:
        # a log of another shape (arrays of other lengths): one line naming topic and field
        seg = {t: check_columns(log, t, cols) for t, cols in seg.items()}
        for name, col in (("/plant/truth ax_local", seg["/plant/truth"].get("ax_local")),
                          ("/sensors/encoders counts", seg["/sensors/encoders"].get("counts")),
                          ("/sensors/accelerometer f", seg["/sensors/accelerometer"].get("f")),
                          ("/observer a_local", seg["/observer"].get("a_local"))):
            if col is not None and (col.dtype == object or not np.isfinite(col).all()):
                raise CosimError(f"log: {name} has missing or non-numeric values")
        return seg

    # Pass 1: slip and flag runs, vision noise, the calibration's ticks; the tick (dt) from the first
    # segment's median step.
    wanted1 = {"/plant/truth": ["x", "y", "phi", "ax_local"], "/plant/wheels": ["slip"],
               "/sensors/encoders": ["counts"], "/sensors/accelerometer": ["f", "a_body_x"],
               "/observer": ["phi", "phidot", "phiddot", "a_local", "slip_x", "slip_y"]}
    cal = _CalibrationData(n)
    slip_runs, flag_runs = _RunTracker(), _RunTracker()
    vision = _VisionNoise()
    first: dict = {}
    peak_slip = [-math.inf]
    logged_acc = [False]      # the master's compensated accelerometer in the log (finite somewhere)

    def pass1(k0: int, seg: dict) -> None:
        seg = checked(seg)
        tr, wh, obs = seg["/plant/truth"], seg["/plant/wheels"], seg["/observer"]
        if not first:
            first["t_ns"] = tr["t_ns"][:2]
            first["pose0"] = (tr["x"][0], tr["y"][0], tr["phi"][0])
            first["dt"] = float(np.median(np.diff(tr["t_ns"]))) * 1e-9
        t = tr["t"]
        true_slip = np.abs(wh["slip"]).max(axis=1)
        peak_slip[0] = max(peak_slip[0], float(np.nanmax(true_slip)))
        flags = obs["slip_x"].astype(bool) | obs["slip_y"].astype(bool)
        slip_runs.add(k0, true_slip > stable, t, true_slip)
        flag_runs.add(k0, flags, t, true_slip)
        cal.add(k0, obs, seg["/sensors/accelerometer"], flags)
        logged_acc[0] = logged_acc[0] or bool(np.isfinite(seg["/sensors/accelerometer"]["a_body_x"]).any())
        if with_vision:
            vision.truth(t, tr["x"], tr["y"])

    join1 = _Joiner(NEEDED, counts, pass1, size)

    def on_block1(topic, block):
        if topic == "/sensors/vision":
            vision.push(block)
        else:
            join1.push(topic, block)

    if with_vision:
        wanted1["/sensors/vision"] = ["x", "y", "t_taken"]
    stream_columns(log, wanted1, on_block1)
    join1.finish()
    vision_std = vision.finish() if with_vision else None
    comp, cal_desc = _calibrate(cal, g, SensorModel(dt=first["dt"], r_wheel=r_wheel, R=R, g=g).acc_r)
    dt = first["dt"]
    model = SensorModel(dt=dt, r_wheel=r_wheel, R=R, g=g)

    # Episodes: runs of true slip past the stable region, gaps < MERGE_S merged; windows +- WINDOW_S.
    merged: list[list] = []
    for a, b, ta, tb, peak in slip_runs.finish():
        if merged and ta - merged[-1][3] < MERGE_S:
            merged[-1][1], merged[-1][3], merged[-1][4] = b, tb, max(merged[-1][4], peak)
        else:
            merged.append([a, b, ta, tb, peak])
    episodes = [SlipEpisode(ta, tb, peak, None) for _, _, ta, tb, peak in merged]
    windows = [(e.t_start - WINDOW_S, e.t_end + WINDOW_S) for e in episodes]
    flag_list = flag_runs.finish()
    false_alarms = [(ta, tb) for _, _, ta, tb, _ in flag_list
                    if not any(ta <= hi and tb >= lo for lo, hi in windows)]
    clean = sum(1 for _, _, ta, tb, peak in flag_list
                if not any(ta <= hi and tb >= lo for lo, hi in windows) and peak < 0.05)
    w_lo = np.array([w[0] for w in windows])
    w_hi = np.maximum.accumulate(np.array([w[1] for w in windows])) if windows else np.zeros(0)
    latency_found = [False] * len(episodes)
    recovery: list[float | None] = [None] * len(episodes)
    recovery_found = [vision_std is None] * len(episodes)

    # Pass 2: the estimates, segment by segment, into running sums.
    t0, t1 = summary.start_ns * 1e-9, summary.end_ns * 1e-9
    figs = _Figures(t0, t1)
    errors: dict[str, dict[str, _Acc]] = {}
    errors_grip: dict[str, dict[str, _Acc]] = {}
    lag_sq = {a: np.zeros(MAX_LAG + 1) for a in ("x", "y", "phi")}
    lag_n = {a: np.zeros(MAX_LAG + 1) for a in ("x", "y", "phi")}
    pos_sq, pos_peak = np.zeros(2), np.zeros(2)
    carry: dict = {}
    wanted2 = {"/plant/truth": ["x", "y", "phi", "ax_local", "ay_local", "phiddot"],
               "/plant/wheels": ["slip"], "/sensors/encoders": ["counts"],
               "/sensors/accelerometer": ["f", "a_body_x", "a_body_y"],
               "/observer": ["x", "y", "phi", "phidot", "phiddot", "a_local", "slip_x", "slip_y"]}
    if with_fused:
        wanted2["/fused"] = ["phi", "ax", "ay"]
    sources: list[str] = []

    def pass2(k0: int, seg: dict) -> None:
        seg = checked(seg)
        tr, wh, enc, acc, obs = (seg[t] for t in NEEDED)
        t = tr["t"]
        m = len(t)
        mask = t > SKIP_S
        truth = {"x": tr["ax_local"], "y": tr["ay_local"], "phi": tr["phiddot"]}
        # double differencing, causal: the two ticks before the segment carried over
        # (observers.odometry.double_difference, causal: the two ticks before the segment carried over)
        if "counts" in carry:
            full = np.concatenate([carry["counts"], enc["counts"]])
            pose_full = dead_reckon(model, full, carry["pose"])
            pose = pose_full
        else:
            full = enc["counts"]
            pose_full = dead_reckon(model, full, first["pose0"])
            pose = np.concatenate([np.full((2, 3), np.nan), pose_full])
        dd = (pose[2:] - 2.0 * pose[1:-1] + pose[:-2]) / model.dt ** 2
        c, s_ = np.cos(pose[2:, 2]), np.sin(pose[2:, 2])
        dd_l = np.column_stack([c * dd[:, 0] + s_ * dd[:, 1], -s_ * dd[:, 0] + c * dd[:, 1]])
        carry["counts"] = full[-2:].copy()
        carry["pose"] = tuple(pose_full[-2])
        fa = comp.compensate(acc["f"], obs["phidot"], obs["phiddot"])
        est = {"observer": {"x": obs["a_local"][:, 0], "y": obs["a_local"][:, 1], "phi": obs["phiddot"]},
               "accelerometer (calibrated)": {"x": fa[:, 0], "y": fa[:, 1]}}
        if logged_acc[0]:
            est["accelerometer (logged)"] = {"x": acc["a_body_x"], "y": acc["a_body_y"]}
        if with_fused:
            fu = seg["/fused"]
            c2_, s2_ = np.cos(fu["phi"]), np.sin(fu["phi"])
            est["fused (acc + gated enc.)"] = {"x": c2_ * fu["ax"] + s2_ * fu["ay"],
                                               "y": -s2_ * fu["ax"] + c2_ * fu["ay"]}
        est["double diff"] = {"x": dd_l[:, 0], "y": dd_l[:, 1], "phi": dd[:, 2]}
        if not sources:
            sources.extend(est)
        if windows:
            j = np.searchsorted(w_lo, t, side="right") - 1
            in_win = (j >= 0) & (t <= w_hi[np.maximum(j, 0)])
        else:
            in_win = np.zeros(m, dtype=bool)
        grip = mask & ~in_win
        for src, per_axis in est.items():
            for a, v in per_axis.items():
                err = v - truth[a]
                errors.setdefault(src, {}).setdefault(a, _Acc()).add(err[mask])
                errors_grip.setdefault(src, {}).setdefault(a, _Acc()).add(err[grip])
                figs.add_hist(src, a, err[mask])
                figs.add(src, a, t, v)
        for a in ("x", "y", "phi"):
            figs.add("truth", a, t, truth[a])
            figs.truth_peak[a] = max(figs.truth_peak[a], float(np.nanmax(np.abs(truth[a]), initial=0.0)))
        # the observer's lag: est[k + L] against true[k], the last MAX_LAG ticks carried over
        prev_true = carry.get("lag_true", {a: np.zeros(0) for a in ("x", "y", "phi")})
        prev_mask = carry.get("lag_mask", np.zeros(0, dtype=bool))
        all_mask = np.concatenate([prev_mask, mask])
        off = len(prev_mask)
        for a in ("x", "y", "phi"):
            T = np.concatenate([prev_true[a], truth[a]])
            E = est["observer"][a]
            for L in range(MAX_LAG + 1):
                lo = max(0, L - off)                 # est ticks with a true tick L before them
                tr_sl = slice(off + lo - L, off + m - L)
                d = (E[lo:] - T[tr_sl])[all_mask[tr_sl]]
                lag_sq[a][L] += float(np.dot(d, d))
                lag_n[a][L] += len(d)
        carry["lag_true"] = {a: np.concatenate([prev_true[a], truth[a]])[-MAX_LAG:].copy() for a in ("x", "y", "phi")}
        carry["lag_mask"] = all_mask[-MAX_LAG:].copy()
        true_slip = np.abs(wh["slip"]).max(axis=1)
        flags = obs["slip_x"].astype(bool) | obs["slip_y"].astype(bool)
        figs.add("slip", "true", t, true_slip)
        figs.add("slip", "flags", t, flags.astype(float))
        pos_err = np.column_stack([obs["x"] - tr["x"], obs["y"] - tr["y"]])
        pos_sq[:] += (pos_err ** 2).sum(axis=0)
        pos_peak[:] = np.maximum(pos_peak, np.abs(pos_err).max(axis=0))
        figs.add("position", "x", t, pos_err[:, 0] * 1e3)
        figs.add("position", "y", t, pos_err[:, 1] * 1e3)
        for i, e in enumerate(episodes):
            if not latency_found[i] and windows[i][0] <= t[-1] and windows[i][1] >= t[0]:
                lo, hi = windows[i]
                k = np.flatnonzero(flags & (t >= lo) & (t <= hi))
                if len(k):
                    e.latency_s = float(t[k[0]] - e.t_start)
                    latency_found[i] = True
                elif hi <= t[-1]:
                    latency_found[i] = True
            if not recovery_found[i] and e.t_end < t[-1]:
                after = (t > e.t_end) & (np.abs(pos_err) < vision_std).all(axis=1)
                k = np.flatnonzero(after)
                if len(k):
                    recovery[i] = float(t[k[0]] - e.t_end)
                    recovery_found[i] = True

    join2 = _Joiner(joined, counts, pass2, size)
    stream_columns(log, wanted2, join2.push)
    join2.finish()
    figs.sources = sources
    lag_s = {}
    for a in ("x", "y", "phi"):
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = lag_sq[a] / lag_n[a]
        lag_s[a] = int(min(range(MAX_LAG + 1), key=lambda L: mean[L])) * dt
    return Comparison(str(log), {s: {a: acc_.stats() for a, acc_ in d.items()} for s, d in errors.items()},
                      {s: {a: acc_.stats() for a, acc_ in d.items()} for s, d in errors_grip.items()},
                      lag_s, cal_desc, stable, peak_slip[0], episodes, false_alarms, clean,
                      np.sqrt(pos_sq / n), pos_peak, vision_std, recovery, figs)
