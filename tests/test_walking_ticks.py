"""The walking controller's torques over one closed-loop step equal the recorded ones.

``tests/fixtures/walking_ticks.npz`` (``tests/fixtures/record_walking_ticks.py``, which
says when to re-record) holds, per solver, every 20th torque of a 0.6 s closed loop from
the SLIP's VLO fixed point (touchdown, double support, take-off, swing), the periods of
its take-off requests and its events. A change of the controller's behaviour anywhere
in the step shows here within a second per solver; the torques must agree to 1e-9 of
their largest.
"""

from __future__ import annotations

import numpy as np
import pytest
import scripts

from wbc.tasks.walking import slip_gait

rec = scripts.load("tests/fixtures/record_walking_ticks.py")

RTOL = 1e-9


@pytest.fixture(scope="module")
def recorded():
    return scripts.arrays(rec.PATH)


@pytest.fixture(scope="module")
def gait():
    return slip_gait()


def _check(got: dict, recorded: dict, solver: str) -> None:
    ref = {k.split("/", 1)[1]: v for k, v in recorded.items() if k.startswith(f"{solver}/")}
    np.testing.assert_array_equal(got["period"], ref["period"])
    np.testing.assert_array_equal(got["takeoff"], ref["takeoff"])
    np.testing.assert_array_equal(got["event_kind"], ref["event_kind"])
    np.testing.assert_allclose(got["event_t"], ref["event_t"], rtol=0.0, atol=1e-9)
    scale = float(np.abs(ref["tau"]).max())
    np.testing.assert_allclose(got["tau"], ref["tau"], rtol=0.0, atol=RTOL * scale)


@pytest.mark.parametrize("solver", rec.SOLVERS)
def test_the_walking_step_gives_the_recorded_torques(recorded, gait, solver):
    got = rec.run(solver, gait)
    assert {"TOUCHDOWN", "TAKEOFF"} <= set(got["event_kind"])  # the step is covered
    assert len(got["takeoff"]) >= 1  # the controller asked for the take-off
    _check(got, recorded, solver)


def test_the_check_can_fail(recorded):
    """A torque off by 1e-8 of the largest, or a take-off request a period later, is caught."""
    ref = {k.split("/", 1)[1]: v for k, v in recorded.items() if k.startswith("fl/")}
    off = dict(ref, tau=ref["tau"] + 1e-8 * np.abs(ref["tau"]).max() * (np.arange(5) == 2))
    with pytest.raises(AssertionError):
        _check(off, recorded, "fl")
    moved = dict(ref, takeoff=ref["takeoff"] + 1)
    with pytest.raises(AssertionError):
        _check(moved, recorded, "fl")
