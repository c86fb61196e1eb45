"""trajdyn: rigid-body dynamics of serial manipulators, batched.

Models are immutable data (``Robot``, ``Link``); algorithms are functions over
them, named as in the Robotics Toolbox the textbook uses. Every numeric
function takes one state ``(n,)`` or a batch ``(N, n)``.
"""

# urdf registers Robot.from_urdf, Robot.from_pinocchio and Robot.to_pinocchio
from trajdyn import urdf  # noqa: F401
from trajdyn.dynamics import (
    accel,
    coriolis,
    energy,
    fdyn,
    friction,
    gravload,
    inertia,
    itorque,
    path_torque,
    rne,
)
from trajdyn.ik_closed_forms import IKBranches, ik_branches, ik_closed_form
from trajdyn.inverse_kinematics import IKError, IKResult, ik
from trajdyn.kinematics import Resolution, fkine, jacobian, jacobian_dot, resolution
from trajdyn.robot import Link, Robot

__all__ = [
    "IKBranches",
    "IKError",
    "IKResult",
    "Link",
    "Resolution",
    "Robot",
    "accel",
    "coriolis",
    "energy",
    "fdyn",
    "fkine",
    "friction",
    "gravload",
    "ik",
    "ik_branches",
    "ik_closed_form",
    "inertia",
    "itorque",
    "jacobian",
    "jacobian_dot",
    "path_torque",
    "resolution",
    "rne",
]
__version__ = "0.1.0"
