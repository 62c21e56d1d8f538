"""Nested tables <-> dotted names, the one way the project spells a nested field: "mu.c1",
"translation.x"."""

from __future__ import annotations

from typing import Any


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """{"mu": {"c1": 0.5}} -> {"mu.c1": 0.5}; non-dict values are kept as they are."""
    out: dict[str, Any] = {}
    for key, value in d.items():
        if isinstance(value, dict):
            out.update(flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out
