"""Cost of logging one 1 kHz tick of the closed loop: every 1 kHz topic, two /tf transforms, vision at
30 Hz and the write_scene call (which writes at 10 Hz). Prints microseconds per tick and the log size
per simulated second, side by side:

- McapLog: the foxglove-sdk writer (Rust), custom topics as orjson bytes into raw channels, /tf,
  /scene, /events through the SDK's typed (Protobuf) channels;
- the former hand-written writer (benchmarks/legacy_mcap_writer.py) with orjson and JSON /tf, /scene;
- the SDK's own dict path (Channel.log(dict), stdlib json) for the custom topics;
- the reference `mcap.writer.Writer` + stdlib json (custom topics only).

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

import foxglove as fg
import orjson
from mcap.writer import Writer

sys.path.insert(0, str(Path(__file__).resolve().parent))
from legacy_mcap_writer import McapStreamWriter  # noqa: E402

from cosim.logging import EPOCH_NS, TOPICS, McapLog, read_messages, read_topic_arrays  # noqa: E402
from cosim.logging.topics import example_payload  # noqa: E402

MS = 1_000_000
PER_TICK = [name for name, t in TOPICS.items() if t.is_custom and name != "/sensors/vision"]
CUSTOM = PER_TICK + ["/sensors/vision"]


def payload_pool(n: int = 97) -> dict[str, list[dict]]:
    """Payloads with full-precision floats (JSON length matters), built before timing."""
    pool = {}
    for name in CUSTOM:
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


def _tf_json(time_ns: int, parent: str, child: str, x: float, y: float, phi: float) -> dict:
    # what the former writer built for /tf (JSON foxglove.FrameTransform)
    sec, nsec = divmod(time_ns, 1_000_000_000)
    return {"timestamp": {"sec": sec, "nsec": nsec}, "parent_frame_id": parent, "child_frame_id": child,
            "translation": {"x": x, "y": y, "z": 0.0},
            "rotation": {"x": 0.0, "y": 0.0, "z": math.sin(0.5 * phi), "w": math.cos(0.5 * phi)}}


def bench_legacy(path: Path, ticks: int, pool: dict, scene: dict) -> float:
    """The former McapLog's hot path: orjson + the hand-written stream writer, JSON /tf and /scene."""
    dumps, opt = orjson.dumps, orjson.OPT_SERIALIZE_NUMPY
    with open(path, "wb") as f:
        w = McapStreamWriter(f, library="legacy")
        ch = {}
        for name in CUSTOM + ["/tf", "/scene"]:
            ch[name] = w.register_channel(name, "json", w.register_schema(name, "jsonschema", b"{}"))
        add = w.add_message
        last_scene = -10**12
        start = time.perf_counter()
        for k in range(ticks):
            t = k * MS
            lt = EPOCH_NS + t
            j = k % 97
            for name in PER_TICK:
                add(ch[name], lt, dumps(pool[name][j], option=opt), lt)
            if k % 33 == 0:
                add(ch["/sensors/vision"], lt, dumps(pool["/sensors/vision"][j], option=opt), lt)
            add(ch["/tf"], lt, dumps(_tf_json(lt, "world", "robot", 0.001 * k, 0.5, 0.01 * k)), lt)
            add(ch["/tf"], lt, dumps(_tf_json(lt, "world", "robot_estimate", 0.001 * k, 0.49, 0.01 * k)), lt)
            if t - last_scene >= 100 * MS:
                add(ch["/scene"], lt, dumps(scene), lt)
                last_scene = t
        elapsed = time.perf_counter() - start
        w.finish()
    return elapsed


def bench_sdk_dict(path: Path, ticks: int, pool: dict) -> float:
    """The SDK's own dict path for the custom topics (Channel.log(dict) -> stdlib json)."""
    ctx = fg.Context()
    with fg.open_mcap(path, allow_overwrite=True, context=ctx):
        ch = {name: fg.Channel(name, message_encoding="json", context=ctx) for name in CUSTOM}
        start = time.perf_counter()
        for k in range(ticks):
            lt = EPOCH_NS + k * MS
            j = k % 97
            for name in PER_TICK:
                ch[name].log(pool[name][j], log_time=lt)
        elapsed = time.perf_counter() - start
    return elapsed


def bench_reference(path: Path, ticks: int, pool: dict) -> float:
    """The same custom-topic messages through mcap.writer.Writer with json.dumps (no tf/scene)."""
    dumps = json.JSONEncoder(separators=(",", ":")).encode
    with open(path, "wb") as f:
        w = Writer(f)
        w.start("", "bench")
        channels = {}
        for name in CUSTOM:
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
    n_msgs = len(PER_TICK) + 2
    with tempfile.TemporaryDirectory() as tmp:
        ours, legacy = Path(tmp) / "ours.mcap", Path(tmp) / "legacy.mcap"
        bench_mcaplog(ours, 100, pool)
        scene = next(p for _, _, p in read_messages(ours, ["/scene"]))
        # interleaved, best of 3 each: load from other users of the machine hits them alike
        times = {"ours": [], "legacy": [], "dict": [], "ref": []}
        for _ in range(3):
            times["ours"].append(bench_mcaplog(ours, ticks, pool))
            times["legacy"].append(bench_legacy(legacy, ticks, pool, scene))
            times["dict"].append(bench_sdk_dict(Path(tmp) / "dict.mcap", ticks, pool))
            times["ref"].append(bench_reference(Path(tmp) / "ref.mcap", ticks, pool))
        t_ours, t_legacy, t_dict, t_ref = (min(times[k]) for k in ("ours", "legacy", "dict", "ref"))
        size, size_legacy = ours.stat().st_size, legacy.stat().st_size
        start = time.perf_counter()
        columns = read_topic_arrays(ours, "/plant/truth")
        t_read = time.perf_counter() - start
        assert len(columns["t"]) == ticks
    per = lambda t, n: f"{t / ticks * 1e6:6.1f} us per tick ({t / ticks / n * 1e6:.2f} us per message)"  # noqa: E731
    print(f"simulated {seconds:g} s = {ticks} ticks, {n_msgs} messages per tick + vision 30 Hz + scene 10 Hz; "
          "best of 3")
    print(f"McapLog, foxglove-sdk (all topics incl. tf, scene):    {per(t_ours, n_msgs)}  "
          f"{size / seconds / 1e6:.2f} MB/s simulated")
    print(f"former hand-written writer (same messages, JSON tf): {per(t_legacy, n_msgs)}  "
          f"{size_legacy / seconds / 1e6:.2f} MB/s simulated")
    print(f"foxglove-sdk dict path, stdlib json (custom only):    {per(t_dict, len(PER_TICK))}")
    print(f"mcap.writer.Writer + json (custom only):              {per(t_ref, len(PER_TICK))}")
    print(f"read_topic_arrays(/plant/truth): {t_read:.2f} s for {ticks} messages")
    print("budget: 200 us per tick for the whole loop at 5x real time")


if __name__ == "__main__":
    main()
