"""The rows of wbc's own tasks, filled inside the solvers' kernels.

Python pays ~1-2 us per kernel call on a control tick, so the rows of the tasks that
ship with wbc (`wbc.tasks.kernels`, `wbc.tasks.paper_kernels`) are filled by the
solver's own kernel call (`wbc.kernels.fl`, `nullspace`, `qp`) before its law, instead
of one call per task package. Their tables are listed in one int64 table
(`wbc.program.BUILTIN`), one row per package the layout uses:

    [package, address of its row table, rows of that table, its width]

(package 0: `wbc.tasks.kernels.rows`, 1: `wbc.tasks.paper_kernels.rows`). Rows of
other tasks (Python ones, row kernels of other packages) are filled before the call.
"""

from __future__ import annotations

from wbc.compiled import jit
from wbc.kernels.memory import i64_2d
from wbc.tasks.kernels import rows as generic_rows
from wbc.tasks.paper_kernels import rows as paper_rows

GENERIC, PAPER = 0, 1


@jit("void(float64[::1], float64[:, ::1], int64[:, ::1])")
def builtin_rows(buf, R, groups):
    """Fill the rows of the built-in tasks listed in `groups` (module docstring)."""
    for i in range(groups.shape[0]):
        table = i64_2d(groups[i, 1], groups[i, 2], groups[i, 3])
        if groups[i, 0] == GENERIC:
            generic_rows(buf, R, table)
        else:
            paper_rows(buf, R, table)
