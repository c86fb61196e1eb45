"""The optimal-control planner's obstacle rows: a smooth lower bound on the robot's
distance to each obstacle, as NLP constraints.

The robot's collision shapes (``trajdyn.geometry``) are covered by balls
(``cover``): a sphere is itself; a capsule of length L and radius R is
covered by the balls of radius ``sqrt(R^2 + (s / 2)^2)`` centred every
``s <= L`` along its segment, ends included (every point within R of the
segment is within that radius of the nearest centre), with s chosen so the
cover exceeds R by at most ``excess``; a cylinder is covered as the capsule
around it; a box or mesh as the capsule along its longest axis whose radius
is the half-diagonal of its cross-section (of the vertices' bounding box).
The cover contains each shape, so a ball's distance is a lower bound on the
shape's.

Each ball's distance to an obstacle, in closed form as a CasADi expression of
the ball centre c (the link frame from ``trajdyn.symbolic.frames``), the
obstacle in its own frame (p = R^T (c - o)):

- sphere (radius a): ``|p| - a``;
- box (half sides h): ``|max(|p| - h, 0)| + min(max_i(|p_i| - h_i), 0)``;
- cylinder (height H, radius a): the same in (radial, axial) coordinates,
  ``(sqrt(p_x^2 + p_y^2) - a, |p_z| - H / 2)``;
- capsule (H, a): ``|p - clamp(p_z, -H / 2, H / 2) e_z| - a``;
- mesh: its vertices' bounding box in its frame (which contains it).

Every one is the exact signed distance of the primitive (the mesh's a lower
bound), continuously differentiable outside it (where the constraint holds:
the required distance is positive), less the ball's radius. Norms carry a
1e-12 under the root (1e-6 m, taken off) so their derivatives stay finite.

Each moving link's obstacle balls are contained in one ball (``Balls.hull_*``:
centred mid-box of their centres, its radius the farthest reach of theirs); as
the signed distances are 1-Lipschitz, its row is a lower bound on every ball
row of that link against the same obstacle, a coarse guard where those are not
held.

Self-collision rows are the ball pairs of the geometry's self pairs
(``RobotGeometry.pairs``, the base's shapes included): ``|c_1 - c_2| - r_1 -
r_2``, a lower bound on the two shapes' distance likewise. Their balls are a
coarser cover (``SELF_EXCESS``): the rows grow with the product of two
shapes' ball counts (a UR5's wrists sit within centimetres of its forearm
all the time: hundreds of ball pairs at the fine cover), and a self pair
needs no clearance, only its margin.

``Rows`` selects the (ball, obstacle) and ball pairs the NLP constrains and the
samples (nodes, then interval midpoints) at which each is held: ``select``
every pair within ``reach`` (m) somewhere along a motion at every sample,
``select_at`` per sample (``planners.optimal`` holds each where the motion
comes near it, ``window_min``, and adds what a solution brings close).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

import trajdyn.symbolic as tsym
from trajdyn import geometry as _geometry

EXCESS = 1e-3  # m: how far a capsule's ball cover may reach beyond the capsule
SELF_EXCESS = 5e-3  # m: the same for the balls of the self-collision rows
_ROOT_EPS = 1e-12  # under every square root; its effect, 1e-6 m, is taken off


@dataclass(frozen=True, eq=False)
class Balls:
    """Balls covering a robot's shapes: ``link`` (B,) link indices (0: the base, in the
    base frame), ``centre`` (B, 3) in link frame ``link`` (m), ``radius`` (B,) (m),
    ``shape`` (B,) the shape's index on its link, ``name`` (B,) its name; ``pairs``
    (S, 2): the ball pairs of the geometry's self-collision pairs (balls of the
    coarse cover); ``obstacle`` (B,): whether a ball is of the fine cover, held
    against the obstacles; ``hull_link`` (L,), ``hull_centre`` (L, 3) in that link's
    frame, ``hull_radius`` (L,): per moving link a ball containing its fine balls."""

    link: np.ndarray
    centre: np.ndarray
    radius: np.ndarray
    shape: np.ndarray
    name: tuple[str, ...]
    pairs: np.ndarray
    obstacle: np.ndarray
    hull_link: np.ndarray
    hull_centre: np.ndarray
    hull_radius: np.ndarray

    def __len__(self) -> int:
        return len(self.radius)

    @property
    def moving(self) -> np.ndarray:
        """The indices of the fine cover's balls on moving links (against obstacles)."""
        return np.flatnonzero((self.link > 0) & self.obstacle)


def _capsule_balls(T: np.ndarray, length: float, radius: float, excess: float) -> list:
    """(centre in the link frame, radius) of balls covering the capsule along T's z axis."""
    # balls every s: radius sqrt(R^2 + s^2 / 4) <= R + excess
    s_max = 2.0 * math.sqrt((radius + excess) ** 2 - radius**2)
    k = max(1, math.ceil(length / s_max))
    rho = math.sqrt(radius**2 + (length / k / 2) ** 2)
    z = np.linspace(-length / 2, length / 2, k + 1)
    return [((T @ [0.0, 0.0, zi, 1.0])[:3], rho) for zi in z]


def _shape_balls(s: _geometry.Shape, excess: float) -> list:
    T = np.asarray(s.pose)
    if s.kind == "sphere":
        return [(T[:3, 3].copy(), s.dimensions[0])]
    if s.kind in ("capsule", "cylinder"):
        h, r = s.dimensions
        # the cylinder lies inside the capsule of its height and radius
        return _capsule_balls(T, h, r, excess)
    if s.kind == "box":
        lo, hi = -np.array(s.dimensions) / 2, np.array(s.dimensions) / 2
    else:
        v = np.asarray(s.vertices)
        lo, hi = v.min(axis=0), v.max(axis=0)
    half, mid = (hi - lo) / 2, (hi + lo) / 2
    axis = int(np.argmax(half))
    others = [j for j in range(3) if j != axis]
    r = float(np.linalg.norm(half[others]))
    # the capsule along the long axis through the box's centre, between its end faces:
    # every point of the box is within r of the axis at its own height
    length = 2.0 * half[axis]
    R = np.eye(4)
    R[:3, :3] = _z_to(axis)
    R[:3, 3] = mid
    if length < 1e-9:
        return [((T @ np.append(mid, 1.0))[:3], float(np.linalg.norm(half)))]
    return _capsule_balls(T @ R, length, r, excess)


def _z_to(axis: int) -> np.ndarray:
    """A rotation taking z onto the coordinate axis ``axis``."""
    if axis == 2:
        return np.eye(3)
    if axis == 0:
        return np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


@functools.lru_cache(maxsize=16)
def cover(
    geometry: _geometry.RobotGeometry, excess: float = EXCESS, self_excess: float = SELF_EXCESS
) -> Balls:
    """Balls covering every shape of the robot, the base's included, within ``excess``
    (m) of it, and those of the shapes in self pairs within ``self_excess`` for the
    self rows (module docstring); cached per geometry."""
    for name, e in (("excess", excess), ("self_excess", self_excess)):
        if not (math.isfinite(e) and e > 0):
            raise ValueError(f"{name}: must be a positive distance (m), got {e!r}")
    link, centre, radius, shape, names, fine = [], [], [], [], [], []
    in_pairs = {(i, a) for i, a, _, _ in geometry.pairs} | {(j, b) for _, _, j, b in geometry.pairs}
    for against, e in ((True, excess), (False, self_excess)):
        for i in range(len(geometry.links)):
            for a, s in enumerate(geometry.links[i]):
                if not against and (i, a) not in in_pairs:
                    continue
                for c, r in _shape_balls(s, e):
                    link.append(i)
                    centre.append(c)
                    radius.append(r)
                    shape.append(a)
                    names.append(s.name)
                    fine.append(against)
    link_a, shape_a = np.array(link, dtype=int), np.array(shape, dtype=int)
    coarse = ~np.array(fine, dtype=bool)
    pairs = []
    for i, a, j, b in geometry.pairs:
        first = np.flatnonzero((link_a == i) & (shape_a == a) & coarse)
        second = np.flatnonzero((link_a == j) & (shape_a == b) & coarse)
        pairs += [(x, y) for x in first for y in second]
    centre_a, radius_a = np.array(centre, dtype=float).reshape(-1, 3), np.array(radius, dtype=float)
    hull = [_hull(centre_a[m], radius_a[m]) for m in _link_masks(link_a, ~coarse)]
    return Balls(
        link_a,
        centre_a,
        radius_a,
        shape_a,
        tuple(names),
        np.array(pairs, dtype=int).reshape(-1, 2),
        ~coarse,
        np.array(sorted(set(link_a[(link_a > 0) & ~coarse].tolist())), dtype=int),
        np.array([h[0] for h in hull], dtype=float).reshape(-1, 3),
        np.array([h[1] for h in hull], dtype=float),
    )


def _link_masks(link: np.ndarray, fine: np.ndarray) -> list[np.ndarray]:
    return [(link == i) & fine for i in sorted(set(link[(link > 0) & fine].tolist()))]


def _hull(c: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, float]:
    """A ball containing the balls (c (k, 3), r (k,)): centred mid-box of their centres."""
    mid = (c.min(axis=0) + c.max(axis=0)) / 2
    return mid, float(np.max(np.linalg.norm(c - mid, axis=1) + r))


def _norm(x: Any) -> Any:
    return ca.sqrt(ca.sumsqr(x) + _ROOT_EPS) - math.sqrt(_ROOT_EPS)


def primitive_distance(o: _geometry.Shape, c: Any, base: np.ndarray) -> Any:
    """The signed distance (m) of point ``c`` (3, world frame; CasADi or numbers) to
    obstacle ``o`` posed at ``base @ o.pose`` (module docstring)."""
    T = np.asarray(base) @ np.asarray(o.pose)
    p = ca.mtimes(ca.DM(T[:3, :3].T), c - ca.DM(T[:3, 3]))
    if o.kind == "sphere":
        return _norm(p) - o.dimensions[0]
    if o.kind in ("box", "mesh"):
        if o.kind == "box":
            h, mid = np.array(o.dimensions) / 2, np.zeros(3)
        else:
            v = np.asarray(o.vertices)
            h, mid = (v.max(axis=0) - v.min(axis=0)) / 2, (v.max(axis=0) + v.min(axis=0)) / 2
        q = ca.fabs(p - ca.DM(mid)) - ca.DM(h)
        return _norm(ca.fmax(q, 0)) + ca.fmin(ca.mmax(q), 0)
    H, a = o.dimensions
    if o.kind == "cylinder":
        q = ca.vertcat(_norm(p[:2]) - a, ca.fabs(p[2]) - H / 2)
        return _norm(ca.fmax(q, 0)) + ca.fmin(ca.mmax(q), 0)
    z = ca.fmin(ca.fmax(p[2], -H / 2), H / 2)
    return _norm(ca.vertcat(p[0], p[1], p[2] - z)) - a


@functools.lru_cache(maxsize=16)
def _all_rows(robot: Any, balls: Balls, obstacles: tuple) -> tuple[ca.SX, ca.SX]:
    """q (n,) and every row as SX: the moving balls' distances to each obstacle
    (ball-major, ``len(balls.moving) * O``), the self pairs' (``balls.pairs``), then
    each link hull's to each obstacle (hull-major, ``len(balls.hull_link) * O``): a
    lower bound on every row of its link's balls against that obstacle (the signed
    distances are 1-Lipschitz and the hull contains the balls)."""
    q = ca.SX.sym("q", robot.n)
    F = tsym.frames(robot)(q)
    base = np.asarray(robot.base, dtype=float)
    centres = []
    for b in range(len(balls)):
        i = int(balls.link[b])
        if i == 0:
            centres.append(ca.DM((base @ np.append(balls.centre[b], 1.0))[:3]))
            continue
        Fi = F[:, 4 * (i - 1) : 4 * i]
        centres.append(ca.mtimes(Fi[:3, :3], ca.DM(balls.centre[b])) + Fi[:3, 3])
    out = []
    for b in balls.moving:
        for o in obstacles:
            out.append(primitive_distance(o, centres[b], base) - balls.radius[b])
    for x, y in balls.pairs:
        out.append(_norm(centres[x] - centres[y]) - balls.radius[x] - balls.radius[y])
    for i, c, r in zip(balls.hull_link, balls.hull_centre, balls.hull_radius, strict=True):
        Fi = F[:, 4 * (i - 1) : 4 * i]
        ch = ca.mtimes(Fi[:3, :3], ca.DM(c)) + Fi[:3, 3]
        for o in obstacles:
            out.append(primitive_distance(o, ch, base) - r)
    return q, ca.vertcat(*out) if out else ca.SX(0, 1)


@functools.lru_cache(maxsize=16)
def _all_function(robot: Any, balls: Balls, obstacles: tuple) -> ca.Function:
    q, expr = _all_rows(robot, balls, obstacles)
    return ca.Function("ball_distances", [q], [expr])


def distances(robot: Any, balls: Balls, obstacles: tuple, q: np.ndarray) -> np.ndarray:
    """Every row's distance (m) at ``q`` (M, n): (M, R), the rows as ``_all_rows``
    orders them (the moving balls against each obstacle, ball-major, the self
    pairs, then the link hulls against each obstacle)."""
    f = _all_function(robot, balls, tuple(obstacles))
    q = np.atleast_2d(np.asarray(q, dtype=float))
    return np.asarray(f.map(len(q))(q.T)).T


@dataclass(frozen=True, eq=False)
class Rows:
    """The constrained rows: ``index`` (m,) into ``_all_rows``' order, ``is_self``
    (m,) whether each is a self pair; ``function``: q (n,) -> the m distances (m);
    ``held`` (S, m) bool or None: at which of the NLP's S samples (nodes, then
    midpoints) each row is held (None: at every sample). Hashed by identity (a part
    of the NLP's cached layout)."""

    index: np.ndarray
    is_self: np.ndarray
    function: ca.Function
    held: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.index)

    def entries(self, samples: int) -> np.ndarray:
        """The held (sample, row) entries as flat indices ``s m + r`` into the (S, m)
        row-major table of every row at every sample (the NLP's row order)."""
        if self.held is None:
            return np.arange(samples * len(self))
        if self.held.shape != (samples, len(self)):
            raise ValueError(
                f"held: expected shape ({samples}, {len(self)}), got {self.held.shape}"
            )
        return np.flatnonzero(self.held.reshape(-1))


def select(
    robot: Any, balls: Balls, obstacles: tuple, q: np.ndarray, reach: float, keep: Any = None
) -> Rows:
    """The rows within ``reach`` (m) at some of the configurations ``q`` (M, n),
    together with those of ``keep`` (a ``Rows`` of the same balls and obstacles),
    held at every sample."""
    obstacles = tuple(obstacles)
    near = distances(robot, balls, obstacles, q).min(axis=0) < reach
    if keep is not None:
        near[keep.index] = True
    return _rows(robot, balls, obstacles, np.flatnonzero(near), None)


def _rows(robot: Any, balls: Balls, obstacles: tuple, idx: np.ndarray, held: Any) -> Rows:
    sym, expr = _all_rows(robot, balls, obstacles)
    rows = expr[idx.tolist()] if len(idx) else ca.SX(0, 1)
    n_obs = len(balls.moving) * len(obstacles)
    is_self = (idx >= n_obs) & (idx < n_obs + len(balls.pairs))
    return Rows(idx, is_self, ca.Function("clearance_rows", [sym], [rows]), held)


def select_at(robot: Any, balls: Balls, obstacles: tuple, near: np.ndarray) -> Rows:
    """The rows held where ``near`` (S, R) is set: R every row of ``_all_rows``, S the
    NLP's samples; each row that is near anywhere is held at those samples only."""
    near = np.asarray(near, dtype=bool)
    idx = np.flatnonzero(near.any(axis=0))
    return _rows(robot, balls, tuple(obstacles), idx, near[:, idx])


def window_min(t: np.ndarray, D: np.ndarray, ts: np.ndarray, width: float) -> np.ndarray:
    """(S, R): the least of ``D`` (M, R), rows at the sorted times ``t`` (M,), over
    the times within ``width`` (s) of each of ``ts`` (S,), which lie among ``t``."""
    lo = np.searchsorted(t, ts - width, side="left")
    hi = np.maximum(np.searchsorted(t, ts + width, side="right"), lo + 1)
    lo = np.minimum(lo, len(t) - 1)
    out = np.empty((len(ts), D.shape[1]))
    for s, (a, b) in enumerate(zip(lo, hi, strict=True)):
        out[s] = D[a:b].min(axis=0)
    return out
