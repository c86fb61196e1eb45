"""Optimal control of the arm's dynamics with CasADi and IPOPT: minimum time or effort.

``optimal(robot, start, goal, limits, ...)`` plans through optional waypoints,
at rest at both ends (or from and to given velocities), under the velocity,
acceleration, jerk and torque limits and the robot's position limits, with
friction and motor inertia. It reads as five modules:

- ``planners.ocp_transcription``: the NLP. The motion is piecewise polynomial
  (accelerations as controls, or jerks when ``limits.jerk`` is given, with the
  accelerations as states), integrated exactly; the torque is the inverse
  dynamics ``rne`` at sample points, bounded as a path constraint; one stage
  function mapped over the intervals, its exact Hessian, one cached solver per
  robot and layout;
- ``planners.ocp_phases``: one phase per segment between waypoints, each with
  its own duration and intervals (the optimiser moves time between segments;
  the waypoint velocities and accelerations are free), and the bounds;
- ``planners.ocp_warmstart``: the start point, ``time_optimal`` along a spline
  (or ``jerk_limited`` when jerk is limited), feasible already;
- ``planners.ocp_verify``: the dense check on the exact model, the repair of a
  limit crossed between samples (tighten there, re-solve), and the smallest
  uniform slow-down for what is left;
- ``planners.ocp.obstacles``: with a scene, the obstacle and self distances
  as rows of the NLP (balls covering the robot's shapes against the
  obstacles' primitives, a smooth lower bound), proven afterwards by
  ``planners.clearance_check`` on the exact geometry.

The returned trajectory is exactly the NLP's polynomial (``Trajectory`` of
``info["grid"]`` pieces), verified; it is never longer than its warm start:
should the optimised motion come out longer after verification (it has not in
the benchmarks), the warm start's plan is returned under its own method, with
``info["optimal"]`` saying why.

Failures: a waypoint outside the position limits is bad input (``ValueError``);
gravity that the torque limits cannot hold at a rest end raises
``InfeasibleError`` naming the limit; IPOPT proving the NLP infeasible raises ``InfeasibleError``
(with its status); IPOPT stopping otherwise (iteration limit, restoration
failure) raises ``ConvergenceError`` with IPOPT's status. Nothing unconverged
or unverified is returned.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from typing import Any

import casadi as ca
import numpy as np
from scipy.interpolate import PPoly

import trajdyn
from planners.clearance import _obstacles, clearance_check, default_geometry
from planners.errors import ConvergenceError, InfeasibleError
from planners.limits import Limits, joint_label
from planners.ocp import obstacles, phases, transcription, verification, warmstart
from planners.trajectory import Trajectory, exact_rest
from trajdyn.chain import chain

OBJECTIVES = ("time", "effort")
_AUTO_EPS = 0.05  # rad/s (m/s): the Coulomb smoothing of "auto"


_INFEASIBLE = ("Infeasible_Problem_Detected",)
_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def _failure(status: str, objective: str, runs: list) -> Exception:
    if status in _INFEASIBLE:
        return InfeasibleError(
            f"optimal: IPOPT found no solution ({status}); "
            + ("the duration may be too short, or " if objective == "effort" else "")
            + "the limits may admit no motion between these states",
            where=status,
        )
    its = sum(r["iterations"] for r in runs)
    return ConvergenceError(
        f"optimal: IPOPT did not converge ({status}, {its} iterations); the problem may "
        "still be feasible: try another number of intervals, a larger max_iter, "
        "friction_eps for a robot with Coulomb friction, or ipopt_options "
        '(e.g. {"mu_strategy": "monotone"})',
        status=status,
        solves=runs,
    )


def _vector(value: Any, n: int, name: str) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {n} numbers") from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name}: expected a finite array of shape ({n},), got {v.shape}")
    return v


def _friction_eps(robot: Any, friction_eps: Any) -> float | None:
    has = bool(np.any(chain(robot).Tc))
    if isinstance(friction_eps, str):
        if friction_eps != "auto":
            raise ValueError(
                f'friction_eps: expected "auto", a number or None, got {friction_eps!r}'
            )
        return _AUTO_EPS if has else None
    if friction_eps is None:
        return None
    try:
        e = float(friction_eps)
    except (TypeError, ValueError):
        raise ValueError(
            f"friction_eps: expected a positive number, got {friction_eps!r}"
        ) from None
    if not (np.isfinite(e) and e > 0):
        raise ValueError(f"friction_eps: expected a positive number, got {friction_eps!r}")
    return e if has else None


def _check_inputs(
    robot: Any, points: np.ndarray, v0: np.ndarray, v1: np.ndarray, tb: tuple
) -> None:
    """Positions inside the limits (else ValueError); gravity holdable at the rest ends
    (else InfeasibleError)."""
    ql = np.asarray(robot.qlim, dtype=float)
    K = len(points)
    for k, q in enumerate(points):
        name = f"waypoint {k + 1}" + (" (start)" if k == 0 else " (goal)" if k == K - 1 else "")
        bad = np.flatnonzero((q < ql[:, 0]) | (q > ql[:, 1]))
        if bad.size:
            j = int(bad[0])
            raise ValueError(
                f"{name}: {joint_label(j, robot.joint_names)} at {q[j]:.6g} is outside its "
                f"position limits {ql[j].tolist()}"
            )
    for name, q, v in (("start", points[0], v0), ("goal", points[-1], v1)):
        if not np.any(v):
            G = trajdyn.gravload(robot, q)
            over = np.flatnonzero((G > tb[1]) | (G < tb[0]))
            if over.size:
                j = int(over[0])
                raise InfeasibleError(
                    f"{name}: {joint_label(j, robot.joint_names)} needs {G[j]:.6g} N m to hold "
                    f"against gravity; its torque limit is {tb[1][j]:.6g} N m",
                    limit="torque",
                    joint=j,
                    where=name,
                )


def optimal(
    robot: Any,
    waypoints: Any,
    limits: Limits,
    *,
    objective: str = "time",
    intervals: int = 50,
    duration: float | None = None,
    start_velocity: Any = None,
    goal_velocity: Any = None,
    margin: float = 1e-5,
    warm_start: bool = True,
    verify: bool = True,
    repairs: int = 4,
    fallback: bool = True,
    max_iter: int = 1000,
    tol: float = 1e-6,
    verbose: bool = False,
    friction_eps: Any = "auto",
    hessian: str = "auto",
    expand: bool = False,
    ipopt_options: dict | None = None,
    scene: Any = None,
    clearance: float = 0.005,
    geometry: Any = None,
    seed: int | None = 0,
    clearance_rounds: int = 3,
    time_limit: float | None = None,
) -> Trajectory:
    """The minimum-time (or minimum-effort) motion of ``robot`` through ``waypoints``.

    ``waypoints``: (K, n) joint positions, K >= 2: the start, the positions to
    pass in order (each segment with its own free duration, velocities there
    free) and the goal. ``start_velocity``, ``goal_velocity``: (n,), default
    rest. ``limits``: ``planners.Limits`` with a torque limit (required) and
    optional velocity, acceleration and jerk limits (with jerk the motion is
    piecewise cubic with continuous acceleration, else piecewise quadratic).
    ``objective``: ``"time"`` (minimise the duration) or ``"effort"`` (the
    integrated squared torque over the fixed ``duration``, s).
    ``intervals``: in all, spread over the segments by the warm start's
    segment durations (at least 4 each). ``margin``: relative back-off of the
    torque limits at the NLP's samples. ``repairs``: re-solves that tighten
    where the dense check finds a limit exceeded between samples.
    ``fallback``: return the warm start's plan (under its own method) when it
    is shorter than the optimised one (by the discretization: 50 intervals
    place bang-bang switches on nodes only); ``False`` returns the optimised
    one regardless.
    ``friction_eps``: the Coulomb smoothing tanh(qd / eps) inside the NLP
    (``"auto"``: 0.05 rad/s for a robot with Coulomb friction; ``None``: the
    exact sign); the result is always verified on the exact model.
    ``hessian``: ``"auto"`` (IPOPT's quasi-Newton Hessian with the adaptive,
    then the monotone barrier, then the exact Hessian, until one converges),
    ``"exact"`` or ``"limited-memory"``; ``expand``: expand the NLP into SX
    (faster iterations, a set-up of seconds per new layout).
    ``ipopt_options``: extra IPOPT options (override the defaults).
    ``scene`` (a ``planners.Scene``): the motion keeps ``clearance`` (m) from
    its obstacles, proven between samples (``planners.clearance_check`` on the
    robot's ``geometry``, default capsules along its links). The warm start is
    ``collision_free_path`` (with ``seed``) timed by ``time_optimal`` (or
    ``jerk_limited``); the NLP holds a lower bound on every near ball-obstacle
    and self distance (``planners.ocp.obstacles``) at the nodes and midpoints
    where the motion comes near it, above the clearance plus a margin; where
    the proof fails, the rows the solution came near are added (and the margin
    grows), at most ``clearance_rounds`` re-solves, after which the warm start
    is returned (``info["optimal"]`` says why). Minimum time, at rest at both
    ends.
    ``time_limit`` (s, counted from the call): IPOPT is stopped before an
    iteration that would end past it, and no solve starts past it; with a
    scene the warm start is then returned (``info["optimal"]`` says so),
    without one ``ConvergenceError``.

    Returns a ``Trajectory`` (method ``"optimal"``); ``info``: node and
    waypoint times, the objective, IPOPT's status and iterations per solve
    (``solves``), the warm start's method and duration, ``time_scale`` (the
    final slow-down, 1 when the repairs sufficed), the timings and the check.

    Raises ``ValueError`` for bad arguments (a waypoint outside the position
    limits included), ``InfeasibleError`` (a ``ValueError``) when gravity
    exceeds the torque limits at a rest end or IPOPT proves the NLP infeasible,
    and ``planners.ConvergenceError`` (a ``RuntimeError``) when IPOPT stops
    without a verdict.
    """
    t_start = time.perf_counter()
    n = robot.n
    if objective not in OBJECTIVES:
        raise ValueError(f"objective: expected one of {OBJECTIVES}, got {objective!r}")
    if not isinstance(limits, Limits):
        raise ValueError(f"limits: expected planners.Limits, got {type(limits).__name__}")
    limits.check_n(n)
    if limits.tool_given():  # never a limit silently left out
        raise ValueError(
            f"limits: optimal does not enforce tool limits "
            f"({', '.join(limits.tool_given())}); plan with planners.time_optimal or leave them"
        )
    tb = limits.bounds("torque", n)
    if tb is None:
        raise ValueError("limits: optimal needs a torque limit (the torque is what it bounds)")
    N = int(intervals)
    if N < 2:
        raise ValueError(f"intervals: expected at least 2, got {intervals}")
    if objective == "effort":
        if duration is None:
            raise ValueError('duration: required for objective="effort"')
        duration = float(duration)
        if not np.isfinite(duration) or duration <= 0:
            raise ValueError(f"duration: expected a positive number, got {duration}")
    elif duration is not None:
        raise ValueError('duration: only for objective="effort" (minimum time chooses it)')
    if not (0 <= margin < 0.5):
        raise ValueError(f"margin: expected a number in [0, 0.5), got {margin}")
    points = np.asarray(waypoints, dtype=float)
    if points.ndim != 2 or points.shape[0] < 2 or points.shape[1] != n:
        raise ValueError(
            f"waypoints: expected shape (K, {n}) with K >= 2 (start ... goal), got {points.shape}"
        )
    if not np.all(np.isfinite(points)):
        raise ValueError("waypoints: contains NaN or infinite values")
    v0 = np.zeros(n) if start_velocity is None else _vector(start_velocity, n, "start_velocity")
    v1 = np.zeros(n) if goal_velocity is None else _vector(goal_velocity, n, "goal_velocity")
    if np.any(np.linalg.norm(np.diff(points, axis=0), axis=1) <= 1e-12):
        raise ValueError("waypoints: two consecutive points coincide")
    _check_inputs(robot, points, v0, v1, tb)
    eps = _friction_eps(robot, friction_eps)
    jerk = limits.jerk is not None
    order = 3 if jerk else 2
    P = len(points) - 1
    if N < 2 * P:
        raise ValueError(f"intervals: expected at least {2 * P} for {P} segments, got {N}")
    rest = not np.any(v0) and not np.any(v1)
    around = _around(robot, scene, clearance, geometry, seed, objective, rest, warm_start)
    if around is not None and (not isinstance(clearance_rounds, int) or clearance_rounds < 0):
        raise ValueError(f"clearance_rounds: expected an integer >= 0, got {clearance_rounds!r}")

    t_guess = time.perf_counter()
    guess = warmstart.initial_guess(
        robot, points, v0, v1, limits, order, N, objective, duration, eps, warm=warm_start,
        around=around,
    )  # fmt: skip
    t_guess = time.perf_counter() - t_guess

    # order 2 with Coulomb friction: the torque at the rest ends' instants is an NLP row
    # too (the exact verifier counts it without friction there; the stage samples hold
    # only the one-sided limit of the motion)
    coulomb = bool(np.any(chain(robot).Tc))
    layout = transcription.Layout(n, order, guess.intervals, objective, eps, order == 2 and coulomb)
    tref = np.diff(guess.waypoint_times)
    p, sc = phases.scales(layout, limits, guess.state, tref)
    if time_limit is not None and not (
        isinstance(time_limit, int | float) and np.isfinite(time_limit) and time_limit > 0
    ):
        raise ValueError(f"time_limit: expected a positive time (s), got {time_limit!r}")
    deadline = None if time_limit is None else t_start + float(time_limit)
    ipopt = _IpoptOptions(verbose, expand, tol, ipopt_options, deadline, around is not None)
    strategies = _strategies(hessian, int(max_iter))
    base = guess.base
    bounds = functools.partial(
        phases.bounds, layout, robot, limits, points, v0, v1, sc, tref, duration, margin
    )
    t_setup = time.perf_counter()
    rounds = None
    if around is not None:
        rounds = _ClearanceRounds(robot, around, guess, layout, bounds)
        layout, bounds = rounds.layout, rounds.bounds
    transcription.solver(robot, layout, ipopt(layout, *strategies[0]))
    t_setup = time.perf_counter() - t_setup

    t_solve = time.perf_counter()
    x, runs = None, []
    while True:
        try:
            x, traj, more = _solve(
                robot, layout, guess, p, sc, bounds, ipopt, strategies, objective, limits,
                margin, repairs=int(repairs), verify=verify, x0=x, deadline=deadline,
            )  # fmt: skip
        except ConvergenceError as exc:
            if rounds is None or not fallback or base is None:
                raise
            runs += exc.solves or []
            reason = f"{exc}: the warm start (proven clear) is returned"
            return _warm_start_result(base, reason, runs, None)
        runs += more
        traj = _result(robot, layout, traj, x, tref, runs, guess, objective, eps, margin)
        if rest:  # a planned rest is exact: no round-off velocity to switch Coulomb friction on
            traj = Trajectory(exact_rest(traj.pp), traj.joint_names, traj.method, traj.info)
        if verify:
            t0 = time.perf_counter()
            if rest:
                traj, report = verification.slow_down(robot, traj, limits)
            else:
                report = verification.verify(robot, traj, limits)
            traj.info["verify_s"] = time.perf_counter() - t0
            if not report.ok:
                failed = (
                    f"optimal: the solution still exceeds a limit after {repairs} repairs and "
                    f"the slow-down: {report.worst()}"
                )
                if not (fallback and objective == "time" and base is not None):
                    raise ConvergenceError(
                        failed + "; try more intervals", status="verification", solves=runs
                    )
                return _warm_start_result(base, failed + ": the warm start is returned", runs, None)
            traj.info["check"] = report.summary()["utilisation"]
        if rounds is None:
            break
        proof = rounds.prove(traj)
        if proof.ok:
            traj.info["clearance"] = rounds.info(proof)
            break
        more_rows = rounds.guard(traj)
        if more_rows is not None:  # rows not held came near: hold them, same margin
            layout, bounds = more_rows
            ipopt.cap = None
            x = None  # from the warm start, which every row admits (the solution may not)
            continue
        if rounds.done >= clearance_rounds:
            reason = (
                f"the optimised motion does not keep its clearance after {rounds.done} "
                f"re-solves ({proof}): the warm start is returned"
            )
            return _warm_start_result(base, reason, runs, None)
        layout, bounds = rounds.tighten(traj, proof)
        ipopt.cap = None  # a new NLP and solver: capped at what is left now
    t_solve = time.perf_counter() - t_solve
    traj.info["timings"] = {
        "warm_start_s": t_guess,
        "setup_s": t_setup,
        "solve_s": t_solve,
        "total_s": time.perf_counter() - t_start,
    }
    if fallback and objective == "time" and base is not None and traj.duration > base.duration:
        # never longer than the plan we had: return that one, under its own name
        reason = (
            f"the optimised motion took {traj.duration:.6g} s after verification, longer than "
            f"this warm start's {base.duration:.6g} s: the warm start is returned"
        )
        return _warm_start_result(base, reason, runs, traj)
    return traj


def _around(
    robot: Any,
    scene: Any,
    clearance: float,
    geometry: Any,
    seed: Any,
    objective: str,
    rest: bool,
    warm: bool,
) -> warmstart.Around | None:
    """The scene to plan around, checked (None without one)."""
    if scene is None:
        return None
    if not isinstance(clearance, int | float) or not np.isfinite(clearance) or clearance < 0:
        raise ValueError(f"clearance: must be a non-negative distance (m), got {clearance!r}")
    if objective != "time" or not rest or not warm:
        raise ValueError(
            "scene: optimal plans around obstacles for minimum time, at rest at both ends, "
            "warm-started (objective='time', no end velocities, warm_start=True)"
        )
    geom = default_geometry(robot) if geometry is None else geometry
    return warmstart.Around(_obstacles(scene), float(clearance), geom, seed)


class _ClearanceRounds:
    """The obstacle rows of the NLP and the rounds that tighten them.

    The rows hold each near ball-obstacle lower bound (``planners.ocp.obstacles``)
    at least ``clearance + margin`` (``MARGIN``, doubled each proof round; a self
    pair's at least ``margin``) at the nodes and midpoints, or where the warm start
    itself is closer (the ball cover is conservative by up to ``obstacles.EXCESS``),
    at least the warm start's value there. A row is held at the samples where the
    motion (the warm start's first) comes within ``REACH`` of it (a self pair
    ``SELF_REACH``: most rows, a UR5's wrists stay within centimetres of its
    forearm) within ``OBSTACLE_WINDOW`` intervals of the sample (a self pair
    within ``WINDOW``: a solution moves along its motion more than its self pairs
    change). Where a link's balls are not held against an obstacle, the ball
    containing them (``obstacles.cover``'s hull, a lower bound on all of them) is
    held at every other node where the warm start brings it within ``HULL_REACH``
    (a solution moves a link farther than ``REACH``: it would pass through an
    obstacle none of whose rows is held). Where the proof fails, the guard looks
    at every row along the solution (each sample's window, densely): the rows not
    held that came within ``GUARD`` of the bound they would be held to are held
    wherever that solution comes within reach of them, and the NLP is solved again
    from the warm start (which every row admits) at the same margin, at most
    ``GUARD_ROUNDS`` times; otherwise the margin doubles and the rows near the
    solution are added (a proof round).
    """

    REACH = 0.1  # m: ball-obstacle pairs this near along a motion are held
    SELF_REACH = 0.03  # m: the same for the self pairs (held to their margin only)
    WINDOW = 2.0  # intervals: how far in time around a sample the motion is searched
    OBSTACLE_WINDOW = 6.0  # the same for the ball-obstacle rows (a solution moves along it)
    GUARD = 0.01  # m: what an unheld row keeps above its bound along a solution
    GUARD_ROUNDS = 2
    HULL_REACH = 0.3  # m: link hulls this near an obstacle are held at every other node
    MARGIN = 0.003  # m: above the clearance, for the motion between samples

    def __init__(
        self,
        robot: Any,
        around: warmstart.Around,
        guess: warmstart.Guess,
        layout: transcription.Layout,
        bounds: Any,
    ) -> None:
        self.robot, self.around, self.guess = robot, around, guess
        self.balls = obstacles.cover(around.geometry)
        self.margin = self.MARGIN
        self.done = 0
        self.guarded = 0
        self._plain_layout, self._plain_bounds = layout, bounds
        n_obs = len(self.balls.moving) * len(around.obstacles)
        n_self = len(self.balls.pairs)
        R = n_obs + n_self + len(self.balls.hull_link) * len(around.obstacles)
        self._is_self = (np.arange(R) >= n_obs) & (np.arange(R) < n_obs + n_self)
        self._is_hull = np.arange(R) >= n_obs + n_self
        self._reach = np.where(self._is_self, self.SELF_REACH, self.REACH)
        t = np.asarray(guess.state["t"], dtype=float)
        W = self._windowed(guess.base, t)
        self.near = (W < self._reach) & ~self._is_hull
        # the link hulls: at every other node where the warm start keeps one between
        # GUARD above its bound and HULL_REACH (where its balls' own rows may be unheld)
        Wn = W[: len(t)]
        hull = (Wn >= self._need() + self.GUARD) & (Wn < self.HULL_REACH)
        hull[1::2] = False
        self.near[: len(t)] |= hull & self._is_hull
        self._set_rows()

    def _need(self) -> np.ndarray:
        """(R,) what each row is held to (m): the clearance (a self pair none) + margin."""
        return np.where(self._is_self, 0.0, self.around.clearance) + self.margin

    def _windowed(self, traj: Trajectory, t: np.ndarray, count: int = 400) -> np.ndarray:
        """(S, R): every row's least distance along ``traj`` around each sample (nodes
        ``t``, then midpoints): within ``WINDOW`` intervals of it for a self pair,
        ``OBSTACLE_WINDOW`` for a ball-obstacle row; densely and at the samples."""
        ts = np.concatenate([t, 0.5 * (t[:-1] + t[1:])])
        td = np.union1d(np.linspace(0.0, traj.duration, count), ts)
        D = obstacles.distances(self.robot, self.balls, self.around.obstacles, traj.sample(td).q)
        h = float(np.max(np.diff(t)))
        out = obstacles.window_min(td, D, ts, self.WINDOW * h)
        obs = ~self._is_self
        out[:, obs] = obstacles.window_min(td, D[:, obs], ts, self.OBSTACLE_WINDOW * h)
        return out

    def _nodes(self, traj: Trajectory) -> np.ndarray:
        """A solution's K + 1 node times (its breakpoints, less ``exact_rest``'s hold)."""
        return np.asarray(traj.pp.x, dtype=float)[: len(self.guess.state["t"])]

    def _set_rows(self) -> None:
        self.rows = obstacles.select_at(self.robot, self.balls, self.around.obstacles, self.near)
        self.layout = dataclasses.replace(self._plain_layout, clearance=self.rows)

    def _samples(self) -> np.ndarray:
        """The warm start at the rows' sample times: nodes, then midpoints."""
        t = np.asarray(self.guess.state["t"], dtype=float)
        ts = np.concatenate([t, 0.5 * (t[:-1] + t[1:])])
        return self.guess.base.sample(ts).q

    def bounds(self, tight: Any) -> dict:
        b = self._plain_bounds(tight)
        if not len(self.rows):
            return b
        q = self._samples()
        held = self.rows.entries(len(q))
        warm = np.asarray(self.rows.function.map(len(q))(q.T)).T.reshape(-1)[held]
        need = np.tile(self._need()[self.rows.index], len(q))[held]
        lo = np.minimum(need, warm - 1e-6)
        b["lbg"] = np.concatenate([b["lbg"], lo])
        b["ubg"] = np.concatenate([b["ubg"], np.full(lo.size, np.inf)])
        return b

    def guard(self, traj: Trajectory) -> tuple[transcription.Layout, Any] | None:
        """The next layout and bounds when a row not held comes within ``GUARD`` of its
        bound along ``traj``, else None."""
        if self.guarded >= self.GUARD_ROUNDS:
            return None
        W = self._windowed(traj, self._nodes(traj))
        came = np.any(~self.near & (W < self._need() + self.GUARD), axis=0) & ~self._is_hull
        if not np.any(came):
            return None
        self.guarded += 1
        # those rows, wherever this solution comes within reach of them
        self.near[:, came] |= W[:, came] < self._reach[came]
        self._set_rows()
        return self.layout, self.bounds

    def prove(self, traj: Trajectory) -> Any:
        a = self.around
        return clearance_check(self.robot, traj, a.obstacles, a.clearance, geometry=a.geometry)

    def tighten(self, traj: Trajectory, proof: Any) -> tuple[transcription.Layout, Any]:
        """The next round's layout and bounds: a doubled margin, the new near pairs."""
        self.done += 1
        self.margin *= 2.0
        self.near |= (self._windowed(traj, self._nodes(traj)) < self._reach) & ~self._is_hull
        self._set_rows()
        return self.layout, self.bounds

    def info(self, proof: Any) -> dict:
        return {
            "ok": bool(proof.ok),
            "clearance": self.around.clearance,
            "min_distance": proof.min_distance,
            "lower_bound": proof.lower_bound,
            "time": proof.time,
            "link": proof.link,
            "obstacle": proof.obstacle,
            "rows": len(self.rows),
            "margin": self.margin,
            "rounds": self.done,
            "guard_rounds": self.guarded,
            "held": int(self.near.sum()),
        }


class _Stopwatch(ca.Callback):
    """IPOPT's iteration callback that stops it (``User_Requested_Stop``) when the next
    iteration, as long as the slowest of the last three, would end past ``deadline``
    (``time.perf_counter``): IPOPT reads its own wall-time limit only after an
    iteration. One per NLP size (``stopwatch``), armed before each solve."""

    def __init__(self, nx: int, ng: int) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng = nx, ng
        self.deadline = math.inf
        self.last = 0.0
        self.steps: list[float] = []
        self.stopped = False
        self.construct(f"stopwatch_{nx}_{ng}", {})

    def arm(self, deadline: float | None) -> None:
        self.deadline = math.inf if deadline is None else deadline
        self.last = time.perf_counter()
        self.steps = []
        self.stopped = False

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg: Any) -> list:
        now = time.perf_counter()
        self.steps = [*self.steps[-2:], now - self.last]
        self.last = now
        self.stopped = now + max(self.steps) > self.deadline
        return [1 if self.stopped else 0]


_STOPWATCHES: dict = {}


def stopwatch(layout: transcription.Layout) -> _Stopwatch:
    """The ``_Stopwatch`` of ``layout``'s NLP size (kept: cached solvers hold it)."""
    key = (layout.nx, transcription.constraint_count(layout))
    if key not in _STOPWATCHES:
        if len(_STOPWATCHES) >= 64:
            # the solvers built with the evicted one hold it: forget them with it
            _STOPWATCHES.pop(next(iter(_STOPWATCHES)))
            transcription.clear_solvers()
        _STOPWATCHES[key] = _Stopwatch(*key)
    return _STOPWATCHES[key]


class _IpoptOptions:
    """IPOPT's options for one strategy (Hessian, barrier strategy, iteration cap), a
    repair warm-started from the last solution and its multipliers; the user's
    options override."""

    def __init__(
        self,
        verbose: bool,
        expand: bool,
        tol: float,
        user: dict | None,
        deadline: float | None = None,
        scene: bool = False,
    ) -> None:
        self.base = {
            "print_time": bool(verbose),
            "ipopt.print_level": 5 if verbose else 0,
            "ipopt.sb": "yes",
            "expand": bool(expand),
            "ipopt.tol": float(tol),
            "ipopt.constr_viol_tol": 1e-8,
            "ipopt.acceptable_tol": 1e-4,
            "ipopt.acceptable_iter": 5,
            "ipopt.acceptable_constr_viol_tol": 1e-7,
            "ipopt.bound_relax_factor": 0.0,
        }
        if scene:
            # minimum time around obstacles: a duration that no longer changes (relative
            # 1e-4 per iteration, five in a row) at a feasible point is accepted; the
            # quasi-Newton Hessian stalls there well above tol
            self.base.update(
                {"ipopt.acceptable_tol": 1e-2, "ipopt.acceptable_obj_change_tol": 1e-4}
            )
        self.deadline = deadline
        self.cap: float | None = None
        self.user = {
            f"ipopt.{k}" if not k.startswith("ipopt.") else k: v for k, v in (user or {}).items()
        }

    def __call__(
        self, layout: transcription.Layout, hess: str, mu: str, iters: int, warm: bool = False
    ) -> dict:
        o = {
            **self.base,
            "ipopt.hessian_approximation": hess,
            "ipopt.mu_strategy": mu,
            "ipopt.max_iter": int(iters),
        }
        if self.deadline is not None:
            o["iteration_callback"] = stopwatch(layout)
            # what is left at the first solver's set-up, in steps of 0.25 s: one value
            # per call, so every solve shares that solver (a build costs ~1 s with a scene)
            if self.cap is None:
                left = max(self.deadline - time.perf_counter(), 0.05)
                self.cap = math.ceil(left * 4.0) / 4.0
            o["ipopt.max_wall_time"] = self.cap
        if warm:
            o.update(
                {
                    "ipopt.warm_start_init_point": "yes",
                    "ipopt.warm_start_bound_push": 1e-9,
                    "ipopt.warm_start_slack_bound_push": 1e-9,
                    "ipopt.warm_start_mult_bound_push": 1e-9,
                    "ipopt.mu_init": 1e-6,
                }
            )
        return {**o, **self.user}


def _solve(
    robot: Any,
    layout: transcription.Layout,
    guess: warmstart.Guess,
    p: np.ndarray,
    sc: dict,
    bounds: Any,
    ipopt: _IpoptOptions,
    strategies: list,
    objective: str,
    limits: Limits,
    margin: float,
    *,
    repairs: int,
    verify: bool,
    x0: np.ndarray | None = None,
    deadline: float | None = None,
) -> tuple[np.ndarray, Trajectory, list[dict]]:
    """The NLP solved from the warm start, then re-solved (warm) where the dense check
    finds a limit exceeded between samples (``verification.repair`` tightens there),
    at most ``repairs`` times. Each solve tries the strategies in turn until one
    converges (a repair first warm-started). ``x0``: the start (default the warm
    start's nodes). Returns the solution vector, its trajectory and one record per
    IPOPT run."""
    order, P = layout.order, layout.P
    if x0 is None:
        g = guess.state
        Z0 = [g["q"].T, (g["qd"] / sc["vsc"]).T]
        if order == 3:
            Z0.append((g["qdd"] / sc["asc"]).T)
        x0 = transcription.pack(np.vstack(Z0), (g["u"] / sc["csc"]).T, np.ones(P))
    tight = phases.Tightening(layout)
    runs: list[dict] = []
    lam: dict = {}
    for attempt in range(repairs + 1):
        bnd = bounds(tight)
        x0 = np.clip(x0, bnd["lbx"], bnd["ubx"])
        tries = ([(*strategies[0], True)] if attempt else []) + [(*c, False) for c in strategies]
        for hess, mu, iters, warm in tries:
            if deadline is not None and time.perf_counter() > deadline:
                raise ConvergenceError(
                    f"optimal: the time limit ran out after {len(runs)} IPOPT runs",
                    status="time_limit",
                    solves=runs,
                )
            solver = transcription.solver(
                robot, layout, ipopt(layout, hess, mu, iters, warm)
            ).solver
            if deadline is not None:
                stopwatch(layout).arm(deadline)
            sol = solver(x0=x0, p=p, **bnd, **(lam if warm else {}))
            st = solver.stats()
            status = st.get("return_status", "")
            runs.append(
                {
                    "status": status,
                    "iterations": int(st.get("iter_count", -1)),
                    "repair": attempt,
                    "hessian": hess,
                    "mu_strategy": mu,
                }
            )
            if status in _OK or status in _INFEASIBLE:
                break
            if status == "User_Requested_Stop":  # the stopwatch: no time for another iteration
                raise ConvergenceError(
                    f"optimal: the time limit ran out after {len(runs)} IPOPT runs",
                    status="time_limit",
                    solves=runs,
                )
        if status not in _OK:
            raise _failure(status, objective, runs)
        x0 = np.asarray(sol["x"]).reshape(-1)
        lam = {"lam_x0": sol["lam_x"], "lam_g0": sol["lam_g"]}
        traj = _trajectory(robot, layout, x0, p, sc)
        if not verify:
            break
        peaks = verification.interval_peaks(robot, traj, limits)
        if not verification.repair(tight, peaks, margin) or attempt == repairs:
            break
    return x0, traj, runs


def _result(
    robot: Any,
    layout: transcription.Layout,
    traj: Trajectory,
    x: np.ndarray,
    tref: np.ndarray,
    runs: list[dict],
    guess: warmstart.Guess,
    objective: str,
    eps: float | None,
    margin: float,
) -> Trajectory:
    """The ``"optimal"`` trajectory with its ``info`` (module docstring)."""
    _, _, S = transcription.unpack(layout, x)
    T_ph = S * tref
    base = guess.base
    info = {
        "grid": layout.K,
        "order": layout.order,
        "objective": objective,
        "status": runs[-1]["status"],
        "iterations": sum(r["iterations"] for r in runs),
        "solves": runs,
        "intervals": list(layout.intervals),
        "segment_durations": T_ph.tolist(),
        "node_times": np.asarray(traj.pp.x).tolist(),
        "waypoint_times": np.concatenate([[0.0], np.cumsum(T_ph)]).tolist(),
        "warm_start_method": base.method if base is not None else "straight line",
        "warm_start_duration": base.duration if base is not None else None,
        "friction_eps": eps,
        "margin": margin,
        "time_scale": 1.0,
    }
    if guess.error:
        info["warm_start_error"] = guess.error
    # minimum time: the duration (s); effort: the integrated squared torque (N^2 m^2 s)
    info["objective_value"] = traj.duration if objective == "time" else _effort(robot, traj)
    return Trajectory(traj.pp, tuple(robot.joint_names), "optimal", info)


def _warm_start_result(
    base: Trajectory, reason: str, runs: list, traj: Trajectory | None
) -> Trajectory:
    """The warm start's plan (verified by its own planner), saying why in ``info["optimal"]``."""
    info = dict(base.info)
    info["optimal"] = {"reason": reason, "solves": runs}
    if traj is not None:
        info["optimal"].update(duration=traj.duration, timings=traj.info["timings"])
    return Trajectory(base.pp, base.joint_names, base.method, info)


# IPOPT set-ups tried in turn (Hessian, barrier strategy, iteration cap): the
# quasi-Newton Hessian is the fastest on the 6-joint arms (a few ms per
# iteration; the exact Hessian, assembled from stage blocks for minimum time
# (``planners.ocp.hessian``), needs fewer iterations but costs as much again in
# IPOPT's factorisation), the adaptive barrier the fewest iterations there; the
# monotone barrier and then the exact Hessian converge where it stalls (the
# planar 2R arm, for one)
_STRATEGIES = (("limited-memory", "adaptive", 150), ("limited-memory", "monotone", 500))


def _strategies(hessian: str, max_iter: int) -> list[tuple[str, str, int]]:
    if hessian == "auto":
        out = [(h, mu, min(cap, max_iter)) for h, mu, cap in _STRATEGIES]
        return [*out, ("exact", "monotone", max_iter)]
    if hessian not in ("exact", "limited-memory"):
        raise ValueError(f'hessian: expected "auto", "exact" or "limited-memory", got {hessian!r}')
    return [(hessian, "adaptive", max_iter)]


def _trajectory(
    robot: Any, layout: transcription.Layout, x: np.ndarray, p: np.ndarray, sc: dict
) -> Trajectory:
    """The NLP's piecewise polynomial: per interval the Taylor polynomial of its node state."""
    n, order = layout.n, layout.order
    Z, U, S = transcription.unpack(layout, x)
    tref = p[: layout.P]
    h = np.repeat(S * tref / np.asarray(layout.intervals), layout.intervals)
    t = np.concatenate([[0.0], np.cumsum(h)])
    q = Z[:n, :-1].T
    qd = (Z[n : 2 * n, :-1] * sc["vsc"][:, None]).T
    u = (U * sc["csc"][:, None]).T
    if order == 2:
        c = np.stack([u / 2, qd, q])
    else:
        a = (Z[2 * n :, :-1] * sc["asc"][:, None]).T
        c = np.stack([u / 6, a / 2, qd, q])
    return Trajectory(PPoly(c, t), tuple(robot.joint_names), "optimal")


def _effort(robot: Any, traj: Trajectory, samples: int = 2001) -> float:
    """The integrated squared torque (N^2 m^2 s), trapezoidal over ``samples`` times."""
    t = np.linspace(0.0, traj.duration, samples)
    tau = traj.torques(robot, t)
    return float(np.trapezoid(np.sum(tau**2, axis=1), t))
