"""Dense verification of the tool's speed and acceleration along a trajectory, and of
the tool's deviation from a Cartesian path's geometry.

Along a polynomial joint motion the tool's velocity v = J_v(q) qd and
acceleration a = J_v(q) qdd + Jdot_v(q, qd) qd (``trajdyn.jacobian``,
``trajdyn.jacobian_dot``; angular the same with J_w) are not polynomials, so
each piece is sampled (``per_piece`` points, both ends) with an error bound
between samples, as the torque check does (``planners.verification.exact``):
between two samples h apart a C2 vector function leaves its chord by at most
h^2 max|f''| / 8 ~ |second difference| / 8 in norm, and the norm is convex, so
the largest sampled norm of a piece plus that excess bounds the whole piece.
Acceleration jumps at breakpoints are seen from both sides (each piece is
sampled with its own coefficients).
"""

from __future__ import annotations

from typing import Any

import numpy as np

import trajdyn
from planners.limits import Limits
from planners.trajectory import Trajectory

PER_PIECE = 9  # samples per piece (odd: the second differences pair up)

_RATES = {
    "tool_velocity": (0, slice(0, 3)),
    "tool_acceleration": (1, slice(0, 3)),
    "tool_angular_velocity": (0, slice(3, 6)),
    "tool_angular_acceleration": (1, slice(3, 6)),
}


def tool_motion(
    robot: Any, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray | None = None
) -> np.ndarray:
    """Tool twist and its derivative, (2, N, 6): [J qd, J qdd + Jdot qd], rows (linear
    m/s and m/s^2 of the tool point, angular rad/s and rad/s^2), world frame
    (``qdd=None``: the twist only, (1, N, 6))."""
    J = trajdyn.jacobian(robot, q)
    vel = np.einsum("kij,kj->ki", J, qd)
    if qdd is None:
        return vel[None]
    acc = np.einsum("kij,kj->ki", J, qdd) + trajdyn.jacobian_dot(robot, q, qd)
    return np.stack([vel, acc])


def _pieces(
    robot: Any, traj: Trajectory, per_piece: int, limits: Limits
) -> tuple[np.ndarray, np.ndarray]:
    accel = any(k.endswith("acceleration") for k in limits.tool_given())
    t, smp = traj.piece_samples(per_piece, orders=3 if accel else 2)
    m = tool_motion(robot, smp.q, smp.qd, smp.qdd if accel else None)  # (2, P k, 6)
    return t, m.reshape(m.shape[0], -1, per_piece, 6)


def tool_piece_util(
    robot: Any, traj: Trajectory, limits: Limits, per_piece: int = PER_PIECE
) -> dict[str, np.ndarray]:
    """Per tool limit of ``limits``, the bound (P,) on each piece's peak norm over its
    limit (samples plus the second-difference excess). ``robot``: the kinematic
    robot (tool frame in ``robot.tool``)."""
    _, m = _pieces(robot, traj, per_piece, limits)
    out = {}
    for kind in limits.tool_given():
        order, sl = _RATES[kind]
        f = m[order][..., sl]  # (P, k, 3)
        peak = np.linalg.norm(f, axis=2).max(axis=1)
        d2 = np.linalg.norm(f[:, 2:] - 2 * f[:, 1:-1] + f[:, :-2], axis=2).max(axis=1)
        out[kind] = (peak + d2 / 8.0) / getattr(limits, kind)
    return out


def tool_report(
    robot: Any, traj: Trajectory, limits: Limits, per_piece: int = PER_PIECE
) -> dict[str, tuple[float, float, float, float]]:
    """Per tool limit: (sampled peak utilisation, its upper bound between samples,
    the time of the peak (s), the peak norm)."""
    t, m = _pieces(robot, traj, per_piece, limits)
    t = t.reshape(-1, per_piece)
    out = {}
    for kind in limits.tool_given():
        order, sl = _RATES[kind]
        f = m[order][..., sl]
        nrm = np.linalg.norm(f, axis=2)
        d2 = np.linalg.norm(f[:, 2:] - 2 * f[:, 1:-1] + f[:, :-2], axis=2).max(axis=1)
        lim = getattr(limits, kind)
        i = int(np.argmax(nrm))
        peak = float(nrm.reshape(-1)[i])
        bound = float((nrm.max(axis=1) + d2 / 8.0).max())
        out[kind] = (peak / lim, bound / lim, float(t.reshape(-1)[i]), peak)
    return out


def path_deviation(path: Any, samples: int = 4001) -> tuple[float, float] | None:
    """The tool's largest deviation (m, rad) from a Cartesian path's geometry over
    ``samples`` points of its parameter, the path's pieces' own check points added:
    ``fkine`` of the joint path against ``path.pose(s)``. A time-optimal trajectory
    is exactly q(p(s(t))), so this is its deviation too. ``None`` for a path without
    a geometry (``pose``)."""
    pose = getattr(path, "pose", None)
    robot = getattr(path, "robot", None)
    if pose is None or robot is None:
        return None
    s0, s1 = (float(x) for x in path.path_interval)
    s = np.linspace(s0, s1, samples)
    x = np.asarray(getattr(getattr(path, "cspl", None), "x", []), dtype=float)
    if x.size > 1:
        s = np.union1d(s, (x[:-1, None] + np.diff(x)[:, None] * np.linspace(0, 1, 7)).ravel())
    T = trajdyn.fkine(robot, path(s))
    G = pose(s)
    dp = np.linalg.norm(T[:, :3, 3] - G[:, :3, 3], axis=1)
    R = np.swapaxes(G[:, :3, :3], 1, 2) @ T[:, :3, :3]
    cos = (np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0
    axis = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]])
    angle = np.arctan2(np.linalg.norm(axis, axis=0) / 2.0, cos)
    return float(dp.max()), float(angle.max())
