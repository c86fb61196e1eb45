"""An oracle for the collision tests that uses none of ``planners``' or coal's
distance code: the closed-form distance between the robot's capsules and balls."""

from __future__ import annotations

import numpy as np

import trajdyn


def ball_min(robot, g, q, balls) -> float:
    """min over configurations (M, n) and (capsule, ball) of the closed-form distance
    (m); ``g`` the robot's capsule geometry (``trajdyn.geometry.capsules``: capsules,
    and spheres on links of no length), ``balls``
    as (centre in the base frame, radius)."""
    F = trajdyn.fkine(robot, q, frames=True)
    base = np.array(robot.base)
    best = np.inf
    for i in range(1, robot.n + 1):
        for s in g.links[i]:
            T = F[:, i - 1] @ s.pose
            h = s.dimensions[0] / 2 if s.kind == "capsule" else 0.0  # a sphere: a point
            a, b = (T @ [0, 0, -h, 1])[:, :3], (T @ [0, 0, h, 1])[:, :3]
            ab = b - a
            for c, r in balls:
                cw = (base @ np.append(c, 1.0))[:3]
                ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)  # 0 for a sphere
                u = np.clip(np.einsum("ij,ij->i", cw - a, ab) / ab2, 0, 1)
                d = np.linalg.norm(a + u[:, None] * ab - cw, axis=1) - s.dimensions[-1] - r
                best = min(best, float(d.min()))
    return best
