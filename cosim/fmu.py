"""A thin, fast, strict wrapper around one FMI 2.0 co-simulation FMU instance (fmpy underneath).

Life cycle (what the master does):

    plant = FmuInstance(paths["TurtlePlant"], "plant", {"m": 32.0})   # instantiated, set up, parameters set
    out = plant.vrs(["x", "y", "phi"])           # value references, resolved once (sliceable)
    tau = plant.vrs(["wheel[1].tau", "wheel[2].tau", "wheel[3].tau"])
    plant.enter_initialization()
    plant.set(tau, [0.0, 0.0, 0.0])              # input start values
    plant.exit_initialization()                  # or: plant.initialize({"wheel[1].tau": 0.0})
    for k in range(n):
        plant.set(tau, torques); plant.do_step(k * 1e-3, 1e-3); x, y, phi = plant.get(out)
    plant.free()

Every FMI call's status is checked: fmi2Error / fmi2Fatal (and fmi2Discard, which a fixed-step master
cannot act on) raise `FmuError`, whose message names the instance, the call and the messages the FMU
logged. Bad arguments from the user (unknown names, non-finite parameters) raise `CosimError`.

Speed: `get`, `set` and `do_step` call the FMU's C functions directly through ctypes with buffers
prepared by `vrs` (one fmi2GetReal / fmi2SetReal per batch, no per-call allocation); benchmarks/
bench_fmus.py measures the overhead against fmpy's own FMU2Slave wrappers.
"""

from __future__ import annotations

import atexit
import ctypes
import difflib
import os
import re
import shutil
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from cosim.errors import CosimError, require_finite

__all__ = ["FmuError", "FmuInstance", "FmuState", "LogMessage", "ValueRefs", "model_info"]

_STATUS = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal", 5: "fmi2Pending"}


class FmuError(CosimError):
    """An FMI call returned fmi2Error or fmi2Fatal (or fmi2Discard); the message has the FMU's log."""


@dataclass(frozen=True)
class LogMessage:
    """One message an FMU passed to the logger callback."""

    status: int
    category: str
    text: str

    def __str__(self) -> str:
        return f"[{_STATUS.get(self.status, self.status)}] {self.text}"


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
_TMPDIRS: list[tuple[str, int]] = []   # (extraction folder, fd of its owner lock)
#: Extracted FMUs live in TMPDIR/cosim-fmu-MODEL-XXXXXXXX/, each with an `.owner.lock` that its
#: process holds (flock) for its lifetime. The folders are removed at exit; those of a process that
#: was killed (SIGKILL, a crash: no exit handler ran) are found by their free lock and removed by the
#: next process that extracts an FMU. A folder without a lock file is only touched once it is older
#: than STALE_UNLOCKED_S (it may be in the microseconds between its creation and its lock).
TMP_PREFIX = "cosim-fmu-"
OWNER_LOCK = ".owner.lock"
STALE_UNLOCKED_S = 600.0
_stale_cleaned = False


@atexit.register
def _cleanup() -> None:
    while _TMPDIRS:
        d, fd = _TMPDIRS.pop()
        shutil.rmtree(d, ignore_errors=True)
        try:
            os.close(fd)
        except OSError:
            pass


def clean_stale_extractions(tmpdir: str | None = None) -> list[str]:
    """Remove the FMU extraction folders of dead processes (see TMP_PREFIX); returns them."""
    import fcntl
    import time

    removed = []
    root = Path(tmpdir or tempfile.gettempdir())
    try:
        candidates = [p for p in root.iterdir() if p.name.startswith(TMP_PREFIX)]
    except OSError:
        return removed
    mine = {d for d, _ in _TMPDIRS}
    for d in candidates:
        if str(d) in mine:
            continue
        try:
            fd = os.open(d / OWNER_LOCK, os.O_RDWR | os.O_CLOEXEC)
        except FileNotFoundError:
            try:
                if d.is_dir() and time.time() - d.stat().st_mtime > STALE_UNLOCKED_S:
                    shutil.rmtree(d, ignore_errors=True)
                    removed.append(str(d))
            except OSError:
                pass
            continue
        except OSError:
            continue   # not ours to judge (permissions)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)   # its process is alive
            continue
        shutil.rmtree(d, ignore_errors=True)
        removed.append(str(d))
        os.close(fd)
    return removed


def _extraction_dir(identifier: str) -> str:
    """A fresh folder for an extracted FMU, locked by this process until it exits."""
    import fcntl

    global _stale_cleaned
    if not _stale_cleaned:
        _stale_cleaned = True
        clean_stale_extractions()
    tmp = tempfile.mkdtemp(prefix=f"{TMP_PREFIX}{identifier}-")
    # The lock is taken before the lock file gets its name, so a clean-up never sees it unlocked.
    staging = os.path.join(tmp, OWNER_LOCK + ".new")
    fd = os.open(staging, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
    _TMPDIRS.append((tmp, fd))
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:  # a temp filesystem without flock: the folder is still removed at exit
        pass
    os.rename(staging, os.path.join(tmp, OWNER_LOCK))
    return tmp


#: What a user does about a broken FMU file.
REBUILD = "rebuild with `cosim build-fmus --force`"


def _broken(path, what: str) -> CosimError:
    text = " ".join(str(what).split())  # one line: fmpy and the XML schema give several
    if len(text) > 300:
        text = text[:297] + "..."
    return CosimError(f"fmu_path: {path}: {text}; {REBUILD}")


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
        tmp = _extraction_dir(identifier)   # removed at exit, also after an error below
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


# ------------------------------------------------------------------------------------------------------


class ValueRefs(Sequence):
    """Value references of Real variables of one model, with ctypes buffers for batched get/set.

    Returned by `FmuInstance.vrs`; a sequence of ints (slicing gives ValueRefs again). Use it with
    instances of the model that made it.
    """

    __slots__ = ("names", "refs", "n", "_model_key", "_c_vr", "_c_n", "_c_get", "_c_set")

    def __init__(self, names: Sequence[str], refs: Sequence[int], model_key: tuple):
        self.names = tuple(names)
        self.refs = tuple(int(r) for r in refs)
        self.n = len(self.refs)
        self._model_key = model_key
        self._c_vr = (ctypes.c_uint * self.n)(*self.refs)
        self._c_n = ctypes.c_size_t(self.n)
        self._c_get = (ctypes.c_double * self.n)()
        self._c_set = (ctypes.c_double * self.n)()

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, k):
        if isinstance(k, slice):
            return ValueRefs(self.names[k], self.refs[k], self._model_key)
        return self.refs[k]

    def __repr__(self) -> str:
        return f"ValueRefs({list(self.names)!r})"


class FmuState:
    """An FMU state taken with `FmuInstance.get_state` (opaque; free it with `free_state` or let
    `FmuInstance.free` do it)."""

    __slots__ = ("handle", "instance_name")

    def __init__(self, handle: ctypes.c_void_p, instance_name: str):
        self.handle = handle
        self.instance_name = instance_name


_LoggerType = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                               ctypes.c_char_p)
_VR_P = ctypes.POINTER(ctypes.c_uint)
_REAL_P = ctypes.POINTER(ctypes.c_double)
_INT_P = ctypes.POINTER(ctypes.c_int)


def _close(name: str, candidates: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(candidates), n=4, cutoff=0.5)
    return f"; close matches: {', '.join(close)}" if close else ""


class FmuInstance:
    """One instance of an FMI 2.0 co-simulation FMU.

    After construction the instance is instantiated, set up at `start_time` and has `parameters`
    applied (by name; Real or Integer parameters). Then `enter_initialization()`, set input start
    values, `exit_initialization()` (or `initialize(inputs)` for all three), then `set`/`do_step`/`get`.
    """

    def __init__(self, fmu_path, instance_name: str, parameters: Mapping[str, float] | None = None,
                 start_time: float = 0.0, logging_on: bool = False):
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions

        if not isinstance(instance_name, str) or not instance_name:
            raise CosimError(f"instance_name: expected a non-empty string, got {instance_name!r}")
        self.name = instance_name
        self._model = model_info(fmu_path)
        self.model_identifier = self._model.identifier
        self.parameters = self._check_parameters(parameters or {})
        self.start_time = self._finite("start_time", start_time)
        self.messages: list[LogMessage] = []
        self._reported = 0
        self._states: list[FmuState] = []
        self._c = None
        self._cp = ctypes.c_void_p(None)

        # Logger: keep the callback objects alive as long as the instance.
        self._logger = _LoggerType(self._on_log)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = self._logger
        from fmpy import calloc, free
        from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE

        # libc's own functions by address: no Python round trip on every allocation
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(ctypes.cast(calloc, ctypes.c_void_p).value)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(ctypes.cast(free, ctypes.c_void_p).value)

        md = self._model.description
        try:
            self._slave = FMU2Slave(guid=md.guid, unzipDirectory=self._model.unzipdir,
                                    modelIdentifier=self.model_identifier, instanceName=instance_name)
        except Exception as exc:  # noqa: BLE001 - dlopen's OSError, fmpy's missing-function Exception
            raise _broken(self._model.path, f"cannot load its binary: {exc}") from None
        dll = self._slave.dll
        self._f = {}
        for fname, argtypes in (
            ("fmi2GetReal", [ctypes.c_void_p, _VR_P, ctypes.c_size_t, _REAL_P]),
            ("fmi2SetReal", [ctypes.c_void_p, _VR_P, ctypes.c_size_t, _REAL_P]),
            ("fmi2GetInteger", [ctypes.c_void_p, _VR_P, ctypes.c_size_t, _INT_P]),
            ("fmi2SetInteger", [ctypes.c_void_p, _VR_P, ctypes.c_size_t, _INT_P]),
            ("fmi2DoStep", [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]),
            ("fmi2SetupExperiment", [ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_double,
                                     ctypes.c_int, ctypes.c_double]),
            ("fmi2EnterInitializationMode", [ctypes.c_void_p]),
            ("fmi2ExitInitializationMode", [ctypes.c_void_p]),
            ("fmi2Terminate", [ctypes.c_void_p]),
            ("fmi2Reset", [ctypes.c_void_p]),
            ("fmi2GetFMUstate", [ctypes.c_void_p, ctypes.POINTER(ctypes.c_void_p)]),
            ("fmi2SetFMUstate", [ctypes.c_void_p, ctypes.c_void_p]),
            ("fmi2FreeFMUstate", [ctypes.c_void_p, ctypes.POINTER(ctypes.c_void_p)]),
            ("fmi2SerializedFMUstateSize", [ctypes.c_void_p, ctypes.c_void_p, ctypes.POINTER(ctypes.c_size_t)]),
            ("fmi2SerializeFMUstate", [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_char_p, ctypes.c_size_t]),
            ("fmi2DeSerializeFMUstate", [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_size_t,
                                         ctypes.POINTER(ctypes.c_void_p)]),
        ):
            try:
                f = getattr(dll, fname)
            except AttributeError:
                self._slave.freeLibrary()
                raise _broken(self._model.path, f"its binary has no function {fname}") from None
            f.argtypes = argtypes
            f.restype = ctypes.c_int
            self._f[fname] = f
        # The batched get/set of the loop: the same functions without argtypes, called with ready
        # ctypes arguments (the component pointer, the ValueRefs' arrays and size): no per-argument
        # conversion, 0.36 instead of 0.9 us a call (issue 11).
        self._get_real, self._set_real = dll["fmi2GetReal"], dll["fmi2SetReal"]
        self._get_real.restype = self._set_real.restype = ctypes.c_int
        self._do_step = self._f["fmi2DoStep"]

        try:
            self._slave.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        except Exception:  # noqa: BLE001 - fmpy raises a bare Exception when fmi2Instantiate returns NULL
            self._slave.freeLibrary()
            text = self._error_text("fmi2Instantiate", 3)
            if "GUID" in text:  # modelDescription.xml and binary from different builds
                text += f"; {REBUILD}"
            raise FmuError(text) from None
        self._c = self._slave.component
        self._cp = ctypes.c_void_p(self._c)
        try:
            self._setup()
        except CosimError:
            self.free()  # a rejected parameter must not leak the instance
            raise

    # -------------------------------------------------------------------------------- model metadata
    @staticmethod
    def default_parameters(fmu_path) -> dict[str, float]:
        """{name: start value} of every parameter of the FMU at fmu_path, in modelDescription order."""
        out = {}
        for v in model_info(fmu_path).description.modelVariables:
            if v.causality == "parameter":
                out[v.name] = int(v.start) if v.type == "Integer" else float(v.start)
        return out

    @property
    def variables(self) -> dict:
        """{name: fmpy ScalarVariable} of the model (causality, unit, start, description...)."""
        return self._model.variables

    # -------------------------------------------------------------------------------- helpers
    def _on_log(self, env, instance_name, status, category, message) -> None:
        # FMI 2.0 passes a printf-style format; the FMUs send it without arguments, so only "%%" needs
        # rendering (our framework escapes every literal '%').
        text = message.decode("utf-8", "replace").replace("%%", "%") if message else ""
        self.messages.append(LogMessage(int(status), (category or b"").decode("utf-8", "replace"), text))

    def _error_text(self, call: str, status: int) -> str:
        new = [m for m in self.messages[self._reported:] if m.status >= 1]
        self._reported = len(self.messages)
        logged = "; ".join(m.text for m in new) if new else "(the FMU logged no message)"
        return f"{self.name} ({self.model_identifier}): {call} returned {_STATUS.get(status, status)}: {logged}"

    def _check(self, status: int, call: str) -> None:
        if status >= 2:
            raise FmuError(self._error_text(call, status))

    def _alive(self) -> None:
        if self._c is None:
            raise CosimError(f"{self.name}: the FMU instance has been freed")

    def _finite(self, field: str, value) -> float:
        return require_finite(f"{self.name}.{field}", value)

    def _check_parameters(self, parameters: Mapping[str, float]) -> dict:
        checked = {}
        for name, value in parameters.items():
            var = self._model.variables.get(name)
            if var is None:
                params = [n for n, v in self._model.variables.items() if v.causality == "parameter"]
                raise CosimError(f"{self.name}: {self._model.identifier} has no parameter {name!r}"
                                 f"{_close(name, params)}")
            if var.causality != "parameter":
                raise CosimError(f"{self.name}: {name!r} is an {var.causality} of {self._model.identifier}, "
                                 "not a parameter")
            v = self._finite(name, value)
            if var.type == "Integer":
                if v != int(v):
                    raise CosimError(f"{self.name}.{name}: expected an integer, got {value!r}")
                v = int(v)
            checked[name] = v
        return checked

    def _setup(self) -> None:
        self._check(self._f["fmi2SetupExperiment"](self._c, 0, 0.0, self.start_time, 0, 0.0), "fmi2SetupExperiment")
        reals = [(n, v) for n, v in self.parameters.items() if self._model.variables[n].type == "Real"]
        ints = [(n, v) for n, v in self.parameters.items() if self._model.variables[n].type == "Integer"]
        for name, value in reals:  # one by one, so that an error names the parameter that caused it
            vr = (ctypes.c_uint * 1)(self._model.variables[name].valueReference)
            self._check(self._f["fmi2SetReal"](self._c, vr, 1, (ctypes.c_double * 1)(value)), f"fmi2SetReal({name})")
        for name, value in ints:
            vr = (ctypes.c_uint * 1)(self._model.variables[name].valueReference)
            self._check(self._f["fmi2SetInteger"](self._c, vr, 1, (ctypes.c_int * 1)(value)),
                        f"fmi2SetInteger({name})")

    def _refs(self, refs) -> ValueRefs:
        """Accept ValueRefs of this model, or names / value references, and return ValueRefs."""
        if isinstance(refs, ValueRefs):
            if refs._model_key != self._model.key:
                raise CosimError(f"{self.name}: value references {list(refs.names)} belong to another model")
            return refs
        if isinstance(refs, str):
            return self.vrs([refs])
        refs = list(refs)
        if all(isinstance(r, str) for r in refs):
            return self.vrs(refs)
        by_vr = {v.valueReference: v.name for v in self._model.description.modelVariables if v.type == "Real"}
        bad = [r for r in refs if r not in by_vr]
        if bad:
            raise CosimError(f"{self.name}: unknown Real value reference(s) {bad} in {self._model.identifier}")
        return ValueRefs([by_vr[r] for r in refs], refs, self._model.key)

    # -------------------------------------------------------------------------------- variables
    def vrs(self, names) -> ValueRefs:
        """Value references of the Real variables `names` (a name or a list), for `get` / `set`."""
        if isinstance(names, str):
            names = [names]
        names = list(names)
        refs = []
        for name in names:
            var = self._model.variables.get(name)
            if var is None:
                raise CosimError(f"{self.name}: {self._model.identifier} has no variable {name!r}"
                                 f"{_close(name, self._model.variables)}")
            if var.type != "Real":
                raise CosimError(f"{self.name}: {name!r} is an {var.type}; set it through `parameters`")
            refs.append(var.valueReference)
        return ValueRefs(names, refs, self._model.key)

    def get(self, refs) -> list[float]:
        """Values of the Real variables `refs` (from `vrs`), in one fmi2GetReal call."""
        if type(refs) is not ValueRefs or refs._model_key != self._model.key:
            refs = self._refs(refs)
        status = self._get_real(self._cp, refs._c_vr, refs._c_n, refs._c_get)
        if status:
            self._check(status, "fmi2GetReal")
        return refs._c_get[:]

    def set(self, refs, values) -> None:
        """Set the Real variables `refs` (from `vrs`) to `values`, in one fmi2SetReal call."""
        if type(refs) is not ValueRefs or refs._model_key != self._model.key:
            refs = self._refs(refs)
        buf = refs._c_set
        try:
            buf[:] = values
        except (TypeError, ValueError):
            values = list(values)
            raise CosimError(f"{self.name}: set {list(refs.names)} needs {refs.n} numbers, got {values!r}") from None
        status = self._set_real(self._cp, refs._c_vr, refs._c_n, buf)
        if status:
            self._check(status, f"fmi2SetReal({', '.join(refs.names)})")

    def read(self, names) -> dict[str, float]:
        """Convenience (not for the hot loop): {name: value} of the named Real variables."""
        refs = self.vrs(names)
        return dict(zip(refs.names, self.get(refs)))

    def write(self, values: Mapping[str, float]) -> None:
        """Convenience (not for the hot loop): set Real variables by name."""
        refs = self.vrs(list(values))
        self.set(refs, list(values.values()))

    # -------------------------------------------------------------------------------- modes and stepping
    def enter_initialization(self) -> None:
        """fmi2EnterInitializationMode: inputs set now are the start values."""
        self._alive()
        self._check(self._f["fmi2EnterInitializationMode"](self._c), "fmi2EnterInitializationMode")

    def exit_initialization(self) -> None:
        """fmi2ExitInitializationMode: parameters are checked and the initial state computed."""
        self._alive()
        self._check(self._f["fmi2ExitInitializationMode"](self._c), "fmi2ExitInitializationMode")

    enter_initialization_mode = enter_initialization
    exit_initialization_mode = exit_initialization

    def initialize(self, inputs: Mapping[str, float] | None = None) -> None:
        """Enter initialization, set the `inputs` start values by name, exit initialization."""
        self.enter_initialization()
        if inputs:
            self.write(inputs)
        self.exit_initialization()

    def do_step(self, t: float, h: float) -> None:
        """fmi2DoStep from communication point t over h (s)."""
        status = self._do_step(self._c, t, h, 0)
        if status:
            self._check(status, f"fmi2DoStep(t={t!r}, h={h!r})")

    def terminate(self) -> None:
        """fmi2Terminate."""
        self._alive()
        self._check(self._f["fmi2Terminate"](self._c), "fmi2Terminate")

    def reset(self) -> None:
        """fmi2Reset, then set up and apply the parameters again: as just after construction."""
        self._alive()
        self._check(self._f["fmi2Reset"](self._c), "fmi2Reset")
        self._setup()

    # -------------------------------------------------------------------------------- FMU state
    def get_state(self) -> FmuState:
        """A copy of the FMU's complete state (fmi2GetFMUstate)."""
        self._alive()
        handle = ctypes.c_void_p()
        self._check(self._f["fmi2GetFMUstate"](self._c, ctypes.byref(handle)), "fmi2GetFMUstate")
        state = FmuState(handle, self.name)
        self._states.append(state)
        return state

    def set_state(self, state: FmuState) -> None:
        """Restore a state from `get_state` or `deserialize_state` (fmi2SetFMUstate)."""
        self._alive()
        if not isinstance(state, FmuState) or not state.handle:
            raise CosimError(f"{self.name}: set_state needs a live FmuState, got {state!r}")
        self._check(self._f["fmi2SetFMUstate"](self._c, state.handle), "fmi2SetFMUstate")

    def free_state(self, state: FmuState) -> None:
        """Release a state (fmi2FreeFMUstate); freeing twice is harmless."""
        self._alive()
        if state in self._states:
            self._states.remove(state)
        if state.handle:
            self._check(self._f["fmi2FreeFMUstate"](self._c, ctypes.byref(state.handle)), "fmi2FreeFMUstate")
            state.handle = ctypes.c_void_p()

    def serialize_state(self, state: FmuState | None = None) -> bytes:
        """The bytes of `state` (default: the current state), for `deserialize_state` in any instance
        of the same FMU build."""
        own = state is None
        if own:
            state = self.get_state()
        try:
            size = ctypes.c_size_t()
            self._check(self._f["fmi2SerializedFMUstateSize"](self._c, state.handle, ctypes.byref(size)),
                        "fmi2SerializedFMUstateSize")
            buf = ctypes.create_string_buffer(size.value)
            self._check(self._f["fmi2SerializeFMUstate"](self._c, state.handle, buf, size.value),
                        "fmi2SerializeFMUstate")
            return buf.raw
        finally:
            if own:
                self.free_state(state)

    def deserialize_state(self, data: bytes) -> FmuState:
        """An FmuState from `serialize_state` bytes (fmi2DeSerializeFMUstate); pass it to `set_state`."""
        self._alive()
        if not isinstance(data, (bytes, bytearray)):
            raise CosimError(f"{self.name}: deserialize_state needs bytes, got {type(data).__name__}")
        handle = ctypes.c_void_p()
        self._check(self._f["fmi2DeSerializeFMUstate"](self._c, bytes(data), len(data), ctypes.byref(handle)),
                    "fmi2DeSerializeFMUstate")
        state = FmuState(handle, self.name)
        self._states.append(state)
        return state

    # -------------------------------------------------------------------------------- end of life
    def free(self) -> None:
        """Free the states taken, terminate if possible, free the instance. Idempotent; never raises
        for an instance that is already in the error state."""
        if self._c is None:
            return
        for state in list(self._states):
            try:
                self.free_state(state)
            except CosimError:
                pass
        self._f["fmi2Terminate"](self._c)  # status ignored: terminating after an error may be refused
        try:
            self._slave.freeInstance()
        finally:
            self._c = None
            self._cp = ctypes.c_void_p(None)   # as before: a freed instance's get/set pass NULL

    def __enter__(self) -> FmuInstance:
        return self

    def __exit__(self, *exc) -> None:
        self.free()

    def __repr__(self) -> str:
        state = "freed" if self._c is None else "live"
        return f"FmuInstance({self._model.path.name!r}, {self.name!r}, {state})"
