"""Energy controller of the SLIP template, eq. (14)-(16), as used by the CoM task.

The law itself (Delta g of eq. (16), its regularization at small speed, and the SLIP
energy) lives in `wbc.sim.slip_model`, so that the controlled template and the CoM task of
the robot share one implementation; this module only evaluates it on the robot's
CoM state.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wbc.sim.slip_model import V_MIN, EnergyControl, SlipParams, energy_gravity_offset, slip_energy


class EnergyController:
    """Total-energy regulation P = k_E (E_d - E), eq. (15), through Delta g, eq. (16).

    Args:
        k_E: gain [1/s], >= 0 (0 is the pure SLIP).
        E_d: desired total energy [J] (the SLIP energy m |v|^2/2 + m g z + springs).
        v_min: regularization speed of eq. (16) [m/s] (`energy_gravity_offset`).

    Raises:
        InvalidParameterError: a value is out of range (message names it).
    """

    def __init__(self, k_E: float, E_d: float, v_min: float = V_MIN) -> None:
        self.settings = EnergyControl(k_E=k_E, E_d=E_d, v_min=v_min)

    @property
    def k_E(self) -> float:
        return self.settings.k_E

    @property
    def E_d(self) -> float:
        return self.settings.E_d

    def energy(
        self,
        slip: SlipParams,
        x_com: np.ndarray,
        v_com: np.ndarray,
        feet: Sequence[np.ndarray],
    ) -> float:
        """SLIP energy E of the CoM state with springs to `feet` [J] (`slip_energy`)."""
        return slip_energy(slip, x_com, v_com, feet)

    def offset(
        self,
        slip: SlipParams,
        x_com: np.ndarray,
        v_com: np.ndarray,
        feet: Sequence[np.ndarray],
    ) -> np.ndarray:
        """Delta g (x, z) [m/s^2] of eq. (16) at the CoM position/velocity [m], [m/s]."""
        s = self.settings
        e = self.energy(slip, x_com, v_com, feet)
        return energy_gravity_offset(slip, v_com, e, s.E_d, s.k_E, s.v_min)

    def __repr__(self) -> str:
        return f"EnergyController(k_E={self.k_E!r}, E_d={self.E_d!r})"
