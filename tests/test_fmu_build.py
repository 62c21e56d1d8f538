"""The FMU build: valid FMUs with their sources inside, rebuilt only on change, clear tool errors."""

import zipfile

import pytest
from fmpy.validation import validate_fmu

from cosim.build_fmus import MODELS, _check_tools, ensure_fmus, fmu_hashes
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
                "sources/fmi2Functions.h", "sources/buildDescription.xml"):
        assert src in names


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
        assert (p.parent / f"{m}.fmu.sha256").read_text().strip() == hashes[m]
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

    from cosim.build_fmus import _cmake

    venv_bin = tmp_path / "bin"
    venv_bin.mkdir()
    (venv_bin / "cmake").write_text("#!/bin/sh\n")
    (venv_bin / "cmake").chmod(0o755)
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    monkeypatch.setattr(sys, "executable", str(venv_bin / "python"))
    assert _cmake() == str(venv_bin / "cmake")
