"""A group of FMU instances stepped in one compiled call (issue 18): the FMI functions that fmpy loaded,
called from a numba core through their addresses, with the exchange between the instances done in
the same call.

    group = StepGroup([motor1, motor2, motor3], inputs=[...], outputs=[...], io_size=..., links=[...])
    group.step(t, h)      # for each instance in order: links copied, fmi2SetReal, fmi2DoStep, fmi2GetReal

`io` (a float64 array) holds every value the group exchanges: the slots of each instance's inputs
and outputs and the slots the caller fills (commands) or reads. `links` are (destination slot, source
slot) pairs copied just before the instance whose inputs they fill is set: Gauss-Seidel, the same
order of calls as `FmuInstance.step_with` instance after instance, so the same numbers (only copies
of doubles pass between the FMUs). One compiled call a tick instead of three ctypes calls and
their Python per instance.

Every status is checked as `FmuInstance` checks it: the call stops at the first fmi2Discard,
fmi2Error or fmi2Fatal (a warning goes on), and `step` raises the instance's own `FmuError` (the same
message as `step_with`'s). With NUMBA_DISABLE_JIT=1 (the Python reference), or where a pointer is not
64 bits, `available()` is False and the blocks step through `FmuInstance.step_with`.
"""

from __future__ import annotations

import ctypes
import os

import numba
import numpy as np
from llvmlite import ir   # numba's own
from numba.core import types
from numba.extending import intrinsic

from cosim.jit import njit

_SIZE_OK = ctypes.sizeof(ctypes.c_void_p) == 8 and ctypes.sizeof(ctypes.c_size_t) == 8

# the columns of a group's table, one row per instance in step order
C_COMP, C_SET, C_STEP, C_GET, C_VR_IN, C_N_IN, C_IN, C_VR_OUT, C_N_OUT, C_OUT, C_LINK0, C_LINK1 = range(12)
N_COLS = 12


def available() -> bool:
    """The compiled group can run: numba compiles (not NUMBA_DISABLE_JIT=1) and pointers are 64 bits."""
    if not _SIZE_OK or os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        return False
    return not numba.config.DISABLE_JIT


@intrinsic
def _get_set(typingctx, fn, comp, vr, n, values):
    """fmi2GetReal / fmi2SetReal(comp, vr, n, values) at address `fn` (all as int64 addresses)."""
    sig = types.int32(types.int64, types.int64, types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        i8p, i32p, dblp = ir.IntType(8).as_pointer(), ir.IntType(32).as_pointer(), ir.DoubleType().as_pointer()
        fnty = ir.FunctionType(ir.IntType(32), [i8p, i32p, ir.IntType(64), dblp])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(f, [builder.inttoptr(args[1], i8p), builder.inttoptr(args[2], i32p), args[3],
                                builder.inttoptr(args[4], dblp)])

    return sig, codegen


@intrinsic
def _do_step(typingctx, fn, comp, t, h):
    """fmi2DoStep(comp, t, h, fmi2False) at address `fn`."""
    sig = types.int32(types.int64, types.int64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        i8p, i32 = ir.IntType(8).as_pointer(), ir.IntType(32)
        fnty = ir.FunctionType(i32, [i8p, ir.DoubleType(), ir.DoubleType(), i32])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(f, [builder.inttoptr(args[1], i8p), args[2], args[3], ir.Constant(i32, 0)])

    return sig, codegen


@njit
def _step_group(table, links, io, where, t, h):
    """Each row in order: its links copied, set, doStep, get. 0, or at the first status >= 2
    (row << 16) | (call << 8) | status, call 1 set, 2 doStep, 3 get. `where` holds (row, call) of
    the call in progress (0 after the last), for the watchdog to name a call that does not return."""
    base = np.int64(io.ctypes.data)
    for r in range(table.shape[0]):
        for q in range(table[r, C_LINK0], table[r, C_LINK1]):
            io[links[q, 0]] = io[links[q, 1]]
        comp = table[r, C_COMP]
        where[0] = r
        where[1] = 1
        s = _get_set(table[r, C_SET], comp, table[r, C_VR_IN], table[r, C_N_IN], base + 8 * table[r, C_IN])
        if s >= 2:
            return (r << 16) | (1 << 8) | s
        where[1] = 2
        s = _do_step(table[r, C_STEP], comp, t, h)
        if s >= 2:
            return (r << 16) | (2 << 8) | s
        if table[r, C_N_OUT] > 0:
            where[1] = 3
            s = _get_set(table[r, C_GET], comp, table[r, C_VR_OUT], table[r, C_N_OUT], base + 8 * table[r, C_OUT])
            if s >= 2:
                return (r << 16) | (3 << 8) | s
    where[1] = 0
    return 0


def _address(fn) -> int:
    return ctypes.cast(fn, ctypes.c_void_p).value


class StepGroup:
    """Instances stepped in order by one compiled call; see the module text.

    inputs[r] / outputs[r]: the ValueRefs set before and read after instance r's doStep (outputs
    may be None), in_slots[r] / out_slots[r]: where their values live in `io` (first slot, the rest
    contiguous). links: (destination, source) slot pairs, each copied before the instance whose
    input slots hold its destination."""

    def __init__(self, instances, inputs, outputs, in_slots, out_slots, io_size: int, links=()):
        self.instances = list(instances)
        self.io = np.zeros(io_size)
        self.where = np.zeros(2, dtype=np.int64)   # (row, call) in progress: see _step_group
        self._vrs = []   # the value-reference arrays the table points into, kept alive with it
        n = len(self.instances)
        table = np.zeros((n, N_COLS), dtype=np.int64)
        by_row: list[list[tuple[int, int]]] = [[] for _ in range(n)]
        for dst, src in links:
            owner = [r for r in range(n) if in_slots[r] <= dst < in_slots[r] + inputs[r].n]
            if len(owner) != 1:
                raise ValueError(f"link to slot {dst}: not an input slot of exactly one instance")
            by_row[owner[0]].append((dst, src))
        flat = [pair for row in by_row for pair in row]
        self.links = np.array(flat or [(0, 0)], dtype=np.int64).reshape(-1, 2)
        q = 0
        for r, (f, vi, vo) in enumerate(zip(self.instances, inputs, outputs)):
            vr_in = np.array(vi.refs, dtype=np.uint32)
            vr_out = np.array(vo.refs if vo is not None else [0], dtype=np.uint32)
            self._vrs += [vr_in, vr_out]
            table[r] = (f._c, _address(f._set_real), _address(f._do_step), _address(f._get_real),
                        vr_in.ctypes.data, vi.n, in_slots[r], vr_out.ctypes.data, 0 if vo is None else vo.n,
                        out_slots[r] if vo is not None else 0, q, q + len(by_row[r]))
            q += len(by_row[r])
            if not (0 <= in_slots[r] and in_slots[r] + vi.n <= io_size) or (
                    vo is not None and not (0 <= out_slots[r] and out_slots[r] + vo.n <= io_size)):
                raise ValueError(f"{f.name}: its slots lie outside io ({io_size})")
        self.table = table
        self._names = [", ".join(vi.names) for vi in inputs]
        # the core compiled or loaded now, not inside the first tick (where the watchdog would time
        # it as an FMU call): a call over no rows
        _step_group(table[:0], self.links, self.io, self.where, 0.0, 0.0)

    def step(self, t: float, h: float) -> None:
        """Step every instance of the group from t over h (links, set, doStep, get each)."""
        code = _step_group(self.table, self.links, self.io, self.where, t, h)
        if code:
            self._raise(code, t, h)

    def progress(self):
        """(row, call) of the FMI call the compiled step is in, None between calls (the watchdog
        counts a hang per call, as for FmuInstance's own calls)."""
        r, call = int(self.where[0]), int(self.where[1])
        return None if call == 0 else (r, call)

    def describe_wait(self, method: str, loc) -> str:
        """For the watchdog (cosim/run/watchdog.py): the instance and the FMI call the compiled step
        is in, as `FmuInstance`'s own calls are named."""
        r, call = int(self.where[0]), int(self.where[1])
        f = self.instances[r]
        t, h = loc.get("t", float("nan")), loc.get("h", float("nan"))
        text = {1: "fmi2SetReal", 2: f"fmi2DoStep(t={t:.3f} s, h={h:g} s)", 3: "fmi2GetReal"}.get(
            call, "fmi2SetReal/fmi2DoStep/fmi2GetReal")
        return f"{f.name} ({f.model_identifier}) in {text}"

    def _raise(self, code: int, t: float, h: float) -> None:
        r, call, status = code >> 16, (code >> 8) & 0xFF, code & 0xFF
        f = self.instances[r]
        text = {1: f"fmi2SetReal({self._names[r]})", 2: f"fmi2DoStep(t={t!r}, h={h!r})", 3: "fmi2GetReal"}[call]
        f._check(status, text)
        raise AssertionError(f"step_group: status {status} of {text} did not raise")  # pragma: no cover
