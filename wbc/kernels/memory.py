"""Arrays handed to kernels by address: one int64 table instead of many arguments.

numba pays ~0.08 us per array argument at each call; a kernel that reads ten arrays
takes one int64 table of their addresses (`addresses`) and views them in place with
`f64`, `f64_2d` or `i64`. The caller keeps the arrays alive (and never reallocates
them) for as long as the table is used. pinocchio's Data arrays are read the same
way, without a copy (`wbc.model` checks their layout once).
"""

from __future__ import annotations

import numba
import numpy as np
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def voidptr(typingctx, address):  # pragma: no cover - runs inside numba
    """The address (int64) as a void pointer."""

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], cgutils.voidptr_t)

    return types.voidptr(types.int64), codegen


@numba.njit(inline="always")
def f64(address, n):  # pragma: no cover - inlined into kernels
    """The float64 vector (n,) at `address`."""
    return numba.carray(voidptr(address), (n,), np.float64)


@numba.njit(inline="always")
def f64_2d(address, rows, cols):  # pragma: no cover - inlined into kernels
    """The C-ordered float64 matrix (rows, cols) at `address`."""
    return numba.carray(voidptr(address), (rows, cols), np.float64)


@numba.njit(inline="always")
def i64(address, n):  # pragma: no cover - inlined into kernels
    """The int64 vector (n,) at `address`."""
    return numba.carray(voidptr(address), (n,), np.int64)


def address(array: np.ndarray) -> int:
    """The data address of a contiguous array (checked)."""
    if not (array.flags.c_contiguous or array.flags.f_contiguous):
        raise ValueError("kernels read contiguous arrays only")
    return int(array.__array_interface__["data"][0])


def addresses(*arrays: np.ndarray) -> np.ndarray:
    """An int64 table of the arrays' addresses (`address`)."""
    return np.array([address(a) for a in arrays], dtype=np.int64)


@numba.njit(inline="always")
def i32(address, n):  # pragma: no cover - inlined into kernels
    """The int32 vector (n,) at `address`."""
    return numba.carray(voidptr(address), (n,), np.int32)


@numba.njit(inline="always")
def i64_2d(address, rows, cols):  # pragma: no cover - inlined into kernels
    """The C-ordered int64 matrix (rows, cols) at `address`."""
    return numba.carray(voidptr(address), (rows, cols), np.int64)
