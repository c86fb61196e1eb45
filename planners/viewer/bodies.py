"""What the page draws besides the motion: the link bodies in their own frames and
the scene's obstacles, as plain JSON-ready dictionaries.

Link bodies are capsules along the links, as the Robotics Toolbox draws a DH
model: for standard DH (frame i at the distal end of link i) link i runs from
origin i-1 along joint i's axis z_{i-1} by d_i, then along x_i by a_i to
origin i; for modified DH and URDF links (frame i at joint i) link i runs from
origin i to origin i+1 (modified DH: along x_i by a_i, then along z_{i+1}), the
last one to the tool point. Each polyline is computed in the world at one
configuration and stored in the link's own frame, where it is constant for
revolute joints (a rotation about an axis leaves the points on it in place);
a prismatic link is drawn at the length it has in that configuration.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

import trajdyn

KINDS = {"box": 3, "sphere": 1, "cylinder": 2, "capsule": 2, "mesh": 0}
_TINY = 1e-9


def link_bodies(robot: Any, q: Any) -> list[dict]:
    """One body per link: ``name``, ``segments`` (list of [p0, p1], m, link frame),
    ``radius`` (m) and ``joint`` (the joint centre in the link frame, m), from the
    robot's kinematics at configuration ``q`` (n,)."""
    q = np.asarray(q, float)
    F = trajdyn.fkine(robot, q, frames=True)  # (n, 4, 4)
    T_tool = trajdyn.fkine(robot, q)
    base = np.asarray(robot.base, float)
    origin = [base[:3, 3], *F[:, :3, 3]]  # origin[i]: frame i (0: the base)
    zaxis = [base[:3, 2], *F[:, :3, 2]]
    n = robot.n
    polys: list[list[np.ndarray]] = []
    joints: list[np.ndarray] = []
    for i, link in enumerate(robot.links):
        if link.convention == "sdh":
            p0, p1, z = origin[i], origin[i + 1], zaxis[i]
            elbow = p0 + float(np.dot(p1 - p0, z)) * z
            pts = [p0, elbow, p1]
            if i == n - 1:
                pts.append(T_tool[:3, 3])
            joints.append(p0)
        else:
            p0 = origin[i + 1]
            p1 = F[i + 1, :3, 3] if i + 1 < n else T_tool[:3, 3]
            if link.convention == "mdh" and i + 1 < n:
                x = F[i, :3, 0]
                pts = [p0, p0 + float(np.dot(p1 - p0, x)) * x, p1]
            else:
                pts = [p0, p1]
            joints.append(p0)
        polys.append(pts)
    reach = sum(float(np.linalg.norm(b - a)) for pts in polys for a, b in itertools.pairwise(pts))
    if robot.links[0].convention != "sdh":  # the base-to-joint-1 offset belongs to the base
        reach += float(np.linalg.norm(origin[1] - origin[0]))
    radius = max(0.03 * reach, 0.005)
    bodies = []
    for i, pts in enumerate(polys):
        Finv = np.linalg.inv(F[i])
        local = [Finv[:3, :3] @ p + Finv[:3, 3] for p in pts]
        segs = [
            [a.tolist(), b.tolist()]
            for a, b in itertools.pairwise(local)
            if np.linalg.norm(b - a) > _TINY
        ]
        j = Finv[:3, :3] @ joints[i] + Finv[:3, 3]
        bodies.append(
            {"name": robot.joint_names[i], "segments": segs, "radius": radius, "joint": j.tolist()}
        )
    return bodies


def base_body(robot: Any, radius: float) -> dict:
    """The fixed base: a pedestal under the base origin and, for links whose frame 1
    sits away from the base (modified DH, URDF), the segment out to joint 1; in the
    world frame."""
    base = np.asarray(robot.base, float)
    o, z = base[:3, 3], base[:3, 2]
    segs = []
    if robot.links[0].convention != "sdh":
        p1 = trajdyn.fkine(robot, np.zeros(robot.n), frames=True)[0, :3, 3]
        if np.linalg.norm(p1 - o) > _TINY:
            segs.append([o.tolist(), p1.tolist()])
    return {
        "name": "base",
        "segments": segs,
        "radius": radius,
        "pedestal": {
            "centre": (o - 0.5 * radius * z).tolist(),
            "axis": z.tolist(),
            "radius": 2.2 * radius,
            "height": radius,
        },
    }


def obstacles(scene: Any, base: Any = None) -> list[dict]:
    """The obstacles of ``scene`` (anything with ``.obstacles``, or a sequence of
    obstacles), each duck-typed: ``name``, ``kind`` (box, sphere, cylinder, capsule,
    mesh), ``dimensions`` (box: full sides x, y, z; sphere: radius; cylinder and
    capsule: height, radius, axis along local z), ``pose`` (4, 4) in the robot's
    base frame, ``vertices`` (V, 3) and ``faces`` (F, 3) for a mesh. The poses
    returned are in the world: ``base @ pose`` (``base``: the robot's base pose,
    default identity).

    Raises ``ValueError`` naming the obstacle and what is wrong with it.
    """
    if scene is None:
        return []
    B = np.eye(4) if base is None else np.asarray(base, float)
    items = getattr(scene, "obstacles", scene)
    try:
        items = list(items)
    except TypeError:
        raise ValueError(
            f"scene: expected a Scene or a sequence of obstacles, got {type(scene).__name__}"
        ) from None
    out = []
    for k, ob in enumerate(items):
        name = str(getattr(ob, "name", "") or f"obstacle {k + 1}")
        where = f"scene: obstacle {name!r}"
        kind = getattr(ob, "kind", None)
        if kind not in KINDS:
            raise ValueError(f"{where}: kind must be one of {tuple(KINDS)}, got {kind!r}")
        pose = np.asarray(getattr(ob, "pose", np.eye(4)), float)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise ValueError(f"{where}: pose must be a finite (4, 4) transform")
        dims = np.atleast_1d(np.asarray(getattr(ob, "dimensions", ()) or (), float))
        need = KINDS[kind]
        if need and (dims.shape != (need,) or not np.all(np.isfinite(dims)) or np.any(dims <= 0)):
            raise ValueError(
                f"{where}: a {kind} needs {need} positive dimensions, got {dims.tolist()}"
            )
        item = {
            "name": name,
            "kind": kind,
            "dimensions": dims.tolist(),
            "pose": (B @ pose).reshape(-1).tolist(),
        }
        if kind == "mesh":
            V = np.asarray(getattr(ob, "vertices", None), float)
            Fc = np.asarray(getattr(ob, "faces", None))
            if V.ndim != 2 or V.shape[1] != 3 or not np.all(np.isfinite(V)):
                raise ValueError(f"{where}: vertices must be finite (V, 3), got {V.shape}")
            if Fc.ndim != 2 or Fc.shape[1] != 3 or Fc.size == 0:
                raise ValueError(f"{where}: faces must be (F, 3) vertex indices, got {Fc.shape}")
            if Fc.min() < 0 or Fc.max() >= len(V):
                raise ValueError(f"{where}: faces index vertices outside 0..{len(V) - 1}")
            item["vertices"] = V
            item["faces"] = Fc.astype(np.uint32)
        out.append(item)
    return out
