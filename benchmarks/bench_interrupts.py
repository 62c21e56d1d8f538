"""Interrupt `cosim run` at random moments and check every log it leaves: do the statistics, the
chunk index, an indexed read, a streaming read and the ticks the run reached agree? (issue 13)

    .venv/bin/python benchmarks/bench_interrupts.py [--runs 6] [--chunk 16384] [--no-defer]

--chunk sets COSIM_MCAP_CHUNK_SIZE: small chunks are flushed every few ticks, so that a random
SIGINT often lands while a chunk is being handed over (with the default 1 MiB chunks it needs
hundreds of trials to see one). --no-defer runs the CLI with `cosim.run.interrupts` disabled (the
handler acts at once, as before the fix) to show what the deferral prevents.
"""

from __future__ import annotations

import argparse
import os
import random
import re
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

from mcap.reader import NonSeekingReader, make_reader

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from cosim.logging.reader import message_decoder  # noqa: E402

EPOCH_NS = 1_767_225_600 * 1_000_000_000
NO_DEFER = ("import sys, cosim.run.interrupts as i\n"
            "i.DeferredInterrupts._handler = lambda self, s, f: self._act(s, f)\n"
            "from cosim.cli import main\nsys.exit(main())\n")


def check(path: Path) -> str:
    """'ok' or what disagrees."""
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, validate_crcs=True)
            summary = reader.get_summary()
            topic_of = {c: ch.topic for c, ch in summary.channels.items()}
            stats = Counter({topic_of[c]: n for c, n in summary.statistics.channel_message_counts.items() if n})
            indexed, truth, events = Counter(), [], []
            for schema, ch, m in reader.iter_messages():
                indexed[ch.topic] += 1
                if ch.topic == "/plant/truth":
                    truth.append(m.log_time - EPOCH_NS)
                elif ch.topic == "/events":  # foxglove.Log, the SDK's Protobuf schema
                    events.append(message_decoder(schema, ch.message_encoding)(m.data)["message"])
            f.seek(0)
            streamed = Counter(ch.topic for _, ch, _ in NonSeekingReader(f, validate_crcs=True).iter_messages())
    except Exception as exc:  # noqa: BLE001
        return f"unreadable: {type(exc).__name__}: {exc}"
    if stats != indexed:
        d = sum(stats.values()) - sum(indexed.values())
        return f"statistics {sum(stats.values())} vs index {sum(indexed.values())} ({d:+d} messages)"
    if indexed != streamed:
        return f"index {sum(indexed.values())} vs stream {sum(streamed.values())}"
    m = re.match(r"run end at (\d+\.\d{3}) s", events[-1] if events else "")
    if not m:
        return "no run-end event"
    k = round(float(m.group(1)) * 1000)
    if truth != [i * 1_000_000 for i in range(k)]:
        gaps = [b - a for a, b in zip(truth, truth[1:]) if b - a != 1_000_000]
        return f"/plant/truth: {len(truth)} ticks vs {k} reached" + (f", gaps {gaps[:3]} ns" if gaps else "")
    per_tick = {t for t, n in indexed.items() if n >= k - 1 and t not in ("/tf", "/events")}
    uneven = {t: indexed[t] for t in per_tick if indexed[t] != k}
    if uneven:
        return f"partial tick: {uneven} vs {k}"
    return "ok"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=6)
    ap.add_argument("--chunk", type=int, default=16384)
    ap.add_argument("--no-defer", action="store_true")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    work = Path(tempfile.mkdtemp(prefix="bench-intr-"))
    env = {**os.environ, "PYTHONPATH": str(ROOT), "COSIM_MCAP_CHUNK_SIZE": str(args.chunk)}
    launcher = [sys.executable, "-c", NO_DEFER] if args.no_defer else [sys.executable, "-m", "cosim.cli"]
    verdicts: Counter = Counter()
    for start in range(0, args.runs, 3):
        procs = []
        for i in range(start, min(start + 3, args.runs)):
            out = work / f"r{i}.mcap"
            procs.append((out, subprocess.Popen([*launcher, "run", "sprint", "--duration", "60", "--out", str(out),
                                                 "--quiet"], cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                                                stderr=subprocess.PIPE, text=True)))
        for out, p in procs:
            partial = out.with_name(out.name + ".partial")
            while p.poll() is None and not (partial.exists() and partial.stat().st_size > 150_000):
                time.sleep(0.02)
        for out, p in procs:
            time.sleep(rng.uniform(0.0, 0.3))
            p.send_signal(signal.SIGINT)
        for out, p in procs:
            _, err = p.communicate(timeout=120)
            verdict = check(out) if out.exists() else "no log"
            if "Traceback" in err:
                verdict += " (+ traceback)"
            verdicts["ok" if verdict == "ok" else "bad"] += 1
            print(f"  {out.name}: exit {p.returncode}: {verdict}", flush=True)
    mode = "without the deferral" if args.no_defer else "with cosim.run.interrupts"
    print(f"{mode}, {args.chunk} B chunks: {verdicts['ok']} of {args.runs} interrupted logs consistent")


if __name__ == "__main__":
    main()
