"""The QP kernels of wqp / hqp (`wbc.kernels.qp`) against the pre-rewrite builder.

`tests/qp_oracle.py` keeps the Python builder as it was; here:

* the full form the kernels fill (what ProxQP and the qpsolvers backends get) equals
  the oracle's arrays, on the bench states and on pinocchio's humanoid (floating base);
* the reduced form's solution (the default backend, DAQP called from the kernel)
  equals the exact solution of the oracle's problem, computed in 60-digit arithmetic
  by two routes (KKT and null-space) on a verified active set, also for each hqp
  level (locks at exact values);
* the reduced form's pieces: the null-space basis, the C and Python DAQP routes, the
  State buffer and attribute paths, warm starts, the fallback to ProxQP, errors.
"""

from __future__ import annotations

import numpy as np
import pytest
import qp_oracle as O
import scripts

from wbc.apps.bench import biped_scenario
from wbc.constraints import Constraint, FrictionCone, NormalForce, TorqueLimit
from wbc.exceptions import InvalidParameterError, NoSolutionFound, UnknownNameError
from wbc.kernels import qp_table as kt
from wbc.solvers import get_solver
from wbc.solvers import qp_formulation as qf
from wbc.solvers.base import torque_quadratic
from wbc.solvers.qp_backends import QpProblem, daqp_c_entry
from wbc.stack import Stack
from wbc.tasks.generic import ComTask, TorqueTask

SC = biped_scenario(n_states=20)
PHASES = ("single", "double")


def states(phase: str, every: int = 1):
    for i in range(0, len(SC.states[phase]), every):
        SC.set_targets(phase, i)
        yield SC.robot.update(*SC.states[phase][i])


def humanoid_case(mu: float = 0.8):
    from test_floating_base import FEET, humanoid, stack

    robot, q, v = humanoid()
    state = robot.update(q, v, FEET)
    st = stack(state)
    if mu != 0.8:
        st.constraints = [c for c in st.constraints if not isinstance(c, FrictionCone)]
        st.constrain(FrictionCone(mu))
    return st, state


def workspaces(solver) -> list:
    """The solver's Workspaces (one per structure)."""
    return [ws for entry in solver.formulation._workspaces.values() for ws in entry[1].values()]


def full_problem(solver, stack, state) -> QpProblem:
    """The full form of the wqp problem as the kernels fill it (the proxqp path)."""
    f = solver.formulation
    eqs = stack.compute(state)
    dist, terms, _ = solver._plan(eqs, state)
    ws, generic = f.workspace(stack, state, solver.backend)
    ws.tick(state, *dist, generic)
    (r0, r1, W, Wt, kind, _), = terms  # wqp: one level
    cost = ws.cost(eqs.J, eqs.bias, eqs.acc_ref, eqs.row_weights, r0, r1, W, Wt, kind)
    return ws.full_problem(state, cost)


def assert_same_problem(p: QpProblem, ref: QpProblem, rtol: float = 1e-12) -> None:
    for name in ("H", "g", "A", "b", "C", "l", "u"):
        a, b = getattr(p, name), getattr(ref, name)
        assert a.shape == b.shape, name
        scale = max(1.0, float(np.abs(b[np.isfinite(b)]).max(initial=0.0)))
        np.testing.assert_array_equal(np.isinf(a), np.isinf(b), err_msg=name)
        fin = np.isfinite(b)
        np.testing.assert_allclose(a[fin], b[fin], rtol=0, atol=rtol * scale, err_msg=name)


# ---------------------------------------------------------------- the full form


@pytest.mark.parametrize("phase", PHASES)
def test_full_form_equals_the_pre_rewrite_builder(phase: str) -> None:
    solver = get_solver("wqp", backend="proxqp")
    for state in states(phase):
        stack = SC.stacks[phase]
        assert_same_problem(full_problem(solver, stack, state), O.wqp_problem(stack, state))


def test_full_form_on_a_floating_base() -> None:
    """The oracle predates the contact-force term: it is left out here (tested in
    tests/test_surface_contact.py)."""
    for mu in (0.8, 0.3):
        stack, state = humanoid_case(mu)
        solver = get_solver("wqp", backend="proxqp", force_regularization=0.0)
        assert_same_problem(full_problem(solver, stack, state), O.wqp_problem(stack, state))


@pytest.mark.parametrize("phase", PHASES)
def test_hqp_levels_of_the_full_form_equal_the_pre_rewrite_cascade(phase: str) -> None:
    """With proxqp, each level's problem (locks as equalities) is the oracle's, given the
    same solutions of the levels above."""
    for state in states(phase, every=5):
        stack = SC.stacks[phase]
        seen: list = []
        solver = get_solver("hqp", backend="proxqp")
        inner = solver.backend.solve

        def spy(key, p, inner=inner, seen=seen):
            x, it = inner(key, p)
            seen.append((p.copy(), x))
            return x, it

        solver.backend.solve = spy
        solver.solve(stack, state)
        xs = iter([x for _, x in seen])
        ref = O.hqp_cascade(stack, state, lambda p, xs=xs: next(xs))
        assert len(ref) == len(seen) == len(stack.levels)
        for (p, _), (r, _) in zip(seen, ref, strict=True):
            assert_same_problem(p, r, rtol=1e-11)


def test_formulation_pieces_equal_the_oracle() -> None:
    """QpFormulation.cost / distribution_cost / dynamics (kernel-backed) equal the
    oracle's, for no torque task, a diagonal W, a dense W and a W that leaves Jc W Jc^T
    singular (W = I fallback)."""
    f, o = qf.QpFormulation(regularization=(1e-10, 0.3, 0.1)), O.OracleFormulation(
        regularization=(1e-10, 0.3, 0.1))  # fmt: skip
    s = next(states("double"))
    a = TorqueTask("a", weights=(10.0, 1.0, 1.0, 1.0, 1.0), target=np.arange(5.0)).compute(s)
    b = TorqueTask("b", weights=2.0, na=5, target=np.ones(5)).compute(s)
    J = np.vstack([s.J_com[[0, 2]], s.frame("hip").J[4:5]])
    r = np.array([0.3, -0.2, 0.1])
    a_w = np.array((10.0, 1.0, 1.0, 1.0, 1.0))
    for torque in ([], [(a, 1.0, a_w)], [(a, 1.0, a_w), (b, 2.0, np.full(5, 2.0))]):
        for w in (1.0, np.array([1.0, 4.0, 9.0])):
            H, g = f.cost(s, J, r, w, torque)
            Ho, go = o.cost(s, J, r, w, torque)
            np.testing.assert_allclose(H, Ho, rtol=0, atol=1e-12 * np.abs(Ho).max())
            np.testing.assert_allclose(g, go, rtol=0, atol=1e-12 * max(1, np.abs(go).max()))
        W, Wt = torque_quadratic(torque, 5)
        d, do = f.distribution_cost(s, W, Wt), o.distribution_cost(s, W, Wt)
        np.testing.assert_allclose(d[0], do[0], rtol=0, atol=1e-14)
        np.testing.assert_allclose(d[1], do[1], rtol=0, atol=1e-12)
    # a W that leaves Jc W Jc^T singular: W = I, tau_d = 0
    W1 = np.array([1.0, 0.0, 0.0, 0.0, 0.0])
    d, do = f.distribution_cost(s, W1, W1), o.distribution_cost(s, W1, W1)
    np.testing.assert_allclose(d[0], do[0], rtol=0, atol=1e-14)
    np.testing.assert_array_equal(d[1], do[1])
    A, bb = f.dynamics(s)
    Ao, bo = o.dynamics(s)
    np.testing.assert_array_equal(A, Ao)
    np.testing.assert_array_equal(bb, bo)


# ---------------------------------------------------------------- the reduced form


@pytest.mark.parametrize("phase", PHASES)
def test_wqp_is_the_exact_solution_of_the_pre_rewrite_problem(phase: str) -> None:
    solver = get_solver("wqp")
    for state in states(phase):
        stack = SC.stacks[phase]
        sol = solver.solve(stack, state)
        ref, routes = O.exact_hp_wqp(stack, state, sol.x)
        assert routes < 1e-40
        np.testing.assert_allclose(sol.x, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def _level_by_level(monkeypatch) -> None:
    """hqp's per-level path (`Workspace.level` + `solve` per level) instead of the one
    kernel call for all levels (`Workspace.solve_levels`), which then only fills R."""

    def per_level(ws, R, kp, kd, w, groups, table, warm):
        qf.builtin_rows(ws.state.buf, R, groups)
        return None

    monkeypatch.setattr(qf.Workspace, "solve_levels", per_level)


@pytest.mark.parametrize("phase", PHASES)
def test_hqp_is_the_exact_cascade_of_the_pre_rewrite_problems(phase: str, monkeypatch) -> None:
    """Level by level, each level's x against the exact (decimal) cascade; and the one
    kernel call for all levels (`wbc.kernels.qp.levels`) gives the same x."""
    fused, solver = get_solver("hqp"), get_solver("hqp")
    stack = SC.stacks[phase]
    expected = [fused.solve(stack, state).x for state in states(phase)]
    levels = []
    inner = solver.backend.solve

    def keep(key, p):
        x, it = inner(key, p)
        levels.append(x)
        return x, it

    solver.backend.solve = keep
    _level_by_level(monkeypatch)
    for state, x in zip(states(phase), expected, strict=True):
        levels.clear()
        sol = solver.solve(stack, state)
        assert len(levels) == len(stack.compute(state).levels)
        ref, routes = O.exact_hp_hqp(stack, state, list(levels))
        assert routes < 1e-40
        np.testing.assert_allclose(sol.x, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
        np.testing.assert_allclose(x, sol.x, rtol=0, atol=1e-14 * np.abs(ref).max())


@pytest.mark.parametrize("name", ["wqp", "hqp"])
def test_floating_base_reduced_form_is_exact(name: str) -> None:
    """The humanoid (S = [0; I]: the 6 base rows of the dynamics stay as equalities).
    Its cost is ill-conditioned (a torque weight 1e-9 beside the tasks), so float64
    reaches ~2e-7 of |x| (ProxQP at eps_abs 1e-9: ~2e-3). hqp's first two levels have
    no unique solution in float64 (reduced Hessian condition ~1e16, the 1e-10
    regularization alone): they go to the ProxQP fallback, its last level (the torque
    task) decides x. hqp with mu = 0.3 is left out: its locked hand task is degenerate
    (the float routes agree with each other, 3e-10 from the exact hand residual). The
    oracle predates the contact-force term, which is left out here (with it, the levels
    are strictly convex: tests/test_surface_contact.py)."""
    stack, state = humanoid_case(0.8)
    sol = get_solver(name, force_regularization=0.0).solve(stack, state)
    if name == "wqp":
        ref, routes = O.exact_hp_wqp(stack, state, sol.x)
    else:
        ref, routes = O.exact_hp_hqp(stack, state, [sol.x])
    assert routes < 1e-20
    np.testing.assert_allclose(sol.x, ref, rtol=0, atol=1e-6 * np.abs(ref).max())
    assert sol.violation < 1e-9


def test_null_space_basis_and_particular_solution() -> None:
    """After a tick: Z orthonormal, E Z = 0 and E y0 = e for the equalities of the
    reduced form (the contacts, and for the humanoid the unactuated rows)."""
    for stack, state in [(SC.stacks["double"], next(states("double"))), humanoid_case()]:
        solver = get_solver("wqp")
        solver.solve(stack, state)
        ws = workspaces(solver)[0]
        ny, nz = ws.ny, int(ws.tab[kt.T_NZ])
        Z, y0 = ws.arrays["Z"][:, :nz], ws.arrays["y0"]
        M, h, Jc, d = state.M, state.h, state.Jc, state.contact_drift
        S = state.actuation
        U = np.linalg.svd(S)[0][:, S.shape[1] :]
        E = np.vstack([np.hstack([Jc, np.zeros((state.nk, state.nk))]),
                       np.hstack([U.T @ M, -U.T @ Jc.T])])  # fmt: skip
        e = np.concatenate([-d, -U.T @ h])
        assert nz == ny - E.shape[0]
        np.testing.assert_allclose(Z.T @ Z, np.eye(nz), atol=1e-13)
        np.testing.assert_allclose(E @ Z, 0.0, atol=1e-11 * np.abs(E).max())
        np.testing.assert_allclose(E @ y0, e, atol=1e-11 * max(1, np.abs(e).max()))


def test_daqp_is_called_from_the_kernel_and_from_python_alike() -> None:
    """The C entry point passes its self-check on this DAQP, and the Python API route
    (what another DAQP version gets) gives the same solutions."""
    assert daqp_c_entry() is not None
    c_route, py_route = get_solver("wqp"), get_solver("wqp")
    py_route.backend.function = 0
    for phase in PHASES:
        for state in states(phase, every=3):
            stack = SC.stacks[phase]
            a, b = c_route.solve(stack, state), py_route.solve(stack, state)
            assert a.iterations > 0
            np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12 * np.abs(a.x).max())
    ws = workspaces(py_route)[0]
    assert ws.tab[kt.T_CROUTE] == 0


def test_state_buffer_and_attribute_paths_agree(monkeypatch) -> None:
    fast = get_solver("hqp")
    for phase in PHASES:  # its workspaces are built before the patch
        fast.solve(SC.stacks[phase], next(states(phase)))
    monkeypatch.setattr(qf, "_buffer_offsets", lambda state: None)
    slow = get_solver("hqp")
    for phase in PHASES:
        for state in states(phase, every=4):
            a, b = fast.solve(SC.stacks[phase], state), slow.solve(SC.stacks[phase], state)
            np.testing.assert_array_equal(a.x, b.x)
    for solver, expected in ((fast, True), (slow, False)):
        assert all(ws.from_buffer is expected for ws in workspaces(solver))


@pytest.mark.parametrize("name", ["wqp", "hqp"])
def test_warm_start_gives_the_same_solutions(name: str) -> None:
    warm, cold = get_solver(name, warm_start=True), get_solver(name, warm_start=False)
    assert warm.backend.warm_start and not cold.backend.warm_start
    for phase in PHASES:
        for state in states(phase):
            a, b = warm.solve(SC.stacks[phase], state), cold.solve(SC.stacks[phase], state)
            np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-11 * np.abs(a.x).max())


def test_not_strictly_convex_goes_to_the_proxqp_fallback() -> None:
    """Without regularization and distribution term, double support leaves the contact
    forces free (no unique solution): the reduced form refuses it, ProxQP solves the
    full form, as before the rewrite. Only the optimal task value is unique: x itself
    is whichever minimizer ProxQP lands on, and that depends on what ProxQP solved
    before in the process (up to 3.1 apart after other tests, on main as well)."""
    state = next(states("double"))
    stack = Stack().add(next(t for t in SC.stacks["double"].tasks if t.name == "com"))
    opts = {"regularization": 0.0, "distribution": 0.0}
    sol = get_solver("wqp", **opts).solve(stack, state)
    ref = get_solver("wqp", backend="proxqp", **opts).solve(stack, state)
    np.testing.assert_allclose(sol.residuals["com"], ref.residuals["com"], atol=1e-6)
    for x in (sol, ref):  # both meet the dynamics with their contact forces
        lam = x.x[state.nv + state.na :]
        np.testing.assert_allclose(state.M @ x.qdd + state.h, x.tau + state.Jc.T @ lam,
                                   atol=1e-6)  # fmt: skip
    f = get_solver("wqp", **opts)
    f.solve(stack, state)
    ws = workspaces(f)[0]
    assert ws.failure is not None and "positive definite" in ws.failure


def test_infeasible_problem_names_both_solvers() -> None:
    state = next(states("single"))
    stack = Stack([TorqueLimit(1.0), NormalForce(5000.0, contacts="stance_foot")])
    stack.add(ComTask("com", axes=(0, 2), kp=10.0))
    for name in ("wqp", "hqp"):
        with pytest.raises(NoSolutionFound) as err:
            get_solver(name).solve(stack, state)
        msg = str(err.value)
        where = "the QP" if name == "wqp" else "level 0 of 1 (tasks: com)"
        assert msg.startswith(f"{name}: {where} has no solution (daqp: INFEASIBLE (-1); proxqp:")
        assert "Other QP backends to try" in msg and "backend='proxqp'" in msg
        p = err.value.problem
        assert isinstance(p, QpProblem) and p.H.shape == (state.nx, state.nx)
        assert p.C.shape[0] == 6 and err.value.status.startswith("PROXQP")


def test_backend_options_are_checked() -> None:
    with pytest.raises(UnknownNameError, match="primal_tol"):
        get_solver("wqp", primal_tolerance=1e-9)
    backend = get_solver("wqp", iter_limit=50, eps_abs=1e-8).backend
    assert backend.settings.iter_limit == 50 and backend.fallback.settings["eps_abs"] == 1e-8
    assert backend.settings.primal_tol == 1e-9


class _Box(Constraint):
    """A constraint without `affine`: |qdd_j| <= 50 (rows evaluated every tick)."""

    def rows(self, state):
        nv = state.nv
        C = np.zeros((nv, state.nx))
        C[:, :nv] = np.eye(nv)
        return C, np.full(nv, -50.0), np.full(nv, 50.0)


def test_constraints_without_affine_rows() -> None:
    state = next(states("double"))
    stack = Stack([*SC.stacks["double"].constraints, _Box()])
    for t in SC.stacks["double"].tasks:
        stack.add(t)
    sol = get_solver("wqp").solve(stack, state)
    ref, _ = O.exact_hp_wqp(stack, state, sol.x)
    assert np.abs(ref[:5]).max() == pytest.approx(50.0)  # a box row is active
    np.testing.assert_allclose(sol.x, ref, rtol=0, atol=1e-10 * np.abs(ref).max())  # 4e-12
    assert np.abs(sol.qdd).max() <= 50.0 + 1e-9


# ---------------------------------------------------------------- the fixture


def _recorder():
    return scripts.load("tests/fixtures/record_solver_torques.py")


def test_qp_fixtures_are_the_exact_solutions_and_proxqp_was_truncated() -> None:
    """The recorded wqp / hqp torques are the exact solutions of the pre-rewrite problems
    (checked on a few states here, all of them when recording); the values recorded
    before from ProxQP (kept as legacy/...) differ from them by ProxQP's tolerance."""
    rec = _recorder()
    with np.load(rec.PATH) as f:
        recorded = {k: f[k] for k in f.files}
    sc = rec.scenario()
    rec.use_states(sc, recorded)
    for name in ("wqp", "hqp"):
        for phase in rec.PHASES:
            tau = recorded[f"{name}/{phase}/tau"]
            legacy = recorded[f"legacy/{name}/{phase}/tau"]
            gap = np.abs(legacy - tau).max() / np.abs(tau).max()
            assert gap < 1e-6  # ProxQP at eps_abs 1e-9: up to ~7e-8 measured
            for i in (0, 11):
                x = rec.exact_solution(sc, name, phase, i)
                np.testing.assert_allclose(tau[i], x[5:10], rtol=0, atol=1e-13 * np.abs(x).max())
                qdd = recorded[f"{name}/{phase}/qdd"][i]
                np.testing.assert_allclose(qdd, x[:5], rtol=0, atol=1e-13 * np.abs(x).max())


class _WithoutR:
    """Stack equations as a stack without the stacked rows R would give them."""

    def __init__(self, eqs) -> None:
        self.J, self.bias, self.acc_ref = eqs.J, eqs.bias, eqs.acc_ref


def test_task_rows_of_equations_without_R(monkeypatch) -> None:
    """`task_rows` builds R (a_ff = acc_ref, zero gains) when the equations have none:
    the same solutions as from the stack's R with its gains."""
    import wbc.solvers.wqp as wqp_module

    plain = get_solver("wqp")
    adapted = get_solver("wqp")
    original = qf.task_rows
    for phase in PHASES:
        for state in states(phase, every=5):
            a = plain.solve(SC.stacks[phase], state)
            with monkeypatch.context() as m:
                m.setattr(
                    wqp_module,
                    "task_rows",
                    lambda eqs, s=state: original(_WithoutR(_filled(eqs, s))),
                )
                b = adapted.solve(SC.stacks[phase], state)
            np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-11 * np.abs(a.x).max())
    R, kp, kd, groups = original(_WithoutR(SC.stacks["single"].compute(next(states("single")))))
    assert not kp.any() and not kd.any() and R.shape[1] == 5 + qf.COLUMNS[-1]
    assert groups.shape[0] == 0  # nothing left for the kernel to fill


def _filled(eqs, state):
    """`Stack.begin`'s equations with the built-in tasks' rows filled (as `compute`)."""
    builtin = eqs._lay.builtin
    builtin.kernel(state.buf, eqs.R, builtin.table)
    return eqs


@pytest.mark.parametrize("name", ["wqp", "hqp"])
def test_python_daqp_route_solves_problems_with_binding_rows(name: str) -> None:
    """The Python API route on problems where DAQP must run: a torque limit at 60 % of
    the unconstrained optimum's largest torque binds (the unconstrained optimum is
    infeasible, so the kernel's shortcut does not apply); both routes give the same x,
    at the limit."""
    for phase in PHASES:
        state = next(states(phase))
        free = Stack().add(ComTask("com", axes=(0, 2), kp=10.0))
        limit = 0.6 * np.abs(get_solver(name).solve(free, state).tau).max()
        stack = Stack([TorqueLimit(limit)]).add(ComTask("com", axes=(0, 2), kp=10.0))
        c_route, py_route = get_solver(name, warm_start=True), get_solver(name, warm_start=True)
        py_route.backend.function = 0
        assert repr(c_route.backend) == "DaqpBackend(warm_start=True, route='C')"
        assert repr(py_route.backend) == "DaqpBackend(warm_start=True, route='Python API')"
        cold = [(c_route.solve(stack, state), py_route.solve(stack, state)) for _ in range(2)]
        assert all(ws.tab[kt.T_CROUTE] == 0 for ws in workspaces(py_route))
        for a, b in cold:  # the second solve starts from the first's active set
            assert np.abs(a.tau).max() == pytest.approx(limit, rel=1e-9)
            assert b.iterations == a.iterations
            np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-12 * np.abs(a.x).max())
        assert cold[0][0].iterations > cold[1][0].iterations


def active_set_optimum(p: QpProblem) -> np.ndarray:
    """The optimum of a small strictly convex QP by enumerating active sets: the KKT
    point of (equalities + the rows held at a bound) that is feasible with multipliers
    of the right sign."""
    import itertools

    n, me = p.H.shape[0], p.A.shape[0]
    for sides in itertools.product((0, -1, 1), repeat=p.C.shape[0]):
        rows = [i for i, s in enumerate(sides) if s]
        e = np.array([p.l[i] if sides[i] < 0 else p.u[i] for i in rows])
        if not np.isfinite(e).all():
            continue
        E = np.vstack((p.A, p.C[rows]))
        e = np.concatenate((p.b, e))
        K = np.block([[p.H, E.T], [E, np.zeros((len(e), len(e)))]])
        try:
            sol = np.linalg.solve(K, np.concatenate((-p.g, e)))
        except np.linalg.LinAlgError:
            continue
        x, mult = sol[:n], sol[n + me :]
        Cx = p.C @ x
        if (
            np.all(Cx >= p.l - 1e-12)
            and np.all(Cx <= p.u + 1e-12)
            and all(mult * np.array([sides[i] for i in rows]) >= -1e-12)
        ):
            return x
    raise AssertionError("no active set is optimal")


def test_daqp_backend_solves_a_full_form_problem() -> None:
    """DaqpBackend given a QpProblem (the full form, DAQP's Python API): the optimum of
    a small QP whose binding rows are one-sided (l = -inf) and whose free row has a
    bound beyond 1e30, equal to the active-set enumeration; an infeasible one goes to
    the ProxQP fallback and raises, naming DAQP's exit flag."""
    from wbc.solvers.qp_backends import DaqpBackend

    rng = np.random.default_rng(3)
    M = rng.normal(size=(4, 4))
    H = M @ M.T + np.eye(4)
    g = rng.normal(size=4)
    A, b = np.array([[1.0, 1.0, 0.0, 0.0]]), np.array([0.5])
    C = np.vstack((np.eye(4)[[0, 2]], np.ones(4), rng.normal(size=(2, 4))))
    free = np.linalg.solve(np.block([[H, A.T], [A, np.zeros((1, 1))]]), np.r_[-g, b])[:4]
    l = np.array([-np.inf, -np.inf, -np.inf, -np.inf, -1e3])
    u = np.array([free[0] - 0.3, free[2] - 0.2, 1e40, np.inf, np.inf])
    p = QpProblem(H, g, A, b, C, l, u)
    ref = active_set_optimum(p)
    assert (C[:2] @ ref >= u[:2] - 1e-9).any()  # a one-sided row binds
    x, iterations = DaqpBackend().solve("full", p)
    assert iterations > 0
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-10)
    e0 = np.eye(4)[[0, 0]]  # x0 >= 1 and x0 <= 0
    bad = QpProblem(H, g, A, b, e0, np.array([1.0, -1.0]), np.array([2.0, 0.0]))
    with pytest.raises(NoSolutionFound, match=r"^daqp: INFEASIBLE \(-1\); proxqp"):
        DaqpBackend().solve("full", bad)


def test_formulation_pieces_without_contacts_and_without_distribution() -> None:
    """Without contacts (or with distribution 0) there is no distribution term: cost
    equals the oracle's; the constraint rows too."""
    f, o = qf.QpFormulation(regularization=(1e-10, 0.3, 0.1)), O.OracleFormulation(
        regularization=(1e-10, 0.3, 0.1))  # fmt: skip
    q, v, _ = SC.states["single"][0]
    flight = SC.robot.update(q, v, ())
    assert flight.nk == 0 and f.distribution_cost(flight, None, None) is None
    a = TorqueTask("a", weights=(10.0, 1.0, 1.0, 1.0, 1.0), target=np.arange(5.0))
    torque = [(a.compute(flight), 1.0, np.array((10.0, 1.0, 1.0, 1.0, 1.0)))]
    J, r = flight.J_com[[0, 2]], np.array([0.3, -0.2])
    H, g = f.cost(flight, J, r, 1.0, torque)
    Ho, go = o.cost(flight, J, r, 1.0, torque)
    np.testing.assert_allclose(H, Ho, rtol=0, atol=1e-12 * np.abs(Ho).max())
    np.testing.assert_allclose(g, go, rtol=0, atol=1e-12 * np.abs(go).max())
    double = next(states("double"))
    assert qf.QpFormulation(distribution=0.0).distribution_cost(double, None, None) is None
    stack = Stack([TorqueLimit(50.0), NormalForce(10.0, contacts="stance_foot")])
    for got, ref in zip(f.constraints(stack, double), o.constraints(stack, double), strict=True):
        np.testing.assert_array_equal(got, ref)


def test_force_references_take_a_contacts_forces_or_four_corners() -> None:
    f = qf.QpFormulation()
    for force in (np.zeros(3), np.zeros((4, 3))):
        f.set_force_reference("sole", force)
        np.testing.assert_array_equal(f.force_references["sole"][0], force)
    for bad in (np.zeros((3, 3)), np.zeros((4, 4)), np.zeros((5, 3)), np.zeros((4, 3, 1))):
        with pytest.raises(InvalidParameterError, match=r"must be \(dim,\) or \(4, 3\)"):
            f.set_force_reference("sole", bad)
