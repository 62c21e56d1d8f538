"""What engineers look at in a sweep table (PNG, matplotlib): a parameter against a metric, two
parameters as a heat map of a metric, and the Pareto front of time to target against peak slip.

Means are over every row that shares the plotted parameter values (seeds, other parameters,
scenarios); rows whose metric is nan (target not reached, a failed run) are left out and counted
in the title. A parameter with more than 12 distinct values (random / lhs draws) is binned into 8
equal bins for the heat map.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from cosim.errors import CosimError
from cosim.sweep.table import HEAD, TAIL
from cosim.sweep.worker import METRICS

LABELS = {
    "time_to_target_s": "time to target (s)", "bound_s": "physical bound (s)",
    "ratio_to_bound": "time / physical bound", "final_error_m": "final error (m)",
    "peak_wheel_slip": "peak wheel slip", "overshoot_m": "overshoot (m)",
    "max_lateral_m": "max |y| from the line (m)", "heading_excursion_rad": "heading excursion (rad)",
    "lowest_safety_factor": "lowest safety factor", "rtf": "real-time factor",
    "peak_slip_after_50ms": "peak wheel slip after 50 ms", "given_back_m": "ground given back (m)",
}
MAX_CATEGORIES = 12
BINS = 8


def param_columns(table) -> list[str]:
    meta = table.schema.metadata or {}
    raw = meta.get(b"cosim.sweep.params")
    if raw:
        return json.loads(raw)
    study = {"trial", "state", "objective", "runs", "errors", "not_reached", "locked", "first_error"}
    return [c for c in table.column_names if c not in HEAD and c not in TAIL and c not in study
            and not c.startswith("mean_")]


def pareto_front(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Indices of the points not dominated when minimising both a and b (nan points excluded),
    sorted by a."""
    idx = [i for i in np.argsort(a, kind="stable") if math.isfinite(a[i]) and math.isfinite(b[i])]
    front, best_b = [], math.inf
    for i in idx:
        if b[i] < best_b:
            front.append(i)
            best_b = b[i]
    return np.array(front, dtype=int)


def _col(table, name: str) -> np.ndarray:
    if name not in table.column_names:
        raise CosimError(f"--x/--y/--metric {name!r}: no such column; parameters: "
                         f"{', '.join(param_columns(table)) or '(none)'}; metrics: {', '.join(METRICS)}")
    return np.array(table.column(name).to_pylist(), dtype=object)


def _numeric(v: np.ndarray) -> np.ndarray:
    return np.array([math.nan if x is None else float(x) for x in v], dtype=float)


def _is_numeric(v: np.ndarray) -> bool:
    return all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v if x is not None)


def _categories(v: np.ndarray) -> tuple[list, np.ndarray, list[str]]:
    """(levels, index of each row, tick labels); numeric columns with many values are binned."""
    if _is_numeric(v) and len(set(v)) > MAX_CATEGORIES:
        x = _numeric(v)
        edges = np.linspace(np.nanmin(x), np.nanmax(x), BINS + 1)
        which = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, BINS - 1)
        labels = [f"{(edges[i] + edges[i + 1]) / 2:.3g}" for i in range(BINS)]
        return list(range(BINS)), which, labels
    levels = sorted(set(v), key=lambda x: (isinstance(x, str), x))
    pos = {lv: i for i, lv in enumerate(levels)}
    return levels, np.array([pos[x] for x in v]), [f"{lv:.4g}" if isinstance(lv, float) else str(lv) for lv in levels]


def _figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _name(table) -> str:
    meta = table.schema.metadata or {}
    return meta.get(b"cosim.sweep.name", b"sweep").decode()


def plot_param(table, x: str, metric: str, out: Path) -> Path:
    """Every row's metric against parameter x, one colour per scenario, and the mean per x value."""
    plt = _figure()
    xv, mv, sv = _col(table, x), _numeric(_col(table, metric)), _col(table, "scenario")
    fig, ax = plt.subplots(figsize=(7, 4.5))
    numeric = _is_numeric(xv)
    if numeric:
        xs = _numeric(xv)
        ticks = None
    else:
        levels, xs, ticks = _categories(xv)
        xs = xs.astype(float)
    for scen in sorted(set(sv)):
        m = (sv == scen) & np.isfinite(mv)
        (pts,) = ax.plot(xs[m], mv[m], "o", alpha=0.5, ms=4, label=f"{scen} (runs)")
        ux = sorted(set(xs[m]))
        if len(ux) <= 40:
            means = [np.mean(mv[m & (xs == u)]) for u in ux]
            ax.plot(ux, means, "-", lw=2, color=pts.get_color(), label=f"{scen} (mean)")
    if ticks is not None:
        ax.set_xticks(range(len(ticks)), ticks)
    missing = int(np.sum(~np.isfinite(mv)))
    ax.set_xlabel(x)
    ax.set_ylabel(LABELS.get(metric, metric))
    ax.set_title(f"{_name(table)}: {metric} vs {x}" + (f"  ({missing} rows without a value)" if missing else ""))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, out)


def plot_heatmap(table, x: str, y: str, metric: str, out: Path) -> Path:
    """Mean of the metric over each (x, y) cell; empty cells grey."""
    plt = _figure()
    xv, yv, mv = _col(table, x), _col(table, y), _numeric(_col(table, metric))
    xl, xi, xt = _categories(xv)
    yl, yi, yt = _categories(yv)
    grid = np.full((len(yl), len(xl)), np.nan)
    for j in range(len(yl)):
        for i in range(len(xl)):
            m = (xi == i) & (yi == j) & np.isfinite(mv)
            if m.any():
                grid[j, i] = float(np.mean(mv[m]))
    fig, ax = plt.subplots(figsize=(7, 5.5))
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.85")
    im = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", cmap=cmap)
    ax.set_xticks(range(len(xt)), xt, rotation=45 if len(xt) > 6 else 0)
    ax.set_yticks(range(len(yt)), yt)
    if grid.size <= 150:
        for j in range(grid.shape[0]):
            for i in range(grid.shape[1]):
                if math.isfinite(grid[j, i]):   # dark text on the bright end of viridis
                    dark = im.norm(grid[j, i]) > 0.6
                    ax.text(i, j, f"{grid[j, i]:.3g}", ha="center", va="center", fontsize=8,
                            color="k" if dark else "w")
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    fig.colorbar(im, ax=ax, label=LABELS.get(metric, metric) + " (mean)")
    missing = int(np.sum(~np.isfinite(mv)))
    ax.set_title(f"{_name(table)}: {metric}" + (f"  ({missing} rows without a value)" if missing else ""))
    return _save(fig, out)


def plot_pareto(table, out: Path, a: str = "time_to_target_s", b: str = "peak_wheel_slip") -> Path:
    """Every run in (a, b), the non-dominated ones (lower is better in both) joined and labelled
    with their parameters."""
    plt = _figure()
    av, bv = _numeric(_col(table, a)), _numeric(_col(table, b))
    params = param_columns(table)
    rows = table.select([c for c in ["scenario", "seed", *params] if c in table.column_names]).to_pylist()
    front = pareto_front(av, bv)
    fig, ax = plt.subplots(figsize=(7.5, 5))
    ok = np.isfinite(av) & np.isfinite(bv)
    ax.plot(av[ok], bv[ok], "o", color="0.6", ms=4, alpha=0.6, label="runs")
    if len(front):
        ax.plot(av[front], bv[front], "o-", color="C3", ms=6, label="Pareto front")
        for n, i in enumerate(front[:12]):   # staggered, so that neighbours' labels do not overlap
            text = ", ".join(f"{k.split('.')[-1]}={v:.3g}" if isinstance(v, float) else f"{k.split('.')[-1]}={v}"
                             for k, v in rows[i].items() if k in params)
            ax.annotate(text or rows[i]["scenario"], (av[i], bv[i]), fontsize=7, xytext=(4, 4 + 10 * (n % 3)),
                        textcoords="offset points")
    missing = int(np.sum(~ok))
    ax.set_xlabel(LABELS.get(a, a))
    ax.set_ylabel(LABELS.get(b, b))
    ax.set_title(f"{_name(table)}: Pareto front" + (f"  ({missing} runs not reaching the target or failed)"
                                                    if missing else ""))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, out)


def _save(fig, out: Path) -> Path:
    from cosim.analysis.figures import save_figure

    return save_figure(fig, out)


def plot_table(table, out_dir: Path, stem: str, x: str | None = None, y: str | None = None,
               metric: str = "time_to_target_s") -> list[Path]:
    """With x and y: the heat map; with x: the parameter plot; with neither: the Pareto front, a
    plot per parameter and, for two or more parameters, the heat map of the first two."""
    table = _study_as_sweep(table)
    _col(table, metric)
    if y and not x:
        raise CosimError("--y: needs --x (two parameters make the heat map)")
    if x and y:
        return [plot_heatmap(table, x, y, metric, out_dir / f"{stem}-{_safe(x)}-{_safe(y)}-{metric}.png")]
    if x:
        return [plot_param(table, x, metric, out_dir / f"{stem}-{_safe(x)}-{metric}.png")]
    params = param_columns(table)
    out = [plot_pareto(table, out_dir / f"{stem}-pareto.png")]
    out += [plot_param(table, p, metric, out_dir / f"{stem}-{_safe(p)}-{metric}.png") for p in params]
    if len(params) >= 2:
        out.append(plot_heatmap(table, params[0], params[1], metric,
                                out_dir / f"{stem}-{_safe(params[0])}-{_safe(params[1])}-{metric}.png"))
    return out


def _study_as_sweep(table):
    """A `cosim tune` study table plots like a sweep: its metric means under the metrics' names
    (one row per trial, "scenario" = the study), failed trials left out by their nan objective."""
    if "trial" not in table.column_names or "objective" not in table.column_names:
        return table
    import pyarrow as pa

    meta = table.schema.metadata or {}
    t = table.rename_columns([c.removeprefix("mean_") for c in table.column_names])
    name = meta.get(b"cosim.tune.name", b"study").decode()
    t = t.append_column("scenario", pa.array([name] * t.num_rows, pa.string()))
    return t.replace_schema_metadata({**meta, b"cosim.sweep.name": name.encode()})


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in name)
