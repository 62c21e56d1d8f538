"""Guard for speed work: every built-in scenario's results, before and after a change, for the same seed.

    .venv/bin/python benchmarks/check_same_results.py save BASE.pkl      # before the change
    .venv/bin/python benchmarks/check_same_results.py compare BASE.pkl   # after: prints differences
    .venv/bin/python benchmarks/check_same_results.py logs A.mcap B.mcap [--rtol 0]   # two logs

Each scenario (every built-in one and the guard runs `GUARDS`: the odometry and truth estimators, the
report's traction method, a low-friction floor) runs twice: with the full MCAP log (every message decoded and kept, numbers flattened
per topic and field) and without a log (the summary). `compare` runs them again and prints, per
scenario, the largest relative difference over the summaries and every logged number
(|a - b| / max(|a|, |b|, 1e-12); booleans, strings, counts must be equal), and exits 1 if any exceeds
--rtol (default 1e-9). Wall time and the real-time factor are not compared.
"""

from __future__ import annotations

import argparse
import math
import pickle
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

SKIP_SUMMARY = {"wall_time_s", "log_path"}
#: Guard runs beside the built-in scenarios: the paths no built-in scenario takes (name -> base, --set).
GUARDS = {
    "x-move:odometry": ("x-move", ["estimator.kind=odometry"]),
    "push:truth": ("push", ["estimator.kind=truth"]),
    "wet-patch:report": ("wet-patch", ["traction.method=report", "planner.mode=report"]),
    "sprint:mu0.4": ("sprint", ["plant.mu.c1=0.4"]),
}


def _flatten(prefix, value, out):
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}", v, out)
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _flatten(f"{prefix}[{i}]", v, out)
    else:
        out.setdefault(prefix, []).append(value)


def log_values(path) -> tuple[dict, dict]:
    """Every logged number of a log, flattened per topic and field, and the message times per topic."""
    from cosim.logging.reader import read_messages

    values: dict[str, list] = {}
    times: dict[str, list] = {}
    for topic, t_ns, payload in read_messages(path):
        times.setdefault(topic, []).append(t_ns)
        if topic == "/events":
            payload = {k: v for k, v in payload.items() if k not in ("timestamp",)}
        _flatten(topic, payload, values)
    return values, times


def run_one(name: str) -> dict:
    import dataclasses

    from cosim.api import Simulation
    from cosim.config.scenario import variant

    base, sets = GUARDS.get(name, (name, []))
    with tempfile.TemporaryDirectory(prefix="same-") as tmp:
        path = Path(tmp) / "run.mcap"
        s_log = Simulation(variant(base, sets), path).run()
        values, times = log_values(path)
    s_nolog = Simulation(variant(base, sets), None).run()
    summ = {}
    for tag, s in (("log", s_log), ("nolog", s_nolog)):
        for k, v in dataclasses.asdict(s).items():
            if k not in SKIP_SUMMARY:
                summ[f"summary[{tag}].{k}"] = [v]
    return {"values": values, "times": times, "summary": summ}


def _diff(a, b) -> float:
    if isinstance(a, bool) or isinstance(b, bool) or isinstance(a, str) or isinstance(b, str) or a is None or b is None:
        return 0.0 if a == b else math.inf
    a, b = float(a), float(b)
    if a == b or (math.isnan(a) and math.isnan(b)):
        return 0.0
    return abs(a - b) / max(abs(a), abs(b), 1e-12)


def compare(base: dict, new: dict, rtol: float) -> bool:
    ok = True
    for name in sorted(base):
        b, n = base[name], new[name]
        worst, where, bad = 0.0, None, []
        if b["times"] != n["times"]:
            bad.append("message times or counts differ: " + ", ".join(
                f"{t} {len(b['times'].get(t, []))}->{len(n['times'].get(t, []))}"
                for t in sorted(set(b["times"]) | set(n["times"])) if b["times"].get(t) != n["times"].get(t)))
        for group in ("summary", "values"):
            keys = set(b[group]) | set(n[group])
            for key in sorted(keys):
                va, vb = b[group].get(key), n[group].get(key)
                if va is None or vb is None or len(va) != len(vb):
                    bad.append(f"{key}: missing or different length")
                    continue
                for i, (x, y) in enumerate(zip(va, vb)):
                    d = _diff(x, y)
                    if d > worst:
                        worst, where = d, f"{key}[msg {i}]: {x!r} -> {y!r}"
        flag = "ok" if worst <= rtol and not bad else "DIFFERS"
        ok &= flag == "ok"
        print(f"  {name:<16} {flag:<8} max rel diff {worst:.3g}" + (f"  at {where}" if worst else ""))
        for line in bad[:5]:
            print(f"      {line}")
    return ok


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=("save", "compare", "logs"))
    ap.add_argument("file")
    ap.add_argument("other", nargs="?", help="logs: the second log")
    ap.add_argument("--rtol", type=float, default=1e-9)
    ap.add_argument("--only", nargs="*", help="scenario names (default: all built-in and the guard runs)")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)
    if args.action == "logs":   # two logs of the same scenario and seed, e.g. from two checkouts
        if not args.other:
            ap.error("logs: needs two log files")
        results = {}
        for tag, path in (("a", args.file), ("b", args.other)):
            values, times = log_values(path)
            results[tag] = {"values": values, "times": times, "summary": {}}
        same = compare({Path(args.other).stem: results["a"]}, {Path(args.other).stem: results["b"]}, args.rtol)
        return 0 if same else 1
    from cosim.config.scenario import builtin_names

    names = args.only or list(builtin_names()) + list(GUARDS)
    with ProcessPoolExecutor(args.jobs) as ex:
        results = dict(zip(names, ex.map(run_one, names)))
    if args.action == "save":
        Path(args.file).write_bytes(pickle.dumps(results))
        print(f"saved {len(results)} scenarios to {args.file}")
        return 0
    base = pickle.loads(Path(args.file).read_bytes())
    base = {k: v for k, v in base.items() if k in results}
    return 0 if compare(base, results, args.rtol) else 1


if __name__ == "__main__":
    sys.exit(main())
