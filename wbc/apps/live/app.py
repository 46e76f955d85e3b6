"""The live view's server (`LiveApp`): the viser server and the thread running the loop.

Per display frame (`display_rate`, 30 Hz by default) the loop thread advances the
session by speed x elapsed wall time, within a compute budget of `compute_share` of
the frame (the rest is for drawing, ~2 ms, and viser's own thread), then moves the
scene and refreshes the panel. It is the session's stepping thread: GUI callbacks only
queue commands.
"""

from __future__ import annotations

import logging
import threading
import time

import viser

from wbc import checks
from wbc.apps.live.panel import ControlPanel
from wbc.apps.live.scene import RobotScene
from wbc.apps.live.session import LiveSession, Snapshot
from wbc.exceptions import InvalidParameterError

__all__ = ["LiveApp"]

_log = logging.getLogger(__name__)


class LiveApp:
    """The viser server with its scene and panel, and the thread running the loop in real time.

    Args:
        session: the closed loop (a default `LiveSession` when None).
        host: interface to serve on (127.0.0.1: this machine only).
        port: TCP port (viser moves to the next free one if it is taken; see `url`).
        display_rate: scene updates per second [Hz].
        compute_share: the share of a frame the simulation may take, in (0, 1); 0.9
            leaves the ~2 ms of drawing (at 30 Hz, 7 % of a frame) and viser's thread the
            rest (0.8: the live view with Chromium on 2 cores ran 5-45 % slower).
        history: time window of the plots [s] (simulated time).
    """

    def __init__(
        self,
        session: LiveSession | None = None,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        display_rate: float = 30.0,
        compute_share: float = 0.9,
        history: float = 10.0,
    ) -> None:
        self.session = session if session is not None else LiveSession()
        self.display_rate = checks.positive("display_rate", display_rate, "[Hz]")
        self.compute_share = checks.in_range("compute_share", compute_share, 0.0, 1.0)
        checks.positive("history", history, "[s]")
        if not isinstance(port, int) or isinstance(port, bool) or not 0 <= port <= 65535:
            raise InvalidParameterError(f"port must be an int in [0, 65535], got {port!r}")
        self.server = viser.ViserServer(host=host, port=port, label="wbc live", verbose=False)
        # no share button: the view is local and must not reach out to the internet
        self.server.gui.configure_theme(show_share_button=False)
        camera = self.server.initial_camera
        camera.position, camera.look_at = (0.4, -2.8, 0.9), (0.15, 0.0, 0.6)
        self.scene = RobotScene(self.server, self.session.robot.params, self.session.path_points)
        self.panel = ControlPanel(self.server, self.session, history)
        self.fps = self.rtf = 0.0  #: smoothed frame rate [1/s] and real-time factor
        self.behind = False  #: most recent frames ran out of compute budget
        self.frames = 0  #: display frames drawn so far
        #: the last frame's state (None: no controller could start), safe to read from
        #: any thread
        self.snapshot: Snapshot | None
        self._late = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.frame(0.0)

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def start(self) -> LiveApp:
        """Run the loop in its own thread; returns self."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._loop, name="wbc-live", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the loop and the server."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.server.stop()

    def serve_forever(self) -> None:
        """Start, then block until Ctrl+C (which stops the server)."""
        self.start()
        try:
            while self._thread is not None and self._thread.is_alive():
                self._thread.join(timeout=0.5)
        finally:
            self.stop()

    def frame(self, wall_dt: float, deadline: float | None = None) -> None:
        """One display frame: advance the session by speed x `wall_dt` [s], then draw it."""
        session = self.session
        t0 = session.time
        kept_up = session.advance(session.settings.speed * wall_dt, deadline)
        snap = session.snapshot()
        if wall_dt > 0.0:  # exponential means over about one second
            a = min(1.0, wall_dt)
            self.fps += a * (1.0 / wall_dt - self.fps)
            self.rtf += a * ((session.time - t0) / wall_dt - self.rtf)
            self._late += a * (float(not kept_up) - self._late)
        self.behind = self._late > 0.5
        self.snapshot = snap
        with self.server.atomic():  # the robot moves as one piece
            self.scene.update(snap, self.panel.follow.value)
        self.panel.record(snap)
        if self.frames % 3 == 0:  # text at 10 Hz, plots at ~4 Hz are plenty
            self.panel.update(snap, self.fps, self.rtf, self.behind)
        if self.frames % 8 == 0:
            self.panel.plot()
        self.frames += 1

    def _loop(self) -> None:
        period, share = 1.0 / self.display_rate, self.compute_share
        last = time.perf_counter()
        while not self._stop.is_set():
            start = time.perf_counter()
            try:  # leave ~20 % of the frame to drawing and to viser's own thread
                self.frame(min(start - last, 2.0 * period), deadline=start + share * period)
            except Exception as exc:  # a bug in the view: keep the page alive, say so
                notice = f"view error: {type(exc).__name__}: {exc}"
                if notice != self.session.notice:  # one traceback per error, not per frame
                    _log.error("live view frame failed", exc_info=exc)
                self.session.notice = notice
            last = start
            self._stop.wait(max(0.0, start + period - time.perf_counter()))
