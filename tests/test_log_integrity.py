"""A log is never silently wrong (issue 13): interrupted runs at random moments give logs whose
statistics, index and content agree with each other and with the ticks the run reached; two writers
on one target; outputs that would overwrite an input; sanitized default names.

Real runs of `cosim run` in subprocesses, real signals, the official mcap reader (indexed and
streaming) on the files they leave.
"""

from __future__ import annotations

import os
import random
import re
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from mcap.reader import NonSeekingReader, make_reader

ROOT = Path(__file__).resolve().parent.parent
EPOCH_NS = 1_767_225_600 * 1_000_000_000
PER_TICK = ("/plant/truth", "/plant/wheels", "/motors", "/sensors/encoders", "/sensors/accelerometer",
            "/planner", "/parking_brake", "/phimaker", "/traction", "/control", "/observer")


def _env(**extra):
    return {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg", **extra}


def _start(out: Path, *args, chunk: int | None = None, scenario: str = "sprint", duration: str = "60"):
    env = _env(**({"COSIM_MCAP_CHUNK_SIZE": str(chunk)} if chunk else {}))
    return subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", scenario, "--duration", duration,
                             "--out", str(out), "--quiet", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_ticks(out: Path, proc, min_bytes: int = 150_000, timeout: float = 60.0) -> None:
    """Wait until the run is logging ticks: its partial file has grown past the start-up records."""
    partial = out.with_name(out.name + ".partial")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if partial.exists() and partial.stat().st_size >= min_bytes:
            return
        time.sleep(0.02)
    raise AssertionError(f"the run did not start logging (rc {proc.poll()})")


def check_log_consistent(path: Path) -> int:
    """Statistics == chunk index == indexed read == stream read, per channel; every per-tick topic
    holds ticks 0..k-1 without a hole, k being the ticks the run says (/events) it reached.
    Returns k."""
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        stats = summary.statistics
        topic_of = {cid: ch.topic for cid, ch in summary.channels.items()}
        indexed: Counter = Counter()
        truth_t, events = [], []
        for _, channel, msg in reader.iter_messages():
            indexed[channel.topic] += 1
            if channel.topic == "/plant/truth":
                truth_t.append(msg.log_time - EPOCH_NS)
            elif channel.topic == "/events":
                events.append(msg.data)
        f.seek(0)
        streamed: Counter = Counter()
        for _, channel, _msg in NonSeekingReader(f, validate_crcs=True).iter_messages():
            streamed[channel.topic] += 1
    from_stats = Counter({topic_of[c]: n for c, n in stats.channel_message_counts.items() if n})
    assert stats.message_count == sum(from_stats.values())
    assert from_stats == indexed == streamed, (from_stats, indexed, streamed)
    assert stats.chunk_count == len(summary.chunk_indexes)
    assert stats.message_count == sum(indexed.values())
    # The ticks reached: the run's last event says where it ended.
    import orjson

    last = orjson.loads(events[-1])["message"]
    m = re.match(r"run end at (\d+\.\d{3}) s", last)
    assert m, last
    k = round(float(m.group(1)) * 1000)
    assert truth_t == [i * 1_000_000 for i in range(k)], "a hole or a duplicate in /plant/truth"
    for topic in PER_TICK:
        assert indexed[topic] == k, (topic, indexed[topic], k)
    assert stats.message_end_time - EPOCH_NS == max(truth_t)
    return k


def test_random_interrupts_leave_consistent_logs(tmp_path, fmus):
    """SIGINT (once or twice in quick succession) and SIGTERM at random moments of runs whose 16 KB
    chunks are flushed every few ticks, so that many signals land while a chunk is being written."""
    rng = random.Random(13)
    plan = [(signal.SIGINT, 1)] * 4 + [(signal.SIGINT, 2), (signal.SIGINT, 3), (signal.SIGTERM, 1),
                                       (signal.SIGTERM, 2)]
    results = []
    for batch in (plan[:4], plan[4:]):
        procs = []
        for i, (sig, times) in enumerate(batch):
            out = tmp_path / f"{len(results) + i}-{sig.name}-{times}.mcap"
            procs.append((out, sig, times, _start(out, chunk=16384)))
        for out, sig, times, proc in procs:
            _wait_for_ticks(out, proc)
        for out, sig, times, proc in procs:
            time.sleep(rng.uniform(0.0, 0.3))
            for _ in range(times):
                proc.send_signal(sig)
                time.sleep(rng.uniform(0.0, 0.01))
        for out, sig, times, proc in procs:
            _, err = proc.communicate(timeout=60)
            results.append((out, proc.returncode, err))
    for out, rc, err in results:
        assert rc == 130 and "Traceback" not in err, (out.name, rc, err)
        assert err.strip().splitlines()[-1] == "cosim: interrupted", err
        assert out.exists(), f"{out.name}: the finalized log was not moved onto its target"
        assert not out.with_name(out.name + ".partial").exists()
        assert not out.with_name(out.name + ".lock").exists()
        k = check_log_consistent(out)
        assert 100 < k < 60_000, (out.name, k)


def test_a_completed_run_is_consistent_and_atomic(tmp_path, fmus):
    out = tmp_path / "done.mcap"
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "x-move", "--duration", "0.3",
                        "--out", str(out), "--quiet"], cwd=ROOT, env=_env(COSIM_MCAP_CHUNK_SIZE="8192"),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert check_log_consistent(out) == 300
    assert sorted(p.name for p in tmp_path.iterdir()) == ["done.mcap"]


def test_a_second_writer_on_the_same_target_is_refused(tmp_path, fmus, capsys):
    from cosim.cli import main
    from cosim.logging.reader import log_summary

    out = tmp_path / "S.mcap"
    first = _start(out, scenario="x-move", duration="30")
    try:
        _wait_for_ticks(out, first, min_bytes=1)
        assert main(["run", "wet-patch", "--duration", "0.2", "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert err.strip() == (f"cosim: error: --out: {out} is being written by another run "
                               f"(pid {first.pid}); wait for it to end or choose another --out")
        assert not out.exists()            # the target appears only when the first run is finalized
    finally:
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=60)
    assert first.returncode == 130
    check_log_consistent(out)  # the first run's log, whole and alone
    assert log_summary(out).metadata["scenario"]["name"] == "x-move"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["S.mcap"]


def test_a_killed_run_leaves_the_old_target_and_no_stale_lock(tmp_path, fmus):
    from cosim.cli import main

    out = tmp_path / "k.mcap"
    out.write_bytes(b"previous log")
    proc = _start(out, scenario="x-move", duration="30")
    _wait_for_ticks(out, proc, min_bytes=1)
    proc.kill()
    proc.communicate(timeout=30)
    assert out.read_bytes() == b"previous log"   # never half-replaced
    assert out.with_name("k.mcap.partial").exists() and out.with_name("k.mcap.lock").exists()
    # The kernel dropped the dead run's lock: the next run on the target goes ahead.
    assert main(["run", "x-move", "--duration", "0.2", "--out", str(out), "--quiet"]) == 0
    assert check_log_consistent(out) == 200
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k.mcap"]


@pytest.mark.parametrize("which", ["scenario", "builtin", "fmu"])
def test_out_never_overwrites_an_input(tmp_path, fmus, which):
    from cosim.cli import main

    if which == "scenario":
        src = tmp_path / "mine.toml"
        src.write_text('name = "mine"\nduration = 0.1\n')
        before = src.read_bytes()
        args = ["run", str(src), "--out", str(src)]
    elif which == "builtin":
        src = ROOT / "scenarios" / "x-move.toml"
        before = src.read_bytes()
        args = ["run", "x-move", "--duration", "0.1", "--out", str(src)]
    else:
        src = fmus["TurtlePlant"]
        before = src.read_bytes()
        link = tmp_path / "plant-link.fmu"
        link.symlink_to(src)            # through a symlink too
        args = ["run", "x-move", "--duration", "0.1", "--out", str(link)]
    assert main(args) == 2
    assert src.read_bytes() == before


def test_out_into_a_directory_is_an_error(tmp_path, fmus, capsys):
    from cosim.cli import main

    assert main(["run", "x-move", "--duration", "0.1", "--out", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_default_log_name_stays_in_logs(tmp_path, fmus):
    from cosim.output import default_log_path, safe_log_name

    assert safe_log_name("../../x") == "_.._x.mcap"
    assert safe_log_name("/etc/passwd") == "_etc_passwd.mcap"
    assert safe_log_name("...") == "run.mcap"
    assert safe_log_name("wet-patch") == "wet-patch.mcap"
    for name in ("../../x", "/abs/path", "a/../../b", "..", "x\\..\\y", "\x00", "~root"):
        p = default_log_path(name)
        assert p.parent == Path("logs") and "/" not in p.name and not p.name.startswith(".")
    # For real: a scenario named "../../escape" run from tmp_path writes tmp_path/logs/...
    sc = tmp_path / "evil.toml"
    sc.write_text('name = "../../escape"\nduration = 0.05\n')
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(sc), "--quiet"], cwd=tmp_path,
                       env=_env(), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert [p.name for p in (tmp_path / "logs").iterdir()] == ["_.._escape.mcap"]
    assert not (tmp_path.parent.parent / "escape.mcap").exists()
