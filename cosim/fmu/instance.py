"""One FMI 2.0 co-simulation FMU instance: fmpy loads the binary, the calls go through ctypes with every
status checked (see cosim.fmu for the life cycle)."""

from __future__ import annotations

import ctypes
import difflib
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from cosim.errors import CosimError, require_finite
from cosim.fmu.files import REBUILD, _broken, model_info
from cosim.fmu.refs import ValueRefs

#: An FMU output at or beyond this magnitude (or NaN, inf) ends the run: no quantity of the robot
#: comes near it, and the log's integers (encoder counts) must stay within 64 bits.
OUTPUT_LIMIT = 1e15
_hypot = math.hypot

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
        values = refs._c_get[:]
        # every output checked as it is read, ~0.1 us: hypot is NaN or inf if any value is, and
        # at least the largest magnitude
        if not _hypot(*values) < OUTPUT_LIMIT:
            self._check_outputs(refs, values)
        return values

    def _check_outputs(self, refs, values) -> None:
        for name, v in zip(refs.names, values):
            if not abs(v) < OUTPUT_LIMIT:
                raise FmuError(f"{self.name} ({self.model_identifier}): fmi2GetReal returned {name} = {v!r}"
                               f"{'' if v != v or abs(v) == math.inf else f' (beyond +-{OUTPUT_LIMIT:g})'}")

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

    def step_with(self, in_refs, values, t: float, h: float, out_refs=None) -> list[float] | None:
        """`set(in_refs, values)`, `do_step(t, h)`, then `get(out_refs)` if given: a Gauss-Seidel
        step of this FMU in one method (the same three FMI calls and checks). The blocks step
        through it where the compiled groups (cosim.fmu.compiled) do not run."""
        self.set(in_refs, values)
        status = self._do_step(self._c, t, h, 0)
        if status:
            self._check(status, f"fmi2DoStep(t={t!r}, h={h!r})")
        if out_refs is None:
            return None
        if type(out_refs) is not ValueRefs or out_refs._model_key != self._model.key:
            out_refs = self._refs(out_refs)
        return self.get_into(out_refs, out_refs._c_get)

    def get_into(self, refs, buf) -> list[float]:
        """`get` into the ctypes array `buf` (e.g. a view of a compiled group's io), with the same
        status and output checks; returns the values as a list."""
        status = self._get_real(self._cp, refs._c_vr, refs._c_n, buf)
        if status:
            self._check(status, "fmi2GetReal")
        values = buf[:]
        if not _hypot(*values) < OUTPUT_LIMIT:   # as in `get`
            self._check_outputs(refs, values)
        return values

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
