"""How long a stop signal takes to end a paced live run (the figure tests/test_live.py prints but,
on a shared machine, does not assert): SIGINT / SIGTERM sent while `cosim run --live` sleeps in its
pacing, at --speed 1e-9, 0.001 and 1 (--wait), until the "interrupted by" line, and until exit.

    .venv/bin/python benchmarks/bench_signal_latency.py [--repeat 5]

Prints per case the median and worst time to the line and to the exit (ms) over the repeats.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASES = [("SIGINT", "1e-9", False), ("SIGTERM", "1e-9", False), ("SIGINT", "0.001", False), ("SIGTERM", "1", True)]


def _once(sig: str, speed: str, wait: bool, out: Path) -> tuple[float, float]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "cosim", "run", "x-move", "--duration", "5", "--live", "--port",
                             "0", "--speed", speed, "--out", str(out), "--quiet", *(["--wait"] if wait else [])],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines: list[tuple[float, str]] = []
    cv = threading.Condition()

    def read():
        for line in proc.stderr:
            with cv:
                lines.append((time.monotonic(), line))
                cv.notify_all()

    threading.Thread(target=read, daemon=True).start()

    def wait_for(pattern: str) -> float:
        with cv:
            while True:
                for t, line in lines:
                    if re.search(pattern, line):
                        return t
                if proc.poll() is not None and not cv.wait(1.0):
                    raise RuntimeError(f"cosim ended without {pattern!r}: {''.join(x for _, x in lines)}")
                cv.wait(0.05)

    try:
        wait_for("waiting for a client" if wait else r"live on ws://")
        time.sleep(0.5)   # inside the pacing sleep, or the wait
        t0 = time.monotonic()
        proc.send_signal(getattr(signal, sig))
        t_line = wait_for(rf"interrupted by {sig}") - t0
        proc.wait(30)
        return t_line, time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print(f"{'case':28s} {'line ms (median / worst)':>26s} {'exit ms (median / worst)':>26s}")
    with tempfile.TemporaryDirectory() as d:
        for sig, speed, wait in CASES:
            got = [_once(sig, speed, wait, Path(d) / "sig.mcap") for _ in range(args.repeat)]
            line, ext = [1000 * g[0] for g in got], [1000 * g[1] for g in got]
            name = f"{sig} --speed {speed}{' --wait' if wait else ''}"
            print(f"{name:28s} {statistics.median(line):12.0f} / {max(line):6.0f}      "
                  f"{statistics.median(ext):12.0f} / {max(ext):6.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
