"""Long logs: wall time, CPU time and peak memory of `cosim info`, `cosim plot` and `cosim compare`
on a 10-minute log (issue 13: under 30 s; issue 21: at most 400 MB at any length, `--minutes 30`).

    .venv/bin/python benchmarks/bench_long_log.py                 # runs `cosim run sprint --duration 600` first (~2 min)
    .venv/bin/python benchmarks/bench_long_log.py --log LONG.mcap # reuse a log

Each command runs as its own process; its peak RSS comes from wait4(). On a shared machine the wall
time depends on the load, so the CPU time (user + sys) is printed beside it.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def measure(args: list[str]) -> tuple[float, float, float, int]:
    """(wall s, cpu s, peak RSS MB, exit code) of one `cosim` process."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "cosim.cli", *args], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode(errors="replace")
    if proc.returncode != 0:
        raise SystemExit(f"cosim {' '.join(args)} failed ({proc.returncode}): {err.strip()}")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024, proc.returncode


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", help="an existing long log (default: run sprint for --minutes)")
    ap.add_argument("--minutes", type=float, default=10.0)
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="bench-long-"))
    log = Path(args.log) if args.log else work / "long.mcap"
    if not args.log:
        seconds = round(args.minutes * 60)
        wall, cpu, rss, _ = measure(["run", "sprint", "--duration", str(seconds), "--out", str(log), "--quiet"])
        print(f"cosim run sprint --duration {seconds}: {wall:6.1f} s wall, {cpu:6.1f} s CPU, {rss:6.0f} MB peak")
    size = log.stat().st_size / 1e6
    print(f"log: {log} ({size:.0f} MB)")
    rows = [("info", ["info", str(log)]),
            ("plot", ["plot", str(log), "--out", str(work / "plot.png")]),
            ("compare", ["compare", str(log), "--out", str(work / "compare")])]
    for name, cmd in rows:
        wall, cpu, rss, _ = measure(cmd)
        verdict = f"memory {'ok' if rss <= 400 else 'TOO BIG'}"
        if not args.log:   # the time target is 30 s per 10 simulated minutes
            scale = 10.0 / args.minutes
            verdict += ", time " + ("ok" if wall * scale < 30 else
                                    "CPU ok, machine loaded" if cpu * scale < 30 else "SLOW")
        print(f"cosim {name:8s} {wall:6.1f} s wall, {cpu:6.1f} s CPU, {rss:6.0f} MB peak   [{verdict}]")
    print(f"(outputs in {work})")


if __name__ == "__main__":
    main()
