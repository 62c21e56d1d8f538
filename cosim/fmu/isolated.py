"""`--isolate-fmus`: the FMUs run in a process of their own (as libcosim's proxyfmu does), so that an
FMU that crashes (SIGSEGV, abort(), exit() inside fmi2DoStep) ends that process, not the run: the
master gets one line naming the FMU and the call, and finalizes its log.

`FmuHost` starts the process (`python -c ... serve()`, two pipes) that holds every FmuInstance of
a run; `IsolatedFmu` is an FmuInstance whose FMI calls go to the host. Variables and value
references come from the modelDescription here (the same checks as in-process); only the calls
cross. The hot loop's fmi2SetReal and fmi2DoStep are sent without waiting; fmi2GetReal waits for
their results (an error of either comes back with it): one round trip per FMU and tick.
FMU states (get_state/serialize_state) stay in-process only.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from multiprocessing.connection import Connection
from pathlib import Path

from cosim.errors import CosimError
from cosim.fmu.files import model_info
from cosim.fmu.instance import FmuError, FmuInstance
from cosim.fmu.refs import ValueRefs

_SYNC = {"new", "get", "call"}


class FmuHost:
    """The process that runs the FMUs of one run."""

    def __init__(self):
        to_child_r, self._to_child_w = os.pipe()
        self._from_child_r, from_child_w = os.pipe()
        code = f"from cosim.fmu.isolated import serve; serve({to_child_r}, {from_child_w})"
        # `-c` puts the working directory first on sys.path: started in the folder that holds this
        # cosim package, the child imports this code, never another checkout's
        package_parent = Path(__file__).resolve().parents[2]
        self.proc = subprocess.Popen([sys.executable, "-c", code], pass_fds=(to_child_r, from_child_w),
                                     stdin=subprocess.DEVNULL, cwd=package_parent)
        os.close(to_child_r)
        os.close(from_child_w)
        self._out = Connection(self._to_child_w, readable=False)
        self._in = Connection(self._from_child_r, writable=False)
        self.pending: list[tuple[str, str]] = []   # (instance, call) sent and not yet answered
        self._next = 0
        self.dead: str | None = None

    def send(self, msg: tuple, who: str, call: str):
        """Send one request; for a synchronous one, return its result (raise its FMU error)."""
        if self.dead:
            raise FmuError(self.dead)
        self.pending.append((who, call))
        try:
            self._out.send(msg)
            if msg[0] not in _SYNC:
                return None
            status, result = self._in.recv()
        except (EOFError, OSError):
            raise FmuError(self._died()) from None
        self.pending.clear()
        if status == "err":
            raise FmuError(result)
        return result

    def new_id(self) -> int:
        self._next += 1
        return self._next

    def _died(self) -> str:
        """One line: which FMU, in which call, how its process ended."""
        try:
            code = self.proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            self.kill()
            code = self.proc.wait()
        how = (f"was killed by {signal.Signals(-code).name}" if code < 0 and -code in signal.Signals._value2member_map_
               else f"exited with status {code}")
        steps = [p for p in self.pending if p[1].startswith("fmi2DoStep")]
        who, call = (steps or self.pending or [("an FMU", "a call")])[-1]
        self.dead = f"{who} in {call}: the FMU's process {how} (--isolate-fmus)"
        return self.dead

    def describe(self) -> str:
        steps = [p for p in self.pending if p[1].startswith("fmi2DoStep")]
        who, call = (steps or self.pending or [("an FMU", "a call")])[-1]
        return f"{who} in {call} (in its FMU process)"

    def kill(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.kill()
            except OSError:
                pass

    def close(self) -> None:
        if self.proc.poll() is None and not self.dead:
            try:
                self._out.send(("exit",))
                self.proc.wait(timeout=2.0)
            except (OSError, subprocess.TimeoutExpired):
                pass
        self.kill()
        self.proc.wait()
        for c in (self._out, self._in):
            try:
                c.close()
            except OSError:
                pass


class IsolatedFmu(FmuInstance):
    """An FmuInstance that lives in `host`'s process (same interface, same messages)."""

    def __init__(self, host: FmuHost, fmu_path, instance_name: str, parameters=None, start_time: float = 0.0):
        if not isinstance(instance_name, str) or not instance_name:
            raise CosimError(f"instance_name: expected a non-empty string, got {instance_name!r}")
        self.name = instance_name
        self._model = model_info(fmu_path)   # checked here, loaded there
        self.model_identifier = self._model.identifier
        self.parameters = self._check_parameters(parameters or {})
        self.start_time = self._finite("start_time", start_time)
        self.messages = []
        self._host, self._id, self._handles = host, host.new_id(), {}
        self._who = f"{self.name} ({self.model_identifier})"
        self._c = True
        host.send(("new", self._id, str(self._model.path), instance_name, self.parameters, self.start_time),
                  self._who, "fmi2Instantiate")

    def _handle(self, refs) -> int:
        h = self._handles.get(refs.names)
        if h is None:
            h = self._handles[refs.names] = len(self._handles)
            self._host.send(("vrs", self._id, h, refs.names), self._who, "vrs")
        return h

    def _call(self, method: str, fmi: str, *args):
        self._alive()
        return self._host.send(("call", self._id, method, args), self._who, fmi)

    def get(self, refs) -> list[float]:
        if type(refs) is not ValueRefs or refs._model_key != self._model.key:
            refs = self._refs(refs)
        return self._host.send(("get", self._id, self._handle(refs)), self._who, "fmi2GetReal")

    def set(self, refs, values) -> None:
        if type(refs) is not ValueRefs or refs._model_key != self._model.key:
            refs = self._refs(refs)
        values = list(values)
        if len(values) != refs.n:
            raise CosimError(f"{self.name}: set {list(refs.names)} needs {refs.n} numbers, got {values!r}")
        self._host.send(("set", self._id, self._handle(refs), values), self._who, "fmi2SetReal")

    def do_step(self, t: float, h: float) -> None:
        self._host.send(("step", self._id, t, h), self._who, f"fmi2DoStep(t={t:.3f} s, h={h:g} s)")

    def step_with(self, in_refs, values, t: float, h: float, out_refs=None) -> list[float] | None:
        """`set`, `do_step`, then `get(out_refs)`: FmuInstance.step_with over the host's pipe."""
        self.set(in_refs, values)
        self.do_step(t, h)
        return None if out_refs is None else self.get(out_refs)

    def get_into(self, refs, buf) -> list[float]:
        values = self.get(refs)
        buf[:] = values
        return values

    def enter_initialization(self) -> None:
        self._call("enter_initialization", "fmi2EnterInitializationMode")

    def exit_initialization(self) -> None:
        self._call("exit_initialization", "fmi2ExitInitializationMode")

    enter_initialization_mode = enter_initialization
    exit_initialization_mode = exit_initialization

    def terminate(self) -> None:
        self._call("terminate", "fmi2Terminate")

    def reset(self) -> None:
        self._call("reset", "fmi2Reset")

    def get_state(self):
        raise CosimError(f"{self.name}: FMU states are not available with --isolate-fmus")

    serialize_state = deserialize_state = set_state = free_state = get_state

    def describe_wait(self, method: str, loc) -> str:
        """For the watchdog: what the host is doing while this instance waits for it."""
        return self._host.describe()

    def kill(self) -> None:
        self._host.kill()

    def free(self) -> None:
        if self._c is None:
            return
        self._c = None
        if not self._host.dead:
            try:
                self._host.send(("call", self._id, "free", ()), self._who, "fmi2FreeInstance")
            except CosimError:
                pass

    def __repr__(self) -> str:
        return f"IsolatedFmu({self._model.path.name!r}, {self.name!r})"


def serve(rfd: int, wfd: int) -> None:
    """The FMU process: run the requests in order; answer the synchronous ones (with the first
    error since the last answer, if any: later requests are skipped until then)."""
    # Ctrl-C reaches the whole process group: the master decides, this process only obeys it.
    for sig in (signal.SIGINT, signal.SIGHUP, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL(None).prctl(1, signal.SIGKILL, 0, 0, 0)   # PR_SET_PDEATHSIG: die with the master
        except (OSError, AttributeError):
            pass
    inp, out = Connection(rfd, writable=False), Connection(wfd, readable=False)
    instances: dict[int, FmuInstance] = {}
    handles: dict[tuple[int, int], object] = {}
    error = None
    while True:
        try:
            msg = inp.recv()
        except (EOFError, OSError):
            break
        op = msg[0]
        if op == "exit":
            break
        result = None
        if error is None:
            try:
                if op == "set":
                    instances[msg[1]].set(handles[msg[1], msg[2]], msg[3])
                elif op == "step":
                    instances[msg[1]].do_step(msg[2], msg[3])
                elif op == "get":
                    result = instances[msg[1]].get(handles[msg[1], msg[2]])
                elif op == "vrs":
                    handles[msg[1], msg[2]] = instances[msg[1]].vrs(list(msg[3]))
                elif op == "new":
                    _, i, path, name, params, start = msg
                    instances[i] = FmuInstance(path, name, params, start)
                elif op == "call":
                    result = getattr(instances[msg[1]], msg[2])(*msg[3])
            except CosimError as exc:
                error = str(exc)
            except Exception as exc:  # noqa: BLE001 - reported to the master, which ends the run
                error = f"{type(exc).__name__}: {exc}"
        if op in _SYNC:
            out.send(("err", error) if error is not None else ("ok", result))
            error = None
    for f in instances.values():
        try:
            f.free()
        except Exception:  # noqa: BLE001
            pass
    os._exit(0)
