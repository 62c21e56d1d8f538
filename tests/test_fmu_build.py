"""The FMU build: valid FMUs with their sources inside, rebuilt only on change, clear tool errors."""

import zipfile

import pytest
from fmpy.validation import validate_fmu

from cosim.fmu.build import MODELS, _check_tools, ensure_fmus, fmu_hashes
from cosim.errors import CosimError
from cosim.fmu import FmuInstance


@pytest.mark.parametrize("model", MODELS)
def test_fmu_passes_fmpy_validation(fmus, model):
    assert validate_fmu(str(fmus[model])) == []


@pytest.mark.parametrize("model", MODELS)
def test_archive_holds_sources_build_description_and_linux64_binary(fmus, model):
    with zipfile.ZipFile(fmus[model]) as zf:
        names = set(zf.namelist())
    assert f"binaries/linux64/{model}.so" in names
    for src in ("sources/model.c", "sources/config.h", "sources/fmu_framework.c", "sources/fmu_framework.h",
                "sources/buildDescription.xml"):
        assert src in names
    # no FMI headers: the importer supplies them (as in the Reference FMUs)
    assert not [n for n in names if n.startswith("sources/fmi")]


@pytest.mark.parametrize("model", MODELS)
def test_build_description_is_valid_and_declares_the_math_library(fmus, model):
    from fmpy.model_description import read_build_description

    (config,) = read_build_description(str(fmus[model]), validate=True)  # against the FMI 3 schema
    assert config.modelIdentifier == model
    with zipfile.ZipFile(fmus[model]) as zf:
        xml = zf.read("sources/buildDescription.xml").decode()
    assert '<Library name="m" external="true"' in xml


def test_fmu_rebuilds_from_its_own_sources_with_fmpy(fmus, tmp_path, monkeypatch):
    """`fmpy compile`: the sources/ alone (with the importer's FMI headers) build a working binary."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    monkeypatch.setenv("PATH", f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    fmu = tmp_path / "DCMotor.fmu"
    with zipfile.ZipFile(fmus["DCMotor"]) as src, zipfile.ZipFile(fmu, "w") as dst:
        for item in src.infolist():  # the FMU without its binary: sources and description only
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item))
    r = subprocess.run([sys.executable, "-c", "import sys; from fmpy.cli import main; sys.argv = "
                        f"['fmpy', 'compile', {str(fmu)!r}]; main()"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    with zipfile.ZipFile(fmu) as zf:
        assert "binaries/linux64/DCMotor.so" in zf.namelist()  # built from the sources alone
    assert validate_fmu(str(fmu)) == []
    inst = FmuInstance(fmu, "rebuilt")
    try:
        inst.initialize({"U_cmd": 24.0})
        for k in range(100):
            inst.do_step(k * 1e-3, 1e-3)
        assert inst.read(["i"])["i"] > 1.0  # a real motor: current flows with 24 V applied
    finally:
        inst.free()


@pytest.mark.parametrize("model", MODELS)
def test_start_values_in_xml_are_what_the_binary_reports(fmus, model):
    # Catches a value-reference table in model.c that is out of step with modelDescription.xml.
    inst = FmuInstance(fmus[model], "probe")
    try:
        reals = [n for n, v in inst.variables.items() if v.type == "Real" and v.start is not None]
        got = inst.read(reals)
        for name in reals:
            assert got[name] == float(inst.variables[name].start), name
    finally:
        inst.free()


def test_unchanged_sources_are_not_rebuilt(fmus):
    before = {m: p.stat().st_mtime_ns for m, p in fmus.items()}
    again = ensure_fmus()
    assert {m: p.stat().st_mtime_ns for m, p in again.items()} == before
    hashes = fmu_hashes()
    for m, p in again.items():
        assert (p.parent / f"{m}.fmu.sha256").read_text().split()[0] == hashes[m]
        assert len(hashes[m]) == 64


def test_missing_cmake_or_compiler_is_a_clear_error(tmp_path, monkeypatch):
    import sys

    monkeypatch.setenv("PATH", str(tmp_path))  # an empty directory: no tools at all
    monkeypatch.setattr(sys, "executable", str(tmp_path / "python"))  # nor beside the interpreter
    with pytest.raises(CosimError, match="CMake not found.*install"):
        _check_tools()
    (tmp_path / "cmake").write_text("#!/bin/sh\n")
    (tmp_path / "cmake").chmod(0o755)
    monkeypatch.setenv("CC", "no-such-cc")
    with pytest.raises(CosimError, match="no C compiler found.*no-such-cc.*install gcc"):
        _check_tools()


def test_the_environments_own_cmake_is_used_when_path_has_none(tmp_path, monkeypatch):
    import sys

    from cosim.fmu.build import _cmake

    venv_bin = tmp_path / "bin"
    venv_bin.mkdir()
    (venv_bin / "cmake").write_text("#!/bin/sh\n")
    (venv_bin / "cmake").chmod(0o755)
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    monkeypatch.setattr(sys, "executable", str(venv_bin / "python"))
    assert _cmake() == str(venv_bin / "cmake")


@pytest.mark.parametrize("model", ["TurtlePlant", "DCMotor"])
def test_binary_loads_outside_python(fmus, model, tmp_path):
    """A C program (no Python, so no libm already in the process) can dlopen the FMU's binary: it
    links the math library its buildDescription declares (an FMU that does not fails with
    `undefined symbol: sincos`)."""
    import shutil
    import subprocess

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    loader = tmp_path / "load.c"
    loader.write_text('#include <dlfcn.h>\n#include <stdio.h>\nint main(int argc, char **argv) {\n'
                      '  void *h = dlopen(argv[1], RTLD_NOW);\n  if (!h) { puts(dlerror()); return 1; }\n'
                      '  return dlsym(h, "fmi2DoStep") ? 0 : 2;\n}\n')
    subprocess.run([cc, str(loader), "-o", str(tmp_path / "load"), "-ldl"], check=True)
    with zipfile.ZipFile(fmus[model]) as zf:
        so = tmp_path / f"{model}.so"
        so.write_bytes(zf.read(f"binaries/linux64/{model}.so"))
    r = subprocess.run([str(tmp_path / "load"), str(so)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout
