"""Tests of the robustness study (wbc/apps/robustness/, wbc/commands/robustness.py) and
the controller wrappers (sim/disturbances.py). The study itself is never run here."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from wbc.apps import robustness as R
from wbc.cli import main
from wbc.exceptions import InvalidParameterError, UnknownNameError, WbcError
from wbc.sim.biped import BipedParams
from wbc.sim.disturbances import ControlDelay, SensorNoise
from wbc.sim.interface import ControlOutput, Mode, SimState, relabel_torque
from wbc.tasks.walking import WalkingController, WalkingParams


@pytest.fixture(scope="module")
def gait():
    return R.nominal_gait()


def _state(k: int = 0) -> SimState:
    return SimState(q=np.arange(5.0) + k, v=-np.arange(5.0), t=1e-4 * k)


# ------------------------------------------------------------------ bisection


@pytest.mark.parametrize("threshold", [0.3, 3.7, 41.0])
def test_largest_passing_brackets_the_threshold(threshold):
    calls = []

    def passes(x):
        calls.append(x)
        return x < threshold

    b = R.largest_passing(passes, 0.0, 1.0, evaluations=30, tol=1e-3)
    assert b.lo < threshold <= b.hi
    assert b.hi - b.lo <= 1e-3
    assert b.evaluations == len(calls) <= 30


def test_largest_passing_reports_no_failure_as_inf_and_respects_the_limit():
    b = R.largest_passing(lambda x: True, 0.0, 1.0, evaluations=4)
    assert (b.lo, b.hi, b.evaluations) == (8.0, math.inf, 4)
    b = R.largest_passing(lambda x: True, 0.0, 1.0, evaluations=50, limit=5.0)
    assert (b.lo, b.hi) == (5.0, math.inf)
    b = R.largest_passing(lambda x: False, 0.0, 1.0, evaluations=3)
    assert (b.lo, b.hi) == (0.0, 0.25)


def test_push_times_follow_the_first_cycle():
    nominal = {"touchdowns": [(0.15, 0.53), (0.6, 1.07)], "takeoffs": [0.3, 0.74]}
    t = R.push_times(nominal, 0.1)
    assert t["double"] == pytest.approx(0.225 - 0.05)
    assert t["mid_ss"] == pytest.approx(0.45 - 0.05)
    assert t["early_ss"] < t["mid_ss"] < t["late_ss"]
    assert R.push_times({"touchdowns": [(0.2, 0.6)], "takeoffs": [0.3]}, 0.1) is None


# ------------------------------------------------------------------ wrappers


class Recorder:
    """A controller that returns a distinct torque per call and keeps what it saw."""

    name = "recorder"

    def __init__(self):
        self.seen: list[SimState] = []

    def __call__(self, t, state):
        self.seen.append(state)
        return ControlOutput(tau=np.full(5, float(len(self.seen))), request_takeoff=True)


def test_sensor_noise_is_seeded_with_the_requested_std():
    inner = Recorder()
    noisy = SensorNoise(inner, std_q=0.01, std_v=[0.0, 0.1, 0.2, 0.3, 0.4], seed=7)
    n = 20000
    for _ in range(n):
        noisy(0.0, _state())
    dq = np.array([s.q for s in inner.seen]) - _state().q
    dv = np.array([s.v for s in inner.seen]) - _state().v
    assert np.allclose(dq.std(axis=0), 0.01, rtol=0.03)
    assert np.allclose(dv.std(axis=0), [0.0, 0.1, 0.2, 0.3, 0.4], rtol=0.03)
    assert np.all(np.abs(dq.mean(axis=0)) < 4 * 0.01 / math.sqrt(n))
    again = Recorder()
    replay = SensorNoise(again, std_q=0.01, std_v=[0.0, 0.1, 0.2, 0.3, 0.4], seed=7)
    for _ in range(5):
        replay(0.0, _state())
    assert all(np.array_equal(a.q, b.q) for a, b in zip(again.seen, inner.seen[:5], strict=True))
    assert inner.seen[0].t == 0.0 and noisy.name == "recorder"  # the rest is passed through


@pytest.mark.parametrize("k", [0, 1, 3, 5])
def test_control_delay_shifts_by_exactly_k_periods(k):
    inner = Recorder()
    delayed = ControlDelay(inner, k)
    out = [delayed(1e-4 * i, _state(i)).tau[0] for i in range(12)]
    direct = np.arange(1.0, 13.0)  # the inner controller's outputs, call by call
    assert out[k:] == direct[: 12 - k].tolist()
    assert out[:k] == [1.0] * k  # the first output is held until the delay has passed
    assert [s.t for s in inner.seen] == [1e-4 * i for i in range(12)]  # called on time


def test_control_delay_maps_torques_across_a_takeoff_and_a_recontact():
    """A delayed torque acts on the physical joints: computed before a take-off and
    applied after it, it is expressed in the relabelled coordinates (`relabel_torque`);
    one computed with the take-off request already is; after a take-off and a re-contact
    (two relabellings) the coordinates are the old ones again. The labelling is the
    measured stance leg, which the plant flips at every take-off and re-contact."""

    def states(modes):
        leg, out = 0, []
        for i, m in enumerate(modes):
            if i and m is not modes[i - 1]:  # a take-off or a re-contact (no step here)
                leg = 1 - leg
            out.append(SimState(np.zeros(5), np.zeros(5), 1e-4 * i, m, step=1, stance_leg=leg))
        return out

    # mode per call: double support, take-off, re-contact, take-off again
    modes = [Mode.DOUBLE] * 3 + [Mode.SINGLE] * 2 + [Mode.DOUBLE] * 2 + [Mode.SINGLE] * 3
    requests = {2, 6}  # the controller asks for the take-off on these calls

    def inner(t, s):
        i = round(t / 1e-4)
        return ControlOutput(tau=np.arange(5.0) + 10 * i, request_takeoff=i in requests)

    delayed = ControlDelay(inner, 2)
    applied = [delayed(s.t, s) for s in states(modes)]
    raw = [np.arange(5.0) + 10 * i for i in range(len(modes))]
    expected = {
        3: relabel_torque(raw[1]),  # computed in double support, applied after take-off
        4: raw[2],  # computed with the request: already in the new coordinates
        5: relabel_torque(raw[3]),  # single support -> re-contact
        6: relabel_torque(raw[4]),
        7: relabel_torque(raw[5]),  # double support -> the second take-off
        8: raw[6],  # the request again
        9: raw[7],
    }
    for i, tau in expected.items():
        np.testing.assert_allclose(np.asarray(applied[i].tau), tau, err_msg=f"call {i}")
    np.testing.assert_allclose(applied[2].tau, raw[0])  # no relabelling in between
    # a take-off and a re-contact in between: the coordinates are the same again
    twice = ControlDelay(inner, 3)
    out = [twice(s.t, s) for s in states([Mode.DOUBLE] * 2 + [Mode.SINGLE] + [Mode.DOUBLE] * 2)]
    np.testing.assert_allclose(out[4].tau, raw[1])


@pytest.mark.parametrize(
    "make",
    [
        lambda c: SensorNoise(c, std_q=-0.1, std_v=0.0),
        lambda c: SensorNoise(c, std_q=float("nan"), std_v=0.0),
        lambda c: SensorNoise(c, std_q=0.0, std_v=np.ones(3)),
        lambda c: ControlDelay(c, -1),
        lambda c: ControlDelay(c, 1.5),
        lambda c: ControlDelay(5, 1),
    ],
)
def test_wrappers_reject_bad_settings(make):
    with pytest.raises(WbcError):
        make(Recorder())


# ------------------------------------------------------------------ study pieces


def test_model_gait_keeps_the_motion_and_satisfies_the_controller(gait):
    model = BipedParams(trunk_mass=72.0)
    g = R.model_gait(model, gait)
    assert g.params.m == pytest.approx(model.total_mass)
    assert g.params.k / g.params.m == pytest.approx(gait.params.k / gait.params.m)
    assert g.params.E / g.params.m == pytest.approx(gait.params.E / gait.params.m)
    assert (g.fixed_point.z, g.speed) == (gait.fixed_point.z, gait.speed)
    WalkingController(WalkingParams(), gait=g, biped=model)  # does not raise


def test_planned_pushes_need_the_touchdowns_after_the_window():
    nominal = {
        "outcome": "ok",
        "steps_completed": 3,
        "touchdowns": [(0.15, 0.53), (0.6, 1.07), (1.05, 1.6)],
        "takeoffs": [0.3, 0.74],
    }
    plan = R.StudyPlan(phases=("mid_ss",), directions=(1,), after=1)
    (search,), skipped = R.planned_pushes(nominal, plan)
    assert skipped == []
    # the window [0.4, 0.5] s ends after one touchdown: 1 + after are required
    assert (search.t_start, search.direction, search.required) == (pytest.approx(0.4), 1, 2)
    assert search.entry == {
        "phase": "mid_ss",
        "direction": "forward",
        "t_start": search.t_start,
        "required": 2,
    }
    searches, (note,) = R.planned_pushes(nominal, replace(plan, after=10))
    assert searches == [] and note["note"] == "the unpushed run makes < 11 touchdowns"


def test_planned_runs_follow_the_plan(gait):
    plan = replace(R.QUICK, ground_tolerance=1e-5)
    runs = R.planned_runs("fl", plan, R.SECTIONS, gait)
    assert [(s, R.ENTRY_KEYS[s](e)) for s, e, _ in runs] == [
        ("mismatch", ("trunk_mass", "-20%")),
        ("mismatch", ("trunk_mass", "+20%")),
        ("noise", ("0.01", "0.1")),
        ("delay", ("5",)),
        ("terrain", ("-2",)),
        ("terrain", ("+2",)),
    ]
    assert all(c.ground_tolerance == 1e-5 and e["required"] == c.steps for _, e, c in runs)
    assert runs[3][2] == R.Case("fl", 2, delay=5, ground_tolerance=1e-5)


def test_plan_and_study_reject_bad_names():
    with pytest.raises(UnknownNameError):
        R.StudyPlan(phases=("swing",))
    with pytest.raises(UnknownNameError):
        R.StudyPlan(mismatch=("knee_mass",))
    with pytest.raises(InvalidParameterError, match="ground_tolerance must be > 0"):
        R.StudyPlan(ground_tolerance=0.0)
    with pytest.raises(UnknownNameError, match="available: fl, hqp, nullspace, wqp"):
        R.study(["bogus"])
    with pytest.raises(InvalidParameterError):
        R.study(["fl"], jobs=0)
    with pytest.raises(UnknownNameError):
        R.study(["fl"], sections=("wind",))


def test_one_tiny_pushed_and_delayed_run(gait):
    """End to end: one step under a small push, with noise and a delay, through walk()."""
    case = R.Case("fl", 1, push=(0.35, 2.0), delay=1, noise=(1e-4, 1e-3))
    rec = R.run_case(case, gait)
    assert rec["outcome"] == "ok", rec
    assert rec["steps_completed"] == 2 and rec["end"] == {"outcome": "ok"}
    assert R.walked(rec, 2)
    assert np.isfinite(rec["sim_time"])


def test_run_case_records_errors_instead_of_raising(gait):
    rec = R.run_case(R.Case("fl", 1, model=(("trunk_mass", -1.5),)), gait)
    assert rec["outcome"] == "error" and "trunk_mass must be > 0" in rec["error"]


def _fake_study() -> R.Study:
    run = {"outcome": "ok", "steps_completed": 3, "required": 3, "wall_time": 1.0}
    fp = {"z": 0.977, "theta": 0.01}
    res = {
        s: {
            "nominal": {**run, "fixed_point": fp},
            "push": [
                {"phase": "mid_ss", "direction": "forward", "max_impulse": 20.0, "fails_at": 30.0},
                {"phase": "mid_ss", "direction": "backward", "note": "no cycle"},
            ],
            "mismatch": [
                {**run, "parameter": "trunk_mass", "change": c, "fixed_point": fp}
                for c in (-0.2, 0.2)
            ],
            "noise": [{**run, "std_q": 0.01, "std_v": 0.1, "fixed_point": None}],
            "delay": [{**run, "periods": 5, "outcome": "fall", "steps_completed": 1}],
            "terrain": [{**run, "height": -0.02, "edge": 0.8, "fixed_point": fp}],
        }
        for s in ("fl", "wqp")
    }
    study = R.Study(R.QUICK, res, wall_time=12.0)
    for r in study.results.values():
        R.fill_shifts(r)
    return study


def test_report_and_json():
    study = _fake_study()
    text = R.markdown(study)
    assert "| mid_ss | forward | 20.0 (falls at 30.0) | 20.0 (falls at 30.0) |" in text
    assert "| trunk_mass | +20% | 3/3, +0.0 mm, +0.0 mrad |" in text
    assert "| 5 | 1/3 fall | 1/3 fall |" in text
    for section, table in R.SECTION_TABLES.items():
        assert f"| {' | '.join(table.columns)} | fl | wqp |" in text, section
    obj = R.to_json(study)
    assert set(obj) == {"fl", "wqp"} and obj["fl"]["plan"]["steps"] == R.QUICK.steps
    json.dumps(obj, allow_nan=False)


def test_push_figure_has_one_bar_per_solver_and_case():
    fig = R.push_figure(_fake_study())
    (ax,) = fig.axes
    assert ax.get_ylabel() == "largest impulse walked through [N s]"
    assert [t.get_text() for t in ax.get_xticklabels()] == ["mid_ss\nforward", "mid_ss\nbackward"]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["fl", "wqp"]
    bars = [(c.get_label(), [b.get_height() for b in c]) for c in ax.containers]
    assert bars == [("fl", [20.0, 0.0]), ("wqp", [20.0, 0.0])]  # no value: a zero bar
    assert R.push_figure(R.Study(R.QUICK, {"fl": {"nominal": None}})) is None


def test_disturbances_figure_has_a_column_per_disturbance():
    fig = R.disturbances_figure(_fake_study())
    axes = np.array(fig.axes).reshape(2, 4)
    assert [ax.get_title() for ax in axes[0]] == ["trunk_mass", "noise", "delay", "terrain"]
    assert [ax.get_xlabel() for ax in axes[1]] == [
        "model change [%]",
        "std_q [rad]",
        "delay",
        "ground after the edge [cm]",
    ]
    assert (axes[0, 0].get_ylabel(), axes[1, 0].get_ylabel()) == ("touchdowns", "VLO z shift [mm]")
    for ax in axes.flat:
        assert len(ax.get_lines()) == 2  # one line per solver
    mismatch = axes[0, 0].get_lines()[0]
    assert list(mismatch.get_xdata()) == [-20.0, 20.0]  # sorted by the change [%]
    assert list(mismatch.get_ydata()) == [3, 3]  # touchdowns
    assert list(axes[0, 2].get_lines()[1].get_ydata()) == [1]  # the delayed run fell
    shift = axes[1, 0].get_lines()[0].get_ydata()
    assert np.allclose(shift, 0.0)  # same fixed point as the unperturbed run [mm]
    assert np.isnan(axes[1, 1].get_lines()[0].get_ydata()).all()  # no fixed point: no shift


def test_figures_writes_the_pngs(tmp_path):
    paths = R.figures(_fake_study(), tmp_path)
    assert [p.name for p in paths] == ["push.png", "disturbances.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)


def test_drift_compares_first_and_last_windows():
    steps = [{k: float(i) for k in R.STEP_KEYS} for i in range(12)]
    d = R.drift({"outcome": "ok", "steps_completed": 13, "steps": steps}, window=50)
    assert d["window"] == 4
    assert d["vlo_z"]["first"] == 1.5 and d["vlo_z"]["last"] == 9.5 and d["vlo_z"]["change"] == 8
    assert "vlo_z" in R.soak_markdown({"fl": d})


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["robustness", "--solver", "bogus"], "unknown solver 'bogus'"),
        (["robustness", "--jobs", "0"], "argument --jobs: value must be an integer in [1, 64]"),
        (["robustness", "--jobs", "1e308"], "argument --jobs: value must be an integer in [1, 64]"),
        (["robustness", "--jobs", "1.5"], "argument --jobs: value must be an integer in [1, 64]"),
        (["robustness", "--soak", "-5"], "--soak: value must be an integer in [1, 100000]"),
        (["robustness", "--out", "/dev/null/x"], "argument --out: '/dev/null/x' is not a folder"),
        (["robustness", "--sections", "wind"], "unknown section 'wind'"),
        (["robustness", "--ground-tolerance", "-1"], "--ground-tolerance must be > 0 [m]"),
    ],
)
def test_cli_bad_input_is_one_line_and_status_2(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0] and err[0].startswith("wbc robustness: error:")


def test_example_runs_briefly(tmp_path, capsys):
    """The example script, on its cheapest setting: one solver, the delay section only."""
    import scripts

    module = scripts.load("examples/robustness_study.py")
    argv = ["--quick", "--solver", "nullspace", "--sections", "delay", "--jobs", "1"]
    assert module.main([*argv, "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "## Control delay" in out and "| 5 |" in out
    assert (tmp_path / "robustness.md").exists() and (tmp_path / "robustness.json").exists()


def test_cli_plan_options_reach_the_plan_and_are_checked(capsys):
    import argparse

    ns = argparse.Namespace(
        steps="12",
        phases=["mid_ss"],
        fields=["trunk_mass"],
        levels=["-0.1", "0.1"],
        delays=["1", "3"],
        terrain=None,
    )
    changes = R.plan_changes(ns)
    assert changes == {
        "steps": 12,
        "phases": ("mid_ss",),
        "mismatch": ("trunk_mass",),
        "levels": (-0.1, 0.1),
        "delays": (1, 3),
    }
    R.StudyPlan(**changes)  # a valid plan
    quick = argparse.Namespace(**vars(ns), quick=True, ground_tolerance="1e-5")
    assert R.plan_from_options(quick) == replace(R.QUICK, **changes, ground_tolerance=1e-5)
    with pytest.raises(InvalidParameterError, match="--steps must be an integer"):
        R.plan_changes(argparse.Namespace(**{**vars(ns), "steps": "2.5"}))
    assert main(["robustness", "--phases", "sideways", "--solver", "fl"]) == 2
    assert "sideways" in capsys.readouterr().err
    assert main(["robustness", "--fields", "wing_mass", "--solver", "fl"]) == 2
    assert "wing_mass" in capsys.readouterr().err
