"""Argument types of the `wbc` commands: each checks its value where argparse reads it.

A bad value ends the command before any work with exit status 2 and one line naming the
option, the value and what was expected (argparse's own message). The checks are the
library's (`wbc.checks`), so the command line and the Python API say the same.
"""

from __future__ import annotations

import argparse
import tempfile
from collections.abc import Callable
from pathlib import Path

__all__ = ["count", "out_dir", "real"]


def _typed(name: str, check: Callable[[str], object]) -> Callable[[str], object]:
    def parse(text: str) -> object:
        from wbc.exceptions import WbcError

        try:
            return check(text)
        except WbcError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = name  # argparse names the type in "invalid <name> value"
    return parse


def count(lo: int = 1, hi: int = 10**6) -> Callable[[str], object]:
    """A whole number in [lo, hi] ("3", "3.0"; not "3.5", "nan", "1e308")."""

    def check(text: str) -> int:
        from wbc import checks
        from wbc.exceptions import InvalidParameterError

        x = checks.finite("value", text)
        if not (x.is_integer() and lo <= x <= hi):
            raise InvalidParameterError(f"value must be an integer in [{lo}, {hi}], got {text!r}")
        return int(x)

    return _typed("count", check)


def real(
    lo: float | None = None, hi: float | None = None, *, open_lo: bool = False
) -> Callable[[str], object]:
    """A finite real number in [lo, hi] ((lo, hi] with `open_lo`)."""

    def check(text: str) -> float:
        from wbc import checks
        from wbc.exceptions import InvalidParameterError

        x = checks.finite("value", text)
        low_bad = lo is not None and (x <= lo if open_lo else x < lo)
        if low_bad or (hi is not None and x > hi):
            left = ("(" if open_lo else "[") + ("-inf" if lo is None else f"{lo:g}")
            span = f"{left}, {'inf' if hi is None else f'{hi:g}'}]"
            raise InvalidParameterError(f"value must be in {span}, got {text!r}")
        return x

    return _typed("real", check)


def out_dir(text: str) -> Path:
    """A folder the command can write into: an existing writable folder, or a new one
    whose nearest existing parent is writable (it is created when the run writes)."""
    path = Path(text).expanduser()
    probe = path
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is not a folder ({probe} is a file)")
    try:  # a real write (root passes os.access everywhere, read-only mounts included)
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as exc:
        raise argparse.ArgumentTypeError(
            f"cannot write into {text!r} ({probe}: {exc.strerror or exc})"
        ) from None
    return path
