"""Traction control on floors, directions, events and robots it was not tuned on (issue 17), run as a
user would judge it: a `cosim sweep` over generated scenarios, then one line per cell.

    .venv/bin/python benchmarks/bench_traction_robustness.py [--seeds 3] [--grid main|check]
        [--only SUBSTRING] [--set traction.x=...] [--workers N] [--out DIR]

Grid "main" (the issue's): floors mu.c1 0.4 / 0.55 / 0.7 / 0.85 / 1.0; moves +x, -x, +y, -y (5 m),
45 deg (3.5, 3.5) and +x while turning 180 deg; events none, the wet patch (wheels 1, 2 x0.3 at
0.5-0.9 s), a grip loss of the whole floor (x0.4) during acceleration (0.5 s) and during braking (at
0.75 of the cell's own no-event bound), a mu-split (wheel 3 x0.35 all the way); and on the nominal
floor (mu.c1 0.875) mass 25 / 40 kg and h_cog 0.05 / 0.20 m for every move. Grid "check": other
values of each (floors 0.45 / 0.62 / 0.93, moves 30 deg, -120 deg and -y while turning 90 deg, the
loss x0.5, a split at x0.5 on wheel 1, mass 33 kg, h_cog 0.12 m), for cells nobody tuned on.

Every run: the sprint's controller (planner fixed, a_max 6, v_max 3, the wheel method), 8 s. Per cell
(mean over seeds, worst seed for the spin): time / causal bound (cosim.analysis.bound, what the sweep's
`ratio_to_bound` is), the longest spin or lock (ms, cosim.analysis.quality), overshoot beyond the one the
causal bound cannot avoid, max |lateral|, heading excursion; then the worst cells and the verdicts
against issue 17's targets. The sweep table stays in --out (default sweeps/robustness-GRID/) for
`cosim sweep --plot` (the heat map: `--x plant.mu.c1`-like columns are in the scenario names, so the
bench writes its own heat map of ratio by move x floor, robustness-GRID.png).
"""

from __future__ import annotations

import argparse
import math
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cosim.analysis.bound import physical_bound  # noqa: E402
from cosim.config.scenario import from_dict, load as load_scenario  # noqa: E402

NOMINAL_C1 = 0.875
GRIDS = {
    "main": {
        "floors": (0.4, 0.55, 0.7, 0.85, 1.0),
        "moves": {"+x": (5.0, 0.0, 0.0), "-x": (-5.0, 0.0, 0.0), "+y": (0.0, 5.0, 0.0), "-y": (0.0, -5.0, 0.0),
                  "45deg": (3.5, 3.5, 0.0), "+x-turn180": (5.0, 0.0, math.pi)},
        "loss": 0.4, "split": (3, 0.35), "robots": (("m", 25.0), ("m", 40.0), ("h_cog", 0.05), ("h_cog", 0.20)),
    },
    "check": {
        "floors": (0.45, 0.62, 0.93),
        "moves": {"30deg": (4.33, 2.5, 0.0), "-120deg": (-2.0, -3.46, 0.0), "-y-turn90": (0.0, -4.0, math.pi / 2)},
        "loss": 0.5, "split": (1, 0.5), "robots": (("m", 33.0), ("h_cog", 0.12)),
    },
}
EVENTS = ("none", "wet", "loss-accel", "loss-brake", "split")


def _base(target, c1: float, plant_extra: dict) -> dict:
    d = load_scenario("sprint").to_dict()
    d["duration"] = 8.0
    d.setdefault("plant", {})["mu.c1"] = c1
    d["plant"].update(plant_extra)
    tx, ty, tphi = target
    d["events"] = [{"t": 0.0, "target": {"x": tx, "y": ty, "phi": tphi}}]
    return d


def _scenario(name: str, target, c1: float, event: str, grid: dict, plant_extra: dict) -> dict:
    d = _base(target, c1, plant_extra)
    ev = d["events"]
    if event == "wet":
        ev += [{"t": 0.5, "surface": {"wheels": [1, 2], "mu_scale": 0.3}},
               {"t": 0.9, "surface": {"wheels": [1, 2], "mu_scale": 1.0}}]
    elif event == "loss-accel":
        ev.append({"t": 0.5, "surface": {"wheels": [1, 2, 3], "mu_scale": grid["loss"]}})
    elif event == "loss-brake":
        t_nom = physical_bound(from_dict(d, name))
        ev.append({"t": round(0.75 * t_nom, 3), "surface": {"wheels": [1, 2, 3], "mu_scale": grid["loss"]}})
    elif event == "split":
        w, s = grid["split"]
        ev.append({"t": 0.0, "surface": {"wheels": [w], "mu_scale": s}})
    d["description"] = f"robustness cell {name}"
    d["name"] = name
    return d


def cells(grid: dict) -> dict[str, tuple]:
    """Cell name -> the arguments of `_scenario` (built only for the cells that run)."""
    out = {}
    for mv, target in grid["moves"].items():
        for c1 in grid["floors"]:
            for ev in EVENTS:
                name = f"{mv}_{ev}_c1-{c1:g}"
                out[name] = (name, target, c1, ev, grid, {})
        for key, val in grid["robots"]:
            name = f"{mv}_none_{key}-{val:g}"
            out[name] = (name, target, NOMINAL_C1, "none", grid, {key: val})
    return out


def _lit(v) -> str:
    from cosim.sweep.spec import toml_literal

    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_lit(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_lit(x) for x in v) + "]"
    return toml_literal(v)


def _toml(d: dict) -> str:
    toml_literal = _lit
    lines, tables = [], []
    for k, v in d.items():
        if k == "events":
            continue
        if isinstance(v, dict):
            tables.append((k, v))
        else:
            lines.append(f"{k} = {toml_literal(v)}")
    for k, v in tables:
        lines.append(f"[{k}]")
        lines += [f'"{kk}" = {toml_literal(vv)}' for kk, vv in v.items()]
    for e in d.get("events", []):
        lines.append("[[events]]")
        lines += [f"{kk} = {toml_literal(vv)}" for kk, vv in e.items()]
    return "\n".join(lines) + "\n"


def _fmt(v, spec: str, none: str = "-") -> str:
    return none if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, spec)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--grid", choices=sorted(GRIDS), default="main")
    ap.add_argument("--only", action="append", default=[], help="cells whose name contains this (repeatable)")
    ap.add_argument("--set", action="append", default=[], dest="sets", help="an override on every run")
    ap.add_argument("--workers", default=None)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    grid = GRIDS[args.grid]
    out = Path(args.out) if args.out else ROOT / "sweeps" / f"robustness-{args.grid}"
    scen_dir = out / "scenarios"
    scen_dir.mkdir(parents=True, exist_ok=True)
    all_cells = cells(grid)
    names = [n for n in all_cells if not args.only or any(s in n for s in args.only)]
    for n in names:
        (scen_dir / f"{n}.toml").write_text(_toml(_scenario(*all_cells[n])))
    sets = ", ".join(f"'{s}'" for s in args.sets)
    spec = out / "robustness.toml"
    spec.write_text(f"[sweep]\nname = \"robustness-{args.grid}\"\nseeds = {args.seeds}\nset = [{sets}]\n"
                    f"scenarios = [{', '.join(repr('scenarios/' + n + '.toml') for n in names)}]\n")
    table = out / "robustness.parquet"
    for p in (table, table.with_suffix(".csv"), out / "robustness.rows.jsonl"):
        p.unlink(missing_ok=True)   # the code changes between runs of a bench: never resume
    cmd = [str(Path(sys.executable).parent / "cosim"), "sweep", str(spec), "--out", str(table), "--quiet"]
    if args.workers:
        cmd += ["--workers", args.workers]
    rc = subprocess.call(cmd)
    if rc != 0:
        return rc
    return report(table, names)


def report(table: Path, names: list[str]) -> int:
    from cosim.sweep import read_table

    rows = read_table(table).to_pylist()
    by: dict[str, list] = {}
    for r in rows:
        by.setdefault(Path(r["scenario"]).stem, []).append(r)
    res = []
    print(f"{'cell':<28} {'ratio':>6} {'reached':>7} {'spin ms':>7} {'over+ mm':>8} {'lat mm':>6} {'head deg':>8}")
    for n in names:
        rs = by.get(n, [])
        if not rs:
            continue
        ratios = [r["ratio_to_bound"] for r in rs]
        reached = sum(not math.isnan(r["time_to_target_s"]) for r in rs)
        ratio = statistics.mean(ratios) if reached == len(rs) else math.inf
        spin = max(r.get("longest_spin_s", math.nan) for r in rs) * 1000
        b_over = rs[0].get("bound_overshoot_m", 0.0)
        b_over = 0.0 if b_over is None or math.isnan(b_over) else b_over
        over = statistics.mean(max(0.0, r["overshoot_m"] - b_over) for r in rs) * 1000
        lat = statistics.mean(r["max_lateral_m"] for r in rs) * 1000
        head = math.degrees(statistics.mean(r["heading_excursion_rad"] for r in rs))
        res.append((n, ratio, spin, over, lat, head))
        print(f"{n:<28} {_fmt(ratio, '6.3f', '   inf')} {reached:>3}/{len(rs):<3} {spin:>7.0f} {over:>8.1f} "
              f"{lat:>6.1f} {head:>8.2f}", flush=True)
    if not res:
        print("no cells")
        return 1
    finite = [r[1] for r in res if math.isfinite(r[1])]
    print(f"\n{len(res)} cells: mean ratio {statistics.mean(finite) if finite else math.nan:.3f} "
          f"(over {len(finite)} reached in every seed), {len(res) - len(finite)} not reached in some seed")
    for label, k, limit in (("ratio <= 1.15", 1, 1.15), ("no spin/lock > 50 ms", 2, 50.0),
                            ("overshoot <= 20 mm", 3, 20.0), ("lateral <= 30 mm", 4, 30.0),
                            ("heading <= 3 deg", 5, 3.0)):
        miss = sorted((r for r in res if not r[k] <= limit), key=lambda r: -r[k])
        worst = max(res, key=lambda r: r[k])
        print(f"  {label:<22} {len(res) - len(miss):>3}/{len(res)} cells; worst {worst[0]} {worst[k]:.3f}"
              + (f"; misses: {', '.join(r[0] for r in miss[:8])}{' ...' if len(miss) > 8 else ''}" if miss else ""))
    _heatmap(res, table.with_name(table.stem + ".png"))
    return 0


def _heatmap(res, path: Path) -> None:
    """Mean ratio to the causal bound per move (rows) and floor (columns), over the events."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cell = {}
    for n, ratio, *_ in res:
        mv, _ev, floor = n.split("_", 2)
        if floor.startswith("c1-"):
            cell.setdefault((mv, float(floor[3:])), []).append(min(ratio, 2.5))
    if not cell:
        return
    moves = sorted({k[0] for k in cell})
    floors = sorted({k[1] for k in cell})
    z = [[statistics.mean(cell.get((m, f), [math.nan])) for f in floors] for m in moves]
    fig, ax = plt.subplots(figsize=(7, 4))
    im = ax.imshow(z, cmap="viridis_r", vmin=1.0, vmax=1.5, aspect="auto")
    ax.set_xticks(range(len(floors)), [f"{f:g}" for f in floors])
    ax.set_yticks(range(len(moves)), moves)
    for i, row in enumerate(z):
        for j, v in enumerate(row):
            ax.text(j, i, f"{v:.2f}", ha="center", va="center", color="w" if v > 1.25 else "k", fontsize=8)
    ax.set_xlabel("plant.mu.c1")
    ax.set_title("time to target / causal bound (mean over events and seeds; capped at 2.5)")
    fig.colorbar(im, ax=ax)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"heat map: {path}")


if __name__ == "__main__":
    sys.exit(main())
