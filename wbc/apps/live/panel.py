"""The live view's GUI panel (`ControlPanel`): readout, controls, plots.

The controls only call the session's command methods (they run in viser's callback
threads); the readout and the plots are refreshed by the loop thread (`LiveApp`).
The readout's first line is the run's status: running, paused, stopped (why), or an
error (a controller that cannot start or that raised), never hidden.
"""

from __future__ import annotations

import collections
from typing import Any

import numpy as np
import viser

from wbc.apps.live.session import LiveSession, Snapshot
from wbc.apps.live.settings import GAINS
from wbc.exceptions import WbcError
from wbc.sim.hybrid import Mode
from wbc.solvers import available_solvers

__all__ = ["ControlPanel"]

_SECONDS = {"x": {"time": False}}  # uPlot reads x as a date unless told otherwise
_MARKDOWN = str.maketrans({c: "\\" + c for c in "\\`*_[]<>#|~"})


def _md(text: str) -> str:
    """`text` with Markdown's special characters escaped (messages name fields such as
    ``push_duration``, whose underscores would otherwise turn into italics)."""
    return text.translate(_MARKDOWN)


class ControlPanel:
    """The GUI: readout, controls (each forwarded to the session's commands) and plots.

    Args:
        server: the viser server whose GUI to fill.
        session: the session the controls command and the readout describes.
        history: time window of the plots [s] (simulated time).
    """

    def __init__(self, server: viser.ViserServer, session: LiveSession, history: float) -> None:
        gui, s = server.gui, session.settings
        self._gui, self.session = gui, session
        self.readout = gui.add_markdown("starting...")
        with gui.add_folder("Run"):
            self.pause = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE)
            self.step = gui.add_button("Single step", icon=viser.Icon.PLAYER_TRACK_NEXT)
            self.reset = gui.add_button("Reset", icon=viser.Icon.REFRESH)
            self.speed = self._slider("speed", "Speed factor", 0.05, 2.0, 0.05, s.speed)
            self.follow = gui.add_checkbox("Follow robot", True)
        with gui.add_folder("Plots"):
            empty = (np.zeros(1), np.zeros(1))
            self.plot_z = gui.add_uplot(
                empty,
                ({"label": "t [s]"}, {"label": "CoM z [m]", "stroke": "#3465a4"}),
                title="CoM height",
                scales=_SECONDS,
                aspect=2.0,
            )
            self.plot_e = gui.add_uplot(
                (*empty, np.zeros(1)),
                (
                    {"label": "t [s]"},
                    {"label": "robot K+U [J]", "stroke": "#cc0000"},
                    {"label": "SLIP E [J]", "stroke": "#4e9a06"},
                ),
                title="Total energy",
                scales=_SECONDS,
                aspect=2.0,
            )
        with gui.add_folder("Controller"):
            self.solver = gui.add_dropdown("Solver", available_solvers(), initial_value=s.solver)
            self.solver.on_update(lambda _: self._set(solver=self.solver.value))
            self._slider("k_E", "k_E [1/s]", 0.0, 20.0, 0.5, s.k_E)
            E_d = s.energy if s.E_d is None else s.E_d
            self._slider("E_d", "E_d [J]", 700.0, 1000.0, 1.0, E_d)
        with gui.add_folder("Push (trunk CoM)"):
            self._slider("push_force", "force [N]", 0.0, 2000.0, 10.0, s.push_force)
            self._slider("push_angle", "direction [deg]", -180.0, 180.0, 5.0, s.push_angle)
            self._slider("push_duration", "duration [s]", 0.01, 0.5, 0.01, s.push_duration)
            self.push = gui.add_button("Push", icon=viser.Icon.HAND_STOP)
        with gui.add_folder("Gait (applies on reset)"):
            self._slider("alpha", "alpha [rad]", 1.0, 1.4, 0.01, s.alpha)
            self._slider("energy", "energy [J]", 790.0, 900.0, 1.0, s.energy)
        with gui.add_folder("Gains", expand_by_default=False):
            self._gains = {
                name: self._slider(name, label, 0.0, hi, hi / 200, s.gain(name), gain=True)
                for name, (label, hi) in GAINS.items()
            }
            self._shown_solver = s.solver
        self.pause.on_click(lambda _: session.pause(None))
        self.step.on_click(lambda _: session.step_once())
        self.reset.on_click(lambda _: session.reset())
        self.push.on_click(lambda _: session.push())
        self._window = history  # [s] of simulated time
        self._history: collections.deque = collections.deque()

    def _set(self, **changes: Any) -> None:
        try:
            self.session.set(**changes)
        except WbcError as exc:  # GUI callbacks run in viser's pool: show, don't raise
            message = str(exc)
            self.session.submit(lambda: setattr(self.session, "notice", message))

    def _slider(
        self,
        field: str,
        label: str,
        lo: float,
        hi: float,
        step: float,
        value: float,
        gain: bool = False,
    ) -> viser.GuiSliderHandle:
        """A slider that sets the settings' `field` (a gain only when moved off the value
        in force, so that showing a new solver's defaults does not fix them)."""
        value = min(max(float(value), lo), hi)
        handle = self._gui.add_slider(label, min=lo, max=hi, step=step, initial_value=value)

        def changed(_: Any) -> None:
            if not gain or float(handle.value) != self.session.settings.gain(field):
                self._set(**{field: float(handle.value)})

        handle.on_update(changed)
        return handle

    def update(self, snap: Snapshot | None, fps: float, rtf: float, behind: bool) -> None:
        """Refresh the readout and the buttons' states (and the gains after a solver
        change: unset ones now show the new solver's defaults).

        Args:
            snap: the session's state (None: there is none, no controller could start).
            fps: display frame rate [1/s]; rtf: real-time factor achieved.
            behind: whether the last frames ran out of compute budget.
        """
        session, s = self.session, self.session.settings
        if s.solver != self._shown_solver:
            self._shown_solver = s.solver
            for name, handle in self._gains.items():
                handle.value = min(max(s.gain(name), handle.min), handle.max)
        self.pause.label = "Resume" if session.paused else "Pause"
        self.step.disabled = not session.paused
        self.reset.color = "red" if session.ended else None
        if session.error:
            status = f"**Error:** {_md(session.error)}  \n**Stopped.** Press *Reset*."
        elif session.ended:
            status = f"**Stopped: {_md(session.ended)}.** Press *Reset*."
        elif session.paused:
            status = "**Paused.**"
        elif behind:
            status = f"**Cannot keep up:** real-time factor {rtf:.2f} < speed {s.speed:g}."
        else:
            status = "Running."
        c = session.controller
        if c is None:
            controller, solver = "none", f"`{s.solver}` (no controller runs)"
        elif c.params.solver != s.solver:
            controller, solver = type(c).__name__, f"`{c.params.solver}` → `{s.solver}`"
            solver += " at the next touchdown"
        else:
            controller, solver = type(c).__name__, f"`{c.params.solver}`"
        lines = [status, f"controller: {controller}; solver: {solver}"]
        if snap is not None:
            phase = "single support" if snap.mode is Mode.SINGLE else "double support"
            lines += [
                f"t = {snap.t:.4f} s · steps {snap.step} · {phase}"
                + (" · **push**" if snap.push is not None else ""),
                f"E = {snap.energy:.1f} J (robot K+U) · {snap.slip_energy:.1f} J (SLIP)",
                f"trunk rate {snap.trunk_rate:+.3f} rad/s · CoM z {snap.com[1]:.3f} m",
            ]
        lines.append(f"real-time factor {rtf:.2f} · {fps:.0f} frames/s")
        if session.notice:
            lines.append(f"_{_md(session.notice)}_")
        self.readout.content = "  \n".join(lines)

    def record(self, snap: Snapshot | None) -> None:
        """Add a sample to the plot history (cleared when time runs backwards: a reset)."""
        h = self._history
        if snap is None:
            return
        if h and snap.t < h[-1][0]:
            h.clear()
        if not h or snap.t > h[-1][0]:
            h.append((snap.t, float(snap.com[1]), snap.energy, snap.slip_energy))
        while h[0][0] < snap.t - self._window:
            h.popleft()

    def plot(self) -> None:
        """Send the plot history to the browser."""
        if len(self._history) < 2:
            return
        t, z, e, es = np.array(self._history).T
        self.plot_z.data = (t, z)
        self.plot_e.data = (t, e, es)
