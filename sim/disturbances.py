"""Controller wrappers for robustness studies: sensor noise and control delay.

The plant and the template know no controller, so these wrap any
callable ``controller(t, state) -> tau | ControlOutput`` and are themselves such a
callable. Attributes they do not define are read from the wrapped controller (so a
wrapped `WalkingController` still exposes ``gait``, ``log``, ...).

* `SensorNoise`: the controller sees ``q + n_q`` and ``v + n_v``, with independent
  zero-mean Gaussian samples drawn every control period from a seeded generator.
* `ControlDelay`: the plant receives, at period n, the output the controller computed
  at period ``n - k`` (the first output is held over the first k periods). A torque
  vector acts on physical actuators: one computed before a take-off (the plant then
  relabels its coordinates, `wbc.sim.interface.relabel`) and applied after it is
  mapped into the new coordinates by `relabel_torque`, as the plant does with the
  torque held through a forced take-off. Which labelling an output was computed in
  is read from the measured `SimState.stance_leg`, which the plant keeps.
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace
from typing import Any

import numpy as np

from wbc import checks
from wbc.exceptions import InvalidParameterError
from wbc.sim.interface import ControlOutput, Mode, SimState, other_leg, relabel_torque
from wbc.sim.loop import Controller

__all__ = ["ControlDelay", "ControllerWrapper", "SensorNoise"]


class ControllerWrapper:
    """Base of the wrappers: holds the wrapped controller and forwards attribute reads.

    Args:
        controller: ``controller(t, state) -> tau | ControlOutput``.

    Raises:
        InvalidParameterError: `controller` is not callable.
    """

    def __init__(self, controller: Controller) -> None:
        if not callable(controller):
            raise InvalidParameterError(f"controller must be callable, got {controller!r}")
        self.inner = controller

    def __getattr__(self, name: str) -> Any:
        if name == "inner":  # not set yet (e.g. during unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.inner, name)

    def __call__(self, t: float, state: SimState) -> np.ndarray | ControlOutput:
        return self.inner(t, state)


def _std(name: str, value: float | np.ndarray, n: int, unit: str) -> np.ndarray:
    """A standard deviation, scalar or one per joint, as a (n,) array >= 0."""
    if np.ndim(value) == 0:
        value = np.full(n, checks.nonnegative(name, value, unit))
    std = checks.array(name, value, (n,))
    if np.any(std < 0.0):
        raise InvalidParameterError(f"{name} must be >= 0 {unit}, got {std.tolist()}")
    return std.copy()


class SensorNoise(ControllerWrapper):
    """Gaussian noise on the joint angles and rates the controller measures.

    Args:
        controller: the controller to wrap.
        std_q: standard deviation of the angle noise [rad] (scalar or one per joint).
        std_v: standard deviation of the rate noise [rad/s] (scalar or one per joint).
        seed: seed of the generator (`numpy.random.default_rng`); runs are reproducible.
        nq: number of joints (5 for the biped).
    """

    def __init__(
        self,
        controller: Controller,
        std_q: float | np.ndarray,
        std_v: float | np.ndarray,
        seed: int | None = 0,
        nq: int = 5,
    ) -> None:
        super().__init__(controller)
        self.std_q = _std("std_q", std_q, nq, "[rad]")
        self.std_v = _std("std_v", std_v, nq, "[rad/s]")
        self.rng = np.random.default_rng(seed)

    def __call__(self, t: float, state: SimState) -> np.ndarray | ControlOutput:
        n = self.rng.standard_normal((2, self.std_q.size))
        noisy = replace(state, q=state.q + self.std_q * n[0], v=state.v + self.std_v * n[1])
        return self.inner(t, noisy)


class ControlDelay(ControllerWrapper):
    """A delay of a whole number of control periods between computing and applying.

    The controller is called every period on the current state; its output reaches
    the plant `periods` periods later. Over the first `periods` periods the plant
    gets the first output (the robot is taken to have been under that command).
    Outputs computed in other joint coordinates than the plant's at application time
    (a take-off or a re-contact happened in between) are mapped by `relabel_torque`
    (module docstring); an output that requests the take-off is already in the new
    ones.

    Args:
        controller: the controller to wrap.
        periods: the delay k >= 0 in control periods (0 = no delay).
    """

    def __init__(self, controller: Controller, periods: int) -> None:
        super().__init__(controller)
        if not isinstance(periods, int | np.integer) or isinstance(periods, bool) or periods < 0:
            raise InvalidParameterError(f"periods must be an int >= 0, got {periods!r}")
        self.periods = int(periods)
        self._queue: deque = deque()

    def __call__(self, t: float, state: SimState) -> np.ndarray | ControlOutput:
        # An output is in the coordinates of its stance leg: the measured one, or the
        # other leg for a requested take-off (the plant relabels before applying it).
        out = self.inner(t, state)
        requests = isinstance(out, ControlOutput) and out.request_takeoff
        leg = state.stance_leg
        if requests and state.mode is Mode.DOUBLE:
            leg = other_leg(leg)
        self._queue.append((leg, out))
        if len(self._queue) > self.periods + 1:
            self._queue.popleft()
        leg, out = self._queue[0]
        if leg == state.stance_leg:  # the same labelling (relabelling twice restores it)
            return out
        return ControlOutput(relabel_torque(out.tau if isinstance(out, ControlOutput) else out))
