"""The package's errors and warnings: every public check raises a `WbcError` subclass.

Messages name the offending value and what was expected, so that a user can fix
the call without reading the source.
"""

from __future__ import annotations

import difflib
from typing import Any


class WbcError(Exception):
    """Base class of every error raised on purpose by wbc."""


class InvalidParameterError(WbcError, ValueError):
    """A parameter is out of its valid range, non-finite or of the wrong type."""


class ShapeError(InvalidParameterError):
    """An array has the wrong shape."""


class UnsupportedModelError(InvalidParameterError):
    """A task does not hold on this robot model (e.g. a planar-only task on a robot
    that turns out of its plane); the message says what to use instead."""


class UnknownNameError(WbcError, KeyError):
    """A name (solver, backend, task type, frame...) is not registered.

    Attributes:
        name: the name that was asked for.
        available: the valid names.
    """

    def __init__(self, kind: str, name: str, available: list[str] | tuple[str, ...]):
        self.kind, self.name, self.available = kind, name, sorted(available)
        close = difflib.get_close_matches(str(name), self.available, n=3, cutoff=0.6)
        hint = f" (did you mean {', '.join(map(repr, close))}?)" if close else ""
        super().__init__(
            f"unknown {kind} {name!r}{hint}; available: {', '.join(self.available)}"
        )

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0])


class SingularStackError(WbcError):
    """A task stack cannot be inverted (non-square or rank deficient)."""


class NoSolutionFound(WbcError):
    """A QP was infeasible or its solver failed.

    Attributes:
        problem: the problem that failed (matrices and bounds), for inspection.
        status: the backend's status string.
    """

    def __init__(self, message: str, problem: Any = None, status: str = "unknown", x: Any = None):
        super().__init__(message)
        self.problem, self.status, self.x = problem, status, x


class InfeasibleLevelError(NoSolutionFound):
    """A level of `hqp` (or the one QP of `wqp`) has no solution: the message names the
    level and its tasks, the rows violated at the closest point the backend found, and
    the other QP backends to try.

    Attributes:
        level: the level's index (0 = highest priority); tasks: its task names.
        violated: (row label, violation) pairs, largest first, at the x that meets the
            equalities (dynamics, contacts, the locks of the levels above) and violates
            the constraint rows least in sum; rows as "name[contact: row j]".
        backends: the other backend names; x: that point (None if the equalities are
            inconsistent).
    """

    def __init__(
        self, message: str, problem: Any = None, status: str = "unknown", level: int = 0,
        tasks: Any = (), violated: Any = (), backends: Any = (), x: Any = None,
    ):  # fmt: skip
        super().__init__(message, problem, status, x)
        self.level, self.tasks = level, list(tasks)
        self.violated, self.backends = list(violated), list(backends)


class IKError(WbcError):
    """Inverse kinematics did not reach its target."""


class SimulationError(WbcError):
    """A simulation cannot be set up (inconsistent initial state, bad settings)."""


class MissingExtraError(WbcError, ImportError):
    """An optional dependency is not installed; the message names the pip extra."""


class ConstraintIgnoredWarning(UserWarning):
    """A solver was given constraints it cannot enforce (`fl`, `nullspace`): it solves
    without them, and `Solution.violation` reports how far they are violated."""
