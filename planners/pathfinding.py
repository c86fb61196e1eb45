"""Collision-free joint paths through waypoints: OMPL's RRT-Connect, shortcut, proven.

``collision_free_path(robot, waypoints, scene)`` keeps each leg between two
consecutive waypoints straight when the straight segment is proven clear, and
otherwise asks OMPL (``SimpleSetup`` with ``RRTConnect`` on the joint box,
then ``PathSimplifier.simplify``: vertex reduction, shortcutting and B-spline
smoothing, every change re-validated) for a detour, as MoveIt does; it grows
``restarts`` trees and keeps the path fastest at the velocity limits
(sum over segments of max_j |dq_j| / qd_max_j), as one tree's path is a
random local optimum. Where the first tree (OMPL's default range, a fifth of
the joint box's diagonal) finds nothing in 30 % of the leg's time, a fresh
one with a fifth of that range searches until 80 %: in a narrow passage long
edges graze the obstacles and fail their proof (on the Panda's tall-bookshelf
queries that took the default tree past 5 s, the short one finds a path in
1-3 s); the simplifier gets at most half of what is left, so the smoothing
and its proof fit the budget. OMPL validates with trajdyn's own checks:

- a state is valid when every pair keeps its clearance plus ``margin``
  (``trajdyn.geometry`` distances);
- a motion (straight joint segment) is valid when the conservative-advancement
  bound of ``planners.clearance`` proves clearance plus ``margin / 2`` along
  it: along a straight segment the total variation of q_j over a fraction u
  of it is u |dq_j|, so the distance bound is ``(d0 + d1 - u W|dq|) / 2`` and
  halving settles it (few distance queries in free space, unlike OMPL's
  fixed-resolution discrete validator, which proves nothing between checks).

The polyline through the legs is proven clear with ``margin / 2`` to spare.
The returned ``JointPath`` is the C2 cubic spline through its vertices when
``clearance_check`` proves that clear along its own parameter (the fastest to
time: no curvature jumps), else the monotone cubic (``"pchip"``, which stays
inside the joint box between consecutive vertices), the polyline densified
until it is proven. Own code only for the validity checks: OMPL checks states and
motions through callbacks, and its discrete motion validator gives no bound
between its checks.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from planners.clearance import (
    ClearanceReport,
    _obstacles,
    clearance_check,
    default_geometry,
    reach,
)
from planners.errors import InfeasibleError
from planners.path import JointPath
from planners.trajectory import Trajectory
from trajdyn import geometry as _geometry
from trajdyn.robot import Robot

_DENSIFY_ROUNDS = 8
# a leg's time: the default-range tree searches for up to _WIDE_SHARE of it, a
# short-range one up to _SEARCH_SHARE in all (restarts included), the simplifier
# takes at most _SIMPLIFY_SHARE of what is then left; the smoothing and its proof
# come after (~0.1 s on the Panda)
_WIDE_SHARE = 0.3
_SEARCH_SHARE = 0.8
_SIMPLIFY_SHARE = 0.5
_NARROW_RANGE = 0.2  # the short-range tree's range over OMPL's default


@dataclass(frozen=True)
class PlannedPath:
    """A collision-free path through the waypoints.

    ``path``: the ``planners.JointPath`` to time (``planners.time_optimal``);
    ``waypoints`` (K, n): the polyline vertices it passes through (the given
    waypoints among them, in order); ``report``: its proven clearance along the
    path parameter s (``time`` fields are s); ``legs``: per pair of given
    waypoints, ``"straight"`` or ``"RRTConnect"``; ``planning_time`` (s): wall
    time spent.
    """

    path: Any
    waypoints: np.ndarray
    report: ClearanceReport
    legs: tuple[str, ...]
    planning_time: float


class _Checker:
    """Distances, valid states and proven straight segments for one robot and scene."""

    def __init__(
        self,
        robot: Robot,
        geom: Any,
        obstacles: tuple,
        thr_scene: float,
        thr_self: float,
        bounds: np.ndarray,
    ) -> None:
        self.pm = _geometry.pair_model(robot, geom, obstacles, True)
        is_scene = self.pm.links[:, 1] < 0
        self.thr = np.where(is_scene, thr_scene, thr_self)
        q_abs = np.max(np.abs(bounds), axis=1)
        r = reach(robot, geom, q_abs)
        P = len(self.pm.labels)
        self.W = np.zeros((P, robot.n))
        for p, (a, b) in enumerate(self.pm.links):
            if b < 0:
                self.W[p] = r[a]
            else:
                self.W[p, a:b] = r[b, a:b]
        self.qd_max = robot.qd_max
        self.queries = 0
        self._cache: dict[bytes, np.ndarray] = {}

    def distances(self, q: np.ndarray) -> np.ndarray:
        """(M, P) distances at (M, n) configurations, cached per configuration."""
        out = np.empty((len(q), len(self.thr)))
        todo = []
        for k, qk in enumerate(q):
            hit = self._cache.get(qk.tobytes())
            if hit is None:
                todo.append(k)
            else:
                out[k] = hit
        if todo:
            d = self.pm.distances(q[todo], points=False)[0]
            self.queries += len(todo)
            for k, dk in zip(todo, d, strict=True):
                out[k] = dk
                if len(self._cache) < 200_000:
                    self._cache[q[k].tobytes()] = dk
        return out

    def slack(self, q: np.ndarray) -> float:
        """min over pairs of (distance - clearance) at one configuration (m)."""
        if not len(self.thr):
            return math.inf
        return float(np.min(self.distances(q[None])[0] - self.thr))

    # open pieces at which an undecided segment counts as not proven: one that grazes
    # its margin along a stretch halves into a million pieces before the bound
    # settles (a 2.6 GB array on a Panda query in the thin bookshelf)
    MAX_OPEN = 4096

    def segment(self, qa: np.ndarray, qb: np.ndarray, extra: float) -> bool:
        """Whether the straight segment qa -> qb is proven to keep clearance + extra
        (False where the halving leaves more than ``MAX_OPEN`` pieces open).

        Each pair is halved on its own: on a piece [u0, u1] pair p is settled when
        (d0 + d1 - (u1 - u0) rate_p) / 2 >= need_p, and then on every sub-piece
        too (the midpoint's distance is at least d1 - (u1 - um) rate_p), so a
        midpoint queries only the pairs still open there (3 of the UR5's 232 in
        the median on the thin-bookshelf queries)."""
        if not len(self.thr):
            return True
        need = self.thr + extra
        rate = self.W @ np.abs(qb - qa)  # bound on each pair's distance change per unit of u
        d = self.distances(np.stack([qa, qb]))
        if np.any(d < need):
            return False
        p = np.flatnonzero((d[0] + d[1] - rate) / 2 - need < _geometry.DIST_TOL)
        u0, u1 = np.zeros(len(p)), np.ones(len(p))  # the open (piece, pair) entries
        d0, d1 = d[0, p], d[1, p]
        while len(p):
            if np.any(u1 - u0 < 1e-9):
                return False
            pieces, piece = np.unique(u0, return_inverse=True)
            if len(pieces) > self.MAX_OPEN:
                return False
            # every round halves every entry: all share one length, u0 names the piece
            um = 0.5 * (u0 + u1)
            qm = qa + (pieces + 0.5 * (u1[0] - u0[0]))[:, None] * (qb - qa)
            dm = self.pm.pair_distances(qm, piece, p)
            self.queries += len(pieces)
            if np.any(dm < need[p]):
                return False
            # the two halves of each entry, kept where still open
            u0, u1 = np.concatenate([u0, um]), np.concatenate([um, u1])
            d0, d1 = np.concatenate([d0, dm]), np.concatenate([dm, d1])
            p = np.concatenate([p, p])
            open_ = (d0 + d1 - (u1 - u0) * rate[p]) / 2 - need[p] < _geometry.DIST_TOL
            u0, u1, d0, d1, p = u0[open_], u1[open_], d0[open_], d1[open_], p[open_]
        return True

    def worst(self, q: np.ndarray) -> tuple[float, str, str]:
        """(distance, robot link, other) of the pair closest to its clearance at q."""
        d = self.distances(q[None])[0]
        p = int(np.argmin(d - self.thr))
        a, b = self.pm.labels[p]
        return float(d[p]), a, b


def collision_free_path(
    robot: Robot,
    waypoints: Any,
    scene: Any = None,
    *,
    geometry: Any = None,
    clearance: float = 0.005,
    self_clearance: float = 0.0,
    margin: float = 0.01,
    time_limit: float = 5.0,
    seed: int | None = None,
    simplify_time: float = 0.5,
    restarts: int = 3,
) -> PlannedPath:
    """A path through ``waypoints`` (K, n) that keeps ``clearance`` (m) from ``scene``.

    ``geometry``: the robot's shapes (default ``planners.clearance.default_geometry``);
    self pairs keep ``self_clearance``. ``margin`` (m): extra distance OMPL's
    states keep (half of it along its motions), the room the smooth path uses
    to round the polyline's corners. ``time_limit`` (s): OMPL's planning time
    over all legs; ``seed``: OMPL's random seed (deterministic for a seed);
    ``simplify_time`` (s) per leg for OMPL's simplifier; ``restarts``: RRT-Connect
    trees grown per leg (one tree's simplified path is a random local optimum:
    on the UR5 its duration varies by up to 1.6x with the seed): each path gets
    OMPL's vertex reduction and partial shortcutting, and the one fastest at the
    velocity limits the full simplification (``PathSimplifier.simplify`` for
    ``simplify_time``). Joint bounds are the robot's ``qlim`` (where infinite,
    the waypoints' range widened by pi).

    Raises ``ValueError`` for a waypoint outside the joint limits or in
    collision (naming it, the pair and the distance), and
    ``planners.InfeasibleError`` when OMPL finds no path within the time.
    """
    t_start = time.perf_counter()
    w = _checks_waypoints(waypoints, robot.n)
    for name, value in (
        ("clearance", clearance),
        ("self_clearance", self_clearance),
        ("margin", margin),
    ):
        if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise ValueError(f"{name}: must be a non-negative distance (m), got {value!r}")
    if not isinstance(restarts, int) or restarts < 1:
        raise ValueError(f"restarts: must be a positive integer, got {restarts!r}")
    if not isinstance(time_limit, (int, float)) or not time_limit > 0:
        raise ValueError(f"time_limit: must be a positive time (s), got {time_limit!r}")
    bounds = robot.qlim.copy()
    lo, hi = w.min(axis=0) - math.pi, w.max(axis=0) + math.pi
    bounds[:, 0] = np.where(np.isfinite(bounds[:, 0]), bounds[:, 0], lo)
    bounds[:, 1] = np.where(np.isfinite(bounds[:, 1]), bounds[:, 1], hi)
    for k, q in enumerate(w):
        bad = np.flatnonzero((q < bounds[:, 0] - 1e-12) | (q > bounds[:, 1] + 1e-12))
        if len(bad):
            j = int(bad[0])
            raise ValueError(
                f"waypoints[{k}]: joint {robot.joint_names[j]} at {q[j]:.6g} is outside its "
                f"limits [{bounds[j, 0]:.6g}, {bounds[j, 1]:.6g}]"
            )
    obstacles = _obstacles(scene)
    geom = default_geometry(robot) if geometry is None else geometry
    chk = _Checker(robot, geom, obstacles, float(clearance), float(self_clearance), bounds)
    slack = []
    for k, q in enumerate(w):
        s = chk.slack(q)
        if s < 0:
            d, a, b = chk.worst(q)
            which = "the start" if k == 0 else "the goal" if k == len(w) - 1 else "a waypoint"
            need = clearance if b in {o.name for o in obstacles} else self_clearance
            raise ValueError(
                f"waypoints[{k}] ({which}) is in collision: {a} - {b} at {d * 1e3:.3f} mm "
                f"(clearance {need * 1e3:.3f} mm)"
            )
        slack.append(s)
    legs: list[str] = []
    vertices = [w[0]]
    deadline = t_start + float(time_limit)
    for k in range(len(w) - 1):
        qa, qb = w[k], w[k + 1]
        extra = max(0.0, min(margin, slack[k], slack[k + 1]))
        if chk.segment(qa, qb, extra / 2):
            legs.append("straight")
            vertices.append(qb)
            continue
        remaining = deadline - time.perf_counter()
        poly = _ompl_leg(chk, bounds, qa, qb, extra, remaining, seed, simplify_time, restarts, k)
        legs.append("RRTConnect")
        vertices.extend(poly[1:])
    poly = np.array(vertices)
    path, report = _smooth(robot, chk, geom, obstacles, poly, clearance, self_clearance)
    return PlannedPath(path, path.waypoints, report, tuple(legs), time.perf_counter() - t_start)


def _checks_waypoints(waypoints: Any, n: int) -> np.ndarray:
    try:
        w = np.array(waypoints, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("waypoints: expected a (K, n) array of joint positions") from None
    if w.ndim != 2 or w.shape[0] < 2 or w.shape[1] != n:
        raise ValueError(f"waypoints: expected shape (K, {n}) with K >= 2, got {w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError("waypoints: contains NaN or infinite values")
    return w


def _ompl_leg(
    chk: _Checker,
    bounds: np.ndarray,
    qa: np.ndarray,
    qb: np.ndarray,
    extra: float,
    remaining: float,
    seed: int | None,
    simplify_time: float,
    restarts: int,
    k: int,
) -> np.ndarray:
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    if remaining <= 0:
        raise InfeasibleError(
            f"waypoints[{k}] -> waypoints[{k + 1}]: no time left for RRT-Connect "
            "(time_limit spent on earlier legs)"
        )
    n = len(qa)
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)  # OMPL logs re-seeding as an error; it re-seeds as asked
    try:
        if seed is not None:
            ou.RNG.setSeed(int(seed) + k)
        space = ob.RealVectorStateSpace(n)
        rb = ob.RealVectorBounds(n)
        for j in range(n):
            rb.setLow(j, float(bounds[j, 0]))
            rb.setHigh(j, float(bounds[j, 1]))
        space.setBounds(rb)
        ss = og.SimpleSetup(space)
        si = ss.getSpaceInformation()

        def values(state: Any) -> np.ndarray:
            return np.array([state[j] for j in range(n)])

        def valid(state: Any) -> bool:
            return bool(chk.slack(values(state)) >= extra)

        class Motion(ob.MotionValidator):
            def checkMotion(self, s1: Any, s2: Any) -> bool:
                return bool(chk.segment(values(s1), values(s2), extra / 2))

        ss.setStateValidityChecker(valid)
        motion = Motion(si)
        si.setMotionValidator(motion)
        start, goal = space.allocState(), space.allocState()
        for j in range(n):
            start[j], goal[j] = float(qa[j]), float(qb[j])
        ss.setStartAndGoalStates(start, goal)
        planner = og.RRTConnect(si)
        ss.setPlanner(planner)
        ss.setup()
        psk = og.PathSimplifier(si)
        weight = _time_weights(chk.qd_max)
        t_leg = time.perf_counter()
        # the search's share of the leg's time: the rest simplifies and smooths the path
        search_end = t_leg + _SEARCH_SHARE * remaining
        status = ss.solve(float(_WIDE_SHARE * remaining))
        if not ss.haveExactSolutionPath():
            # a narrow passage: a fresh tree with shorter edges, which prove where a
            # long one grazes the obstacles (OMPL's default range, a fifth of the
            # joint box's diagonal, is ~2.4 rad on a Panda)
            ss.clear()
            planner.setRange(planner.getRange() * _NARROW_RANGE)
            status = ss.solve(float(max(search_end - time.perf_counter(), 1e-3)))
        if not ss.haveExactSolutionPath():
            raise InfeasibleError(
                f"waypoints[{k}] -> waypoints[{k + 1}]: RRT-Connect found no collision-free "
                f"path in {remaining:.3g} s ({status.asString()}; {chk.queries} distance queries)"
            )
        first = time.perf_counter() - t_leg
        best, best_cost = None, math.inf
        for r in range(restarts):
            if r:  # another tree: each restart's solve may take a few times the first one's
                budget = min(3 * first + 0.02, search_end - time.perf_counter())
                if budget <= 0:
                    break
                ss.clear()
                ss.solve(float(budget))
                if not ss.haveExactSolutionPath():
                    continue
            cand = og.PathGeometric(ss.getSolutionPath())
            psk.reduceVertices(cand)
            psk.partialShortcutPath(cand)
            cost = _motion_time(_states(cand, n), weight)
            if cost < best_cost:
                best, best_cost = cand, cost
        left = t_leg + remaining - time.perf_counter()
        psk.simplify(best, float(max(min(simplify_time, _SIMPLIFY_SHARE * left), 1e-3)))
        poly = _states(best, n)
    finally:
        ou.setLogLevel(level)
    poly[0], poly[-1] = qa, qb
    return poly


def _states(path: Any, n: int) -> np.ndarray:
    """(K, n) joint positions of an OMPL ``PathGeometric``'s states."""
    return np.array([[path.getState(i)[j] for j in range(n)] for i in range(path.getStateCount())])


def _time_weights(qd_max: np.ndarray) -> np.ndarray:
    """(n,) s/rad: 1 / velocity limit, joints without one weighted as the slowest."""
    w = np.where(np.isfinite(qd_max), 1.0 / qd_max, 0.0)
    if not np.any(w > 0):
        return np.ones_like(w)
    return np.where(w > 0, w, np.max(w))


def _motion_time(poly: np.ndarray, weight: np.ndarray) -> float:
    """The polyline's time at the velocity limits (s): sum over its segments of the
    slowest joint's time max_j w_j |dq_j|: a lower bound on any timing along it,
    the rank of candidate paths (on the UR5 box queries it orders ``time_optimal``'s
    durations on them but for near ties)."""
    return float(np.sum(np.max(np.abs(np.diff(poly, axis=0)) * weight, axis=1)))


def _smooth(
    robot: Robot,
    chk: _Checker,
    geom: Any,
    obstacles: tuple,
    poly: np.ndarray,
    clearance: float,
    self_clearance: float,
) -> tuple[Any, ClearanceReport]:
    """The JointPath through the polyline: the C2 cubic spline where it is proven clear
    (and within the joint limits), else the pchip one, densified until proven clear."""
    keep = np.concatenate([[True], np.linalg.norm(np.diff(poly, axis=0), axis=1) > 1e-9])
    poly = poly[keep]

    def proven(path: Any) -> ClearanceReport:
        traj = Trajectory(path.pp, robot.joint_names, "path")
        return clearance_check(
            robot, traj, obstacles, clearance, geometry=geom, self_clearance=self_clearance
        )

    if len(poly) > 2:
        try:
            cubic = JointPath(poly, kind="cubic", qlim=robot.qlim)
        except InfeasibleError:  # it overshoots a joint limit
            cubic = None
        if cubic is not None:
            report = proven(cubic)
            if report.ok:
                return cubic, report
    report = None
    for _ in range(_DENSIFY_ROUNDS):
        path = JointPath(poly, kind="pchip")
        report = proven(path)
        if report.ok:
            return path, report
        mids = 0.5 * (poly[:-1] + poly[1:])
        dense = np.empty((2 * len(poly) - 1, poly.shape[1]))
        dense[0::2], dense[1::2] = poly, mids
        poly = dense
    raise InfeasibleError(
        f"the smooth path through the collision-free polyline ({len(poly)} vertices) is not "
        f"proven clear: {report}"
    )
