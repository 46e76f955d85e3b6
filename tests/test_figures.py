"""Tests of wbc.apps.figures: what each figure shows (axes, titles, lines, data ranges),
from a short real run and from one cut before its first step; and that the files of
`walk_figures` are written."""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np
import pytest
from matplotlib.collections import PathCollection
from matplotlib.figure import Figure

from wbc.apps import figures
from wbc.apps.walk import walk
from wbc.sim.hybrid import Outcome
from wbc.tasks.walking import WalkingParams

PNG = b"\x89PNG\r\n\x1a\n"


def quiet(_line: str) -> None:
    pass


@pytest.fixture(scope="module")
def run():
    """Two steps of fl: every figure has something to draw."""
    return walk(WalkingParams(solver="fl"), 2, progress=quiet)


@pytest.fixture(scope="module")
def stub():
    """A run cut before its first touchdown: no complete step (as a run that falls)."""
    return walk(WalkingParams(solver="nullspace"), 1, progress=quiet, max_time=0.05)


@pytest.fixture(scope="module")
def fallen(stub):
    """The stub as if it had fallen: the figures show its outcome."""
    log = copy.copy(stub.log)
    log.outcome = Outcome.FALL
    return replace(stub, log=log)


@pytest.fixture(scope="module")
def slip(run):
    return figures.slip_reference(run.gait, run.sim_time)


@pytest.fixture(params=["run", "stub"])
def result(request):
    return request.getfixturevalue(request.param)


def labels(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


def span(line) -> tuple[float, float]:
    x = np.asarray(line.get_xdata(), dtype=float)
    return float(np.nanmin(x)), float(np.nanmax(x))


def test_slip_reference_spans_the_run(run, slip):
    assert slip.t[0] == 0.0
    assert slip.t[-1] == pytest.approx(run.sim_time, abs=2e-3)


def test_configurations(run, stub, fallen):
    fig = figures.configurations(run)
    assert isinstance(fig, Figure)
    (ax,) = fig.axes
    assert ax.get_title().startswith("Fig. 6: configurations every 50 ms, fl, k_E = 5 1/s")
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x [m]", "z [m]")
    assert labels(ax) == ["CoM", "swing foot"]
    # two polylines (legs, trunk) per 50 ms sample of the run, the CoM, swing foot, ground
    n = len(np.arange(0.0, run.log.t[-1] + 1e-9, 0.05))
    assert len(ax.get_lines()) == 2 * n + 3
    com, swing, ground = ax.get_lines()[-3:]
    assert list(ground.get_ydata()) == [0.0, 0.0]
    assert np.all((0.8 < com.get_ydata()) & (com.get_ydata() < 1.1))  # CoM height [m]
    assert span(com) == pytest.approx((run.log.com[0, 0], run.log.com[-1, 0]), abs=1e-9)
    assert np.nanmin(swing.get_ydata()) > -0.01  # the swing foot stays above the ground
    assert figures.configurations(stub).axes[0].get_title().endswith("nullspace, k_E = 5 1/s")
    title = figures.configurations(fallen).axes[0].get_title()
    assert title.endswith(f"nullspace, k_E = 5 1/s [fall at t = {fallen.log.t[-1]:.2f} s]")


def test_com_height(run, fallen, slip):
    fig = figures.com_height([run, fallen], slip)
    top, bottom = fig.axes
    assert top.get_title() == "Fig. 7: vertical CoM motion, SLIP and robot (first 2.5 s)"
    assert (top.get_xlabel(), top.get_ylabel()) == ("t [s]", "CoM height z [m]")
    assert labels(top)[0] == "SLIP" and labels(top)[1] == "fl, k_E = 5 1/s"
    assert labels(top)[2] == "nullspace, k_E = 5 1/s [fall at t = 0.05 s]"
    assert len(top.get_lines()) == 3  # SLIP and the two runs
    for line in top.get_lines():
        z = line.get_ydata()
        assert np.all((0.8 < z) & (z < 1.1)), line.get_label()
        assert span(line)[1] <= 2.5
    assert span(top.get_lines()[1]) == pytest.approx((0.0, run.log.t[-1]))
    assert bottom.get_ylabel() == "z - z_SLIP [mm]"
    assert bottom.get_xlabel() == "phase (time from VLO / step time)"
    assert bottom.get_title() == "at equal phase: mean of the last 5 steps"
    deviation, _zero = bottom.get_lines()  # the fallen run has no step to compare
    assert span(deviation) == (0.0, 1.0) and deviation.get_label() == "fl"
    assert 0.1 < np.max(np.abs(deviation.get_ydata())) < 50.0  # [mm]: near, not equal


def test_slip_grf_is_the_wbc_slip_set(run):
    figs = figures.slip_grf(run.gait, steps=2)
    assert list(figs) == ["slip_com_path", "slip_grf", "slip_poincare"]
    (ax,) = figs["slip_grf"].axes
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("t [s]", "vertical GRF [N]")
    assert labels(ax) == ["leg 0", "leg 1", "total", "m g"]
    total = ax.get_lines()[2].get_ydata()
    m_g = run.gait.params.m * run.gait.params.g
    assert ax.get_lines()[3].get_ydata()[0] == pytest.approx(m_g)
    assert m_g < np.max(total) < 3 * m_g  # the double-support peak
    (ax,) = figs["slip_com_path"].axes
    assert ax.get_title().startswith("beside Fig. 8: SLIP CoM path from VLO (z, theta) = (0.979")
    assert np.all((0.8 < ax.get_lines()[0].get_ydata()) & (ax.get_lines()[0].get_ydata() < 1.1))
    assert figs["slip_poincare"].axes[0].get_title().startswith("beside Fig. 13/14: ")
    assert figs["slip_grf"].axes[0].get_title().startswith("Fig. 8: ")


def test_spring_forces(run, fallen, slip):
    fig = figures.spring_forces(run, slip)
    ax, phase = fig.axes
    assert ax.get_title().startswith("Fig. 9: virtual spring forces, fl, k_E = 5 1/s")
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("t [s]", "vertical spring force [N]")
    assert labels(ax) == ["SLIP total", "leg 0", "leg 1", "total", "m g"]
    t = run.controller_log["t"]
    leg0, leg1, total = ax.get_lines()[1:4]
    assert span(leg0) == pytest.approx((t[0], t[-1]))
    np.testing.assert_allclose(total.get_ydata(), leg0.get_ydata() + leg1.get_ydata())
    assert ax.get_xlim() == pytest.approx((0.0, t[-1]))
    assert labels(figures.spring_forces(run).axes[0]) == ["leg 0", "leg 1", "total", "m g"]
    # below: the total over each of the last steps at equal phase, and the SLIP's step
    assert phase.get_xlabel() == "phase (time from VLO / step time)"
    slip_step, *steps = phase.get_lines()
    assert len(steps) == len(run.steps) == 2
    assert span(slip_step) == span(steps[0]) == (0.0, 1.0)
    for line in steps:  # a step's total force: one double support above m g
        assert line.get_ydata().max() > run.gait.params.m * run.gait.params.g
    title = figures.spring_forces(fallen).axes[0].get_title()
    assert title == "Fig. 10: virtual spring forces, nullspace, k_E = 5 1/s [fall at t = 0.05 s]"


def test_energy(run, fallen):
    fig = figures.energy([run, fallen])
    top, bottom = fig.axes
    assert top.get_title() == "Fig. 11: energy control, fl, nullspace"
    assert top.get_ylabel() == "SLIP energy E [J]"
    assert (bottom.get_xlabel(), bottom.get_ylabel()) == ("t [s]", "robot kinetic +\npotential [J]")
    assert labels(top) == [
        "fl, k_E = 5 1/s (1/k_E = 0.2 s)",
        "nullspace, k_E = 5 1/s (1/k_E = 0.2 s) [fall at t = 0.05 s]",
        f"E_d = {run.gait.params.E:g} J",
    ]
    line = top.get_lines()[0]
    assert span(line) == pytest.approx((0.0, run.controller_log["t"][-1]))
    assert span(line)[1] == pytest.approx(run.sim_time, abs=1e-3)  # the run's time
    assert np.all(np.abs(line.get_ydata() - run.gait.params.E) < 0.05 * run.gait.params.E)
    assert len(bottom.get_lines()) == 2  # the robot's energy per run
    assert span(bottom.get_lines()[0]) == pytest.approx((0.0, run.log.t[-1]))
    assert figures.energy([fallen]).axes[0].get_title() == "Fig. 12: energy control, nullspace"


def test_poincare(run, stub):
    fig = figures.poincare(run)
    ax, colorbar = fig.axes
    assert ax.get_title() == "Fig. 13: VLO section, fl"
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("theta [rad]", "z [m]")
    assert colorbar.get_ylabel() == "VLO number"
    assert labels(ax) == ["mean of the last 2", "SLIP fixed point"]
    (dots,) = [c for c in ax.collections if isinstance(c, PathCollection)]
    pts = dots.get_offsets()
    assert len(pts) == 1 + len(run.steps)  # the start and one VLO per step
    fp = run.gait.fixed_point
    assert tuple(pts[0]) == pytest.approx((fp.theta, fp.z))
    assert np.all((0.9 < pts[:, 1]) & (pts[:, 1] < 1.05))  # VLO heights [m]
    stub_ax = figures.poincare(stub).axes[0]
    assert [t.get_text() for t in stub_ax.texts] == ["no complete step"]
    assert labels(stub_ax) == ["SLIP fixed point"]


def test_walk_figures_writes_the_per_run_set(run, tmp_path):
    paths = figures.walk_figures(run, tmp_path / "out")
    assert [p.name for p in paths] == [
        f"{kind}_fl.png"
        for kind in ("configurations", "com_height", "spring_forces", "energy", "poincare")
    ]
    for p in paths:
        data = p.read_bytes()
        assert data[:8] == PNG and len(data) > 5_000, p


def test_figure_numbers_follow_the_paper():
    assert figures.figure_number("springs", "fl") == "Fig. 9"
    assert figures.figure_number("energy", "nullspace") == "Fig. 12"
    assert figures.figure_number("poincare", "fl") == "Fig. 13"
    assert figures.figure_number("poincare", "wqp") == "as Fig. 13/14"


def test_energy_axes_fit_the_runs_that_walked(run, fallen):
    """A run that fell with its energy running away (e.g. 1900 J) is drawn clipped to
    the axes of the runs that walked, labelled with its outcome, with a cross at its end."""
    log = dict(fallen.controller_log)
    log["slip_energy"] = np.linspace(log["slip_energy"][0], 1900.0, len(log["t"]))
    runaway = replace(fallen, controller_log=log)
    top, _ = figures.energy([run, runaway]).axes
    lo, hi = top.get_ylim()
    walked = run.controller_log["slip_energy"]
    assert lo <= walked.min() and walked.max() <= hi < 1000.0  # not set by the 1900 J
    assert any("[fall at t = 0.05 s]" in text for text in labels(top))
    (cross,) = [ln for ln in top.get_lines() if ln.get_marker() == "x"]
    assert cross.get_xdata()[0] == pytest.approx(log["t"][-1])
    assert cross.get_ydata()[0] == pytest.approx(hi)  # clipped to the top of the axes
    assert figures.energy([run, runaway], t_max=0.02).axes[0].get_xlim() == (0.0, 0.02)
    # every run failed: the axes fit them all
    alone, _ = figures.energy([runaway]).axes
    assert alone.get_ylim()[1] > 1900.0
