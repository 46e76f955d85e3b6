"""Every solver's torques on the bench states equal the recorded pre-rewrite reference.

``tests/fixtures/solver_torques.npz`` holds, per solver and phase of
``biped_scenario(n_states=20)``, the tau and qdd the solvers gave before the rewrite of
their per-tick code (``tests/fixtures/record_solver_torques.py``, which says when to
re-record: almost never). The solvers here are driven with the recorded states and
targets, each (solver, phase) a new solver over the states in order, and must agree to
1e-9 relative per state (atol 1e-9 of the largest |value| of that state).
"""

from __future__ import annotations

import numpy as np
import pytest
import scripts

rec = scripts.load("tests/fixtures/record_solver_torques.py")

RTOL = 1e-9


@pytest.fixture(scope="module")
def recorded():
    return scripts.arrays(rec.PATH)


@pytest.fixture(scope="module")
def scenario(recorded):
    sc = rec.scenario()
    rec.use_states(sc, recorded)
    return sc


def test_fixture_covers_every_solver_and_phase(recorded):
    for phase in rec.PHASES:
        n = len(recorded[f"{phase}/q"])
        assert n == rec.N_STATES
        for solver in rec.SOLVERS:
            assert recorded[f"{solver}/{phase}/tau"].shape == (n, 5)
            assert recorded[f"{solver}/{phase}/qdd"].shape == (n, 5)
    assert set(recorded["single/contacts"]) == {""}
    assert set(recorded["double/contacts"]) == {"swing_foot"}


def test_bench_scenario_still_gives_the_recorded_states(recorded):
    """If this fails, the scenario changed (not the solvers): the solver test below still
    runs on the recorded states and targets."""
    now = rec.states_arrays(rec.scenario())
    assert set(now) == {k for k in recorded if k.split("/")[0] in rec.PHASES}
    for key, value in now.items():
        if value.dtype.kind == "U":
            np.testing.assert_array_equal(value, recorded[key], err_msg=key)
        else:
            np.testing.assert_allclose(value, recorded[key], rtol=1e-12, atol=1e-12, err_msg=key)


@pytest.mark.filterwarnings("ignore::wbc.exceptions.ConstraintIgnoredWarning")  # the QPs' stacks
@pytest.mark.parametrize("phase", rec.PHASES)
@pytest.mark.parametrize("solver", rec.SOLVERS)
def test_solver_matches_the_recorded_reference(scenario, recorded, solver, phase):
    tau, qdd = rec.solve_sequence(scenario, solver, phase)
    for name, now in (("tau", tau), ("qdd", qdd)):
        ref = recorded[f"{solver}/{phase}/{name}"]
        for i, (a, b) in enumerate(zip(now, ref, strict=True)):
            np.testing.assert_allclose(
                a, b, rtol=RTOL, atol=RTOL * np.abs(b).max(),
                err_msg=f"{solver} {phase} state {i}: {name}",
            )  # fmt: skip
