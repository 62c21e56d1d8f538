"""A block of the loop (report figure 3.1): declared ports, a validated configuration, a `step`.

    class Encoders(Block):
        inputs = (Port("angle", "rad", "wheel angles, wheels 1..3"),)
        outputs = (Port("counts", "", "encoder counts, wheels 1..3"),)
        topics = {"/sensors/encoders": {}}
        def step(self, t_ns, angle): self.counts = self.sensor.sample(angle)

- `inputs` are the parameters of `step` after `t_ns`, in order (a test checks the signatures). An
  input's value comes from the connection table (cosim/system/table.py); an input left unconnected
  takes its `default` (an input without a default must be connected).
- `outputs` are attributes of the block, set by `step` (or properties). A connection reads them; an
  output of a block that runs later in the tick is read as its value of the last tick (z^-1), and the
  table must say so.
- `topics` maps each catalogue topic (cosim/logging/topics.py) the block fills to the sources of its
  fields: a field is the block's attribute of the same name unless the map gives a path, either
  "attr.sub[i]" on the block or "other_block:attr.sub[i]" on another block of the system (a signal a
  topic shows beside the block's own, e.g. the accelerometer's compensated value). The MCAP message
  is built from these sources, the catalogue declares the schema, and the layout's paths are checked
  against the catalogue: the three cannot disagree.

The configuration is a dataclass per block whose fields declare default, unit, range and doc
(cosim.config.fields.setting), read from the scenario's section by `cosim.config.fields.read`, which
checks types and ranges and names the field in its one-line error (cosim.errors.CosimError).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any, ClassVar


@dataclass(frozen=True)
class Port:
    """One input or output of a block: name, SI unit ("" if none or an object), description, and
    for an input the value it takes when unconnected (`REQUIRED`: it must be connected)."""

    name: str
    unit: str = ""
    description: str = ""
    default: Any = None
    required: bool = True

    @staticmethod
    def optional(name: str, default: Any, unit: str = "", description: str = "") -> "Port":
        return Port(name, unit, description, default, required=False)


class Block:
    """Base of every block; see the module text. `name` is the block's name in the system table."""

    inputs: ClassVar[tuple[Port, ...]] = ()
    outputs: ClassVar[tuple[Port, ...]] = ()
    topics: ClassVar[dict[str, dict[str, str]]] = {}
    extra_topics: ClassVar[tuple[str, ...]] = ()   # topics written by `messages` (not once a tick)
    #: True: `step` does nothing (the outputs are set from outside, or constant for the run); the
    #: compiled tick does not call it
    passive: ClassVar[bool] = False
    #: the blocks `from_context` reads (`ctx.blocks[name]`), by table name, built before this one;
    #: "name?" where it may be absent. The build lets `from_context` see only these and refuses a
    #: table that builds one of them later, so the build order is declared, not found by accident.
    uses: ClassVar[tuple[str, ...]] = ()
    name: str = ""

    def step(self, t_ns: int, *inputs) -> None:  # pragma: no cover - every block has its own
        raise NotImplementedError

    def messages(self, t_ns: int) -> list[tuple[str, dict]] | None:
        """Messages beyond the per-tick ones of `topics` (e.g. one per vision frame), or None."""
        return None

    @classmethod
    def output_names(cls) -> tuple[str, ...]:
        return tuple(p.name for p in cls.outputs)

    @classmethod
    def input_names(cls) -> tuple[str, ...]:
        return tuple(p.name for p in cls.inputs)


# ---------------------------------------------------------------------------------------- sources
_PATH = re.compile(r"^(?:(?P<block>[A-Za-z_][\w]*):)?(?P<path>[A-Za-z_]\w*(?:\.[A-Za-z_]\w*|\[\d+\])*)$")


def getter(path: str):
    """A reader of "attr.sub[i]" on an object (the reference the generated code of `System` is
    tested against): operator.attrgetter for plain dotted paths, a small closure with an index."""
    from operator import attrgetter

    if "[" not in path:
        return attrgetter(path)
    steps = re.findall(r"\.?([A-Za-z_]\w*)|\[(\d+)\]", path)

    def read(obj, steps=tuple((a, int(i) if i else None) for a, i in steps)):
        for attr, idx in steps:
            obj = obj[idx] if idx is not None else getattr(obj, attr)
        return obj

    return read


def split_source(owner: str, source: str) -> tuple[str, str]:
    """("block", "path") of a topic field's source written in the owner block's `topics` map."""
    m = _PATH.match(source)
    if m is None:
        raise ValueError(f"{owner}: bad source path {source!r}")
    return (m.group("block") or owner), m.group("path")


