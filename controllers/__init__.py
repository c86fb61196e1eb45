"""Joint torque controllers, gain tuning and closed-loop simulation on trajdyn's dynamics.

One interface (``controllers.Controller``): built once for a robot model and
gains, then called each control period as
``controller(q, qd, q_ref, qd_ref, qdd_ref) -> tau``.

- ``PDGravity``: ``Kp e + Kd ed + G(q)`` (``+ Ki z``: PID).
- ``ComputedTorque``: ``M(q) (qdd_ref + Kd ed + Kp e) + h(q, qd)`` (``+ M Ki z``).
- ``JointQP``: the closest torque-feasible acceleration to the computed-torque
  one, a QP solved by OSQP each period.
- ``TaskQP``: end-effector pose task plus a posture task, the same QP.
- Integral action (``Ki``, every law): ``z`` the integral of the position
  error, kept in the controller (``integral``, zeroed by ``reset()``), with
  conditional-integration anti-windup (``controllers.base``).
- ``simulate``: closed loop against a plant (``SimResult``): a ``trajdyn.Robot``
  (``controllers.plant.RobotPlant``: dry friction that sticks, sub-steps for
  stiff damping) or MuJoCo's import of the URDF (``controllers.mujoco``); after
  the reference's end it holds the end position at rest.
- ``controllers.tune``: gains from specifications with python-control and the
  discrete-time view; ``controllers.robust``: robust tuning over plant
  variations (also reachable as ``tune.robust``, ``tune.plant_variations``).
"""

from controllers import robust, tune
from controllers.base import Controller
from controllers.plant import Plant, RobotPlant
from controllers.qp import JointQP, TaskQP
from controllers.simulate import SimResult, simulate
from controllers.torque import ComputedTorque, PDGravity

__all__ = [
    "ComputedTorque",
    "Controller",
    "JointQP",
    "PDGravity",
    "Plant",
    "RobotPlant",
    "SimResult",
    "TaskQP",
    "robust",
    "simulate",
    "tune",
]
