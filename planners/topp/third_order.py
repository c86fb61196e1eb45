"""Jerk-limited time-optimal path parametrization (third-order TOPP) by sequential
linear programming on the second-order solution.

``planners.time_optimal`` calls ``plan`` when ``limits.jerk`` is
given: the fastest motion that stays exactly on the path, q(t) = p(s(t)), under
joint velocity, acceleration, jerk and torque limits, at rest with zero
acceleration at both ends. toppra has no jerk limit (toppra#126, #133);
the approach follows Lee, Bylard, Sun, Sentis, "On the Performance of
Jerk-Constrained Time-Optimal Trajectory Planning for Industrial Manipulators"
(2024): linear programs over x = sd^2 and u = sdd at the gridpoints, the
non-convex jerk rows linearised conservatively around the previous iterate,
starting from the second-order (TOPP-RA) profile.

The discretization. At gridpoints s_0 .. s_N, x_i and u_i; u is linear in s
over each interval (slope w_i = (u_{i+1} - u_i) / h_i), so x = sd^2 (dx/ds = 2u)
is the C1 quadratic with x_{i+1} = x_i + h_i (u_i + u_{i+1}). Along the path

    qd = p' sd,   qdd = p' u + p'' x,
    q''' = p' s''' + 3 p'' sd u + p''' sd^3 = sd (p' w + 3 p'' u + p''' x),

since s''' = du/dt = w sd. A rest point (the ends, and breakpoints where the
path's p' or p'' jumps: a finite jerk needs sd = 0 there) cannot be left with
u linear in s (x ~ sigma^2 takes infinite time), so the interval next to a rest
point is the exact constant-jerk start s = s_r + j t^3 / 6: there
x = 1.5 h u at its other end and, at that end, w = u / (3 h) (w = -u / (3 h)
when it stops), both linear. Every jerk row is sqrt(x_k) g with g linear in
(x, u) and x_k the squared path velocity at the row's moving end. Where the
path stands still in joint space (p' = p'' = 0 from both sides: a
``CartesianPath``'s corners and ends, ``_still``) the arm is at rest at any
sd (qd = p' sd = 0, qdd = 0): no rest point of s, even at an end; the motion
passes at a finite sd, at most the one its jerk p''' sd^3 allows, as the
time-optimal motion does (the tool leaves with the largest jerk), where
sd = 0 would make q ~ t^9 from the law's cubic start.

Conservative linearisation: J / sqrt(x) is convex in x, so its tangent at any
x0 > 0 lies below it, and ``g <= J (3 / (2 sqrt(x0)) - x / (2 x0^1.5))``
implies ``sqrt(x) g <= J`` (the lower bound likewise): every LP's feasible set
lies inside the true one, and the previous iterate, which satisfied the true
rows, satisfies the tangent rows at itself, so the iterates stay feasible and
the duration never increases after the first LP. Viscous friction beta sd is
bounded as in ``planners.time_optimal`` (tangent above, chord below, both in
x). The objective is the duration sum_i h_i / sd_mid linearised at the iterate,
with a trust region on x; 2 to 3 LPs reach rtol = 1e-3.

The LPs (``_Model``): one HiGHS model (``highspy``) kept across all of them.
Of the ~20 000 rows at 400 gridpoints (4 per joint and gridpoint) ~200 bind,
so the model starts with the rows violated at the second-order profile plus,
for each place and kind (an interval end's jerk, a gridpoint's acceleration or
torque), the joint's row that holds u most tightly (~3 500 rows); every
solution is checked against all rows and the violated ones added
(``addRows``, basis kept) until none is, so each optimum is that of all rows.
The first solve starts from a crash basis (per gridpoint the velocity bound or
its tightest row at the second-order profile); later LPs change the jerk rows'
x coefficients in place and restart from the previous basis (0-25 simplex
iterations). A coarse pre-solve on every 4th gridpoint gives the fine LP's
first linearisation point, which saves one fine LP.

Why this set-up (CPU time on the benchmark arms at 400 gridpoints,
``python -m benchmarks.planning --third-order`` for the wall ratios): a cold LP
on all rows (scipy's ``linprog``) takes 1 200-1 500 dual simplex iterations,
100-400 ms, 3 per plan; a warm-started one on the kept model 0-25. The crash
basis brings the first LP from 1 500-1 900 to 140-550 iterations. Seeding with
near-binding rows only needs 20-36 row-generation rounds (a missing jerk row
lets u jump, which violates the next gridpoint's, one per round); the gripping
rows bring it to 1-5. Devex pricing, because dual steepest edge re-initialises
its weights after each change. HiGHS's interior point is slower, presolve would
undo the warm starts, a crash from the interpolated coarse solution ties its
rows (480-920 iterations), and shrinking the crash's velocity-limited stretches
by a_max / j_max costs more (440-1 070).

Output: the time law s(t) is the C2 quintic Hermite interpolant of (s, sd, sdd)
at the gridpoint times (which makes the constant-jerk rest intervals exact
cubics), and each piece is the path's polynomial composed with it, so the
returned ``Trajectory`` is exactly q(t) = p(s(t)) with a continuous
acceleration and a finite jerk. The constraints are enforced at the
gridpoints; the result is checked densely with ``planners.check`` (jerk
included; one dense pass, ``measure`` only where the torque is over) and, where
a sample exceeds a limit, slowed down uniformly by the smallest factor that
brings it back (velocity 1/k, acceleration 1/k^2, jerk 1/k^3, torque static +
dynamic / k^2), which keeps the ends at rest. Before that, grid intervals whose
dense jerk is over by more than ``JERK_REPAIR_ABOVE`` (where the path's
derivatives change fast between gridpoints, as beside a tool path's still
ends) get their jerk rows tightened by that factor and the SLP solves again
(up to ``JERK_ROUNDS`` times): on a near-singular 3-line Panda tool path the
final time scale goes from 1.61 to 1.002 that way.
"""

from __future__ import annotations

import time
from typing import Any

import highspy
import numpy as np
import scipy.sparse as sp
from scipy.interpolate import PPoly

from planners.errors import InfeasibleError
from planners.limits import Limits
from planners.path import as_ppoly, hermite_resample
from planners.topp import second_order
from planners.topp.coefficients import torque_coefficients
from planners.topp.grid import make_gridpoints
from planners.topp.timelaw import compose, quintic_step
from planners.trajectory import Trajectory
from planners.verification.report import check

_GAUSS = np.polynomial.legendre.leggauss(6)
COARSE_STEP = 4  # the coarse pre-solve keeps every 4th gridpoint


def plan(
    robot: Any,
    path: Any,
    gp: np.ndarray,
    limits: Limits,
    *,
    names: tuple[str, ...],
    iterations: int = 12,
    rtol: float = 1e-3,
    verify: bool = True,
    tool: Any = None,
) -> Trajectory:
    """The jerk-limited time-optimal motion along ``path`` (module docstring).

    ``path``: a path with ``path_interval`` and ``path(s, order)``; ``gp``: (N + 1,)
    gridpoints over its interval; ``limits``: with ``jerk`` (and any of velocity,
    acceleration, torque); ``names``: the joint names. ``iterations``: at most
    this many LPs; stops when the duration changes by less than ``rtol``
    (relative). ``tool``: a ``planners.topp.tool.ToolLimits``, whose rows join the
    gridpoint rows (and its speed caps the velocity bound). Returns a
    ``Trajectory`` (method ``"time_optimal"``, ``info["order"] = 3``); raises
    ``InfeasibleError`` naming the limit when no motion exists.
    """
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    n = len(names)
    second_limits = Limits(
        velocity=limits.velocity, acceleration=limits.acceleration, torque=limits.torque
    )
    t0 = time.perf_counter()
    pp, gp, prob = _setup(robot, path, gp, limits, n, tool)
    rest = prob.rest
    timings["setup_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    second = second_order.plan(
        robot, path, second_limits, names=names, gridpoints=gp, verify=False, tool=tool
    )
    timings["second_order_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    x0 = np.asarray(second.info["sd"], dtype=float) ** 2
    # nowhere faster than the jerk of passing at a constant sd (u = w = 0) allows,
    # which the second order does not see: beside a tool path's still points
    # (``_still``) p' is small, p''' large and the second order's sd far above the
    # third's; a still end (sd = 0 at second order) starts from its jerk cap
    x0 = np.where(~rest & (x0 <= 0.0), prob.xmax, x0)
    x0 = np.where(rest, 0.0, np.minimum(x0, prob.coast()))
    x_start = x0
    coarse = prob.coarse(COARSE_STEP) if COARSE_STEP > 1 else None
    if coarse is not None:
        # the same LP on a coarser grid first: its solution, interpolated, is a
        # jerk-aware guess that starts the fine LP's basis and linearisation
        cprob, idx = coarse
        xc, uc, _ = cprob.slp(x0[idx], 1, rtol)
        x_start = np.where(rest, 0.0, np.minimum(_profile_at(gp[idx], xc, uc, gp)[0], prob.xmax))
        timings["coarse_s"] = time.perf_counter() - t0
    # the fine LP's starting basis from the second-order profile (its tightest rows
    # match the fine LP's better than the interpolated coarse profile's, measured)
    x, u, history = prob.slp(x_start, iterations, rtol, x_guess=x0)
    timings["slp_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    ppt, t_nodes = _compose(pp, gp, x, u, rest)
    repairs = 0
    if verify:
        # the jerk between gridpoints (where the path's derivatives change fast, as
        # beside a tool path's still points): tighten the jerk rows of each interval
        # whose dense jerk is over ``JERK_REPAIR_ABOVE`` by that factor and solve
        # again, before the uniform time scale
        base = (prob.jlo.copy(), prob.jhi.copy())
        fac = np.ones(prob.M)
        for repairs in range(JERK_ROUNDS + 1):
            over = _jerk_over(ppt, t_nodes, limits.bounds("jerk", n))
            bad = np.flatnonzero(over > JERK_REPAIR_ABOVE)
            if bad.size == 0 or repairs == JERK_ROUNDS:
                break
            f = (1.0 - 1e-4) / over[bad]
            np.minimum.at(fac, bad, fac[bad] * f)
            np.minimum.at(fac, bad + 1, fac[bad + 1] * f)
            prob.jlo = base[0] * fac[prob.jk]
            prob.jhi = base[1] * fac[prob.jk]
            try:
                x2, u2, more = prob.slp(x, iterations, rtol)
                ppt2, t2 = _compose(pp, gp, x2, u2, rest)
            except InfeasibleError:
                break  # the last profile stands; the uniform time scale covers it
            x, u, ppt, t_nodes = x2, u2, ppt2, t2
            history += more
        timings["jerk_repair_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
    info = {
        "order": 3,
        "grid": int(gp.size),
        "gridpoints": gp.tolist(),
        "sd": np.sqrt(x).tolist(),
        "sdd": u.tolist(),
        "t_gridpoints": t_nodes.tolist(),
        "rest_points": gp[rest].tolist(),
        "topp_duration": float(ppt.x[-1]),
        "second_order_duration": second.duration,  # its TOPP-RA duration (unverified)
        "slp_durations": history,
        "lp_count": len(history),
        "lp_stats": prob.stats,
        "coarse_lp_stats": None if coarse is None else coarse[0].stats,
        "time_scale": 1.0,
        "jerk_repairs": repairs,
    }
    if tool is not None:
        info["tool"] = np.asarray(tool.robot.tool).tolist()
    traj = Trajectory(ppt, names, "time_optimal", info)
    timings["parametrize_s"] = time.perf_counter() - t0
    if verify:
        t0 = time.perf_counter()
        k, peaks = _scale_needed(robot, traj, limits)
        if k > 1.0:
            traj = traj.scaled(k)
            traj.info["t_gridpoints"] = (k * t_nodes).tolist()
        traj.info["sampled_peaks"] = peaks  # before the time scale, as the second order
        timings["verify_s"] = time.perf_counter() - t0
    traj.info["timings"] = {**timings, "total_s": time.perf_counter() - t_start}
    return traj


JERK_ROUNDS = 4  # re-solves with the jerk rows tightened where the dense jerk is over
# a smaller excess is left to the uniform time scale, which costs less than a re-solve
# (its duration changes by up to the SLP's rtol) gains: 1/3 of the excess
JERK_REPAIR_ABOVE = 1.005


def _jerk_over(ppt: PPoly, t_nodes: np.ndarray, jb: tuple, per_piece: int = 8) -> np.ndarray:
    """(N,) the largest |jerk| / limit on ``per_piece`` points inside each piece of
    ``ppt`` (and at its ends), per grid interval (the times ``t_nodes``)."""
    d3 = ppt.derivative(3)
    x = np.asarray(ppt.x)
    theta = np.linspace(0.0, 1.0, per_piece)
    t = (x[:-1, None] + np.diff(x)[:, None] * theta).ravel()
    piece = np.repeat(np.arange(x.size - 1), per_piece)
    jerk = _eval_in(d3, t, piece)
    util = np.max(np.maximum(jerk / jb[1], jerk / jb[0]), axis=1)
    iv = np.clip(np.searchsorted(t_nodes, 0.5 * (x[:-1] + x[1:]), side="right") - 1,
                 0, t_nodes.size - 2)  # fmt: skip
    out = np.zeros(t_nodes.size - 1)
    np.maximum.at(out, iv[piece], util)
    return out


def _eval_in(d: PPoly, t: np.ndarray, piece: np.ndarray) -> np.ndarray:
    """The PPoly ``d`` at times ``t`` on the pieces ``piece`` (each end of a piece
    from inside it)."""
    h = t - np.asarray(d.x)[piece]
    c = np.asarray(d.c)
    out = np.zeros((t.size, c.shape[2]))
    for k in range(c.shape[0]):
        out = out * h[:, None] + c[k, piece, :]
    return out


def build_problem(robot: Any, path: Any, limits: Limits, gridpoints: Any) -> tuple:
    """The LP data (``_Problem``) and final gridpoints (rest and ramp points added) for
    ``gridpoints`` (a count or an array), as ``plan`` builds them; for the
    benchmark's NLP reference."""
    gp = make_gridpoints(path, gridpoints)
    _, gp, prob = _setup(robot, path, gp, limits, path.dof)
    return prob, gp


def _setup(
    robot: Any, path: Any, gp: np.ndarray, limits: Limits, n: int, tool: Any = None
) -> tuple:
    pp = as_ppoly(path)
    if pp is None:
        # a path that exposes no polynomial pieces: the quintic Hermite interpolant of
        # (p, p', p'') at the gridpoints (C2: its curvature does not jump; error
        # O(h^6)), its breakpoints the grid's own
        pp = hermite_resample(path, gp)
    d1 = pp.derivative(1)
    stops = _stops(pp, gp)
    gp = np.union1d(gp, stops)
    gp = _ramp_gridpoints(gp, np.concatenate([[gp[0]], stops, [gp[-1]]]), d1, limits, n)
    # every breakpoint of the path is a gridpoint (after the ramps, which drop some
    # gridpoints): the time law composes one polynomial piece per grid interval
    gp = np.union1d(gp, _inner_breaks(pp, gp))
    d2, d3 = pp.derivative(2), pp.derivative(3)
    jb = limits.bounds("jerk", n)
    ps, pss, psss = d1(gp), d2(gp), d3(gp)
    # the right ends' derivatives from the left: where p''' jumps (every knot of a
    # cubic spline, a tool path's corners), an interval's jerk rows at its right end
    # see the piece they belong to
    ps_l, pss_l, psss_l = (_eval_left(d, gp) for d in (d1, d2, d3))
    still = _still(ps, pss, ps_l, pss_l)
    # where the path stands still (``_still``) the arm is at rest at any sd: the
    # motion passes (starts, stops) at a finite sd, capped by its jerk p''' sd^3
    third = np.maximum(np.abs(psss), np.abs(psss_l))
    with np.errstate(divide="ignore"):
        x_cap = np.min((np.minimum(jb[1], -jb[0]) / third) ** (2.0 / 3.0), axis=1)
    free = still & np.isfinite(x_cap)
    rest = (np.isin(gp, stops) | still) & ~free
    rest[[0, -1]] = ~free[[0, -1]]
    _check_segments(gp, rest)
    tb = limits.bounds("torque", n)
    coef = None
    if tb is not None:
        coef = torque_coefficients(robot, path, gp)
        coef["ps"], coef["pss"] = ps, pss
    xmax = second_order._xmax(ps, limits.bounds("velocity", n))
    ab = limits.bounds("acceleration", n)
    rows = None
    if tool is not None:  # the tool rows (planners.topp.tool), 1e-4 inside
        rows = tool.at(path, gp, inner=True)
        xmax = rows.xcap if xmax is None else np.minimum(xmax, rows.xcap)
    right = (ps_l[1:], pss_l[1:], psss_l[1:])
    if free.any():
        x_end = np.where(free, x_cap, np.inf)
        xmax = x_end if xmax is None else np.minimum(xmax, x_end)
    return pp, gp, _Problem(gp, rest, ps, pss, psss, ab, tb, jb, coef, xmax, rows, right)


def _still(ps, pss, ps_l, pss_l) -> np.ndarray:
    """The gridpoints where the path stands still in joint space: p' = p'' = 0 from
    both sides (a ``CartesianPath``'s corners and ends, where its law has du/ds =
    d2u/ds2 = 0).

    There qd = p' sd = 0 and qdd = p' u + p'' x = 0 at any sd, so they are no rest
    points of s: the motion passes them (or leaves and reaches them at the ends)
    at a finite sd, the largest its jerk p''' sd^3 allows at most (``_setup``),
    as the time-optimal motion does (the tool leaves a corner with the largest
    jerk). Beside them the jerk rows' terms change by orders of magnitude over a
    grid interval (p' ~ p''' sigma^2 / 2), which the LPs hold at the gridpoints
    only: the dense-jerk repair in ``plan`` brings that back (on a 3-line Panda
    tool path the dense jerk is 4x the limit after the SLP and within it after
    two repairs, 1.865 s against 1.919 s with sd = 0 at the corners and 1.848 s
    for the NLP of ``benchmarks.jerk_reference``)."""
    scale = max(float(np.abs(ps).max(initial=0.0)), 1e-300)
    tiny = 1e-12 * scale
    return np.all(
        (np.abs(ps) <= tiny) & (np.abs(ps_l) <= tiny)
        & (np.abs(pss) <= tiny * scale) & (np.abs(pss_l) <= tiny * scale),
        axis=1,
    )  # fmt: skip


def _ramp_gridpoints(
    gp: np.ndarray, rests: np.ndarray, d1: PPoly, limits: Limits, n: int
) -> np.ndarray:
    """A gridpoint where the jerk ramp from (or to) each rest point ends, about.

    The interval next to a rest point is an exact constant-jerk segment, which is
    what the optimum does there until the path acceleration reaches its limit
    (u_max / j_max later, j_max and u_max the path jerk and acceleration the
    joint limits allow at the rest point): a gridpoint at 0.7 of that distance
    (j_max tau^3 / 6) lets the LP follow the ramp where a uniform grid would cut
    it into intervals whose sd ratio (2^(2/3) for the second) costs jerk.
    Uniform gridpoints closer to the rest point are dropped.
    """
    ab, jb = limits.bounds("acceleration", n), limits.bounds("jerk", n)
    if ab is None:
        return gp
    vb = limits.bounds("velocity", n)
    extra, drop = [], np.zeros(gp.size, dtype=bool)
    for r in rests:
        ps = np.abs(d1(r))
        with np.errstate(divide="ignore"):
            u_max = float(np.min(np.minimum(ab[1], -ab[0]) / ps))
            j_max = float(np.min(np.minimum(jb[1], -jb[0]) / ps))
            v_max = float(np.min(np.minimum(vb[1], -vb[0]) / ps)) if vb is not None else np.inf
        if not (np.isfinite(u_max) and np.isfinite(j_max)):
            continue
        tau = min(u_max / j_max, np.sqrt(v_max / j_max))
        delta = 0.7 * j_max * tau**3 / 6
        for side in (1.0, -1.0):
            others = rests[np.sign(rests - r) == side]
            if others.size == 0:
                continue
            if delta > 0.15 * np.min(np.abs(others - r)):
                continue  # a short segment: the ramp is not the whole story there
            extra.append(r + side * delta)
            drop |= (np.abs(gp - r) < 1.5 * delta) & (np.sign(gp - r) == side)
    if not extra:
        return gp
    return np.union1d(gp[~drop], extra)


def _stops(pp: PPoly, gp: np.ndarray) -> np.ndarray:
    """Interior breakpoints of the path where p' or p'' jumps (the motion must rest there)."""
    bx = np.asarray(pp.x, dtype=float)
    inner = bx[(bx > gp[0]) & (bx < gp[-1])]
    if inner.size == 0:
        return inner
    out = []
    for order in (1, 2):
        d = pp.derivative(order) if order else pp
        left = _eval_left(d, inner)
        right = d(inner)
        scale = np.maximum(1.0, np.abs(right)).max(axis=1)
        out.append(np.abs(left - right).max(axis=1) > 1e-8 * scale)
    return inner[out[0] | out[1]]


def _eval_left(d: PPoly, s: np.ndarray) -> np.ndarray:
    """The left limit of the PPoly at its breakpoints ``s``."""
    x = np.asarray(d.x)
    i = np.clip(np.searchsorted(x, s, side="left") - 1, 0, x.size - 2)
    h = s - x[i]
    c = np.asarray(d.c)
    out = np.zeros((s.size, c.shape[2]))
    for k in range(c.shape[0]):
        out = out * h[:, None] + c[k, i, :]
    return out


def _inner_breaks(pp: PPoly, gp: np.ndarray) -> np.ndarray:
    bx = np.asarray(pp.x, dtype=float)
    return bx[(bx > gp[0]) & (bx < gp[-1])]


def _check_segments(gp: np.ndarray, rest: np.ndarray) -> None:
    r = np.flatnonzero(rest)
    if np.any(np.diff(r) < 3):
        k = int(r[np.flatnonzero(np.diff(r) < 3)[0]])
        raise ValueError(
            f"gridpoints: at least 3 grid intervals are needed between rest points (the ends "
            f"and path breakpoints where the curvature jumps), fewer after s = {gp[k]:.6g}"
        )


class _Problem:
    """The LP data that do not change between iterations, and the SLP loop."""

    def __init__(self, gp, rest, ps, pss, psss, ab, tb, jb, coef, xmax, tool=None, right=None):
        # right: (p', p'', p''') at gridpoints 1..N from the left (the intervals' right
        # ends); default the gridpoints' own values
        right = (ps[1:], pss[1:], psss[1:]) if right is None else right
        self._args = (gp, rest, ps, pss, psss, ab, tb, jb, coef, xmax, tool, right)
        self.gp, self.rest = gp, rest
        M = gp.size
        N = M - 1
        self.M, self.N = M, N
        n = ps.shape[1]
        self.n = n
        h = np.diff(gp)
        self.h = h
        self.xmax = np.full(M, np.inf) if xmax is None else xmax
        self.coef, self.tb, self.jb = coef, tb, jb
        iu = M + np.arange(M)
        ix = np.arange(M)
        rl, rr = rest[:-1], rest[1:]
        start, stop = rl & ~rr, rr & ~rl
        # equality rows: x_{i+1} - x_i - h (u_i + u_{i+1}) = 0, or the rest intervals'
        i = np.arange(N)
        cx1 = np.where(stop, 0.0, 1.0)
        cx0 = np.where(start, 0.0, -1.0)
        cu0 = np.where(start, 0.0, np.where(stop, -1.5 * h, -h))
        cu1 = np.where(stop, 0.0, np.where(start, -1.5 * h, -h))
        rows = np.repeat(i, 4)
        cols = np.stack([ix[i + 1], ix[i], iu[i], iu[i + 1]], axis=1).reshape(-1)
        vals = np.stack([cx1, cx0, cu0, cu1], axis=1).reshape(-1)
        self.A_eq = sp.csr_matrix((vals, (rows, cols)), shape=(N, 2 * M))
        self.b_eq = np.zeros(N)
        # jerk rows per interval, end and joint: g = cx x_k + c0 u_i + c1 u_{i+1},
        # multiplied by sqrt(x_k), k the moving end
        hh = h[:, None]
        L_ps, (R_ps, R_pss, R_psss) = ps[:-1], right
        normal = ~(start | stop)
        rows_k, rows_cx, rows_c0, rows_c1 = [], [], [], []
        # left end of each interval
        k_left = np.where(start, i + 1, i)
        cx = np.where(start[:, None], 0.0, psss[:-1])
        c0 = np.where(
            normal[:, None],
            -L_ps / hh + 3 * pss[:-1],
            np.where(stop[:, None], -L_ps / (3 * hh) + 3 * pss[:-1], 0.0),
        )
        c1 = np.where(normal[:, None], L_ps / hh, np.where(start[:, None], L_ps / (3 * hh), 0.0))
        rows_k.append(k_left), rows_cx.append(cx), rows_c0.append(c0), rows_c1.append(c1)
        # right end
        k_right = np.where(stop, i, i + 1)
        cx = np.where(stop[:, None], 0.0, R_psss)
        c0 = np.where(normal[:, None], -R_ps / hh, np.where(stop[:, None], -R_ps / (3 * hh), 0.0))
        c1 = np.where(
            normal[:, None],
            R_ps / hh + 3 * R_pss,
            np.where(start[:, None], R_ps / (3 * hh) + 3 * R_pss, 0.0),
        )
        rows_k.append(k_right), rows_cx.append(cx), rows_c0.append(c0), rows_c1.append(c1)
        both = rl & rr
        keep = ~both
        self.jk = np.concatenate([np.repeat(k[keep], n) for k in rows_k])
        self.jcx = np.concatenate([c[keep].reshape(-1) for c in rows_cx])
        self.jc0 = np.concatenate([c[keep].reshape(-1) for c in rows_c0])
        self.jc1 = np.concatenate([c[keep].reshape(-1) for c in rows_c1])
        ii = np.concatenate([np.repeat(i[keep], n)] * 2)
        self.ju0, self.ju1 = iu[ii], iu[ii + 1]
        self.jlo = np.tile(np.tile(jb[0], keep.sum()), 2)
        self.jhi = np.tile(np.tile(jb[1], keep.sum()), 2)
        self.jjoint = np.tile(np.tile(np.arange(n), keep.sum()), 2)
        # gridpoint rows (acceleration, torque) at the moving gridpoints
        mv = np.flatnonzero(~rest)
        self.mv = mv
        lin_a, lin_b, lo, hi = [], [], [], []
        if ab is not None:
            lin_a.append(ps[mv])
            lin_b.append(pss[mv])
            lo.append(np.broadcast_to(ab[0], (mv.size, n)))
            hi.append(np.broadcast_to(ab[1], (mv.size, n)))
        if tool is not None and tool.a.shape[1]:  # a u + b x <= hi (planners.topp.tool)
            lin_a.append(tool.a[mv])
            lin_b.append(tool.b[mv])
            lo.append(np.full(tool.a[mv].shape, -np.inf))
            hi.append(tool.hi[mv])
        self.g_a = np.concatenate(lin_a, axis=1) if lin_a else np.zeros((mv.size, 0))
        self.g_b = np.concatenate(lin_b, axis=1) if lin_b else np.zeros((mv.size, 0))
        self.g_lo = np.concatenate(lo, axis=1) if lo else np.zeros((mv.size, 0))
        self.g_hi = np.concatenate(hi, axis=1) if hi else np.zeros((mv.size, 0))
        self.viscous = coef is not None and bool(np.any(coef["beta"] != 0))

    def coarse(self, step: int) -> tuple[_Problem, np.ndarray] | None:
        """The same problem on every ``step``-th gridpoint (the rest points and their
        neighbours kept), and the indices kept; None where that leaves fewer than
        3 intervals between rest points or not fewer gridpoints."""
        gp, rest, ps, pss, psss, ab, tb, jb, coef, xmax, tool, right = self._args
        keep = np.zeros(self.M, dtype=bool)
        keep[::step] = True
        r = np.flatnonzero(rest)
        keep[np.clip(np.concatenate([r - 1, r, r + 1]), 0, self.M - 1)] = True
        keep[-1] = True
        idx = np.flatnonzero(keep)
        if idx.size >= 0.8 * self.M or np.any(np.diff(np.flatnonzero(rest[idx])) < 3):
            return None
        sub = None if coef is None else {k: v[idx] for k, v in coef.items()}
        xm = None if xmax is None else xmax[idx]
        tl = None if tool is None else type(tool)(*(v[idx] for v in tool))
        # a coarse interval's right end is that of the fine interval before it
        rt = tuple(np.vstack([v[:1], v])[idx[1:]] for v in right)
        return (
            _Problem(
                gp[idx], rest[idx], ps[idx], pss[idx], psss[idx], ab, tb, jb, sub, xm, tl, rt
            ),
            idx,
        )

    def coast(self) -> np.ndarray:
        """(M,) the x at which passing each gridpoint at a constant sd (u = w = 0, jerk
        p''' sd^3, either side's p''') reaches the jerk limit; inf where p''' = 0."""
        psss, jb, right = self._args[4], self._args[7], self._args[11]
        third = np.abs(psss)
        third[1:] = np.maximum(third[1:], np.abs(right[2]))
        with np.errstate(divide="ignore"):
            return np.min((np.minimum(jb[1], -jb[0]) / third) ** (2.0 / 3.0), axis=1)

    def duration(self, x: np.ndarray) -> float:
        r = np.sqrt(np.maximum(x, 0.0))
        return float(np.sum(self._interval_times(r)))

    def _interval_times(self, r: np.ndarray) -> np.ndarray:
        rl, rr = self.rest[:-1], self.rest[1:]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(
                rl,
                3 * self.h / r[1:],
                np.where(rr, 3 * self.h / r[:-1], 2 * self.h / (r[:-1] + r[1:])),
            )
        return t

    def _gradient(self, x: np.ndarray) -> np.ndarray:
        """d duration / d x at x (M,), with the midpoint time per interval."""
        r = np.sqrt(np.maximum(x, 1e-300))
        h = self.h
        rl, rr = self.rest[:-1], self.rest[1:]
        g = np.zeros(self.M)
        s = r[:-1] + r[1:]
        dl = np.where(rl, 0.0, np.where(rr, -3 * h / r[:-1] ** 2, -2 * h / s**2))
        dr = np.where(rr, 0.0, np.where(rl, -3 * h / r[1:] ** 2, -2 * h / s**2))
        g[:-1] += dl / (2 * r[:-1])
        g[1:] += dr / (2 * r[1:])
        g[self.rest] = 0.0
        return g

    def rows(self, x0: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
        """The inequality rows A_ub z <= b_ub (z = (x, u)) linearised at ``x0``: the
        jerk rows' tangents and the acceleration and torque rows at the moving
        gridpoints. The same rows, with the same sparsity, in the same order at every
        ``x0``; only the jerk rows' (and viscous torque rows') x coefficient and
        right-hand side change. Also sets ``owner`` (the gridpoint of each row),
        ``group`` (the rows of one kind at one place, one per joint; sorted) and
        ``grip`` (how strongly each row holds u, relative to its bound)."""
        M, mv, n = self.M, self.mv, self.n
        # a tangent at any x0 > 0 is conservative; one at a moving gridpoint an LP
        # left near x = 0 (the first LP, linearised far from its optimum, can) would
        # have a coefficient J / (2 x0^1.5) past what the LP solver takes: from
        # 1e-6 of the largest x up
        xr = np.maximum(x0, 1e-6 * max(float(np.max(x0)), 1e-12))
        # jerk rows: g + (J / (2 r0^3)) x_k <= 1.5 J / r0 and the lower one
        r0 = np.sqrt(xr[self.jk])
        nj = self.jk.size
        j_cols = np.stack([self.jk, self.ju0, self.ju1], axis=1)
        data = [
            np.stack([self.jcx + self.jhi / (2 * r0**3), self.jc0, self.jc1], axis=1),
            -np.stack([self.jcx + self.jlo / (2 * r0**3), self.jc0, self.jc1], axis=1),
        ]
        cols = [j_cols, j_cols]
        rhs = [1.5 * self.jhi / r0, -1.5 * self.jlo / r0]
        owners = [self.jk, self.jk]
        jg = np.arange(nj) // n
        groups = [jg, nj // n + jg]
        ju = np.abs(self.jc0) + np.abs(self.jc1)
        grip = [ju / np.abs(self.jhi), ju / np.abs(self.jlo)]
        # gridpoint rows: lo <= a u + b x <= hi
        ga, gb, glo, ghi = [self.g_a], [self.g_b], [self.g_lo], [self.g_hi]
        gb_lo = [self.g_b]
        if self.tb is not None:
            c = self.coef
            a, b, cc = c["a"][mv], c["b"][mv], c["c"][mv]
            lo, hi = self.tb
            b_up, b_dn, c_up, c_dn = b.copy(), b.copy(), cc.copy(), cc.copy()
            if self.viscous:
                beta = c["beta"][mv]
                rr = np.sqrt(xr[mv])[:, None]
                xm = self.xmax[mv][:, None]
                chord = np.where(np.isfinite(xm), beta / np.sqrt(np.maximum(xm, 1e-300)), 0.0)
                pos = beta >= 0
                b_up += np.where(pos, beta / (2 * rr), chord)
                c_up += np.where(pos, beta * rr / 2, 0.0)
                b_dn += np.where(pos, chord, beta / (2 * rr))
                c_dn += np.where(pos, 0.0, beta * rr / 2)
            ga.append(a)
            gb.append(b_up)
            gb_lo.append(b_dn)
            ghi.append(hi - c_up)
            glo.append(lo - c_dn)
        A_, B_up, B_dn = (np.concatenate(v, axis=1) for v in (ga, gb, gb_lo))
        HI, LO = np.concatenate(ghi, axis=1).reshape(-1), np.concatenate(glo, axis=1).reshape(-1)
        m = A_.shape[1]
        if m:
            colx = np.repeat(mv, m)
            g_cols = np.stack([colx, M + colx], axis=1)
            fin_hi, fin_lo = np.isfinite(HI), np.isfinite(LO)
            Af = A_.reshape(-1)
            data += [
                np.stack([B_up.reshape(-1), Af], axis=1)[fin_hi],
                -np.stack([B_dn.reshape(-1), Af], axis=1)[fin_lo],
            ]
            cols += [g_cols[fin_hi], g_cols[fin_lo]]
            rhs += [HI[fin_hi], -LO[fin_lo]]
            owners += [colx[fin_hi], colx[fin_lo]]
            gg = 2 * np.repeat(np.arange(mv.size), m) + (np.tile(np.arange(m), mv.size) >= n)
            base = 2 * (nj // n)
            groups += [base + gg[fin_hi], base + 2 * mv.size + gg[fin_lo]]
            with np.errstate(divide="ignore"):
                grip += [np.abs(Af[fin_hi] / HI[fin_hi]), np.abs(Af[fin_lo] / LO[fin_lo])]
        self.owner = np.concatenate(owners)
        self.group = np.concatenate(groups)
        # rows whose x coefficient depends on x0: the jerk rows, viscous torque rows
        self.varying = np.zeros(self.owner.size, dtype=bool)
        self.varying[: 2 * nj] = True
        if m and self.viscous:
            torque = np.tile(np.arange(m), mv.size) >= self.g_a.shape[1]
            self.varying[2 * nj :] = np.concatenate([torque[fin_hi], torque[fin_lo]])
        self.grip = np.concatenate(grip)
        widths = np.concatenate([np.full(d.shape[0], d.shape[1]) for d in data])
        indptr = np.concatenate([[0], np.cumsum(widths)])
        A = sp.csr_matrix(
            (
                np.concatenate([d.reshape(-1) for d in data]),
                np.concatenate([c.reshape(-1) for c in cols]),
                indptr,
            ),
            shape=(widths.size, 2 * M),
        )
        A.has_sorted_indices = True
        return A, np.concatenate(rhs)

    def objective(self, x0: np.ndarray, xcap: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The LP's cost (the duration's gradient at ``x0``, scaled) and column bounds (2 M, 2)."""
        M = self.M
        xr = np.maximum(x0, 1e-9 * max(float(np.max(x0)), 1e-12))
        cost = np.concatenate([self._gradient(xr), np.zeros(M)])
        cost /= np.max(np.abs(cost))
        ub_x = np.minimum(self.xmax, xcap)
        ub_x[self.rest] = 0.0
        bounds = np.zeros((2 * M, 2))
        bounds[:M, 1] = ub_x
        bounds[M:, 0], bounds[M:, 1] = -np.inf, np.inf
        bounds[M + np.flatnonzero(self.rest)] = 0.0
        return cost, bounds

    def slp(
        self, x_init: np.ndarray, iterations: int, rtol: float, x_guess: np.ndarray | None = None
    ):
        """LPs linearised first at ``x_init``, then at each solution, until the duration
        changes by less than ``rtol``; ``x_guess`` (default ``x_init``) picks the rows
        and the starting basis of the first LP. Returns x, u and the durations."""
        x_lin = x_init.copy()
        cap = np.full(self.M, np.inf)
        best = None
        history = []
        rho = 0.5
        model = _Model(self)
        for _ in range(iterations):
            A_ub, b_ub = self.rows(x_lin)
            cost, bounds = self.objective(x_lin, cap)
            z = model.solve(cost, bounds, A_ub, b_ub, x_lin if x_guess is None else x_guess)
            x, u = np.maximum(z[: self.M], 0.0), z[self.M :]
            T = self.duration(x)
            history.append(T)
            if best is not None and T > best[0] * (1 + 1e-12):
                rho *= 0.5
                # keep the best; re-linearise there with a smaller trust region
                x_lin = best[1]
                cap = x_lin * (1 + rho) + 1e-9 * np.max(x_lin)
                continue
            done = best is not None and abs(best[0] - T) <= rtol * T
            best = (T, x, u)
            if done:
                break
            x_lin = x
            cap = x * (1 + rho) + 1e-9 * np.max(x)
        self.stats = model.stats
        return best[1], best[2], history


class _Model:
    """One HiGHS LP kept across the SLP iterations and the row generation.

    Most of the ~4 n rows per gridpoint never bind, so the model holds only the
    rows near binding (at the first guess, then at each solution), and every
    solution is checked against all rows: a violated row is added (``addRows``,
    the basis kept) and the LP solved again, so each LP's optimum is that of all
    rows. The first solve starts from a crash basis (per gridpoint the tightest
    row, or the velocity bound, at the second-order profile); the later ones from
    the previous basis after changing the linearised coefficients in place.
    """

    SEED = 0.0  # the rows violated at the guess start in the model (besides the gripping ones)

    def __init__(self, prob: _Problem) -> None:
        self.prob = prob
        self.h = highspy._Highs()  # the binding without highspy.Highs' callback layer
        self.h.setOptionValue("output_flag", False)
        self.h.setOptionValue("presolve", "off")  # warm starts; presolve would undo them
        # Devex pricing: dual steepest edge re-initialises its weights after each change
        # (rows added, coefficients changed), which costs more than it saves on these LPs
        self.h.setOptionValue("simplex_dual_edge_weight_strategy", 1)
        self.h.setOptionValue("simplex_strategy", 1)  # serial dual: it keeps a given basis
        self.sel = None  # indices (into all rows) of the model's rows after the equalities
        self.stats = {"lp_iterations": 0, "solves": 0, "rows": 0}

    def _guess(self, x0: np.ndarray) -> np.ndarray:
        prob = self.prob
        d = np.diff(x0) / (2 * prob.h)
        u0 = np.zeros(prob.M)
        u0[1:-1] = 0.5 * (d[1:] + d[:-1])
        return np.concatenate([x0, u0])

    def solve(
        self, cost: np.ndarray, bounds: np.ndarray, A_ub: sp.csr_matrix, b_ub: np.ndarray,
        x0: np.ndarray,
    ) -> np.ndarray:
        """The LP's optimum over all rows A_ub z <= b_ub (and the equalities): the model's
        rows solved, every row checked, the violated ones added, until none is."""
        prob, h = self.prob, self.h
        M = prob.M
        scale = np.abs(b_ub) + 1e-12
        if self.sel is None:
            val = (A_ub @ self._guess(x0) - b_ub) / scale
            in_model = val >= -self.SEED
            in_model[_tightest(prob.grip, prob.group)] = True
            basis = self._crash(val, bounds, x0)
            in_model[basis[1]] = True
            self.sel = np.flatnonzero(in_model)
            A = sp.vstack([prob.A_eq, A_ub[self.sel]], format="csr")
            lp = highspy.HighsLp()
            lp.num_col_, lp.num_row_ = 2 * M, A.shape[0]
            lp.col_cost_, lp.col_lower_, lp.col_upper_ = cost, bounds[:, 0], bounds[:, 1]
            lp.row_lower_ = np.concatenate([prob.b_eq, np.full(self.sel.size, -np.inf)])
            lp.row_upper_ = np.concatenate([prob.b_eq, b_ub[self.sel]])
            lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
            lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = 2 * M, A.shape[0]
            lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = (
                A.indptr, A.indices, A.data
            )
            h.passModel(lp)
            self._set_crash(basis)
        else:
            cols = np.arange(2 * M, dtype=np.int32)
            h.changeColsCost(2 * M, cols, cost)
            h.changeColsBounds(2 * M, cols, bounds[:, 0], bounds[:, 1])
            # the linearised x coefficients: each varying row's first entry (``rows``)
            off = prob.N
            pos = np.flatnonzero(prob.varying[self.sel])
            first = A_ub.indptr[self.sel[pos]]
            c, v = A_ub.indices[first], A_ub.data[first]
            for i, j, w in zip((pos + off).tolist(), c.tolist(), v.tolist(), strict=True):
                h.changeCoeff(i, j, w)
            k = self.sel.size
            idx = np.arange(off, off + k, dtype=np.int32)
            h.changeRowsBounds(k, idx, np.full(k, -np.inf), b_ub[self.sel])
        tol = 1e-9 * scale
        while True:
            h.run()
            self.stats["solves"] += 1
            self.stats["lp_iterations"] += h.getInfo().simplex_iteration_count
            if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
                # a warm start can stall on a badly scaled model (x bounds ~1e10 where
                # p' nearly vanishes, beside a tool path's still ends): once cold
                h.clearSolver()
                h.run()
                self.stats["solves"] += 1
                self.stats["cold_restarts"] = self.stats.get("cold_restarts", 0) + 1
            if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
                raise InfeasibleError(
                    "jerk-limited TOPP: the linear program failed "
                    f"({h.modelStatusToString(h.getModelStatus())})"
                )
            z = np.asarray(h.getSolution().col_value)
            act = A_ub @ z
            out = np.ones(b_ub.size, dtype=bool)
            out[self.sel] = False
            viol = out & (act > b_ub + tol)
            if not viol.any():
                break
            add = np.flatnonzero(viol)
            A = A_ub[add]
            h.addRows(
                add.size, np.full(add.size, -np.inf), b_ub[add], A.nnz,
                A.indptr[:-1].astype(np.int32), A.indices.astype(np.int32), A.data,
            )
            self.sel = np.concatenate([self.sel, add])
        self.stats["rows"] = int(self.sel.size)
        return z

    def _crash(self, val: np.ndarray, bounds: np.ndarray, x0: np.ndarray):
        """A starting basis from the guess: per moving gridpoint, the velocity bound
        where x0 is on it, else its tightest row, nonbasic; the rest basic."""
        prob = self.prob
        M = prob.M
        owner = prob.owner
        tight = _tightest(val, owner)  # the tightest row of each gridpoint that owns rows
        at_vel = x0 >= (1 - 1e-3) * bounds[:M, 1]
        fixed = bounds[:, 0] == bounds[:, 1]
        moving = ~fixed[:M] & ~at_vel
        chosen = tight[moving[owner[tight]]]
        return at_vel & ~fixed[:M], chosen, fixed

    def _set_crash(self, basis) -> None:
        at_vel, chosen, fixed = basis
        M = self.prob.M
        S = highspy.HighsBasisStatus
        cs = np.full(2 * M, 0, dtype=int)  # 0 basic, 1 lower, 2 upper
        cs[fixed] = 1
        cs[:M][at_vel] = 2
        rs = np.zeros(self.sel.size, dtype=int)
        rs[np.isin(self.sel, chosen)] = 2
        names = (S.kBasic, S.kLower, S.kUpper)
        b = highspy.HighsBasis()
        b.alien = True  # HiGHS completes or repairs a basis with the wrong count
        b.col_status = [names[k] for k in cs.tolist()]
        row_status = [S.kUpper] * self.prob.N + [S.kBasic] * rs.size
        for k in (self.prob.N + np.flatnonzero(rs)).tolist():
            row_status[k] = S.kUpper
        b.row_status = row_status
        self.h.setBasis(b)


def _profile_at(gp: np.ndarray, x: np.ndarray, u: np.ndarray, s: np.ndarray):
    """x and u of the profile on ``gp`` (x the C1 quadratic, u linear in s in each
    interval) at the points ``s`` (the constant-jerk rest intervals approximately)."""
    i = np.clip(np.searchsorted(gp, s, side="right") - 1, 0, gp.size - 2)
    sig = s - gp[i]
    w = (u[i + 1] - u[i]) / (gp[i + 1] - gp[i])
    return np.maximum(x[i] + 2 * u[i] * sig + w * sig**2, 0.0), u[i] + w * sig


def _tightest(val: np.ndarray, key: np.ndarray) -> np.ndarray:
    """The index of the largest ``val`` for each distinct ``key`` (a key sorted
    ascending takes the fast path)."""
    if key.size and np.all(key[1:] >= key[:-1]):
        starts = np.r_[0, np.flatnonzero(key[1:] != key[:-1]) + 1]
        top = np.maximum.reduceat(val, starts)
        hit = np.flatnonzero(val >= np.repeat(top, np.diff(np.r_[starts, val.size])))
        first = np.r_[True, key[hit[1:]] != key[hit[:-1]]]
        return hit[first]
    order = np.lexsort((val, key))
    last = np.r_[np.flatnonzero(np.diff(key[order])), order.size - 1]
    return order[last]


def _compose(pp: PPoly, gp: np.ndarray, x: np.ndarray, u: np.ndarray, rest: np.ndarray):
    """The exact q(t) = p(s(t)) PPoly for the quintic Hermite time law, and the
    gridpoint times (N + 1,)."""
    gp_in = gp
    gp, x, u, rest = _subdivide(gp, x, u, rest)
    sd = np.sqrt(x)
    h = np.diff(gp)
    rl, rr = rest[:-1], rest[1:]
    # interval times: Gauss-Legendre on 1 / sqrt(x(s)) with x the C1 quadratic;
    # the constant-jerk rest intervals exactly: 3 h / sd at the moving end
    nodes, weights = _GAUSS
    sig = (nodes + 1) / 2
    w = (u[1:] - u[:-1]) / h
    xs = x[:-1, None] + 2 * u[:-1, None] * (sig * h[:, None]) + w[:, None] * (sig * h[:, None]) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        quad = h * np.sum(weights / 2 / np.sqrt(np.maximum(xs, 1e-300)), axis=1)
        dt = np.where(rl, 3 * h / sd[1:], np.where(rr, 3 * h / sd[:-1], quad))
    if not np.all(np.isfinite(dt)) or np.any(dt <= 0):
        k = int(np.flatnonzero(~np.isfinite(dt) | (dt <= 0))[0])
        raise InfeasibleError(
            f"the path velocity is zero on a whole interval at s = {gp[k]:.6g}", where=float(gp[k])
        )
    t = np.concatenate([[0.0], np.cumsum(dt)])
    # s(tau) - s_i on each interval: the quintic Hermite of (s, sd, sdd) at its ends
    step = quintic_step(np.diff(gp), dt, sd[:-1], sd[1:], u[:-1], u[1:])
    pq = compose(pp, gp[:-1], step, t)
    t_in = t[np.searchsorted(gp, gp_in)]  # at the LP's gridpoints
    return pq, t_in


def _subdivide(gp, x, u, rest, ratio: float = 1.05, most: int = 32):
    """The s-domain profile (x the C1 quadratic, u linear in s) at extra nodes inside
    each interval whose sd changes by more than ``ratio``, so that the quintic time
    law follows it closely; the constant-jerk rest intervals stay whole (exact)."""
    h = np.diff(gp)
    sd = np.sqrt(x)
    rl, rr = rest[:-1], rest[1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.maximum(sd[1:], sd[:-1]) / np.minimum(sd[1:], sd[:-1])
    m = np.where(rl | rr, 1, np.clip(np.ceil(np.log(q) / np.log(ratio)), 1, most)).astype(int)
    if np.all(m == 1):
        return gp, x, u, rest
    i = np.repeat(np.arange(h.size), m)
    k = np.concatenate([np.arange(mm) for mm in m])
    sig = h[i] * k / m[i]
    w = (u[1:] - u[:-1]) / h
    xs = x[i] + 2 * u[i] * sig + w[i] * sig**2
    us = u[i] + w[i] * sig
    gp2 = np.append(gp[i] + sig, gp[-1])
    x2 = np.append(np.maximum(xs, 0.0), x[-1])
    u2 = np.append(us, u[-1])
    rest2 = np.append(rest[i] & (k == 0), rest[-1])
    return gp2, x2, u2, rest2


def _scale_needed(
    robot: Any, traj: Trajectory, limits: Limits, margin: float = 1e-4
) -> tuple[float, dict[str, float]]:
    """The time scale k >= 1 that brings every dense sample of ``check`` within the
    limits (velocity 1/k, acceleration 1/k^2, jerk 1/k^3; the torque through
    ``measure``'s static + dynamic / k^2 split, only where it is over), and the
    sampled peak utilisations before scaling. One dense pass unless the torque
    (or a position) is over."""
    from planners.topp.slowdowns import measure

    rep = check(robot, traj, limits)
    peaks = {kd: float(np.max(v)) for kd, v in rep.utilisation.items()}
    target = 1.0 - margin
    if not np.isfinite(peaks["jerk"]):
        raise InfeasibleError(
            "jerk-limited TOPP: the output has an acceleration jump", limit="jerk"
        )
    k = 1.0
    for kd, b in rep.extra.get("tool_bound", {}).items():  # a norm's bound between samples
        peaks[kd] = max(peaks[kd], b)
    powers = {"velocity": 1.0, "acceleration": 2.0, "jerk": 3.0, "tool_velocity": 1.0,
              "tool_acceleration": 2.0, "tool_angular_velocity": 1.0,
              "tool_angular_acceleration": 2.0}  # fmt: skip
    for kd, power in powers.items():
        if kd in peaks:
            k = max(k, (peaks[kd] / target) ** (1.0 / power))
    if peaks.get("torque", 0.0) > target or peaks.get("position", 0.0) > 1.0 + 1e-9:
        k2, _ = measure(robot, traj, limits, margin=margin)  # raises for a position
        k = max(k, k2)
    return k, peaks
