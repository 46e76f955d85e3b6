"""Live view of the closed loop in the browser (viser): the robot, its SLIP template, controls.

Layers, each usable without the next:

* `LiveSettings` (`settings`): everything the user can change (frozen, validated as
  the walking controller's own `WalkingParams` and the template's `SlipParams`).
* `LiveSession` (`session`): the closed loop (`wbc.sim.loop.ClosedLoop` of the walking
  controller and the hybrid plant), stepped by one thread, commanded from any through
  a queue applied between control periods.
* `RobotScene` (`scene`) and `ControlPanel` (`panel`): the 3-D scene and the GUI.
* `LiveApp` (`app`): the viser server. Its thread runs the loop in real time: per
  display frame it advances the session by speed x elapsed wall time, giving up when
  the frame's compute budget is spent (the readout then says that the machine cannot
  keep up), and moves the scene to the new state.

A run that stops (a fall, a controller failure, a controller that cannot start or that
raised) stays on the page with its reason until Reset; there is no stand-in controller.
"""

from wbc.apps.live.app import LiveApp
from wbc.apps.live.panel import ControlPanel
from wbc.apps.live.scene import RobotScene
from wbc.apps.live.session import LiveSession, Snapshot, build_controller
from wbc.apps.live.settings import GAINS, LiveSettings

__all__ = [
    "GAINS",
    "ControlPanel",
    "LiveApp",
    "LiveSession",
    "LiveSettings",
    "RobotScene",
    "Snapshot",
    "build_controller",
]
