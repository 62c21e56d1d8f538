"""The report's simulations (4.4.1-4.4.3, ch. 5, 7.4.1-7.4.4) on the
ideal plant, one PNG each, report mode beside the mode with the fixes (or a named option)."""

from __future__ import annotations

from pathlib import Path

from cosim.analysis.figures import save_figure
from cosim.motion.ideal_plant import REPORT_SCENARIOS, SimResult, run_report_scenario
from cosim.motion.options import MotionOptions, apply_overrides

# what each figure compares with report mode (None: the "fixed" mode)
_COMPARE = {"4.4.1": {"planner.clamp_accel": True}, "4.4.2": {"planner.clamp_accel": True}}


def _panels(name: str) -> list[tuple[str, list[tuple[str, str]]]]:
    traction = name.startswith("7.")
    rows = [
        ("acceleration after parking brake (m/s^2)", [("ax_pb", "x"), ("ay_pb", "y")]),
        ("velocity (m/s)", [("vx", "x"), ("vy", "y")]),
        ("position (m)", [("x", "x"), ("y", "y")]),
        ("case", [("case_x", "x"), ("case_y", "y")]),
        ("overshootflag", [("overshoot_x", "x"), ("overshoot_y", "y")]),
    ]
    if traction:
        rows.insert(1, ("safety factor / imposed error (m/s^2)",
                        [("safety_factor", "sf"), ("err_x", "error x"), ("roundmax_x", "roundmax x")]))
    return rows


def plot(results: list[tuple[str, SimResult]], path: Path) -> None:
    """One PNG: a column per run (label, result), a row per signal group."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    name = results[0][1].scenario.name
    rows = _panels(name)
    fig, axes = plt.subplots(len(rows), len(results), figsize=(6.5 * len(results), 2.0 * len(rows)),
                             sharex=True, squeeze=False)
    for j, (label, r) in enumerate(results):
        for i, (title, signals) in enumerate(rows):
            ax = axes[i][j]
            for key, lab in signals:
                y = r[key]
                if key == "roundmax_x":
                    y = y.clip(0, None) / 5.0  # scaled to [0, 1] beside the safety factor
                    lab = "roundmax x / 5"
                ax.step(r["t"], y, where="post", label=lab, lw=1.0)
            ax.set_ylabel(title, fontsize=7)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="best")
        axes[0][j].set_title(f"{name} ({label})", fontsize=9)
        axes[-1][j].set_xlabel("time (s)")
    fig.suptitle(results[0][1].scenario.description, fontsize=9)
    save_figure(fig, path)


def make_figures(out: Path, names: list[str] | None = None) -> list[Path]:
    """Run each scenario in report mode and with its fix, write `<out>/sim_<name>.png`."""
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in names or list(REPORT_SCENARIOS):
        report = run_report_scenario(name, MotionOptions.from_mode("report"))
        if name in _COMPARE:
            label = ", ".join(f"{k}={v}" for k, v in _COMPARE[name].items())
            other = run_report_scenario(name, apply_overrides(MotionOptions(), _COMPARE[name]))
        else:
            label, other = "fixed mode", run_report_scenario(name, MotionOptions.from_mode("fixed"))
        path = out / f"sim_{name.replace('.', '_')}.png"
        plot([("report mode", report), (label, other)], path)
        paths.append(path)
    return paths
