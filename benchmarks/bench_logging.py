"""Cost of logging one 1 kHz tick of the closed loop: every 1 kHz topic, two /tf transforms, vision at
30 Hz and the write_scene call (which writes at 10 Hz). Prints microseconds per tick and the log size
per simulated second, for McapLog and, for comparison, the reference `mcap.writer.Writer` + stdlib json.

    .venv/bin/python benchmarks/bench_logging.py [seconds_of_simulated_time]

The real-time budget of the whole loop at 5x faster than real time is 200 us per tick.
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
import time
from pathlib import Path

from mcap.writer import Writer

from cosim.logging import EPOCH_NS, TOPICS, McapLog, read_topic_arrays
from cosim.logging.topics import example_payload

MS = 1_000_000
PER_TICK = [name for name, t in TOPICS.items() if t.is_custom and name != "/sensors/vision"]


def payload_pool(n: int = 97) -> dict[str, list[dict]]:
    """Payloads with full-precision floats (JSON length matters), built before timing."""
    pool = {}
    for name in PER_TICK + ["/sensors/vision"]:
        pool[name] = []
        for k in range(n):
            p = example_payload(name, float(k))
            for key, v in p.items():
                if isinstance(v, float):
                    p[key] = math.sin(0.37 * k + len(key)) * 1.2345678901
                elif isinstance(v, list) and v and isinstance(v[0], float):
                    p[key] = [math.cos(0.11 * k + j) * 3.3333333 for j in range(len(v))]
            pool[name].append(p)
    return pool


def bench_mcaplog(path: Path, ticks: int, pool: dict) -> float:
    with McapLog(path, {"bench": {"ticks": str(ticks)}}) as log:
        write, write_tf, write_scene = log.write, log.write_tf, log.write_scene
        start = time.perf_counter()
        for k in range(ticks):
            t = k * MS
            j = k % 97
            for name in PER_TICK:
                write(name, t, pool[name][j])
            if k % 33 == 0:
                write("/sensors/vision", t, pool["/sensors/vision"][j])
            write_tf(t, "world", "robot", 0.001 * k, 0.5, 0.01 * k)
            write_tf(t, "world", "robot_estimate", 0.001 * k, 0.49, 0.01 * k)
            write_scene(t, (3.0, 1.0, 0.0))
        elapsed = time.perf_counter() - start
    return elapsed


def bench_reference(path: Path, ticks: int, pool: dict) -> float:
    """The same custom-topic messages through mcap.writer.Writer with json.dumps (no tf/scene)."""
    dumps = json.JSONEncoder(separators=(",", ":")).encode
    with open(path, "wb") as f:
        w = Writer(f)
        w.start("", "bench")
        channels = {}
        for name in PER_TICK + ["/sensors/vision"]:
            sid = w.register_schema(TOPICS[name].schema_name, "jsonschema", b"{}")
            channels[name] = w.register_channel(name, "json", sid)
        start = time.perf_counter()
        for k in range(ticks):
            t = EPOCH_NS + k * MS
            j = k % 97
            for name in PER_TICK:
                w.add_message(channels[name], t, dumps(pool[name][j]).encode(), t)
            if k % 33 == 0:
                w.add_message(channels["/sensors/vision"], t, dumps(pool["/sensors/vision"][j]).encode(), t)
        elapsed = time.perf_counter() - start
        w.finish()
    return elapsed


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    ticks = int(seconds * 1000)
    pool = payload_pool()
    with tempfile.TemporaryDirectory() as tmp:
        ours = Path(tmp) / "ours.mcap"
        t_ours = min(bench_mcaplog(ours, ticks, pool) for _ in range(3))
        size = ours.stat().st_size
        start = time.perf_counter()
        columns = read_topic_arrays(ours, "/plant/truth")
        t_read = time.perf_counter() - start
        assert len(columns["t"]) == ticks
        ref = Path(tmp) / "ref.mcap"
        t_ref = min(bench_reference(ref, ticks, pool) for _ in range(3))
    n_msgs = len(PER_TICK) + 2
    print(f"simulated {seconds:g} s = {ticks} ticks, {n_msgs} messages per tick + vision 30 Hz + scene 10 Hz")
    print(f"McapLog (all topics incl. tf, scene):   {t_ours / ticks * 1e6:6.1f} us per tick "
          f"({t_ours / ticks / n_msgs * 1e6:.2f} us per message), best of 3")
    print(f"mcap.writer.Writer + json (custom only): {t_ref / ticks * 1e6:6.1f} us per tick "
          f"({t_ref / ticks / len(PER_TICK) * 1e6:.2f} us per message)")
    print(f"read_topic_arrays(/plant/truth): {t_read:.2f} s for {ticks} messages")
    print(f"log size: {size / seconds / 1e6:.2f} MB per simulated second (zstd)")
    print("budget: 200 us per tick for the whole loop at 5x real time")


if __name__ == "__main__":
    main()
