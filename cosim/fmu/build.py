"""Build the C FMUs of fmus/ into fmus/build/<Model>.fmu with fmpy's CMake build (`cosim build-fmus`).

Each FMU is assembled from its model folder (modelDescription.xml, config.h, model.c) plus the shared
framework folder, with all C sources in the archive's sources/ folder (listed in the modelDescription's
<SourceFiles>, which fmpy's FMI 2 build reads, and in sources/buildDescription.xml for FMI 3 tools), then
compiled by fmpy.build (CMake + the system C compiler) into binaries/linux64.

As in the Modelica Association's Reference FMUs, sources/ carries no FMI headers (fmi2Functions.h and
friends): the importer that compiles an FMU supplies its own (fmpy's build puts its copies, the
standard's 2.0 headers, on the include path). buildDescription.xml declares the C math library
(<Library name="m" external="true"/>), which the models need (exp, sqrt, sin/cos, tanh).

A content hash of the sources (and of this packaging scheme) is written next to each .fmu; a model is
rebuilt only when its hash changes. `fmu_hashes()` gives the hashes for log metadata. Concurrent callers
(parallel test sessions) are serialised by a lock file in fmus/build/.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

from cosim.code_version import ROOT
from cosim.errors import CosimError

FMUS_DIR = ROOT / "fmus"
FRAMEWORK_DIR = FMUS_DIR / "framework"
BUILD_DIR = FMUS_DIR / "build"
MODELS = ("DCMotor", "TurtlePlant", "Floor")

# Bump when the way an FMU is packaged here changes, so that existing builds are redone.
PACKAGING_VERSION = "3"  # 3: no FMI headers in sources/, libm declared
_SOURCE_SUFFIXES = (".c", ".h")


def _model_dir(model: str) -> Path:
    if model not in MODELS:
        raise CosimError(f"model: unknown FMU model {model!r}; known: {', '.join(MODELS)}")
    return FMUS_DIR / model


def _sources(model: str) -> list[Path]:
    """The C sources and headers that go into sources/ (framework first, then the model's)."""
    files = [p for p in sorted(FRAMEWORK_DIR.iterdir()) if p.suffix in _SOURCE_SUFFIXES]
    files += [p for p in sorted(_model_dir(model).iterdir()) if p.suffix in _SOURCE_SUFFIXES]
    names = [p.name for p in files]
    clash = sorted({n for n in names if names.count(n) > 1})
    if clash:
        raise CosimError(f"fmus/{model}: file name(s) {clash} also exist in fmus/framework; sources/ is flat")
    return files


def _hash(model: str) -> str:
    h = hashlib.sha256(f"turtle-cosim-fmu/{PACKAGING_VERSION}/{model}\n".encode())
    for path in [_model_dir(model) / "modelDescription.xml", *_sources(model)]:
        data = path.read_bytes()
        h.update(f"{path.relative_to(FMUS_DIR).as_posix()}\0{len(data)}\0".encode())
        h.update(data)
    return h.hexdigest()


def fmu_hashes() -> dict[str, str]:
    """Content hash (sha256 hex) of each model's sources, as used to decide rebuilds; for log metadata."""
    return {model: _hash(model) for model in MODELS}


def fmu_path(model: str) -> Path:
    """Where the built FMU of `model` lives (it may not be built yet; see `ensure_fmus`)."""
    _model_dir(model)
    return BUILD_DIR / f"{model}.fmu"


def _stamp(model: str) -> Path:
    return BUILD_DIR / f"{model}.fmu.sha256"


def _up_to_date(model: str, digest: str) -> bool:
    """Built from these sources, with the archive's checksum recorded (an older build without it
    is rebuilt once)."""
    stamp = _stamp(model)
    if not (fmu_path(model).is_file() and stamp.is_file()):
        return False
    lines = stamp.read_text().split()
    return len(lines) == 2 and lines[0] == digest


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def verify_own_build(path: Path) -> None:
    """If `path` is one of the project's own built FMUs (fmus/build/MODEL.fmu), its archive must be
    the one `cosim build-fmus` wrote (the sha256 recorded in its stamp): a file corrupted on disk or
    copied over another (`cp TurtlePlant.fmu DCMotor.fmu`) is refused before its binary is loaded,
    which could crash the process. FMUs elsewhere (`--fmu`) are the user's and not checked."""
    path = Path(path)
    if path.parent.resolve() != BUILD_DIR.resolve() or path.stem not in MODELS or path.suffix != ".fmu":
        return
    try:
        lines = _stamp(path.stem).read_text().split()
        actual = file_sha256(path)
    except OSError as exc:
        raise CosimError(f"fmu_path: {path}: cannot check it against its build record: "
                         f"{exc.strerror or exc}; rebuild with `cosim build-fmus --force`") from None
    if len(lines) != 2 or lines[1] != actual:
        raise CosimError(f"fmu_path: {path}: not the file `cosim build-fmus` built (its sha256 "
                         f"{actual[:12]} differs from the recorded one); rebuild with "
                         f"`cosim build-fmus --force`")


def _cmake() -> str | None:
    """CMake on PATH, else the one beside this interpreter (fmpy depends on PyPI's cmake package, so a
    virtual environment has it even when its bin folder is not on PATH)."""
    found = shutil.which("cmake")
    if found:
        return found
    beside = Path(sys.executable).parent / "cmake"
    return str(beside) if beside.is_file() and os.access(beside, os.X_OK) else None


def _check_tools() -> None:
    if _cmake() is None:
        raise CosimError("build-fmus: CMake not found on PATH; install it (e.g. `apt install cmake` or "
                         "`pip install cmake`)")
    compilers = [c for c in (os.environ.get("CC"), "cc", "gcc") if c]
    if not any(shutil.which(c) for c in compilers):
        raise CosimError(f"build-fmus: no C compiler found (looked for {', '.join(compilers)}); install gcc "
                         "(e.g. `apt install gcc`)")


def _check_description(model: str, xml_path: Path) -> list[str]:
    """The model description's GUID must equal config.h's MODEL_GUID; returns its <SourceFiles>."""
    root = ET.parse(xml_path).getroot()
    guid = root.get("guid")
    config = (_model_dir(model) / "config.h").read_text()
    m = re.search(r'#define\s+MODEL_GUID\s+"([^"]+)"', config)
    if not m or m.group(1) != guid:
        raise CosimError(f"fmus/{model}: guid {guid!r} in modelDescription.xml differs from MODEL_GUID in config.h "
                         f"({m.group(1) if m else 'missing'!r})")
    cs = root.find("CoSimulation")
    if cs is None or cs.get("modelIdentifier") != model:
        raise CosimError(f"fmus/{model}: modelDescription.xml needs <CoSimulation modelIdentifier=\"{model}\">")
    return [f.get("name") for f in cs.findall("SourceFiles/File")]


def _build_description(model: str, source_files: list[str]) -> str:
    files = "\n".join(f'      <SourceFile name="{name}"/>' for name in source_files)
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<fmiBuildDescription fmiVersion="3.0">\n'
        f'  <BuildConfiguration modelIdentifier="{model}">\n'
        '    <SourceFileSet language="C99">\n'
        f"{files}\n"
        "    </SourceFileSet>\n"
        '    <Library name="m" external="true" description="the C math library (exp, sqrt, sin, cos, tanh): '
        'link with -lm"/>\n'
        "  </BuildConfiguration>\n"
        "</fmiBuildDescription>\n"
    )


def _run(cmd: list[str], what: str) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        tail = "\n".join((proc.stdout + proc.stderr).strip().splitlines()[-25:])
        raise CosimError(f"build-fmus: {what} failed (exit {proc.returncode}):\n{tail}")


def _build(model: str, digest: str) -> Path:
    import fmpy
    from fmpy.build import create_cmake_settings
    from fmpy.util import create_zip_archive

    model_dir = _model_dir(model)
    BUILD_DIR.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f".{model}-", dir=BUILD_DIR) as tmp:
        unzipdir = Path(tmp) / "fmu"
        sources = unzipdir / "sources"
        sources.mkdir(parents=True)
        shutil.copy2(model_dir / "modelDescription.xml", unzipdir / "modelDescription.xml")
        for path in _sources(model):
            shutil.copy2(path, sources / path.name)
        source_files = _check_description(model, unzipdir / "modelDescription.xml")
        missing = [n for n in source_files if not (sources / n).is_file()]
        if missing or not source_files:
            raise CosimError(f"fmus/{model}: <SourceFiles> lists {source_files}; missing in sources/: {missing}")
        (sources / "buildDescription.xml").write_text(_build_description(model, source_files))

        # fmpy's CMake project (fmpy/c-code) with fmpy's settings; run here so that the output is
        # captured and a failure becomes one clear error instead of a traceback.
        cmake_dir = Path(tmp) / "cmake"
        cmake_dir.mkdir()
        # fmpy's CMakeLists links no libm; the models call exp/sqrt/tanh, so link it explicitly (otherwise
        # the .so loads only into a process that already has libm, as Python happens to).
        create_cmake_settings(unzipdir, cmake_dir, configuration="Release", all_warnings=True,
                              cmake_options={"CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm"})
        source_dir = Path(fmpy.__file__).parent / "c-code"
        cmake = _cmake()
        _run([cmake, "-S", str(source_dir), "-B", str(cmake_dir)], f"CMake configure of {model}")
        _run([cmake, "--build", str(cmake_dir), "--target", "install", "--config", "Release"],
             f"compiling {model}")
        binary = unzipdir / "binaries" / fmpy.platform / f"{model}.so"
        if not binary.is_file():
            raise CosimError(f"build-fmus: the build of {model} produced no {binary.relative_to(unzipdir)}")

        archive = Path(tmp) / f"{model}.fmu"
        create_zip_archive(archive, unzipdir)
        os.replace(archive, fmu_path(model))  # atomic: readers never see a half-written FMU
    # the sources' digest (decides rebuilds) and the archive's checksum (checked before loading)
    _stamp(model).write_text(f"{digest}\n{file_sha256(fmu_path(model))}\n")
    return fmu_path(model)


@contextlib.contextmanager
def _build_lock():
    BUILD_DIR.mkdir(parents=True, exist_ok=True)
    with open(BUILD_DIR / ".build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def ensure_fmus(force: bool = False, models=MODELS) -> dict[str, Path]:
    """Build the FMUs whose sources changed (all of them if `force`); return {model: path of its .fmu}."""
    paths, built = _ensure(force, models)
    return paths


def _ensure(force: bool, models) -> tuple[dict[str, Path], list[str]]:
    built: list[str] = []
    try:
        # Current FMUs need no lock (and no write access: a read-only checkout runs); the lock is
        # taken only to build, and the check repeated under it (another process may have built).
        if not force and all(_up_to_date(model, _hash(model)) for model in models):
            return {model: fmu_path(model) for model in models}, built
        for model in models:
            if fmu_path(model).is_dir():
                raise CosimError(f"build-fmus: {fmu_path(model)} is a directory, not an FMU file; "
                                 "remove it and run `cosim build-fmus --force`")
        with _build_lock():
            for model in models:
                digest = _hash(model)
                if force or not _up_to_date(model, digest):
                    _check_tools()
                    _build(model, digest)
                    built.append(model)
    except OSError as exc:
        where = exc.filename or BUILD_DIR
        raise CosimError(f"build-fmus: {where}: {exc.strerror or exc} (while building the FMUs, "
                         "whose sources changed or which are missing)") from None
    return {model: fmu_path(model) for model in models}, built
