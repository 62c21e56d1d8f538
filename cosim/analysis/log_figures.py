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

    from cosim.logging.columns import StreamEnvelope, StreamMarks, stream_columns
    from cosim.logging.reader import check_columns, log_summary

    summary = log_summary(log)
    present = {t.topic for t in summary.topics if t.count > 0}
    needed = ["/plant/truth", "/planner", "/parking_brake", "/traction", "/plant/wheels"]
    missing = [t for t in needed if t not in present]
    if missing:
        raise CosimError(f"log: {log} has no messages on {', '.join(missing)}; cannot draw the figures")
    # One pass over the log for the fields drawn, streamed (cosim.logging.columns.stream_columns):
    # each chunk's values go into min/max envelopes of ~2000 time bins of the log's span and are
    # dropped, so the memory does not grow with the log's length, a one-tick spike still shows and
    # matplotlib draws a few thousand points per line, not a million.
    wanted = {"/plant/truth": ["ax_local", "ay_local", "vx", "vy"],
              "/planner": ["ax", "ay", "case_x", "case_y", "overshoot_x", "overshoot_y"],
              "/parking_brake": ["ax"], "/traction": ["safety_factor", "a_max", "slip_x"],
              "/plant/wheels": ["slip"]}
    if "/control" in present:
        wanted["/control"] = ["ref_vx", "ref_vy"]
    t0, t1 = summary.start_ns * 1e-9, summary.end_ns * 1e-9
    env: dict[tuple[str, str, int | None], StreamEnvelope] = {}
    slip_marks = StreamMarks(t0, t1)

    def series(topic, name, col=None):
        key = (topic, name, col)
        if key not in env:
            env[key] = StreamEnvelope(t0, t1)
        return env[key]

    def on_block(topic, block):
        # a log of another shape (arrays of other lengths): one line naming topic and field
        block = check_columns(log, topic, block)
        for name in wanted[topic]:
            v = block[name]
            if topic == "/traction" and name == "slip_x":
                slip_marks.add(block["t"], v)
            elif v.ndim == 2:
                for i in range(v.shape[1]):
                    series(topic, name, i).add(block["t"], v[:, i])
            else:
                series(topic, name).add(block["t"], v)

    counts = stream_columns(log, wanted, on_block)
    for topic in wanted:
        if not counts[topic]:
            raise CosimError(f"log: {log} has no messages on {topic}; cannot draw the figures")
    truth, plan, pb, tr, wh = needed
    ctl = "/control" if "/control" in wanted else None

    def curve(topic, name, col=None):
        if (topic, name, col) not in env:   # arrays shorter than the catalogue's (checked above)
            raise CosimError(f"log: {log}: {topic} {name} has no column {col}")
        return env[(topic, name, col)].result()

    def line(a, topic, name, *fmt, col=None, **kw):
        a.plot(*curve(topic, name, col), *fmt, **kw)

    def step(a, topic, name, **kw):
        a.step(*curve(topic, name), where="post", **kw)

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
    t_slip = slip_marks.result()   # more than 4000: one dot per 1/4000 of the time axis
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
