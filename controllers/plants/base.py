"""The plant interface: what ``controllers.simulate`` steps between control periods.

A plant holds a joint-space state stepped by ``step(q, qd, tau, dt) -> (q, qd)``
with ``tau`` held constant over the period (zero-order hold); ``reset()``
forgets any internal state (a stick-slip set, an engine's warm start) before a
run; ``robot`` is the ``trajdyn.Robot`` that gives its joints, limits and
torque limits.
"""

from __future__ import annotations

import numpy as np

from trajdyn.robot import Robot


class Plant:
    """Base class of the plants ``simulate`` accepts (see the module docstring)."""

    robot: Robot

    @property
    def n(self) -> int:
        return self.robot.n

    def reset(self) -> None:
        """Forget internal state before a new run."""

    def step(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, dt: float):
        """The state (q, qd), (n,) each, after ``dt`` s under the constant torque ``tau`` (n,)."""
        raise NotImplementedError
