"""`cosim recover` after a real kill -9 of a running `cosim run`, and the CLI's exit codes, --json and
-V (real processes, real FMUs, real logs). The live view's tests are in test_live.py."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from cosim.api import Simulation, load_scenario, override
from cosim.logging import log_summary, read_messages
from cosim.logging.writer import EPOCH_NS

ROOT = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}


def cosim(*args, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim", *map(str, args)], capture_output=True, text=True,
                          cwd=ROOT, env=ENV, timeout=timeout)


def start(*args) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "cosim", *map(str, args)], cwd=ROOT, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def raw(path) -> list[tuple[str, int, bytes]]:
    with open(path, "rb") as f:
        return [(c.topic, m.log_time, bytes(m.data))
                for _, c, m in make_reader(f, validate_crcs=True).iter_messages(log_time_order=False)]


def read_progress_until(proc, seconds: float, timeout: float = 90) -> float:
    """Read the --progress line from the child's stderr until it reports `seconds` simulated."""
    deadline, buf = time.monotonic() + timeout, b""
    while time.monotonic() < deadline:
        c = proc.stderr.read(1)
        if not c:
            break
        buf += c
        m = re.findall(rb"\] +[\d.]+ %  ([\d.]+) / ", buf[-200:])
        if m and float(m[-1]) >= seconds and c == b"x":
            return float(m[-1])
    raise AssertionError(f"no progress past {seconds} s: {buf[-300:]!r}")


def test_kill_9_then_recover_gives_the_same_messages_as_a_clean_run(tmp_path, fmus):
    broken = tmp_path / "killed.mcap"
    proc = start("run", "x-move", "--duration", "6", "--out", broken, "--progress")
    reached = read_progress_until(proc, 1.6)
    proc.send_signal(signal.SIGKILL)          # no handler runs: the log is never finalized
    proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    # the run writes TARGET.partial and renames it only once finalized (cosim.run.output)
    missing = cosim("info", broken)
    assert missing.returncode == 2 and f"cosim recover {broken}.partial" in missing.stderr
    broken = broken.with_name(broken.name + ".partial")

    info = cosim("info", broken)
    assert info.returncode == 2 and "Traceback" not in info.stderr
    line, = info.stderr.strip().splitlines()
    assert "not finalized" in line and "complete chunks" in line and f"cosim recover {broken}" in line

    r = cosim("recover", broken)
    assert r.returncode == 0, r.stderr
    fixed = tmp_path / "killed.recovered.mcap"  # the default beside killed.mcap.partial
    assert fixed.is_file()
    got = raw(fixed)
    s = log_summary(fixed)
    assert s.message_count == len(got) > 10_000
    assert s.metadata["scenario"]["name"] == "x-move" and s.metadata["run"]["seed"] == "1"
    t_rec = (got[-1][1] - EPOCH_NS) * 1e-9
    # the same seed run to the same time: the recovered messages are its first ones, byte for byte
    ref = tmp_path / "ref.mcap"
    Simulation(override(load_scenario("x-move"), [f"duration={t_rec + 0.002:.3f}"]), ref, fmu_paths=fmus).run()
    assert got == raw(ref)[:len(got)]
    # the loss is at most the one chunk that was filling: compare with the chunks' time span
    with open(broken, "rb") as f:
        assert f.read(8) == b"\x89MCAP0\r\n"
    chunks = int(re.search(r"(\d+) complete chunks", line)[1])
    per_chunk = t_rec / chunks
    assert chunks >= 3 and reached - t_rec <= 1.2 * per_chunk + 0.02, (reached, t_rec, per_chunk)
    print(f"kill -9 at {reached:.3f} s simulated: recovered up to {t_rec:.3f} s; a chunk spans {per_chunk:.3f} s")
    # the recovered log has every topic and reads like any other
    assert {t.topic for t in s.topics} == {t.topic for t in log_summary(ref).topics}
    assert any(p["message"].startswith("run start") for _, _, p in read_messages(fixed, ["/events"]))


def test_recover_bad_input(tmp_path):
    r = cosim("recover", tmp_path / "missing.mcap")
    assert r.returncode == 2 and r.stderr.startswith("cosim: error: log: no such file")
    text = tmp_path / "notes.mcap"
    text.write_text("not a log\n")
    r = cosim("recover", text)
    assert r.returncode == 2 and "not an MCAP file" in r.stderr and "Traceback" not in r.stderr


def test_exit_codes_version_and_json(tmp_path, fmus, monkeypatch, capsys):
    from cosim import cli
    from cosim.errors import CosimError
    from cosim.system.fmu_blocks import Plant

    assert cosim("-V").stdout.strip().startswith("turtle-cosim ")
    assert cosim("run").returncode == 2              # argparse: missing SCENARIO
    assert cosim("run", "x-move", "--speed", "2").returncode == 2  # --speed without --live
    # a run that starts and then fails (an FMU error mid-run): exit 1, summary and finalized log
    real = Plant.step

    def failing(self, t_ns, mu_scale, force):
        if t_ns == 100 * 1_000_000:
            raise CosimError("plant (TurtlePlant): fmi2DoStep returned fmi2Error: simulated failure")
        return real(self, t_ns, mu_scale, force)

    monkeypatch.setattr(Plant, "step", failing)
    out = tmp_path / "failed.mcap"
    assert cli.main(["run", "x-move", "--duration", "0.5", "--out", str(out), "--json"]) == 1
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert not summary["completed"] and "simulated failure" in summary["error"]
    assert summary["simulated_s"] == pytest.approx(0.1)
    assert "cosim: error: run stopped at 0.100 s" in captured.err
    assert log_summary(out).end_ns == 100 * 1_000_000
    # info --json
    assert cli.main(["info", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["messages"] == log_summary(out).message_count and info["topics"]


def test_ctrl_c_exits_130_with_the_summary(tmp_path, fmus):
    out = tmp_path / "int.mcap"
    proc = start("run", "x-move", "--duration", "30", "--out", out, "--progress")
    read_progress_until(proc, 0.3)
    proc.send_signal(signal.SIGINT)
    stdout, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and b"Traceback" not in err
    assert b"(stopped early)" in stdout and b"cosim: interrupted" in err
    assert 0.29 <= log_summary(out).duration_s < 30
