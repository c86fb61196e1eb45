"""Proven clearance of a whole motion: a distance bound between samples, not only at them.

Sampling a trajectory and measuring distances proves nothing about the times
in between. This check bounds them (conservative advancement, as in Schwarzer,
Saha and Latombe, "Adaptive dynamic collision checking for single and multiple
articulated robots in complex environments", IEEE T-RO 21(3), 2005):

- A point x of link i moves with velocity ``sum_j qd_j (w_j x (x - a_j))`` (a
  revolute joint j, axis w_j through a_j) plus ``qd_j u_j`` (a prismatic
  one), so ``|x(t1) - x(t0)| <= sum_j r_ij V_j``, with ``V_j`` the total
  variation of q_j over [t0, t1] (the integral of |qd_j|; exact: q_j is
  monotone between the roots of qd_j) and ``r_ij`` a bound, over every
  configuration, on the distance of link i's points from axis j:
  ``r_ij = sum_{k=j+1..i} (|p_k| + |q_k|max [k prismatic]) + R_i`` (the
  joint-frame placements ``p_k`` of ``trajdyn.chain``, ``R_i`` the farthest
  point of link i's shapes from joint i's frame origin); ``r_ij = 1`` for a
  prismatic joint.
- Obstacles do not move, so a link-obstacle distance changes by at most
  ``D = sum_{j<=i} r_ij V_j`` over the interval; a pair of links a < b moves
  rigidly under joints 1..a, so their distance changes by at most
  ``sum_{a<j<=b} r_bj V_j``.
- With d0, d1 the distances at the interval's ends, the distance inside is
  at least ``(d0 + d1 - D) / 2`` (both ``d0 - D(t0, t)`` and ``d1 - D(t, t1)``
  bound it and D is additive). An interval whose bound misses the clearance
  is halved until the bound holds or a sample violates it.

A clean report (``ok``) is a proof that every pair kept its clearance at
every time in [0, duration]; coal's distance error bound
(``trajdyn.geometry.DIST_TOL``) is taken off every sample. The minimum is
located too: intervals whose bound is below the smallest sampled distance
less ``tolerance + LOCATE_RTOL * (that distance - clearance)`` are refined, so
the true minimum lies within [``lower_bound``, ``min_distance``], that close
together (to the millimetre near the clearance, within 10 % of the margin
far from it: how far a clear motion stays clear matters less than that it
does).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planners.trajectory import Trajectory
from trajdyn import geometry as _geometry
from trajdyn.chain import chain
from trajdyn.robot import Robot

_INITIAL = 32  # uniform samples added to the breakpoints before refining
LOCATE_RTOL = 0.1  # the minimum's location tolerance grows with its margin


@dataclass(frozen=True)
class ClearanceReport:
    """What ``clearance_check`` proved.

    Obstacles: ``min_distance`` (m) the smallest sampled link-obstacle
    distance, at ``time`` (s) between ``link`` and ``obstacle``;
    ``lower_bound`` (m) a proven bound on it over the whole motion. Self:
    ``self_distance``, ``self_lower_bound``, ``self_time`` and ``self_pair``
    (two link names) likewise (``inf``, ``nan`` and empty when nothing is
    checked). ``ok``: every link-obstacle pair proven at least ``clearance``
    apart and every self pair at least ``self_clearance`` at every time.
    ``violations``: human-readable findings (a sample below its clearance, or
    above it by less than coal's tolerance ``trajdyn.geometry.DIST_TOL``;
    intervals the sample budget left unproven: ``unresolved`` (t0, t1)).
    ``samples``: configurations evaluated.
    """

    ok: bool
    clearance: float
    self_clearance: float
    min_distance: float
    lower_bound: float
    time: float
    link: str
    obstacle: str
    self_distance: float
    self_lower_bound: float
    self_time: float
    self_pair: tuple[str, ...]
    samples: int
    unresolved: tuple[tuple[float, float], ...] = ()
    violations: tuple[str, ...] = field(default=())

    def __str__(self) -> str:
        head = "clearance proven" if self.ok else "clearance NOT proven"
        parts = [f"{head} ({self.samples} samples)"]
        if math.isfinite(self.min_distance):
            parts.append(
                f"obstacles: {self.min_distance * 1e3:.3f} mm ({self.link} - {self.obstacle}, "
                f"t = {self.time:.6g} s; proven >= {self.lower_bound * 1e3:.3f} mm, "
                f"required {self.clearance * 1e3:.3f} mm)"
            )
        if math.isfinite(self.self_distance):
            parts.append(
                f"self: {self.self_distance * 1e3:.3f} mm ({' - '.join(self.self_pair)}, "
                f"t = {self.self_time:.6g} s; proven >= {self.self_lower_bound * 1e3:.3f} mm)"
            )
        return "; ".join(parts + list(self.violations))


def default_geometry(robot: Robot) -> _geometry.RobotGeometry:
    """Capsules along the links (``trajdyn.geometry.capsules``) for a DH robot.

    A robot with URDF links has real collision shapes in its URDF; raises
    ``ValueError`` asking for them rather than guessing.
    """
    if any(link.convention == "urdf" for link in robot.links):
        raise ValueError(
            "geometry: robot has URDF links; give its collision shapes, "
            "geometry=trajdyn.geometry.from_urdf(path, robot)"
        )
    return _geometry.capsules(robot)


def reach(robot: Robot, geometry: _geometry.RobotGeometry, q_abs: Any = None) -> np.ndarray:
    """The bounds ``r_ij`` (m) of the module docstring, (n + 1, n): row i a link (0 the
    base), column j a joint; zero where joint j does not move link i.

    ``q_abs`` (n,): bounds on |q_k| for prismatic joints (default: their
    position limits; required where those are infinite).
    """
    ch = chain(robot)
    n = robot.n
    prismatic = ~np.asarray(ch.revolute, dtype=bool)
    if q_abs is None:
        q_abs = np.max(np.abs(robot.qlim), axis=1)
    q_abs = np.where(prismatic, np.asarray(q_abs, dtype=float), 0.0)
    if not np.all(np.isfinite(q_abs)):
        raise ValueError("q_abs: a prismatic joint needs a finite bound on |q|")
    step = np.linalg.norm(ch.p, axis=1) + q_abs  # |a_k - a_{k-1}| <= |p_k| + |q_k|
    r = np.zeros((n + 1, n))
    for i in range(1, n + 1):
        shapes = geometry.links[i]
        if not shapes:
            continue
        B = ch.B[i - 1]
        origin = -B[:3, :3].T @ B[:3, 3]  # joint frame i's origin in link frame i
        R_i = max(s.reach(origin) for s in shapes)
        for j in range(1, i + 1):
            if prismatic[j - 1]:
                r[i, j - 1] = 1.0
            else:
                r[i, j - 1] = float(np.sum(step[j:i])) + R_i
    return r


class _Variation:
    """Cumulative total variation ``TV_j(t) = int_0^t |qd_j|`` of each joint, exact."""

    def __init__(self, traj: Any) -> None:
        pp = traj.pp
        x = np.asarray(pp.x)
        d1 = traj.derivatives()[0]
        self.pp = pp
        self.crit = []
        self.cum = []
        self.q_abs = np.zeros(traj.n)
        roots = d1.roots(extrapolate=False)
        for j in range(traj.n):
            rj = np.asarray(roots[j], dtype=float)
            rj = rj[np.isfinite(rj)]
            c = np.unique(np.concatenate([x, rj[(rj > x[0]) & (rj < x[-1])]]))
            qc = pp(c)[:, j]
            self.crit.append(c)
            self.cum.append(np.concatenate([[0.0], np.cumsum(np.abs(np.diff(qc)))]))
            self.q_abs[j] = float(np.max(np.abs(qc)))
        self.qc = [pp(c)[:, j] for j, c in enumerate(self.crit)]

    def __call__(self, t: np.ndarray, q: np.ndarray) -> np.ndarray:
        """TV at times ``t`` (M,), given q(t) (M, n): (M, n)."""
        out = np.empty_like(q)
        for j, c in enumerate(self.crit):
            k = np.clip(np.searchsorted(c, t, side="right") - 1, 0, len(c) - 1)
            out[:, j] = self.cum[j][k] + np.abs(q[:, j] - self.qc[j][k])
        return out


def clearance_check(
    robot: Robot,
    trajectory: Any,
    scene: Any = None,
    clearance: float = 0.005,
    *,
    geometry: _geometry.RobotGeometry | None = None,
    self_collision: bool = True,
    self_clearance: float = 0.0,
    tolerance: float = 1e-3,
    max_samples: int = 20_000,
) -> ClearanceReport:
    """Prove that ``trajectory`` keeps ``clearance`` (m) from ``scene`` at every time.

    ``scene``: a ``planners.Scene`` (or a sequence of obstacles, or None for
    self-collision only). ``geometry``: the robot's ``trajdyn.geometry``
    shapes (default: ``default_geometry``). Self pairs (with
    ``self_collision``) must keep ``self_clearance``. The minimum distance is
    located to within ``tolerance`` (m) plus ``LOCATE_RTOL`` times its margin
    over the clearance (see the module docstring); at most ``max_samples``
    configurations are evaluated, and intervals still unproven then are
    reported in ``unresolved`` (``ok`` False). See the module docstring for
    the bound. Raises ``ValueError`` for a negative or non-finite clearance,
    a trajectory of another joint count, or geometry for another robot.
    """
    if not isinstance(trajectory, Trajectory):
        raise ValueError(
            f"trajectory: expected a planners.Trajectory, got {type(trajectory).__name__}"
        )
    if trajectory.n != robot.n:
        raise ValueError(f"trajectory: has {trajectory.n} joints, the robot {robot.n}")
    for name, value in (
        ("clearance", clearance),
        ("self_clearance", self_clearance),
        ("tolerance", tolerance),
    ):
        if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise ValueError(f"{name}: must be a non-negative distance (m), got {value!r}")
    if tolerance <= 0:
        raise ValueError(f"tolerance: must be positive, got {tolerance!r}")
    if not isinstance(max_samples, int) or max_samples < 2:
        raise ValueError(f"max_samples: must be an integer >= 2, got {max_samples!r}")
    obstacles = _obstacles(scene)
    geom = default_geometry(robot) if geometry is None else geometry
    if not isinstance(geom, _geometry.RobotGeometry):
        raise ValueError(f"geometry: expected a RobotGeometry, got {type(geom).__name__}")
    pm = _geometry.pair_model(robot, geom, obstacles, self_collision)
    P = len(pm.labels)
    T = trajectory.duration
    tv = _Variation(trajectory)
    r = reach(robot, geom, np.maximum(tv.q_abs, 0.0))
    W = np.zeros((P, robot.n))
    for p, (a, b) in enumerate(pm.links):
        if b < 0:
            W[p] = r[a]
        else:
            W[p, a:b] = r[b, a:b]  # joints a+1..b (columns a..b-1)
    is_scene = pm.links[:, 1] < 0
    thr = np.where(is_scene, float(clearance), float(self_clearance))

    t = np.unique(np.concatenate([trajectory.breakpoints, np.linspace(0.0, T, _INITIAL + 1)]))
    t = t[(t >= 0) & (t <= T)]
    if len(t) > max_samples:
        raise ValueError(
            f"max_samples: {max_samples} is fewer than the trajectory's {len(t)} breakpoints"
        )
    q = trajectory.sample(t).q
    d = pm.distances(q, points=False)[0]
    V = tv(t, q)
    min_width = 1e-12 * max(1.0, T)
    exhausted = False
    while True:
        lb = _bounds(d, V, W)
        group_best = _group_min(d, is_scene)  # (P,): the best sampled distance of the pair's group
        clear = d - _geometry.DIST_TOL >= thr  # a sample provably clear, coal's error off
        prove = (lb < thr) & clear[:-1] & clear[1:]
        locate = lb < group_best - tolerance - LOCATE_RTOL * np.maximum(group_best - thr, 0.0)
        refine = np.any(prove | locate, axis=1) & (np.diff(t) > min_width)
        k = np.flatnonzero(refine)
        if len(k) == 0:
            break
        room = max_samples - len(t)
        if room <= 0:
            exhausted = True
            break
        if len(k) > room:  # spend what is left on the intervals whose bounds are worst
            worst = np.argsort(np.min(lb[k] - thr, axis=1))[:room]
            k = np.sort(k[worst])
        mid = 0.5 * (t[k] + t[k + 1])
        qm = trajectory.sample(mid).q
        dm = pm.distances(qm, points=False)[0]
        Vm = tv(mid, qm)
        t = np.insert(t, k + 1, mid)
        d = np.insert(d, k + 1, dm, axis=0)
        V = np.insert(V, k + 1, Vm, axis=0)
    return _report(pm, t, d, V, W, thr, is_scene, clearance, self_clearance, exhausted or False)


def _obstacles(scene: Any) -> tuple:
    if scene is None:
        return ()
    obstacles = getattr(scene, "obstacles", scene)
    try:
        obstacles = tuple(obstacles)
    except TypeError:
        raise ValueError(f"scene: expected a planners.Scene, got {type(scene).__name__}") from None
    for k, o in enumerate(obstacles):
        if not isinstance(o, _geometry.Shape):
            raise ValueError(f"scene: obstacle {k} is a {type(o).__name__}, not an Obstacle")
    return obstacles


def _bounds(d: np.ndarray, V: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Proven lower bounds (M - 1, P) on each pair's distance over each interval."""
    if len(d) < 2:
        return np.empty((0, d.shape[1]))
    D = np.diff(V, axis=0) @ W.T
    D = D * (1 + 1e-9) + 1e-12  # round-off in the variation and the reach sums
    lb = 0.5 * (d[:-1] + d[1:] - D)
    return np.minimum(lb, np.minimum(d[:-1], d[1:])) - _geometry.DIST_TOL


def _group_min(d: np.ndarray, is_scene: np.ndarray) -> np.ndarray:
    out = np.empty(d.shape[1])
    for mask in (is_scene, ~is_scene):
        if mask.any():
            out[mask] = d[:, mask].min()
    return out


def _report(
    pm: Any,
    t: np.ndarray,
    d: np.ndarray,
    V: np.ndarray,
    W: np.ndarray,
    thr: np.ndarray,
    is_scene: np.ndarray,
    clearance: float,
    self_clearance: float,
    exhausted: bool,
) -> ClearanceReport:
    lb = _bounds(d, V, W)
    groups = []
    for mask in (is_scene, ~is_scene):
        if not mask.any():
            groups.append((math.inf, math.inf, math.nan, ()))
            continue
        sub = np.where(mask, d, np.inf)
        m, p = np.unravel_index(int(np.argmin(sub)), sub.shape)
        bound = float(np.where(mask, lb, np.inf).min()) if len(lb) else float(d[m, p])
        groups.append((float(d[m, p]), min(bound, float(d[m, p])), float(t[m]), pm.labels[p]))
    violations = []
    below = d - _geometry.DIST_TOL < thr
    for p in np.flatnonzero(below.any(axis=0)):
        m = int(np.argmin(d[:, p]))
        a, b = pm.labels[p]
        what = "obstacle" if is_scene[p] else "link"
        within = "" if d[m, p] < thr[p] else ", not provably above it within coal's tolerance"
        violations.append(
            f"{a} comes within {d[m, p] * 1e3:.4f} mm of {what} {b} at t = {t[m]:.6g} s "
            f"(clearance {thr[p] * 1e3:.3f} mm{within})"
        )
    unproven = np.any((lb < thr) & ~(below[:-1] | below[1:]), axis=1) if len(lb) else []
    unresolved = tuple((float(t[k]), float(t[k + 1])) for k in np.flatnonzero(unproven))
    if unresolved:
        why = "the sample budget ran out" if exhausted else "the bound could not be tightened"
        violations.append(
            f"{len(unresolved)} interval(s) not proven ({why}); first "
            f"[{unresolved[0][0]:.9g}, {unresolved[0][1]:.9g}] s"
        )
    (sd, sb, st, sp), (xd, xb, xt, xp) = groups
    return ClearanceReport(
        ok=not violations,
        clearance=float(clearance),
        self_clearance=float(self_clearance),
        min_distance=sd,
        lower_bound=sb,
        time=st,
        link=sp[0] if sp else "",
        obstacle=sp[1] if sp else "",
        self_distance=xd,
        self_lower_bound=xb,
        self_time=xt,
        self_pair=tuple(xp),
        samples=len(t),
        unresolved=unresolved,
        violations=tuple(violations),
    )
