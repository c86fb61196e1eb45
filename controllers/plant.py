"""Plants for the closed loop: what ``simulate`` steps between control periods.

A plant holds a joint-space state stepped by ``step(q, qd, tau, dt) -> (q, qd)``
with ``tau`` held constant over the period (zero-order hold); ``reset()``
forgets any internal state (a stick-slip set, an engine's warm start) before a
run; ``robot`` is the ``trajdyn.Robot`` that gives its joints, limits and
torque limits.

``RobotPlant`` steps trajdyn's own model (``trajdyn.accel``'s dynamics):

- fixed-step RK4 with ``substeps`` steps per period, as before issue 17, for a
  robot without dry friction (``controllers._model.rk4_fn``, one CasADi call);
- with Coulomb friction, the stick-slip dynamics of ``trajdyn.stickslip``
  (``Stepper``: RK4 within a stick-slip phase, events inside a step located by
  bisection), so a plant at rest under a torque below its friction stays at
  rest instead of chattering around qd = 0;
- stiff joint damping (issue 15: a URDF's 2 N m s/rad on a link of
  1.4e-4 kg m^2, a time constant of 0.07 ms) is met by *adaptive sub-steps
  from the stiffest mode*: each period, the largest rate of the viscous
  dynamics, ``lambda_max`` of ``M(q)^-1 B`` (the generalized eigenvalues of
  ``(B, M)``), sets the number of RK4 sub-steps so that
  ``h lambda_max <= STIFF_HL`` (2.0, inside RK4's real stability interval of
  2.785). Chosen over an implicit or exponential viscous term because RK4 stays
  fourth-order accurate on the whole model, non-stiff robots keep their
  previous step exactly (their results unchanged), and the cost is a few
  sub-steps only where the damping is stiff.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from controllers import _model
from trajdyn import stickslip
from trajdyn.chain import chain
from trajdyn.dynamics import inertia
from trajdyn.robot import Robot

STIFF_HL = 2.0  # h * lambda_max per RK4 sub-step (stability limit 2.785 on the real axis)
MAX_SUBSTEPS = 10_000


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


def stiff_substeps(robot: Robot, q: np.ndarray, dt: float) -> int:
    """RK4 sub-steps for a period ``dt`` at ``q`` so that ``h lambda_max(M^-1 B) <= STIFF_HL``.

    ``B`` is the joint-side viscous damping ``G^2 B``; 1 when the robot has none.
    """
    B = chain(robot).B_visc
    if not np.any(B):
        return 1
    s = np.sqrt(B)
    lam = float(np.linalg.eigvalsh(s[:, None] * np.linalg.inv(inertia(robot, q)) * s).max())
    return min(MAX_SUBSTEPS, max(1, math.ceil(dt * lam / STIFF_HL)))


class RobotPlant(Plant):
    """trajdyn's model as the plant: ``RobotPlant(robot, substeps=1)``.

    ``substeps``: the fewest RK4 steps per period (more where the damping is
    stiff, see ``stiff_substeps``). ``last_substeps``: those of the last step.
    """

    def __init__(self, robot: Robot, substeps: int = 1) -> None:
        if not isinstance(robot, Robot):
            raise ValueError(f"robot: expected a trajdyn.Robot, got {type(robot).__name__}")
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f"substeps: expected a positive integer, got {substeps!r}")
        self.robot = robot
        self.substeps = int(substeps)
        self.dry = stickslip.has_dry_friction(robot)
        self.viscous = bool(np.any(chain(robot).B_visc))
        self._stepper = stickslip.Stepper(robot, chain(robot).gravity) if self.dry else None
        self._rk4: dict = {}
        self.last_substeps = self.substeps
        self._stiff_at = None

    def reset(self) -> None:
        self._stiff_at = None
        if self._stepper is not None:
            self._stepper.reset()

    def _fixed(self, dt: float, m: int) -> _model.Evaluator:
        key = (dt, m)
        if key not in self._rk4:
            self._rk4[key] = _model.Evaluator(_model.rk4_fn(self.robot, dt, m))
        return self._rk4[key]

    def step(self, q: Any, qd: Any, tau: Any, dt: float) -> tuple[np.ndarray, np.ndarray]:
        q, qd, tau = (np.asarray(x, dtype=float) for x in (q, qd, tau))
        m = self.substeps
        if self.viscous:
            # M(q) is smooth: the stiffest rate is re-evaluated once q has moved 0.05 rad
            # (STIFF_HL keeps a 39 % margin to RK4's limit meanwhile)
            if self._stiff_at is None or np.abs(q - self._stiff_at[0]).max() > 0.05:
                self._stiff_at = (q.copy(), {})
            cache = self._stiff_at[1]
            if dt not in cache:
                cache[dt] = stiff_substeps(self.robot, q, dt)
            m = max(m, cache[dt])
        self.last_substeps = m
        if self._stepper is None:
            ev = self._fixed(dt, m)
            xq, xv, xt = ev.inputs
            xq[:], xv[:], xt[:] = q, qd, tau
            oq, ov = ev()
            return oq.copy(), ov.copy()
        return self._stepper.advance(q, qd, tau, dt, m)


def as_plant(plant: Any, substeps: int = 1) -> Plant:
    """A ``Plant`` from a ``trajdyn.Robot`` (``RobotPlant``) or a plant itself."""
    if isinstance(plant, Plant):
        if substeps != 1:
            raise ValueError("substeps: a Plant object sets its own sub-steps; leave substeps=1")
        return plant
    if isinstance(plant, Robot):
        return RobotPlant(plant, substeps)
    raise ValueError(
        f"plant: expected a trajdyn.Robot or a controllers.plant.Plant, got {type(plant).__name__}"
    )
