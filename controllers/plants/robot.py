"""trajdyn's own model as the plant of the closed loop.

``RobotPlant`` steps trajdyn's own model (``trajdyn.accel``'s dynamics):

- fixed-step RK4 with ``substeps`` steps per period for a
  robot without dry friction (``rk4_fn``, one CasADi call);
- with Coulomb friction, the stick-slip dynamics of ``trajdyn.stickslip``
  (``Stepper``: RK4 within a stick-slip phase, events inside a step located by
  bisection), so a plant at rest under a torque below its friction stays at
  rest instead of chattering around qd = 0;
- stiff joint damping (a URDF's 2 N m s/rad on a link of 1.4e-4 kg m^2, a
  time constant of 0.07 ms, as on the xArm7's wrist) is met by *adaptive
  sub-steps from the stiffest mode*: each period, the largest rate of the viscous
  dynamics, ``lambda_max`` of ``M(q)^-1 B`` (the generalized eigenvalues of
  ``(B, M)``), sets the number of RK4 sub-steps so that
  ``h lambda_max <= STIFF_HL`` (2.0, inside RK4's real stability interval of
  2.785). Chosen over an implicit or exponential viscous term because RK4 stays
  fourth-order accurate on the whole model, a non-stiff robot takes exactly
  the ``substeps`` steps it asks for, and the cost is a few
  sub-steps only where the damping is stiff.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import casadi as ca
import numpy as np

from controllers.laws.compiled import Evaluator
from controllers.plants.base import Plant
from trajdyn import stickslip, symbolic
from trajdyn.chain import chain
from trajdyn.dynamics import inertia
from trajdyn.robot import Robot

STIFF_HL = 2.0  # h * lambda_max per RK4 sub-step (stability limit 2.785 on the real axis)
MAX_SUBSTEPS = 10_000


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

    def _fixed(self, dt: float, m: int) -> Evaluator:
        key = (dt, m)
        if key not in self._rk4:
            self._rk4[key] = Evaluator(rk4_fn(self.robot, dt, m))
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
        f"plant: expected a trajdyn.Robot or a controllers.plants.Plant, got {type(plant).__name__}"
    )


@functools.lru_cache(maxsize=64)
def rk4_fn(robot: Robot, dt: float, substeps: int = 1) -> ca.Function:
    """``(q, qd, tau) -> (q, qd)`` after ``dt`` s of fixed-step RK4 on the forward dynamics.

    ``tau`` is held constant over the step (zero-order hold); the forward
    dynamics is ``trajdyn.symbolic.accel`` (friction and motor inertia included).
    """
    n = robot.n
    g = ca.DM(np.asarray(robot.gravity))
    acc = symbolic.accel(robot)
    qa, qv, qt = ca.MX.sym("q", n), ca.MX.sym("qd", n), ca.MX.sym("tau", n)
    h = dt / substeps
    x, v = qa, qv
    for _ in range(substeps):
        a1 = acc(x, v, qt, g)
        x2, v2 = x + 0.5 * h * v, v + 0.5 * h * a1
        a2 = acc(x2, v2, qt, g)
        x3, v3 = x + 0.5 * h * v2, v + 0.5 * h * a2
        a3 = acc(x3, v3, qt, g)
        x4, v4 = x + h * v3, v + h * a3
        a4 = acc(x4, v4, qt, g)
        x = x + h / 6 * (v + 2 * v2 + 2 * v3 + v4)
        v = v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    return ca.Function("plant_rk4", [qa, qv, qt], [x, v])
