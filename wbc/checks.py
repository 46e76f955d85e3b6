"""Input checks shared by every public entry point; each raises a `WbcError` child."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from wbc.exceptions import InvalidParameterError, ShapeError


def finite(name: str, value: float) -> float:
    """Return `value` as float, or raise if it is not a finite real number."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(x):
        raise InvalidParameterError(f"{name} must be finite, got {value!r}")
    return x


def positive(name: str, value: float, unit: str = "") -> float:
    """Return `value` if it is finite and > 0."""
    x = finite(name, value)
    if x <= 0.0:
        raise InvalidParameterError(f"{name} must be > 0{unit and ' ' + unit}, got {value!r}")
    return x


def nonnegative(name: str, value: float, unit: str = "") -> float:
    """Return `value` if it is finite and >= 0."""
    x = finite(name, value)
    if x < 0.0:
        raise InvalidParameterError(f"{name} must be >= 0{unit and ' ' + unit}, got {value!r}")
    return x


def in_range(
    name: str, value: float, lo: float, hi: float, *, closed: bool = False, unit: str = ""
) -> float:
    """Return `value` if lo < value < hi (lo <= value <= hi when `closed`)."""
    x = finite(name, value)
    ok = lo <= x <= hi if closed else lo < x < hi
    if not ok:
        br = ("[", "]") if closed else ("(", ")")
        raise InvalidParameterError(
            f"{name} must be in {br[0]}{lo:g}, {hi:g}{br[1]}{unit and ' ' + unit}, got {value!r}"
        )
    return x


def array(name: str, value: object, shape: Sequence[int | None]) -> np.ndarray:
    """Return `value` as a finite float array of `shape` (None matches any length)."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(f"{name} must be a numeric array of shape {tuple(shape)}") from None
    if a.ndim != len(shape) or any(
        s is not None and s != d for s, d in zip(shape, a.shape, strict=True)
    ):
        want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
        raise ShapeError(f"{name} must have shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InvalidParameterError(f"{name} must be finite, got {a!r}")
    return a


def readonly(a: np.ndarray) -> np.ndarray:
    """`a`, flagged read-only (for arrays that are cached and shared), returned."""
    a.flags.writeable = False
    return a
