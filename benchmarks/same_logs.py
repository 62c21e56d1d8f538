"""Do two logs hold the same messages? Compares the decoded messages of every topic, per topic in time
order, and the metadata records; prints the differences (first few per topic) and exits 1 if any.
For refactors that must not change a run (issue 10's guard: same scenario and seed, same log).

    .venv/bin/python benchmarks/same_logs.py A.mcap B.mcap [--rtol 0] [--ignore-meta KEY ...]
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from cosim.logging import read_messages  # noqa: E402


def _messages(path):
    by_topic = defaultdict(list)
    for topic, t_ns, payload in read_messages(path):
        by_topic[topic].append((t_ns, payload))
    return by_topic


def _metadata(path) -> dict:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}


def _same(a, b, rtol: float) -> bool:
    if isinstance(a, float) and isinstance(b, (int, float)) or isinstance(b, float) and isinstance(a, (int, float)):
        if math.isnan(a) and math.isnan(b):
            return True
        return a == b or abs(a - b) <= rtol * max(abs(a), abs(b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k], rtol) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y, rtol) for x, y in zip(a, b))
    return a == b


def compare(a: str, b: str, rtol: float = 0.0, ignore_meta=("run",)) -> list[str]:
    """The differences between logs a and b, as lines (empty: the same)."""
    diffs = []
    ma, mb = _messages(a), _messages(b)
    for topic in sorted(set(ma) | set(mb)):
        xa, xb = ma.get(topic, []), mb.get(topic, [])
        if len(xa) != len(xb):
            diffs.append(f"{topic}: {len(xa)} messages against {len(xb)}")
        bad = [(ta, pa, pb) for (ta, pa), (tb, pb) in zip(xa, xb) if ta != tb or not _same(pa, pb, rtol)]
        for t, pa, pb in bad[:3]:
            keys = [k for k in set(pa) | set(pb) if not _same(pa.get(k), pb.get(k), rtol)]
            diffs.append(f"{topic} at {t * 1e-9:.3f} s: {sorted(keys)[:6]} differ, e.g. "
                         f"{ {k: (pa.get(k), pb.get(k)) for k in sorted(keys)[:2]} }")
        if len(bad) > 3:
            diffs.append(f"{topic}: {len(bad)} messages differ")
    meta_a, meta_b = _metadata(a), _metadata(b)
    for name in sorted(set(meta_a) | set(meta_b)):
        if name in ignore_meta:
            continue
        if meta_a.get(name) != meta_b.get(name):
            diffs.append(f"metadata {name}: differs")
    return diffs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--rtol", type=float, default=0.0, help="relative tolerance on numbers (default 0: equal)")
    ap.add_argument("--ignore-meta", nargs="*", default=["run"], help="metadata records not compared")
    args = ap.parse_args()
    diffs = compare(args.a, args.b, args.rtol, tuple(args.ignore_meta))
    print("\n".join(diffs) if diffs else f"same: {args.a} and {args.b}")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
