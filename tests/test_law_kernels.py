"""The compiled laws (`wbc.kernels`: linalg, contacts, fl, nullspace) against numpy/LAPACK.

Small linear algebra against LAPACK; the eq. (27) distribution and the constrained
inverse inertia against `wbc.reduced`; the whole `fl` and `nullspace` ticks against
their numpy form (tests/law_oracle.py) on random states and stacks of the biped, in
single and double support, with weighted and unweighted distributions, damping and an
unprojected level.
"""

from __future__ import annotations

import law_oracle
import numpy as np
import pytest

from wbc import compiled
from wbc.exceptions import SingularStackError
from wbc.model import Contact, RobotModel
from wbc.reduced import contact_dynamics, distribute_torques
from wbc.sim.biped import FRAMES, STANDING, build_model
from wbc.solvers import get_solver
from wbc.stack import Stack
from wbc.tasks.generic import ComTask, FrameTask, OrientationTask, PostureTask, TorqueTask

compiled.load()
from wbc.kernels import contacts, linalg, nullspace  # noqa: E402

RNG = np.random.default_rng(5)
ROBOT = RobotModel(
    build_model(),
    frames=FRAMES,
    contacts=[Contact("swing_foot", axes=(0, 2))],
    base_contact=Contact("stance_foot", axes=(0, 2)),
)


def _spd(n: int) -> np.ndarray:
    A = RNG.normal(size=(n, n))
    return A @ A.T + n * np.eye(n)


def test_lu_solve_equals_lapack_and_rejects_relative_singularity() -> None:
    for n in (1, 3, 7, 20):
        A, b = RNG.normal(size=(n, n)), RNG.normal(size=n)
        x = b.copy()
        assert linalg.lu_solve(A.copy(), x, 1e-10)
        np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-10, atol=1e-12)
    A = RNG.normal(size=(4, 4))
    A[3] = A[2] + 1e-7 * RNG.normal(size=4)  # nearly singular: a pivot ~1e-7 of the largest
    assert not linalg.lu_solve(A.copy(), np.ones(4), 1e-5)
    assert linalg.lu_solve(A.copy(), np.ones(4), 1e-10)
    # the test is relative: a well-conditioned matrix scaled by 1e-12 is regular
    assert linalg.lu_solve(1e-12 * np.eye(3), np.ones(3), 1e-10)
    assert not linalg.lu_solve(np.zeros((2, 2)), np.ones(2), 1e-10)


def test_cholesky_solve_equals_numpy_and_reports_indefinite() -> None:
    for n in (1, 4, 12):
        A, B = _spd(n), RNG.normal(size=(n, 3))
        L, X = A.copy(), B.copy()
        assert linalg.cholesky(L)
        linalg.cholesky_solve(L, X)
        np.testing.assert_allclose(X, np.linalg.solve(A, B), rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(np.tril(L), np.linalg.cholesky(A), rtol=1e-12, atol=1e-12)
    assert not linalg.cholesky(np.diag([1.0, -1e-9, 2.0]))
    assert not linalg.cholesky(np.zeros((2, 2)))


def _double_state():
    from wbc.apps.bench import biped_scenario

    q, v, c = biped_scenario(n_states=4).states["double"][1]
    return ROBOT.update(q, v + RNG.uniform(-0.5, 0.5, 5), c)


@pytest.mark.parametrize("w_kind", [0, 1, 2])
def test_distribute_equals_reduced(w_kind: int) -> None:
    s = _double_state()
    r = RNG.normal(size=5) * 50
    W = [None, RNG.uniform(0.5, 3.0, 5), _spd(5)][w_kind]
    tau_d = None if W is None else RNG.normal(size=5) * 10
    tau_ref, mu_ref = distribute_torques(s, r, W, tau_d)
    tau, mu = np.empty(5), np.empty(2)
    Wk = np.zeros(1) if W is None else np.ascontiguousarray(W).ravel()
    tdk = np.zeros(5) if tau_d is None else tau_d
    assert contacts.distribute(np.ascontiguousarray(s.Jc), r, w_kind, Wk, tdk, tau, mu)
    np.testing.assert_allclose(tau, tau_ref, rtol=1e-11, atol=1e-10)
    np.testing.assert_allclose(mu, mu_ref, rtol=1e-11, atol=1e-10)


def test_contact_rows_and_constrained_inverse_inertia() -> None:
    s = _double_state()
    Jc, drift = np.empty((2, 5)), np.empty(2)
    contacts.contact_rows(s.buf, s.contact_set.kernel_table, Jc, drift)
    np.testing.assert_array_equal(Jc, s.Jc)
    np.testing.assert_array_equal(drift, s.contact_drift)
    Mc = np.empty((5, 5))
    nullspace.constrained_inverse_inertia(s.buf, 5, Jc, drift, Mc)
    np.testing.assert_allclose(Mc, contact_dynamics(s).Mc_inv, rtol=1e-10, atol=1e-12)
    single = ROBOT.update(s.q, s.v)
    nullspace.constrained_inverse_inertia(single.buf, 5, np.empty((0, 5)), np.empty(0), Mc)
    np.testing.assert_allclose(Mc, single.Minv, rtol=1e-10, atol=1e-12)


def _stacks(double: bool):
    """Stacks for both laws: square for fl, levels (one unprojected) for nullspace."""
    gains = {"kp": 50.0, "kd": 9.0, "force_kp": 900.0, "force_kd": 90.0}
    com = ComTask("com", axes=(0, 2), target=[0.05, 0.9], gravity_compensation=True, **gains)
    trunk = OrientationTask("trunk", frame="hip", target=1.5, **gains)
    foot = FrameTask("foot", frame="swing_foot", axes=(0, 2), target=[0.3, 0.05], **gains)
    knee = PostureTask("knee", joints=(1,), target=[0.5], **gains)
    torque = TorqueTask("torque", weights=RNG.uniform(0.5, 5.0, 5), target=RNG.normal(size=5))
    fl = Stack().add(com).add(trunk)
    ns = Stack().add(com).add(knee, level=1, projected=False).add(trunk, level=2)
    if not double:
        fl.add(foot)
        ns.add(foot, level=2)
    else:
        fl.add(torque, level=3)
        ns.add(torque, level=3)
    return fl, ns


@pytest.mark.parametrize("double", [False, True])
def test_fl_and_nullspace_ticks_equal_their_numpy_form(double: bool) -> None:
    fl, ns = get_solver("fl"), get_solver("nullspace")
    damped = get_solver("nullspace", damping=1e-3)
    for _ in range(10):
        q = STANDING + RNG.uniform(-0.3, 0.3, 5)
        v = RNG.uniform(-1.5, 1.5, 5)
        if double:
            from wbc.apps.bench import biped_scenario

            q, v0, _ = biped_scenario(n_states=10).states["double"][RNG.integers(10)]
            v = v0 + RNG.uniform(-0.2, 0.2, 5)
        s = ROBOT.update(q, v, ("swing_foot",) if double else ())
        fl_stack, ns_stack = _stacks(double)
        ref = law_oracle.fl_torques(fl_stack.compute(s), s)
        sol = fl.solve(fl_stack, s)
        for got, want in zip((sol.qdd, sol.tau, sol.x[10:]), ref, strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-9 * np.abs(ref[1]).max())
        for solver, damping in ((ns, 0.0), (damped, 1e-3)):
            want = law_oracle.nullspace_torques(ns_stack.compute(s), s, damping)
            got = solver.solve(ns_stack, s).tau
            np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-9 * np.abs(want).max())


def test_singular_stacks_raise_typed_errors() -> None:
    s = ROBOT.update(STANDING, np.zeros(5), ())  # single support
    twice = Stack().add(ComTask("a", axes=(0, 2))).add(ComTask("b", axes=(0, 2)))
    twice.add(OrientationTask("t", frame="hip"))
    rows = r"a \(2\) \+ b \(2\) \+ t \(1\)"
    with pytest.raises(SingularStackError, match=rf"singular: {rows} has rank \d < 5"):
        get_solver("fl").solve(twice, s)
    nested = Stack().add(ComTask("a", axes=(0, 2))).add(ComTask("b", axes=(0, 2)), level=1)
    nested.add(OrientationTask("t", frame="hip"), level=2)
    with pytest.raises(SingularStackError, match="levels above level 2 are singular"):
        get_solver("nullspace").solve(nested, s)
