"""A stack's task rows, evaluated by compiled kernels: the per-tick program of a layout.

For one set of active tasks (a `wbc.stack` layout) the rows of every acceleration task
are stacked into one C-ordered array per tick,

    R = [J (nv) | e | bias | a_ff | f_ff | v_d]         (m, nv + 5)

(task Jacobian, error, Jdot v, feed-forward acceleration and force, target rate), from
which every solver reads ``acc_ref = a_ff - Kp e - Kd (J v - v_d)`` and
``force_ref = f_ff - Kp_f e - Kd_f (J v - v_d)``.

Tasks whose type names a `Task.row_kernel` ("module:function", imported after
`wbc.compiled.load`, so that compiling is announced once) are grouped by kernel, each
group with an int64 table, one row per task,

    [kind, first row, dim, address of kernel_params, address of constants, ints...]

built once per layout from `Task.kernel_spec` (frame offsets in the State buffer, axes,
robot constants). The kernel reads the State buffer and the tasks' `kernel_params`
(targets, written in place by their setters). The groups of wbc's own row kernels
(`BUILTIN`) are filled inside the solvers' kernel call (`wbc.kernels.rows`; by
`builtin_rows` alone for `Stack.compute`); any other group is one kernel call per
tick. Other tasks fill their rows from their Python `residual` and `feedforward` (or
`compute`), with the same meaning.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from wbc import compiled
from wbc.exceptions import InvalidParameterError, UnknownNameError
from wbc.kernels.memory import address

#: columns of R after the Jacobian's nv: error, bias, a_ff, f_ff, v_d
E, BIAS, A_FF, F_FF, V_D = range(5)
EXTRA = 5
#: leading entries of a kernel table row before the task's own ints
HEAD = 5
#: wbc's own row kernels, by their package number in `wbc.kernels.rows`
BUILTIN = {"wbc.tasks.kernels:rows": 0, "wbc.tasks.paper_kernels:rows": 1}


@dataclass(slots=True, eq=False)
class RowGroup:
    """One row kernel and its table (module docstring); `keep` holds what the table
    points to."""

    kernel: Callable
    table: np.ndarray
    keep: tuple


def build_groups(acc: list, robot) -> tuple[list[RowGroup], RowGroup, list]:
    """Split the acceleration tasks `acc` ((task, rows, custom) in row order) into the
    groups of other packages' kernels, the built-in groups (`BUILTIN`) as one group of
    `wbc.kernels.rows.builtin_rows` (its table (n, 4) points to theirs, which it keeps)
    and the tasks evaluated in Python."""
    by_kernel: dict[str, list] = {}
    python = []
    for task, rows, custom in acc:
        kernel = type(task).row_kernel
        spec = None
        if kernel is not None and not custom and _kernel_applies(type(task)):
            spec = task.kernel_spec(robot)  # None: this configuration is Python's
        if spec is None:
            python.append((task, rows, custom))
            continue
        kind, ints, consts = spec
        consts = np.ascontiguousarray(consts, dtype=float)
        params = task.kernel_params
        if params.dtype != np.float64 or not params.flags.c_contiguous:
            raise InvalidParameterError(f"{task.name}: kernel_params must be contiguous float64")
        row = [int(kind), rows.start, task.dim, address(params), address(consts), *ints]
        by_kernel.setdefault(kernel, []).append((row, consts, params))
    groups, builtin = [], []
    for kernel, entries in by_kernel.items():
        width = max(len(r) for r, _, _ in entries)
        table = np.zeros((len(entries), width), dtype=np.int64)
        for i, (r, _, _) in enumerate(entries):
            table[i, : len(r)] = r
        keep = tuple(x for _, c, p in entries for x in (c, p))
        group = RowGroup(compiled.kernel(kernel), table, keep)
        if kernel in BUILTIN:
            builtin.append(((BUILTIN[kernel], address(table), *table.shape), group))
        else:
            groups.append(group)
    table = np.array([row for row, _ in builtin], dtype=np.int64).reshape(-1, 4)
    return groups, RowGroup(_builtin_rows(), table, tuple(g for _, g in builtin)), python


@functools.cache
def _builtin_rows() -> Callable:
    return compiled.kernel("wbc.kernels.rows:builtin_rows")


def frame_offset(robot, name: str) -> int:
    """Offset of the tracked frame `name`'s block in `robot`'s State buffer
    (UnknownNameError listing the tracked frames)."""
    try:
        return robot.layout.frames[name]
    except KeyError:
        raise UnknownNameError("frame", name, list(robot.layout.frames)) from None


#: what a row kernel computes: a subclass overriding one of these is evaluated in Python
_KERNEL_COVERS = ("residual", "feedforward", "feedforward_mass", "compute")


@functools.cache
def _kernel_applies(cls: type) -> bool:
    """Whether `cls`'s row kernel computes its rows: no class below the one defining its
    `kernel_spec` overrides what the kernel stands for (`_KERNEL_COVERS`)."""
    mro = cls.__mro__
    owner = next(i for i, c in enumerate(mro) if "kernel_spec" in vars(c))
    return not any(name in vars(c) for c in mro[:owner] for name in _KERNEL_COVERS)


def fill_python(R: np.ndarray, python: list, state, linearize: Callable) -> None:
    """Rows of the tasks without a kernel, from `linearize(task, custom, state)` ->
    (e, J, bias, (a_ff, f_ff)); shapes are checked (InvalidParameterError naming the task)."""
    nv = R.shape[1] - EXTRA
    for task, rows, custom in python:
        e, J, bias, (a_ff, f_ff) = linearize(task, custom, state)
        k = task.dim
        if J.shape != (k, nv) or e.shape != (k,) or bias.shape != (k,):
            raise InvalidParameterError(
                f"task {task.name!r} (dim {k}) returned e {e.shape}, J {J.shape}, "
                f"bias {bias.shape}; expected ({k},), ({k}, {nv}), ({k},)"
            )
        block = R[rows]
        block[:, :nv] = J
        block[:, nv + E] = e
        block[:, nv + BIAS] = bias
        block[:, nv + A_FF] = a_ff
        block[:, nv + F_FF] = f_ff
        block[:, nv + V_D] = 0.0
