"""The paper's tasks (installed as `wbc.tasks`).

Importing this package imports every task module, so that their task types are
registered with the stack's registry. The generic tasks of `wbc.tasks.generic` and the
3-D pose and rotation tasks of `wbc.tasks.pose` are exported too when those modules exist.
"""

import importlib

from wbc.tasks.energy import EnergyController
from wbc.tasks.singularity import SingularityAvoidanceTask
from wbc.tasks.slip_com import GRAVITY_PROJECTIONS, SlipComTask, gravity_projection
from wbc.tasks.swing_foot import SwingFootTask
from wbc.tasks.torque_distribution import TorqueDistributionTask
from wbc.tasks.trunk import TrunkOrientationTask

__all__ = [
    "GRAVITY_PROJECTIONS",
    "EnergyController",
    "SingularityAvoidanceTask",
    "SlipComTask",
    "SwingFootTask",
    "TorqueDistributionTask",
    "TrunkOrientationTask",
    "gravity_projection",
]

for _module in ("wbc.tasks.generic", "wbc.tasks.pose"):
    try:
        _mod = importlib.import_module(_module)
    except ModuleNotFoundError as exc:  # optional modules; their own import errors are not
        if exc.name != _module:
            raise
    else:
        for _name in getattr(_mod, "__all__", ()):
            globals()[_name] = getattr(_mod, _name)
        __all__ += list(getattr(_mod, "__all__", ()))
