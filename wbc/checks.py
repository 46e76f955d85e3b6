"""Input checks shared by every public entry point; each raises a `WbcError` child."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from wbc.exceptions import InvalidParameterError, ShapeError, UnknownNameError


def _short(value: object) -> str:
    """`repr(value)`, cut to a readable length for a one-line message."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def finite(name: str, value: float) -> float:
    """Return `value` as float, or raise if it is not a finite real number (an array,
    a complex, or a number too large for a float is refused; a numeric string, as the
    command line gives, is read)."""
    shaped = isinstance(value, list | tuple | dict | set) or (
        isinstance(value, np.ndarray) and value.ndim != 0
    )
    if shaped:
        raise InvalidParameterError(f"{name} must be a real number, got {_short(value)}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{name} must be a real number, got {_short(value)}") from None
    except OverflowError:
        raise InvalidParameterError(
            f"{name} must be finite, got {_short(value)} (too large for a float)"
        ) from None
    if not math.isfinite(x):
        raise InvalidParameterError(f"{name} must be finite, got {_short(value)}")
    return x


def integer(name: str, value: object, lo: int | None = None, hi: int | None = None) -> int:
    """Return `value` as int if it is a whole number (not a bool) in [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer | float | np.floating):
        raise InvalidParameterError(f"{name} must be an integer, got {_short(value)}")
    if isinstance(value, float | np.floating) and not (
        math.isfinite(value) and float(value).is_integer()
    ):
        raise InvalidParameterError(f"{name} must be an integer, got {_short(value)}")
    n = int(value)
    if (lo is not None and n < lo) or (hi is not None and n > hi):
        span = f"[{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}]"
        raise InvalidParameterError(f"{name} must be an integer in {span}, got {_short(value)}")
    return n


def text(name: str, value: object) -> str:
    """Return `value` if it is a non-empty string."""
    if not isinstance(value, str) or not value:
        raise InvalidParameterError(f"{name} must be a non-empty string, got {_short(value)}")
    return value


def names(name: str, value: object) -> tuple[str, ...]:
    """Return `value` as a tuple of non-empty strings (a bare string is refused: it would
    read as its characters)."""
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | set | frozenset):
        raise InvalidParameterError(
            f"{name} must be a sequence of names (strings), got {_short(value)}"
        )
    items = tuple(value)
    for item in items:
        if not isinstance(item, str) or not item:
            raise InvalidParameterError(
                f"{name} must hold non-empty strings, got {_short(item)} in {_short(value)}"
            )
    return items


def choice(kind: str, value: object, options: Sequence[str]) -> str:
    """Return `value` if it is one of `options` (UnknownNameError lists them)."""
    if not isinstance(value, str) or value not in options:
        raise UnknownNameError(kind, _short(value) if not isinstance(value, str) else value,
                               list(options))  # fmt: skip
    return value


def indices(name: str, value: object, size: int | None = None) -> tuple[int, ...]:
    """Return `value` as a non-empty tuple of distinct integers >= 0 (< size if given)."""
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | range | np.ndarray):
        raise InvalidParameterError(f"{name} must be a sequence of indices, got {_short(value)}")
    hi = None if size is None else size - 1
    out = tuple(integer(f"{name} entry", i, 0, hi) for i in value)
    if not out or len(set(out)) != len(out):
        raise InvalidParameterError(f"{name} must be distinct indices, got {_short(value)}")
    return out


def flag(name: str, value: object) -> bool:
    """Return `value` if it is a bool (numpy's included)."""
    if not isinstance(value, bool | np.bool_):
        raise InvalidParameterError(f"{name} must be True or False, got {_short(value)}")
    return bool(value)


def vector(name: str, value: object, dim: int, *, minimum: float | None = None) -> np.ndarray:
    """Return `value` as a finite (dim,) float array; a scalar is broadcast to all rows.

    Args:
        minimum: if given, every entry must be >= minimum.
    """
    try:
        scalar = np.ndim(value) == 0
    except (TypeError, ValueError):  # ragged nesting
        raise ShapeError(f"{name} must be a number or an array of shape ({dim},), got "
                         f"{_short(value)}") from None  # fmt: skip
    a = array(name, value, ()) if scalar else array(name, value, (dim,))
    a = np.broadcast_to(a, (dim,)).copy()
    if minimum is not None and np.any(a < minimum):
        raise InvalidParameterError(f"{name} must be >= {minimum:g}, got {_short(value)}")
    return a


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
    if isinstance(value, str | bytes):
        raise ShapeError(f"{name} must be a numeric array of shape {tuple(shape)}, got {value!r}")
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(
            f"{name} must be a numeric array of shape {tuple(shape)}, got {_short(value)}"
        ) from None
    except OverflowError:
        raise InvalidParameterError(
            f"{name} must be finite, got {_short(value)} (too large for a float)"
        ) from None
    if a.ndim != len(shape) or any(
        s is not None and s != d for s, d in zip(shape, a.shape, strict=True)
    ):
        want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
        raise ShapeError(f"{name} must have shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InvalidParameterError(f"{name} must be finite, got {_short(value)}")
    return a


def readonly(a: np.ndarray) -> np.ndarray:
    """`a`, flagged read-only (for arrays that are cached and shared), returned."""
    a.flags.writeable = False
    return a
