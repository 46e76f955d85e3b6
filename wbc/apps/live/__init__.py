"""Live view of the closed loop in the browser (viser): the robot, its SLIP template, controls.

Three layers, each usable without the next:

* `LiveSettings`: everything the user can change (frozen, validated).
* `LiveSession`: the closed loop, a controller driving a `HybridSimulator`. It is stepped
  by one thread only. Other threads (viser runs GUI callbacks in a thread pool) never
  touch it: they call its command methods (`set`, `push`, `pause`, `step_once`,
  `reset`), which validate in the caller's thread and queue the change; the stepping
  thread applies the queue before every control period, so no setting ever changes in
  the middle of a tick.
* `LiveApp`: the viser server. Its thread runs the loop in real time: per display
  frame (`display_rate`, 30 Hz) it advances the session by speed x elapsed wall time,
  giving up when the frame's compute budget is spent (the readout then says that the
  machine cannot keep up), and moves the scene to the new state. The scene is built
  once; a frame only assigns positions, orientations, scales and colours of existing
  nodes.

When to change what: gains, k_E and E_d apply at the next control period; a new
solver at the next touchdown (the stacks are rebuilt while the swing task is idle)
or on reset; alpha and the walking energy define the SLIP gait and apply on reset.

While the walking controller cannot run (no `wbc.solvers.get_solver` or no
`wbc.tasks.walking.initial_state`) or fails to build, the session drives the robot
with `PostureController` behind the same interface and says so on screen; a failure
while running (a solver error, a fall) stops the run, shows why and waits for Reset.
"""

from wbc.apps.live.app import LiveApp
from wbc.apps.live.session import (
    LiveSession,
    PostureController,
    Snapshot,
    build_controller,
    fallback_controller,
)
from wbc.apps.live.settings import (
    GAINS,
    SOLVER_NAMES,
    LiveSettings,
    walking_available,
)

__all__ = [
    "GAINS",
    "SOLVER_NAMES",
    "LiveApp",
    "LiveSession",
    "LiveSettings",
    "PostureController",
    "Snapshot",
    "build_controller",
    "fallback_controller",
    "walking_available",
]
