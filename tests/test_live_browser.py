"""The live view in a real browser: Debian's Chromium driven by Playwright (sync API).

The server runs in-process on a free port; the test opens the page and checks that
the 3-D scene really rendered (a render taken by the browser is not uniform), then
works the GUI as a user: switches the solver, pushes and sees the plant get the push,
pauses and sees time stop. The robot runs the walking controller. A second test opens
the page of a session whose controller cannot start and finds the error on it. The
server side is read only through `LiveApp.snapshot` (which the loop thread publishes
every frame) and the session's settings.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from wbc.apps.live import LiveApp, LiveSession, LiveSettings

CHROMIUM = Path("/usr/bin/chromium")
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-dev-shm-usage",
]

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        not CHROMIUM.exists(), reason=f"{CHROMIUM} not found: install Debian's chromium package"
    ),
]


def wait_until(condition: Callable[[], bool], timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.02)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def app():
    # a quarter of real time, which this machine keeps up with, leaves CPU to Chromium
    session = LiveSession(LiveSettings(speed=0.25))
    assert session.error is None, session.error  # the walking controller runs
    app = LiveApp(session, port=free_port()).start()
    yield app
    app.stop()


def test_live_view_in_chromium(app):
    from playwright.sync_api import expect, sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=ARGS, headless=True)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            page.goto(app.url)

            # the 3-D scene rendered: the browser's own render of it is not uniform
            wait_until(lambda: app.server.get_clients(), 30, "the page to connect")
            client = next(iter(app.server.get_clients().values()))
            image = client.get_render(240, 320, timeout=30)
            assert image.shape[:2] == (240, 320)
            assert image.std() > 10.0
            assert len(np.unique(image.reshape(-1, image.shape[-1]), axis=0)) > 50

            # the panel is live, and the walking controller drives the robot
            expect(page.get_by_text("controller: WalkingController").first).to_be_visible(
                timeout=20_000
            )

            # solver through the dropdown
            page.get_by_role("combobox", name="Solver").click()
            page.get_by_role("option", name="wqp").click()
            wait_until(lambda: app.session.settings.solver == "wqp", 10, "the solver setting")
            expect(page.locator("code", has_text="wqp").first).to_be_visible(timeout=10_000)

            # push: the plant gets the force (the settings' 300 N forward for 0.1 s)
            assert app.snapshot.push is None
            page.get_by_role("button", name="Push").click()
            wait_until(lambda: app.snapshot.push is not None, 10, "the push to act")
            np.testing.assert_allclose(app.snapshot.push, [300.0, 0.0], atol=1e-9)

            # pause: time stops, the page says so; resume: it runs again
            page.get_by_role("button", name="Pause").click()
            wait_until(lambda: app.snapshot.paused, 10, "the pause")
            t = app.snapshot.t
            time.sleep(0.5)
            assert app.snapshot.t == t
            expect(page.get_by_text("Paused.")).to_be_visible(timeout=10_000)
            page.get_by_role("button", name="Resume").click()
            wait_until(lambda: app.snapshot.t > t, 10, "time to run again")
        finally:
            browser.close()


def test_an_error_is_on_the_page():
    """A controller that cannot start: the page says so, in its first line."""
    from playwright.sync_api import expect, sync_playwright

    def factory(settings):
        raise RuntimeError("no stacks today")

    app = LiveApp(LiveSession(controller_factory=factory), port=free_port()).start()
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=ARGS, headless=True)
            try:
                page = browser.new_page(viewport={"width": 1280, "height": 900})
                page.goto(app.url)
                message = "the walking controller cannot start: RuntimeError: no stacks today"
                expect(page.get_by_text(message).first).to_be_visible(timeout=30_000)
                expect(page.get_by_text("controller: none").first).to_be_visible()
            finally:
                browser.close()
    finally:
        app.stop()
