"""Jerk-limited motion through waypoints: ruckig state-to-state segments, joined here.

ruckig's free version plans from one state to the next; its intermediate
waypoints belong to a cloud service, which this project never calls. So the
velocities and accelerations at the interior waypoints are chosen here:

1. A time-optimal profile (``time_optimal``: TOPP-RA with the velocity,
   acceleration and, with a robot, torque limits) along a spline through the
   same waypoints gives each interior waypoint a velocity along the path,
   ``v_k = p'(s_k) sd(s_k)``, and an acceleration.
2. Each waypoint's state is then scaled, ``(alpha_k v_k, alpha_k^2 a_k)`` for
   alpha_k in a small set, by coordinate descent on the total duration (each
   waypoint changes only its two segments, so a sweep costs a few ruckig calls
   per waypoint); a candidate whose segment ruckig rejects, or whose exact
   position extremes (ruckig's ``position_extrema``) leave the joint limits, is
   skipped (the free ruckig accepts ``min/max_position`` but does not enforce
   them). Each state is made jointly stoppable first: with jerk j a joint's
   velocity still changes by a^2 / (2 j) before its acceleration reaches zero,
   so a^2 <= 2 j min(vmax - v, v - vmin) (otherwise ruckig overshoots: from
   v = 0.95 vmax with a = 0.8 amax pushing up it reaches 1.27 vmax).
3. Segments are planned state to state by ruckig (time-synchronised) and
   joined into one piecewise cubic; each segment is built from ruckig's own
   jerk phases and corrected by a quintic of the size of ruckig's end tolerance
   (~1e-8) so every waypoint, and the velocity and acceleration there, are hit
   to round-off.

With ``robot`` and torque limits, each segment k has a scale lambda_k on its
kinematic limits: acceleration x lambda, jerk x lambda^1.5 (as a time dilation
would scale them), velocity x min(1, sqrt(4 lambda)) (the torque is mostly
inertial, so speed is kept until the accelerations are down to a quarter);
the waypoint states are scaled by the smaller lambda of their two segments
likewise. Every
segment's torque is re-sampled densely (``trajdyn.rne``) and a segment that
exceeds a torque limit gets lambda_k multiplied by the factor that, for a
dilation, would bring its worst sample to ``1 - margin`` of the limit: with
the static part (gravity, friction) s and the dynamic part d of the torque,
(limit - s) / d. Segments that hold their limits keep lambda = 1. This repeats
until every segment holds; the result is as fast as the per-segment scaling
allows, not the time-optimal profile (``info["vs_time_optimal"]`` gives the
ratio of durations). Whether a segment holds is ``planners.verification``'s torque
check (one-sided friction at velocity crossings, an error bound between
samples, refined where needed); the static part is gravity and Coulomb
friction only (viscous friction falls with the speed). Before returning the
joined trajectory is verified exactly (``planners.verification``) against every
limit and the position limits; if it fails, or where gravity alone exceeds a
torque limit somewhere on ruckig's path, the waypoints become rest states and the
segments the straight lines between them (each timed by a one-joint ruckig
problem on its line under all joints' limits, its torques scaled again), verified
again, else ``InfeasibleError``. The ends are exactly at rest.

With a scene, the waypoints are first joined by ``collision_free_path``
(straight where proven clear, else OMPL's RRT-Connect, simplified): its
polyline vertices, every straight segment between them proven clear, become
the waypoints. The joined motion is then proven by ``clearance_check``; where
ruckig's curved segments leave the proven corridor, the motion stops at
every vertex and follows the straight segments (the rest-to-rest pass
above), proven again; a motion that still is not proven raises
``InfeasibleError`` with the proof's finding, so nothing returned collides.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np
import ruckig
from scipy.interpolate import PPoly

import trajdyn
from planners.clearance import clearance_check
from planners.errors import InfeasibleError
from planners.limits import Limits, joint_label
from planners.path import JointPath, waypoint_array
from planners.pathfinding import collision_free_path
from planners.topp.planner import time_optimal
from planners.trajectory import Trajectory, exact_rest
from planners.verification.exact import infeasible, verify


def _vscale(lam: float) -> float:
    """Velocity-limit scale for a segment whose acceleration limit is scaled by lam.

    Torque is mostly inertial: lower accelerations first and keep the speed
    (faster than a time dilation, which would also give sqrt(lam)); only once
    accelerations are down to a quarter does the speed fall too, so that as
    lam -> 0 the motion becomes quasi-static and any gravity-feasible segment
    converges.
    """
    return min(1.0, math.sqrt(4.0 * lam))


_OK = (ruckig.Result.Working, ruckig.Result.Finished)
_ALPHAS = (1.0, 0.85, 0.7, 0.5, 0.3, 0.0)


class _StaticLoad(InfeasibleError):
    """Gravity and Coulomb friction alone exceed a torque limit somewhere on the motion's
    path (no slower timing helps there; another path may)."""


class _Planner:
    """ruckig segments between fixed waypoints with per-segment limit scales."""

    def __init__(self, W: np.ndarray, limits: Limits, qlim: np.ndarray | None) -> None:
        self.W = W
        self.n = W.shape[1]
        self.v = limits.bounds("velocity", self.n)
        self.a = limits.bounds("acceleration", self.n)
        self.j = limits.bounds("jerk", self.n)
        self.qlim = qlim
        self.otg = ruckig.Ruckig(self.n)
        self.calls = 0
        # rest-to-rest segments on the straight lines between the waypoints (``piece``)
        self.straight = False

    def piece(self, k: int, start: tuple, end: tuple, lam: float) -> PPoly | None:
        """The segment from waypoint k to k + 1 as a PPoly (None where ruckig rejects it):
        ruckig's multi-joint motion, or with ``straight`` (rest to rest) the line
        between the two waypoints, timed by a one-joint ruckig problem in the line's
        parameter under every joint's limits (its time-optimal motion on that line)."""
        if not self.straight:
            tr = self.segment(k, start, end, lam)
            return None if tr is None else _segment_ppoly(tr, self.W[k + 1], end)
        d = self.W[k + 1] - self.W[k]
        move = np.abs(d) > 1e-12 * max(1.0, float(np.max(np.abs(d))))
        inside = 1.0 - 1e-7
        sv, sa, sj = _vscale(lam) * inside, lam * inside, lam**1.5 * inside

        def line(bounds: tuple, scale: float) -> tuple[float, float]:
            # y, the line parameter's derivative, with d_j y within [lo_j, hi_j] for all j
            lo, hi = bounds[0][move] * scale, bounds[1][move] * scale
            dj = d[move]
            a, b = np.where(dj > 0, lo / dj, hi / dj), np.where(dj > 0, hi / dj, lo / dj)
            return float(np.max(a)), float(np.min(b))

        inp = ruckig.InputParameter(1)
        inp.current_position, inp.target_position = [0.0], [1.0]
        inp.current_velocity = inp.current_acceleration = [0.0]
        inp.target_velocity = inp.target_acceleration = [0.0]
        vmin, vmax = line(self.v, sv)
        amin, amax = line(self.a, sa)
        jmag = np.minimum(self.j[1], -self.j[0])
        jmax = float(np.min(jmag[move] * sj / np.abs(d[move])))
        inp.min_velocity, inp.max_velocity = [vmin], [vmax]
        inp.min_acceleration, inp.max_acceleration = [amin], [amax]
        inp.max_jerk = [jmax]
        tr = ruckig.Trajectory(1)
        self.calls += 1
        try:
            res = ruckig.Ruckig(1).calculate(inp, tr)
        except (ruckig.RuckigError, RuntimeError):
            return None
        if res not in _OK:
            return None
        s = _segment_ppoly(tr, np.array([1.0]), (np.zeros(1), np.zeros(1)))
        c = np.asarray(s.c)[:, :, :1] * d[None, None, :]
        c[-1] += self.W[k]
        return PPoly(c, s.x)

    def segment(self, k: int, start: tuple, end: tuple, lam: float) -> ruckig.Trajectory | None:
        """ruckig from waypoint k in state ``start`` (v, a) to k + 1 in ``end``.

        None where ruckig rejects it (e.g. it would leave the position limits).
        """
        inp = ruckig.InputParameter(self.n)
        inp.current_position = self.W[k]
        inp.current_velocity = start[0]
        inp.current_acceleration = start[1]
        inp.target_position = self.W[k + 1]
        inp.target_velocity = end[0]
        inp.target_acceleration = end[1]
        # 1e-7 inside the limits: the quintic that corrects ruckig's end tolerance
        # (~1e-8) adds that much velocity, acceleration and jerk, and the result is
        # verified exactly (1e-9)
        inside = 1.0 - 1e-7
        sv, sa, sj = _vscale(lam) * inside, lam * inside, lam**1.5 * inside
        inp.max_velocity, inp.min_velocity = self.v[1] * sv, self.v[0] * sv
        inp.max_acceleration, inp.min_acceleration = self.a[1] * sa, self.a[0] * sa
        inp.max_jerk = np.minimum(self.j[1], -self.j[0]) * sj
        if self.qlim is not None:
            inp.min_position, inp.max_position = self.qlim[:, 0], self.qlim[:, 1]
        traj = ruckig.Trajectory(self.n)
        self.calls += 1
        try:
            res = self.otg.calculate(inp, traj)
        except (ruckig.RuckigError, RuntimeError):
            return None
        if res not in _OK:
            return None
        if self.qlim is not None:
            # ruckig's free version accepts min/max_position but does not enforce them:
            # its exact per-joint extremes decide
            ext = traj.position_extrema
            lo = np.array([e.min for e in ext])
            hi = np.array([e.max for e in ext])
            span = self.qlim[:, 1] - self.qlim[:, 0]
            if np.any(lo < self.qlim[:, 0] - 1e-9 * span) or np.any(
                hi > self.qlim[:, 1] + 1e-9 * span
            ):
                return None
        return traj

    def clip_state(self, v: np.ndarray, a: np.ndarray, lam: float) -> tuple:
        """(v, a) scaled (as one vector, keeping its direction) to fit limits scaled by lam,
        then each joint's acceleration reduced until the state is jointly stoppable:
        with jerk j the velocity still changes by a^2 / (2 j) before the
        acceleration reaches zero, on leaving the waypoint (v + a^2 / 2j <= vmax when
        a pushes up) and, looking back, on arriving there (v - a^2 / 2j >= vmin when
        it pushed up before), so a^2 <= 2 j min(vmax - v, v - vmin)."""
        sv = _vscale(lam) * 0.999
        rv = max(1.0, float(np.max(np.maximum(v / (self.v[1] * sv), v / (self.v[0] * sv)))))
        v = v / rv
        sa = lam * 0.999
        ra = max(1.0, float(np.max(np.maximum(a / (self.a[1] * sa), a / (self.a[0] * sa)))))
        a = a / ra
        jm = np.minimum(self.j[1], -self.j[0]) * lam**1.5
        room = np.maximum(np.minimum(self.v[1] * sv - v, v - self.v[0] * sv), 0.0)
        amax = np.sqrt(2.0 * jm * room) * 0.999
        return v, np.clip(a, -amax, amax)


def jerk_limited(
    robot: Any,
    waypoints: Any,
    limits: Limits,
    *,
    velocities: Any = None,
    accelerations: Any = None,
    gridpoints: Any = "auto",
    path_kind: str = "cubic",
    margin: float = 1e-3,
    max_iterations: int = 40,
    samples_per_segment: int = 400,
    refine: int = 5,
    redescend: bool = False,
    scene: Any = None,
    clearance: float = 0.005,
    geometry: Any = None,
    seed: int | None = 0,
) -> Trajectory:
    """A jerk-limited trajectory through ``waypoints`` (K, n), at rest at both ends.

    ``robot``: a ``trajdyn.Robot`` (or ``None`` for kinematic limits only).
    ``limits``: ``planners.Limits`` with velocity, acceleration and jerk (all
    required); with a robot and a torque limit the result is also
    torque-feasible (module docstring). ``velocities``,
    ``accelerations``: (K, n) states at the waypoints to use instead of the
    time-optimal ones (first and last rows are ignored: rest). ``gridpoints``,
    ``path_kind``: of the time-optimal profile that seeds the waypoint
    velocities. ``margin``: relative torque margin of the scaling.
    ``scene`` (a ``planners.Scene``): the motion keeps ``clearance`` (m) from
    its obstacles, proven between samples (``planners.clearance_check`` on the
    robot's ``geometry``, default capsules along its links), through the
    vertices of ``collision_free_path`` (with ``seed``; module docstring);
    ``velocities`` and ``accelerations`` are then for those vertices.

    Returns a ``Trajectory`` (method ``"jerk_limited"``), piecewise cubic with
    continuous acceleration, through every waypoint; ``info`` has the segment
    durations and limit scales, the waypoint velocities, the time-optimal
    duration and their ratio. Raises ``InfeasibleError`` when ruckig rejects a
    segment even at rest-to-rest or when the torque scaling does not converge.
    """
    t_start = time.perf_counter()
    W = waypoint_array(waypoints)
    found = None
    if scene is not None:
        if robot is None:
            raise ValueError("robot: needed to plan around a scene")
        found = collision_free_path(
            robot, W, scene, geometry=geometry, clearance=clearance, seed=seed
        )
        if len(found.waypoints) != len(W) and (velocities is not None or accelerations is not None):
            raise ValueError(
                "velocities, accelerations: given for the waypoints, but the collision-free "
                f"path has {len(found.waypoints)} vertices; leave them out with a scene"
            )
        W = np.array(found.waypoints, dtype=float)
    K, n = W.shape
    if not isinstance(limits, Limits):
        raise ValueError(
            f"limits: expected planners.Limits, got {type(limits).__name__} "
            "(the planners take robot, waypoints, limits in that order)"
        )
    limits.check_n(n)
    if limits.tool_given():  # never a limit silently left out
        raise ValueError(
            f"limits: jerk_limited does not enforce tool limits "
            f"({', '.join(limits.tool_given())}); plan with planners.time_optimal or leave them"
        )
    missing = [k for k in ("velocity", "acceleration", "jerk") if getattr(limits, k) is None]
    if missing:
        raise ValueError(
            f"limits: jerk_limited needs velocity, acceleration and jerk; missing {missing}"
        )
    torque = robot is not None and limits.torque is not None
    if robot is not None and robot.n != n:
        raise ValueError(f"robot has {robot.n} joints, waypoints {n}")
    qlim = None
    if robot is not None:
        ql = np.asarray(robot.qlim, dtype=float)
        if np.all(np.isfinite(ql)):
            qlim = ql
            bad = np.argwhere((W < ql[:, 0]) | (W > ql[:, 1]))
            if bad.size:
                k, j = bad[0]
                raise ValueError(
                    f"waypoint {k + 1}: {joint_label(int(j), robot.joint_names)} at "
                    f"{W[k, j]:.6g} is outside its limits {ql[j].tolist()}"
                )
    names = (
        tuple(robot.joint_names) if robot is not None else tuple(f"joint{k + 1}" for k in range(n))
    )
    if torque:  # at rest the drive holds gravity alone (no friction at rest)
        lo_t, hi_t = limits.bounds("torque", n)
        G = trajdyn.gravload(robot, W[[0, -1]])
        over = np.maximum((G - hi_t) / hi_t, (lo_t - G) / -lo_t)
        if np.any(over > 0):
            e, j = np.unravel_index(int(np.argmax(over)), over.shape)
            raise InfeasibleError(
                f"torque: {joint_label(int(j), names)} needs {G[e, j]:.6g} N m to hold still "
                f"against gravity at rest at waypoint {1 if e == 0 else K}; its limit is "
                f"{hi_t[j] if G[e, j] > 0 else lo_t[j]:.6g} N m",
                limit="torque",
                joint=int(j),
                where=0 if e == 0 else K - 1,
            )
    pl = _Planner(W, limits, qlim)
    t0 = time.perf_counter()
    topt = None
    if velocities is None or K > 2:
        topt = _seed(robot if torque else None, W, limits, path_kind, gridpoints)
    t_seed = time.perf_counter() - t0
    sc = _Scales.start(W, velocities, accelerations, topt, pl)
    opts = _Options(torque, margin, max_iterations, samples_per_segment, refine, redescend)

    check_lim = limits if torque else replace(limits, torque=None)
    static: _StaticLoad | None = None

    def prove(pp: PPoly) -> Any:
        return clearance_check(robot, Trajectory(pp, names), scene, clearance, geometry=geometry)

    proof = None
    try:
        pieces, iterations = _scaled_pieces(pl, sc, robot, limits, opts, descent=True)
        pp = exact_rest(_join(pieces))
        ver = verify(robot, Trajectory(pp, names), check_lim)
        again = not ver.ok and K > 2
        if found is not None and ver.ok:
            # ruckig's segments curve off the vertices' straight lines: prove them
            proof = prove(pp)
            again = not proof.ok
    except _StaticLoad as exc:
        static, again, iterations = exc, True, 0
    if again:
        # a waypoint state that ruckig planned through a limit, or a path where gravity
        # alone exceeds a torque limit: stop at every waypoint and move on the straight
        # lines between them (inside the joint limits when the waypoints are: the box is
        # convex), and scale their torques again: stopping changes them (keeping the
        # moving scales leaves a Panda case of the property suite 7 % over the torque
        # limit; a UR5 case's curved path needs 1.0007 of a wrist's limit against
        # gravity where the straight lines need 0.91)
        sc.alpha[:] = 0.0
        pl.straight = True
        try:
            pieces, more = _scaled_pieces(pl, sc, robot, limits, opts, descent=False)
        except _StaticLoad:
            if static is not None:
                raise static from None
            raise
        iterations += more
        pp = exact_rest(_join(pieces))
        ver = verify(robot, Trajectory(pp, names), check_lim)
        if found is not None and ver.ok:
            proof = prove(pp)
    if not ver.ok:
        raise infeasible(ver, "jerk_limited")
    if proof is not None and not proof.ok:
        raise InfeasibleError(
            f"jerk_limited: the motion through the collision-free vertices does not keep its "
            f"clearance, stopping at every vertex included: {proof}",
            limit="clearance",
            where=float(proof.time),
        )
    info: dict = {
        "grid": int(sum(len(p.x) - 1 for p in pieces)),
        "segment_durations": [float(p.x[-1]) for p in pieces],
        "segment_scales": sc.lam.tolist(),
        "waypoint_scales": sc.alpha.tolist(),
        "waypoint_velocities": [x[0].tolist() for x in sc.states()],
        "iterations": iterations,
        "ruckig_calls": pl.calls,
        "torque": bool(torque),
        "verified": {k: v.tolist() for k, v in ver.util.items()},
    }
    if topt is not None:
        info["time_optimal_duration"] = topt.duration
        info["vs_time_optimal"] = float(pp.x[-1]) / topt.duration
    if proof is not None:
        info["clearance"] = {
            "ok": True,
            "clearance": clearance,
            "min_distance": proof.min_distance,
            "lower_bound": proof.lower_bound,
            "time": proof.time,
            "link": proof.link,
            "obstacle": proof.obstacle,
            "legs": list(found.legs),
            "stops_at_vertices": bool(pl.straight),
            "planning_time_s": found.planning_time,
        }
    info["timings"] = {"seed_s": t_seed, "total_s": time.perf_counter() - t_start}
    return Trajectory(pp, names, "jerk_limited", info)


def _seed(
    robot: Any, W: np.ndarray, limits: Limits, path_kind: str, gridpoints: Any
) -> Trajectory | None:
    """The time-optimal profile through ``W`` whose waypoint states seed the segments
    (``robot`` None: kinematic limits only). The seed only gives waypoint states:
    where the spline through the waypoints is itself infeasible (a cubic overshoots
    where gravity needs more than the limit) a shape-preserving path is tried, then
    kinematic limits only; None when none plans (rest at every waypoint then); the
    torque scaling holds the limits in any case."""
    kin = Limits(
        velocity=limits.velocity,
        acceleration=limits.acceleration,
        torque=limits.torque if robot is not None else None,
    )
    kin_only = Limits(velocity=limits.velocity, acceleration=limits.acceleration)
    for kind, lim_seed in ((path_kind, kin), ("pchip", kin), ("pchip", kin_only)):
        try:
            return time_optimal(
                robot if lim_seed.torque is not None else None,
                JointPath(W, kind=kind),
                lim_seed,
                gridpoints=gridpoints,
            )
        except InfeasibleError:
            continue
    return None


class _Options(NamedTuple):
    torque: bool
    margin: float
    max_iterations: int
    samples: int
    refine: int
    redescend: bool


@dataclass
class _Scales:
    """The waypoint states and their scales that the segments are planned from: seed
    velocities ``V`` and accelerations ``A`` (K, n), each segment's limit scale
    ``lam`` (K - 1,), each waypoint's state scale ``alpha`` (K,; 0 at the rest ends)
    and whether its acceleration is kept (``acc_on``)."""

    pl: _Planner
    V: np.ndarray
    A: np.ndarray
    lam: np.ndarray
    alpha: np.ndarray
    acc_on: np.ndarray

    @classmethod
    def start(
        cls, W: np.ndarray, velocities: Any, accelerations: Any, topt: Any, pl: _Planner
    ) -> _Scales:
        K, n = W.shape
        V = np.zeros((K, n))
        A = np.zeros((K, n))
        if velocities is not None:
            V[1:-1] = waypoint_array(velocities, n, "velocities")[1:-1]
            if accelerations is not None:
                A[1:-1] = waypoint_array(accelerations, n, "accelerations")[1:-1]
        elif topt is not None and K > 2:
            V[1:-1], A[1:-1] = _waypoint_states(topt, W)
        alpha = np.ones(K)
        alpha[[0, -1]] = 0.0
        return cls(pl, V, A, np.ones(K - 1), alpha, np.ones(K, dtype=bool))

    def states(self) -> list[tuple]:
        """(v, a) at every waypoint from the seeds, the scales and the segment lambdas."""
        K, n = self.V.shape
        lam, alpha = self.lam, self.alpha
        out = []
        for k in range(K):
            if k in (0, K - 1):
                out.append((np.zeros(n), np.zeros(n)))
                continue
            lk = min(lam[k - 1], lam[k])
            v = self.V[k] * alpha[k] * _vscale(lk)
            a = self.A[k] * alpha[k] ** 2 * lk if self.acc_on[k] else np.zeros(n)
            out.append(self.pl.clip_state(v, a, lk))
        return out


def _segment_time(sc: _Scales, k: int, st: list) -> float:
    tr = sc.pl.segment(k, st[k], st[k + 1], sc.lam[k])
    return math.inf if tr is None else tr.duration


def _descend(sc: _Scales, sweeps: int) -> None:
    """Coordinate descent on the waypoint scales (alpha_k, acceleration on/off)."""
    K = sc.alpha.size
    for _ in range(sweeps):
        changed = False
        for k in range(1, K - 1):
            best = (math.inf, sc.alpha[k], sc.acc_on[k])
            for use_acc in (True, False):
                for al in _ALPHAS:
                    sc.alpha[k], sc.acc_on[k] = al, use_acc
                    st = sc.states()
                    cost = _segment_time(sc, k - 1, st) + _segment_time(sc, k, st)
                    if cost < best[0] - 1e-12:
                        best = (cost, al, use_acc)
            changed |= best[1] != sc.alpha[k] or best[2] != sc.acc_on[k]
            sc.alpha[k], sc.acc_on[k] = best[1], best[2]
        if not changed:
            break


def _plan_once(sc: _Scales) -> list[PPoly] | None:
    """The segments at the current scales, or None after stopping at the ends of a
    segment ruckig could not plan (the caller plans again)."""
    st = sc.states()
    segs = []
    for k in range(sc.lam.size):
        tr = sc.pl.piece(k, st[k], st[k + 1], sc.lam[k])
        if tr is None:
            if sc.alpha[k] == 0 and sc.alpha[k + 1] == 0:
                raise InfeasibleError(
                    f"ruckig finds no motion from waypoint {k + 1} to {k + 2} within the "
                    "limits (even from rest to rest, inside the position limits)",
                    where=k,
                )
            # stop at this segment's ends and plan again
            sc.alpha[[k, k + 1]] = 0.0
            return None
        segs.append(tr)
    return segs


def _scaled_pieces(
    pl: _Planner, sc: _Scales, robot: Any, limits: Limits, opts: _Options, *, descent: bool
) -> tuple[list[PPoly], int]:
    """Every segment planned, each lambda lowered until its torques hold (and raised
    again by ``_refine``), with the coordinate descent on the waypoint scales where
    ``descent``; the pieces and the iterations taken."""
    K = sc.alpha.size
    iterations = 0
    while True:
        iterations += 1
        if descent and K > 2 and (iterations == 1 or opts.redescend):
            _descend(sc, 2 if iterations == 1 else 1)
        pieces = _plan_once(sc)
        if pieces is None:
            continue
        if not opts.torque:
            return pieces, iterations
        factors = [
            _torque_factor(robot, pp, limits, opts.margin, opts.samples) for pp in pieces
        ]
        if all(f >= 1.0 for f in factors):
            break
        if iterations >= opts.max_iterations:
            raise InfeasibleError(
                f"jerk_limited: the torque scaling did not converge in {opts.max_iterations} "
                "iterations",
                limit="torque",
            )
        for k, f in enumerate(factors):
            if f < 1.0:
                sc.lam[k] *= max(f, 0.05)
    if opts.refine > 0:
        pieces = _refine(
            pl, pl.W, sc.lam, sc.states, robot, limits, opts.margin, opts.samples, opts.refine
        )
    return pieces, iterations


def _plan_pieces(pl: _Planner, W: np.ndarray, lam: np.ndarray, st: list, ks: Any) -> dict:
    out = {}
    for k in ks:
        piece = pl.piece(k, st[k], st[k + 1], lam[k])
        if piece is None:
            return {}
        out[k] = piece
    return out


def _refine(
    pl: _Planner,
    W: np.ndarray,
    lam: np.ndarray,
    states: Any,
    robot: Any,
    limits: Limits,
    margin: float,
    samples: int,
    steps: int,
) -> list[PPoly]:
    """Raise each segment's lambda by bisection as far as its torques (and its
    neighbours', which share the waypoint states) still hold; returns the pieces."""
    nseg = lam.size
    for k in range(nseg):
        lo, hi = lam[k], min(1.0, lam[k] / 0.6)
        if hi <= lo * (1 + 1e-6):
            continue
        for _ in range(steps):
            mid = 0.5 * (lo + hi)
            lam[k] = mid
            ks = [i for i in (k - 1, k, k + 1) if 0 <= i < nseg]
            pcs = _plan_pieces(pl, W, lam, states(), ks)
            ok = bool(pcs) and all(
                _torque_factor(robot, pcs[i], limits, margin, samples) >= 1.0 for i in ks
            )
            if ok:
                lo = mid
            else:
                hi = mid
        lam[k] = lo
    pcs = _plan_pieces(pl, W, lam, states(), range(nseg))
    return [pcs[k] for k in range(nseg)]


def _waypoint_states(topt: Trajectory, W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint velocities and accelerations of the time-optimal profile at the interior waypoints."""
    K = W.shape[0]
    t = np.linspace(0, topt.duration, 20 * K * 50)
    q = topt.sample(t).q
    V, A = np.zeros((K - 2, W.shape[1])), np.zeros((K - 2, W.shape[1]))
    # the profile passes the waypoints exactly; find each one's time (in order)
    i0 = 0
    for k in range(1, K - 1):
        d = np.linalg.norm(q[i0:] - W[k], axis=1)
        i = i0 + int(np.argmin(d))
        lo, hi = t[max(i - 1, 0)], t[min(i + 1, t.size - 1)]
        for _ in range(40):  # golden-free bisection on the distance's slope
            m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
            if np.linalg.norm(topt.sample(m1).q - W[k]) < np.linalg.norm(topt.sample(m2).q - W[k]):
                hi = m2
            else:
                lo = m1
        s = topt.sample((lo + hi) / 2)
        V[k - 1], A[k - 1] = s.qd, s.qdd
        i0 = i
    return V, A


def _segment_ppoly(tr: ruckig.Trajectory, target: np.ndarray, end: tuple) -> PPoly:
    """One ruckig segment as a PPoly (cubic pieces from its jerk phases, padded to
    quintic), corrected so it ends exactly at ``target`` with ``end`` = (v, a)."""
    n = len(target)
    T = tr.duration
    per_dof = []
    cuts = [0.0, T]
    for d in range(n):
        pr = tr.profiles[0][d]
        starts, jerks, p0, v0, a0 = [], [], [], [], []
        t = 0.0
        br = pr.brake
        if br.duration > 0:
            for i in range(2):
                if br.t[i] > 0:
                    starts.append(t)
                    jerks.append(br.j[i])
                    p0.append(br.p[i])
                    v0.append(br.v[i])
                    a0.append(br.a[i])
                    t += br.t[i]
        for i in range(7):
            if pr.t[i] > 0:
                starts.append(t)
                jerks.append(pr.j[i])
                p0.append(pr.p[i])
                v0.append(pr.v[i])
                a0.append(pr.a[i])
                t += pr.t[i]
        if not starts:
            starts, jerks, p0, v0, a0 = [0.0], [0.0], [pr.p[-1]], [pr.v[-1]], [pr.a[-1]]
        per_dof.append(tuple(np.array(x) for x in (starts, jerks, p0, v0, a0)))
        cuts.extend(starts)
    x = np.unique(np.clip(np.array(cuts), 0.0, T))
    x = x[np.concatenate([[True], np.diff(x) > 1e-12 * max(T, 1.0)])]
    x[-1] = T
    if x.size < 2:
        x = np.array([0.0, T])
    t0 = x[:-1]
    c = np.zeros((6, t0.size, n))
    for d, (starts, jerks, p0, v0, a0) in enumerate(per_dof):
        idx = np.clip(np.searchsorted(starts, t0 + 1e-13 * max(T, 1.0), side="right") - 1, 0, None)
        dt = t0 - starts[idx]
        j, a, v, p = jerks[idx], a0[idx], v0[idx], p0[idx]
        pa = a + j * dt
        pv = v + a * dt + j * dt**2 / 2
        pp_ = p + v * dt + a * dt**2 / 2 + j * dt**3 / 6
        c[2, :, d], c[3, :, d], c[4, :, d], c[5, :, d] = j / 6, pa / 2, pv, pp_
    pp = PPoly(c, x)
    # quintic correction c(t) with zero value, slope, curvature at 0 hitting the end errors
    ep = target - pp(T)
    ev = end[0] - pp(T, 1)
    ea = end[1] - pp(T, 2)
    k3 = 10 * ep / T**3 - 4 * ev / T**2 + ea / (2 * T)
    k4 = -15 * ep / T**4 + 7 * ev / T**3 - ea / T**2
    k5 = 6 * ep / T**5 - 3 * ev / T**4 + ea / (2 * T**3)
    h = t0[:, None]
    # Taylor coefficients of k3 t^3 + k4 t^4 + k5 t^5 around each piece start
    corr = [
        k3 * h**3 + k4 * h**4 + k5 * h**5,
        3 * k3 * h**2 + 4 * k4 * h**3 + 5 * k5 * h**4,
        3 * k3 * h + 6 * k4 * h**2 + 10 * k5 * h**3,
        k3 + 4 * k4 * h + 10 * k5 * h**2,
        k4 + 5 * k5 * h,
        k5 + 0 * h,
    ]
    for i, cc in enumerate(corr):
        c[5 - i] += cc
    return PPoly(c, x)


def _join(pieces: list[PPoly]) -> PPoly:
    xs, cs = [np.array([0.0])], []
    t = 0.0
    for p in pieces:
        xs.append(t + np.asarray(p.x[1:]))
        cs.append(np.asarray(p.c))
        t += float(p.x[-1])
    return PPoly(np.concatenate(cs, axis=1), np.concatenate(xs))


def _torque_factor(robot: Any, pp: PPoly, limits: Limits, margin: float, samples: int) -> float:
    """The factor for a segment's lambda that brings its torques within limits (>= 1: holds).

    Whether it holds is ``planners.verification.exact.torque_check``'s: velocity
    crossings with one-sided friction and an error bound between samples, refined
    where needed (a fixed count per piece misses peaks on long cruises). The
    factor: with the static part s (gravity and Coulomb friction; viscous friction
    falls with the speed, so it counts as dynamic) and the
    dynamic part d of the worst samples, (limit - s) / d.
    """
    from planners.limits import joint_label
    from planners.verification.exact import torque_check

    n = pp.c.shape[2]
    tr = Trajectory(pp, tuple(f"joint{k + 1}" for k in range(n)))
    lo, hi = limits.bounds("torque", robot.n)
    per = max(5, math.ceil(samples / (len(pp.x) - 1)) + 1)
    tc = torque_check(robot, tr, (lo, hi), per)
    worst = float(tc.bound.max())
    if worst <= 1.0:
        return 1.0
    _, smp = tr.piece_samples(per, orders=3)
    tau = trajdyn.rne(robot, smp.q, smp.qd, smp.qdd)
    static = trajdyn.gravload(robot, smp.q) + trajdyn.friction(robot, np.sign(smp.qd) * 1e-300)
    dyn = tau - static
    target = 1.0 - margin
    room_hi, room_lo = hi * target - static, lo * target - static
    if np.any(room_hi <= 0) or np.any(room_lo >= 0):
        i, j = np.argwhere((room_hi <= 0) | (room_lo >= 0))[0]
        raise _StaticLoad(
            f"torque: {joint_label(int(j), getattr(robot, 'joint_names', None))} needs "
            f"{static[i, j]:.6g} N m against gravity and Coulomb friction at "
            f"q = {np.round(smp.q[i], 4).tolist()}, moving however slowly; its limit is "
            f"{hi[j]:.6g} N m",
            limit="torque",
            joint=int(j),
        )
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(dyn > 0, room_hi / dyn, np.where(dyn < 0, room_lo / dyn, np.inf))
    # samples within the limits but the bound between them not: shrink by the bound
    return float(min(np.min(f), target / worst, 0.999))
