"""Real stop signals to real `cosim run` processes at random moments (issue 12): SIGINT once and twice
(the second while the log is being finalized), SIGTERM, SIGHUP, and Ctrl-C during start-up. Every
run must end with one line on stderr, exit 128 + signal, and, once the log exists, a finalized log
that the mcap reader reads back in full (CRCs checked) holding every tick up to the stop.

A full disk: `--out /dev/full`, and a file-size limit (RLIMIT_FSIZE) that stops the writes mid-run.

`make test` runs one of each; `make fuzz` (COSIM_FUZZ=N) adds cases and runs 4 N rounds of each
(COSIM_SIGNAL_ROUNDS overrides), and prints the matrix (signal x moment -> ticks kept vs ticks run)."""

from __future__ import annotations

import os
import random
import re
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cosim.logging.reader import log_summary, read_messages

ROOT = Path(__file__).resolve().parent.parent
FUZZ = int(os.environ.get("COSIM_FUZZ", "0") or 0)
ROUNDS = int(os.environ.get("COSIM_SIGNAL_ROUNDS", "0") or 0) or (4 * FUZZ if FUZZ else 1)
MATRIX: list[dict] = []

CASES = [  # (label, first signal, second signal or None, moment)
    ("SIGINT once", signal.SIGINT, None, "run"),
    ("SIGINT twice", signal.SIGINT, signal.SIGINT, "run"),
    ("SIGTERM", signal.SIGTERM, None, "run"),
    ("SIGHUP", signal.SIGHUP, None, "run"),
    ("SIGINT start-up", signal.SIGINT, signal.SIGINT, "start-up"),
]
if FUZZ:
    CASES += [
        ("SIGTERM twice", signal.SIGTERM, signal.SIGINT, "run"),
        ("SIGHUP then SIGINT", signal.SIGHUP, signal.SIGINT, "run"),
        ("SIGTERM start-up", signal.SIGTERM, None, "start-up"),
        ("SIGHUP start-up", signal.SIGHUP, None, "start-up"),
    ]


def _env():
    return {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}


def _start(out: Path, duration: float = 30.0, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", "x-move", "--duration", str(duration),
                             "--out", str(out), "--quiet"], cwd=ROOT, env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def _handlers_installed(pid: int) -> bool:
    """cosim.run.signals.install() has run in the process: SIGTERM is caught (Linux /proc)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) >> (signal.SIGTERM - 1) & 1)
    except OSError:
        return False
    return False


def _log_kept(out: Path) -> tuple[int, float | None]:
    """Ticks in the log (every /plant/truth message, all read back) and the run's end time (s)."""
    ticks, end = 0, None
    for topic, _, msg in read_messages(out):
        if topic == "/plant/truth":
            ticks += 1
        elif topic == "/events" and msg["message"].startswith("run end at "):
            end = float(re.match(r"run end at ([0-9.]+) s", msg["message"]).group(1))
    return ticks, end


def _one(tmp_path: Path, label: str, first, second, moment: str, rng: random.Random) -> dict:
    out = tmp_path / f"{label.replace(' ', '_')}-{rng.randrange(10**9)}.mcap"
    proc = _start(out)
    t0 = time.monotonic()
    if moment == "start-up":
        # imports, FMU check and extraction: from the moment our handlers are in place (the
        # interpreter's own start-up before that runs no code of ours: a signal there gets Python's
        # default handling) to a random moment before the log exists
        while not _handlers_installed(proc.pid) and proc.poll() is None and time.monotonic() - t0 < 60:
            time.sleep(0.002)
        time.sleep(rng.uniform(0.0, 0.5))
    else:
        partial = out.with_name(out.name + ".partial")   # the log is written there, renamed at the end
        while not (partial.exists() or out.exists()) and time.monotonic() - t0 < 60:
            time.sleep(0.01)
        time.sleep(rng.uniform(0.02, 0.8))   # a random tick of the run
    proc.send_signal(first)
    if second is not None:
        time.sleep(rng.uniform(0.0, 0.05))   # people press it twice: during the finalization
        proc.send_signal(second)
    _, err = proc.communicate(timeout=120)
    row = {"case": label, "moment": moment, "rc": proc.returncode, "stderr": err.strip(),
           "log": out.exists(), "kept": None, "run": None, "lost": False}
    MATRIX.append(row)
    assert "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1 and err.startswith("cosim: interrupted by "), err
    # The first signal names the exit code; two that land before Python next looks at its signals
    # are handled in signal-number order (SIGINT before SIGTERM), so then either may be "first".
    codes = {128 + int(first)} | ({128 + int(second)} if second is not None else set())
    assert proc.returncode in codes, (proc.returncode, err)
    assert f"interrupted by {signal.Signals(proc.returncode - 128).name}" in err, err
    if out.exists():
        try:
            s = log_summary(out)
            kept, end = _log_kept(out)
        except Exception as exc:  # noqa: BLE001 - recorded, then the test fails on it
            row["lost"] = True
            raise AssertionError(f"{label}: unreadable log: {exc}") from None
        row["kept"], row["run"] = kept, None if end is None else round(end * 1000)
        # every tick up to the stop: ticks 0..k-1 logged, the end event says k ms
        assert end is not None and kept == round(end * 1000), (kept, end)
        assert s.duration_s >= 0
        m = re.search(r" at ([0-9.]+) s", err)
        assert m and round(float(m.group(1)) * 1000) == kept, err
    else:
        assert moment == "start-up", f"{label}: the run had started but left no log"
    return row


@pytest.fixture(scope="module")
def signal_runs(tmp_path_factory, fmus):
    """Every case x round, five processes at a time (most of a run's wall time is waiting)."""
    from concurrent.futures import ThreadPoolExecutor

    tmp = tmp_path_factory.mktemp("signals")
    seed = f"{os.getpid()}-{time.time_ns()}"

    def job(i, case):
        label, first, second, moment = case
        try:
            return label, _one(tmp, label, first, second, moment, random.Random(f"{seed}-{i}")), None
        except AssertionError as exc:
            return label, None, str(exc)

    jobs = [case for case in CASES for _ in range(ROUNDS)]
    with ThreadPoolExecutor(max_workers=5) as pool:
        results = list(pool.map(job, range(len(jobs)), jobs))
    out: dict[str, list] = {}
    for label, row, error in results:
        out.setdefault(label, []).append((row, error))
    return out


@pytest.mark.parametrize("label", [c[0] for c in CASES])
def test_signal_leaves_a_finalized_log_with_every_tick(signal_runs, label):
    errors = [e for _, e in signal_runs[label] if e]
    assert not errors, errors


def test_zz_print_signal_matrix():
    """The matrix, for the issue's figures (`make fuzz` shows it)."""
    if not MATRIX:
        pytest.skip("no signal runs in this session")
    print("\nsignal matrix: case, moment -> runs, logs, lost, ticks kept == ticks run")
    for label in dict.fromkeys(r["case"] for r in MATRIX):
        rows = [r for r in MATRIX if r["case"] == label]
        with_log = [r for r in rows if r["log"]]
        equal = sum(1 for r in with_log if r["kept"] == r["run"])
        kept = ", ".join(f"{r['kept']}/{r['run']}" for r in with_log[:6])
        print(f"  {label:20s} {rows[0]['moment']:9s} runs {len(rows):3d}  logs {len(with_log):3d}  "
              f"lost {sum(r['lost'] for r in rows)}  kept==run {equal}/{len(with_log)}  e.g. {kept}")


# ---------------------------------------------------------------------------------------------------
# A full disk


def test_dev_full_is_one_line_and_exit_1(tmp_path, fmus):
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "x-move", "--duration", "0.05",
                        "--out", "/dev/full", "--quiet"], cwd=ROOT, env=_env(), capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    # our line first; the foxglove-sdk writer (issue 9) adds its own "Failed to close MCAP writer"
    assert lines[0].startswith("cosim: error: log: cannot write /dev/full"), r.stderr
    assert all(ln.startswith(("cosim: error:", "Failed to close MCAP writer")) for ln in lines), r.stderr


def test_disk_that_fills_mid_run_keeps_what_fit(tmp_path, fmus):
    out = tmp_path / "limited.mcap"
    limit = 1_500_000   # bytes: about 1 s of log, then every write fails (EFBIG, like ENOSPC)

    def cap():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    r = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "x-move", "--duration", "3",
                        "--out", str(out), "--quiet"], cwd=ROOT, env=_env(), capture_output=True,
                       text=True, timeout=180, preexec_fn=cap)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot write" in lines[0] and "finalized with what fit" in lines[0], r.stderr
    kept = int(re.search(r"what fit: (\d+) messages up to ([0-9.]+) s", lines[0]).group(1))
    assert out.stat().st_size <= limit
    s = log_summary(out)   # finalized: summary and footer present, CRCs fine
    msgs = list(read_messages(out))
    assert len(msgs) == kept == sum(t.count for t in s.topics) and kept > 1000
    truth = [m for m in msgs if m[0] == "/plant/truth"]
    assert [t for _, t, _ in truth] == [k * 1_000_000 for k in range(len(truth))]   # no gap


@pytest.fixture
def small_fs(tmp_path):
    """A real 600 kB filesystem (tmpfs; mounting needs root, else the test is skipped: the
    RLIMIT_FSIZE test above covers the same writer path for any user)."""
    where = tmp_path / "small-fs"
    where.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=600k", "tmpfs", str(where)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def test_filling_tmpfs_stops_at_the_first_failed_write(small_fs, fmus):
    """The issue's reproducer: one line (not ~21,000), exit 1, OUT a finalized log of what fit."""
    out = small_fs / "x.mcap"
    r = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "x-move", "--duration", "2", "--out",
                        str(out), "--quiet"], cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=180)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "No space left on device" in lines[0], r.stderr
    kept, upto = re.search(r"finalized with what fit: (\d+) messages up to ([0-9.]+) s", lines[0]).groups()
    stopped = float(re.search(r"run stopped at ([0-9.]+) s", lines[0]).group(1))
    assert stopped < 1.0   # at the first failed write, not at the end of the 2 s run
    s = log_summary(out)
    assert s.message_count == int(kept) == len(list(read_messages(out))) and s.end_ns * 1e-9 == pytest.approx(float(upto))
    assert not out.with_name(out.name + ".partial").exists()


def test_nothing_fits_leaves_out_untouched_and_keeps_the_partial(tmp_path, fmus):
    """No complete chunk fits (a 100 kB file-size limit): OUT keeps its old content, the partial log
    stays, and the one line says so and how to recover it."""
    out = tmp_path / "x.mcap"
    out.write_bytes(b"the previous log")
    limit = 100_000

    def cap():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    r = subprocess.run([sys.executable, "-m", "cosim.cli", "run", "x-move", "--duration", "1", "--out",
                        str(out), "--quiet"], cwd=ROOT, env=_env(), capture_output=True, text=True,
                       timeout=180, preexec_fn=cap)
    partial = out.with_name(out.name + ".partial")
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "not finalized" in lines[0] and f"cosim recover {partial}" in lines[0], r.stderr
    assert out.read_bytes() == b"the previous log"
    assert partial.exists() and partial.stat().st_size <= limit
    assert f"log                        {partial}" in r.stdout


# ---------------------------------------------------------------------------------------------------
# A Ctrl-C that library code would drop

_DROPPED = r"""
import ctypes, os, signal, sys
from cosim.run import signals
from cosim.api import Simulation, load_scenario, override
from cosim.logging.reader import log_summary

signals.install()

class Finalized:
    def __del__(self):   # a Ctrl-C here would be printed as "Exception ignored" and dropped
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(2_000_000):
            pass

try:
    Finalized()
    for _ in range(10 ** 8):
        pass
    print("not interrupted")
except signals.Interrupted as exc:
    print("after __del__:", exc)
signals.reset()

@ctypes.CFUNCTYPE(None)
def callback():   # as fmpy's logger callback: ctypes prints and drops what it raises
    os.kill(os.getpid(), signal.SIGINT)
    for _ in range(2_000_000):
        pass

callback()
print("dropped:", signals.swallowed() == signal.SIGINT)
sim = Simulation(override(load_scenario("x-move"), ["duration=1"]), sys.argv[1])
try:
    sim.run()
    print("run completed")
except signals.Interrupted as exc:
    print("run:", exc, exc.summary.sim_time_s, log_summary(sys.argv[1]).message_count)
"""


def test_a_ctrl_c_that_library_code_drops_still_stops_the_run(tmp_path, fmus):
    """Real SIGINTs: one raised inside a finalizer is sent again outside it (no "Exception
    ignored"); one that a ctypes callback dropped still stops the run at its start (tick 0), with a
    finalized log, instead of the run going on to exit 0 (issue 21: 3 in 94 start-ups)."""
    out = tmp_path / "dropped.mcap"
    r = subprocess.run([sys.executable, "-c", _DROPPED, str(out)], cwd=ROOT, env=_env(), capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "after __del__: SIGINT" and "Exception ignored in: <function Finalized" not in r.stderr
    assert lines[1] == "dropped: True"
    assert lines[2].startswith("run: SIGINT 0.0 ") and int(lines[2].split()[-1]) > 0, r.stdout


@pytest.mark.parametrize("ignored, stopper, how", [(signal.SIGHUP, signal.SIGINT, "nohup"),
                                                   (signal.SIGINT, signal.SIGTERM, "background job of sh")])
def test_a_stop_signal_the_run_was_started_ignoring_stays_ignored(tmp_path, fmus, ignored, stopper, how):
    """SIG_IGN survives exec, and programs keep it: `nohup cosim run ...` must go on when the
    terminal closes (SIGHUP; it was stopped with exit 129), and a background job of a shell script
    without job control at a Ctrl-C (SIGINT). The ignored signal, sent while the run goes, does
    nothing (the log still grows after it); the next stop signal stops it with a finalized log."""
    import shutil

    out = tmp_path / "ignoring.mcap"
    partial = out.with_name(out.name + ".partial")
    if how == "nohup" and shutil.which("nohup"):
        cmd = ["nohup", sys.executable, "-m", "cosim.cli"]
        kw = {}
    else:   # what sh does for `cosim run ... &`, and nohup for SIGHUP
        cmd = [sys.executable, "-m", "cosim.cli"]
        kw = {"preexec_fn": lambda: signal.signal(ignored, signal.SIG_IGN)}
    proc = subprocess.Popen([*cmd, "run", "x-move", "--duration", "30", "--out", str(out), "--quiet"], cwd=ROOT,
                            env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, **kw)

    def size_grows_past(n: int) -> int:
        while True:
            assert proc.poll() is None, proc.stderr.read()
            size = partial.stat().st_size if partial.exists() else 0
            if size > n:
                return size
            time.sleep(0.02)

    size = size_grows_past(0)          # the run has started writing its log
    proc.send_signal(ignored)
    size_grows_past(size)              # ... and goes on after the ignored signal
    proc.send_signal(stopper)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + int(stopper), (proc.returncode, err)
    line = err.strip().splitlines()[-1]
    assert line.startswith(f"cosim: interrupted by {signal.Signals(stopper).name} at ") and "log finalized" in line
    assert log_summary(out).message_count > 0
