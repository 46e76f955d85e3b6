"""Tests of the solvers: registry, fl, nullspace, wqp, hqp, backends, constraints, failures."""

from __future__ import annotations

import itertools
import warnings
from pathlib import Path

import numpy as np
import pytest
import qpsolvers
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from wbc.apps.bench import biped_scenario
from wbc.constraints import CopLimit, FrictionCone, JointLimits, NormalForce, TorqueLimit
from wbc.exceptions import (
    ConstraintIgnoredWarning,
    IKError,
    InvalidParameterError,
    NoSolutionFound,
    SingularStackError,
    UnknownNameError,
)
from wbc.reduced import contact_dynamics, distribute_torques, projector
from wbc.sim.biped import Biped
from wbc.solvers import available_backends, available_solvers, get_solver, solve
from wbc.solvers import qp_formulation as qf
from wbc.solvers.base import Solver, register_solver, torque_norm
from wbc.solvers.wqp import ProxqpBackend, QpProblem
from wbc.stack import Stack
from wbc.tasks.generic import ComTask, FrameTask, OrientationTask, PostureTask, TorqueTask

SC = biped_scenario(constraints=False)
ROBOT = SC.robot
#: tight QP settings for the equivalence tests: the default regularization (1e-10)
#: biases a square stack by ~1e-6 of its scale (see wbc.solvers.wqp)
EXACT = {"regularization": 1e-12, "default_rho": 1e-14, "eps_abs": 1e-11}
W_TORQUE = (10.0, 1.0, 1.0, 1.0, 1.0)


def state_at(phase: str, i: int):
    SC.set_targets(phase, i)
    return ROBOT.update(*SC.states[phase][i])


def close(a, b, atol: float = 1e-6) -> None:
    np.testing.assert_allclose(a.tau, b.tau, atol=atol)
    np.testing.assert_allclose(a.qdd, b.qdd, atol=atol)
    assert a.forces.keys() == b.forces.keys()
    for k in a.forces:
        np.testing.assert_allclose(a.forces[k], b.forces[k], atol=atol)


def double_stack(torque: bool) -> Stack:
    """CoM (x, z) + trunk angle: 3 rows, with the 2 contact rows a square stack."""
    stack = Stack()
    for t in SC.stacks["double"].tasks:
        if t.name != "torque":
            stack.add(t, level=0 if t.name == "com" else 1)
    if torque:
        stack.add(TorqueTask("torque", weights=W_TORQUE), level=2, weight=1e-4)
    return stack


# ---------------------------------------------------------------- registry


def test_registry_and_unknown_names() -> None:
    assert available_solvers() == ["fl", "nullspace", "wqp", "hqp"]  # registration order
    with pytest.raises(UnknownNameError) as err:
        get_solver("lqr")
    assert err.value.available == ["fl", "hqp", "nullspace", "wqp"]
    assert "fl, hqp, nullspace, wqp" in str(err.value)
    with pytest.raises(InvalidParameterError, match="already registered"):
        register_solver("fl")(type("Other", (Solver,), {"_solve": lambda self, s, x: None}))
    with pytest.raises(UnknownNameError, match="proxqp") as err:
        get_solver("wqp", backend="gurobi")
    assert set(err.value.available) == set(available_backends())
    with pytest.raises(UnknownNameError, match="eps_abs"):
        get_solver("hqp", eps_absolute=1e-3)
    assert {"proxqp", "osqp", "daqp", "qpsolvers:proxqp"} <= set(available_backends())


def test_warm_start_defaults_and_cold_hqp_equals_warm() -> None:
    """wqp warm-starts ProxQP, hqp does not by default (see HierarchicalQP); both
    settings give the same solution."""
    assert get_solver("wqp").backend.warm_start is True
    assert get_solver("hqp").backend.warm_start is False
    assert get_solver("hqp", backend="daqp").backend.name == "daqp"  # no ProxQP option
    sc = biped_scenario()
    cold, warm = get_solver("hqp"), get_solver("hqp", warm_start=True)
    for q, v, contacts in sc.states["double"][:5]:
        state = sc.robot.update(q, v, contacts)
        a, b = cold.solve(sc.stacks["double"], state), warm.solve(sc.stacks["double"], state)
        np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-6)  # ~1e-7 measured


def test_solve_shares_one_solver_per_options() -> None:
    s = state_at("single", 0)
    a = solve(SC.stacks["single"], s, solver="wqp")
    b = solve(SC.stacks["single"], s, "wqp")
    assert a.solver == "wqp" and a.status == "solved"
    np.testing.assert_allclose(a.tau, b.tau, atol=1e-9)


# ---------------------------------------------------------------- fl


@pytest.mark.parametrize("phase", ["single", "double"])
def test_fl_meets_a_square_stack(phase: str) -> None:
    stack = SC.stacks["single"] if phase == "single" else double_stack(torque=False)
    s = state_at(phase, 4)
    sol = get_solver("fl").solve(stack, s)
    for r in sol.residuals.values():
        np.testing.assert_allclose(r, 0.0, atol=1e-9)
    np.testing.assert_allclose(s.M @ sol.qdd + s.h, sol.tau + s.Jc.T @ sol.x[10:], atol=1e-9)
    assert sol.iterations == 0 and sol.solve_time > 0
    assert set(sol.forces) == ({"swing_foot", "stance_foot"} if s.nk else {"stance_foot"})


def test_fl_distributes_with_the_torque_task() -> None:
    s = state_at("double", 9)
    sol = get_solver("fl").solve(double_stack(torque=True), s)
    r = s.M @ sol.qdd + s.h
    tau, lam = distribute_torques(s, r, np.diag(W_TORQUE), np.zeros(5))
    np.testing.assert_allclose(sol.tau, tau, atol=1e-9)
    np.testing.assert_allclose(sol.forces["swing_foot"], lam, atol=1e-8)
    plain = get_solver("fl").solve(double_stack(torque=False), s)  # W = I
    np.testing.assert_allclose(plain.qdd, sol.qdd, atol=1e-10)
    assert np.abs(plain.tau - sol.tau).max() > 1e-3  # the distribution did change


def test_fl_rejects_non_square_and_singular_stacks() -> None:
    s = state_at("single", 0)
    short = Stack().add(ComTask("com", axes=(0, 2), kp=1.0))
    with pytest.raises(SingularStackError, match=r"com \(2\) = 2 rows for nv = 5"):
        get_solver("fl").solve(short, s)
    twice = Stack().add(ComTask("a", axes=(0, 2))).add(ComTask("b", axes=(0, 2)))
    twice.add(OrientationTask("t", frame="hip"))
    with pytest.raises(SingularStackError, match="rank 3 < 5"):
        get_solver("fl").solve(twice, s)
    ds = state_at("double", 0)
    with pytest.raises(SingularStackError, match="contacts"):
        get_solver("fl").solve(SC.stacks["single"], ds)


# ---------------------------------------------------------------- QP equivalences


@pytest.mark.parametrize("i", [0, 13, 26, 39])
@pytest.mark.parametrize("phase", ["single", "double"])
def test_wqp_equals_fl_without_active_inequalities(phase: str, i: int) -> None:
    stack = SC.stacks["single"] if phase == "single" else double_stack(torque=False)
    s = state_at(phase, i)
    close(get_solver("wqp", **EXACT).solve(stack, s), get_solver("fl").solve(stack, s))


@pytest.mark.parametrize("i", [0, 21, 42])
def test_hqp_equals_fl_with_the_torque_distribution(i: int) -> None:
    """[tasks] > [torque task]: the lexicographic QP is exactly fl + eq. (27) with W."""
    stack = double_stack(torque=True)
    s = state_at("double", i)
    close(get_solver("hqp", **EXACT).solve(stack, s), get_solver("fl").solve(stack, s))
    # the flattened wqp trades the torque task against the others: close, not equal
    w = get_solver("wqp", **EXACT).solve(stack, s)
    assert 0 < np.abs(w.tau - get_solver("fl").solve(stack, s).tau).max() < 10.0


@pytest.mark.parametrize("phase", ["single", "double"])
def test_one_level_hqp_equals_wqp(phase: str) -> None:
    bench = biped_scenario()  # with constraints
    one = Stack(bench.stacks[phase].constraints)
    for t in bench.stacks[phase].tasks:
        one.add(t, level=0)
    for i in (0, 25):
        bench.set_targets(phase, i)
        s = bench.robot.update(*bench.states[phase][i])
        close(get_solver("hqp").solve(one, s), get_solver("wqp").solve(one, s), atol=1e-9)


# ---------------------------------------------------------------- nullspace

ANGLES = st.lists(st.floats(-0.4, 0.4), min_size=5, max_size=5)
RATES = st.lists(st.floats(-2.0, 2.0), min_size=5, max_size=5)


def random_state(dq, v, double: bool):
    q = np.array([1.45, 0.25, 2.75, -0.6, -0.15]) + np.array(dq)
    v = np.array(v)
    if not double:
        return ROBOT.update(q, v)
    q[:2] = [1.2, 0.35] + 0.3 * q[:2] - 0.3 * np.array([1.45, 0.25])
    try:
        q = Biped().front_leg_ik(q, np.array([0.3 + 0.2 * dq[2], 0.0]))
    except IKError:
        assume(False)
    s = ROBOT.update(q, np.zeros(5), ("swing_foot",))
    G = np.linalg.svd(s.Jc)[2][2:].T
    return ROBOT.update(q, G @ (G.T @ v), ("swing_foot",))


def three_levels(double: bool) -> list[Stack]:
    """Stacks with 1, 2, 3 levels (force gains: the Jacobian-transpose law acts)."""
    com = ComTask("com", axes=(0, 2), force_kp=3000.0, force_kd=300.0, target=(0.05, 0.95))
    trunk = OrientationTask("trunk", frame="hip", target=1.6, force_kp=500.0, force_kd=50.0)
    third = PostureTask(target=np.zeros(5), force_kp=(20.0,) * 5)
    if not double:
        third = FrameTask("foot", frame="swing_foot", axes=(0, 2), target=(0.2, 0.1), force_kp=300)
    stacks = [Stack().add(com), Stack().add(com).add(trunk, level=1)]
    stacks.append(Stack().add(com).add(trunk, level=1).add(third, level=2))
    return stacks


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(ANGLES, RATES, st.booleans())
def test_nullspace_lower_levels_leave_higher_tasks_unchanged(dq, v, double) -> None:
    s = random_state(dq, v, double)
    sols = [get_solver("nullspace").solve(stack, s) for stack in three_levels(double)]
    J_com, J_trunk = s.J_com[[0, 2]], s.frame("hip").J[4:5]
    for a, b in itertools.pairwise(sols):
        np.testing.assert_allclose(J_com @ a.qdd, J_com @ b.qdd, atol=1e-8)
    np.testing.assert_allclose(J_trunk @ sols[1].qdd, J_trunk @ sols[2].qdd, atol=1e-8)
    assert np.abs(sols[0].tau - sols[2].tau).max() > 1e-6  # the lower levels did act
    for sol in sols:  # the returned qdd and forces are the forward dynamics of tau
        lam = sol.x[10:]
        np.testing.assert_allclose(s.M @ sol.qdd + s.h, sol.tau + s.Jc.T @ lam, atol=1e-8)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(ANGLES, RATES, st.booleans(), st.integers(1, 3))
def test_projector_properties(dq, v, double, rows) -> None:
    s = random_state(dq, v, double)
    Minv = contact_dynamics(s).Mc_inv
    J = np.vstack([s.J_com[[0, 2]], s.frame("hip").J[4:5]])[:rows]
    N = projector(J, Minv)
    np.testing.assert_allclose(N @ N, N, atol=1e-9)
    np.testing.assert_allclose(J @ N, 0.0, atol=1e-9)
    np.testing.assert_allclose(J @ Minv @ N.T, 0.0, atol=1e-9)
    np.testing.assert_allclose(N.T @ J.T, 0.0, atol=1e-9)  # no torque along the task forces
    np.testing.assert_allclose(Minv @ N.T, N @ Minv, atol=1e-9)


def test_nullspace_is_a_sum_of_jacobian_transpose_terms() -> None:
    """No nonlinear compensation; projected=False adds J^T f as it is (eq. (26))."""
    s = state_at("single", 7)
    com = ComTask("com", axes=(0, 2), force_kp=3000.0, gravity_compensation=True, target=(0, 1))
    foot = FrameTask("foot", frame="swing_foot", axes=(0, 2), force_kp=200.0, target=(0.3, 0.1))
    eq_c, eq_f = com.compute(s), foot.compute(s)
    one = get_solver("nullspace").solve(Stack().add(com), s)
    np.testing.assert_allclose(one.tau, eq_c.J.T @ eq_c.force_ref, atol=1e-9)
    raw = get_solver("nullspace").solve(Stack().add(com).add(foot, 1, projected=False), s)
    np.testing.assert_allclose(raw.tau, eq_c.J.T @ eq_c.force_ref + eq_f.J.T @ eq_f.force_ref)
    proj = get_solver("nullspace").solve(Stack().add(com).add(foot, 1), s)
    NT = projector(eq_c.J, s.Minv).T
    np.testing.assert_allclose(proj.tau, one.tau + NT @ eq_f.J.T @ eq_f.force_ref, atol=1e-9)


def test_nullspace_singular_levels_and_damping() -> None:
    s = state_at("single", 2)
    com = ComTask("com", axes=(0, 2), force_kp=100.0, target=(0.0, 1.0))
    again = ComTask("again", axes=(0, 2), force_kp=100.0, target=(0.0, 1.0))
    foot = FrameTask("foot", frame="swing_foot", axes=(0, 2), force_kp=10.0, target=(0, 0))
    stack = Stack().add(com).add(again).add(foot, level=1)  # level 0 is rank deficient
    with pytest.raises(SingularStackError, match="above level 1"):
        get_solver("nullspace").solve(stack, s)
    damped = get_solver("nullspace", damping=1e-3).solve(stack, s)
    assert np.all(np.isfinite(damped.tau))


def test_nullspace_double_support_uses_eq27() -> None:
    s = state_at("double", 3)
    stack = three_levels(True)[1].add(TorqueTask("torque", weights=W_TORQUE), level=5)
    sol = get_solver("nullspace").solve(stack, s)
    W, tau_d = torque_norm([(stack.task("torque").compute(s), 1.0, np.array(W_TORQUE))], 5)
    again, _ = distribute_torques(s, sol.tau, W, tau_d)
    np.testing.assert_allclose(again, sol.tau, atol=1e-9)  # already W-distributed


# ---------------------------------------------------------------- constraints


def constrained(phase: str, *constraints) -> tuple[Stack, object]:
    stack = Stack(constraints)
    for lev in SC.stacks[phase].levels:
        for t, w in zip(lev.tasks, lev.weights, strict=True):
            stack.add(t, level=lev.index, weight=w)
    return stack, state_at(phase, 11)


@pytest.mark.parametrize("name", ["wqp", "hqp"])
@pytest.mark.parametrize("phase", ["single", "double"])
def test_torque_limits_bind(name: str, phase: str) -> None:
    free, s = constrained(phase)
    need = np.abs(get_solver(name).solve(free, s).tau).max()
    limit = 0.6 * need
    stack, _ = constrained(phase, TorqueLimit(limit))
    sol = get_solver(name).solve(stack, s)
    assert np.abs(sol.tau).max() == pytest.approx(limit, abs=1e-5)  # active, and holds
    assert sol.violation < 1e-6
    assert max(np.abs(r).max() for r in sol.residuals.values()) > 1e-3  # the tasks gave way


@pytest.mark.parametrize("name", ["wqp", "hqp"])
def test_friction_cones_and_cop_bind(name: str) -> None:
    free, s = constrained("double")
    f = get_solver(name).solve(free, s).forces
    mu = 0.5 * min(abs(v[0]) / v[1] for v in f.values())  # half the ratio each foot uses
    stack, _ = constrained("double", FrictionCone(mu), NormalForce(5.0), CopLimit(0.02))
    sol = get_solver(name).solve(stack, s)
    for v in sol.forces.values():
        assert abs(v[0]) <= mu * v[1] + 1e-6 and v[1] >= 5.0 - 1e-6
    assert any(abs(v[0]) == pytest.approx(mu * v[1], abs=1e-4) for v in sol.forces.values())
    assert abs(sol.tau[0]) <= 0.01 * sol.forces["stance_foot"][1] + 1e-6
    assert sol.violation < 1e-6


@pytest.mark.parametrize("name", ["wqp", "hqp"])
@pytest.mark.parametrize("phase", ["single", "double"])
def test_infeasible_problem_raises(name: str, phase: str) -> None:
    """Torques of 1 N m cannot push the ground with 5 kN."""
    stack, s = constrained(phase, TorqueLimit(1.0), NormalForce(5000.0, contacts="stance_foot"))
    with pytest.raises(NoSolutionFound) as err:
        get_solver(name).solve(stack, s)
    assert isinstance(err.value.problem, QpProblem) and err.value.problem.H.shape[0] == s.nx
    assert err.value.status.startswith("PROXQP")


def test_hqp_accepts_a_level_the_closest_feasible_retry_solves() -> None:
    """The bench's double-support stack with its default targets: ProxQP reports a locked
    level primal infeasible (rounding), and the closest-feasible retry returns SOLVED
    with a residual ~5e-10; that answer is accepted (it once raised NoSolutionFound)."""
    sc = biped_scenario()
    stack, state = sc.stacks["double"], sc.robot.update(*sc.states["double"][0])
    sol = get_solver("hqp").solve(stack, state)
    assert sol.violation < 1e-6
    # its top level (the CoM) is met as well as under the same constraints alone
    alone = get_solver("wqp").solve(Stack(stack.constraints).add(stack.task("com")), state)
    com = next(eq for eq in sol.equations if eq.name == "com")
    com_alone = next(eq for eq in alone.equations if eq.name == "com")
    r, r_alone = (np.linalg.norm(e.residual(x.qdd)) for e, x in ((com, sol), (com_alone, alone)))
    assert r <= r_alone + 1e-6


@pytest.mark.parametrize(
    ("fixture", "scale", "agree"),  # agreement with DAQP measured: 1e-13, 7e-7 relative
    [("qp_large_solution", 5e5, 1e-12), ("qp_hqp_level_reported_infeasible", 300.0, 2e-6)],
)
def test_proxqp_last_resort_accepts_what_it_cannot_certify(fixture, scale, agree) -> None:
    """Problems of walks under 0.03 rad of angle noise that raised NoSolutionFound: a
    wqp problem with |x| ~ 8e5, where ProxQP stops at max_iter in both modes with
    residuals ~5e-9 (eps_abs = 1e-9 cannot be certified at that scale), and an hqp
    level (10 equality rows in 10 unknowns) with |x| ~ 341 that the closest-feasible
    mode reports PRIMAL_INFEASIBLE at a violation of 2.8e-6. Both are feasible: the
    last resort returns ProxQP's x, and DAQP, an active-set solver, agrees."""
    d = np.load(Path(__file__).parent / "data" / f"{fixture}.npz")
    p = QpProblem(*(d[k] for k in ("H", "g", "A", "b", "C", "l", "u")))
    x, _ = ProxqpBackend(warm_start=False).solve("fixture", p)
    fu, fl = np.isfinite(p.u), np.isfinite(p.l)
    G, h = np.vstack((p.C[fu], -p.C[fl])), np.concatenate((p.u[fu], -p.l[fl]))
    ref = qpsolvers.solve_qp(p.H, p.g, G, h, p.A, p.b, solver="daqp")
    big = np.abs(ref).max()
    assert big > scale
    np.testing.assert_allclose(x, ref, atol=agree * big)
    assert np.abs(p.A @ x - p.b).max() <= 1e-6 * big and (G @ x - h).max() <= 1e-6 * big
    with pytest.raises(NoSolutionFound, match="violates the constraints by"):
        ProxqpBackend(warm_start=False, feasibility_tol=1e-18).solve("fixture", p)


def test_infeasible_problem_raises_with_a_qpsolvers_backend() -> None:
    stack, s = constrained("single", TorqueLimit(1.0), NormalForce(5000.0, contacts="stance_foot"))
    with pytest.raises(NoSolutionFound, match="daqp") as err:
        get_solver("wqp", backend="daqp").solve(stack, s)
    assert err.value.problem.C.shape[0] == 5 + 1


def test_fl_and_nullspace_report_violations() -> None:
    stack, s = constrained("single", TorqueLimit(1.0))
    with pytest.warns(ConstraintIgnoredWarning):
        sol = get_solver("fl").solve(stack, s)
    assert sol.violation == pytest.approx(np.abs(sol.tau).max() - 1.0)


@pytest.mark.parametrize("name", ["fl", "nullspace"])
def test_fl_and_nullspace_warn_once_per_stack_that_they_ignore_constraints(name: str) -> None:
    stack, s = constrained("single", TorqueLimit(1.0), JointLimits(0.01, velocity=1.0))
    solver = get_solver(name)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(3):
            solver.solve(stack, s)
        get_solver(name).solve(stack, s)  # another solver object, the same stack
    assert [w.category for w in caught] == [ConstraintIgnoredWarning]
    message = str(caught[0].message)
    assert message.startswith(f"{name} cannot enforce constraints")
    assert "torque_limit (TorqueLimit), joint_limits (JointLimits)" in message
    assert caught[0].filename == __file__  # points at the caller of solve
    with pytest.warns(ConstraintIgnoredWarning, match="torque_limit"):  # a new list: again
        stack.constrain(NormalForce(0.0))
        solver.solve(stack, s)
    with pytest.warns(ConstraintIgnoredWarning):  # a new stack: again
        solver.solve(constrained("single", TorqueLimit(1.0))[0], s)
    other = "nullspace" if name == "fl" else "fl"
    with pytest.warns(ConstraintIgnoredWarning, match=f"^{other} cannot"):  # the other law
        get_solver(other).solve(stack, s)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        solver.solve(constrained("single")[0], s)  # no constraints, no warning
        for qp in ("wqp", "hqp"):  # they enforce them
            get_solver(qp).solve(constrained("single", TorqueLimit(300.0))[0], s)


# ---------------------------------------------------------------- backends

#: accuracy options for backends that stop early by default
OPTIONS = {
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 100000, "polish": True},
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0},
}
KNOWN = {"proxqp", "osqp", "daqp", "quadprog", "clarabel", "highs", "piqp", "qpalm"}
BACKENDS = [f"qpsolvers:{n}" for n in sorted(set(qpsolvers.available_solvers) & KNOWN)]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ["wqp", "hqp"])
def test_every_backend_agrees_with_proxqp(name: str, backend: str) -> None:
    free, s = constrained("double")
    limit = 0.6 * np.abs(get_solver(name).solve(free, s).tau).max()
    stack, _ = constrained("double", TorqueLimit(limit), FrictionCone(0.7), NormalForce(0.0))
    ref = get_solver(name).solve(stack, s)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # qpsolvers' dense-to-sparse conversion notes
        options = OPTIONS.get(backend.removeprefix("qpsolvers:"), {})
        sol = get_solver(name, backend=backend, **options).solve(stack, s)
    assert np.abs(ref.tau).max() == pytest.approx(limit, abs=1e-5)  # an active inequality
    np.testing.assert_allclose(sol.tau, ref.tau, atol=1e-3 * limit)
    np.testing.assert_allclose(sol.qdd, ref.qdd, atol=1e-3 * np.abs(ref.qdd).max())
    if backend == "qpsolvers:osqp":  # a backend that reports its count
        assert sol.iterations > 0


@pytest.mark.filterwarnings("ignore::wbc.exceptions.ConstraintIgnoredWarning")  # the QPs' stacks
@pytest.mark.parametrize("name", ["fl", "nullspace", "wqp", "hqp"])
def test_a_control_step_leaves_no_reference_cycles(name: str) -> None:
    """Refcounting alone frees a step (diagnostics read too), so a control loop can run
    with the cyclic collector off (`gc.disable()`) without growing."""
    import gc

    sc, solver = biped_scenario(n_states=4), get_solver(name)

    def steps() -> None:
        for phase in ("single", "double"):
            for i, state in enumerate(sc.states[phase]):
                sc.set_targets(phase, i)
                sol = solver.solve(sc.stacks[phase], sc.robot.update(*state))
                _ = (sol.qdd, sol.forces, sol.residuals, sol.violation, sol.equations)

    steps()  # caches (layouts, QP objects, constraint plans) fill on the first pass
    gc.collect()
    enabled = gc.isenabled()
    gc.disable()
    try:
        steps()
        assert gc.collect() == 0
    finally:
        if enabled:
            gc.enable()


# ---------------------------------------------------------------- mutation-testing pass
# (docs/testing.md, "Mutation testing": each test names the mutants it kills)


def test_solve_defaults_to_wqp_and_shares_per_name_and_options() -> None:
    """Kills in wbc.solvers.solve: the default name, a shared key that ignores the name or
    the options, a solver not kept or not reused, options dropped, and the arguments of
    the unhashable-options path."""
    import wbc.solvers as pkg

    s = state_at("single", 3)
    stack = SC.stacks["single"]
    a = solve(stack, s)
    assert a.solver == "wqp"
    shared = pkg._SHARED[("wqp", ())]
    assert solve(stack, s).solver == "wqp" and pkg._SHARED[("wqp", ())] is shared
    assert solve(stack, s, solver="fl").solver == "fl"  # not the shared wqp
    # options take part: a large regularization changes the answer
    big = {"regularization": 1e-2}
    b = solve(stack, s, **big)
    np.testing.assert_allclose(b.tau, get_solver("wqp", **big).solve(stack, s).tau, atol=1e-9)
    assert np.abs(b.tau - a.tau).max() > 1e-4
    assert pkg._SHARED[("wqp", (("regularization", 1e-2),))] is not shared
    # unhashable options: a solver of its own, with the options
    c = solve(stack, s, regularization=[1e-2, 0.0, 0.0])
    assert c.solver == "wqp"
    np.testing.assert_allclose(c.tau, b.tau, atol=1e-9)


class _NearlyTheCom(ComTask):
    """The CoM rows tilted by 1e-12: rank deficient only to rounding (LU pivots ~1e-12,
    none exactly 0, so LAPACK reports no singularity)."""

    def residual(self, state):
        e, J, bias = super().residual(state)
        return e, J + 1e-12 * np.arange(J.size).reshape(J.shape), bias


class _TenTimesTheCom(ComTask):
    def residual(self, state):
        e, J, bias = super().residual(state)
        return 10.0 * e, 10.0 * J, 10.0 * bias


def test_fl_pivot_test_is_relative_and_catches_rounding_singularity() -> None:
    """Kills in fl: `info != 0 and ...` (only exact zero pivots rejected) and
    rcond / max(pivots) instead of rcond * max(pivots); and the solver's name."""
    import scipy.linalg as sla

    s = state_at("single", 0)
    near = Stack().add(ComTask("a", axes=(0, 2))).add(_NearlyTheCom("b", axes=(0, 2)))
    near.add(OrientationTask("t", frame="hip"))
    with pytest.raises(SingularStackError, match="singular"):
        get_solver("fl").solve(near, s)
    # a regular stack: its smallest pivot over its largest decides against rcond
    stack = Stack().add(_TenTimesTheCom("com", axes=(0, 2))).add(OrientationTask("t", frame="hip"))
    stack.add(PostureTask(joints=(2, 3)))
    pivots = np.abs(np.diag(sla.lu(stack.compute(s).J)[2]))
    ratio, big = pivots.min() / pivots.max(), pivots.max()
    assert abs(np.log(big)) > 0.2  # max pivot far from 1: * and / differ
    assert get_solver("fl", rcond=0.9 * ratio).solve(stack, s).solver == "fl"
    with pytest.raises(SingularStackError):
        get_solver("fl", rcond=1.1 * ratio).solve(stack, s)


def test_solution_fields_name_status_and_summed_iterations() -> None:
    """Kills: make_solution(None, ...) / a wrong status or iterations argument in every
    solver, hqp's iteration count starting at 1 or not summed over its levels."""
    s = state_at("single", 5)
    com = ComTask("com", axes=(0, 2), kp=50.0, target=(0.1, 0.9))
    trunk = OrientationTask("trunk", frame="hip", kp=30.0, target=1.7)
    foot = FrameTask("foot", frame="swing_foot", axes=(0, 2), kp=80.0, target=(0.4, 0.3))
    stack = Stack().add(com).add(trunk, level=1).add(foot, level=2)
    for name in ("fl", "nullspace", "wqp", "hqp"):
        st = stack if name != "fl" else SC.stacks["single"]
        sol = get_solver(name).solve(st, s)
        assert (sol.solver, sol.status) == (name, "solved")
        assert isinstance(sol.iterations, int)
    fused = get_solver("hqp").solve(stack, s)  # all levels in one kernel call
    hqp = get_solver("hqp")
    seen = []
    solve_level = hqp.backend.solve

    def counting(key, problem):
        x, it = solve_level(key, problem)
        seen.append(it)
        return x, it

    hqp.backend.solve = counting
    with pytest.MonkeyPatch.context() as m:  # level by level
        m.setattr(qf.Workspace, "solve_levels", lambda ws, R, kp, kd, w, groups, *_: (
            qf.builtin_rows(ws.state.buf, R, groups)))  # fmt: skip
        sol = hqp.solve(stack, s)
    assert len(seen) == 3 and min(seen) > 0 and sol.iterations == sum(seen)
    assert fused.iterations == sol.iterations
    assert get_solver("wqp").solve(stack, s).iterations > 0


def test_hqp_without_tasks_is_the_regularized_problem() -> None:
    """A stack without tasks: one regularization-only problem, as wqp's.

    Kills: every mutant of hqp's `lev is None` branch (cost of no tasks)."""
    # (a large regularization: with eps = 1e-10 on qdd alone, ProxQP's absolute dual
    # tolerance accepts |qdd| up to ~10 as optimal for this cost)
    s, reg = state_at("double", 6), {"regularization": 1e-2}
    a, b = get_solver("hqp", **reg).solve(Stack(), s), get_solver("wqp", **reg).solve(Stack(), s)
    close(a, b, atol=1e-6)
    np.testing.assert_allclose(s.M @ a.qdd + s.h, a.tau + s.Jc.T @ a.x[10:], atol=1e-6)
    # the least-norm qdd that the contacts allow
    np.testing.assert_allclose(a.qdd, -np.linalg.pinv(s.Jc) @ s.contact_drift, atol=1e-6)


def test_hqp_locks_the_torque_tasks_of_a_higher_level() -> None:
    """A torque task on level 0 stays at its optimum while level 1 asks for more.

    Kills in hqp._lock_rows: a wrong size, block or offset of the torque rows."""
    s = state_at("single", 8)
    com = ComTask("com", axes=(0, 2), kp=50.0, target=(0.1, 0.9))
    torque = TorqueTask("torque", weights=W_TORQUE, target=(5.0, -3.0, 2.0, 1.0, -4.0))
    foot = FrameTask("foot", frame="swing_foot", axes=(0, 2), kp=80.0, target=(0.4, 0.3))
    top = Stack().add(com).add(torque)
    both = Stack().add(com).add(torque).add(foot, level=1)
    alone, sol = get_solver("hqp", **EXACT).solve(top, s), get_solver("hqp", **EXACT).solve(both, s)

    def level0_cost(x):
        return np.sum(x.residuals["com"] ** 2) + np.sum(
            np.array(W_TORQUE) * x.residuals["torque"] ** 2
        )

    assert level0_cost(sol) == pytest.approx(level0_cost(alone), rel=1e-6, abs=1e-8)
    np.testing.assert_allclose(sol.tau, alone.tau, atol=1e-5)  # the torque rows are locked
    # level 0 fixes every torque (its torque task weighs all five), so level 1 can change
    # nothing: unlocked rows would let it move the foot towards its target
    eq = foot.compute(s)
    residual = np.linalg.norm(eq.residual(sol.qdd))
    assert residual == pytest.approx(np.linalg.norm(eq.residual(alone.qdd)), rel=1e-9)
    unlocked = get_solver("wqp").solve(Stack().add(com).add(foot, weight=1e3), s)
    assert np.linalg.norm(eq.residual(unlocked.qdd)) < 0.5 * residual
    # two torque tasks on the top level: each has its own block of lock rows
    low = TorqueTask("low", weights=1.0, na=5, target=(-5.0, 3.0, 0.0, 2.0, 1.0))
    top2 = Stack().add(com).add(torque).add(low)
    both2 = Stack().add(com).add(torque).add(low).add(foot, level=1)
    alone2 = get_solver("hqp", **EXACT).solve(top2, s)
    sol2 = get_solver("hqp", **EXACT).solve(both2, s)
    np.testing.assert_allclose(sol2.tau, alone2.tau, atol=1e-5)


def test_nullspace_skips_an_empty_level() -> None:
    """A level without acceleration rows (here, only a torque task) adds nothing and
    stops nothing. Kills: `continue` -> `break` in NullspaceProjection._solve."""
    s = state_at("single", 4)
    com, trunk, foot = three_levels(False)[2].tasks
    with_gap = Stack().add(com).add(TorqueTask("torque", weights=W_TORQUE), level=1)
    with_gap.add(trunk, level=2).add(foot, level=3)
    plain = Stack().add(com).add(trunk, level=1).add(foot, level=2)
    np.testing.assert_allclose(
        get_solver("nullspace").solve(with_gap, s).tau,
        get_solver("nullspace").solve(plain, s).tau,
        atol=1e-10,
    )


def test_wqp_weights_rows_by_their_stack_weights() -> None:
    """Two CoM tasks that disagree, weights 1 and 9: the CoM acceleration is their
    weighted mean. Kills in QpFormulation.cost: weights ignored (`... or True`) or
    divided (J.T / w)."""
    s = state_at("single", 2)
    a = ComTask("a", axes=(0, 2), target_acc=(1.0, 2.0))
    b = ComTask("b", axes=(0, 2), target_acc=(-3.0, 0.5))
    stack = Stack().add(a, weight=1.0).add(b, weight=9.0)
    for name in ("wqp", "hqp"):
        sol = get_solver(name, **EXACT).solve(stack, s)
        acc = s.J_com[[0, 2]] @ sol.qdd + s.com_drift[[0, 2]]
        np.testing.assert_allclose(
            acc, (np.array([1.0, 2.0]) + 9 * np.array([-3.0, 0.5])) / 10, atol=1e-6
        )


def test_wqp_distribution_follows_the_torque_target() -> None:
    """In double support, a torque task with a target tau_d and a tiny weight: the
    distribution term (W, tau_d) picks the contact forces, so wqp gives fl's eq. (27)
    torque. Kills: distribution_cost(state, W, None) in QpFormulation.cost (tau_d = 0)."""
    s = state_at("double", 9)
    tau_d = (20.0, -10.0, 5.0, 0.0, 8.0)
    stack = double_stack(torque=False)
    stack.add(TorqueTask("torque", weights=W_TORQUE, target=tau_d), level=2, weight=1e-9)
    fl = get_solver("fl").solve(stack, s)
    wqp = get_solver("wqp", **EXACT).solve(stack, s)
    np.testing.assert_allclose(wqp.tau, fl.tau, atol=1e-3)
    zero = double_stack(torque=False)
    zero.add(TorqueTask("torque", weights=W_TORQUE), level=2, weight=1e-9)
    assert np.abs(get_solver("fl").solve(zero, s).tau - fl.tau).max() > 1.0  # tau_d matters


def test_wqp_rebuilds_its_torque_block_when_the_torque_task_changes() -> None:
    """One solver, two stacks whose torque tasks differ: each answer is a fresh solver's.
    Kills the cache test of QpFormulation.cost (`... and ...`, `c[0] is W`)."""
    s = state_at("double", 12)
    stacks = []
    for w in ((10.0, 1.0, 1.0, 1.0, 1.0), (1.0, 1.0, 1.0, 1.0, 10.0)):
        st = double_stack(torque=False)
        st.add(TorqueTask("torque", weights=w), level=2, weight=1e-2)
        stacks.append(st)
    shared = get_solver("wqp", **EXACT)
    for st in (*stacks, stacks[0]):
        close(shared.solve(st, s), get_solver("wqp", **EXACT).solve(st, s), atol=1e-7)
    assert np.abs(shared.solve(stacks[0], s).tau - shared.solve(stacks[1], s).tau).max() > 1e-3


def test_one_qp_solver_on_two_robots_with_different_actuation() -> None:
    """Same sizes, different S: the -S block of the dynamics follows the robot.
    Kills: the template cache keyed without id(S) (QpFormulation._template)."""
    import pinocchio as pin

    from wbc.model import Contact, RobotModel

    model = pin.buildSampleModelHumanoid()
    na = model.nv - 6
    feet = ("rleg_effector_body", "lleg_effector_body")
    q = pin.neutral(model)
    S1 = np.vstack((np.zeros((6, na)), np.eye(na)))
    S2 = np.vstack((np.zeros((6, na)), np.eye(na)[::-1]))  # the joints in reverse
    solver = get_solver("wqp")
    for S in (S1, S2):
        robot = RobotModel(model, frames=feet, contacts=[Contact(f) for f in feet], actuation=S)
        state = robot.update(q, np.zeros(model.nv), feet)
        stack = Stack().add(ComTask(kp=10.0, target=state.com + 0.01))
        stack.add(TorqueTask(weights=1.0, na=na), level=1, weight=1e-6)
        sol = solver.solve(stack, state)
        lam = sol.x[state.nv + na :]
        np.testing.assert_allclose(
            state.M @ sol.qdd + state.h, S @ sol.tau + state.Jc.T @ lam, atol=1e-6
        )


def test_qpsolvers_backend_keeps_a_guess_per_structure_and_rejects_infeasible() -> None:
    """Kills in QpsolversBackend.solve: one warm-start guess for every structure (a guess
    of the wrong size: ProxQP refuses it) and `not found and x is None` (OSQP returns an
    x with found=False)."""
    solver = get_solver("wqp", backend="qpsolvers:proxqp")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for phase in ("single", "double", "single", "double"):
            sol = solver.solve(SC.stacks[phase], state_at(phase, 1))
            assert sol.x.shape == (10 + (2 if phase == "double" else 0),)
        stack, s = constrained(
            "single", TorqueLimit(1.0), NormalForce(5000.0, contacts="stance_foot")
        )
        with pytest.raises(NoSolutionFound, match="osqp"):
            get_solver("wqp", backend="osqp").solve(stack, s)


def test_hqp_passes_positional_arguments_to_the_formulation() -> None:
    """Kills: HierarchicalQP dropping *args (the regularization given by position)."""
    from wbc.solvers.hqp import HierarchicalQP

    np.testing.assert_array_equal(
        HierarchicalQP("proxqp", (1e-3, 0.0, 0.0)).formulation.eps, [1e-3, 0.0, 0.0]
    )


def test_proxqp_backend_settings_and_limits() -> None:
    """Kills in ProxqpBackend.__init__: the probe of valid settings (None / dir(None) /
    names with or without "_"), setattr with its arguments changed, the type named in
    the message (getattr(None, key) ...), and the bounds of max_iter, max_iter_in."""
    from wbc.solvers.wqp import make_backend

    assert ProxqpBackend(verbose=False).settings["verbose"] is False
    with pytest.raises(UnknownNameError) as err:
        ProxqpBackend(no_such_setting=1)
    assert "eps_abs" in err.value.available
    assert not any(a.startswith("_") for a in err.value.available)
    with pytest.raises(InvalidParameterError, match="verbose must be a bool"):
        ProxqpBackend(verbose="loud")
    for key in ("max_iter", "max_iter_in"):
        assert ProxqpBackend(**{key: 1}).settings[key] == 1
        assert ProxqpBackend(**{key: 10**7}).settings[key] == 10**7
        for bad in (0, 10**7 + 1):
            with pytest.raises(InvalidParameterError, match=key):
                ProxqpBackend(**{key: bad})
    assert make_backend().name == "daqp"  # the solvers' default too
    assert get_solver("wqp").backend.name == get_solver("hqp").backend.name == "daqp"


def test_proxqp_iterations_are_summed_over_the_cold_retries() -> None:
    """The hqp level that ProxQP first reports infeasible is solved again in its
    closest-feasible mode: the iterations of both attempts count. Kills: iterations
    starting at 1, or `=` / `-=` for `+=` in ProxqpBackend.solve."""
    d = np.load(Path(__file__).parent / "data" / "qp_hqp_level_reported_infeasible.npz")
    p = QpProblem(*(d[k] for k in ("H", "g", "A", "b", "C", "l", "u")))
    backend = ProxqpBackend(warm_start=False)
    dims = (p.H.shape[0], p.A.shape[0], p.C.shape[0])
    expected = 0
    for closest in (False, True):
        qp = backend._new(p, dims, closest)
        qp.solve()
        expected += int(qp.results.info.iter)
        if backend._accepted(qp.results.info):
            break
    _, iterations = backend.solve("fixture", p)
    assert iterations == expected and iterations > 0


def test_distribution_cost_is_the_normalized_projector_term() -> None:
    """Hd = rho n / tr(W) W Jc^T (Jc W Jc^T)^-1 Jc W and g = -Hd tau_d, for a diagonal
    and a dense W alike (W normalized to mean diagonal 1); a W that leaves Jc W Jc^T
    singular falls back to W = I. Kills the scale and sign mutants of
    QpFormulation.distribution_cost and X = "" on the singular fallback."""
    from wbc.solvers.wqp import QpFormulation

    s = state_at("double", 14)
    f, rho = QpFormulation(distribution=3e-3), 3e-3
    Jc = s.Jc
    w = np.array([4.0, 1.0, 2.0, 1.0, 0.5])
    tau_d = np.array([3.0, -1.0, 2.0, 0.5, -2.0])
    for W in (w, np.diag(w)):
        Wm = np.diag(w)
        Hd, gd = f.distribution_cost(s, W, Wm @ tau_d)
        ref = rho * 5 / w.sum() * Wm @ Jc.T @ np.linalg.solve(Jc @ Wm @ Jc.T, Jc @ Wm)
        np.testing.assert_allclose(Hd, ref, atol=1e-12)
        np.testing.assert_allclose(gd, -ref @ tau_d, atol=1e-10)
    # W = diag(1, 0, 0, 0, 0): Jc W Jc^T has rank 1, so W = I and tau_d = 0
    Hd, gd = f.distribution_cost(s, np.array([1.0, 0, 0, 0, 0]), np.array([1.0, 0, 0, 0, 0]))
    H0, g0 = f.distribution_cost(s, None, None)
    np.testing.assert_allclose(Hd, H0)
    np.testing.assert_allclose(gd, g0)
    np.testing.assert_allclose(H0, rho * Jc.T @ np.linalg.solve(Jc @ Jc.T, Jc), atol=1e-12)


def test_regularization_validation_and_default_distribution() -> None:
    """Kills in _regularization: the fallback of an unconvertible value (None, np.full
    with its arguments changed), `and` for `or` (inf or a wrong length accepted), a
    negative value accepted (np.any(None)), exact fractions not converted; and the
    default rho 1e-4 of the distribution term; and Solver.solve's solve_time."""
    from fractions import Fraction

    from wbc.solvers.wqp import QpFormulation

    for bad in ("abc", (np.inf, 0.0, 0.0), (1e-10, 0.0), -1.0, (1e-10, -1.0, 0.0)):
        with pytest.raises(InvalidParameterError, match="regularization"):
            QpFormulation(regularization=bad)
    np.testing.assert_array_equal(QpFormulation(Fraction(1, 1000)).eps, [1e-3, 0.0, 0.0])
    assert QpFormulation().distribution == 1e-4
    sol = get_solver("wqp").solve(SC.stacks["single"], state_at("single", 1))
    assert 0.0 < sol.solve_time < 5.0


def test_qp_cost_torque_block_with_a_torque_regularization() -> None:
    """H's torque block is W + eps_tau I + the distribution term, for a diagonal W (one
    torque task), a dense W (two) and no torque task. Kills in QpFormulation.cost:
    W - Ht, np.diag of a dense W (`... or True`), the signs and parts of the distribution
    term added to H and g, and `=` for `+=` of that term without torque tasks."""
    from wbc.solvers.base import torque_quadratic
    from wbc.solvers.wqp import QpFormulation

    s = state_at("double", 10)
    eps_tau = 0.3
    f = QpFormulation(regularization=(1e-10, eps_tau, 0.0))
    a = TorqueTask("a", weights=W_TORQUE).compute(s)
    b = TorqueTask("b", weights=2.0, na=5, target=np.ones(5)).compute(s)
    dense = np.diag(W_TORQUE) + 2.0 * np.eye(5)
    cases = [
        ([(a, 1.0, np.array(W_TORQUE))], np.diag(W_TORQUE)),
        ([(a, 1.0, np.array(W_TORQUE)), (b, 1.0, np.full(5, 2.0))], dense),
        ([], np.zeros((5, 5))),
    ]
    for torque, W in cases:
        H, g = f.cost(s, np.zeros((0, 5)), np.zeros(0), 1.0, torque)
        Wq, Wt = torque_quadratic(torque, 5)
        Hd, gd = f.distribution_cost(s, Wq, Wt)
        np.testing.assert_allclose(H[5:10, 5:10], W + eps_tau * np.eye(5) + Hd, atol=1e-9)
        np.testing.assert_allclose(g[5:10], gd - (0.0 if Wt is None else Wt), atol=1e-9)


def test_torque_terms_follow_a_changed_torque_target() -> None:
    """A TorqueTask's equation is rebuilt when its target changes (its weights array is
    the same object): the cached W, tau_d must follow, and so must they when only the
    weights change. Kills in _per_equations: a key without id(eq) or without id(rw)."""
    s = state_at("double", 9)
    tau_d = (20.0, -10.0, 5.0, 0.0, 8.0)
    task = TorqueTask("torque", weights=W_TORQUE, target=np.zeros(5))
    stack = double_stack(torque=False).add(task, level=2)
    before = get_solver("fl").solve(stack, s).tau
    task.target = tau_d
    after = get_solver("fl").solve(stack, s).tau
    fresh = double_stack(torque=False).add(TorqueTask("t", weights=W_TORQUE, target=tau_d), 2)
    np.testing.assert_allclose(after, get_solver("fl").solve(fresh, s).tau, atol=1e-9)
    assert np.abs(after - before).max() > 1.0
    # new weights, same equation: the row weights' identity is in the key too
    task.weights = np.array([1.0, 1.0, 1.0, 1.0, 10.0])
    reweighted = get_solver("fl").solve(stack, s).tau
    task.weights = np.array(W_TORQUE)
    assert np.abs(reweighted - after).max() > 1e-3
    np.testing.assert_allclose(get_solver("fl").solve(stack, s).tau, after, atol=1e-9)


def test_nullspace_singular_level_names_the_level_and_the_rows_above() -> None:
    """The error counts the projected rows of the levels above the failing one."""
    s = state_at("single", 2)
    com = ComTask("com", axes=(0, 2), force_kp=100.0, target=(0.0, 1.0))
    again = ComTask("again", axes=(0, 2), force_kp=100.0, target=(0.0, 1.0))
    foot = FrameTask("foot", frame="swing_foot", axes=(0, 2), force_kp=10.0, target=(0, 0))
    two = Stack().add(com).add(again).add(foot, level=1)  # level 0: 4 rows of rank 2
    with pytest.raises(SingularStackError, match=r"above level 1 are singular \(4 rows\)"):
        get_solver("nullspace").solve(two, s)
    hip = OrientationTask("hip", frame="hip", force_kp=10.0)
    three = Stack().add(hip).add(com, level=1).add(again, level=1).add(foot, level=2)
    with pytest.raises(SingularStackError, match=r"above level 2 are singular \(5 rows\)"):
        get_solver("nullspace").solve(three, s)


def test_qpsolvers_backends_warm_start_from_the_last_solution_and_report_iterations() -> None:
    """The guess of a structure is the previous solution (OSQP converges in fewer
    iterations from it); a backend that reports no count (daqp through qpsolvers)
    gives 0."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        osqp = get_solver("wqp", backend="qpsolvers:osqp")
        first, again = (osqp.solve(SC.stacks["single"], state_at("single", 1)) for _ in range(2))
        assert again.iterations < first.iterations
        np.testing.assert_allclose(again.x, first.x, atol=1e-3 * np.abs(first.x).max())
        daqp = get_solver("wqp", backend="qpsolvers:daqp")
        assert daqp.solve(SC.stacks["single"], state_at("single", 1)).iterations == 0


def test_nullspace_double_support_distributes_toward_the_torque_target() -> None:
    """Eq. (27) with a torque target tau_d != 0: nullspace's torques are the W-distribution
    about tau_d (distribute_torques leaves them unchanged), and differ from tau_d = 0's."""
    s = state_at("double", 3)
    target = np.array([5.0, -3.0, 2.0, 1.0, -4.0])
    stack = three_levels(True)[1].add(TorqueTask("torque", weights=W_TORQUE, target=target), 5)
    sol = get_solver("nullspace").solve(stack, s)
    W, tau_d = torque_norm([(stack.task("torque").compute(s), 1.0, np.array(W_TORQUE))], 5)
    assert np.abs(tau_d).max() > 1.0
    again, _ = distribute_torques(s, sol.tau, W, tau_d)
    np.testing.assert_allclose(again, sol.tau, atol=1e-9)
    zero, _ = distribute_torques(s, sol.tau, W, np.zeros(5))
    assert np.abs(zero - sol.tau).max() > 1e-3
