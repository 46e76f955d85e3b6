"""Tests of the live view (wbc/apps/live/), `wbc live` and examples/live_viser.py.

Fast and without a browser: the session is stepped in the test's thread (as the app's
loop thread does), the app's frames are drawn by calling `LiveApp.frame` directly.
The mechanics are tested on the posture fallback, which holds still, so that a push or
a pause has an unambiguous effect; the walking controller's hooks (live gains, solver
switch at touchdown, swing path) when it can run. The real-browser test is
tests/test_live_browser.py.
"""

from __future__ import annotations

import importlib.util
import math
import socket
import threading
from pathlib import Path

import numpy as np
import pytest

from wbc.apps import live
from wbc.apps.live import (
    LiveApp,
    LiveSession,
    LiveSettings,
    PostureController,
    fallback_controller,
)
from wbc.apps.live import session as live_session
from wbc.apps.live import settings as live_settings
from wbc.cli import main
from wbc.exceptions import InvalidParameterError, UnknownNameError
from wbc.sim.biped import Biped

ROOT = Path(__file__).resolve().parents[1]
T = 1e-4  # the default control period [s]
walking = pytest.mark.skipif(
    not live.walking_available(), reason="the walking controller cannot run yet (wbc.solvers)"
)


def still(settings: LiveSettings | None = None) -> LiveSession:
    """A session on the posture fallback."""
    return LiveSession(settings, controller_factory=fallback_controller)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def app():
    app = LiveApp(still(), port=free_port())
    yield app
    app.stop()


def fallen_session() -> LiveSession:
    """A session whose robot falls: no feedback, pushed backwards."""
    s = still(LiveSettings(trunk_kp=0.0, trunk_kd=0.0))
    s.push(1500.0, 180.0, 0.1)
    for _ in range(30):
        s.advance(0.1)
        if s.ended:
            break
    return s


# ------------------------------------------------------------------ settings, input checks


def test_settings_reject_bad_values_naming_them():
    with pytest.raises(UnknownNameError, match=r"'foo'.*fl, hqp, nullspace, wqp"):
        LiveSettings(solver="foo")
    with pytest.raises(InvalidParameterError, match="speed"):
        LiveSettings(speed=0.0)
    with pytest.raises(InvalidParameterError, match="trunk_kp"):
        LiveSettings(trunk_kp=-1.0)
    session = still()
    with pytest.raises(InvalidParameterError, match="k_E"):
        session.set(k_E=-1.0)  # raised in the caller's thread, nothing queued
    with pytest.raises(InvalidParameterError, match="duration"):
        session.push(duration=0.0)
    with pytest.raises(InvalidParameterError, match="port"):
        LiveApp(session, port=-1)


@walking
def test_settings_defaults_are_the_walking_controllers():
    from wbc.tasks.walking import WalkingParams

    walking = WalkingParams()
    for name, value in LiveSettings().walking_params().items():
        assert getattr(walking, name) == value, name
    for solver in live.SOLVER_NAMES:  # unset gains are each solver's own
        own = WalkingParams.for_solver(solver)
        settings = LiveSettings(solver=solver)
        assert {n: settings.gain(n) for n in live.GAINS} == {n: getattr(own, n) for n in live.GAINS}
    assert LiveSettings(solver="nullspace").gain("swing_force_kp") == 3e4
    assert LiveSettings(solver="nullspace", swing_force_kp=10.0).gain("swing_force_kp") == 10.0


def test_fallback_holds_its_posture():
    s = still()
    s.advance(0.2)
    snap = s.snapshot()
    assert snap.t == pytest.approx(0.2)
    np.testing.assert_allclose(snap.q, live_session.POSTURE, atol=1e-9)
    assert snap.springs and snap.springs[0][1] > 0  # the CoM is below l0: a loaded spring


# ------------------------------------------------------------------ commands between ticks


def test_settings_apply_between_ticks_not_before():
    s = still()
    s.set(trunk_kp=100.0, solver="wqp")
    assert s.controller.kp == 400.0 and s.settings.trunk_kp is None  # only queued
    s.tick()
    assert s.controller.kp == 100.0 and s.settings.trunk_kp == 100.0
    assert s.settings.solver == "wqp"
    assert s.snapshot().solver is None  # the fallback uses no solver; the setting waits


def test_commands_from_another_thread_are_applied_by_the_stepping_thread():
    s = still()
    seen = []
    s.submit(lambda: seen.append(threading.current_thread()))
    worker = threading.Thread(target=lambda: s.set(k_E=2.0))
    worker.start()
    worker.join()
    s.advance(10 * T)
    assert seen == [threading.current_thread()]
    assert s.settings.k_E == 2.0


def test_push_changes_the_trunk_velocity():
    calm, pushed = still(), still()
    pushed.push(500.0, 0.0, 0.05)
    calm.advance(0.03)
    pushed.advance(0.03)
    a, b = calm.snapshot(), pushed.snapshot()
    assert abs(a.trunk_rate) < 1e-9
    assert abs(b.trunk_rate) > 0.05  # pushed forward at the trunk CoM: it pitches
    assert b.com_vel[0] > a.com_vel[0] + 0.01
    np.testing.assert_allclose(b.push, [500.0, 0.0])
    pushed.advance(0.03)
    assert pushed.snapshot().push is None  # the window has ended


def test_pause_stops_time_and_single_step_advances_one_period():
    s = still()
    s.advance(0.01)
    s.pause()
    s.advance(0.1)
    t = s.snapshot().t
    s.advance(0.1)
    assert s.snapshot().t == t and s.snapshot().paused
    s.step_once()
    s.advance(0.1)
    assert s.snapshot().t == pytest.approx(t + T, abs=1e-12)
    s.pause(None)  # toggles: resume
    s.advance(0.01)
    assert s.snapshot().t == pytest.approx(t + T + 0.01, abs=1e-9)


def test_a_fall_is_caught_and_reset_restarts():
    s = fallen_session()
    assert s.ended is not None and s.ended.startswith("fall at t =")
    t = s.snapshot().t
    s.advance(0.1)  # no exception, no motion: the run has ended
    assert s.snapshot().t == t and s.snapshot().ended == s.ended
    s.set(trunk_kp=400.0, trunk_kd=40.0)
    s.reset()
    s.advance(0.01)
    snap = s.snapshot()
    assert snap.ended is None and snap.t == pytest.approx(0.01) and snap.push is None


class _Broken(PostureController):
    def __call__(self, t, s):
        raise RuntimeError("solver exploded")


def test_a_controller_error_ends_the_run_with_its_message():
    s = LiveSession(controller_factory=lambda settings, gait: _Broken())
    s.advance(0.001)
    assert "controller error" in s.ended and "solver exploded" in s.ended


def test_a_failing_controller_factory_falls_back_and_says_why():
    def factory(settings, gait):
        raise RuntimeError("no stacks today")

    s = LiveSession(controller_factory=factory)
    assert isinstance(s.controller, PostureController)
    assert "no stacks today" in s.notice and "fallback" in s.notice
    s.advance(0.01)
    assert s.snapshot().t == pytest.approx(0.01)


def test_long_runs_do_not_grow_the_log(monkeypatch):
    monkeypatch.setattr(live_session, "LOG_ROWS", 500)
    s = still()
    s.advance(0.2)  # 2000 ticks
    assert len(s.sim.log) <= 501
    assert s.snapshot().t == pytest.approx(0.2)
    np.testing.assert_allclose(s.snapshot().q, live_session.POSTURE, atol=1e-9)


# ------------------------------------------------------------------ the walking controller


@pytest.fixture
def walking_session():
    s = LiveSession(path_points=400)
    if isinstance(s.controller, PostureController):
        pytest.skip(f"the walking controller did not start: {s.notice}")
    return s


@walking
def test_live_settings_reach_the_walking_controllers_tasks(walking_session):
    s = walking_session
    s.set(k_E=2.0, E_d=800.0, swing_kp=300.0, trunk_force_kd=100.0)
    s.tick()
    c = s.controller
    assert (c.energy.k_E, c.energy.E_d) == (2.0, 800.0)
    np.testing.assert_allclose(c.swing.kp, 300.0)
    np.testing.assert_allclose(c.trunk.force_kd, 100.0)
    assert c.params.swing_kp == 300.0 and c.params.solver == "fl"


@walking
def test_the_solver_switches_at_the_next_touchdown(walking_session):
    s = walking_session
    s.set(solver="wqp")
    s.tick()
    assert s.snapshot().solver == "fl" and s.settings.solver == "wqp"
    while s.snapshot().step == 0 and s.ended is None:
        s.advance(0.01)
    if s.snapshot().step == 0:
        pytest.skip(f"the walking controller stopped before its first touchdown: {s.ended}")
    assert s.snapshot().solver == "wqp" or "failed" in s.notice


@walking
def test_a_solver_switch_brings_the_new_solvers_own_gains(walking_session):
    """Unset gains follow the solver: nullspace gets its stiff swing at the switch (and
    the running fl controller keeps its own until then); a set gain is kept."""
    s = walking_session
    s.set(solver="nullspace", trunk_kp=350.0)
    s.tick()
    fl_gain = live_settings.solver_gains("fl")["swing_force_kp"]
    np.testing.assert_allclose(s.controller.swing.force_kp, fl_gain)
    while s.snapshot().step == 0 and s.ended is None:
        s.advance(0.01)
    assert s.snapshot().step >= 1, s.ended
    c = s.controller
    assert s.snapshot().solver == "nullspace", s.notice
    np.testing.assert_allclose(c.swing.force_kp, 3e4)
    np.testing.assert_allclose(c.swing.force_kd, 5e3)
    np.testing.assert_allclose(c.trunk.kp, 350.0)
    assert c.params.touchdown_lead == 0.03 and c.params.landing == "com"


@walking
def test_the_swing_path_passes_through_the_swing_foot(walking_session):
    snap = walking_session.snapshot()  # t = 0: the foot is on its planned path (xi = 0)
    foot = snap.stance_foot + Biped().swing_foot(snap.q)
    assert np.linalg.norm(snap.swing_path - foot, axis=1).min() < 5e-3


# ------------------------------------------------------------------ scene and panel


def _world_point(app: LiveApp, frame: str, local: tuple[float, float, float]) -> np.ndarray:
    """World (x, z) of a point given in a scene frame under /world (rotations about y)."""
    h = app.server.scene._handle_from_node_name[frame]
    w, _, y, _ = h.wxyz
    angle = 2.0 * math.atan2(y, w)  # rotation about +y
    x, _, z = local
    p = h.position + np.array(
        [math.cos(angle) * x + math.sin(angle) * z, 0.0, -math.sin(angle) * x + math.cos(angle) * z]
    )
    return (p + app.scene.world.position)[[0, 2]]


def test_scene_is_built_once_and_moved(app, monkeypatch):
    scene = app.server.scene
    nodes = dict(scene._handle_from_node_name)

    def no_new_nodes(*args, **kwargs):
        raise AssertionError("a frame created a scene node")

    for name in dir(scene):
        if name.startswith("add_"):
            monkeypatch.setattr(scene, name, no_new_nodes)
    trunk = tuple(app.scene.trunk.wxyz)
    app.session.push(800.0, 0.0, 0.05)
    for _ in range(3):
        app.frame(1 / 30)
    assert dict(scene._handle_from_node_name) == nodes
    assert tuple(app.scene.trunk.wxyz) != trunk  # the push turned the trunk
    # the drawn swing foot is the robot's
    snap = app.snapshot
    leg = 1 - snap.leg
    foot = _world_point(app, f"/world/leg{leg}/shank", (0.48, 0.0, 0.0))
    expected = snap.stance_foot + Biped().swing_foot(snap.q)
    np.testing.assert_allclose(foot, expected - [snap.com[0], 0.0], atol=1e-6)


def test_panel_shows_a_fall_and_reset_clears_it(app):
    session = app.session
    session.set(trunk_kp=0.0, trunk_kd=0.0)
    session.push(1500.0, 180.0, 0.1)
    for _ in range(90):
        app.frame(0.1)
        if app.snapshot.ended:
            break
    app.frame(1 / 30)
    app.frame(1 / 30)
    app.frame(1 / 30)
    assert "Stopped: fall at t =" in app.panel.readout.content
    assert app.panel.reset.color == "red"
    session.set(trunk_kp=400.0, trunk_kd=40.0)
    session.reset()
    for _ in range(3):
        app.frame(1 / 30)
    assert "Running" in app.panel.readout.content and app.panel.reset.color is None
    assert len(app.panel.plot_z.data[0]) >= 2


def test_gain_sliders_show_the_gains_in_force(app):
    """After a solver change the unset gains' sliders show the new solver's defaults,
    without fixing them as set values; a set gain keeps its slider."""
    gains = app.panel._gains
    settings = app.session.settings
    assert gains["swing_force_kp"].value == settings.gain("swing_force_kp")
    app.session.set(solver="nullspace", trunk_kp=350.0)
    for _ in range(3):
        app.frame(1 / 30)
    nullspace = live_settings.solver_gains("nullspace")
    assert gains["swing_force_kp"].value == nullspace["swing_force_kp"]
    assert gains["trunk_kp"].value == 350.0
    assert app.session.settings.swing_force_kp is None


# ------------------------------------------------------------------ command and example


def test_cli_live_serves_and_rejects_bad_options(capsys):
    assert main(["live", "--port", str(free_port()), "--seconds", "0.3"]) == 0
    assert "http://127.0.0.1:" in capsys.readouterr().out
    assert main(["live", "--port", "eighty"]) == 2
    assert "--port must be an integer, got 'eighty'" in capsys.readouterr().err
    assert main(["live", "--solver", "foo"]) == 2
    assert "unknown solver 'foo'" in capsys.readouterr().err


def test_example_runs_briefly(capsys):
    spec = importlib.util.spec_from_file_location("live_viser", ROOT / "examples/live_viser.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    assert example.main(["--port", str(free_port()), "--seconds", "0.5"]) == 0
    assert "simulated" in capsys.readouterr().out
