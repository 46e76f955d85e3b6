"""The closed loop: controller + plant, stepped together; typed failure outcomes."""

from __future__ import annotations

import numpy as np
import pytest

from wbc.exceptions import InvalidParameterError, NoSolutionFound
from wbc.sim.bench import HOLD_POSTURE, WALK_POSTURE, HoldPD, SteppingPD
from wbc.sim.hybrid import EventKind, HybridSimulator, Outcome, SimState
from wbc.sim.loop import ClosedLoop

ZERO = np.zeros(5)


def test_run_equals_stepping_the_plant_by_hand() -> None:
    state0 = SimState(q=WALK_POSTURE, v=ZERO)
    log = ClosedLoop(SteppingPD(), HybridSimulator()).run(state0, 0.05)
    sim, controller = HybridSimulator(), SteppingPD()
    sim.reset(state0)
    for _ in range(500):
        sim.step(controller(sim.state.t, sim.state))
    by_hand = sim.finish()
    assert log.outcome is by_hand.outcome is Outcome.OK
    np.testing.assert_array_equal(log.q, by_hand.q)
    np.testing.assert_array_equal(log.tau, by_hand.tau)


def test_max_steps_stops_at_the_touchdown_period() -> None:
    log = ClosedLoop(SteppingPD()).run(SimState(q=WALK_POSTURE, v=ZERO), 5.0, max_steps=1)
    touchdowns = log.events_of(EventKind.TOUCHDOWN)
    assert len(touchdowns) == 1 and log.outcome is Outcome.OK
    assert log.t[-1] - touchdowns[0].t <= HybridSimulator().config.control_period + 1e-12


def test_a_controller_error_is_a_typed_outcome() -> None:
    calls = []

    def failing(t, s):
        calls.append(t)
        if len(calls) == 3:
            raise NoSolutionFound("level 0 infeasible")
        return HoldPD(HOLD_POSTURE)(t, s)

    log = ClosedLoop(failing).run(SimState(q=HOLD_POSTURE, v=ZERO), 1.0)
    assert log.outcome is Outcome.CONTROLLER_FAILURE
    (end,) = log.events_of(EventKind.END)
    assert end.details["error"] == "NoSolutionFound"
    assert "level 0 infeasible" in end.details["message"]
    assert len(calls) == 3


def test_a_bug_in_the_controller_propagates() -> None:
    def buggy(t, s):
        raise ZeroDivisionError("bug")

    with pytest.raises(ZeroDivisionError):
        ClosedLoop(buggy).run(SimState(q=HOLD_POSTURE, v=ZERO), 1.0)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: ClosedLoop("x"), "controller must be callable"),
        (lambda: ClosedLoop(HoldPD(HOLD_POSTURE), plant="x"), "plant must be a HybridSimulator"),
        (
            lambda: ClosedLoop(HoldPD(HOLD_POSTURE)).run(
                SimState(q=HOLD_POSTURE, v=ZERO), 1, max_steps=0
            ),
            "max_steps",
        ),
        (
            lambda: ClosedLoop(HoldPD(HOLD_POSTURE)).run(SimState(q=HOLD_POSTURE, v=ZERO), -1.0),
            "t_final",
        ),
    ],
)
def test_bad_input(make, match) -> None:
    with pytest.raises(InvalidParameterError, match=match):
        make()
