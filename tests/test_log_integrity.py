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

from cosim.errors import CosimError
from cosim.logging.reader import message_decoder

ROOT = Path(__file__).resolve().parent.parent
EPOCH_NS = 1_767_225_600 * 1_000_000_000
PER_TICK = ("/plant/truth", "/plant/wheels", "/motors", "/sensors/encoders", "/sensors/accelerometer",
            "/planner", "/parking_brake", "/phimaker", "/traction", "/control", "/observer")


def _env(**extra):
    return {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg", **extra}


def _start(out: Path, *args, chunk: int | None = None, scenario: str = "sprint", duration: str = "60",
           tmpdir: Path | None = None):
    env = _env(**({"COSIM_MCAP_CHUNK_SIZE": str(chunk)} if chunk else {}),
               **({"TMPDIR": str(tmpdir)} if tmpdir else {}))
    return subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", scenario, "--duration", duration,
                             "--out", str(out), "--quiet", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_ticks(out: Path, proc, min_bytes: int = 150_000, timeout: float = 60.0,
                    newer_than: float = 0.0) -> None:
    """Wait until the run is logging ticks: its partial file has grown past the start-up records
    (and was written after `newer_than`, not a stale one left by a killed run)."""
    partial = out.with_name(out.name + ".partial")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            st = partial.stat()
        except FileNotFoundError:
            st = None
        if st is not None and st.st_size >= min_bytes and st.st_mtime > newer_than:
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
        for schema, channel, msg in reader.iter_messages():
            indexed[channel.topic] += 1
            if channel.topic == "/plant/truth":
                truth_t.append(msg.log_time - EPOCH_NS)
            elif channel.topic == "/events":  # foxglove.Log (Protobuf, the SDK's schema)
                events.append(message_decoder(schema, channel.message_encoding)(msg.data))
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
    last = events[-1]["message"]
    m = re.match(r"run end at (\d+\.\d{3}) s", last)
    assert m, last
    k = round(float(m.group(1)) * 1000)
    assert truth_t == [i * 1_000_000 for i in range(k)], "a hole or a duplicate in /plant/truth"
    for topic in PER_TICK:
        assert indexed[topic] == k, (topic, indexed[topic], k)
    assert stats.message_end_time - EPOCH_NS == max(truth_t)
    return k


def _fmu_dirs(tmp: Path) -> list[Path]:
    return sorted(p for p in tmp.iterdir() if p.name.startswith("cosim-fmu-"))


def _last_event(path: Path) -> str:
    with open(path, "rb") as f:
        schema, channel, msg = list(make_reader(f).iter_messages(topics=["/events"]))[-1]
    return message_decoder(schema, channel.message_encoding)(msg.data)["message"]


def test_random_interrupts_leave_consistent_logs(tmp_path, fmus, capsys):
    """Real `cosim run` processes with 16 KB chunks (flushed every few ticks, so that a signal often
    lands while a chunk is being written), all with their own TMPDIR:

    A gets SIGINT once, B three times in quick succession, at random moments; K is killed (SIGKILL)
    on a target that holds a previous log; then D runs on K's target (K's stale lock must not block
    it, K's extracted FMUs are removed when D starts, A's and B's are not: they are paused with
    SIGSTOP meanwhile, holding their locks and folders) and gets SIGTERM twice.
    While A runs, a second writer on its target is refused. Every finalized log: statistics ==
    index == stream read == ticks the run reached; no partial or lock file and no FMU folder left.
    """
    from cosim.cli import main

    rng = random.Random(13)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    killed = tmp_path / "killed.mcap"
    killed.write_bytes(b"previous log")
    runs = {name: (tmp_path / f"{name}.mcap", sig, times)
            for name, sig, times in (("A", "SIGINT", 1), ("B", "SIGINT", 3))}
    procs = {name: _start(out, chunk=16384, tmpdir=tmp) for name, (out, _, _) in runs.items()}
    procs["K"] = _start(killed, chunk=16384, tmpdir=tmp)
    for name, proc in procs.items():
        _wait_for_ticks(killed if name == "K" else runs[name][0], proc)
        proc.send_signal(signal.SIGSTOP)   # paused (locks and folders held), short logs, free CPU
    assert len(_fmu_dirs(tmp)) == 6   # each live run has its own two extracted FMUs
    out_a = runs["A"][0]
    assert main(["run", "wet-patch", "--duration", "0.2", "--out", str(out_a), "--quiet"]) == 2
    assert capsys.readouterr().err.strip() == (
        f"cosim: error: --out: {out_a} is being written by another run (pid {procs['A'].pid}); "
        f"wait for it to end or choose another --out")
    # K killed: the previous log untouched; its partial file, its (unlocked) lock file and its two
    # FMU folders left.
    procs.pop("K").kill()
    time.sleep(0.2)
    assert killed.read_bytes() == b"previous log"
    assert killed.with_name("killed.mcap.partial").exists() and killed.with_name("killed.mcap.lock").exists()
    assert len(_fmu_dirs(tmp)) == 6
    started = time.time()
    runs["D"] = (killed, "SIGTERM", 2)
    procs["D"] = _start(killed, chunk=16384, tmpdir=tmp)
    _wait_for_ticks(killed, procs["D"], newer_than=started + 0.01)
    assert len(_fmu_dirs(tmp)) == 6   # K's two removed by D's start; A's and B's untouched
    for name in ("A", "B"):
        procs[name].send_signal(signal.SIGCONT)
    for name, proc in procs.items():
        time.sleep(rng.uniform(0.0, 0.3))
        for _ in range(runs[name][2]):
            proc.send_signal(getattr(signal, runs[name][1]))
            time.sleep(rng.uniform(0.0, 0.01))
    results = [(runs[name][0], proc.returncode, proc.communicate(timeout=60)[1]) for name, proc in procs.items()]
    assert _fmu_dirs(tmp) == []   # removed at exit, Ctrl-C and SIGTERM included
    for out, _, err in results:
        rc = [p for n, p in procs.items() if runs[n][0] == out][0].returncode
        sig = [runs[n][1] for n in procs if runs[n][0] == out][0]
        # exit 128 + signal (130 Ctrl-C, 143 SIGTERM), one line naming the signal (issue 12)
        assert rc == 128 + int(getattr(signal, sig)) and "Traceback" not in err, (out.name, rc, err)
        assert err.strip().splitlines()[-1].startswith(f"cosim: interrupted by {sig} at "), err
        assert out.exists(), f"{out.name}: the finalized log was not moved onto its target"
        assert not out.with_name(out.name + ".partial").exists()
        assert not out.with_name(out.name + ".lock").exists()
        k = check_log_consistent(out)
        # the runs were logging ticks when signalled (the foxglove-sdk writer streams its chunks, so
        # the partial file passes _wait_for_ticks' size a few ticks earlier than it used to)
        assert 10 < k < 60_000, (out.name, k)
        assert _last_event(out) == f"run end at {k / 1000:.3f} s: interrupted ({sig})"


def test_a_completed_run_is_consistent_and_atomic(tmp_path, fmus, monkeypatch):
    from cosim.cli import main

    out = tmp_path / "done.mcap"
    monkeypatch.setenv("COSIM_MCAP_CHUNK_SIZE", "8192")
    assert main(["run", "x-move", "--duration", "0.3", "--out", str(out), "--quiet"]) == 0
    assert check_log_consistent(out) == 300
    assert sorted(p.name for p in tmp_path.iterdir()) == ["done.mcap"]
    # A second writer in this very process (flock locks are per open file): refused too.
    from cosim.run.output import OutputFile

    holder = OutputFile(out)
    holder.open()
    try:
        with pytest.raises(CosimError, match="is being written by another run"):
            OutputFile(out).open()
    finally:
        holder.abort()
    assert out.exists() and not (tmp_path / "done.mcap.lock").exists()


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


def test_default_log_name_stays_in_logs(tmp_path, fmus, monkeypatch):
    from cosim.run.output import default_log_path, safe_log_name

    assert safe_log_name("../../x") == "_.._x.mcap"
    assert safe_log_name("/etc/passwd") == "_etc_passwd.mcap"
    assert safe_log_name("...") == "run.mcap"
    assert safe_log_name("wet-patch") == "wet-patch.mcap"
    for name in ("../../x", "/abs/path", "a/../../b", "..", "x\\..\\y", "\x00", "~root"):
        p = default_log_path(name)
        assert p.parent == Path("logs") and "/" not in p.name and not p.name.startswith(".")
    # For real: a scenario named "../../escape" run from tmp_path writes tmp_path/logs/...
    from cosim.cli import main

    sc = tmp_path / "evil.toml"
    sc.write_text('name = "../../escape"\nduration = 0.05\n')
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(sc), "--quiet"]) == 0
    assert [p.name for p in (tmp_path / "logs").iterdir()] == ["_.._escape.mcap"]
    assert not (tmp_path.parent.parent / "escape.mcap").exists()
