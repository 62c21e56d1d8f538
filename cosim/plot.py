"""`cosim plot LOG --out FILE.png`: the report-style figures, drawn from the log alone."""

from __future__ import annotations

from pathlib import Path

from cosim.errors import CosimError


def plot_log(log: str | Path, out: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cosim.logging.reader import log_summary, read_topic_arrays

    summary = log_summary(log)
    present = {t.topic for t in summary.topics if t.count > 0}
    needed = ["/plant/truth", "/planner", "/parking_brake", "/traction", "/plant/wheels"]
    missing = [t for t in needed if t not in present]
    if missing:
        raise CosimError(f"log: {log} has no messages on {', '.join(missing)}; cannot draw the figures")
    truth = read_topic_arrays(log, "/plant/truth")
    plan = read_topic_arrays(log, "/planner")
    pb = read_topic_arrays(log, "/parking_brake")
    tr = read_topic_arrays(log, "/traction")
    wh = read_topic_arrays(log, "/plant/wheels")
    ctl = read_topic_arrays(log, "/control") if "/control" in present else None

    fig, axes = plt.subplots(5, 1, figsize=(10, 13), sharex=True)
    name = summary.metadata.get("scenario", {}).get("name", Path(log).stem)
    fig.suptitle(f"{name}: {Path(log).name}")
    a = axes[0]
    a.plot(plan["t"], plan["ax"], label="planner ax")
    a.plot(pb["t"], pb["ax"], "--", label="parking brake ax")
    a.plot(truth["t"], truth["ax_local"], alpha=0.7, label="true ax (local)")
    a.plot(plan["t"], plan["ay"], label="planner ay")
    a.plot(truth["t"], truth["ay_local"], alpha=0.7, label="true ay (local)")
    a.set_ylabel("acceleration [m/s²]")
    a.legend(loc="upper right", fontsize=8, ncol=3)
    a = axes[1]
    a.step(plan["t"], plan["case_x"], where="post", label="case x")
    a.step(plan["t"], plan["case_y"], where="post", label="case y")
    a.step(plan["t"], plan["overshoot_x"], where="post", label="overshootflag x")
    a.step(plan["t"], plan["overshoot_y"], where="post", label="overshootflag y")
    a.set_ylabel("case / flag [-]")
    a.legend(loc="upper right", fontsize=8, ncol=4)
    a = axes[2]
    a.plot(tr["t"], tr["safety_factor"], label="safety factor")
    a.plot(tr["t"], tr["a_max"], label="a_max after correction [m/s²]")
    a.plot(tr["t"], tr["slip_x"].astype(float) * 0.5, ".", ms=2, label="slip x detected (0.5)")
    a.set_ylabel("traction")
    a.legend(loc="upper right", fontsize=8, ncol=3)
    a = axes[3]
    a.plot(truth["t"], truth["vx"], label="vx (true)")
    a.plot(truth["t"], truth["vy"], label="vy (true)")
    if ctl is not None:
        a.plot(ctl["t"], ctl["ref_vx"], "--", label="vx reference")
        a.plot(ctl["t"], ctl["ref_vy"], "--", label="vy reference")
    a.set_ylabel("velocity [m/s]")
    a.legend(loc="upper right", fontsize=8, ncol=4)
    a = axes[4]
    for i in range(3):
        a.plot(wh["t"], wh["slip"][:, i], label=f"wheel {i + 1}")
    a.axhline(0.2, color="k", lw=0.5, ls=":")
    a.axhline(-0.2, color="k", lw=0.5, ls=":")
    a.set_ylabel("unified slip [-]")
    a.set_xlabel("simulated time [s]")
    a.legend(loc="upper right", fontsize=8, ncol=3)
    for a in axes:
        a.grid(True, alpha=0.3)
    out = Path(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.tight_layout()
        fig.savefig(out, dpi=110)
    except OSError as exc:
        raise CosimError(f"--out: cannot write {out}: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)
    return out


def cmd_plot(args) -> int:
    out = plot_log(args.log, args.out)
    print(f"cosim plot: wrote {out}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("plot", help="draw the report-style figures of a log to a PNG",
                       description="Accelerations, cases and overshootflags, safety factor, velocities "
                                   "and wheel slip, from the MCAP log alone.")
    p.add_argument("log", help="an MCAP log written by `cosim run`")
    p.add_argument("--out", required=True, help="PNG file to write")
    p.set_defaults(func=cmd_plot)
