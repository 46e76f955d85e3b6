"""Bad input at every public entry point raises the package's error with a clear message.

Each case names the bad value and what was expected; through the CLI it is one line
on stderr and exit status 2. A diverging run ends with a typed outcome, never NaN.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wbc.apps.walk import walk
from wbc.cli import main
from wbc.exceptions import (
    IKError,
    InvalidParameterError,
    NoSolutionFound,
    ShapeError,
    SimulationError,
    SingularStackError,
    UnknownNameError,
    WbcError,
)
from wbc.sim import clik
from wbc.sim.biped import Biped, BipedParams
from wbc.sim.hybrid import (
    ExternalForce,
    HybridSimulator,
    Mode,
    Outcome,
    SimConfig,
    SimState,
    Terrain,
)
from wbc.sim.slip import SlipParams
from wbc.solvers import get_solver
from wbc.tasks.walking import WalkingController, WalkingParams, initial_state, slip_gait

NAN, INF = float("nan"), float("inf")


def quiet(_line: str) -> None:
    pass


@pytest.fixture(scope="module")
def gait():
    return slip_gait()


@pytest.fixture(scope="module")
def controller(gait):
    return WalkingController(WalkingParams(), gait=gait)


@pytest.fixture(scope="module")
def state0(controller):
    return initial_state(controller)


# ------------------------------------------------------------------ parameters


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"m": -1.0}, r"m must be > 0 kg, got -1"),
        ({"k": -5.0}, r"k must be > 0 N/m, got -5"),
        ({"k": NAN}, r"k must be finite, got nan"),
        ({"l0": INF}, r"l0 must be finite, got inf"),
        ({"alpha": 2.0}, r"alpha must be in \(0, 1.5708\) rad, got 2.0"),
        ({"alpha": 0.0}, r"alpha must be in \(0, 1.5708\) rad"),
        ({"E": NAN}, r"E must be finite"),
        ({"E": 100.0}, r"E must be > .* J"),
        ({"m": "abc"}, r"m must be a real number, got 'abc'"),
    ],
)
def test_slip_params(kwargs, match):
    with pytest.raises(InvalidParameterError, match=match):
        SlipParams(**kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"trunk_mass": -60.0}, r"trunk_mass must be > 0 \[kg\], got -60"),
        ({"shank_mass": NAN}, r"shank_mass must be finite, got nan"),
        ({"thigh_mass": 0.0}, r"thigh_mass must be > 0 \[kg\]"),
        ({"trunk_inertia": 0.0}, r"trunk_inertia must be > 0 \[kg m\^2\]"),
        ({"thigh_length": INF}, r"thigh_length must be finite, got inf"),
        ({"com_ratio": 1.5}, r"com_ratio must be in \[0, 1\], got 1.5"),
        ({"gravity": -9.81}, r"gravity must be > 0"),
    ],
)
def test_biped_params(kwargs, match):
    with pytest.raises(InvalidParameterError, match=match):
        BipedParams(**kwargs)


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"solver": "bogus"}, UnknownNameError, r"unknown solver 'bogus'; available: fl, hqp"),
        ({"k_E": -1.0}, InvalidParameterError, r"k_E must be >= 0 \[1/s\], got -1"),
        ({"k_E": NAN}, InvalidParameterError, r"k_E must be finite"),
        ({"E_d": 0.0}, InvalidParameterError, r"E_d must be > 0 \[J\]"),
        ({"via_phase": 1.5}, InvalidParameterError, r"via_phase must be in \(0, 1\), got 1.5"),
        ({"torque_limit": -1.0}, InvalidParameterError, r"torque_limit must be > 0 \[N m\]"),
        ({"mu": NAN}, InvalidParameterError, r"mu must be finite"),
    ],
)
def test_walking_params(kwargs, error, match):
    with pytest.raises(error, match=match):
        WalkingParams(**kwargs)


@pytest.mark.parametrize("name", ["swing_kp", "trunk_force_kd", "w_com", "trunk_angle"])
def test_walking_params_gains_are_checked_on_construction(name):
    with pytest.raises(InvalidParameterError, match=name):
        WalkingParams(**{name: NAN})


def test_nan_gain_is_caught_by_the_settings_and_by_the_task(gait):
    with pytest.raises(InvalidParameterError, match="swing_kp must be finite, got nan"):
        WalkingParams(swing_kp=NAN)
    with pytest.raises(InvalidParameterError, match="kp must be finite, got nan"):
        WalkingController(gait=gait).swing.kp = NAN


def test_unknown_backend_is_caught_when_the_controller_is_built(gait):
    with pytest.raises(UnknownNameError, match=r"unknown QP backend 'bogus'; available: .*proxqp"):
        WalkingController(WalkingParams(solver="wqp", backend="bogus"), gait=gait)


def test_slip_mass_must_match_the_model(gait):
    with pytest.raises(InvalidParameterError, match=r"SLIP mass m = 80 kg must equal .* 90 kg"):
        walk(WalkingParams(), 1, gait=gait, model=BipedParams(trunk_mass=70.0), progress=quiet)


# ------------------------------------------------------------------ RobotModel.update


@pytest.mark.parametrize(
    "q, v, error, match",
    [
        (np.zeros(4), np.zeros(5), ShapeError, r"q must have shape \(5\), got \(4,\)"),
        (np.zeros((5, 1)), np.zeros(5), ShapeError, r"q must have shape \(5\), got \(5, 1\)"),
        ("abc", np.zeros(5), ShapeError, r"q must be a numeric array of shape \(5,\)"),
        (np.full(5, INF), np.zeros(5), InvalidParameterError, r"q must be finite"),
        (np.ones(5), np.full(5, NAN), InvalidParameterError, r"v must be finite"),
    ],
)
def test_model_update_states(controller, q, v, error, match):
    with pytest.raises(error, match=match):
        controller.robot.update(q, v)


def test_model_update_unknown_contact(controller, state0):
    with pytest.raises(UnknownNameError, match=r"unknown contact 'bogus'; available: swing_foot"):
        controller.robot.update(state0.q, state0.v, contacts=("bogus",))


def test_model_update_nan_time(controller, state0):
    with pytest.raises(InvalidParameterError, match="t must be finite"):
        controller.robot.update(state0.q, state0.v, t=NAN)


# ------------------------------------------------------------------ solvers


def test_unknown_solver_and_backend_names():
    with pytest.raises(UnknownNameError, match=r"unknown solver 'bogus'; available: fl, hqp"):
        get_solver("bogus")
    with pytest.raises(UnknownNameError, match=r"unknown QP backend 'bogus'; available: "):
        get_solver("wqp", backend="bogus")


def test_unknown_solver_option():
    with pytest.raises(WbcError, match="foo"):
        get_solver("fl", foo=1)


def test_fl_over_constrained_stack(controller, state0):
    """The single-support fl stack (5 rows) with a front contact (2 more rows)."""
    state = controller.robot.update(state0.q, state0.v, contacts=("swing_foot",))
    with pytest.raises(
        SingularStackError, match=r"fl needs a square stack: .* = 7 rows for nv = 5"
    ):
        controller.solver.solve(controller.stacks[Mode.SINGLE], state)


def test_infeasible_qp_under_tight_torque_limits(gait):
    """|tau| <= 1e-3 N m cannot hold the closed chain of double support."""
    c = WalkingController(WalkingParams(solver="wqp", torque_limit=1e-3), gait=gait)
    s0 = initial_state(c)
    state = c.robot.update(s0.q, s0.v, contacts=("swing_foot",))
    with pytest.raises(NoSolutionFound, match="proxqp: PROXQP_") as info:
        c.solver.solve(c.stacks[Mode.DOUBLE], state)
    assert info.value.problem is not None and info.value.status.startswith("PROXQP_")


# ------------------------------------------------------------------ CLIK


@pytest.mark.parametrize(
    "com, offset, error, match",
    [
        ([0.0, 3.0], [0.0, -0.5], IKError, r"CLIK did not reach the target .* residual"),
        ([0.0, NAN], [0.0, -0.5], InvalidParameterError, r"com must be finite"),
        ([0.0, 0.9, 1.0], [0.0, -0.5], ShapeError, r"com must have shape \(2\), got \(3,\)"),
        ([0.0, 0.95], [INF, -0.9], InvalidParameterError, r"swing_offset must be finite"),
    ],
)
def test_clik(com, offset, error, match):
    with pytest.raises(error, match=match):
        clik.solve_configuration(np.array(com), np.array(offset))


def test_clik_biped_of_the_wrong_type():
    with pytest.raises(InvalidParameterError, match="biped"):
        clik.initial_state([0.0, 0.95], [1.0, 0.0], [0.1, -0.9], biped=BipedParams())


# ------------------------------------------------------------------ HybridSimulator


@pytest.mark.parametrize(
    "make, error, match",
    [
        (lambda: SimConfig(control_period=-1.0), InvalidParameterError, "control_period must be"),
        (lambda: SimConfig(double_support="x"), UnknownNameError, "available: gamma, kkt"),
        (lambda: SimConfig(force_tolerance=-1e-9), InvalidParameterError, "force_tolerance"),
        (lambda: SimConfig(force_tolerance=NAN), InvalidParameterError, "force_tolerance"),
        (lambda: ExternalForce("hip", (NAN, 0.0), 0.0, 0.1), InvalidParameterError, "finite"),
        (lambda: ExternalForce("hip", (1.0, 0.0, 0.0), 0.0, 0.1), ShapeError, r"shape \(2\)"),
        (lambda: ExternalForce("hip", (1.0, 0.0), 0.0, 0.0), InvalidParameterError, "> 0"),
        (lambda: Terrain((1.0, 0.5), (0.0, 0.0, 0.0)), InvalidParameterError, "increasing"),
        (lambda: Terrain((1.0,), (0.0, NAN)), InvalidParameterError, "heights must be finite"),
        (
            lambda: HybridSimulator(Biped(), forces=[ExternalForce("bogus", (1.0, 0.0), 0, 1)]),
            UnknownNameError,
            "unknown frame 'bogus'",
        ),
        (lambda: HybridSimulator(BipedParams()), InvalidParameterError, "biped must be a Biped"),
    ],
)
def test_simulator_settings(make, error, match):
    with pytest.raises(error, match=match):
        make()


@pytest.mark.parametrize(
    "q, v, error, match",
    [
        (np.zeros(4), np.zeros(5), ShapeError, r"state0.q must have shape \(5\), got \(4,\)"),
        (np.full(5, NAN), np.zeros(5), InvalidParameterError, "state0.q must be finite"),
        (np.zeros(5), np.zeros(5), SimulationError, "knees must be on their branches"),
    ],
)
def test_simulator_reset(q, v, error, match):
    with pytest.raises(error, match=match):
        HybridSimulator(Biped()).reset(SimState(q=q, v=v))


def test_simulator_step_shape_and_nan_torque(state0):
    sim = HybridSimulator(Biped())
    sim.reset(state0)
    with pytest.raises(ShapeError, match=r"tau must have shape \(5,\), got \(3,\)"):
        sim.step(np.zeros(3))
    sim.step(np.full(5, NAN))
    assert sim.outcome is Outcome.DIVERGED
    assert np.all(np.isfinite(sim.log.table()))
    with pytest.raises(SimulationError, match="the run has ended"):
        sim.step(np.zeros(5))


def test_exploding_torques_end_with_a_typed_outcome(state0):
    sim = HybridSimulator(Biped())
    sim.reset(state0)
    for k in range(5000):
        sim.step(np.full(5, 1e7 * (-1) ** k))
        if sim.outcome is not None:
            break
    assert sim.outcome not in (None, Outcome.OK)
    assert np.all(np.isfinite(sim.log.table()))


# ------------------------------------------------------------------ walk()


@pytest.mark.parametrize(
    "steps, match", [(0, "steps must be > 0"), (NAN, "steps must be finite"), (-3, "> 0")]
)
def test_walk_steps(gait, steps, match):
    with pytest.raises(InvalidParameterError, match=match):
        walk(WalkingParams(), steps, gait=gait, progress=quiet)


def test_walk_forces_of_the_wrong_type(gait):
    with pytest.raises(InvalidParameterError, match="forces must be ExternalForce objects"):
        walk(WalkingParams(), 1, gait=gait, forces=["x"], progress=quiet)


def test_diverging_walk_ends_with_a_typed_outcome_and_no_nan(gait):
    result = walk(WalkingParams(swing_kp=1e9), 1, gait=gait, max_time=0.05, progress=quiet)
    assert result.outcome not in (None, Outcome.OK)

    def floats(x):
        if isinstance(x, dict):
            return [y for v in x.values() for y in floats(v)]
        if isinstance(x, list | tuple):
            return [y for v in x for y in floats(v)]
        return [x] if isinstance(x, float) else []

    assert not any(math.isnan(x) for x in floats(result.summary()))


def test_walk_negative_max_time(gait):
    with pytest.raises(InvalidParameterError, match="max_time"):
        walk(WalkingParams(), 1, gait=gait, max_time=-1.0, progress=quiet)


def test_walk_nan_max_time(gait):
    with pytest.raises(InvalidParameterError, match="max_time"):
        coarse = SimConfig(control_period=1e-2)  # the run is short if the check is missing
        walk(WalkingParams(), 1, gait=gait, config=coarse, max_time=NAN, progress=quiet)


def test_walk_params_of_the_wrong_type(gait):
    with pytest.raises(InvalidParameterError, match="params"):
        walk("fl", 1, gait=gait, progress=quiet)


def test_walk_plant_of_the_wrong_type(gait):
    with pytest.raises(InvalidParameterError, match="plant"):
        walk(WalkingParams(), 1, gait=gait, plant="x", progress=quiet)


def test_walk_with_an_infeasible_qp_ends_with_an_outcome(gait):
    params = WalkingParams(solver="wqp", torque_limit=1.0, min_normal_force=1e3)
    result = walk(params, 1, gait=gait, max_time=0.01, progress=quiet)
    assert result.outcome not in (None, Outcome.OK)


# ------------------------------------------------------------------ the CLI


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["walk", "--solver", "bogus"], "unknown solver 'bogus'; available: fl, hqp"),
        (["walk", "--steps", "-3"], "argument --steps: value must be an integer in [1, 100000]"),
        (["walk", "--steps", "2.5"], "--steps: value must be an integer in [1, 100000], got '2.5'"),
        (["walk", "--ke", "nan"], "argument --ke: value must be finite, got 'nan'"),
        (["walk", "--ed", "1e308"], "argument --ed: value must be in (0, 1e+06]"),
        (["walk", "--out", "/dev/null/sub"], "argument --out: '/dev/null/sub' is not a folder"),
        (["bench", "--samples", "1e308"], "argument --samples: value must be an integer in"),
        (["slip", "--grid", "1e6", "3"], "--grid NZ must be an integer in [1, 1000]"),
        (["walk", "--solver", "wqp", "--backend", "bogus"], "unknown QP backend 'bogus'"),
        (["robustness", "--solver", "bogus"], "unknown solver 'bogus'"),
        (["live", "--host", "999.1.1.1"], "argument --host: cannot resolve the host '999.1.1.1'"),
        (["live", "--host", "10.9.9.9"], "cannot listen on 10.9.9.9:8080"),
        (["live", "--seconds", "inf"], "argument --seconds: value must be finite, got 'inf'"),
        (["live", "--port", "70000"], "argument --port: value must be an integer in [0, 65535]"),
    ],
)
def test_cli_prints_one_line_and_exits_2(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(f"wbc {argv[0]}: error: "), err[0]
    assert needle in err[0], err[0]
    assert "Traceback" not in err[0]


# ------------------------------------------------------------------ found by the fuzzer


@pytest.mark.parametrize("solver", ["fl", "nullspace", "wqp", "hqp"])
def test_a_stack_of_torque_tasks_only_is_solved_or_refused(solver):
    """No acceleration rows: the QPs and nullspace minimize the torque; fl says why not."""
    from wbc.model import RobotModel
    from wbc.sim.biped import FRAMES, build_model
    from wbc.stack import Stack
    from wbc.tasks.generic import TorqueTask

    robot = RobotModel(build_model(), frames=FRAMES)
    state = robot.update([1.4, 0.4, 2.9, -0.4, -0.23], np.zeros(5))
    stack = Stack().add(TorqueTask("torque", na=5), level=0)
    if solver == "fl":
        with pytest.raises(SingularStackError, match="no tasks = 0 rows for nv = 5"):
            get_solver(solver).solve(stack, state)
    else:
        tau = get_solver(solver).solve(stack, state).tau
        np.testing.assert_allclose(tau, 0.0, atol=1e-6)


def test_sizes_that_set_an_allocation_are_bounded():
    from wbc.tasks.generic import PostureTask, TorqueTask

    with pytest.raises(InvalidParameterError, match=r"nv must be an integer in \[1, 10000\]"):
        PostureTask(nv=10**20)
    with pytest.raises(InvalidParameterError, match=r"na must be an integer in \[1, 10000\]"):
        TorqueTask(na=10**20)
    with pytest.raises(InvalidParameterError, match="nv must be an integer"):
        PostureTask(nv=float("nan"))


@pytest.mark.parametrize(
    ("make", "error", "match"),
    [
        (lambda: SlipParams(m=10**400), InvalidParameterError, "too large for a float"),
        (lambda: WalkingParams(landing=["com"]), UnknownNameError, "unknown landing"),
        (lambda: WalkingParams(backend="gurobi"), UnknownNameError, "QP backend 'gurobi'"),
        (lambda: get_solver("wqp", backend=3), UnknownNameError, "QP backend"),
        (lambda: get_solver("wqp", max_iter=0.5), InvalidParameterError, "max_iter"),
        (lambda: get_solver("wqp", warm_start="yes"), InvalidParameterError, "warm_start"),
        (lambda: get_solver("wqp", distribution="a"), InvalidParameterError, "distribution"),
    ],
)
def test_fuzzer_escapes_are_typed(make, error, match):
    with pytest.raises(error, match=match):
        make()


def test_slip_com_task_checks_its_template_at_construction():
    from wbc.tasks.slip_com import SlipComTask

    with pytest.raises(InvalidParameterError, match="slip must be a SlipParams"):
        SlipComTask(slip="x")


def test_a_bare_string_of_contacts_is_refused_with_the_known_names():
    from wbc.model import Contact, RobotModel
    from wbc.sim.biped import FRAMES, build_model

    robot = RobotModel(build_model(), frames=FRAMES, contacts=[Contact("swing_foot", (0, 2))])
    with pytest.raises(InvalidParameterError, match="known: swing_foot"):
        robot.update([1.4, 0.4, 2.9, -0.4, -0.23], np.zeros(5), contacts="swing_foot")
    with pytest.raises(InvalidParameterError, match="sequence of contact names"):
        robot.update([1.4, 0.4, 2.9, -0.4, -0.23], np.zeros(5), contacts=3)


def test_an_unknown_name_lists_the_close_matches():
    from wbc.model import RobotModel
    from wbc.sim.biped import build_model

    with pytest.raises(UnknownNameError, match=r"frame 'swing_fot' \(did you mean 'swing_foot'"):
        RobotModel(build_model(), frames=["swing_fot"])
    with pytest.raises(UnknownNameError, match=r"'nullspac' \(did you mean 'nullspace'\?\)"):
        get_solver("nullspac")
    assert "did you mean" not in str(UnknownNameError("solver", "lqr", ["fl", "wqp"]))


@pytest.mark.parametrize("contacts", [(), ("swing_foot",)])
@pytest.mark.parametrize("solver", ["fl", "nullspace", "wqp", "hqp"])
def test_torques_that_overflow_are_refused_with_the_non_finite_status(solver, contacts):
    """A finite but huge target overflows the torques: a typed error, never inf/NaN
    torques (fl and nullspace check them in their kernel, the QPs in Python)."""
    from wbc.model import Contact, RobotModel
    from wbc.sim.biped import FRAMES, build_model
    from wbc.stack import Stack
    from wbc.tasks.generic import ComTask, PostureTask, TorqueTask

    robot = RobotModel(
        build_model(), frames=FRAMES, contacts=[Contact("swing_foot", axes=(0, 2))]
    )
    state = robot.update([1.4, 0.4, 2.9, -0.4, -0.23], np.zeros(5), contacts)
    com = ComTask(axes=(0, 2), kp=1e10, force_kp=1e10, target=[1e300, 0.0])
    posture = PostureTask("posture", kp=1.0, joints=(0, 1, 2)[: 3 - len(contacts) * 2])
    stack = Stack().add(com, level=0).add(posture, level=1)
    if contacts:
        stack.add(TorqueTask("torque", na=5), level=2)
    with pytest.raises(NoSolutionFound) as err:
        get_solver(solver).solve(stack, state)
    if solver in ("fl", "nullspace"):  # the QP backends may fail first, on their own terms
        assert err.value.status == "non-finite"
        assert "the torques are not finite" in str(err.value)
