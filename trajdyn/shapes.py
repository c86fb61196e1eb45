"""Collision shapes: primitives and triangle meshes, posed in a frame, and their coal forms.

A ``Shape`` is one convex primitive or a triangle mesh: ``kind`` in ``KINDS``
with ``dimensions`` as MoveIt's ``SolidPrimitive`` orders them (box: full side
lengths (x, y, z); sphere: (radius,); cylinder and capsule: (height, radius),
axis along the local z, centred on the frame origin; mesh: ``vertices``
(V, 3) and ``faces`` (F, 3)), and ``pose`` (4, 4) in the frame it is given
in. Meshes load through coal's loader (assimp: STL, OBJ, DAE ...).
``trajdyn.geometry`` puts shapes on a robot's links and measures distances.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from trajdyn import _checks

KINDS = ("box", "sphere", "cylinder", "capsule", "mesh")
_NDIM = {"box": 3, "sphere": 1, "cylinder": 2, "capsule": 2, "mesh": 0}


def _pose(value: Any, where: str) -> np.ndarray:
    T = _checks.finite_array(value, where, (4, 4)).copy()
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise ValueError(f"{where}: rotation part is not a proper rotation matrix")
    if not np.allclose(T[3], [0, 0, 0, 1]):
        raise ValueError(f"{where}: last row must be [0, 0, 0, 1]")
    T.flags.writeable = False
    return T


@dataclass(frozen=True, eq=False)
class Shape:
    """One collision shape (see the module docstring for kinds, dimensions and frames).

    Immutable; the arrays are read-only. Compared and hashed by identity.
    """

    name: str
    kind: str
    dimensions: tuple[float, ...]
    pose: np.ndarray
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None

    def __post_init__(self) -> None:
        where = f"{type(self).__name__.lower()} {self.name!r}"
        if not isinstance(self.name, str):
            raise ValueError(f"{where}: name must be a string")
        if self.kind not in KINDS:
            raise ValueError(f"{where}: kind must be one of {KINDS}, got {self.kind!r}")
        dims = np.atleast_1d(_checks.finite_array(self.dimensions, f"{where}: dimensions"))
        if dims.ndim != 1 or dims.size != _NDIM[self.kind]:
            raise ValueError(
                f"{where}: a {self.kind} has {_NDIM[self.kind]} dimensions, got {dims.tolist()}"
            )
        if np.any(dims <= 0):
            raise ValueError(f"{where}: dimensions must be positive, got {dims.tolist()}")
        put = object.__setattr__
        put(self, "dimensions", tuple(float(x) for x in dims))
        put(self, "pose", _pose(self.pose, f"{where}: pose"))
        if self.kind == "mesh":
            if self.vertices is None or self.faces is None:
                raise ValueError(f"{where}: a mesh needs vertices (V, 3) and faces (F, 3)")
            v = _checks.finite_array(self.vertices, f"{where}: vertices").copy()
            f = np.asarray(self.faces)
            if v.ndim != 2 or v.shape[1] != 3 or len(v) < 3:
                raise ValueError(f"{where}: vertices: expected shape (V, 3), V >= 3, got {v.shape}")
            if (
                f.ndim != 2
                or f.shape[1] != 3
                or len(f) < 1
                or not np.issubdtype(f.dtype, np.integer)
            ):
                raise ValueError(f"{where}: faces: expected integer indices of shape (F, 3)")
            if f.min() < 0 or f.max() >= len(v):
                raise ValueError(f"{where}: faces: indices must lie in [0, {len(v) - 1}]")
            f = f.astype(np.int64)
            v.flags.writeable = False
            f.flags.writeable = False
            put(self, "vertices", v)
            put(self, "faces", f)
        elif self.vertices is not None or self.faces is not None:
            raise ValueError(f"{where}: vertices and faces are for meshes only")

    def points(self) -> np.ndarray:
        """Points whose convex hull contains the shape, (M, 3), in the shape's frame.

        Box: its 8 corners; sphere, cylinder and capsule: the corners of their
        bounding boxes; mesh: its vertices (pose applied).
        """
        if self.kind == "mesh":
            local = np.asarray(self.vertices)
        else:
            if self.kind == "box":
                half = np.array(self.dimensions) / 2
            elif self.kind == "sphere":
                half = np.full(3, self.dimensions[0])
            elif self.kind == "cylinder":
                h, r = self.dimensions
                half = np.array([r, r, h / 2])
            else:
                h, r = self.dimensions
                half = np.array([r, r, h / 2 + r])
            signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
            local = signs * half
        return local @ self.pose[:3, :3].T + self.pose[:3, 3]

    def reach(self, point: Any = (0.0, 0.0, 0.0)) -> float:
        """The largest distance (m) from ``point`` (3,), in the shape's frame, to the shape.

        Exact for spheres, boxes and meshes; for cylinders and capsules the
        exact farthest distance of their rims and caps.
        """
        c = np.asarray(point, dtype=float)
        R, p = self.pose[:3, :3], self.pose[:3, 3]
        local = R.T @ (c - p)  # the point in the shape's own frame
        if self.kind == "sphere":
            return float(np.linalg.norm(local) + self.dimensions[0])
        if self.kind in ("box", "mesh"):
            return float(np.max(np.linalg.norm(self.points() - c, axis=1)))
        h, r = self.dimensions
        radial = math.hypot(local[0], local[1])
        if self.kind == "cylinder":  # farthest: a point on one rim
            return max(math.hypot(radial + r, local[2] - s * h / 2) for s in (-1, 1))
        return max(math.hypot(radial, local[2] - s * h / 2) for s in (-1, 1)) + r


def box(name: str, size: Any, pose: Any = None) -> Shape:
    """A box of full side lengths ``size`` (3,) (m)."""
    return Shape(name, "box", tuple(np.atleast_1d(size)), np.eye(4) if pose is None else pose)


def sphere(name: str, radius: float, pose: Any = None) -> Shape:
    """A sphere of ``radius`` (m) centred on the pose's origin."""
    return Shape(name, "sphere", (radius,), np.eye(4) if pose is None else pose)


def load_mesh(path: str | os.PathLike, scale: Any = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Read an STL, OBJ, DAE or any mesh file coal's loader (assimp) reads.

    Returns ``(vertices (V, 3), faces (F, 3))`` scaled by ``scale`` (a number
    or (3,)). Raises ``ValueError`` naming the file when it is missing or does
    not load.
    """
    import coal

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"mesh: no file at {path!r}")
    s = np.broadcast_to(_checks.finite_array(scale, "scale"), (3,)).astype(float)
    try:
        bvh = coal.MeshLoader().load(path, s.copy())
    except (ValueError, RuntimeError) as exc:
        first = str(exc).strip().splitlines()
        why = next((ln for ln in first if "Could not load" not in ln and ln), "")
        raise ValueError(f"mesh: {path!r} does not load as a mesh: {why.strip()}") from None
    return _bvh_arrays(bvh, path)


def _bvh_arrays(bvh: Any, where: str) -> tuple[np.ndarray, np.ndarray]:
    v = np.array(bvh.vertices(), dtype=float).reshape(-1, 3)
    faces = []
    for k in range(bvh.num_tris):
        t = bvh.tri_indices(k)
        faces.append((t[0], t[1], t[2]))
    f = np.array(faces, dtype=np.int64).reshape(-1, 3)
    if len(f) == 0 or len(v) < 3:
        raise ValueError(f"mesh: {where!r} holds no triangles")
    return v, f


def mesh(name: str, path: str | os.PathLike, pose: Any = None, scale: Any = 1.0) -> Shape:
    """A mesh shape read from a file (``load_mesh``)."""
    v, f = load_mesh(path, scale)
    return Shape(name, "mesh", (), np.eye(4) if pose is None else pose, v, f)


def _shape_from_coal(name: str, geom: Any, T: np.ndarray) -> Shape:
    import coal

    if isinstance(geom, coal.Box):
        return Shape(name, "box", tuple(2 * np.array(geom.halfSide)), T)
    if isinstance(geom, coal.Sphere):
        return Shape(name, "sphere", (geom.radius,), T)
    if isinstance(geom, coal.Cylinder):
        return Shape(name, "cylinder", (2 * geom.halfLength, geom.radius), T)
    if isinstance(geom, coal.Capsule):
        return Shape(name, "capsule", (2 * geom.halfLength, geom.radius), T)
    if isinstance(geom, coal.BVHModelBase):
        v, f = _bvh_arrays(geom, name)
        return Shape(name, "mesh", (), T, v, f)
    raise ValueError(
        f"geometry {name!r}: a {type(geom).__name__} is not a shape trajdyn models "
        f"(boxes, spheres, cylinders, capsules, meshes)"
    )


def _coal(coal: Any, s: Shape) -> Any:
    if s.kind == "box":
        return coal.Box(*s.dimensions)
    if s.kind == "sphere":
        return coal.Sphere(s.dimensions[0])
    if s.kind == "cylinder":
        return coal.Cylinder(s.dimensions[1], s.dimensions[0])
    if s.kind == "capsule":
        return coal.Capsule(s.dimensions[1], s.dimensions[0])
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(s.faces), len(s.vertices))
    bvh.addVertices(np.asarray(s.vertices, dtype=float).copy())
    bvh.addTriangles(np.asarray(s.faces, dtype=np.int64).copy())
    bvh.endModel()
    return bvh
