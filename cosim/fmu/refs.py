"""Value references of one model's Real variables, with the ctypes buffers of batched get/set."""

from __future__ import annotations

import ctypes
from collections.abc import Sequence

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
