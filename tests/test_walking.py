"""Closed-loop walking on the SLIP template (tasks/walking.py, wbc/apps/walk.py)."""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import replace

import numpy as np
import pytest

from wbc import cli
from wbc.apps.walk import walk
from wbc.exceptions import InvalidParameterError, UnknownNameError
from wbc.sim.hybrid import EventKind, Mode, Outcome, SimConfig
from wbc.sim.slip_poincare import gait_metrics
from wbc.tasks.walking import (
    SOLVER_DEFAULTS,
    WalkingController,
    WalkingParams,
    initial_state,
    slip_gait,
)

QUIET = {"progress": lambda _line: None}


@pytest.fixture(scope="module")
def gait():
    return slip_gait()


SOLVERS = ("fl", "nullspace", "wqp", "hqp")


@pytest.fixture(scope="module")
def runs(gait):
    """Three steps per solver, each with its `WalkingParams.for_solver` settings."""
    return {s: walk(WalkingParams.for_solver(s), 3, gait=gait, **QUIET) for s in SOLVERS}


def test_gait_is_the_stable_symmetric_fixed_point(gait):
    fp = gait.fixed_point
    assert fp.stable and abs(fp.theta) < 1e-8
    assert gait.beta_touchdown < math.pi / 2 < gait.beta_takeoff  # CoM ahead / behind
    assert np.linalg.norm(gait.takeoff_offset) == pytest.approx(gait.params.l0, rel=1e-9)


def test_initial_state_matches_the_slip_vlo(gait):
    c = WalkingController(gait=gait)
    s0 = initial_state(c)
    st = c.robot.update(s0.q, s0.v)
    assert st.com[[0, 2]] == pytest.approx([0.0, gait.fixed_point.z], abs=1e-9)
    assert np.linalg.norm(st.com_vel[[0, 2]]) == pytest.approx(gait.speed, rel=1e-9)
    e, J, _ = c.swing.residual(st)
    assert np.abs(e).max() < 1e-9 and np.abs(J @ st.v).max() < 1e-9  # xi = 0, xi_dot = 0


def test_controller_labels_legs_by_the_measured_stance_leg(gait):
    """The per-leg log follows `SimState.stance_leg` (the plant's), not its own count."""
    c = WalkingController(gait=gait)
    s0 = initial_state(c)
    for leg in (1, 0):
        out = c(0.0, replace(s0, stance_leg=leg))
        force = c.log.leg_force[-1]
        assert force[leg] > 0.0 and force[1 - leg] == 0.0 and not out.request_takeoff


@pytest.mark.parametrize("solver", SOLVERS)
def test_steps_with_the_expected_phase_sequence(runs, solver):
    r = runs[solver]
    assert r.outcome is Outcome.OK, r.outcome
    kinds = [e.kind for e in r.log.events if e.kind in (EventKind.TOUCHDOWN, EventKind.TAKEOFF)]
    assert len(kinds) >= 6
    assert kinds[0] is EventKind.TOUCHDOWN
    assert all(a is not b for a, b in itertools.pairwise(kinds))  # they alternate
    assert all(e.details["reason"] == "requested" for e in r.log.events_of(EventKind.TAKEOFF))
    assert set(np.unique(r.log.mode)) == {int(Mode.SINGLE), int(Mode.DOUBLE)}
    assert r.steps_completed >= 3
    # the VLO at t = 0 counts only when the CLIK start leaves the CoM a round-off
    # behind the stance foot (wbc.sim.gait asks x_G - x_S < 0 strictly); the
    assert len(r.steps) == 3


@pytest.mark.parametrize("solver", SOLVERS)
def test_default_swing_is_the_papers_design(runs, solver, gait):
    """Sec. III-C: the foot reaches its place relative to the CoM (the angle of attack)
    before touchdown and lands with the CoM's velocity, so every impact takes a few J
    (eq. (6)) and the leg lands at pi - alpha, at about l0 (its spring unloaded)."""
    assert WalkingParams.for_solver(solver).landing == "com"
    r = runs[solver]
    assert len(r.steps) == 3
    for s in r.steps:
        assert s.touchdown_leg_angle == pytest.approx(math.pi - gait.params.alpha, abs=0.01)
        assert s.touchdown_leg_length == pytest.approx(gait.params.l0, abs=5e-3)
        assert 2.0 < s.impact_energy_loss < 10.0, s.impact_energy_loss
    for e in r.log.events_of(EventKind.TOUCHDOWN):  # the foot moves with the CoM
        assert e.details["foot_velocity"][0] > 1.0, e.details["foot_velocity"]


def test_the_soft_landing_extension_takes_less_energy(runs, gait):
    """``landing="ground"`` (beyond the paper) lands the foot at 5 cm/s relative to the
    ground: a smaller impact loss than the paper's design, a leg a little off l0."""
    soft = walk(WalkingParams(solver="fl", landing="ground"), 3, gait=gait, **QUIET)
    losses = [s.impact_energy_loss for s in soft.steps]
    paper = [s.impact_energy_loss for s in runs["fl"].steps]
    assert max(losses) < 1.5 < 2.0 < min(paper), (losses, paper)
    tds = [r.log.events_of(EventKind.TOUCHDOWN)[:3] for r in (soft, runs["fl"])]
    for soft_td, paper_td in zip(*tds, strict=True):
        # the soft foot still brakes at touchdown; the paper's moves with the CoM
        assert soft_td.details["foot_velocity"][0] < paper_td.details["foot_velocity"][0] - 0.3


def test_fl_step_is_close_to_the_slip_step(runs, gait):
    slip = gait_metrics(gait.params, gait.fixed_point.u)
    first = runs["fl"].steps[0]
    # the first step starts on the template's fixed point: fl follows it closely, a
    # little lower at the next VLO, where the first impact's ~4 J are not yet restored
    assert gait.fixed_point.z - 0.015 < first.vlo_z < gait.fixed_point.z
    assert first.step_time == pytest.approx(slip.step_time, rel=0.02)
    assert first.step_length == pytest.approx(slip.step_length, rel=0.02)


def test_qp_solvers_reproduce_fl_without_active_limits(runs):
    """With no limit active, the weighted and hierarchical QPs realize fl's stack."""
    fl = runs["fl"].steps
    for name in ("wqp", "hqp"):
        for a, b in zip(fl, runs[name].steps, strict=True):
            assert b.step_length == pytest.approx(a.step_length, abs=2e-3)
            assert b.vlo_z == pytest.approx(a.vlo_z, abs=2e-3)


def test_qp_solvers_keep_contacts_unilateral_and_in_the_cone(runs):
    for name in ("wqp", "hqp"):
        rep = runs[name].contact_report()
        assert rep["min_normal_force"]["stance"] >= -1e-6
        assert rep["min_normal_force"]["front"] >= -1e-6
        assert rep["max_friction_ratio"] <= 1.0 + 1e-6


def test_a_strict_plant_takes_the_qp_walks_force_on_the_cones_edge(gait):
    """wqp limits the front foot's force to the cone (mu = 1, as the plant's), and the
    plant finds it there to round-off: with `force_tolerance` a strict plant walks on;
    without it, it ends the run on that round-off (< 1e-11 N past the edge)."""
    strict = SimConfig(strict_friction=True)
    r = walk(WalkingParams.for_solver("wqp"), 2, gait=gait, config=strict, **QUIET)
    assert r.outcome is Outcome.OK and r.steps_completed >= 2
    assert not r.log.events_of(EventKind.FRICTION_VIOLATION)
    r = walk(WalkingParams.for_solver("wqp"), 2, gait=gait, max_time=0.5,
             config=replace(strict, force_tolerance=0.0), **QUIET)  # fmt: skip
    assert r.outcome is Outcome.FRICTION_VIOLATION
    fx, fz = r.log.events_of(EventKind.END)[0].details["force"]
    assert 0.0 < abs(fx) - fz < 1e-11


def test_for_solver_adds_only_the_listed_defaults():
    for name in ("fl", "wqp", "hqp"):
        assert WalkingParams.for_solver(name) == WalkingParams(solver=name)
    ns = WalkingParams.for_solver("nullspace", k_E=2.0)
    assert ns == WalkingParams(solver="nullspace", k_E=2.0, **SOLVER_DEFAULTS["nullspace"])
    assert WalkingParams.for_solver("nullspace", landing="ground").landing == "ground"
    with pytest.raises(UnknownNameError, match="nullspace"):
        WalkingParams.for_solver("pid")
    with pytest.raises(UnknownNameError, match="com"):
        WalkingParams(landing="air")
    with pytest.raises(InvalidParameterError, match=r"-0\.1"):
        WalkingParams(touchdown_lead=-0.1)


def test_nullspace_lands_like_the_slip_leg(runs, gait):
    """The Jacobian-transpose law: every touchdown comes after the swing has ended,
    with the foot carried by the CoM, so the impacts are alike (a few J, restored by
    the energy law) and the first steps stay near the template's VLO."""
    r = runs["nullspace"]
    tds = r.log.events_of(EventKind.TOUCHDOWN)
    losses = [e.details["energy_loss"] for e in tds]
    assert all(2.0 < e < 10.0 for e in losses), losses
    for e in tds:  # foot velocity ~ the CoM's (held offset), not ~0 (spline end)
        assert e.details["foot_velocity"][0] > 1.0, e.details["foot_velocity"]
    for s in r.steps:
        assert s.vlo_z == pytest.approx(gait.fixed_point.z, abs=0.02)
        assert abs(s.vlo_theta) < 0.25
        assert s.step_length == pytest.approx(0.54, abs=0.04)


def _energy_run(gait, k_E):
    # start 10 J below E_d: the energy law must bring the SLIP energy up
    params = WalkingParams(solver="fl", k_E=k_E, E_d=gait.params.E + 10.0)
    return walk(params, 3, gait=gait, **QUIET)


def test_energy_returns_towards_E_d_with_k_E_and_not_without(gait):
    E_d = gait.params.E + 10.0
    with_law, without = _energy_run(gait, 5.0), _energy_run(gait, 0.0)
    e_with = [s.slip_energy_vlo for s in with_law.steps]
    e_without = [s.slip_energy_vlo for s in without.steps]
    assert abs(e_with[-1] - E_d) < 0.5 * abs(gait.params.E - E_d)
    assert e_without[-1] <= gait.params.E + 0.5  # no law: the impacts only take energy
    assert e_with[-1] > e_without[-1] + 3.0


def test_set_params_changes_gains_between_ticks(gait):
    c = WalkingController(gait=gait)
    c.set_params(k_E=2.0, swing_kp=100.0, solver="wqp", swing_lead_in=0.1)
    assert c.energy.k_E == 2.0 and c.swing.kp[0] == 100.0 and c.swing.lead_in == 0.1
    assert type(c.solver).__name__ != "FeedbackLinearization"
    with pytest.raises(UnknownNameError, match="available"):
        c.set_params(solver="magic")


def test_bad_walking_params_raise_with_the_value():
    with pytest.raises(InvalidParameterError, match="-1"):
        WalkingParams(k_E=-1.0)
    with pytest.raises(InvalidParameterError, match="swing_lead_in"):
        WalkingParams(swing_lead_in=-0.1)
    with pytest.raises(UnknownNameError, match="fl"):
        WalkingParams(solver="pid")


def test_wbc_walk_json(capsys):
    status = cli.main(["walk", "--solver", "fl", "--steps", "1", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert status == 0
    for key in (
        "solver",
        "steps_completed",
        "outcome",
        "sim_time",
        "wall_time",
        "steps",
        "fixed_point",
        "slip_fixed_point",
        "peak_torque",
        "max_friction_ratio",
        "max_cop",
        "min_normal_force",
        "max_foot_penetration",
    ):
        assert key in out, key
    assert out["outcome"] == "ok" and out["steps_completed"] >= 1
    assert set(out["steps"][0]) >= {"step_length", "vlo_z", "touchdown_leg_angle"}
    assert len(out["peak_torque"]) == 5


def test_wbc_walk_bad_solver_exits_2(capsys):
    assert cli.main(["walk", "--solver", "pid", "--steps", "1"]) == 2
    err = capsys.readouterr().err
    assert "pid" in err and "fl" in err and "Traceback" not in err


def test_controller_log_derives_energy_and_forces_after_the_run(gait):
    """The per-tick log keeps the CoM state and the active virtual feet; the SLIP energy
    and the spring forces derived from them afterwards are `slip_energy` and eq. (1)."""
    from wbc.sim.slip_model import slip_energy, spring_force

    c = WalkingController(gait=gait)
    s0 = initial_state(c)
    c(0.0, s0)
    state = c.robot.update(s0.q, s0.v)
    x, v, foot = state.com[[0, 2]], state.com_vel[[0, 2]], np.zeros(2)
    log = c.log.arrays()
    assert len(c.log) == 1 and log["phase"][0] == int(Mode.SINGLE)
    expected = slip_energy(gait.params, x, v, [foot])
    assert log["slip_energy"][0] == pytest.approx(expected, rel=1e-12)
    f_z = spring_force(gait.params, x, foot)[1]
    np.testing.assert_allclose(log["leg_force"][0], [f_z, 0.0], rtol=1e-12)


def test_controller_log_keeps_the_last_max_len_ticks_in_bounded_memory(gait):
    """`log_length` (the live view's) keeps the latest ticks only, in preallocated rows
    whose memory stops growing."""
    c = WalkingController(gait=gait, log_length=5)
    s0 = initial_state(c)
    for k in range(12):
        c(1e-4 * k, s0)
    assert len(c.log) == 5
    np.testing.assert_allclose(c.log.t, 1e-4 * np.arange(7, 12))
    assert set(c.log.phase) == {int(Mode.SINGLE)} and np.all(c.log.solve_time > 0.0)
    full = WalkingController(gait=gait)
    full(0.0, s0)
    np.testing.assert_array_equal(full.log.slip_energy, c.log.slip_energy[:1])
    for k in range(20000):  # capacity: the current chunk and those the last 5 rows need
        c.log.append((1.0 + k, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, np.nan, np.nan, 1e-5))
    assert len(c.log) == 5 and c.log._rows.capacity <= 3 * 8192
    assert c.log.t[-1] == 20000.0


# ---------------------------------------------------------------- mutation-testing pass


def test_with_solver_keeps_the_changed_fields_and_takes_the_new_defaults():
    """Fields that differ from this solver's defaults are kept, the others take the
    other solver's defaults, and `changes` win. Kills the mutants of
    WalkingParams.with_solver (none of its tests were in the walking group)."""
    ns = WalkingParams.for_solver("nullspace", k_E=2.0)
    fl = ns.with_solver("fl")
    assert fl == WalkingParams(solver="fl", k_E=2.0)  # nullspace's swing defaults dropped
    back = fl.with_solver("nullspace", touchdown_lead=0.05)
    assert back == WalkingParams.for_solver("nullspace", k_E=2.0, touchdown_lead=0.05)
    custom = WalkingParams.for_solver("nullspace", swing_force_kp=1e4)
    assert custom.with_solver("wqp").swing_force_kp == 1e4  # a changed field is kept


def test_vlo_metrics_are_interpolated_at_the_crossing(runs):
    """A step's VLO is where the CoM passes over the stance foot: the log interpolated at
    t_end has the CoM over the foot (to round-off), and the robot's energy there."""
    log = runs["wqp"].log
    rel_x = log.com[:, 0] - log.stance_foot[:, 0]
    for s in runs["wqp"].steps:
        i = int(np.searchsorted(log.t, s.t_end))
        assert log.t[i - 1] <= s.t_end <= log.t[i]  # inside its sample interval
        assert abs(np.interp(s.t_end, log.t[i - 1 : i + 1], rel_x[i - 1 : i + 1])) < 1e-12
        energy = np.interp(s.t_end, log.t[i - 1 : i + 1], log.total_energy[i - 1 : i + 1])
        assert s.robot_energy_vlo == pytest.approx(energy, rel=1e-12)
        # one touchdown and one take-off inside each step: double support between them
        (td,) = [e.t for e in log.events_of(EventKind.TOUCHDOWN) if s.t_start < e.t <= s.t_end]
        (to,) = [e.t for e in log.events_of(EventKind.TAKEOFF) if s.t_start < e.t <= s.t_end]
        assert s.double_support_time == pytest.approx(to - td, abs=1e-15) and to > td


def _com_log(rel, modes=None, feet=None):
    """A SimLog of CoM x positions `rel` relative to the stance feet (default (0, 0)),
    1 ms apart, in single support unless `modes` says otherwise."""
    from wbc.sim.sim_log import SimLog

    log, z5, z2 = SimLog(), np.zeros(5), np.zeros(2)
    for k, r in enumerate(rel):
        foot = np.array(feet[k] if feet else (0.0, 0.0), dtype=float)
        mode = int(modes[k]) if modes else int(Mode.SINGLE)
        com = np.array([foot[0] + r, 1.0])
        log.append(1e-3 * k, z5, z5, z5, mode, 0, com, [1.0, 0.0], z2, z2, 0.0, 0.0, foot)
    return log


def test_vlo_crossings_over_the_stance_foot_only():
    """A VLO is the CoM passing over the same stance foot in single support, located by
    linear interpolation; a run counts as starting at one only if it starts there."""
    from wbc.sim.gait import vlo_crossings

    rel = [-0.055 + 0.01 * k for k in range(12)]  # crosses between rows 5 and 6
    ((i, s),) = vlo_crossings(_com_log(rel))
    assert i == 5 and s == pytest.approx(0.5, abs=1e-12)
    # a row exactly over the foot: one crossing, ending there
    assert vlo_crossings(_com_log([-0.03, -0.02, -0.01, 0.0, 0.01, 0.02])) == [(2, 1.0)]
    # in double support it is no VLO
    double = [Mode.DOUBLE] * 4 + [Mode.SINGLE] * 8
    assert vlo_crossings(_com_log([-0.055 + 0.01 * k for k in range(12)], modes=double)) == [
        (5, pytest.approx(0.5))
    ]
    assert vlo_crossings(_com_log([-0.01, 0.01], modes=[Mode.DOUBLE, Mode.SINGLE])) == []
    # a re-contact puts the stance foot back (the CoM jumps ahead of it): no VLO there
    feet = [(0.4, 0.0)] * 3 + [(0.0, 0.0)] * 3
    assert vlo_crossings(_com_log([-0.2, -0.19, -0.18, 0.22, 0.23, 0.24], feet=feet)) == []
    # started at a VLO (to 1e-9), in single support, with a second row
    assert vlo_crossings(_com_log([0.0, 0.01])) == [(0, 0.0)]
    ((i, s),) = vlo_crossings(_com_log([-1e-12, 0.01]))  # found as a crossing: not twice
    assert i == 0 and 0.0 < s < 1e-9
    assert vlo_crossings(_com_log([0.0])) == []
    assert vlo_crossings(_com_log([0.0, 0.01], modes=[Mode.DOUBLE, Mode.SINGLE])) == []


def test_step_metrics_use_the_given_template():
    """The SLIP energy at VLO is the given template's (mass 70 kg here, 1 m above the
    foot at 1 m/s), not the default one's."""
    from wbc.sim.gait import step_metrics
    from wbc.sim.slip_model import SlipParams

    rel = [-0.05 + 0.01 * k for k in range(10)] + [-0.2 + 0.01 * k for k in range(25)]
    feet = [(0.0, 0.0)] * 10 + [(0.3, 0.0)] * 25
    ((step,),) = [step_metrics(_com_log(rel, feet=feet), SlipParams(m=70.0))]
    assert step.step_length == pytest.approx(0.3)
    assert step.slip_energy_vlo == pytest.approx(70.0 * (0.5 * 1.0 + 9.81 * 1.0), rel=1e-12)
    assert step_metrics(_com_log(rel, feet=feet))[0].slip_energy_vlo == pytest.approx(
        80.0 * (0.5 + 9.81), rel=1e-12
    )


def test_phase_profiles_sample_each_step_at_equal_phase():
    """Row k is y at t_start + phi step_time of step k, phi = linspace(0, 1, points)."""
    import dataclasses

    from wbc.sim.gait import StepMetrics, phase_profiles

    zero = {f.name: 0.0 for f in dataclasses.fields(StepMetrics)}
    steps = [
        StepMetrics(**{**zero, "index": 0, "t_start": 0.0, "t_end": 1.0, "step_time": 1.0}),
        StepMetrics(**{**zero, "index": 1, "t_start": 1.0, "t_end": 3.0, "step_time": 2.0}),
    ]
    t = np.linspace(0.0, 3.0, 301)
    y = 2.0 * t + 1.0  # linear: interpolation is exact
    prof = phase_profiles(t, y, steps)
    assert prof.shape == (2, 101)
    phi = np.linspace(0.0, 1.0, 101)
    np.testing.assert_allclose(prof[0], 2.0 * phi + 1.0, atol=1e-12)
    np.testing.assert_allclose(prof[1], 2.0 * (1.0 + 2.0 * phi) + 1.0, atol=1e-12)
    assert phase_profiles(t, y, steps, points=5).shape == (2, 5)


def test_the_friction_cone_uses_the_params_mu(gait):
    """The walking stacks' friction cone is WalkingParams.mu, not the cone's default."""
    from wbc.constraints import FrictionCone

    c = WalkingController(WalkingParams.for_solver("wqp", mu=0.6), gait=gait)
    cones = [k for st in c.stacks.values() for k in st.constraints if isinstance(k, FrictionCone)]
    assert cones and all(k.mu == 0.6 for k in cones)


def test_each_swing_starts_at_the_lifted_foot(gait):
    """At every take-off the new swing plan starts where the lifted foot is: the swing
    task's error xi is 0 at the first single-support state (phase 0)."""
    from wbc.sim.interface import takeoff_state

    errors = []

    def at_takeoff(controller):
        def control(t, s):
            out = controller(t, s)
            if out.request_takeoff:
                s1 = takeoff_state(s)
                e, _, _ = controller.swing.residual(controller.robot.update(s1.q, s1.v, (), t))
                errors.append(float(np.abs(e).max()))
            return out

        return control

    r = walk(WalkingParams.for_solver("wqp"), 2, gait=gait, disturbances=[at_takeoff], **QUIET)
    assert r.outcome is Outcome.OK and len(errors) >= 2
    assert max(errors) < 1e-9


def test_converged_fixed_point_of_the_last_five_steps():
    """Mean and spread (max - min) of the last 5 VLO points by default. Kills in
    wbc.sim.gait: the default `last`, max + min for the spreads, and to_dict."""
    import dataclasses

    from wbc.sim.gait import StepMetrics, converged_fixed_point

    def step(i: int) -> StepMetrics:
        values = {f.name: 0.0 for f in dataclasses.fields(StepMetrics)}
        return StepMetrics(**{**values, "index": i, "vlo_z": 1.0 + i, "vlo_theta": 0.1 * i})

    steps = [step(i) for i in range(7)]
    fp = converged_fixed_point(steps)
    assert fp["steps_used"] == 5
    assert fp["z"] == pytest.approx(5.0) and fp["z_spread"] == pytest.approx(4.0)
    assert fp["theta"] == pytest.approx(0.4) and fp["theta_spread"] == pytest.approx(0.4)
    assert converged_fixed_point([]) is None
    assert steps[3].to_dict() == dataclasses.asdict(steps[3])
