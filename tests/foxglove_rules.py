"""What Foxglove's app does with a log's schemas, ported to Python for the tests.

`parse_json_schema` follows the JSON Schema parser of the open-source Foxglove Studio
(packages/mcap-support parseJsonSchema, also in its fork Lichtblick): the root must be an object;
each property is a `oneOf` of numeric consts (an enum) or has exactly one `type` among boolean,
string, number, integer, object, array; an array needs `items` with one of those types (no arrays of
arrays); a `type` array such as ["number", "null"] is "Unsupported type" and the app drops the
topic. It returns the message definitions {type name: {field: (type, is_array)}} the app builds, so a
message path of a layout can be checked against them the way the app resolves it.

`parse_protobuf_schema` does the same for Protobuf channels from the FileDescriptorSet in the log.
"""

from __future__ import annotations

import re

PRIMITIVES = {"boolean": "bool", "string": "string", "number": "float64", "integer": "float64"}


class Unsupported(AssertionError):
    pass


def parse_json_schema(schema: dict, root: str) -> dict[str, dict[str, tuple[str, bool]]]:
    datatypes: dict[str, dict[str, tuple[str, bool]]] = {}

    def obj(node: dict, type_name: str, key_path: list[str]) -> None:
        if node.get("type") != "object":
            raise Unsupported(f'Expected "type": "object" for schema {type_name}')
        fields: dict[str, tuple[str, bool]] = {}
        for name, field in (node.get("properties") or {}).items():
            where = ".".join(key_path + [name])
            if isinstance(field.get("oneOf"), list):
                if not all(isinstance(alt.get("const"), (int, float)) for alt in field["oneOf"]):
                    raise Unsupported(f"Unsupported type for {where}: oneOf alternatives must have number values")
                fields[name] = ("uint32", False)
                continue
            kind = field.get("type")
            if isinstance(kind, str) and kind in PRIMITIVES:
                if kind == "string" and field.get("contentEncoding") not in (None, "base64"):
                    raise Unsupported(f"Unsupported contentEncoding for {where}")
                fields[name] = (PRIMITIVES[kind], False)
            elif kind == "object":
                nested = f"{type_name}.{name}"
                obj(field, nested, key_path + [name])
                fields[name] = (nested, False)
            elif kind == "array":
                items = field.get("items")
                if not isinstance(items, dict):
                    raise Unsupported(f"Unsupported type for {where}: array without items")
                item_kind = items.get("type")
                if isinstance(item_kind, str) and item_kind in PRIMITIVES:
                    fields[name] = (PRIMITIVES[item_kind], True)
                elif item_kind == "object":
                    nested = f"{type_name}.{name}"
                    obj(items, nested, key_path + [name])
                    fields[name] = (nested, True)
                else:
                    raise Unsupported(f"Unsupported type {item_kind!r} for {where}")
            else:
                raise Unsupported(f"Unsupported type {kind!r} for {where}")
        datatypes[type_name] = fields

    obj(schema, root, [])
    return datatypes


def parse_protobuf_schema(schema_data: bytes, root: str) -> dict[str, dict[str, tuple[str, bool]]]:
    from cosim.logging.reader import protobuf_pool

    pool = protobuf_pool(schema_data, root)
    datatypes: dict[str, dict[str, tuple[str, bool]]] = {}

    def walk(desc) -> None:
        if desc.full_name in datatypes:
            return
        fields = {}
        datatypes[desc.full_name] = fields
        for f in desc.fields:
            if f.message_type is not None:
                walk(f.message_type)
                fields[f.name] = (f.message_type.full_name, f.is_repeated)
            else:
                fields[f.name] = ("float64" if f.cpp_type in (f.CPPTYPE_DOUBLE, f.CPPTYPE_FLOAT) else "other",
                                  f.is_repeated)

    walk(pool.FindMessageTypeByName(root))
    return datatypes


_SEGMENT = re.compile(r"\.(\w+)(?:\[(\d+)\])?")


def resolve_path(path: str, topics: dict[str, tuple[str, dict]]) -> str:
    """The type a Foxglove message path ("/topic.field[0].sub") ends on, given
    topics = {topic: (root type name, datatypes)}; AssertionError if any segment does not exist."""
    topic = max((t for t in topics if path.startswith(t + ".")), key=len, default=None)
    assert topic is not None, f"{path}: no such topic in the log"
    root, datatypes = topics[topic]
    rest = path[len(topic):]
    kind = root
    pos = 0
    while pos < len(rest):
        m = _SEGMENT.match(rest, pos)
        assert m, f"{path}: cannot parse {rest[pos:]!r}"
        fields = datatypes.get(kind)
        assert fields is not None and m[1] in fields, f"{path}: {kind} has no field {m[1]!r}"
        kind, is_array = fields[m[1]]
        assert (m[2] is not None) == is_array, f"{path}: {m[1]} is {'an array' if is_array else 'not an array'}"
        pos = m.end()
    return kind
