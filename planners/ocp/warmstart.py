"""The optimal-control planner's warm start: the best feasible plan we already have.

Through the start, the waypoints and the goal (at rest at both ends):

- without a jerk limit, ``time_optimal`` (TOPP-RA) along a cubic spline
  (pchip where the cubic leaves the position limits) under the velocity,
  acceleration and torque limits;
- with a jerk limit, ``jerk_limited`` (ruckig segments, torque-scaled).

Both are verified densely by their planners, so the NLP starts from a
feasible motion; its waypoint times set the phase durations and, sampled at
the phase nodes, its positions, velocities and accelerations the node states
(the control of an interval is the change of the next lower derivative over
it: (qd_{k+1} - qd_k) / h or (qdd_{k+1} - qdd_k) / h, which the mean value
theorem keeps within the limits of the sampled motion). The result is never
returned longer than this plan (``planners.optimal``).

With a scene (``Around``), the path is ``collision_free_path``'s (OMPL's
RRT-Connect, simplified and proven clear) through the waypoints, timed by
``time_optimal`` (or, with jerk, ``jerk_limited`` through its vertices), the
clearance proven by those planners; the waypoint times are those of the given
waypoints among the path's vertices (the vertices between them are the NLP's
to move).

Where the ends are not at rest (or no plan exists), the guess is the straight
line at constant velocity over ``duration`` (1 s for minimum time), which
IPOPT has to make feasible itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from planners.errors import InfeasibleError
from planners.interpolation import jerk_limited
from planners.limits import Limits
from planners.ocp import phases, transcription
from planners.path import JointPath
from planners.pathfinding import collision_free_path
from planners.topp.planner import time_optimal
from planners.trajectory import Trajectory


@dataclass(frozen=True)
class Around:
    """A scene to plan around: its ``obstacles``, the ``clearance`` (m), the robot's
    ``geometry`` and OMPL's ``seed``."""

    obstacles: tuple
    clearance: float
    geometry: Any
    seed: int | None


def _given(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """The indices of ``points`` (P + 1, n) among ``vertices`` (V, n), in order."""
    idx, start = [], 0
    for p in points:
        k = start + int(np.argmin(np.linalg.norm(vertices[start:] - p, axis=1)))
        idx.append(k)
        start = k
    return np.array(idx)


def plan(
    robot: Any, points: np.ndarray, limits: Limits, jerk: bool, around: Around | None = None
) -> tuple[Trajectory, np.ndarray]:
    """The warm-start trajectory through ``points`` (P + 1, n) and its waypoint times (P + 1,).

    Raises ``InfeasibleError`` when neither planner finds a motion.
    """
    idx = None
    if around is not None:
        found = collision_free_path(
            robot,
            points,
            around.obstacles,
            geometry=around.geometry,
            clearance=around.clearance,
            seed=around.seed,
        )
        idx = _given(points, found.waypoints)
    if jerk:
        if around is None:
            tr = jerk_limited(robot, points, limits)
        else:
            tr = jerk_limited(
                robot,
                found.waypoints,
                limits,
                scene=around.obstacles,
                clearance=around.clearance,
                geometry=around.geometry,
            )
        seg = np.asarray(tr.info["segment_durations"], dtype=float)
        times = np.concatenate([[0.0], np.cumsum(seg)])
        times[-1] = tr.duration
        return tr, times if idx is None else times[idx]

    kin = Limits(velocity=limits.velocity, acceleration=limits.acceleration, torque=limits.torque)
    ql = np.asarray(robot.qlim, dtype=float)
    qlim = ql if np.all(np.isfinite(ql)) else None
    if around is not None:
        path = found.path
        tr = time_optimal(
            robot,
            path,
            kin,
            gridpoints=100,
            scene=around.obstacles,
            clearance=around.clearance,
            geometry=around.geometry,
        )
    kinds = ("cubic", "pchip") if around is None else ()
    for kind in kinds:
        try:
            path = JointPath(points, kind=kind, qlim=qlim)
            tr = time_optimal(robot, path, kin, gridpoints=100)
            break
        except InfeasibleError:
            if kind == kinds[-1]:
                raise
    # the waypoints are the path's breakpoints, which the grid contains; the
    # trajectory has one piece per grid interval
    gp = np.asarray(tr.info["gridpoints"], dtype=float)
    s = np.asarray(path.ss_waypoints, dtype=float)
    if idx is not None:
        s = s[idx]
    at = np.clip(np.searchsorted(gp, s - 1e-12), 0, gp.size - 1)
    times = np.asarray(tr.pp.x, dtype=float)[at]
    times[0], times[-1] = 0.0, tr.duration
    return tr, times


def node_times(intervals: tuple[int, ...], times: np.ndarray) -> np.ndarray:
    """The node times (K + 1,) of phases with ``intervals`` between waypoint ``times``."""
    out = [np.array([times[0]])]
    for p, N in enumerate(intervals):
        out.append(np.linspace(times[p], times[p + 1], N + 1)[1:])
    return np.concatenate(out)


def sample(tr: Trajectory, t: np.ndarray, order: int) -> dict:
    """Node states and interval controls of ``tr`` at node times ``t`` (K + 1,).

    Returns q, qd, qdd (K + 1, n) and u (K, n): the mean acceleration (order 2)
    or jerk (order 3) over each interval.
    """
    # one-sided samples: each node from the piece that starts there, the last from its end
    smp = tr.sample(t)
    q, qd, qdd = smp.q.copy(), smp.qd.copy(), smp.qdd.copy()
    h = np.diff(t)[:, None]
    if order == 2:
        u = np.diff(qd, axis=0) / h
    else:
        u = np.diff(qdd, axis=0) / h
    return {"q": q, "qd": qd, "qdd": qdd, "u": u, "t": t}


def straight(
    q0: np.ndarray, q1: np.ndarray, v0: np.ndarray, v1: np.ndarray, T: float, K: int
) -> dict:
    """A guess without a plan: positions on the straight line, a cubic in time that
    meets the end velocities, sampled at K + 1 equally spaced nodes."""
    t = np.linspace(0.0, T, K + 1)
    s = t / T
    # cubic Hermite q(t) with q(0) = q0, q(T) = q1, qd(0) = v0, qd(T) = v1
    h00, h10, h01, h11 = (
        2 * s**3 - 3 * s**2 + 1,
        s**3 - 2 * s**2 + s,
        -2 * s**3 + 3 * s**2,
        s**3 - s**2,
    )
    q = h00[:, None] * q0 + h10[:, None] * T * v0 + h01[:, None] * q1 + h11[:, None] * T * v1
    dh00, dh10, dh01, dh11 = (
        6 * s**2 - 6 * s,
        3 * s**2 - 4 * s + 1,
        -6 * s**2 + 6 * s,
        3 * s**2 - 2 * s,
    )
    qd = (dh00[:, None] * q0 + dh01[:, None] * q1) / T + dh10[:, None] * v0 + dh11[:, None] * v1
    dd00, dd10, dd01, dd11 = 12 * s - 6, 6 * s - 4, -12 * s + 6, 6 * s - 2
    qdd = (dd00[:, None] * q0 + dd01[:, None] * q1) / T**2 + (
        dd10[:, None] * v0 + dd11[:, None] * v1
    ) / T
    return {"q": q, "qd": qd, "qdd": qdd, "t": t}


class Guess(NamedTuple):
    """The NLP's starting point: ``state`` (node times ``t``, ``q``, ``qd``, ``qdd``,
    controls ``u``), the ``intervals`` per segment, the ``waypoint_times`` (P + 1,),
    the warm-start plan ``base`` (None for the straight line) and why it failed
    (``error``)."""

    state: dict
    intervals: tuple[int, ...]
    waypoint_times: np.ndarray
    base: Trajectory | None
    error: str | None


def initial_guess(
    robot: Any,
    points: np.ndarray,
    v0: np.ndarray,
    v1: np.ndarray,
    limits: Limits,
    order: int,
    intervals: int,
    objective: str,
    duration: float | None,
    eps: float | None,
    *,
    warm: bool = True,
    around: Around | None = None,
) -> Guess:
    """The starting point through ``points`` (P + 1, n): the warm-start plan (``plan``)
    sampled at the nodes where one exists (rest to rest, ``warm``), else the straight
    line (with the waypoints at evenly spread segment ends); ``intervals`` in all
    are allocated by the segments' durations (at least 4 each)."""
    n, P = points.shape[1], len(points) - 1
    rest = not np.any(v0) and not np.any(v1)
    base, error = None, None
    if warm and rest:
        try:
            base, tw = plan(robot, points, limits, order == 3, around)
        except InfeasibleError as exc:
            if around is not None:  # no motion around the scene to start from
                raise
            error = str(exc)
    if base is not None:
        ivs = phases.allocate(np.diff(tw), intervals, minimum=max(2, min(4, intervals // P)))
        Tg = base.duration
        src = base if objective == "time" else base.scaled(duration / Tg)
        tw_use = tw if objective == "time" else tw * duration / Tg
        state = sample(src, node_times(ivs, tw_use), order)
        return Guess(state, ivs, tw_use, base, error)
    if P > 1 and not rest:
        raise ValueError("waypoints with moving ends: give start and goal at rest")
    Tg = duration if duration is not None else 1.0
    ivs = phases.allocate(np.ones(P), intervals)
    state = straight(points[0], points[-1], v0, v1, Tg, int(sum(ivs)))
    if P > 1:  # a straight guess through the waypoints would need times: spread evenly
        offsets = transcription.Layout(n, order, ivs, objective, eps).node_offsets()
        state["q"][offsets] = points
    tn = state["t"]
    state["u"] = np.diff(state["qd" if order == 2 else "qdd"], axis=0) / np.diff(tn)[:, None]
    return Guess(state, ivs, tn[np.concatenate([[0], np.cumsum(ivs)])], None, error)
