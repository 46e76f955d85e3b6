"""The closed loop: a controller driving the hybrid plant, one control period at a time.

This is the one loop of the project: ``wbc walk``, the robustness study, the bench and
the live view all step a `ClosedLoop`. The plant (`HybridSimulator`) owns time, modes
and events; the controller is any callable ``controller(t, state) -> tau |
ControlOutput``. Disturbances are passed in, never patched in: sensor noise and control
delay wrap the controller (`wbc.sim.disturbances`), pushes and terrain are the plant's
(``HybridSimulator(forces=..., terrain=...)``, `HybridSimulator.set_forces`).

A controller that raises a `WbcError` (e.g. `NoSolutionFound`) ends the run with
`Outcome.CONTROLLER_FAILURE` and the error's type and message in the END event; any
other exception is a bug and propagates.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from wbc import checks
from wbc.exceptions import InvalidParameterError, WbcError
from wbc.sim.hybrid import HybridSimulator
from wbc.sim.hybrid_types import Event, Outcome
from wbc.sim.interface import SimState
from wbc.sim.sim_log import SimLog

__all__ = ["ClosedLoop", "Controller"]

Controller = Callable[[float, SimState], object]


class ClosedLoop:
    """A controller and a plant, stepped together.

    Args:
        controller: ``controller(t, state) -> tau (5,) | ControlOutput``, called once
            per control period on the plant's current state (zero-order hold).
        plant: the hybrid simulator; a new one with Table II and the default settings
            when None.
    """

    def __init__(self, controller: Controller, plant: HybridSimulator | None = None) -> None:
        if not callable(controller):
            raise InvalidParameterError(f"controller must be callable, got {controller!r}")
        plant = HybridSimulator() if plant is None else plant
        if not isinstance(plant, HybridSimulator):
            raise InvalidParameterError(f"plant must be a HybridSimulator, got {plant!r}")
        self.controller, self.plant = controller, plant

    @property
    def state(self) -> SimState:
        """The plant's current state (what the controller sees next)."""
        return self.plant.state

    @property
    def outcome(self) -> Outcome | None:
        """How the run ended; None while it runs."""
        return self.plant.outcome

    def reset(self, state0: SimState) -> SimState:
        """Start a run of the plant from `state0` (`HybridSimulator.reset`)."""
        return self.plant.reset(state0)

    def tick(self) -> list[Event]:
        """One control period: the controller on the current state, then the plant.

        Returns:
            The events of the period (the END event when it ended the run).
        """
        plant = self.plant
        s = plant.state
        try:
            command = self.controller(s.t, s)
        except WbcError as exc:  # a typed outcome, not a crash
            first = len(plant.log.events)
            plant.abort(error=type(exc).__name__, message=str(exc))
            return plant.log.events[first:]
        return plant.step(command)

    def run(
        self,
        state0: SimState,
        t_final: float,
        *,
        max_steps: int | None = None,
        on_events: Callable[[list[Event]], None] | None = None,
    ) -> SimLog:
        """Run from `state0` until `t_final`, `max_steps` touchdowns, or a terminal guard.

        Args:
            state0: initial state.
            t_final: end time [s] (rounded up to whole control periods).
            max_steps: stop (Outcome.OK) at the end of the control period in which the
                plant's step count reaches this value.
            on_events: called with the events of every period that had any (progress
                lines, live counters).

        Returns:
            The finished log (`HybridSimulator.finish`); a fall is its outcome.
        """
        if max_steps is not None and (
            not isinstance(max_steps, int) or isinstance(max_steps, bool) or max_steps < 1
        ):
            raise InvalidParameterError(f"max_steps must be None or an int >= 1, got {max_steps!r}")
        t_final = checks.finite("t_final", t_final)
        s = self.reset(state0)
        if t_final <= s.t:
            raise InvalidParameterError(f"t_final must be > state0.t = {s.t:g}, got {t_final}")
        n = math.ceil((t_final - s.t) / self.plant.config.control_period - 1e-9)
        plant = self.plant
        for _ in range(n):
            events = self.tick()
            if events and on_events is not None:
                on_events(events)
            if plant.outcome is not None:
                break
            if max_steps is not None and plant.state.step >= max_steps:
                break
        return plant.finish()
