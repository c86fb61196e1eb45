"""What the page draws besides the motion: the link bodies in their own frames and
the scene's obstacles, as plain JSON-ready dictionaries.

Link bodies are capsules along the links, as the Robotics Toolbox draws a DH
model: link i runs from joint i to joint i + 1 through the points of the DH
(or URDF) transforms between them (``link_bodies``). Each polyline is
computed in the world at one configuration and stored in link i's frame,
where it is constant for revolute joints: what lies between joints i and i+1
moves with link i, and joint i+1's own rotation leaves the points on its axis
in place. A prismatic link is drawn at the length it has in that
configuration.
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
    robot's kinematics at configuration ``q`` (n,).

    Body i runs from joint i to joint i + 1 (the tool point after the last):
    joint k sits at origin k-1 for a standard DH link k (its axis is z_{k-1})
    and at origin k otherwise. On the way it passes the points of the
    transforms between them: for a standard DH link i the point d_i along
    z_{i-1} and origin i; before a modified DH link i+1, the point a_{i+1}
    along x_i.
    """
    q = np.asarray(q, float)
    F = trajdyn.fkine(robot, q, frames=True)  # (n, 4, 4)
    T_tool = trajdyn.fkine(robot, q)
    base = np.asarray(robot.base, float)
    frame = [base, *F]  # frame[k]: frame k (0: the base)
    n = robot.n
    links = robot.links

    def joint(k: int) -> np.ndarray:  # joint k (1-based) in the world; k = n + 1: the tool
        if k > n:
            return T_tool[:3, 3]
        return frame[k - 1][:3, 3] if links[k - 1].convention == "sdh" else frame[k][:3, 3]

    polys: list[list[np.ndarray]] = []
    for i in range(1, n + 1):
        pts = [joint(i)]
        if links[i - 1].convention == "sdh":
            p0, p1, z = frame[i - 1][:3, 3], frame[i][:3, 3], frame[i - 1][:3, 2]
            pts += [p0 + float(np.dot(p1 - p0, z)) * z, p1]
        if i < n and links[i].convention == "mdh":
            pts.append(frame[i][:3, 3] + links[i].a * frame[i][:3, 0])
        pts.append(joint(i + 1))
        polys.append(pts)
    reach = sum(float(np.linalg.norm(b - a)) for pts in polys for a, b in itertools.pairwise(pts))
    reach += float(np.linalg.norm(joint(1) - base[:3, 3]))  # the base's own segment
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
        bodies.append(
            {
                "name": robot.joint_names[i],
                "segments": segs,
                "radius": radius,
                "joint": local[0].tolist(),
            }
        )
    return bodies


def base_body(robot: Any, radius: float) -> dict:
    """The fixed base, in the world: a pedestal under the base origin and, where
    joint 1 sits away from it (a modified DH or URDF link 1), the segment out to
    joint 1 (for modified DH along x_0 by a_1 first)."""
    base = np.asarray(robot.base, float)
    o, z = base[:3, 3], base[:3, 2]
    first = robot.links[0]
    pts = [o]
    if first.convention != "sdh":
        if first.convention == "mdh":
            pts.append(o + first.a * base[:3, 0])
        pts.append(trajdyn.fkine(robot, np.zeros(robot.n), frames=True)[0, :3, 3])
    segs = [
        [a.tolist(), b.tolist()]
        for a, b in itertools.pairwise(pts)
        if np.linalg.norm(b - a) > _TINY
    ]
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
