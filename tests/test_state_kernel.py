"""The State buffer kernel (`wbc.kernels.state.gather`) against pinocchio's own functions.

The kernel derives the frames' placements, LOCAL_WORLD_ALIGNED Jacobians and classical
accelerations (Jdot v) and the CoM drift from the joints' data; pinocchio's frame
functions and centerOfMass(ACCELERATION) are the independent reference, on the planar
biped (fixed base) and on pinocchio's sample humanoid (free flyer, 3-D, branched).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc.model import RobotModel
from wbc.sim.biped import FRAMES, build_model

LWA = pin.LOCAL_WORLD_ALIGNED


def _humanoid() -> tuple[pin.Model, tuple[str, ...]]:
    model = pin.buildSampleModelHumanoid()
    names = ("rleg_effector_body", "lleg_effector_body", "rarm_effector_body", "chest2_body")
    return model, names


CASES = {"biped": lambda: (build_model(), FRAMES), "humanoid": _humanoid}


@pytest.mark.parametrize("case", CASES)
def test_gather_equals_pinocchio_frame_functions(case: str) -> None:
    model, frames = CASES[case]()
    robot = RobotModel(model, frames=frames)
    rng = np.random.default_rng(7)
    data = model.createData()
    for _ in range(5):
        q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
        v = rng.uniform(-2.0, 2.0, model.nv)
        s = robot.update(q, v)
        pin.computeAllTerms(model, data, q, v)
        pin.updateFramePlacements(model, data)
        pin.centerOfMass(model, data, pin.ACCELERATION, False)
        scale = max(1.0, float(np.abs(s.J_com).max()))
        np.testing.assert_array_equal(s.q, q)
        np.testing.assert_array_equal(s.v, v)
        np.testing.assert_allclose(s.M, data.M, rtol=0, atol=0)
        np.testing.assert_allclose(s.h, data.nle, rtol=0, atol=0)
        np.testing.assert_allclose(s.com_drift, data.acom[0], rtol=0, atol=1e-12 * scale)
        for name in frames:
            fid = model.getFrameId(name)
            f = s.frame(name)
            np.testing.assert_allclose(f.pos, data.oMf[fid].translation, atol=1e-12)
            np.testing.assert_allclose(f.rot, data.oMf[fid].rotation, atol=1e-12)
            J = pin.getFrameJacobian(model, data, fid, LWA)
            np.testing.assert_allclose(f.J, J, atol=1e-12)
            a = pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector
            np.testing.assert_allclose(f.drift, a, atol=1e-11 * max(1.0, np.abs(a).max()))


def test_states_are_snapshots() -> None:
    """A State keeps its numbers when the model is updated again (its own buffer)."""
    robot = RobotModel(build_model(), frames=FRAMES)
    q = np.array([1.4, 0.4, 2.9, -0.4, -0.23])
    s1 = robot.update(q, np.zeros(5))
    pos = s1.frame("swing_foot").pos.copy()
    M = s1.M.copy()
    q[0] += 0.3  # the caller's array changes too: the State copied it
    robot.update(q, np.ones(5))
    np.testing.assert_array_equal(s1.frame("swing_foot").pos, pos)
    np.testing.assert_array_equal(s1.M, M)
    assert s1.q[0] == pytest.approx(1.4)
