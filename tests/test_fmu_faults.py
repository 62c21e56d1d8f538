"""Broken FMU files (issue 12): missing, random bytes, truncated (archive and binary), another FMI
version, a non-numeric start value, a wrong GUID, a directory; a read-only or unwritable build folder.
Each is one line through the real CLI, exit 2, ending in "rebuild with `cosim build-fmus --force`",
never a traceback or a crash (a truncated .so SIGBUSes dlopen: it must be caught before).

The CLI runs in a subprocess whose cosim.fmu.build.BUILD_DIR points at a copy of fmus/build/ with
one FMU broken (the stamps copied too, so the copy counts as current and nothing is rebuilt)."""

from __future__ import annotations

import os
import random
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cosim.fmu.build import BUILD_DIR, MODELS

ROOT = Path(__file__).resolve().parent.parent
SO = "binaries/linux64/TurtlePlant.so"
HINT = "rebuild with `cosim build-fmus --force`"


def _rewrite(src: Path, dst: Path, edit) -> None:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = edit(item.filename, zin.read(item.filename))
            if data is not None:
                zout.writestr(item, data)


def _md(edit):
    return lambda name, data: edit(data) if name == "modelDescription.xml" else data


def _so(edit):
    return lambda name, data: edit(data) if name == SO else data


FAULTS = {
    "random-bytes": lambda src, dst: dst.write_bytes(random.Random(1).randbytes(60_000)),
    "empty": lambda src, dst: dst.write_bytes(b""),
    "truncated-archive": lambda src, dst: dst.write_bytes(src.read_bytes()[: src.stat().st_size // 3]),
    "no-binary": lambda src, dst: _rewrite(src, dst, lambda n, d: None if n == SO else d),
    "random-binary": lambda src, dst: _rewrite(src, dst, _so(lambda d: random.Random(2).randbytes(len(d)))),
    "truncated-binary": lambda src, dst: _rewrite(src, dst, _so(lambda d: d[: len(d) // 2])),
    "truncated-binary-tail": lambda src, dst: _rewrite(src, dst, _so(lambda d: d[:-64])),
    "fmi-3.0": lambda src, dst: _rewrite(src, dst, _md(lambda d: d.replace(b'fmiVersion="2.0"', b'fmiVersion="3.0"'))),
    "fmi-1.0": lambda src, dst: _rewrite(src, dst, _md(lambda d: d.replace(b'fmiVersion="2.0"', b'fmiVersion="1.0"'))),
    "non-numeric-start": lambda src, dst: _rewrite(src, dst, _md(lambda d: d.replace(b'start="30.0"', b'start="heavy"', 1))),
    "not-xml": lambda src, dst: _rewrite(src, dst, _md(lambda d: d[: len(d) // 2])),
    "wrong-guid": lambda src, dst: _rewrite(src, dst, _md(lambda d: re.sub(
        rb'guid="[^"]+"', b'guid="{00000000-0000-0000-0000-000000000000}"', d, count=1))),
    "directory": lambda src, dst: dst.mkdir(),
}


def _copy_build(tmp_path: Path) -> Path:
    build = tmp_path / "build"
    build.mkdir()
    for model in MODELS:
        for name in (f"{model}.fmu", f"{model}.fmu.sha256"):
            shutil.copy2(BUILD_DIR / name, build / name)
    return build


# One process runs the CLI on every broken build in turn (in-process `cosim.cli.main`, stderr captured
# per call): a crash (SIGBUS from a truncated binary) would end it, and fail every case.
_RUNNER = """
import contextlib, io, json, sys
from pathlib import Path
import cosim.fmu.build as b
from cosim.cli import main
results = {}
for name, build, out in json.loads(sys.argv[1]):
    b.BUILD_DIR = Path(build)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(["run", "x-move", "--duration", "0.01", "--out", out, "--quiet"])
    results[name] = {"rc": rc, "stderr": err.getvalue()}
print(json.dumps(results))
"""


@pytest.fixture(scope="module")
def fault_results(tmp_path_factory, fmus):
    import json

    jobs = []
    for name, make in FAULTS.items():
        base = tmp_path_factory.mktemp(f"fault-{name}")
        build = _copy_build(base)
        target = build / "TurtlePlant.fmu"
        src = build / "original.fmu"
        os.replace(target, src)
        make(src, target)
        jobs.append((name, str(build), str(base / "never.mcap")))
    # The build lock is taken only to build: with a lock that cannot be opened for writing (as a
    # read-only folder would make it; a directory in its place fails even for root) current FMUs run,
    # and FMUs that need building give one line.
    for name, stale in (("lock-unwritable-current", False), ("lock-unwritable-stale", True)):
        base = tmp_path_factory.mktemp(name)
        build = _copy_build(base)
        (build / ".build.lock").mkdir()
        if stale:
            (build / "DCMotor.fmu.sha256").write_text("stale\n")
        jobs.append((name, str(build), str(base / "run.mcap")))
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    r = subprocess.run([sys.executable, "-c", _RUNNER, json.dumps(jobs)], capture_output=True, text=True,
                       cwd=ROOT, env=env, timeout=300)
    assert r.returncode == 0, (r.returncode, r.stderr[-2000:])   # -7 would be SIGBUS
    results = json.loads(r.stdout.strip().splitlines()[-1])
    return {name: (res, Path(out)) for (name, _, out), res in zip(jobs, results.values())}


@pytest.mark.parametrize("fault", list(FAULTS))
def test_broken_fmu_is_one_line_with_the_rebuild_hint(fault_results, fault):
    """Each broken FMU: exit 2, one line with the hint, no log."""
    res, out = fault_results[fault]
    assert res["rc"] == 2, res
    assert "Traceback" not in res["stderr"]
    lines = res["stderr"].strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cosim: error: "), res["stderr"]
    assert "`cosim build-fmus --force`" in lines[0] and "TurtlePlant" in lines[0], lines[0]
    if fault != "directory":   # a directory in its place is found before loading: "remove it and ..."
        assert HINT in lines[0], lines[0]
    assert not out.exists()


def test_missing_fmu_file_is_a_cosim_error(tmp_path):
    # (through the CLI a missing FMU is simply built; a script may pass any path)
    from cosim.errors import CosimError
    from cosim.fmu import FmuInstance

    with pytest.raises(CosimError, match="no FMU at .*build-fmus"):
        FmuInstance(tmp_path / "nowhere.fmu", "plant")


def test_current_fmus_need_no_writable_build_folder(fault_results):
    res, out = fault_results["lock-unwritable-current"]
    assert res["rc"] == 0, res
    assert out.exists()


def test_fmus_to_build_in_an_unwritable_folder_is_one_line(fault_results):
    res, out = fault_results["lock-unwritable-stale"]
    assert res["rc"] == 2 and "Traceback" not in res["stderr"], res
    lines = res["stderr"].strip().splitlines()
    assert len(lines) == 1 and "build-fmus" in lines[0] and ".build.lock" in lines[0], res
    assert not out.exists()
