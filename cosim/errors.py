"""The one exception type that the CLI turns into a clear one-line message and exit code 2."""


class CosimError(Exception):
    """Bad input or a failed run, with a message that names the offending field and value."""


def require_finite(name: str, value: float) -> float:
    """Return value as float, or raise CosimError naming the field if it is not a finite number."""
    import math

    # float() would read "6", " 6 ", "1_0", "inf" and full-width digits "６": a string is not a number.
    if isinstance(value, (str, bytes, bytearray, bool)):
        raise CosimError(f"{name}: expected a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise CosimError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(v):
        raise CosimError(f"{name}: expected a finite number, got {value!r}")
    return v


def require_vec3(name: str, value, positive: str = "") -> tuple[float, float, float]:
    """Three finite numbers as a tuple of floats, else CosimError naming the field (each element as
    name[i], 1-based). positive: if given, every element must be > 0 and the message says why, e.g.
    "stds > 0"."""
    try:
        items = list(value)
    except TypeError:
        raise CosimError(f"{name}: expected three numbers, got {value!r}") from None
    vals = tuple(require_finite(f"{name}[{i + 1}]", v) for i, v in enumerate(items))
    if len(vals) != 3 or (positive and min(vals) <= 0.0):
        raise CosimError(f"{name}: expected three numbers{f' ({positive})' if positive else ''}, got {value!r}")
    return vals


class RunError(CosimError):
    """The input was fine but the run failed (an FMU error, a full disk): exit code 1, not 2."""
