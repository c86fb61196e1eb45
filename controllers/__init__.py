"""Joint torque controllers, gain tuning and closed-loop simulation on trajdyn's dynamics.

One interface (``controllers.Controller``): built once for a robot model and
gains, then called each control period as
``controller(q, qd, q_ref, qd_ref, qdd_ref) -> tau``.

- ``PDGravity``: ``Kp e + Kd ed + G(q)`` (``+ Ki z``: PID).
- ``ComputedTorque``: ``M(q) (qdd_ref + Kd ed + Kp e) + h(q, qd)`` (``+ M Ki z``).
- ``JointQP``: the closest torque-feasible acceleration to the computed-torque
  one, a QP solved by OSQP each period.
- ``TaskQP``: end-effector pose task plus a posture task, the same QP; its task
  reference the joint reference's tool motion, or a Cartesian one
  (``tool_reference=True``: ``ToolReference``, a ``planners.CartesianPath`` timed
  at a tool speed, gives the tool's pose, twist and acceleration).
- Integral action (``Ki``, every law): ``z`` the integral of the position
  error, kept in the controller (``integral``, zeroed by ``reset()``), with
  conditional-integration anti-windup (``controllers.laws.integral``).
- ``simulate``: closed loop against a plant (``SimResult``): a ``trajdyn.Robot``
  (``controllers.plants.RobotPlant``: dry friction that sticks, sub-steps for
  stiff damping) or MuJoCo's import of the URDF (``controllers.plants.MujocoPlant``);
  after the reference's end it holds the end position at rest.
- ``controllers.tune``: gains from specifications with python-control and the
  discrete-time view, plant variations and robust tuning over them
  (``tune.robust``).

Subpackages: ``controllers.laws`` (the control laws), ``controllers.plants``
(what the loop drives), ``controllers.tune`` (gains); ``controllers.closed_loop``
holds ``simulate``; ``controllers.testing`` reference motions and arms for tests.
"""

from controllers import tune
from controllers.cartesian import ToolReference, ToolSample
from controllers.closed_loop import SimResult, simulate
from controllers.laws import ComputedTorque, Controller, JointQP, PDGravity, TaskQP
from controllers.laws.qp import tool_vector
from controllers.plants import Plant, RobotPlant

__all__ = [
    "ComputedTorque",
    "Controller",
    "JointQP",
    "PDGravity",
    "Plant",
    "RobotPlant",
    "SimResult",
    "TaskQP",
    "ToolReference",
    "ToolSample",
    "simulate",
    "tool_vector",
    "tune",
]
