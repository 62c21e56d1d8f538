"""An FMU file, read and checked once per version: the archive, the modelDescription (FMI 2.0
co-simulation, schema-valid, finite start values) and the binary for this platform (a complete ELF
shared object of this machine), then extracted. Every way the file can be broken is one line."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from cosim.errors import CosimError
from cosim.fmu.extraction import extraction_dir

# ------------------------------------------------------------------------------------------------------
# Model descriptions and extracted FMUs, cached per file (path, mtime, size): a rebuilt FMU is re-read.


@dataclass(frozen=True)
class _Model:
    key: tuple
    path: Path
    description: object  # fmpy.model_description.ModelDescription
    unzipdir: str
    variables: dict  # name -> fmpy ScalarVariable

    @property
    def identifier(self) -> str:
        return self.description.coSimulation.modelIdentifier


_MODELS: dict[tuple, _Model] = {}


#: What a user does about a broken FMU file.
REBUILD = "rebuild with `cosim build-fmus --force`"


def _broken(path, what: str) -> CosimError:
    text = " ".join(str(what).split())  # one line: fmpy and the XML schema give several
    if len(text) > 300:
        text = text[:297] + "..."
    from cosim.fmu.build import BUILD_DIR

    own = Path(path).resolve().parent == BUILD_DIR.resolve()   # a user's FMU (--fmu) is theirs to fix
    return CosimError(f"fmu_path: {path}: {text}{f'; {REBUILD}' if own else ''}")


def model_info(fmu_path) -> _Model:
    """Read and extract an FMU once per file version; later calls return the cached result.

    Every way the file can be broken is a CosimError of one line that ends in "rebuild with
    `cosim build-fmus --force`": missing, a directory, not a zip, a modelDescription of another FMI
    version, invalid against the schema or with a start value that is not a finite number, no binary
    for this platform, a binary that is not a complete shared library (a truncated .so would crash
    the process with SIGBUS when loaded, so it is checked before it is)."""
    import zipfile

    from fmpy import extract, read_model_description

    path = Path(fmu_path).resolve()
    try:
        st = path.stat()
    except OSError:
        raise CosimError(f"fmu_path: no FMU at {str(fmu_path)!r} (run `cosim build-fmus`)") from None
    if path.is_dir():
        raise _broken(path, "is a directory, not an FMU file")
    key = (str(path), st.st_mtime_ns, st.st_size)
    model = _MODELS.get(key)
    if model is None:
        from cosim.fmu.build import verify_own_build

        verify_own_build(path)
        if not zipfile.is_zipfile(path):
            raise _broken(path, "not an FMU (not a zip archive)")
        _check_fmi_version(path)
        try:
            md = read_model_description(str(path))
        except Exception as exc:  # noqa: BLE001 - fmpy raises plain Exceptions for broken files
            text = str(exc)
            first = re.search(r"ERROR \(line \d+, column \d+\): (.*?)(?= - ERROR|$)", text, re.S)
            raise _broken(path, f"invalid modelDescription.xml: {first.group(1) if first else text}") from None
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            raise _broken(path, f"not an FMI 2.0 co-simulation FMU (fmiVersion {md.fmiVersion!r})")
        _check_start_values(path, md)
        identifier = md.coSimulation.modelIdentifier
        tmp = extraction_dir(identifier)   # removed at exit, also after an error below
        try:
            unzipdir = extract(str(path), unzipdir=tmp)
            _check_binary(path, unzipdir, identifier)
        except CosimError:
            raise
        except Exception as exc:  # noqa: BLE001 - zipfile / OS errors while extracting
            raise _broken(path, f"cannot extract: {exc}") from None
        model = _Model(key, path, md, unzipdir, {v.name: v for v in md.modelVariables})
        _MODELS[key] = model
    return model


def _check_fmi_version(path) -> None:
    """The modelDescription's fmiVersion, read before fmpy validates it against that version's schema
    (which would list every attribute the other version does not know)."""
    import xml.etree.ElementTree as ET
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            data = z.read("modelDescription.xml")
    except KeyError:
        raise _broken(path, "not an FMU (no modelDescription.xml)") from None
    except Exception as exc:  # noqa: BLE001 - a damaged archive
        raise _broken(path, f"damaged archive: {exc}") from None
    try:
        version = ET.fromstring(data).get("fmiVersion")
    except ET.ParseError as exc:
        raise _broken(path, f"modelDescription.xml is not well-formed XML: {exc}") from None
    if version != "2.0":
        raise _broken(path, f"modelDescription.xml is FMI {version!r}, not FMI 2.0")


def _check_start_values(path, md) -> None:
    import math

    for v in md.modelVariables:
        if v.start is None and v.causality == "parameter":
            raise _broken(path, f"parameter {v.name!r} has no start value")
        if v.start is None or v.type not in ("Real", "Integer"):
            continue
        try:
            x = float(v.start) if v.type == "Real" else int(v.start)
        except (TypeError, ValueError):
            raise _broken(path, f"start value of {v.name!r} is not a number: {v.start!r}") from None
        if v.type == "Real" and not math.isfinite(x):
            raise _broken(path, f"start value of {v.name!r} is not finite: {v.start!r}")


_ELF_MACHINES = {"x86_64": 62, "amd64": 62, "aarch64": 183, "arm64": 183}


def _check_binary(path, unzipdir: str, identifier: str) -> None:
    """The FMU's shared library for this platform exists and is a complete ELF shared object of this
    machine: every segment and the section header table lie within the file. (dlopen maps the
    segments; touching a page past the end of a truncated file raises SIGBUS, which no Python code
    can catch.)"""
    import platform as _platform
    import struct
    import sys

    from fmpy import platform, sharedLibraryExtension

    lib = Path(unzipdir) / "binaries" / platform / f"{identifier}{sharedLibraryExtension}"
    if not lib.is_file():
        raise _broken(path, f"no binary for this platform (binaries/{platform}/{lib.name} missing)")
    if not sys.platform.startswith("linux"):
        return
    size = lib.stat().st_size
    with open(lib, "rb") as f:
        head = f.read(64)
        if len(head) < 64 or head[:4] != b"\x7fELF":
            raise _broken(path, f"binaries/{platform}/{lib.name} is not a shared library (no ELF header)")
        if head[4] != 2 or head[5] != 1:
            raise _broken(path, f"binaries/{platform}/{lib.name} is not a 64-bit little-endian ELF file")
        (e_type, e_machine, _, _, e_phoff, e_shoff, _, _, e_phentsize, e_phnum, e_shentsize,
         e_shnum, _) = struct.unpack_from("<HHIQQQIHHHHHH", head, 16)
        machine = _ELF_MACHINES.get(_platform.machine().lower())
        if e_type != 3 or (machine is not None and e_machine != machine):
            raise _broken(path, f"binaries/{platform}/{lib.name} is not a shared library for this "
                                f"machine (ELF type {e_type}, machine {e_machine})")
        if e_phentsize < 56 or e_phoff + e_phnum * e_phentsize > size or \
                e_shoff + e_shnum * e_shentsize > size:
            raise _broken(path, f"binaries/{platform}/{lib.name} is truncated ({size} bytes)")
        f.seek(e_phoff)
        table = f.read(e_phnum * e_phentsize)
        for i in range(e_phnum):
            p_type, _, p_offset, _, _, p_filesz, _, _ = struct.unpack_from("<IIQQQQQQ", table, i * e_phentsize)
            if p_type == 1 and p_offset + p_filesz > size:  # PT_LOAD beyond the end of the file
                raise _broken(path, f"binaries/{platform}/{lib.name} is truncated ({size} bytes, a "
                                    f"segment ends at {p_offset + p_filesz})")

