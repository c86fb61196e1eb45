"""Collision geometry of a robot, and signed distances over it, batched.

Shapes (``Shape``: primitives and meshes in MoveIt's conventions) are those
of ``trajdyn.shapes``, re-exported here.

``RobotGeometry`` holds the robot's shapes: ``links[0]`` are fixed to the base
(in the robot's base frame, the frame its ``base`` transform maps into the
world), ``links[i]`` move with joint i (in trajdyn's link frame i, the frames
``trajdyn.fkine(robot, q, frames=True)`` returns). It comes from a URDF's
``<collision>`` elements (``from_urdf``, through Pinocchio's GeometryModel and
coal's mesh loader; links on locked joints travel with the moving link they
hang on, as ``pin.buildReducedModel`` places them) or from capsules along the
links (``capsules``, for the DH models).

Self-collision pairs are every pair of shapes on two links that are not
adjacent (links i and i + 1, base = link 0), less the pairs an SRDF's
``<disable_collisions>`` names and the pairs already touching at q = 0 (MoveIt
Setup Assistant's "Adjacent", "User" and "Default" rules).

Distances are coal's (``coal.distance`` through ``pin.computeDistances``):
signed, negative the penetration depth. A mesh is its triangle surface, as
MoveIt's FCL treats meshes: a shape wholly inside a closed mesh does not touch
it (a continuous motion from outside crosses the surface first).
Obstacles are ``Shape`` s in the robot's base frame; their world pose is
``robot.base @ pose``.
"""

from __future__ import annotations

import functools
import itertools
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from trajdyn import _checks
from trajdyn.chain import z_onto
from trajdyn.robot import Robot
from trajdyn.shapes import (
    KINDS,
    Shape,
    _coal,
    _shape_from_coal,
    box,
    load_mesh,
    mesh,
    sphere,
)
from trajdyn.urdf import urdf_model

__all__ = [
    "DEFAULT_RADIUS",
    "DIST_TOL",
    "KINDS",
    "Proximity",
    "RobotGeometry",
    "Shape",
    "box",
    "capsules",
    "distance",
    "from_urdf",
    "in_collision",
    "load_mesh",
    "mesh",
    "pair_model",
    "self_pairs",
    "sphere",
]

DEFAULT_RADIUS = 0.05  # m: capsule radius for the DH models
DIST_TOL = 1e-5  # m: bound on coal's distance error (GJK stops at a 1e-6 duality gap)


@dataclass(frozen=True, eq=False)
class RobotGeometry:
    """A robot's collision shapes and the self-collision pairs to check.

    ``links``: n + 1 tuples of shapes, ``links[0]`` fixed to the base (robot
    base frame), ``links[i]`` on link i (link frame i). ``names``: n + 1 link
    names (the URDF link names, or ``"base"``, ``"link1"`` ...). ``pairs``:
    ``(i, a, j, b)`` with i < j: shape a of link i against shape b of link j.
    ``joint_names``: the n joint names it was built for. Compared and hashed by
    identity.
    """

    links: tuple[tuple[Shape, ...], ...]
    names: tuple[str, ...]
    pairs: tuple[tuple[int, int, int, int], ...]
    joint_names: tuple[str, ...]

    def __post_init__(self) -> None:
        links = tuple(tuple(x) for x in self.links)
        if len(links) != len(self.joint_names) + 1:
            raise ValueError(
                f"links: expected {len(self.joint_names) + 1} entries (base + one per joint), "
                f"got {len(links)}"
            )
        for i, shapes in enumerate(links):
            for s in shapes:
                if not isinstance(s, Shape):
                    raise ValueError(f"links[{i}]: expected Shape objects, got {type(s).__name__}")
        if len(self.names) != len(links):
            raise ValueError(f"names: expected {len(links)} names, got {len(self.names)}")
        pairs = tuple(tuple(int(x) for x in p) for p in self.pairs)
        for p in pairs:
            i, a, j, b = p
            if (
                not (0 <= i < j < len(links))
                or not (0 <= a < len(links[i]))
                or not (0 <= b < len(links[j]))
            ):
                raise ValueError(f"pairs: {p} does not name two shapes on links i < j")
        put = object.__setattr__
        put(self, "links", links)
        put(self, "names", tuple(self.names))
        put(self, "pairs", pairs)
        put(self, "joint_names", tuple(self.joint_names))

    @property
    def n(self) -> int:
        return len(self.joint_names)

    def with_pairs(self, pairs: Sequence[tuple[int, int, int, int]]) -> RobotGeometry:
        """A copy checking other self-collision pairs."""
        return RobotGeometry(self.links, self.names, tuple(pairs), self.joint_names)


# --- building the geometry -------------------------------------------------------------


def _pin() -> Any:
    import pinocchio

    return pinocchio


def from_urdf(
    path: str | os.PathLike,
    robot: Robot | None = None,
    *,
    fixed_joints: Sequence[str] | Mapping[str, float] | None = None,
    srdf: str | os.PathLike | None = None,
    package_dirs: Sequence[str] | None = None,
) -> RobotGeometry:
    """The ``<collision>`` geometry of a URDF (Pinocchio's GeometryModel, coal's meshes).

    ``fixed_joints``: the joints locked when the robot was loaded
    (``trajdyn.urdf.from_urdf``), the same list or mapping: their links' shapes
    move with the link they hang on, placed at the locked positions.
    ``robot``: when given, its joint names must be the moving joints. ``srdf``:
    a MoveIt SRDF whose ``<disable_collisions link1 link2>`` pairs are not
    checked. ``package_dirs``: where ``package://`` mesh paths resolve.

    Raises ``ValueError`` for a missing file, a mesh that does not load, a
    joint-name mismatch with ``robot`` or an SRDF naming an unknown link.
    """
    pin = _pin()
    path, model = urdf_model(path)
    dirs = [os.path.dirname(os.path.abspath(path)), *(package_dirs or ())]
    try:
        gmodel = pin.buildGeomFromUrdf(model, path, pin.GeometryType.COLLISION, package_dirs=dirs)
    except (RuntimeError, ValueError) as exc:
        msg = " ".join(str(exc).split())
        raise ValueError(f"path: a collision mesh of {path!r} does not load: {msg}") from None
    q_ref, locked = _reference(pin, model, fixed_joints)
    if locked:
        model, gmodel = pin.buildReducedModel(model, gmodel, locked, q_ref)
    joint_names = tuple(model.names)[1:]
    if robot is not None and tuple(robot.joint_names) != joint_names:
        raise ValueError(
            f"robot: joints {robot.joint_names} are not the URDF's moving joints "
            f"{list(joint_names)} (give the same fixed_joints as when loading it)"
        )
    n = model.njoints - 1
    links: list[list[Shape]] = [[] for _ in range(n + 1)]
    for go in gmodel.geometryObjects:
        link = model.frames[go.parentFrame].name if go.parentFrame < len(model.frames) else ""
        shape = _shape_from_coal(link or go.name, go.geometry, np.array(go.placement.homogeneous))
        links[go.parentJoint].append(shape)
    names = ["base"] * (n + 1)
    for f in model.frames:
        if f.type == pin.FrameType.BODY and names[f.parentJoint] == "base" and f.parentJoint:
            names[f.parentJoint] = f.name
    root = next((f.name for f in model.frames if f.type == pin.FrameType.BODY), "base")
    names[0] = root
    all_links = {f.name for f in model.frames if f.type == pin.FrameType.BODY}
    disabled = _srdf_pairs(srdf, all_links) if srdf is not None else set()
    geometry = RobotGeometry(tuple(tuple(x) for x in links), tuple(names), (), joint_names)
    if robot is None:
        from trajdyn.urdf import from_pinocchio

        robot = from_pinocchio(model)
    return geometry.with_pairs(self_pairs(geometry, robot, disabled=disabled))


def _reference(
    pin: Any, model: Any, fixed: Sequence[str] | Mapping[str, float] | None
) -> tuple[np.ndarray, list[int]]:
    """The configuration locked joints are held at, and their ids (sorted)."""
    q_ref = pin.neutral(model)
    if not fixed:
        return q_ref, []
    if isinstance(fixed, str):
        fixed = [fixed]
    positions = dict(fixed) if isinstance(fixed, Mapping) else dict.fromkeys(fixed)
    ids = []
    for jname, value in positions.items():
        if not model.existJointName(jname):
            raise ValueError(f"fixed_joints: no joint named {jname!r}")
        jid = model.getJointId(jname)
        joint = model.joints[jid]
        if value is not None:
            x = float(value)
            if joint.nq == 2:
                q_ref[joint.idx_q : joint.idx_q + 2] = (math.cos(x), math.sin(x))
            else:
                q_ref[joint.idx_q] = x
        ids.append(jid)
    return q_ref, sorted(ids)


def _srdf_pairs(path: str | os.PathLike, links: set[str]) -> set[frozenset[str]]:
    """The link pairs a MoveIt SRDF disables (``<disable_collisions link1= link2=>``)."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"srdf: no file at {path!r}")
    try:
        root = ET.parse(path).getroot()  # noqa: S314 - a local file the caller names
    except ET.ParseError as exc:
        raise ValueError(f"srdf: {path!r} is not valid XML: {exc}") from None
    out = set()
    for el in root.iter("disable_collisions"):
        a, b = el.get("link1"), el.get("link2")
        if not a or not b:
            raise ValueError(f"srdf: a <disable_collisions> in {path!r} lacks link1 or link2")
        for name in (a, b):
            if name not in links:
                raise ValueError(f"srdf: {path!r} disables link {name!r}, which the URDF lacks")
        out.add(frozenset((a, b)))
    return out


def capsules(robot: Robot, radius: Any = DEFAULT_RADIUS, offsets: Any = None) -> RobotGeometry:
    """Capsules of ``radius`` (m, scalar or (n,)) along each link's kinematic segments.

    Link i (moved by joint i) carries the segments its constant geometry
    spans from joint i's axis to joint i + 1's (for standard DH: ``d`` along
    z then ``a`` along x; for modified DH: the next link's ``a`` then ``d``; for
    URDF links the straight line between joint origins), the last link the
    segment to the tool point, the base the segments from the base origin to
    joint 1 (radius of joint 1). Segments shorter than 1 mm carry nothing; a
    moving link with no segment carries a sphere of ``radius`` at its joint.

    ``offsets`` ((n,) m, standard DH links only): where a real link runs beside
    its DH line, link i's ``a`` segment shifted by ``offsets[i]`` along joint i's
    axis (z_{i-1}), joined to both joint axes by segments along them (the
    housings there). DH parameters fold such offsets into a later ``d``: the
    UR5's upper arm runs 0.13585 m out along the shoulder axis and its forearm
    0.01615 m (its URDF's shoulder offset 0.13585 and elbow offset -0.1197 m),
    which its DH table sums into d4 = 0.10915 m. The polyline still passes
    through every joint origin.
    """
    from trajdyn.chain import chain, link_ab

    r = np.broadcast_to(_checks.finite_array(radius, "radius"), (robot.n,)).astype(float)
    if np.any(r <= 0):
        raise ValueError(f"radius: must be positive, got {r.tolist()}")
    off = np.zeros(robot.n)
    if offsets is not None:
        off = np.broadcast_to(_checks.finite_array(offsets, "offsets"), (robot.n,)).astype(float)
        for i in np.flatnonzero(off):
            if robot.links[i].convention != "sdh":
                raise ValueError(
                    f"offsets: link {i + 1} is not a standard DH link; offsets shift a "
                    "standard DH link's a segment along its joint axis"
                )
    ch = chain(robot)
    n = robot.n
    first = robot.links[0]
    base_pts = [np.zeros(3)]
    if first.convention == "mdh":
        base_pts.append(np.array([first.a, 0.0, 0.0]))
    base_pts.append(link_ab(first)[0][:3, 3])
    links: list[list[Shape]] = [_segments(base_pts, r[0], "base", np.eye(4))]
    for i in range(n):
        # polyline in joint frame i (the frame after joint i's motion, z = its axis)
        here = robot.links[i]
        pts = [np.zeros(3)]
        if here.convention == "sdh":
            pts.append(np.array([0.0, 0.0, here.d + (0.0 if here.revolute else here.offset)]))
        if i + 1 < n:
            if robot.links[i + 1].convention == "mdh":
                pts.append(np.array([robot.links[i + 1].a, 0.0, 0.0]))
            end = [ch.p[i + 1]]
        else:
            end = [ch.B[i][:3, 3], ch.tool[:3, 3]]
        if off[i]:
            shift = np.array([0.0, 0.0, off[i]])
            pts += [pts[-1] + shift, end[0] + shift]
        pts += end
        to_link = np.linalg.inv(ch.B[i])  # joint frame i -> link frame i
        jname = robot.joint_names[i]
        name = jname.replace("joint", "link") if "joint" in jname else f"{jname}_link"
        shapes = _segments(pts, r[i], name, to_link)
        links.append(shapes or [Shape(name, "sphere", (r[i],), to_link)])
    names = ["base"] + [s[0].name for s in links[1:]]
    geometry = RobotGeometry(tuple(tuple(x) for x in links), tuple(names), (), robot.joint_names)
    return geometry.with_pairs(self_pairs(geometry, robot))


def _segments(pts: list, radius: float, name: str, to_frame: np.ndarray) -> list[Shape]:
    """Capsules along a polyline (points in some frame), posed by ``to_frame`` @ them."""
    out = []
    for a, b in itertools.pairwise(pts):
        seg = b - a
        length = float(np.linalg.norm(seg))
        if length < 1e-3:
            continue
        T = np.eye(4)
        T[:3, :3] = z_onto(seg / length, 1e-12)
        T[:3, 3] = (a + b) / 2
        out.append(Shape(name, "capsule", (length, radius), to_frame @ T))
    return out


def self_pairs(
    geometry: RobotGeometry,
    robot: Robot | None = None,
    *,
    disabled: set[frozenset[str]] | None = None,
) -> tuple[tuple[int, int, int, int], ...]:
    """Self-collision pairs: shapes on non-adjacent links, less ``disabled`` link-name
    pairs (by ``Shape.name``) and, given ``robot``, pairs touching at q = 0."""
    disabled = disabled or set()
    pairs = []
    for i, si in enumerate(geometry.links):
        for j in range(i + 2, len(geometry.links)):
            for a, sa in enumerate(si):
                for b, sb in enumerate(geometry.links[j]):
                    if frozenset((sa.name, sb.name)) in disabled:
                        continue
                    pairs.append((i, a, j, b))
    if robot is None or not pairs:
        return tuple(pairs)
    probe = geometry.with_pairs(pairs)
    d = _model(robot, probe, ()).distances(np.zeros((1, robot.n)), points=False)[0][0]
    return tuple(p for p, dist in zip(pairs, d, strict=True) if dist > 0)


# --- queries ---------------------------------------------------------------------------


class Proximity(NamedTuple):
    """The closest pair per configuration.

    ``distance``: (N,) smallest signed distance (m; negative: penetration depth)
    over all pairs, ``inf`` where there are none; ``pair``: (N,) index into
    ``labels`` (-1 where none); ``points``: (N, 2, 3) the pair's nearest points
    in the world frame (robot shape first); ``labels``: per pair, (robot link,
    other: a link or an obstacle's name); ``all``: (N, P) every pair's distance.
    A single configuration drops the N axis.
    """

    distance: np.ndarray
    pair: np.ndarray
    points: np.ndarray
    labels: tuple[tuple[str, str], ...]
    all: np.ndarray


def distance(
    robot: Robot,
    geometry: RobotGeometry,
    q: Any,
    obstacles: Sequence[Shape] = (),
    *,
    self_collision: bool = True,
) -> Proximity:
    """Signed distances of the robot to ``obstacles`` (base frame) and, with
    ``self_collision``, to itself, at ``q`` (n,) or (N, n) (rad, m)."""
    (qq,), single = _checks.states(robot.n, q=q)
    m = _model(robot, geometry, tuple(obstacles), self_collision)
    d, pts = m.distances(qq)
    P = d.shape[1]
    if P:
        k = np.argmin(d, axis=1)
        rows = np.arange(len(d))
        best, closest = d[rows, k], pts[rows, k]
    else:
        k = np.full(len(d), -1)
        best, closest = np.full(len(d), np.inf), np.full((len(d), 2, 3), np.nan)
    out = Proximity(best, k, closest, m.labels, d)
    if single:
        return Proximity(out.distance[0], out.pair[0], out.points[0], out.labels, out.all[0])
    return out


def in_collision(
    robot: Robot,
    geometry: RobotGeometry,
    q: Any,
    obstacles: Sequence[Shape] = (),
    *,
    self_collision: bool = True,
    margin: float = 0.0,
) -> np.ndarray | bool:
    """Whether any pair is closer than ``margin`` (m; 0: touching or penetrating)
    at ``q`` (n,) or (N, n): a bool or (N,) bools."""
    if not math.isfinite(margin) or margin < 0:
        raise ValueError(f"margin: must be a non-negative distance, got {margin}")
    prox = distance(robot, geometry, q, obstacles, self_collision=self_collision)
    hit = prox.distance <= margin
    return bool(hit) if np.ndim(hit) == 0 else hit


class PairModel:
    """The coal pairs of one robot geometry and obstacle set, ready to query.

    ``links``: (P, 2) link indices of each pair (the second -1 for an
    obstacle); ``obstacle``: (P,) obstacle index (-1 for a self pair);
    ``labels`` as in ``Proximity``. ``distances(q)`` with ``q`` (N, n) returns
    ``(d (N, P), points (N, P, 2, 3))``; ``pair_distances(q, config, pair)``
    only the listed (configuration, pair) entries. Built once per (robot,
    geometry, obstacles) by ``pair_model``.
    """

    def __init__(
        self, robot: Robot, geometry: RobotGeometry, obstacles: tuple, self_collision: bool
    ) -> None:
        import coal

        from trajdyn.urdf import link_frame_names, to_pinocchio

        pin = _pin()
        if tuple(robot.joint_names) != geometry.joint_names:
            raise ValueError(
                f"geometry: built for joints {list(geometry.joint_names)}, not the robot's "
                f"{robot.joint_names}"
            )
        for k, o in enumerate(obstacles):
            if not isinstance(o, Shape):
                raise ValueError(f"obstacles[{k}]: expected a Shape, got {type(o).__name__}")
        model = to_pinocchio(robot)
        gmodel = pin.GeometryModel()
        base = np.array(robot.base)
        frames = link_frame_names(robot)
        index: dict[tuple[int, int], int] = {}
        for i, shapes in enumerate(geometry.links):
            if i == 0:
                joint, frame, F = 0, 0, base
            else:
                frame = model.getFrameId(frames[i - 1])
                joint, F = i, np.array(model.frames[frame].placement.homogeneous)
            for a, s in enumerate(shapes):
                go = pin.GeometryObject(
                    f"{geometry.names[i]}:{a}", joint, frame, _se3(pin, F @ s.pose), _coal(coal, s)
                )
                index[(i, a)] = gmodel.addGeometryObject(go)
        obstacle_ids = []
        for k, o in enumerate(obstacles):
            go = pin.GeometryObject(f"obstacle:{k}", 0, 0, _se3(pin, base @ o.pose), _coal(coal, o))
            obstacle_ids.append(gmodel.addGeometryObject(go))
        links, obst, labels = [], [], []
        for i in range(1, len(geometry.links)):
            for a, s in enumerate(geometry.links[i]):
                for k, o in enumerate(obstacles):
                    gmodel.addCollisionPair(pin.CollisionPair(index[(i, a)], obstacle_ids[k]))
                    links.append((i, -1))
                    obst.append(k)
                    labels.append((s.name, o.name))
        if self_collision:
            for i, a, j, b in geometry.pairs:
                gmodel.addCollisionPair(pin.CollisionPair(index[(i, a)], index[(j, b)]))
                links.append((i, j))
                obst.append(-1)
                labels.append((geometry.links[i][a].name, geometry.links[j][b].name))
        self.links = np.array(links, dtype=int).reshape(-1, 2)
        self.obstacle = np.array(obst, dtype=int)
        self.labels = tuple(labels)
        self._pin = pin
        self._model, self._data = model, model.createData()
        self._gmodel, self._gdata = gmodel, pin.GeometryData(gmodel)
        for req in self._gdata.distanceRequests:
            req.enable_signed_distance = True
        # wrappers of the result vector's elements, made once: they read the live
        # results (the vector is never resized), ten times faster than indexing it
        self._results = list(self._gdata.distanceResults)

    def distances(self, q: np.ndarray, points: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        pin = self._pin
        P = len(self.labels)
        d = np.empty((len(q), P))
        pts = np.empty((len(q), P, 2, 3)) if points else None
        results = self._results
        args = (self._model, self._data, self._gmodel, self._gdata)
        for k, qk in enumerate(q):
            pin.computeDistances(*args, qk)
            d[k] = [r.min_distance for r in results]
            if points:
                for p, r in enumerate(results):
                    pts[k, p, 0] = r.getNearestPoint1()
                    pts[k, p, 1] = r.getNearestPoint2()
        return d, pts

    def pair_distances(self, q: np.ndarray, config: np.ndarray, pair: np.ndarray) -> np.ndarray:
        """(K,) signed distances (m) of the K entries (``config[k]``, ``pair[k]``):
        pair ``pair[k]`` at configuration ``q[config[k]]`` of (M, n) ``q``.

        The same coal query as ``distances`` for just those pairs, placing the
        geometry once per configuration listed: where a few of the P pairs are
        wanted (a halving that has settled the rest) it costs their share of a
        full query, about 1.5 us a pair against ~0.8 us a pair for all P.
        """
        pin = self._pin
        q = np.asarray(q, dtype=float)
        config = np.asarray(config, dtype=int)
        pair = np.asarray(pair, dtype=int)
        if config.shape != pair.shape or config.ndim != 1:
            raise ValueError(
                f"config, pair: expected two (K,) index arrays, got {config.shape} and {pair.shape}"
            )
        out = np.empty(len(pair))
        if not len(pair):
            return out
        if pair.min() < 0 or pair.max() >= len(self.labels):
            raise ValueError(f"pair: indices must be in [0, {len(self.labels)})")
        gm, gd = self._gmodel, self._gdata
        order = np.argsort(config, kind="stable")
        starts = np.flatnonzero(np.diff(config[order], prepend=-1))
        bounds = np.append(starts, len(order))
        for a, b in itertools.pairwise(bounds):
            idx = order[a:b]
            pin.updateGeometryPlacements(self._model, self._data, gm, gd, q[config[idx[0]]])
            for e in idx:
                out[e] = pin.computeDistance(gm, gd, int(pair[e])).min_distance
        return out


def pair_model(
    robot: Robot,
    geometry: RobotGeometry,
    obstacles: Sequence[Shape] = (),
    self_collision: bool = True,
) -> PairModel:
    """The cached ``PairModel`` of a robot, its geometry and obstacles (base frame)."""
    return _model(robot, geometry, tuple(obstacles), self_collision)


@functools.lru_cache(maxsize=64)
def _model(
    robot: Robot, geometry: RobotGeometry, obstacles: tuple, self_collision: bool = True
) -> PairModel:
    return PairModel(robot, geometry, obstacles, self_collision)


def _se3(pin: Any, T: np.ndarray) -> Any:
    T = np.asarray(T, dtype=float)
    return pin.SE3(T[:3, :3].copy(), T[:3, 3].copy())
