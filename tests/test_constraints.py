"""Tests of wbc.constraints: rows of every type, the cached plan, validation."""

from __future__ import annotations

import numpy as np
import pytest

from wbc.apps.bench import biped_scenario
from wbc.constraints import (
    ConstraintRows,
    CopLimit,
    FrictionCone,
    NormalForce,
    TorqueLimit,
    build_constraint,
    constraint_types,
    stack_rows,
    violation,
)
from wbc.exceptions import InvalidParameterError, UnknownNameError
from wbc.model import Contact, RobotModel
from wbc.sim import biped

SC = biped_scenario()
RNG = np.random.default_rng(5)
ALL = [TorqueLimit(300.0, -200.0), NormalForce(20.0), FrictionCone(0.5), CopLimit(0.2, joint=0)]


def states():
    for phase in ("single", "double"):
        for i in (0, 17, 33):
            yield SC.robot.update(*SC.states[phase][i])


def random_x(state) -> np.ndarray:
    """A dynamically consistent x = [qdd; tau; lambda]."""
    qdd = RNG.uniform(-5, 5, state.nv)
    lam = RNG.uniform(-200, 600, state.nk)
    return np.concatenate((qdd, state.M @ qdd + state.h - state.Jc.T @ lam, lam))


@pytest.mark.parametrize("state", list(states()), ids=lambda s: f"k={s.nk}")
def test_rows_mean_what_they_say(state) -> None:
    x = random_x(state)
    tau = x[state.nv : state.nv + state.na]
    forces = state.contact_forces(x)
    A, lo, hi = TorqueLimit(300.0, -200.0).rows(state)
    np.testing.assert_allclose(A @ x, tau)
    assert lo.tolist() == [-200.0] * 5 and hi.tolist() == [300.0] * 5
    A, lo, hi = NormalForce(20.0).rows(state)
    assert A.shape[0] == len(forces)  # one row per contact, base included
    np.testing.assert_allclose(A @ x - lo, [f[1] - 20.0 for f in forces.values()])
    A, lo, hi = FrictionCone(0.5).rows(state)
    expected = [r for f in forces.values() for r in (f[0] - 0.5 * f[1], -f[0] - 0.5 * f[1])]
    np.testing.assert_allclose(A @ x - hi, expected, atol=1e-9)
    A, lo, hi = CopLimit(0.2, joint=0).rows(state)
    fn = forces["stance_foot"][1]
    np.testing.assert_allclose((A @ x)[0] - hi[0], tau[0] - 0.1 * fn, atol=1e-9)
    np.testing.assert_allclose((A @ x)[1] - lo[1], tau[0] + 0.1 * fn, atol=1e-9)


def _sorted_rows(rows) -> np.ndarray:
    A, lo, hi = rows
    M = np.column_stack((A, lo, hi))
    return M[np.lexsort(M.T[::-1])]


def test_cached_plan_equals_plain_rows() -> None:
    """ConstraintRows (built once per contact set) gives the rows of stack_rows at every
    state (in its own order)."""
    cr = ConstraintRows()
    for state in list(states()) * 2:
        got, want = _sorted_rows(cr(ALL, state)), _sorted_rows(stack_rows(ALL, state))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_contact_selection() -> None:
    single, double = (SC.robot.update(*SC.states[p][0]) for p in ("single", "double"))
    only_swing = FrictionCone(0.5, contacts="swing_foot")
    assert only_swing.rows(single)[0].shape[0] == 0  # not active: no force, no rows
    assert only_swing.rows(double)[0].shape[0] == 2
    with pytest.raises(UnknownNameError, match="stance_foot"):
        FrictionCone(contacts=("hand",)).rows(double)
    free = RobotModel(biped.build_model())
    with pytest.raises(InvalidParameterError, match="base contact"):
        CopLimit(0.2).rows(free.update(biped.STANDING, np.zeros(5)))


def test_three_dimensional_pyramid() -> None:
    robot = RobotModel(biped.build_model(), contacts=[Contact("swing_foot", mu=0.8)])
    state = robot.update(biped.STANDING, np.zeros(5), ("swing_foot",))
    A, _, hi = FrictionCone().rows(state)
    assert A.shape == (4, state.nx) and hi.tolist() == [0.0] * 4
    f = np.array([1.0, -2.0, 10.0])
    x = np.concatenate((np.zeros(10), f))
    mu = 0.8 / np.sqrt(2.0)
    np.testing.assert_allclose(A @ x, [1 - mu * 10, -1 - mu * 10, -2 - mu * 10, 2 - mu * 10])


def test_violation() -> None:
    rows = (np.eye(2), np.array([0.0, -np.inf]), np.array([1.0, 1.0]))
    assert violation(rows, np.array([0.5, 0.5])) == 0.0
    assert violation(rows, np.array([-0.25, 3.0])) == pytest.approx(2.0)
    assert violation((np.zeros((0, 2)), np.zeros(0), np.zeros(0)), np.ones(2)) == 0.0


def test_validation_and_immutability() -> None:
    with pytest.raises(InvalidParameterError, match="lower <= upper"):
        TorqueLimit(upper=1.0, lower=2.0)
    with pytest.raises(InvalidParameterError, match="lower <= upper"):
        TorqueLimit(upper=[1.0, 2.0], lower=[0.0, 0.0, 0.0])
    with pytest.raises(InvalidParameterError, match="4 entries"):
        TorqueLimit(upper=[1.0] * 4).rows(SC.robot.update(*SC.states["single"][0]))
    with pytest.raises(InvalidParameterError, match="min_force"):
        NormalForce(-1.0)
    with pytest.raises(InvalidParameterError, match="joint"):
        CopLimit(0.2, joint=-1)
    with pytest.raises(InvalidParameterError, match="foot_length"):
        CopLimit(0.0)
    limit = TorqueLimit(10.0)
    with pytest.raises(InvalidParameterError, match="immutable"):
        limit.upper = np.array([20.0])


def test_registry() -> None:
    assert constraint_types() == [
        "cop_limit", "friction_cone", "joint_limits", "normal_force", "torque_limit"
    ]
    c = build_constraint({"type": "cop_limit", "foot_length": 0.2, "joint": 0, "name": "cop"})
    assert isinstance(c, CopLimit) and c.name == "cop"


# ---------------------------------------------------------------- mutation-testing pass
# (docs/testing.md, "Mutation testing": each test names the mutants it kills)


def test_cop_limit_on_a_named_contact_and_joint() -> None:
    """Kills in CopLimit: the named contact dropped (-> the base contact), the parent's
    _applies_to called without the state, the joint column nv - joint, `joint > na`, and
    a non-integer joint accepted (`... and not isinstance(joint, int) ...`)."""
    single, double = (SC.robot.update(*SC.states[p][3]) for p in ("single", "double"))
    cop = CopLimit(0.2, joint=3, contact="swing_foot")
    assert cop.contacts == ("swing_foot",)
    assert cop.rows(single)[0].shape[0] == 0  # the swing foot is not in contact
    A, lo, hi = cop.rows(double)
    x = random_x(double)
    f_n = x[-1]  # the swing foot's normal force (its lambda is the last block)
    np.testing.assert_allclose(A @ x, [x[double.nv + 3] - 0.1 * f_n, x[double.nv + 3] + 0.1 * f_n])
    assert lo.tolist() == [-np.inf, 0.0] and hi.tolist() == [0.0, np.inf]
    with pytest.raises(InvalidParameterError, match="out of range"):
        CopLimit(0.2, joint=5).rows(single)  # na = 5 torques: indices 0..4
    with pytest.raises(InvalidParameterError, match="joint"):
        CopLimit(0.2, joint=1.5)


def test_names_reprs_and_rows_without_constraints() -> None:
    """Kills: FrictionCone dropping its name; Constraint.__repr__ and Solver.__repr__
    naming another type; stack_rows([]) with nx = None."""
    from wbc.solvers import get_solver

    state = SC.robot.update(*SC.states["double"][0])
    assert FrictionCone(0.5, name="cone").name == "cone"
    assert repr(NormalForce(name="n")) == "NormalForce(name='n')"
    assert repr(get_solver("fl")) == "FeedbackLinearization()"
    A, lo, hi = stack_rows([], state)
    assert A.shape == (0, state.nx) and lo.shape == hi.shape == (0,)


def test_bounds_and_defaults_of_the_limit_constraints() -> None:
    """Kills in TorqueLimit, NormalForce and _bounds: the default bound (inf) replaced,
    lower == upper refused (`>=`), NaN / empty / 2-D / text bounds accepted or escaping
    untyped (`and` for `or`, np.any(None), np.asarray without dtype=float, a = None), the
    names and the contacts dropped, and the default min_force."""
    state = SC.robot.update(*SC.states["double"][0])
    A, lo, hi = TorqueLimit().rows(state)  # no limits: rows that hold for any torque
    assert np.all(np.isinf(lo)) and np.all(np.isinf(hi)) and A.shape[0] == 5
    fixed = TorqueLimit(upper=2.0, lower=2.0)  # lower == upper: a fixed torque
    assert fixed.rows(state)[1].tolist() == [2.0] * 5
    for bad in (float("nan"), [], [[1.0, 2.0]], "5", [1.0, "x"]):
        with pytest.raises(InvalidParameterError, match="upper must be"):
            TorqueLimit(upper=bad)
    assert TorqueLimit(1.0, name="lim").name == "lim"
    assert NormalForce().min_force == 0.0
    only = NormalForce(3.0, contacts="swing_foot", name="n")
    assert (only.name, only.contacts) == ("n", ("swing_foot",))
    assert only.rows(state)[0].shape[0] == 1  # the swing foot only, not the base


def test_custom_constraint_rows_pass_through_the_cached_plan() -> None:
    """A constraint with `rows` only (no `affine`) is evaluated every tick, beside the
    cached ones, in the QP too. Kills the generic path of _Plan (blocks None / the
    `is None` test / appending None / `break` / _concat of the generic rows)."""
    from wbc.constraints import Constraint
    from wbc.solvers import get_solver

    class FirstTorqueBelow(Constraint):
        type_name = "first_torque_below"

        def __init__(self, limit: float) -> None:
            super().__init__()
            self.limit = limit

        def rows(self, state):
            A = np.zeros((1, state.nx))
            A[0, state.nv] = 1.0
            return A, np.array([-np.inf]), np.array([self.limit])

    state = SC.robot.update(*SC.states["double"][5])
    custom, limit = FirstTorqueBelow(-40.0), TorqueLimit(300.0)
    for order in ([custom, limit], [limit, custom]):
        rows = ConstraintRows()(order, state)
        plain = stack_rows(order, state)
        x = random_x(state)
        assert rows[0].shape == plain[0].shape == (6, state.nx)
        assert violation(rows, x) == pytest.approx(violation(plain, x))
    stack = biped_scenario(constraints=False).stacks["double"]
    stack.constrain(custom)
    sol = get_solver("wqp").solve(stack, state)
    assert sol.tau[0] <= -40.0 + 1e-6


def test_several_generic_constraints_and_one_without_rows_in_the_qp() -> None:
    """Two constraints with `rows` only, one binding at its upper bound, one at its lower
    bound, and one that has no row at this state: the QP holds both limits; without the
    empty one it gives the same x."""
    from wbc.constraints import Constraint
    from wbc.solvers import get_solver

    class TorqueBounds(Constraint):
        type_name = "torque_bounds"

        def __init__(self, name: str, joint: int, lo: float, hi: float, rows: int = 1) -> None:
            super().__init__(name)
            self.joint, self.lo, self.hi, self.n = joint, lo, hi, rows

        def rows(self, state):
            A = np.zeros((self.n, state.nx))
            A[:, state.nv + self.joint] = 1.0
            return A, np.full(self.n, self.lo), np.full(self.n, self.hi)

    state = SC.robot.update(*SC.states["double"][5])
    free = get_solver("wqp").solve(biped_scenario(constraints=False).stacks["double"], state)
    a = TorqueBounds("a", 0, -np.inf, free.tau[0] - 5.0)  # binds at hi
    b = TorqueBounds("b", 2, free.tau[2] + 5.0, np.inf)  # binds at lo
    sols = []
    for extra in ([], [TorqueBounds("none", 1, -np.inf, 0.0, rows=0)]):
        stack = biped_scenario(constraints=False).stacks["double"]
        for c in (a, b, *extra):
            stack.constrain(c)
        sols.append(get_solver("wqp").solve(stack, state))
    for sol in sols:
        assert sol.tau[0] == pytest.approx(free.tau[0] - 5.0, abs=1e-6)
        assert sol.tau[2] == pytest.approx(free.tau[2] + 5.0, abs=1e-6)
    np.testing.assert_allclose(sols[1].x, sols[0].x, rtol=0, atol=1e-12 * np.abs(sols[0].x).max())
    only_empty = biped_scenario(constraints=False).stacks["double"]
    only_empty.constrain(TorqueBounds("none", 1, -np.inf, 0.0, rows=0))
    sol = get_solver("wqp").solve(only_empty, state)
    np.testing.assert_allclose(sol.x, free.x, rtol=0, atol=1e-12 * np.abs(free.x).max())
    # the cached plan of a list of generic constraints only (fl's and nullspace's rows)
    rows, plain = ConstraintRows()([a, b], state), stack_rows([a, b], state)
    for got, ref in zip(rows, plain, strict=True):
        np.testing.assert_array_equal(got, ref)
