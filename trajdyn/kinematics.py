"""Forward kinematics, the geometric Jacobian and encoder resolution, batched.

Poses are 4x4 homogeneous transforms in the world frame (the frame the robot's
``base`` is given in). Every function takes ``q`` of shape ``(n,)`` or ``(N, n)``
and returns arrays with the matching leading batch axis. The numbers come from
the CasADi expressions of ``trajdyn.symbolic`` (the joint-frame chain
``T_i = T_{i-1} P_i J(q_i)``), compiled like the dynamics (``trajdyn._kernel``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from trajdyn import _checks, _kernel, native
from trajdyn.robot import Robot


def fkine(robot: Robot, q: Any, frames: bool = False) -> np.ndarray:
    """Tool pose (4, 4), or with ``frames=True`` every link frame (n, 4, 4).

    ``q``: (n,) or (N, n) joint positions (rad, m). The link frames are those of
    the robot's convention (for DH, frame i at the distal end of link i); the
    tool pose is frame n times ``robot.tool``. A batch adds a leading N axis.
    """
    fast = native.FAST.get(id(robot)) or native.miss(robot)
    if not frames:
        T = fast.fkine(q)
        if T is not None:
            return T
    (q,), single = _checks.states(robot.n, q=q)
    if frames:
        F = _kernel.evaluate(robot, "frames", (q,))[0]  # (N, 4, 4n): the frames side by side
        out = F.reshape(-1, 4, robot.n, 4).transpose(0, 2, 1, 3)
    else:
        out = _kernel.evaluate(robot, "fkine", (q,))[0]
    return out[0] if single else out


def jacobian(robot: Robot, q: Any) -> np.ndarray:
    """Geometric Jacobian of the tool, (6, n): rows (vx, vy, vz, wx, wy, wz), world frame.

    Maps joint velocities to the tool's linear velocity (of the tool point) and
    angular velocity, both expressed in the world frame (Pinocchio's
    LOCAL_WORLD_ALIGNED, the Robotics Toolbox's jacob0). Batched: (N, 6, n).
    """
    J = (native.FAST.get(id(robot)) or native.miss(robot)).jacobian(q)
    if J is not None:
        return J
    (q,), single = _checks.states(robot.n, q=q)
    if single:
        return _kernel.evaluate_one(robot, "jacobian", (q[0],))[0]
    return _kernel.evaluate(robot, "jacobian", (q,))[0]


def jacobian_dot(robot: Robot, q: Any, qd: Any) -> np.ndarray:
    """The tool's velocity-product acceleration Jdot(q, qd) qd, (6,) or (N, 6), world frame.

    With ``xdd = J qdd + Jdot qd`` (linear rows first).
    """
    (q, qd), single = _checks.states(robot.n, q=q, qd=qd)
    out = _kernel.evaluate(robot, "jacobian_dot", (q, qd))[0]
    return out[0] if single else out


class Resolution(NamedTuple):
    """Per-motor effect of one encoder count, each of shape (n,) (or (N, n)).

    ``joint``: joint increment (rad, or m for a prismatic joint); ``translation``:
    tool-point displacement (m); ``rotation``: tool rotation (rad).
    """

    joint: np.ndarray
    translation: np.ndarray
    rotation: np.ndarray


def resolution(robot: Robot, q: Any, counts_per_rev: Any = 4096) -> Resolution:
    """Spatial resolution at ``q``: the smallest tool motion one encoder count makes.

    One count of motor i turns it by 2 pi / counts; through the gear ratio G_i the
    joint moves by 2 pi / (counts |G_i|), and the tool by that times column i of
    the Jacobian. ``counts_per_rev``: a positive scalar or one per motor (n,).
    ``min(translation)`` is the finest step the arm can make at ``q``.
    """
    counts = np.broadcast_to(_checks.finite_array(counts_per_rev, "counts_per_rev"), (robot.n,))
    if np.any(counts <= 0):
        raise ValueError("counts_per_rev: must be positive")
    J = jacobian(robot, q)
    G = np.abs([link.G for link in robot.links])
    dq = 2 * np.pi / (counts * G)
    trans = np.linalg.norm(J[..., :3, :], axis=-2) * dq
    rot = np.linalg.norm(J[..., 3:, :], axis=-2) * dq
    return Resolution(np.broadcast_to(dq, trans.shape).copy(), trans, rot)
