"""Internal errors that became clean errors (issue 21): one line, exit 2, nothing half-written."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cli_helpers import assert_one_error, run_cli

ROOT = Path(__file__).resolve().parent.parent


_main, _one_error = run_cli, assert_one_error


def test_a_set_value_of_100000_digits(tmp_path):
    rc, err = _main("run", "x-move", "--set", "planner.a_max=" + "1" * 100_000, "--out", tmp_path / "x.mcap")
    _one_error(rc, err, "--set planner.a_max:", "100000 characters; too long")
    assert len(err) < 300 and not (tmp_path / "x.mcap").exists()
    big = tmp_path / "big.toml"
    big.write_text("duration = " + "1" * 5000 + "\n")
    _one_error(*_main("run", big), "a number too long to read")


def _mount(where: Path, *options: str) -> None:
    where.mkdir()
    r = subprocess.run(["mount", *options, str(where)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount here: {r.stderr.decode().strip()}")


@pytest.fixture
def small_fs(tmp_path):
    """A real 300 kB filesystem (tmpfs; needs root, else skipped)."""
    where = tmp_path / "small-fs"
    _mount(where, "-t", "tmpfs", "-o", "size=300k", "tmpfs")
    yield where
    subprocess.run(["umount", "-l", str(where)], check=False)


@pytest.fixture
def read_only(tmp_path):
    """A real read-only folder (a read-only bind mount: even root cannot write there)."""
    where = tmp_path / "ro"
    where.mkdir()
    r = subprocess.run(["mount", "--bind", str(where), str(where)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot bind-mount here: {r.stderr.decode().strip()}")
    subprocess.run(["mount", "-o", "remount,bind,ro", str(where)], check=True)
    yield where
    subprocess.run(["umount", "-l", str(where)], check=False)


def test_recover_onto_a_full_filesystem(tmp_path, small_fs, fmus):
    log = tmp_path / "r.mcap"
    assert _main("run", "x-move", "--duration", "0.5", "--out", log, "--quiet")[0] == 0
    partial = tmp_path / "r.mcap.partial"
    partial.write_bytes(log.read_bytes()[:400_000])   # as a killed run leaves it, more than fits
    _one_error(*_main("recover", partial, "--out", small_fs / "x.mcap"),
               f"recover: cannot write {small_fs / 'x.mcap'}: No space left on device; nothing written")
    assert list(small_fs.iterdir()) == [] and partial.exists()


SPEC = '[sweep]\nscenarios = ["x-move"]\nset = ["duration=0.01"]\n[params]\n"planner.a_max" = { list = [1.0] }\n'


def test_sweep_into_an_unwritable_folder_before_any_run(tmp_path, read_only, monkeypatch):
    spec = tmp_path / "sw.toml"
    spec.write_text(SPEC)
    _one_error(*_main("sweep", spec, "--out", read_only / "t.parquet", "--workers", "1"),
               f"--out: cannot write into {read_only}/: Read-only file system")
    a_file = tmp_path / "a-file"
    a_file.write_text("")
    _one_error(*_main("sweep", spec, "--out", a_file / "t.parquet", "--workers", "1"), "is a file, not a folder")
    monkeypatch.chdir(read_only)   # the default sweeps/ in a read-only working directory
    _one_error(*_main("sweep", spec, "--workers", "1"), "default --out sweeps/", "Read-only file system")


def test_numba_without_a_cache_folder_runs_uncached(monkeypatch, capsys):
    # numba's own error when no cache locator can write (neither the checkout nor $HOME)
    import numba.core.caching as caching

    from cosim import jit

    monkeypatch.setattr(caching.CacheImpl, "_locator_classes", [])
    monkeypatch.setattr(jit, "_SAID", False)
    core = jit.njit(lambda x: x + 1.0)
    assert core(1.0) == 2.0
    assert "set NUMBA_CACHE_DIR" in capsys.readouterr().err


def test_live_at_the_smallest_speed_stops_cleanly(tmp_path, fmus):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = tmp_path / "l.mcap"
    p = subprocess.Popen([sys.executable, "-m", "cosim.cli", "run", "x-move", "--live", "--port", "0",
                          "--speed", "1e-308", "--out", str(out), "--quiet"], env=env, cwd=tmp_path,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    while not (tmp_path / "l.mcap.partial").exists():   # the run has started: the pacing is on
        assert p.poll() is None, p.stderr.read()
        time.sleep(0.02)
    time.sleep(0.3)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and "Traceback" not in err and "internal error" not in err, err
    assert "log finalized" in err.strip().splitlines()[-1]


def test_outputs_onto_a_full_filesystem_leave_no_half_written_file(tmp_path, small_fs, fmus):
    """`plot --out`, `compare --out`, `export-ssp` and `layout --out` onto a real tmpfs that fills
    during the write: one line, exit 2, and no truncated file (plot left a 0-byte PNG, compare and
    export-ssp cut-off ones); a file that was at the path stays as it was."""
    log = tmp_path / "f.mcap"
    assert _main("run", "x-move", "--duration", "0.3", "--out", log, "--quiet")[0] == 0
    olds = {name: small_fs / name for name in ("p.png", "a.ssp", "l.json")}
    for path in olds.values():
        path.write_bytes(b"an older file")
    st = os.statvfs(small_fs)
    (small_fs / "filler").write_bytes(b"\0" * (st.f_bavail * st.f_frsize - 4096))   # one block left
    _one_error(*_main("plot", log, "--out", olds["p.png"]), f"--out: cannot write {olds['p.png']}: No space left")
    _one_error(*_main("compare", log, "--out", small_fs / "cmp"), "No space left on device")
    _one_error(*_main("export-ssp", "--scenario", "x-move", olds["a.ssp"]), "No space left on device")
    _one_error(*_main("layout", log, "--out", olds["l.json"]), "No space left on device")
    assert all(path.read_bytes() == b"an older file" for path in olds.values())
    assert sorted(p.name for p in small_fs.rglob("*") if p.is_file()) == ["a.ssp", "filler", "l.json", "p.png"]
