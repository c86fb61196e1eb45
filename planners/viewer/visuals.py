"""A URDF's ``<visual>`` elements as the page's link geometry: meshes (STL, and what
else coal's assimp-based loader reads: COLLADA, OBJ, ...; decimated by vertex
clustering to ``MAX_TRIANGLES`` in all) and boxes, cylinders
and spheres, each in the frame of the trajdyn link that carries it.

trajdyn's link frame i of a URDF robot is the child link frame of URDF joint i
(``trajdyn.urdf``). A URDF link hung below it by fixed joints, or by joints the
robot locked (``fixed_joints``), moves with it: its visuals are placed by the
product of those joints' origins, the locked joints at zero. Visuals of links
fixed to the root belong to the base. A mesh file that is not there, or does
not load, is left out and named in ``Visuals.missing``.
"""

from __future__ import annotations

import math
import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import Any

import numpy as np

MAX_TRIANGLES = 6_000  # over all meshes: what the page's Canvas 2D painter redraws at ~30 fps


@dataclass
class Visuals:
    """``links``: for link index 0..n-1 and ``-1`` (the base), a list of geometry
    dictionaries in that link's frame (base: the world); ``has``: link indices
    whose URDF link chain has visual elements at all; ``missing``: messages for
    what did not load."""

    links: dict[int, list[dict]] = field(default_factory=dict)
    has: set[int] = field(default_factory=set)
    missing: list[str] = field(default_factory=list)


def _floats(text: str | None, count: int, default: float) -> np.ndarray:
    if not text:
        return np.full(count, default)
    vals = [float(x) for x in text.split()]
    if len(vals) != count or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"expected {count} numbers, got {text!r}")
    return np.array(vals)


def _origin(el: Any) -> np.ndarray:
    """A URDF ``<origin xyz rpy>`` as (4, 4): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    T = np.eye(4)
    if el is None:
        return T
    r, p, y = _floats(el.get("rpy"), 3, 0.0)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    T[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    T[:3, 3] = _floats(el.get("xyz"), 3, 0.0)
    return T


def resolve(filename: str, urdf_dir: str, package_dirs: Any = ()) -> str | None:
    """The file a URDF mesh ``filename`` names: ``package://pkg/rest`` under each of
    ``package_dirs`` and the URDF's folder and its parents (as ``pkg/rest``, or
    ``rest`` in a folder named ``pkg``), ``file://`` paths, and paths relative to
    the URDF's folder; None when it is not there."""
    if filename.startswith("file://"):
        path = filename[len("file://") :]
        return path if os.path.isfile(path) else None
    if filename.startswith("package://"):
        pkg, _, rest = filename[len("package://") :].partition("/")
        roots = [os.fspath(d) for d in package_dirs]
        d = os.path.abspath(urdf_dir)
        for _ in range(4):
            roots.append(d)
            d = os.path.dirname(d)
        for root in roots:
            cands = [os.path.join(root, pkg, rest)]
            if os.path.basename(root) == pkg:
                cands.append(os.path.join(root, rest))
            for cand in cands:
                if os.path.isfile(cand):
                    return cand
        return None
    path = filename if os.path.isabs(filename) else os.path.join(urdf_dir, filename)
    return path if os.path.isfile(path) else None


_STL_RECORD = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
_STL_VERTEX = re.compile(rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)")


def read_stl(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and triangles (F, 3) of a binary or ASCII STL file, equal
    vertices merged. Raises ``ValueError`` for a file that is neither."""
    with open(path, "rb") as fh:
        data = fh.read()
    count = int.from_bytes(data[80:84], "little") if len(data) >= 84 else -1
    if count >= 0 and len(data) == 84 + 50 * count:
        tri = np.frombuffer(data, _STL_RECORD, count=count, offset=84)["v"].astype(float)
    elif data.lstrip()[:5].lower() == b"solid":
        try:
            tri = np.array(_STL_VERTEX.findall(data), dtype=float).reshape(-1, 3, 3)
        except ValueError:
            raise ValueError(f"{path}: malformed ASCII STL") from None
    else:
        raise ValueError(f"{path}: neither a binary nor an ASCII STL")
    if not np.all(np.isfinite(tri)):
        raise ValueError(f"{path}: vertices contain NaN or infinite values")
    V, inv = _unique_rows(tri.reshape(-1, 3))
    return V, inv.reshape(-1, 3)


def _unique_rows(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct rows of (N, 3) ``A`` and, per row, the index of its distinct row
    (``np.unique(axis=0)``'s answer, by a lexicographic sort: many times faster)."""
    order = np.lexsort(A.T[::-1])
    S = A[order]
    start = np.ones(len(S), bool)
    start[1:] = np.any(S[1:] != S[:-1], axis=1)
    group = np.cumsum(start) - 1
    inv = np.empty(len(A), np.int64)
    inv[order] = group
    return S[start], inv


def _load_mesh(path: str, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """STL read here (fast, numpy); any other format through coal's loader (assimp)."""
    if path.lower().endswith(".stl"):
        V, F = read_stl(path)
        return V * np.asarray(scale, float), F
    import coal

    bvh = coal.MeshLoader().load(path, np.asarray(scale, float))
    V = np.asarray(bvh.vertices(), float).reshape(-1, 3)
    F = np.empty((bvh.num_tris, 3), np.int64)
    for k in range(bvh.num_tris):
        t = bvh.tri_indices(k)
        F[k] = (t[0], t[1], t[2])
    return V, F


def decimate(V: np.ndarray, F: np.ndarray, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering: vertices merged per cell of a grid over the mesh's bounding
    box, as coarse as needed for at most ``max_faces`` triangles; degenerate
    triangles dropped. (V, 3), (F, 3) in, the same out."""
    if len(F) <= max_faces:
        return V, F
    lo = V.min(axis=0)
    size = float(np.max(V.max(axis=0) - lo)) or 1.0
    cells = min(1024, int(4 * math.sqrt(max_faces)))
    while True:
        k = np.minimum(np.floor((V - lo) / size * cells).astype(np.int64), cells - 1)
        key = (k[:, 0] * cells + k[:, 1]) * cells + k[:, 2]
        _, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
        inv = inv.reshape(-1)
        W = np.zeros((len(counts), 3))
        np.add.at(W, inv, V)
        W /= counts[:, None]
        G = inv[F]
        G = G[(G[:, 0] != G[:, 1]) & (G[:, 1] != G[:, 2]) & (G[:, 0] != G[:, 2])]
        if len(G) <= max_faces or cells <= 4:
            return W, G
        cells = max(4, int(0.8 * cells))


def _material_colors(root: Any) -> dict[str, list[int]]:
    out = {}
    for m in root.findall("material"):
        c = m.find("color")
        if m.get("name") and c is not None and c.get("rgba"):
            out[m.get("name")] = [round(255 * x) for x in _floats(c.get("rgba"), 4, 1.0)[:3]]
    return out


def urdf_visuals(
    robot: Any, path: str | os.PathLike, package_dirs: Any = (), max_triangles: int = MAX_TRIANGLES
) -> Visuals:
    """The visual geometry of the URDF at ``path`` for ``robot`` (loaded from it).

    Raises ``ValueError`` for a file that is not there or not a URDF, or one
    that lacks a joint of the robot.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"urdf: no URDF file at {path!r}")
    try:
        root = ET.parse(path).getroot()  # noqa: S314 (a URDF file the user names)
    except ET.ParseError as exc:
        raise ValueError(f"urdf: {path}: {exc}") from None
    if root.tag != "robot":
        raise ValueError(f"urdf: {path}: expected a <robot> element, got <{root.tag}>")
    joints = {}
    for j in root.findall("joint"):
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None:
            raise ValueError(f"urdf: {path}: joint {j.get('name')!r} lacks its parent or child")
        joints[child.get("link")] = (j.get("name"), parent.get("link"), _origin(j.find("origin")))
    index = {name: i for i, name in enumerate(robot.joint_names)}
    known = {v[0] for v in joints.values()}
    lacking = [name for name in robot.joint_names if name not in known]
    if lacking:
        raise ValueError(f"urdf: {path} has no joint(s) {lacking} of robot {robot.name}")
    colors = _material_colors(root)
    out = Visuals()
    urdf_dir = os.path.dirname(os.path.abspath(path))
    meshes: list[tuple[int, np.ndarray, np.ndarray, Any]] = []
    for link in root.findall("link"):
        T = np.eye(4)
        cur, carrier = link.get("name"), -1
        while cur in joints:
            jname, parent, origin = joints[cur]
            if jname in index:
                carrier = index[jname]
                break
            T = origin @ T  # a fixed or locked joint, at zero
            cur = parent
        if carrier == -1:
            T = np.asarray(robot.base, float) @ T
        for vis in link.findall("visual"):
            geom = vis.find("geometry")
            if geom is None or len(geom) == 0:
                continue
            out.has.add(carrier)
            P = T @ _origin(vis.find("origin"))
            mat = vis.find("material")
            color = None
            if mat is not None:
                c = mat.find("color")
                color = (
                    [round(255 * x) for x in _floats(c.get("rgba"), 4, 1.0)[:3]]
                    if c is not None and c.get("rgba")
                    else colors.get(mat.get("name") or "")
                )
            g = geom[0]
            local = P[:3].reshape(-1).tolist()
            item: dict[str, Any] | None = None
            if g.tag == "box":
                item = {"type": "box", "size": _floats(g.get("size"), 3, 0.0).tolist()}
            elif g.tag == "cylinder":
                h, r = float(g.get("length", 0)), float(g.get("radius", 0))
                item = {"type": "cylinder", "c": [0, 0, 0], "axis": [0, 0, 1], "r": r, "h": h}
            elif g.tag == "sphere":
                item = {"type": "sphere", "c": [0, 0, 0], "r": float(g.get("radius", 0))}
            elif g.tag == "mesh":
                name = g.get("filename", "")
                found = resolve(name, urdf_dir, package_dirs)
                if found is None:
                    out.missing.append(f"{link.get('name')}: {name} not found")
                    continue
                try:
                    V, F = _load_mesh(found, _floats(g.get("scale"), 3, 1.0))
                except (RuntimeError, ValueError) as exc:
                    out.missing.append(f"{link.get('name')}: {name} did not load ({exc})")
                    continue
                if len(F):
                    meshes.append((carrier, (P[:3, :3] @ V.T).T + P[:3, 3], F, color))
                continue
            if item is not None:
                item["local"] = local
                if color is not None:
                    item["color"] = color
                out.links.setdefault(carrier, []).append(item)
    total = sum(len(F) for _, _, F, _ in meshes)
    for carrier, V, F, color in meshes:
        budget = max(12, int(max_triangles * len(F) / total)) if total > max_triangles else len(F)
        V, F = decimate(V, F, budget)
        item = {"type": "mesh", "vertices": V, "faces": F}
        if color is not None:
            item["color"] = color
        out.links.setdefault(carrier, []).append(item)
    return out
