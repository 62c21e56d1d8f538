"""The report-style figures of a log (`cosim plot`), drawn from the log alone."""

from __future__ import annotations

from pathlib import Path

from cosim.errors import CosimError


def plot_log(log: str | Path, out: str | Path) -> Path:
    if Path(out).is_dir():   # matplotlib would write DIR.png beside it
        raise CosimError(f"--out: {out} is a folder; give the PNG file to write, e.g. {Path(out) / 'plot.png'}")
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cosim.logging.columns import envelope, read_columns
    from cosim.logging.reader import check_columns, log_summary

    summary = log_summary(log)
    present = {t.topic for t in summary.topics if t.count > 0}
    needed = ["/plant/truth", "/planner", "/parking_brake", "/traction", "/plant/wheels"]
    missing = [t for t in needed if t not in present]
    if missing:
        raise CosimError(f"log: {log} has no messages on {', '.join(missing)}; cannot draw the figures")
    # One pass over the log for the fields drawn (a 10-minute log: ~10 s, ~200 MB; see
    # cosim.logging.columns), then every line is decimated to the min/max of ~2000 time bins, so a
    # one-tick spike still shows and matplotlib draws a few thousand points per line, not 600 000.
    wanted = {"/plant/truth": ["ax_local", "ay_local", "vx", "vy"],
              "/planner": ["ax", "ay", "case_x", "case_y", "overshoot_x", "overshoot_y"],
              "/parking_brake": ["ax"], "/traction": ["safety_factor", "a_max", "slip_x"],
              "/plant/wheels": ["slip"]}
    if "/control" in present:
        wanted["/control"] = ["ref_vx", "ref_vy"]
    # a log of another shape (arrays of other lengths): one line naming topic and field
    d = {t: check_columns(log, t, cols) for t, cols in read_columns(log, wanted).items()}
    truth, plan, pb, tr, wh = (d[t] for t in needed)
    ctl = d.get("/control")
    for topic, cols in d.items():
        if not len(cols["t"]):
            raise CosimError(f"log: {log} has no messages on {topic}; cannot draw the figures")

    def line(a, cols, name, *fmt, col=None, **kw):
        y = cols[name] if col is None else cols[name][:, col]
        a.plot(*envelope(cols["t"], y), *fmt, **kw)

    def step(a, cols, name, **kw):
        a.step(*envelope(cols["t"], cols[name]), where="post", **kw)

    fig, axes = plt.subplots(5, 1, figsize=(10, 13), sharex=True)
    name = summary.metadata.get("scenario", {}).get("name", Path(log).stem)
    fig.suptitle(f"{name}: {Path(log).name}")
    a = axes[0]
    line(a, plan, "ax", label="planner ax")
    line(a, pb, "ax", "--", label="parking brake ax")
    line(a, truth, "ax_local", alpha=0.7, label="true ax (local)")
    line(a, plan, "ay", label="planner ay")
    line(a, truth, "ay_local", alpha=0.7, label="true ay (local)")
    a.set_ylabel("acceleration [m/s²]")
    a.legend(loc="upper right", fontsize=8, ncol=3)
    a = axes[1]
    step(a, plan, "case_x", label="case x")
    step(a, plan, "case_y", label="case y")
    step(a, plan, "overshoot_x", label="overshootflag x")
    step(a, plan, "overshoot_y", label="overshootflag y")
    a.set_ylabel("case / flag [-]")
    a.legend(loc="upper right", fontsize=8, ncol=4)
    a = axes[2]
    line(a, tr, "safety_factor", label="safety factor")
    line(a, tr, "a_max", label="a_max after correction [m/s²]")
    t_slip = tr["t"][tr["slip_x"].astype(bool)]
    if len(t_slip) > 4000:   # one dot per 1/4000 of the time axis is all a figure can show
        width = max(float(tr["t"][-1] - tr["t"][0]), 1e-3) / 4000
        t_slip = np.unique(np.floor(t_slip / width)) * width
    a.plot(t_slip, np.full(len(t_slip), 0.5), ".", ms=2, label="slip x detected (0.5)")
    a.set_ylabel("traction")
    a.legend(loc="upper right", fontsize=8, ncol=3)
    a = axes[3]
    line(a, truth, "vx", label="vx (true)")
    line(a, truth, "vy", label="vy (true)")
    if ctl is not None:
        line(a, ctl, "ref_vx", "--", label="vx reference")
        line(a, ctl, "ref_vy", "--", label="vy reference")
    a.set_ylabel("velocity [m/s]")
    a.legend(loc="upper right", fontsize=8, ncol=4)
    a = axes[4]
    for i in range(3):
        line(a, wh, "slip", col=i, label=f"wheel {i + 1}")
    a.axhline(0.2, color="k", lw=0.5, ls=":")
    a.axhline(-0.2, color="k", lw=0.5, ls=":")
    a.set_ylabel("unified slip [-]")
    a.set_xlabel("simulated time [s]")
    a.legend(loc="upper right", fontsize=8, ncol=3)
    for a in axes:
        a.grid(True, alpha=0.3)
    from cosim.analysis.figures import save_figure

    return save_figure(fig, out)
