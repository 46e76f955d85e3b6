"""Solvers that turn a task stack into joint torques, registered by name.

    solver = get_solver("wqp", backend="osqp")     # build once (it keeps QP objects)
    sol = solver.solve(stack, state)               # every tick -> Solution

or ``solve(stack, state, solver="wqp")``, which reuses one solver per name and options.

| name        | law                                                    | paper        |
|-------------|--------------------------------------------------------|--------------|
| `fl`        | feedback linearization of a square stack              | eq. (18)-(21)|
| `nullspace` | Jacobian-transpose torques, dynamically consistent    | eq. (22)-(27)|
|             | projectors, N levels                                   |              |
| `wqp`       | one weighted QP over (qdd, tau, lambda)                | beyond       |
| `hqp`       | strict hierarchy by a cascade of QPs                   | beyond       |

Unknown solver or QP backend names raise UnknownNameError listing the available ones.
"""

from __future__ import annotations

import importlib
import inspect
from typing import Any

from wbc.exceptions import UnknownNameError
from wbc.model import State
from wbc.solvers.base import SOLVERS, Solution, Solver, register_solver
from wbc.stack import Stack

# The solvers register themselves on import, in this order, which is the order of every
# table and menu: the paper's two laws, then the two QPs.
for _module in ("fl", "nullspace", "wqp", "hqp"):
    importlib.import_module(f"wbc.solvers.{_module}")
available_backends = importlib.import_module("wbc.solvers.wqp").available_backends

__all__ = [
    "Solution",
    "Solver",
    "available_backends",
    "available_solvers",
    "get_solver",
    "register_solver",
    "solve",
]


def available_solvers() -> list[str]:
    """Names of the registered solvers, in registration order (fl, nullspace, wqp, hqp)."""
    return SOLVERS.names(sort=False)


def get_solver(name: str, **options: Any) -> Solver:
    """A new solver `name` built with `options` (see each solver's class)."""
    cls = SOLVERS.get(name)
    params = inspect.signature(cls).parameters.values()
    accepted = [p.name for p in params if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)]
    takes_any = any(p.kind is p.VAR_KEYWORD for p in params)  # e.g. QP backend settings
    unknown = sorted(set(options) - set(accepted))
    if unknown and not takes_any:
        raise UnknownNameError(f"option of solver {name!r}", unknown[0], accepted)
    return cls(**options)


_SHARED: dict[tuple, Solver] = {}


def solve(stack: Stack, state: State, solver: str = "wqp", **options: Any) -> Solution:
    """Solve `stack` at `state` with a solver shared per (name, options), so warm starts
    carry over between calls."""
    key = (solver, tuple(sorted(options.items())))
    try:
        shared = _SHARED.get(key)
    except TypeError:  # unhashable options: no sharing
        return get_solver(solver, **options).solve(stack, state)
    if shared is None:
        shared = _SHARED[key] = get_solver(solver, **options)
    return shared.solve(stack, state)
