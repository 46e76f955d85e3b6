"""Tests of wbc.model: the per-tick State, its finite differences, and the base reaction."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc.exceptions import InvalidParameterError, ShapeError, UnknownNameError
from wbc.model import Contact, RobotModel, axis_selector
from wbc.sim import biped

MODEL = biped.build_model()
BASE = Contact("stance_foot", axes=(0, 2), mu=0.7)
ROBOT = RobotModel(
    MODEL,
    frames=("hip", "swing_foot", "trunk_tip"),
    contacts=[Contact("swing_foot", axes=(0, 2))],
    base_contact=BASE,
)
RNG = np.random.default_rng(3)


def random_state() -> tuple[np.ndarray, np.ndarray]:
    return biped.STANDING + RNG.uniform(-0.6, 0.6, 5), RNG.uniform(-2.0, 2.0, 5)


def test_state_matches_pinocchio() -> None:
    q, v = random_state()
    s = ROBOT.update(q, v, ())  # single support: no active contact
    d = MODEL.createData()
    np.testing.assert_allclose(s.M, pin.crba(MODEL, d, q), atol=1e-12)
    np.testing.assert_allclose(s.M, s.M.T, atol=0)
    np.testing.assert_allclose(s.h, pin.rnea(MODEL, d, q, v, np.zeros(5)), atol=1e-10)
    np.testing.assert_allclose(s.g, pin.computeGeneralizedGravity(MODEL, d, q), atol=1e-10)
    np.testing.assert_allclose(s.com, pin.centerOfMass(MODEL, d, q), atol=1e-12)
    np.testing.assert_allclose(s.com_vel, s.J_com @ v, atol=1e-12)
    np.testing.assert_allclose(s.Minv @ s.M, np.eye(5), atol=1e-9)
    np.testing.assert_allclose(s.solve_M(s.h), np.linalg.solve(s.M, s.h), atol=1e-9)
    assert s.nv == 5 and s.na == 5 and s.nk == 0 and s.nx == 10
    assert s.mass == pytest.approx(biped.BipedParams().total_mass)


def test_state_arrays_are_owned() -> None:
    """A later update must not change an earlier State (pinocchio reuses its Data)."""
    q, v = random_state()
    s = ROBOT.update(q, v)
    saved = (s.M.copy(), s.h.copy(), s.com.copy(), s.frame("hip").pos.copy())
    q[:] += 0.3  # the caller's arrays may change too
    ROBOT.update(q, v)
    np.testing.assert_array_equal(s.M, saved[0])
    np.testing.assert_array_equal(s.h, saved[1])
    np.testing.assert_array_equal(s.com, saved[2])
    np.testing.assert_array_equal(s.frame("hip").pos, saved[3])


def _path(q: np.ndarray, v: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """q(t) = q + v t (so qdd = 0), velocity v."""
    return q + v * t, v


@pytest.mark.parametrize("contacts", [(), ("swing_foot",)])
def test_jacobians_and_drifts_by_finite_differences(contacts: tuple[str, ...]) -> None:
    """J = d pos / dq and Jdot v = d/dt (J v) along q + v t, for the CoM and every frame."""
    q, v = random_state()
    eps = 1e-6
    s = ROBOT.update(q, v, contacts)
    sp, sm = (ROBOT.update(*_path(q, v, t)) for t in (eps, -eps))
    np.testing.assert_allclose((sp.com - sm.com) / (2 * eps), s.J_com @ v, atol=1e-7)
    np.testing.assert_allclose((sp.com_vel - sm.com_vel) / (2 * eps), s.com_drift, atol=1e-6)
    for name in ROBOT.frame_names:
        f, fp, fm = s.frame(name), sp.frame(name), sm.frame(name)
        np.testing.assert_allclose((fp.pos - fm.pos) / (2 * eps), f.J[:3] @ v, atol=1e-7)
        np.testing.assert_allclose((fp.vel - fm.vel) / (2 * eps), f.drift, atol=1e-6)
        # angular: R' = [omega]x R
        dR = (fp.rot - fm.rot) / (2 * eps)
        W = dR @ f.rot.T
        np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], f.vel[3:], atol=1e-7)
    if contacts:
        np.testing.assert_allclose(s.Jc, s.frame("swing_foot").J[[0, 2]], atol=0)
        np.testing.assert_allclose(s.contact_drift, s.frame("swing_foot").drift[[0, 2]], atol=0)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_raises(bad: float) -> None:
    q, v = random_state()
    for qq, vv in ((q.copy(), v), (q, v.copy())):
        (qq if qq is not q else vv)[2] = bad
        with pytest.raises(InvalidParameterError, match="finite"):
            ROBOT.update(qq, vv)


def test_input_shapes_and_types() -> None:
    q, v = random_state()
    with pytest.raises(ShapeError, match=r"shape \(5\)"):
        ROBOT.update(q[:4], v)
    s = ROBOT.update(list(q), tuple(v))  # sequences are converted
    np.testing.assert_allclose(s.q, q)
    s32 = ROBOT.update(q.astype(np.float32), v)
    assert s32.q.dtype == np.float64


def test_unknown_names_list_the_available_ones() -> None:
    with pytest.raises(UnknownNameError) as err:
        RobotModel(MODEL, frames=("nose",))
    assert "hip" in err.value.available and "nose" in str(err.value)
    with pytest.raises(UnknownNameError, match="swing_foot"):
        ROBOT.update(*random_state(), contacts=("left_hand",))
    s = ROBOT.update(*random_state(), contacts=())
    with pytest.raises(UnknownNameError, match="trunk_tip"):
        s.frame("knee")
    with pytest.raises(UnknownNameError):
        s.force_map("swing_foot")  # not active in single support


def test_contact_validation() -> None:
    with pytest.raises(InvalidParameterError):
        Contact("f", axes=(0, 3))
    with pytest.raises(InvalidParameterError):
        Contact("f", axes=(0, 1), normal_axis=2)
    with pytest.raises(InvalidParameterError):
        Contact("f", mu=-0.1)
    c = Contact("f", axes=(2, 0))
    assert c.axes == (0, 2) and c.normal_index == 1 and c.tangent_indices == (0,)
    with pytest.raises(InvalidParameterError, match="universe"):
        RobotModel(MODEL, base_contact=Contact("swing_foot", axes=(0, 2)))
    with pytest.raises(InvalidParameterError, match="actuation"):
        RobotModel(MODEL, actuation=2 * np.eye(5))


def test_axis_selector() -> None:
    a = np.arange(6.0)
    assert axis_selector((0, 2)) == slice(0, 3, 2)
    np.testing.assert_array_equal(a[axis_selector((3, 4, 5))], [3, 4, 5])
    np.testing.assert_array_equal(a[axis_selector((0, 1, 5))], [0, 1, 5])
    np.testing.assert_array_equal(a[axis_selector((4,))], [4])


def _rnea_base_force(q, v, qdd, lam, s) -> np.ndarray:
    """Independent check: the force joint 1 transmits from the ground, by pinocchio's rnea
    with the swing-foot contact force as an external force."""
    d = MODEL.createData()
    pin.forwardKinematics(MODEL, d, q)
    pin.updateFramePlacements(MODEL, d)
    fext = [pin.Force.Zero() for _ in range(MODEL.njoints)]
    if lam.size:
        fid = MODEL.getFrameId("swing_foot")
        jid = MODEL.frames[fid].parentJoint
        F = np.array([lam[0], 0.0, lam[1]])
        p = d.oMf[fid].translation
        world = pin.Force(F, np.cross(p, F))  # at the world origin
        fext[jid] = d.oMi[jid].actInv(world)
    pin.rnea(MODEL, d, q, v, qdd, fext)
    return d.oMi[1].act(d.f[1]).linear[[0, 2]]


@pytest.mark.parametrize("double", [False, True])
def test_base_reaction_equals_rnea_root_force(double: bool) -> None:
    q, v = random_state()
    contacts = ("swing_foot",) if double else ()
    s = ROBOT.update(q, v, contacts)
    qdd = RNG.uniform(-5, 5, 5)
    lam = RNG.uniform(-100, 300, 2) if double else np.zeros(0)
    tau = s.M @ qdd + s.h - s.Jc.T @ lam  # the dynamics hold
    x = np.concatenate((qdd, tau, lam))
    A, b = s.force_map("stance_foot")
    assert A.shape == (2, s.nx)
    np.testing.assert_allclose(A @ x + b, _rnea_base_force(q, v, qdd, lam, s), atol=1e-8)
    forces = s.contact_forces(x)
    assert list(forces) == [*contacts, "stance_foot"]
    np.testing.assert_allclose(forces["stance_foot"], A @ x + b)
    if double:
        np.testing.assert_array_equal(forces["swing_foot"], lam)


def test_base_reaction_at_rest_carries_the_weight() -> None:
    s = ROBOT.update(biped.STANDING, np.zeros(5))
    A, b = s.force_map("stance_foot")
    np.testing.assert_allclose(A @ np.zeros(s.nx) + b, [0.0, s.mass * 9.81], atol=1e-9)


def test_state_memo_computes_once() -> None:
    s = ROBOT.update(*random_state())
    calls = []
    assert s.memo("x", lambda st: calls.append(1) or 42) == 42
    assert s.memo("x", lambda st: calls.append(1) or 43) == 42
    assert calls == [1]
