"""Bad input, fuzzed: every public surface either works with finite results or raises a
`WbcError` (never a stray ValueError/TypeError/OverflowError, a NaN torque or a hang).

Each test draws junk with hypothesis (wrong types and shapes, NaN/inf, numbers too large
for a float, junk names, nesting) for one surface. The example counts keep the whole file
to seconds; a long run (its command and figures are in docs/testing.md) raises them with
``WBC_FUZZ_EXAMPLES``.
"""

from __future__ import annotations

import inspect
import os
import warnings
from dataclasses import fields

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import wbc.tasks  # noqa: F401  (registers the paper's task types)
from wbc.constraints import _TYPES as CONSTRAINT_TYPES
from wbc.exceptions import WbcError
from wbc.model import Contact, RobotModel
from wbc.sim.biped import FRAMES, build_model
from wbc.sim.slip import SlipParams
from wbc.solvers import available_solvers, get_solver
from wbc.stack import _TYPES as TASK_TYPES
from wbc.stack import Stack
from wbc.tasks.walking import WalkingParams

EXAMPLES = int(os.environ.get("WBC_FUZZ_EXAMPLES", "150"))
FUZZ = settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

NAMES = ["swing_foot", "stance_foot", "hip", "bogus", "", "com", "proxqp", "osqp", "x"]
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.complex_numbers(max_magnitude=1e3),
    st.sampled_from(NAMES),
    st.text(max_size=4),
    st.binary(max_size=2),
)
vectors = st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=7),
    st.lists(st.integers(min_value=-3, max_value=5), max_size=4),
    st.lists(st.sampled_from(NAMES), max_size=3),
    st.builds(np.full, st.integers(0, 6), st.floats(allow_nan=True, allow_infinity=True)),
)
junk = st.recursive(
    st.one_of(scalars, vectors),
    lambda inner: st.one_of(
        st.lists(inner, max_size=3), st.dictionaries(st.sampled_from(NAMES), inner, max_size=2)
    ),
    max_leaves=6,
)

ROBOT = RobotModel(
    build_model(),
    frames=FRAMES,
    contacts=[Contact("swing_foot", axes=(0, 2), mu=1.0)],
    base_contact=Contact("stance_foot", axes=(0, 2), mu=1.0),
)
Q = np.array([1.4, 0.4, 2.9, -0.4, -0.23])
STATE = ROBOT.update(Q, np.zeros(5))
CONTACT_STATE = ROBOT.update(Q, np.zeros(5), contacts=("swing_foot",))


def _arguments(cls: type) -> list[str]:
    params = list(inspect.signature(cls.__init__).parameters.values())[1:]
    return [p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]


@st.composite
def specs(draw: st.DrawFn, registry) -> dict:
    """A registered type with a few of its constructor arguments set to junk."""
    type_name = draw(st.sampled_from(registry.names()))
    args = _arguments(registry.get(type_name))
    chosen = draw(st.lists(st.sampled_from(args), max_size=3, unique=True)) if args else []
    return {"type": type_name, **{a: draw(junk) for a in chosen}}


def works_or_wbc_error(call):
    """Run `call`; a non-WbcError exception fails the test. Returns the result or None."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # overflow warnings are fine, untyped errors not
        try:
            return call()
        except WbcError:
            return None


@FUZZ
@given(spec=specs(TASK_TYPES))
def test_task_constructors(spec: dict) -> None:
    """A task built from junk either refuses it or linearizes at a state (no stray error
    deferred to the first tick)."""
    task = works_or_wbc_error(lambda: TASK_TYPES.build(spec))
    if task is not None:
        works_or_wbc_error(lambda: task.compute(STATE))


@FUZZ
@given(spec=specs(CONSTRAINT_TYPES))
def test_constraint_constructors(spec: dict) -> None:
    """A constraint built from junk either refuses it or gives its rows at a state with
    a contact."""
    constraint = works_or_wbc_error(lambda: CONSTRAINT_TYPES.build(spec))
    if constraint is not None:
        works_or_wbc_error(lambda: constraint.rows(CONTACT_STATE))


@FUZZ
@given(
    task=specs(TASK_TYPES),
    constraint=specs(CONSTRAINT_TYPES),
    extra=st.dictionaries(st.sampled_from(["level", "weight", "projected"]), junk, max_size=2),
    whole=st.one_of(st.none(), junk),
)
def test_stack_from_dict(task: dict, constraint: dict, extra: dict, whole) -> None:
    config = {"tasks": [{**task, **extra}], "constraints": [constraint]}
    works_or_wbc_error(lambda: Stack.from_dict(config if whole is None else whole))


@FUZZ
@given(
    q=st.one_of(st.just(Q), junk),
    v=st.one_of(st.just(np.zeros(5)), junk),
    contacts=st.one_of(st.just(()), st.just(("swing_foot",)), junk),
    t=st.one_of(st.just(0.0), junk),
)
def test_model_update(q, v, contacts, t) -> None:
    state = works_or_wbc_error(lambda: ROBOT.update(q, v, contacts=contacts, t=t))
    if state is not None:
        assert np.isfinite(state.M).all() and np.isfinite(state.h).all()


OPTIONS = ["backend", "max_iter", "distribution", "warm_start", "regularization", "eps_abs"]


@FUZZ
@given(
    name=st.sampled_from([*available_solvers(), "lqr"]),
    options=st.dictionaries(st.sampled_from([*OPTIONS, "bogus"]), junk, max_size=2),
)
def test_get_solver(name: str, options: dict) -> None:
    works_or_wbc_error(lambda: get_solver(name, **options))


@FUZZ
@given(
    cls=st.sampled_from([SlipParams, WalkingParams]),
    data=st.data(),
)
def test_parameter_dataclasses(cls: type, data: st.DataObject) -> None:
    names = [f.name for f in fields(cls)]
    chosen = data.draw(st.lists(st.sampled_from(names), min_size=1, max_size=2, unique=True))
    values = {n: data.draw(junk) for n in chosen}
    works_or_wbc_error(lambda: cls(**values))


@pytest.mark.parametrize("solver", available_solvers())
@FUZZ
@given(scale=st.sampled_from([1e150, 1e200, 1e300, 1e308]), sign=st.sampled_from([1.0, -1.0]))
def test_no_solver_returns_a_non_finite_torque(solver: str, scale: float, sign: float) -> None:
    """A finite but huge target overflows the PD law: a typed error, never NaN torques."""
    from wbc.tasks.generic import ComTask, PostureTask

    com = ComTask(axes=(0, 2), target=[sign * scale, scale], kp=100.0, kd=20.0,
                  force_kp=1e3, force_kd=100.0)  # fmt: skip
    posture = PostureTask(target=Q, kp=10.0, kd=5.0, force_kp=50.0, force_kd=10.0)
    stack = Stack().add(com, level=0).add(posture, level=1)
    sol = works_or_wbc_error(lambda: get_solver(solver).solve(stack, ROBOT.update(Q, Q * 0)))
    if sol is not None:
        assert np.isfinite(sol.tau).all()


# ------------------------------------------------------------------ the wbc command


class _ReachedTheJob(Exception):
    """Raised by the stand-ins of the jobs: the arguments passed every check."""


def _stand_in(*_args, **_kwargs):
    raise _ReachedTheJob


#: the first heavy call of each command, replaced so that valid junk does not run a job
_JOBS = (
    "wbc.apps.walk.walk",
    "wbc.sim.slip_poincare.find_fixed_points",
    "wbc.sim.slip_poincare.gait_map",
    "wbc.apps.bench.biped_scenario",
    "wbc.apps.live.LiveSession",
    "wbc.apps.reproduce.reproduce",
    "wbc.apps.robustness.study",
    "wbc.apps.robustness.soak",
)


def _value_options() -> list[tuple[str, str, object]]:
    """(command, option, nargs) of every option of every command that takes a value."""
    from wbc.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    return [
        (name, action.option_strings[-1], action.nargs)
        for name, p in sub.choices.items()
        for action in p._actions
        if action.option_strings and action.nargs != 0 and action.dest != "help"
    ]


TEXTS = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "1e308", "-1", "0", "1.5", "3", "1e400", "abc", "",
                     "fl", "wqp", "hip", "/dev/null/x", "999.1.1.1", "-0.1", "push"]),
    st.text(max_size=5),
)  # fmt: skip


CLI_FUZZ = settings(  # each example builds the whole parser: a third of the examples
    max_examples=max(EXAMPLES // 3, 20), deadline=None, suppress_health_check=list(HealthCheck)
)


@CLI_FUZZ
@given(option=st.sampled_from(_value_options()), values=st.lists(TEXTS, min_size=1, max_size=3))
def test_the_wbc_command(option, values) -> None:
    """Any value of any option: a one-line error with status 2, or it reaches the job."""
    import contextlib
    import io
    from unittest import mock

    from wbc.cli import main

    command, flag, nargs = option
    argv = [command, flag, *(values if nargs in ("+", "*") else values[:1])]
    err = io.StringIO()
    with contextlib.ExitStack() as stack:
        for target in _JOBS:
            stack.enter_context(mock.patch(target, _stand_in))
        stack.enter_context(contextlib.redirect_stderr(err))
        stack.enter_context(contextlib.redirect_stdout(io.StringIO()))
        try:
            status = main(argv)
        except _ReachedTheJob:
            return
    assert status == 2, (argv, status, err.getvalue())
    lines = err.getvalue().strip().splitlines()
    # the subcommand reports its own options; the top parser what it cannot place (a
    # value like "-inf" reads as an unknown option)
    assert len(lines) == 1, (argv, lines)
    assert lines[0].startswith((f"wbc {command}: error: ", "wbc: error: ")), (argv, lines)
