"""The control laws: each is built once for a model and gains and called every period.

- ``base``: the ``Controller`` interface and its argument checks;
- ``torque``: ``PDGravity`` and ``ComputedTorque``;
- ``qp``: ``JointQP`` and ``TaskQP`` (OSQP each period);
- ``expressions``: each law's per-period arithmetic as one CasADi function;
- ``integral``: integral action with conditional-integration anti-windup;
- ``compiled``: the evaluation of those functions (and their JIT) in the loop.
"""

from controllers.laws.base import Controller
from controllers.laws.qp import JointQP, TaskQP
from controllers.laws.torque import ComputedTorque, PDGravity

__all__ = ["ComputedTorque", "Controller", "JointQP", "PDGravity", "TaskQP"]
