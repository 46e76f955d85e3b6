"""The hybrid plant's compiled kernels (`wbc.sim.plant_kernels`): same trajectories as the
pre-kernel plant, and each kernel against the numpy/pinocchio computation it replaces."""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest
import scripts
from scipy.linalg.lapack import dposv

from wbc.sim import biped as B
from wbc.sim import plant_kernels as pk
from wbc.sim.bench import HOLD_POSTURE
from wbc.sim.contacts import contact_forces
from wbc.sim.hybrid import HybridSimulator, Mode, SimConfig, SimState, Terrain
from wbc.sim.sim_log import SimLog

rec = scripts.load("tests/fixtures/record_plant_trajectories.py")

FIXTURE = np.load(rec.PATH)
#: tolerance of the trajectories against the fixture: relative to each column's scale
TOL = 1e-9


# ------------------------------------------------------------------------ trajectories


def _assert_close(name: str, got, ref, scale: float) -> None:
    got, ref = np.asarray(got, dtype=float), np.asarray(ref, dtype=float)
    assert got.shape == ref.shape, name
    err = np.abs(got - ref).max(initial=0.0)
    assert err <= TOL * max(1.0, scale), f"{name}: max |diff| = {err:.3g} (scale {scale:.3g})"


def _assert_same_details(name: str, got, ref) -> None:
    """Event details equal: strings and ints exactly, numbers to TOL (relative above 1)."""
    if isinstance(ref, dict):
        assert sorted(got) == sorted(ref), name
        for k in ref:
            _assert_same_details(f"{name}.{k}", got[k], ref[k])
    elif isinstance(ref, list):
        assert isinstance(got, list) and len(got) == len(ref), name
        for i, (a, b) in enumerate(zip(got, ref, strict=True)):
            _assert_same_details(f"{name}[{i}]", a, b)
    elif isinstance(ref, bool) or isinstance(ref, str) or ref is None:
        assert got == ref, f"{name}: {got!r} != {ref!r}"
    elif isinstance(ref, int):
        assert got == ref, f"{name}: {got!r} != {ref!r}"
    else:
        _assert_close(name, got, ref, abs(ref))


@pytest.fixture(scope="module", params=rec.CASES)
def case(request):
    name = request.param
    return name, rec.run_case(name)


def test_trajectories_equal_the_recorded_ones(case):
    """Every recorded case (the bench's hold and stepping scenarios, pushes, terrain,
    re-contact, substeps, a strict end) gives the same rows, events and outcome."""
    name, log = case
    assert log.outcome.value == str(FIXTURE[f"{name}/outcome"])
    assert len(log) == int(FIXTURE[f"{name}/n_rows"])
    rows = FIXTURE[f"{name}/rows"]
    np.testing.assert_array_equal(rec.kept_rows(log), rows)
    for col in rec.COLUMNS:
        ref = FIXTURE[f"{name}/{col}"]
        got = np.asarray(getattr(log, col))[rows]
        if col in ("mode", "step"):
            np.testing.assert_array_equal(got, ref, err_msg=f"{name}/{col}")
        else:
            _assert_close(f"{name}/{col}", got, ref, float(np.abs(ref).max(initial=0.0)))
    events = json.loads(rec.events_json(log))
    ref_events = json.loads(str(FIXTURE[f"{name}/events"]))
    assert [e[0] for e in events] == [e[0] for e in ref_events]
    for i, (e, r) in enumerate(zip(events, ref_events, strict=True)):
        _assert_close(f"{name} event {i} ({r[0]}) t", e[1], r[1], 1.0)
        _assert_same_details(f"{name} event {i} ({r[0]})", e[2], r[2])


def test_the_equality_check_can_fail():
    """A trajectory off by 1e-8 rad, or an event moved by 1e-8 s, is caught."""
    q = FIXTURE["stepping/q"]
    with pytest.raises(AssertionError):
        _assert_close("q", q + 1e-8, q, float(np.abs(q).max()))
    ref = json.loads(str(FIXTURE["stepping/events"]))[0]
    with pytest.raises(AssertionError):
        _assert_close("t", ref[1] + 1e-8, ref[1], 1.0)
    moved = json.loads(json.dumps(ref[2]))
    moved["impulse"][0] += 1e-8 * max(1.0, abs(moved["impulse"][0]))
    with pytest.raises(AssertionError):
        _assert_same_details("details", moved, ref[2])


@pytest.mark.parametrize("tol", [0.0, 1e-9, 1e-3])
def test_the_strict_guard_fires_past_the_force_tolerance(tol):
    """The recorded strict run (its rear normal force falling through zero) ends where
    the force reaches -force_tolerance: the last state's f_z is -tol plus the guard's
    located residual."""
    from wbc.sim.loop import ClosedLoop

    biped = B.Biped()
    s0 = rec._double_support_state(biped, 0.1, -2.0)
    tau = biped.gravity_torque(s0.q) - biped.swing_foot_jacobian(s0.q).T @ [
        0.0, biped.mass * biped.g - 3.0,
    ]  # fmt: skip
    cfg = SimConfig(force_takeoff=False, strict_unilateral=True, force_tolerance=tol)
    log = ClosedLoop(lambda t, s: tau, HybridSimulator(config=cfg)).run(s0, 0.05)
    end = log.events[-1]
    assert end.details["outcome"] == "unilateral_violation"
    assert abs(end.details["residual"]) < 1e-9
    assert log.stance_force[-1, 1] == pytest.approx(-tol + end.details["residual"], abs=1e-13)


# ------------------------------------------------------------------------ kernels

BIPED = B.Biped()
SW = BIPED.frame_ids["swing_foot"]
LS, LT = BIPED.params.shank_length, BIPED.params.thigh_length
LWA = pin.LOCAL_WORLD_ALIGNED


def random_state(rng):
    """A walking-like configuration (knees on their branches) and random rates."""
    q = B.STANDING + rng.uniform(-0.6, 0.6, 5)
    q[1], q[3] = rng.uniform(0.1, 1.5), -rng.uniform(0.1, 1.5)
    return q, rng.normal(scale=2.0, size=5)


def double_state(rng):
    """A closed chain: the front foot put on z = 0 near where it is, v = Gamma qda."""
    while True:
        q, v = random_state(rng)
        foot = BIPED.swing_foot(q)
        try:
            q = BIPED.front_leg_ik(q, [foot[0] + rng.uniform(-0.05, 0.05), 0.0])
        except Exception:  # out of reach: draw again
            continue
        if q[3] < -0.2:
            return q, BIPED.closed_chain(q, v)[0] @ v[[0, 1, 4]]


def reference_ik(q, fx, fz):
    """The closed-form front-leg IK as the plant computed it in Python (pre-kernel)."""
    c, dx, dz, a12 = BIPED.fast.front_leg_reach(q, fx, fz)
    q3 = float(q[2])
    cc = min(1.0, max(-1.0, c))
    q4 = -math.acos(cc)
    phi3 = math.atan2(dz, dx) - math.atan2(LS * math.sin(q4), LT + LS * cc)
    q[2] = q3 + (phi3 - a12 - q3 + math.pi) % (2.0 * math.pi) - math.pi
    q[3] = q4
    return c


def frame_jacobian(q):
    pin.computeJointJacobians(BIPED.model, BIPED.data, q)
    return pin.getFrameJacobian(BIPED.model, BIPED.data, SW, LWA).copy()


def kkt_numpy(q, v, tau):
    """qdd, lambda of [[M, J^T], [J, 0]] [qdd; -lambda] = [tau - h; -Jdot v], by numpy."""
    m, d = BIPED.model, BIPED.data
    M = pin.crba(m, d, q).copy()
    h = pin.nonLinearEffects(m, d, q, v).copy()
    jc = frame_jacobian(q)[[0, 2]]
    gam = BIPED.swing_foot_drift(q, v)
    A = np.block([[M, jc.T], [jc, np.zeros((2, 2))]])
    x = np.linalg.solve(A, np.concatenate([tau - h, -gam]))
    return x[:5], -x[5:], (M, h, jc, gam)


@pytest.mark.parametrize("seed", range(4))
def test_leg_ik_equals_the_python_ik(seed):
    """Bit for bit, in reach, out of reach (clipped) and on NaN input."""
    rng = np.random.default_rng(seed)
    for _ in range(200):
        q, _ = random_state(rng)
        fx, fz = rng.uniform(-1.2, 1.2), rng.uniform(-0.3, 0.3)
        got, ref = q.copy(), q.copy()
        assert pk.leg_ik(got, fx, fz, LS, LT) == reference_ik(ref, fx, fz)
        np.testing.assert_array_equal(got, ref)
        assert pk.leg_reach(q, fx, fz, LS, LT) == BIPED.fast.front_leg_reach(q, fx, fz)[0]
    q = np.full(5, np.nan)
    ref = q.copy()
    c = pk.leg_ik(q, 0.3, 0.0, LS, LT)
    assert math.isnan(c) and math.isnan(reference_ik(ref, 0.3, 0.0))
    np.testing.assert_array_equal(q, ref)


def test_chain_rates_satisfy_the_constraint():
    """Eq. (9): J_c v = 0 after `chain`, v1, v2, v5 kept; its entries are J's."""
    rng = np.random.default_rng(1)
    for _ in range(50):
        q, _ = double_state(rng)
        v = rng.normal(size=5)
        J = frame_jacobian(q)
        jc, e, w = np.empty(10), np.empty(9), v.copy()
        pk.chain(J, w, jc, e, True)
        np.testing.assert_array_equal(jc.reshape(2, 5), J[[0, 2]])
        np.testing.assert_array_equal(w[[0, 1, 4]], v[[0, 1, 4]])
        assert np.abs(J[[0, 2]] @ w).max() < 1e-12 * max(1.0, np.abs(v).max())
        assert e[8] == J[0, 2] * J[2, 3] - J[0, 3] * J[2, 2]
        unchanged = v.copy()
        pk.chain(J, unchanged, jc, e, False)
        np.testing.assert_array_equal(unchanged, v)


def test_kkt_solve_equals_a_numpy_kkt_solve_and_pinocchio():
    rng = np.random.default_rng(2)
    for _ in range(30):
        q, v = double_state(rng)
        tau = rng.normal(scale=50.0, size=5)
        qdd_ref, lam_ref, (M, h, jc, gam) = kkt_numpy(q, v, tau)
        qdd, lam = np.empty(5), np.empty(2)
        pk.kkt_solve(M.ravel(), tau - h, jc.ravel(), gam, qdd, lam)
        np.testing.assert_allclose(qdd, qdd_ref, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(lam, lam_ref, rtol=1e-10, atol=1e-8)
        assert np.abs(jc @ qdd + gam).max() < 1e-8  # the foot does not accelerate
        pin.crba(BIPED.model, BIPED.data, q)
        pin.nonLinearEffects(BIPED.model, BIPED.data, q, v)
        qdd_pin = pin.forwardDynamics(BIPED.model, BIPED.data, tau, jc, gam)
        np.testing.assert_allclose(qdd, qdd_pin, rtol=1e-10, atol=1e-9)
    qdd, lam = np.empty(5), np.empty(2)
    pk.kkt_solve(-np.eye(5).ravel(), np.ones(5), np.ones(10), np.zeros(2), qdd, lam)
    assert np.isnan(qdd).all() and np.isnan(lam).all()  # M not positive definite


def test_gamma_solve_equals_the_numpy_reduced_model_and_the_kkt_solve():
    """Eq. (11) by kernel = the pre-kernel numpy/LAPACK computation = the KKT solve."""
    rng = np.random.default_rng(3)
    for _ in range(30):
        q, v = double_state(rng)
        tau = rng.normal(scale=50.0, size=5)
        qdd_kkt, lam_kkt, (M, h, _, gam) = kkt_numpy(q, v, tau)
        J = frame_jacobian(q)
        e, jcf, vv = np.empty(9), np.empty(10), v.copy()
        pk.chain(J, vv, jcf, e, False)
        qdd, lam = np.empty(5), np.empty(2)
        pk.gamma_solve(M.ravel(), h, tau, e, gam, qdd, lam)
        # numpy reference, as BipedKernels computed it
        gamma, gd = BIPED.closed_chain(q, v)
        gt = gamma.T
        rhs = gt @ (tau - h - M[:, 2] * gd[2] - M[:, 3] * gd[3])
        _, xa, info = dposv(gt @ M @ gamma, rhs)
        assert info == 0
        qdd_ref = gamma @ xa + gd
        np.testing.assert_allclose(qdd, qdd_ref, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(qdd, qdd_kkt, rtol=1e-9, atol=1e-8)
        np.testing.assert_allclose(lam, lam_kkt, rtol=1e-9, atol=1e-7)


def test_impact_map_invariants():
    """Eq. (5)-(6): the foot is still after the impact, energy is lost (Delta E = u .
    lambda / 2 <= 0, the kinetic energy drop), the impulse pushes for a foot moving
    straight down into the ground, and numpy agrees."""
    rng = np.random.default_rng(4)
    m, d = BIPED.model, BIPED.data
    for k in range(40):
        q, v = random_state(rng)
        jc = np.ascontiguousarray(frame_jacobian(q)[[0, 2]])
        straight_down = k % 2 == 0
        if straight_down:  # foot velocity (0, -s): the minimum-norm change of v
            u = np.array([0.0, -rng.uniform(0.1, 1.0)])
            v = v + np.linalg.pinv(jc) @ (u - jc @ v)
        minv = pin.computeMinverse(m, d, q).copy()
        v_plus, lam = np.empty(5), np.empty(2)
        delta_e = pk.impact(minv, jc, v, v_plus, lam)
        assert np.abs(jc @ v_plus).max() < 1e-12 * max(1.0, np.abs(v).max())
        if straight_down:
            assert lam[1] > 0.0  # compressive: the ground pushes the foot up
        M = pin.crba(m, d, q)
        ke0, ke1 = 0.5 * v @ M @ v, 0.5 * v_plus @ M @ v_plus
        assert delta_e <= 0.0 and ke1 - ke0 == pytest.approx(delta_e, rel=1e-9, abs=1e-9)
        a = jc @ minv
        lam_ref = -np.linalg.solve(a @ jc.T, jc @ v)
        np.testing.assert_allclose(lam, lam_ref, rtol=1e-10)
        np.testing.assert_allclose(v_plus, v + a.T @ lam_ref, rtol=1e-10, atol=1e-12)


def workspace_sim(mode=Mode.SINGLE, config=None, terrain=None):
    """A started simulator (its workspace and kernels), at a random state of `mode`."""
    rng = np.random.default_rng(5)
    sim = HybridSimulator(config=config, terrain=terrain)
    if mode is Mode.SINGLE:
        sim.reset(SimState(q=HOLD_POSTURE, v=rng.normal(scale=0.5, size=5)))
    else:
        q, v = double_state(rng)
        sim.reset(SimState(q=q, v=v, mode=Mode.DOUBLE))
    return sim


def numpy_rk4(f, x0, h):
    k1 = f(x0)
    k2 = f(x0 + 0.5 * h * k1)
    k3 = f(x0 + 0.5 * h * k2)
    k4 = f(x0 + h * k3)
    return x0 + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)


def test_rk4_stages_equal_a_numpy_rk4_in_single_support():
    sim = workspace_sim()
    tau = np.array([5.0, -20.0, 3.0, 10.0, -7.0])
    sim._tau[:] = tau
    x0 = sim._x.copy()
    h = 1e-3  # larger than the period: the stages matter

    def f(x):
        return np.concatenate([x[5:], BIPED.forward_dynamics(x[:5], x[5:], tau)])

    ref = numpy_rk4(f, x0, h)
    pk.rk4_begin(sim._tab, h, False)
    for _ in range(4):
        pin.aba(sim._model, sim._data, sim._qs, sim._vs, sim._tau)
        sq = pk.rk4_stage(sim._tab)
    np.testing.assert_allclose(sim._ws.xn, ref, rtol=1e-13, atol=1e-14)
    assert sq == pytest.approx(ref @ ref, rel=1e-12)
    np.testing.assert_array_equal(sim._x, x0)  # x itself is not moved
    assert math.isnan(pk.rk4_stage(sim._tab))  # past the last stage: refused


def test_rk4_stage_in_double_support_closes_the_chain():
    """Stages through `_rk4` against a numpy RK4 of the closed-chain flow (IK of each
    stage's front leg, eq. (9) rates): same x(h), the front foot kept."""
    sim = workspace_sim(Mode.DOUBLE)
    tau = BIPED.gravity_torque(sim._q)
    sim._tau[:] = tau
    fx, fz = sim._w[pk.FRONT : pk.FRONT + 2]
    x0 = sim._x.copy()
    h = 1e-3

    def f(x):
        q, v = x[:5].copy(), x[5:].copy()
        BIPED.fast.front_leg_ik(q, fx, fz)
        BIPED.fast.chain_velocity(q, v)
        qdd, _ = BIPED.fast.closed_chain_dynamics(q, v.copy(), tau, "kkt")
        return np.concatenate([v, qdd])

    k1 = f(x0)
    k2 = f(x0 + 0.5 * h * k1)
    k3 = f(x0 + 0.5 * h * k2)
    k4 = f(x0 + h * k3)
    ref = x0 + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    q, v = ref[:5].copy(), ref[5:].copy()
    BIPED.fast.front_leg_ik(q, fx, fz)
    BIPED.fast.chain_velocity(q, v)
    sim._cached, sim._prepared = False, None  # stage 0 evaluated here too
    assert sim._rk4(h)
    np.testing.assert_allclose(sim._qn, q, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(sim._vn, v, rtol=1e-10, atol=1e-11)
    np.testing.assert_allclose(BIPED.swing_foot(sim._qn), [fx, fz], atol=1e-13)


@pytest.mark.parametrize("mode", [Mode.SINGLE, Mode.DOUBLE])
def test_sample_forces_equal_contact_forces(mode):
    """The sample's forces, qdd, CoM and energy against `contacts.contact_forces`."""
    sim = workspace_sim(mode)
    tau = np.array([30.0, -60.0, 10.0, 25.0, -40.0])
    sim._tau[:] = tau
    q, v = sim._q.copy(), sim._v.copy()
    sim._row_address = sim._log.row_address()  # a logged sample: with its kinetic energy
    status = sim._contact_forces()
    qdd, f_stance, f_front = contact_forces(BIPED, q, v, tau, mode, "kkt", [], np.zeros(2))
    w = sim._w
    np.testing.assert_allclose(w[pk.F : pk.F + 2], f_stance, rtol=1e-10, atol=1e-8)
    np.testing.assert_allclose(w[pk.F + 2 : pk.F + 4], f_front, rtol=1e-10, atol=1e-8)
    np.testing.assert_allclose(w[pk.QDD0 : pk.QDD0 + 5], qdd, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(w[pk.COM : pk.COM + 2], BIPED.com(q), rtol=1e-13)
    np.testing.assert_allclose(w[pk.COM + 2 : pk.COM + 4], BIPED.com_velocity(q, v), rtol=1e-12)
    assert w[pk.KE] == pytest.approx(BIPED.kinetic_energy(q, v), rel=1e-13)
    assert sim._log.t[-1] == sim._t and sim._log.kinetic[-1] == w[pk.KE]  # its row
    assert status & pk.FINITE
    assert bool(status & pk.STANCE_PULLS) == (f_stance[1] < 0.0)


def test_row_kernel_equals_simlog_append():
    sim = workspace_sim()
    sim._tau[:] = np.arange(5.0)
    sim._contact_forces()
    log = SimLog(chunk=2)
    for _ in range(3):  # across a chunk boundary
        pk.row(sim._tab, log.row_address(), 0.25)
    w, stance = sim._w, sim._stance
    com = stance + w[pk.COM : pk.COM + 2]
    ref = SimLog()
    ref.append(0.25, sim._q, sim._v, sim._tau, 1, 0, com, w[pk.COM + 2 : pk.COM + 4],
               w[pk.F : pk.F + 2], w[pk.F + 2 : pk.F + 4], w[pk.KE], BIPED.mass * BIPED.g
               * com[1], stance)  # fmt: skip
    assert len(log) == 3
    for i in range(3):
        np.testing.assert_array_equal(log.table()[i], ref.table()[0])


def test_guard_values_equal_their_definitions():
    """Single support on a terrain step, then double support (`HybridSimulator` docs)."""
    terrain = Terrain(edges=(-0.2, 0.1), heights=(0.05, 0.0, -0.03))
    cfg = SimConfig(strict_unilateral=True, strict_friction=True, mu=0.7)
    tol = cfg.force_tolerance
    for mode in (Mode.SINGLE, Mode.DOUBLE):
        sim = workspace_sim(mode, cfg, terrain)
        q, v = sim._q.copy(), sim._v.copy()
        sim._guards(pk.X, sim._probe_x)
        g = sim._ws.guard_values()
        fs, ff = sim._w[pk.FG : pk.FG + 2], sim._w[pk.FG + 2 : pk.FG + 4]
        assert g[2] == pytest.approx(BIPED.com(q)[1] - cfg.fall_height, abs=1e-15)
        assert g[3] == q[1]
        if mode is Mode.SINGLE:
            foot = sim._stance + BIPED.swing_foot(q)
            height = foot[1] - terrain.height(foot[0])
            armed = sim._armed
            assert g[0] == (pytest.approx(height, abs=1e-15) if armed else 1.0)
            assert g[1] == (1.0 if armed else pytest.approx(height + 1e-6, abs=1e-15))
            assert g[4] == -q[3]
            assert g[5] == 1.0 and g[7] == 1.0 and g[9] == 1.0
        else:
            fx, fz = sim._w[pk.FRONT : pk.FRONT + 2]
            assert g[4] == 1.0 - BIPED.fast.front_leg_reach(q, fx, fz)[0]
            assert g[5] == fs[1]  # take-off: the rear normal force
            assert g[6] == 1.0  # the rear foot takes off instead
            assert g[7] == ff[1] + tol  # strict: past the force tolerance
            assert g[9] == (cfg.mu * ff[1] - abs(ff[0]) + tol if ff[1] > 0 else 1.0)
        assert g[8] == (cfg.mu * fs[1] - abs(fs[0]) + tol if fs[1] > 0 else 1.0)
        _, f_stance, _ = contact_forces(BIPED, q, v, sim._tau, mode, "kkt", [], np.zeros(2))
        np.testing.assert_allclose(fs, f_stance, rtol=1e-10, atol=1e-8)


def test_hold_torque_rejects_a_non_finite_torque():
    sim = workspace_sim()
    before = sim._tau.copy()
    for bad in ([np.nan, 0, 0, 0, 0], [0, 0, np.inf, 0, 0], [1e200, 0, 0, 0, 0]):
        assert not pk.hold_torque(sim._tab, np.array(bad, dtype=float))
        np.testing.assert_array_equal(sim._tau, before)
    tau = np.arange(10.0)[::2]  # a strided view is read as well
    assert pk.hold_torque(sim._tab, tau)
    np.testing.assert_array_equal(sim._tau, tau)


def test_rk4_finish_equals_the_last_stage_and_the_guards():
    """The plain period's last kernel: XN and its guards as `rk4_stage` then `guards`."""
    results = []
    for merged in (False, True):
        sim = workspace_sim()
        sim._tau[:] = BIPED.gravity_torque(sim._q)
        m, d, tab = sim._model, sim._data, sim._tab
        pk.rk4_begin(tab, 1e-4, False)
        for _ in range(3):
            pin.aba(m, d, sim._qs, sim._vs, sim._tau)
            pk.rk4_stage(tab)
        q_early = sim._qn.copy()  # set by the third stage
        pin.aba(m, d, sim._qs, sim._vs, sim._tau)
        if merged:
            pin.framesForwardKinematics(m, d, sim._qn)
            pin.centerOfMass(m, d, pin.KinematicLevel.POSITION, False)
            bits = pk.rk4_finish(tab, sim._probe_end)
        else:
            pk.rk4_stage(tab)
            np.testing.assert_array_equal(sim._qn, q_early)
            pin.framesForwardKinematics(m, d, sim._qn)
            pin.centerOfMass(m, d, pin.KinematicLevel.POSITION, False)
            bits = pk.guards(tab, sim._probe_end)
        results.append((bits, sim._ws.xn.copy(), sim._ws.guard_values()))
    assert results[0][0] == results[1][0]
    np.testing.assert_array_equal(results[0][1], results[1][1])
    assert results[0][2] == results[1][2]
    assert pk.rk4_finish(tab, sim._probe_end) == pk.DIVERGED  # no stage left: refused


def test_a_step_end_s_closed_chain_terms_serve_the_next_sample():
    """`double_solve` from the terms STOREd at a state equals a fresh solve there."""
    sim = workspace_sim(Mode.DOUBLE)
    w, tab = sim._w, sim._tab
    sim._tau[:] = BIPED.gravity_torque(sim._q)
    drift, r = sim._double_terms(sim._q, sim._v, pk.X, False, None)
    pk.double_solve(tab, drift.vector, r, pk.STORE)
    fresh = w[pk.ACC : pk.LAM + 2].copy()
    sim._tau[:] += 10.0  # a new torque at the next sample
    pin.crba(sim._model, sim._data, sim._qn)  # pinocchio's Data moved on meanwhile
    pk.double_solve(tab, np.zeros(6), np.zeros(5), pk.CACHED)
    cached = w[pk.ACC : pk.LAM + 2].copy()
    drift, r = sim._double_terms(sim._q, sim._v, pk.X, False, None)
    pk.double_solve(tab, drift.vector, r, 0)
    np.testing.assert_array_equal(cached, w[pk.ACC : pk.LAM + 2])
    assert not np.array_equal(cached, fresh)


def test_the_frame_drift_equals_pinocchio_s_classical_acceleration():
    """`double_solve`'s FRAME_DRIFT (the swing foot's Jdot qd from pinocchio's joint data,
    what `rk4_stage_double` uses) equals getFrameClassicalAcceleration exactly, after
    computeAllTerms and after forwardKinematics(q, v, 0) (the loaded path), and so
    does the solve."""
    sim = workspace_sim(Mode.DOUBLE)
    m, d, w, tab = sim._model, sim._data, sim._w, sim._tab
    sim._tau[:] = BIPED.gravity_torque(sim._q)
    rng = np.random.default_rng(11)
    for k in range(200):
        q, v = rng.uniform(-3.0, 3.0, 5), rng.normal(scale=3.0, size=5)
        if k % 2:
            pin.computeAllTerms(m, d, q, v)
        else:
            pin.crba(m, d, q)
            pin.nonLinearEffects(m, d, q, v)
            pin.forwardKinematics(m, d, q, v, np.zeros(5))
        drift = pin.getFrameClassicalAcceleration(m, d, SW, LWA)
        pk.double_solve(tab, drift.vector, sim._nle, 0)
        ref = w[pk.ACC : pk.LAM + 2].copy()
        pk.double_solve(tab, np.zeros(0), sim._nle, pk.FRAME_DRIFT | pk.STORE)
        np.testing.assert_array_equal(w[pk.C_DRIFT : pk.C_DRIFT + 2], drift.linear[[0, 2]])
        np.testing.assert_array_equal(w[pk.ACC : pk.LAM + 2], ref)


def test_the_kinetic_energy_and_the_guards_com_equal_pinocchio_s():
    """The sample's kinetic energy (`_kinetic_energy`, from data.v) and the fall guard's
    CoM from the kinematics (`guard_code`'s CoM flag, `_com_position`, from data.liMi)
    equal computeKineticEnergy and centerOfMass(POSITION) exactly, on random states."""
    sim = workspace_sim()
    m, d, w, tab = sim._model, sim._data, sim._w, sim._tab
    rng = np.random.default_rng(12)
    log = SimLog()
    probe, probe_com = pk.guard_code(pk.X, pk.F, 0), pk.guard_code(pk.X, pk.F, 0, com=True)
    for _ in range(200):
        sim._q[:], sim._v[:] = rng.uniform(-3.0, 3.0, 5), rng.normal(scale=3.0, size=5)
        pin.centerOfMass(m, d, sim._q, sim._v, rng.normal(size=5), False)
        pk.sample(tab, sim._tau, 0, log.row_address(), 0.0, 1e-4)
        assert w[pk.KE] == pin.computeKineticEnergy(m, d)
        pin.framesForwardKinematics(m, d, sim._q)
        pin.centerOfMass(m, d, pin.KinematicLevel.POSITION, False)
        pk.guards(tab, probe)
        ref = sim._ws.guard_values()
        d.com[0][:] = np.nan  # not read with the CoM flag
        pk.guards(tab, probe_com)
        assert sim._ws.guard_values() == ref
