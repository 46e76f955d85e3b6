"""Tests of the live view (wbc.apps.live), `wbc live` and examples/live_viser.py.

Fast and without a browser: the session is stepped in the test's thread (as the app's
loop thread does), the app's frames are drawn by calling `LiveApp.frame` directly.
Every session runs the walking controller: a test that needs it fails, never skips,
when it does not run. Effects are measured against a twin session that was not
disturbed (the runs are deterministic). The real-browser test is
tests/test_live_browser.py.
"""

from __future__ import annotations

import math
import re
import socket
import threading

import numpy as np
import pytest
import scripts

from wbc.apps.live import LiveApp, LiveSession, LiveSettings, Snapshot
from wbc.apps.live import session as live_session
from wbc.apps.live.session import cached_gait
from wbc.apps.live.settings import GAINS
from wbc.cli import main
from wbc.exceptions import InvalidParameterError, NoSolutionFound, UnknownNameError
from wbc.sim.biped import Biped
from wbc.sim.hybrid import ControlOutput, EventKind, Mode, Outcome
from wbc.sim.loop import ClosedLoop
from wbc.sim.slip import SlipParams
from wbc.solvers import available_solvers, get_solver
from wbc.tasks.walking import WalkingController, WalkingParams

T = 1e-4  # the default control period [s]
BIPED = Biped()
#: outcomes of a run that the robot's motion ended (not the controller, not the clock)
FALLS = {Outcome.FALL, Outcome.KNEE_SINGULAR, Outcome.FOOT_BELOW_GROUND, Outcome.DIVERGED}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def walking(settings: LiveSettings | None = None, **kwargs) -> LiveSession:
    """A session that must be running the walking controller (else the test fails)."""
    s = LiveSession(settings, **kwargs)
    assert s.error is None, s.error
    assert isinstance(s.controller, WalkingController), s.summary
    return s


def factory_of(cls: type[WalkingController]):
    """A controller factory building `cls` as `build_controller` builds the default."""
    return lambda settings: cls(settings.walking_params(), gait=cached_gait(settings.slip_params()))


def run_until(s: LiveSession, condition, t_max: float, chunk: float = 0.01) -> Snapshot:
    while not condition(s.snapshot()) and s.ended is None and s.time < t_max:
        s.advance(chunk)
    snap = s.snapshot()
    assert condition(snap), f"not reached by t = {snap.t:.3f} s: {s.ended or s.summary}"
    return snap


def feet_by_leg(snap: Snapshot) -> dict[int, np.ndarray]:
    """World foot (x, z) of each physical leg, as the view labels them: the stance leg's
    on the stance foot, the other at the end of the model's swing chain."""
    stance = np.asarray(snap.stance_foot)
    return {snap.leg: stance, 1 - snap.leg: stance + BIPED.swing_foot(snap.q)}


@pytest.fixture(scope="module")
def app():
    app = LiveApp(walking(), port=free_port())
    yield app
    app.stop()


@pytest.fixture(scope="module")
def calm() -> Snapshot:
    """The undisturbed walk at t = 0.07 s, the twin of the pushed runs."""
    s = walking()
    s.advance(0.07)
    return s.snapshot()


# ------------------------------------------------------------------ settings, input checks


def _message(make) -> str:
    with pytest.raises(InvalidParameterError) as info:
        make()
    return str(info.value)


def test_settings_reject_bad_values_with_the_controllers_own_messages():
    with pytest.raises(UnknownNameError, match=r"'foo'.*fl, hqp, nullspace, wqp"):
        LiveSettings(solver="foo")
    # the controller's and the template's fields are validated by their own classes
    for live, own in (
        (lambda: LiveSettings(trunk_kp=-1.0), lambda: WalkingParams(trunk_kp=-1.0)),
        (lambda: LiveSettings(k_E=-1.0), lambda: WalkingParams(k_E=-1.0)),
        (lambda: LiveSettings(E_d=0.0), lambda: WalkingParams(E_d=0.0)),
        (lambda: LiveSettings(alpha=2.0), lambda: SlipParams(alpha=2.0)),
        (lambda: LiveSettings(energy=500.0), lambda: SlipParams(E=500.0)),
    ):
        assert _message(live) == _message(own)
    with pytest.raises(InvalidParameterError, match="speed"):
        LiveSettings(speed=0.0)
    session = walking()
    with pytest.raises(InvalidParameterError, match="k_E"):
        session.set(k_E=-1.0)  # raised in the caller's thread, nothing queued
    with pytest.raises(InvalidParameterError, match="duration"):
        session.push(duration=0.0)
    with pytest.raises(InvalidParameterError, match="port"):
        LiveApp(session, port=-1)
    for share in (0.0, 1.0, float("nan")):
        with pytest.raises(InvalidParameterError, match="compute_share"):
            LiveApp(session, port=free_port(), compute_share=share)


def test_settings_defaults_are_the_walking_controllers():
    assert LiveSettings().walking_params() == WalkingParams()
    assert LiveSettings().slip_params() == SlipParams()
    for solver in available_solvers():  # unset gains are each solver's own
        own = WalkingParams.for_solver(solver)
        settings = LiveSettings(solver=solver)
        assert settings.walking_params() == own
        assert {n: settings.gain(n) for n in GAINS} == {n: getattr(own, n) for n in GAINS}
    assert LiveSettings(solver="nullspace").gain("swing_force_kp") == 3e4
    assert LiveSettings(solver="nullspace", swing_force_kp=10.0).gain("swing_force_kp") == 10.0


def test_the_default_session_walks_with_the_walking_controller():
    s = walking()
    assert isinstance(s.loop, ClosedLoop)
    assert s.loop.controller is s.controller and s.loop.plant is s.sim
    snap = run_until(s, lambda snap: snap.step >= 1 and snap.mode is Mode.SINGLE, 0.6)
    assert s.ended is None and s.error is None
    assert (snap.controller, snap.solver) == ("WalkingController", "fl")
    assert snap.leg == 1  # took off from the first stance foot: the other leg stands
    kinds = [e.kind for e in s.sim.log.events]
    assert kinds.index(EventKind.TOUCHDOWN) < kinds.index(EventKind.TAKEOFF)
    assert len(s.controller.log.t) > 0  # the controller did the walking


# ------------------------------------------------------------------ commands between ticks


def test_settings_apply_between_ticks_not_before():
    s = walking()
    s.set(trunk_kp=100.0, solver="wqp")
    assert s.controller.trunk.kp == 400.0 and s.settings.trunk_kp is None  # only queued
    s.tick()
    np.testing.assert_allclose(s.controller.trunk.kp, 100.0)
    assert s.controller.params.trunk_kp == 100.0 and s.settings.trunk_kp == 100.0
    assert s.settings.solver == "wqp"
    assert s.snapshot().solver == "fl"  # the solver waits for the next touchdown


def test_commands_from_another_thread_are_applied_by_the_stepping_thread():
    s = walking()
    seen = []
    s.submit(lambda: seen.append(threading.current_thread()))
    worker = threading.Thread(target=lambda: s.set(k_E=2.0))
    worker.start()
    worker.join()
    s.advance(10 * T)
    assert seen == [threading.current_thread()]
    assert s.settings.k_E == 2.0 and s.controller.energy.k_E == 2.0


def _pushed(force: float, angle: float, duration: float) -> tuple[LiveSession, Snapshot]:
    """The walk pushed at t = 0.05 s, at t = 0.07 s (the time of `calm`)."""
    s = walking()
    s.advance(0.05)
    s.push(force, angle, duration)
    s.advance(0.02)
    return s, s.snapshot()


@pytest.mark.parametrize("angle", [0.0, 90.0, 45.0, -90.0])
def test_a_push_reaches_the_plant_with_its_direction_and_size(angle, calm):
    """The plant gets (F cos a, F sin a) at the trunk CoM, and the CoM's momentum takes
    it up: over a 20 ms push the CoM velocity changes by F dt / m, in the push's
    direction (the ground force changes little in so short a time)."""
    force, duration = 400.0, 0.02
    s, snap = _pushed(force, angle, duration)
    (push,) = s.sim.forces
    a = math.radians(angle)
    expected = force * np.array([math.cos(a), math.sin(a)])
    np.testing.assert_allclose(push.force, expected, atol=1e-9)
    p = BIPED.params
    assert push.frame == "hip" and push.offset == (p.com_ratio * p.trunk_length, 0.0)
    assert push.t_start == pytest.approx(0.05) and push.duration == duration
    assert snap.t == pytest.approx(calm.t) and snap.push is None  # the push has just ended
    dv = snap.com_vel - calm.com_vel
    np.testing.assert_allclose(dv, expected * duration / BIPED.mass, atol=0.025)
    if angle > 0:  # upwards: the vertical velocity gained is up, about F sin(a) dt / m
        assert dv[1] > 0.5 * expected[1] * duration / BIPED.mass


def test_the_push_shown_is_the_push_acting():
    s = walking()
    s.push(500.0, 30.0, 0.05)
    s.advance(0.02)
    np.testing.assert_allclose(s.snapshot().push, 500.0 * np.array([0.75**0.5, 0.5]))
    s.advance(0.04)
    assert s.snapshot().push is None  # the window has ended


def test_pause_stops_time_and_single_step_advances_one_period():
    s = walking()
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


def fallen_session() -> LiveSession:
    """A walk pushed backwards hard enough to end it."""
    s = walking()
    s.push(1500.0, 180.0, 0.1)
    for _ in range(20):
        s.advance(0.05)
        if s.ended:
            break
    return s


def test_a_fall_is_caught_and_reset_restarts():
    s = fallen_session()
    assert s.sim.outcome in FALLS and s.error is None
    assert re.fullmatch(rf"{s.sim.outcome.value} at t = \d\.\d{{3}} s", s.ended), s.ended
    t = s.snapshot().t
    s.advance(0.1)  # no exception, no motion: the run has ended
    assert s.snapshot().t == t and s.snapshot().ended == s.ended
    s.reset()
    s.advance(0.01)
    snap = s.snapshot()
    assert snap.ended is None and snap.t == pytest.approx(0.01) and snap.push is None


class _NoSolution(WalkingController):
    """A walking controller whose solver gives up after 1 ms."""

    def __call__(self, t, s):
        if t >= 1e-3:
            raise NoSolutionFound("QP infeasible (test)")
        return super().__call__(t, s)


class _Buggy(WalkingController):
    """A walking controller with a bug that shows after 1 ms."""

    def __call__(self, t, s):
        if t >= 1e-3:
            raise RuntimeError("solver exploded")
        return super().__call__(t, s)


def test_a_controller_failure_ends_the_run_with_its_message():
    s = LiveSession(controller_factory=factory_of(_NoSolution))
    s.advance(0.01)
    assert s.sim.outcome is Outcome.CONTROLLER_FAILURE
    assert s.ended == "controller_failure at t = 0.001 s: NoSolutionFound: QP infeasible (test)"
    assert s.error is None  # a typed outcome of the loop, not a bug
    assert s.snapshot().t == pytest.approx(1e-3)


def test_a_controller_bug_stops_the_run_as_an_error_shown_on_the_page(caplog):
    s = LiveSession(controller_factory=factory_of(_Buggy))
    app = LiveApp(s, port=free_port())
    try:
        for _ in range(4):
            app.frame(0.01)  # no exception escapes: the session stays up
        assert s.error == "RuntimeError at t = 0.0010 s: solver exploded" == s.ended
        assert s.sim.outcome is Outcome.CONTROLLER_FAILURE
        assert app.snapshot.error == s.error and app.snapshot.t == pytest.approx(1e-3)
        assert "RuntimeError" in caplog.text  # with its traceback on the log
        readout = app.panel.readout.content
        assert readout.startswith("**Error:** RuntimeError at t = 0.0010 s: solver exploded")
        assert app.panel.reset.color == "red"
        s.reset()  # the same factory: it walks again until the bug shows again
        s.advance(5e-4)
        assert s.error is None and s.ended is None and s.time == pytest.approx(5e-4)
    finally:
        app.stop()


def test_a_controller_that_cannot_start_is_an_error_not_a_stand_in():
    def factory(settings):
        raise RuntimeError("no stacks today")

    s = LiveSession(controller_factory=factory)
    assert s.controller is None and s.loop is None
    assert s.error == "the walking controller cannot start: RuntimeError: no stacks today"
    assert s.ended == s.error and s.summary == f"error: {s.error}"
    s.advance(0.01)
    assert s.time == 0.0 and s.snapshot() is None  # nothing runs, nothing pretends to
    app = LiveApp(s, port=free_port())
    try:
        app.frame(1 / 30)
        assert app.snapshot is None
        assert app.panel.readout.content.startswith(
            "**Error:** the walking controller cannot start: RuntimeError: no stacks today"
        )
        assert "controller: none" in app.panel.readout.content
        assert not any(h.visible for h in app.scene.segments.values())  # no robot drawn
        assert not app.scene.trunk.visible
    finally:
        app.stop()


def test_a_gait_that_does_not_exist_stops_the_reset_with_the_reason():
    s = walking()
    s.advance(0.01)
    s.set(alpha=1.0, energy=790.0)  # valid SLIP parameters without a walking gait
    s.reset()
    s.advance(0.01)
    assert s.controller is None and s.time == pytest.approx(0.01)  # the last state stays
    assert s.error.startswith("the walking controller cannot start: SimulationError:")
    assert "no period-1 walking gait" in s.error
    assert s.snapshot().error == s.error and s.snapshot().controller == "none"
    s.set(alpha=1.2, energy=824.0)
    s.reset()
    s.advance(0.01)
    assert s.error is None and isinstance(s.controller, WalkingController)
    assert s.time == pytest.approx(0.01)


def test_long_runs_do_not_grow_the_logs(monkeypatch):
    monkeypatch.setattr(live_session, "LOG_ROWS", 500)
    s = walking()
    s.advance(0.2)  # 2000 ticks
    assert len(s.sim.log) == 500 and len(s.controller.log.t) == 500
    assert s.sim.log.t[-1] == pytest.approx(0.2 - T) and s.ended is None


# ------------------------------------------------------------------ the walking controller


def test_live_settings_reach_the_walking_controllers_tasks():
    s = walking()
    s.set(k_E=2.0, E_d=800.0, swing_kp=300.0, trunk_force_kd=100.0)
    s.tick()
    c = s.controller
    assert (c.energy.k_E, c.energy.E_d) == (2.0, 800.0)
    np.testing.assert_allclose(c.swing.kp, 300.0)
    np.testing.assert_allclose(c.trunk.force_kd, 100.0)
    assert c.params.swing_kp == 300.0 and c.params.solver == "fl"


def test_the_solver_switches_at_the_next_touchdown():
    s = walking()
    s.set(solver="wqp")
    solvers = []  # the running solver after every tick, until the first touchdown
    while not solvers or s.sim.state.step == 0:
        assert s.ended is None and s.time < 0.6, s.ended
        events = s.tick()
        solvers.append(s.controller.params.solver)
    assert EventKind.TOUCHDOWN in [e.kind for e in events]  # the last tick had it
    assert set(solvers[:-1]) == {"fl"} and solvers[-1] == "wqp"
    assert type(s.controller.solver) is type(get_solver("wqp"))
    assert s.notice == f"solver 'wqp' active since t = {s.time:.3f} s"
    s.advance(0.05)  # and walks on with it
    assert s.ended is None and s.snapshot().solver == "wqp"


def test_a_solver_switch_brings_the_new_solvers_own_gains():
    """Unset gains follow the solver: nullspace gets its stiff swing at the switch (and
    the running fl controller keeps its own until then); a set gain is kept."""
    s = walking()
    s.set(solver="nullspace", trunk_kp=350.0)
    s.tick()
    np.testing.assert_allclose(s.controller.swing.force_kp, WalkingParams().swing_force_kp)
    run_until(s, lambda snap: snap.step >= 1, 0.6)
    c = s.controller
    assert s.snapshot().solver == "nullspace", s.notice
    own = WalkingParams.for_solver("nullspace")
    np.testing.assert_allclose(c.swing.force_kp, own.swing_force_kp)
    np.testing.assert_allclose(c.swing.force_kd, own.swing_force_kd)
    np.testing.assert_allclose(c.trunk.kp, 350.0)
    assert c.params == own.with_(trunk_kp=350.0)


def test_the_swing_path_passes_through_the_swing_foot():
    snap = walking(path_points=400).snapshot()  # t = 0: the foot is on its path (xi = 0)
    foot = snap.stance_foot + BIPED.swing_foot(snap.q)
    assert np.linalg.norm(snap.swing_path - foot, axis=1).min() < 5e-3


class _FootDown(WalkingController):
    """The walking controller, plus 1000 N pressing the lifted foot down for the first
    3 ms after the first take-off: the foot, still unarmed behind the stance foot,
    lands again (a re-contact), and the walk goes on."""

    t_off: float | None = None

    def __call__(self, t, s):
        out = super().__call__(t, s)
        if s.mode is Mode.SINGLE and s.step >= 1 and self.t_off is None:
            self.t_off = t
        if self.t_off is not None and t < self.t_off + 3e-3 and s.mode is Mode.SINGLE:
            down = BIPED.swing_foot_jacobian(s.q).T @ [0.0, -1000.0]
            return ControlOutput(tau=out.tau + down, request_takeoff=out.request_takeoff)
        return out


def _world_point(app: LiveApp, frame: str, local: tuple[float, float, float]) -> np.ndarray:
    """World (x, z) of a point given in a scene frame under /world (rotations about y),
    without the view's shift of /world (`follow`)."""
    h = app.server.scene._handle_from_node_name[frame]
    w, _, y, _ = h.wxyz
    angle = 2.0 * math.atan2(y, w)  # rotation about +y
    x, _, z = local
    p = h.position + np.array(
        [math.cos(angle) * x + math.sin(angle) * z, 0.0, -math.sin(angle) * x + math.cos(angle) * z]
    )
    return p[[0, 2]]


def _drawn_foot(app: LiveApp, leg: int) -> np.ndarray:
    return _world_point(app, f"/world/leg{leg}/shank", (BIPED.params.shank_length, 0.0, 0.0))


def test_a_recontact_gives_the_stance_back_to_the_leg_on_the_ground():
    """Take-off: the front leg (1) stands; the lifted rear foot pushed back to the ground
    (RECONTACT): the rear leg (0) stands again. The view must follow: each physical
    leg's foot, as labelled by the view, moves continuously through every take-off and
    re-contact, and the scene draws leg 0's foot on the rear foothold."""
    s = LiveSession(controller_factory=factory_of(_FootDown))
    app = LiveApp(s, port=free_port())
    try:
        run_until(s, lambda snap: snap.step >= 1, 0.5)  # double support from here
        rear, front = np.zeros(2), np.asarray(s.snapshot().front_foot)
        last, kinds, after_recontact = feet_by_leg(s.snapshot()), [], None
        while s.time < 0.32:
            events = [e.kind for e in s.tick()]
            snap = s.snapshot()
            feet = feet_by_leg(snap)
            for leg in (0, 1):  # no foot jumps: a wrong label would move it 0.5 m
                jump = np.linalg.norm(feet[leg] - last[leg])
                assert jump < 2e-3, f"leg {leg} jumped {jump:.3f} m at t = {snap.t:.4f} s"
            last = feet
            kinds += events
            if after_recontact is None and EventKind.RECONTACT in events:
                after_recontact = snap
        assert s.ended is None, s.ended
        assert EventKind.TAKEOFF in kinds and EventKind.RECONTACT in kinds
        assert kinds.index(EventKind.TAKEOFF) < kinds.index(EventKind.RECONTACT)
        snap = after_recontact
        assert snap is not None and snap.mode is Mode.DOUBLE and snap.step == 1
        assert snap.leg == 0  # back on the rear foot, which is leg 0's
        np.testing.assert_allclose(snap.stance_foot, rear, atol=1e-5)
        np.testing.assert_allclose(snap.front_foot, front, atol=1e-9)
        app.scene.update(snap, follow=False)
        np.testing.assert_allclose(_drawn_foot(app, 0), rear, atol=1e-5)
        np.testing.assert_allclose(_drawn_foot(app, 1), front, atol=1e-5)
    finally:
        app.stop()


# ------------------------------------------------------------------ scene and panel


def test_scene_is_built_once_and_moved(app, monkeypatch):
    scene = app.server.scene
    nodes = dict(scene._handle_from_node_name)

    def no_new_nodes(*args, **kwargs):
        raise AssertionError("a frame created a scene node")

    for name in dir(scene):
        if name.startswith("add_"):
            monkeypatch.setattr(scene, name, no_new_nodes)
    swing = tuple(app.scene.segments[1, "shank"].wxyz)
    for _ in range(3):
        app.frame(1 / 30)
    assert dict(scene._handle_from_node_name) == nodes
    assert tuple(app.scene.segments[1, "shank"].wxyz) != swing  # the swing leg moved
    # the drawn feet are the robot's
    snap = app.snapshot
    stance, swing_foot = snap.stance_foot, snap.stance_foot + BIPED.swing_foot(snap.q)
    np.testing.assert_allclose(_drawn_foot(app, snap.leg), stance, atol=1e-6)
    np.testing.assert_allclose(_drawn_foot(app, 1 - snap.leg), swing_foot, atol=1e-6)
    assert app.scene.world.position[0] == pytest.approx(-snap.com[0])  # centred on the CoM


def test_panel_shows_a_fall_and_reset_clears_it(app):
    session = app.session
    session.push(1500.0, 180.0, 0.1)
    for _ in range(20):
        app.frame(0.05)
        if app.snapshot.ended:
            break
    for _ in range(3):
        app.frame(1 / 30)
    assert session.sim.outcome in FALLS and session.error is None
    assert "**Stopped: " in app.panel.readout.content
    assert "at t =" in app.panel.readout.content
    assert app.panel.reset.color == "red"
    session.reset()
    for _ in range(3):
        app.frame(1 / 30)
    assert app.panel.readout.content.startswith("Running")
    assert app.panel.reset.color is None
    assert len(app.panel.plot_z.data[0]) >= 2


def test_gain_sliders_show_the_gains_in_force(app):
    """After a solver change the unset gains' sliders show the new solver's defaults,
    without fixing them as set values; a set gain keeps its slider."""
    assert tuple(app.panel.solver.options) == tuple(available_solvers())
    gains = app.panel._gains
    settings = app.session.settings
    assert gains["swing_force_kp"].value == settings.gain("swing_force_kp")
    app.session.set(solver="nullspace", trunk_kp=350.0)
    for _ in range(3):
        app.frame(1 / 30)
    nullspace = WalkingParams.for_solver("nullspace")
    assert gains["swing_force_kp"].value == nullspace.swing_force_kp
    assert gains["trunk_kp"].value == 350.0
    assert app.session.settings.swing_force_kp is None


# ------------------------------------------------------------------ command and example


def test_cli_live_serves_and_rejects_bad_options(capsys):
    assert main(["live", "--port", str(free_port()), "--seconds", "0.3"]) == 0
    out = capsys.readouterr().out
    assert "http://127.0.0.1:" in out and "(WalkingController, solver 'fl')" in out
    assert main(["live", "--port", "eighty"]) == 2
    assert "argument --port: value must be a real number, got 'eighty'" in capsys.readouterr().err
    assert main(["live", "--solver", "foo"]) == 2
    assert "unknown solver 'foo'" in capsys.readouterr().err


def test_example_runs_briefly(capsys):
    example = scripts.load("examples/live_viser.py")
    assert example.main(["--port", str(free_port()), "--seconds", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "WalkingController" in out and "simulated" in out
