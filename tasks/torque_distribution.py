"""Double-support torque distribution, eq. (27), as a torque-space task.

In double support the tasks determine only the reduced torques tau_a = Gamma^T tau
(eq. (10)-(11)). The full torques are

    tau = (Gamma^T)^{+W} tau_a + (I - (Gamma^T)^{+W} Gamma^T) tau_d,           (27)
    (Gamma^T)^{+W} = W^-1 Gamma (Gamma^T W^-1 Gamma)^-1,

the minimizer of (tau - tau_d)^T W (tau - tau_d) subject to Gamma^T tau = tau_a.

Contract with the solvers (the reduction that applies eq. (27) is the core's):

* ``task.space == "torque"``; its TaskEquation has J = I (na x na, the torque
  selection), bias = 0, ``acc_ref = force_ref = tau_d``, error = 0.
* ``task.weights`` (na,) is the diagonal of W, all > 0; a larger weight penalizes
  that torque more. Default W = diag(10, 1, 1, 1, 1): the stance ankle q1 is ten
  times as expensive, because a point/short foot can transmit little ankle torque
  (the paper: "penalize a big value of some torques (e.g. ankle torque)").
* tau_d (default 0) is the torque the null space of Gamma^T is pulled towards.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wbc import checks
from wbc.stack import register_task
from wbc.tasks.generic import TorqueTask


@register_task("torque_distribution")
class TorqueDistributionTask(TorqueTask):
    """W and tau_d of eq. (27) (module docstring: contract): a `TorqueTask` with the
    paper's default weights, under the paper's names.

    Args:
        name: task name.
        weights: diagonal of W (na,), each > 0 [1/(N m)^2, relative].
        tau_d: desired torques (na,) [N m]; default zeros.
    """

    def __init__(
        self,
        name: str = "torque_distribution",
        *,
        weights: Sequence[float] = (10.0, 1.0, 1.0, 1.0, 1.0),
        tau_d: Sequence[float] | None = None,
    ) -> None:
        w = checks.array("weights", weights, (None,))
        if tau_d is not None:
            tau_d = checks.array("tau_d", tau_d, w.shape)
        super().__init__(name, weights=w, target=tau_d)

    @property
    def tau_d(self) -> np.ndarray:
        """tau_d (na,) [N m] (read-only; assign a new value to change it)."""
        return self.target

    @tau_d.setter
    def tau_d(self, value: Sequence[float] | None) -> None:
        self.target = value

    @property
    def W(self) -> np.ndarray:
        """The weight matrix diag(weights)."""
        return np.diag(self.weights)
