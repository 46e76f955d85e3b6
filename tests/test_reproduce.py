"""Tests of `wbc reproduce` (wbc/apps/reproduce/, wbc/commands/reproduce.py)."""

from __future__ import annotations

import contextlib
import io
import re

import pytest

from wbc.apps import reproduce as R
from wbc.cli import main
from wbc.exceptions import InvalidParameterError, UnknownNameError
from wbc.tasks.walking import SOLVER_NAMES


def quiet(_line: str) -> None:
    pass


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """`wbc reproduce --quick` with fl only, in this process: (out dir, stdout)."""
    out = tmp_path_factory.mktemp("quick")
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        status = main(["reproduce", "--quick", "--solvers", "fl", "--jobs", "1", "--out", str(out)])
    assert status == 0
    return out, stdout.getvalue()


def test_quick_report_links_every_png(quick):
    out, stdout = quick
    report = out / "report.md"
    assert stdout.strip().splitlines()[-1] == str(report)
    text = report.read_text()
    links = set(re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text))
    pngs = {p.name for p in out.glob("*.png")}
    assert pngs == links
    assert {"com_height.png", "slip_grf.png", "energy_fl.png", "poincare_fl.png"} <= pngs
    for kind in ("Fig. 6", "Fig. 7", "Fig. 8", "Fig. 9/10", "Fig. 11/12", "Fig. 13/14"):
        assert f"## {kind}" in text
    assert text.count("**Ours vs the paper.**") == 6


def test_quick_runs_the_energy_study(quick):
    out, _ = quick
    text = (out / "report.md").read_text()
    for name in ("fl", "fl_kE0", "fl_kE2", "fl_kE10"):
        assert f"| {name} | fl |" in text
        assert (out / "logs" / f"{name}.npz").exists()
    assert (out / "summary.json").exists()
    # k_E = 0 has no energy law: no fitted rate, and its staircase is said as it is
    (row,) = [line for line in text.splitlines() if line.startswith("| fl_kE0 | 0 |")]
    assert "– (no law)" in row
    assert "`fl_kE0` (k_E = 0 1/s)" in text and "no law: a staircase down" in text
    # the tables of the paper and the extension are in the report
    assert "Table I, the bipedal SLIP" in text and "| trunk | 60 | 0.48 | 1 | 0.5 |" in text
    assert "## Beyond the paper: the soft landing" in text and "| fl_ground | ground |" in text


def test_plan_runs_each_solver_then_the_energy_study():
    runs = R.plan(SOLVER_NAMES, (0.0, 2.0, 5.0, 10.0))
    names = [r.name for r in runs]
    # k_E = 5 is the default run: not repeated
    assert names == [*SOLVER_NAMES, "fl_kE0", "fl_kE2", "fl_kE10"] + [
        f"nullspace_kE{k}" for k in (0, 2, 10)
    ] + ["fl_ground"]
    assert [r.params.k_E for r in runs[4:7]] == [0.0, 2.0, 10.0]
    # the paper's swing design everywhere but in the one extension run
    assert [r.params.landing for r in runs] == ["com"] * 10 + ["ground"]
    assert [r.extension for r in runs] == [False] * 10 + [True]
    # the main runs walk long enough for the VLO section to converge; the others less
    assert [r.steps for r in runs] == [R.DEFAULT_STEPS] * 4 + [R.STUDY_STEPS] * 7
    assert [r.name for r in R.plan(("wqp",), (0.0,))] == ["wqp"]


@pytest.mark.parametrize(
    ("kwargs", "error", "names"),
    [
        ({"steps": 0}, InvalidParameterError, "steps"),
        ({"steps": 1.5}, InvalidParameterError, "steps"),
        ({"jobs": 0}, InvalidParameterError, "jobs"),
        ({"solvers": ("fl", "lqr")}, UnknownNameError, "lqr"),
        ({"solvers": ()}, InvalidParameterError, "solvers"),
        ({"energy_gains": (-1.0,)}, InvalidParameterError, "-1"),
    ],
)
def test_bad_input_names_the_value(kwargs, error, names, tmp_path):
    with pytest.raises(error, match=re.escape(names)):
        R.reproduce(tmp_path, progress=quiet, **kwargs)
    assert not (tmp_path / "report.md").exists()


def test_cli_bad_steps_exit_2(capsys):
    assert main(["reproduce", "--steps", "0", "--out", "unused"]) == 2
    assert "--steps" in capsys.readouterr().err


def test_cli_help_states_the_default_steps():
    import argparse

    from wbc.commands import reproduce as command

    parser = argparse.ArgumentParser()
    command.configure(parser)
    text = " ".join(parser.format_help().split())
    assert f"(default {R.DEFAULT_STEPS};" in text and f"min(N, {R.STUDY_STEPS})" in text


def test_a_run_that_raises_is_reported(monkeypatch, tmp_path):
    from wbc.apps.reproduce import runs

    real = runs.walk

    def walk(params, steps, **kw):
        if params.solver == "nullspace":
            raise RuntimeError("boom")
        return real(params, steps, **kw)

    monkeypatch.setattr(runs, "walk", walk)
    lines = []
    study = R.reproduce(
        tmp_path,
        steps=1,
        solvers=("fl", "nullspace"),
        energy_gains=(),
        jobs=1,
        progress=lines.append,
        step_lines=False,
        save_logs=False,
    )
    by_name = {r.name: r for r in study.runs}
    assert by_name["fl"].outcome == "ok"
    assert by_name["nullspace"].outcome == "error (RuntimeError: boom)"
    assert any("nullspace: error (RuntimeError: boom)" in line for line in lines)
    text = study.report.read_text()
    assert "| nullspace | nullspace | 5 | 1 | error (RuntimeError: boom) |" in text
    assert "`nullspace` did not run to the end: RuntimeError: boom" in text
    assert not (tmp_path / "logs").exists()


@pytest.mark.slow
def test_pool_runs_in_parallel_and_the_energy_law_has_rate_k_E(tmp_path):
    study = R.reproduce(
        tmp_path,
        steps=1,
        solvers=("fl",),
        energy_gains=(10.0,),
        jobs=2,
        progress=quiet,
        step_lines=False,
        save_logs=False,
    )
    runs = {r.name: r for r in study.runs}
    assert set(runs) == {"fl", "fl_kE10", "fl_ground"}
    assert all(r.result is not None and r.outcome == "ok" for r in runs.values())
    # fl realizes the template's CoM acceleration, so dE/dt = k_E (E_d - E), eq. (15)
    assert R.energy_rate(runs["fl_kE10"].result) == pytest.approx(10.0, rel=0.15)
    assert R.energy_rate(runs["fl"].result) == pytest.approx(5.0, rel=0.15)


def test_violations_leave_out_the_held_touchdown_sample():
    """A one-sample pull in the control period of a touchdown is the held single-support
    torque, reported apart; other episodes count."""
    from types import SimpleNamespace

    from wbc.apps.reproduce import violations
    from wbc.sim.hybrid import Event, EventKind

    events = {
        EventKind.TOUCHDOWN: [Event(EventKind.TOUCHDOWN, 0.14515)],
        EventKind.UNILATERAL_VIOLATION: [
            Event(EventKind.UNILATERAL_VIOLATION, 0.1452, {"samples": 1, "peak": 300.0}),
            Event(EventKind.UNILATERAL_VIOLATION, 0.2, {"samples": 3, "peak": 5.0}),
            Event(EventKind.UNILATERAL_VIOLATION, 0.3, {"samples": 1, "peak": 1e-9}),
        ],
    }
    log = SimpleNamespace(meta={"config": {"control_period": 1e-4}}, events_of=events.get)
    result = SimpleNamespace(log=log)
    duration, peak = violations(result)
    assert duration == pytest.approx(3e-4) and peak == 5.0
    assert violations(result, held=True) == (pytest.approx(1e-4), 300.0)


def test_a_positive_slip_energy_jump_is_the_new_springs_potential():
    """A foot that lands short of l0 starts its virtual spring compressed: the SLIP energy
    jumps up by 0.5 k (l0 - l)^2 at that touchdown, while the CoM's kinetic part of the
    jump stays a loss. Checked on a walk whose swing aims at a leg 5 cm shorter than l0
    from the second step on, beside the paper's design (which lands at l0)."""
    from types import SimpleNamespace

    import numpy as np

    from wbc.sim.hybrid import HybridSimulator
    from wbc.sim.loop import ClosedLoop
    from wbc.tasks.walking import WalkingController, WalkingParams, initial_state, slip_gait

    gait = slip_gait()

    def run(swing_l0: float):
        controller = WalkingController(WalkingParams(solver="fl"), gait=gait)
        state0 = initial_state(controller)
        controller.swing.l0 = swing_l0  # the swings planned after the first take-off
        log = ClosedLoop(controller, HybridSimulator()).run(state0, 1.5, max_steps=3)
        return SimpleNamespace(gait=gait, log=log, controller_log=controller.log.arrays())

    for r in (run(gait.params.l0), run(gait.params.l0 - 0.05)):
        jumps, spring = R.energy_jumps(r), R.new_spring_potential(r)
        assert len(jumps) == len(spring) >= 2
        assert np.all(jumps - spring < 0.0), (jumps, spring)  # the kinetic part: a loss
    paper, short = run(gait.params.l0), run(gait.params.l0 - 0.05)
    assert np.all(R.new_spring_potential(paper) < 0.05)  # lands at l0: nothing added
    spring, jumps = R.new_spring_potential(short), R.energy_jumps(short)
    assert spring.max() > 5.0 and jumps.max() > 0.0  # a jump up, made by the spring
