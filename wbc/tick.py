"""A solver's control tick over one stack, laid out once per set of active tasks: `Tick`.

`Solver.solve(stack, state)` returns a `Solution`: the torques with the stack's
equations, the decision vector and the state, so that a caller can inspect residuals,
forces and violations. Per tick it looks up the stack's layout, allocates the task rows
and the decision vector, and builds its result objects. A control loop that needs only
the torques (and x) calls a `Tick` instead:

    tick = Tick(solver, stack)
    tau = tick(robot.update(q, v, contacts, t))  # == solver.solve(stack, state).tau

For each layout (the set of active tasks with their gains, `Stack.layout`), the active
contacts and the torque tasks' equations, the solver prepares one kernel call over
preallocated rows and decision vector (`Solver.prepare_tick`), at the tick that first
meets it, which it solves the ordinary way (`solve`: every check, every typed error).
The ticks after it run the tasks' hooks and generic row kernels (`_Layout.fill`) and that
call. When the kernels cannot finish a tick (a singular stack, non-finite torques, a QP
level for the backend's fallback), the tick is `solve`'s, which falls back or raises as
it always does. The torques equal `solve`'s bit for bit (tests/test_tick.py).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from wbc.exceptions import InvalidParameterError
from wbc.solvers.base import Solver
from wbc.stack import Stack
from wbc.state import State

__all__ = ["Tick", "TickRun"]

#: a prepared tick: x = [qdd; tau; lambda] at a State (the caller's to copy), or None
#: when the kernels could not finish it (the caller then runs `Solver.solve`)
TickRun = Callable[[State], "np.ndarray | None"]

_NO_TORQUE: list = []


class Tick:
    """`solver`'s tick over `stack` (module docstring).

    Args:
        solver: a `Solver` (one without a compiled tick runs `solve` each tick), or
            any object with a Solver's ``solve(stack, state)`` (e.g. a wrapper that
            checks what it is asked to solve: its `solve` runs each tick).
        stack: the tasks and constraints; changes to it, to the tasks' gains and
            weights or to which tasks are active are picked up at the next tick.

    Attributes:
        state: the State of the last tick; x: its decision vector [qdd; tau; lambda]
            (the solver's array, overwritten by the next tick: copy it to keep it).
    """

    def __init__(self, solver: Solver, stack: Stack) -> None:
        if not callable(getattr(solver, "solve", None)):
            raise InvalidParameterError(f"solver must be a Solver, got {solver!r}")
        if not isinstance(stack, Stack):
            raise InvalidParameterError(f"stack must be a Stack, got {stack!r}")
        self.solver, self.stack = solver, stack
        self._key: tuple = (None, None, None, None)  # layout, torque tasks, contacts, tau
        self._run: TickRun | None = None
        self.state: State | None = None
        self.x: np.ndarray | None = None

    def __call__(self, state: State) -> np.ndarray:
        """The torques (na,) [N m] at `state` (a new array), as `solver.solve` gives them."""
        return self.solve_x(state)[self._key[3]].copy()

    def solve_x(self, state: State) -> np.ndarray:
        """The decision vector x = [qdd; tau; lambda] at `state` (`x`: the solver's
        array, overwritten by the next tick)."""
        if not isinstance(state, State):
            raise InvalidParameterError(f"state must be a wbc State, got {state!r}")
        lay = self.stack.layout(state)
        torque = lay.weighted_torque(state) if lay.torque else _NO_TORQUE
        key = self._key
        if key[0] is lay and key[1] is torque and key[2] is state.contact_set:
            x = self._run(state)
            if x is None:  # the kernels could not finish: the ordinary solve
                x = self.solver.solve(self.stack, state).x
        else:  # a new layout: solved the ordinary way, the next ticks prepared
            if isinstance(self.solver, Solver):
                self._run, x = self.solver.prepare_tick(self.stack, state)
            else:
                self._run = Solver._solve_each_tick(self.solver, self.stack)
                x = self._run(state)
            nv = state.nv
            self._key = (lay, torque, state.contact_set, slice(nv, nv + state.na))
        self.state, self.x = state, x
        return x
