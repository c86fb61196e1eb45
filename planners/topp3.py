"""Jerk-limited time-optimal path parametrization (third-order TOPP) by sequential
linear programming on the second-order solution.

``planners.time_optimal`` calls ``time_optimal_jerk`` when ``limits.jerk`` is
given: the fastest motion that stays exactly on the path, q(t) = p(s(t)), under
joint velocity, acceleration, jerk and torque limits, at rest with zero
acceleration at both ends. toppra has no jerk limit (toppra issues 126, 133);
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
(x, u) and x_k the squared path velocity at the row's moving end.

Conservative linearisation: J / sqrt(x) is convex in x, so its tangent at any
x0 > 0 lies below it, and ``g <= J (3 / (2 sqrt(x0)) - x / (2 x0^1.5))``
implies ``sqrt(x) g <= J`` (the lower bound likewise): every LP's feasible set
lies inside the true one, and the previous iterate, which satisfied the true
rows, satisfies the tangent rows at itself, so the iterates stay feasible and
the duration never increases after the first LP. Viscous friction beta sd is
bounded as in ``planners.time_optimal`` (tangent above, chord below, both in
x). The objective is the duration sum_i h_i / sd_mid linearised at the iterate,
with a trust region on x; 2 to 4 LPs (scipy's HiGHS, sparse) reach rtol = 1e-3.

Output: the time law s(t) is the C2 quintic Hermite interpolant of (s, sd, sdd)
at the gridpoint times (which makes the constant-jerk rest intervals exact
cubics), and each piece is the path's polynomial composed with it, so the
returned ``Trajectory`` is exactly q(t) = p(s(t)) with a continuous
acceleration and a finite jerk. The constraints are enforced at the
gridpoints; the result is checked densely with ``planners.check`` (jerk
included) and, where a sample exceeds a limit, slowed down uniformly by the
smallest factor that brings it back (velocity 1/k, acceleration 1/k^2, jerk
1/k^3, torque static + dynamic / k^2), which keeps the ends at rest.
"""

from __future__ import annotations

import importlib
import time
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.interpolate import PPoly
from scipy.optimize import linprog

from planners.check import check
from planners.limits import InfeasibleError, Limits
from planners.path import as_ppoly, hermite_resample
from planners.trajectory import Trajectory

_GAUSS = np.polynomial.legendre.leggauss(6)


def time_optimal_jerk(
    robot: Any,
    path: Any,
    gp: np.ndarray,
    limits: Limits,
    *,
    names: tuple[str, ...],
    iterations: int = 12,
    rtol: float = 1e-3,
    verify: bool = True,
) -> Trajectory:
    """The jerk-limited time-optimal motion along ``path`` (module docstring).

    ``path``: a path with ``path_interval`` and ``path(s, order)``; ``gp``: (N + 1,)
    gridpoints over its interval; ``limits``: with ``jerk`` (and any of velocity,
    acceleration, torque); ``names``: the joint names. ``iterations``: at most
    this many LPs; stops when the duration changes by less than ``rtol``
    (relative). Returns a ``Trajectory`` (method ``"time_optimal"``, ``info["order"]
    = 3``); raises ``InfeasibleError`` naming the limit when no motion exists.
    """
    to = importlib.import_module("planners.time_optimal")  # the second order (imports us)

    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    n = len(names)
    second_limits = Limits(
        velocity=limits.velocity, acceleration=limits.acceleration, torque=limits.torque
    )
    t0 = time.perf_counter()
    pp, gp, prob = _setup(robot, path, gp, limits, n)
    rest = prob.rest
    timings["setup_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    second = to.time_optimal(robot, path, second_limits, gridpoints=gp)
    timings["second_order_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    x0 = np.asarray(second.info["sd"], dtype=float) ** 2
    x0 = np.where(rest, 0.0, x0)
    x, u, history = prob.slp(x0, iterations, rtol)
    timings["slp_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    ppt, t_nodes = _compose(pp, gp, x, u, rest)
    info = {
        "order": 3,
        "grid": int(gp.size),
        "gridpoints": gp.tolist(),
        "sd": np.sqrt(x).tolist(),
        "sdd": u.tolist(),
        "t_gridpoints": t_nodes.tolist(),
        "rest_points": gp[rest].tolist(),
        "topp_duration": float(ppt.x[-1]),
        "second_order_duration": second.duration,  # verified, as time_optimal returns it
        "slp_durations": history,
        "lp_count": len(history),
        "time_scale": 1.0,
    }
    traj = Trajectory(ppt, names, "time_optimal", info)
    timings["parametrize_s"] = time.perf_counter() - t0
    if verify:
        t0 = time.perf_counter()
        k = _scale_needed(robot, traj, limits)
        if k > 1.0:
            traj = traj.scaled(k)
            traj.info["t_gridpoints"] = (k * t_nodes).tolist()
        traj.info["sampled_peaks"] = {
            kind: float(np.max(v)) for kind, v in check(robot, traj, limits).utilisation.items()
        }
        timings["verify_s"] = time.perf_counter() - t0
    traj.info["timings"] = {**timings, "total_s": time.perf_counter() - t_start}
    return traj


def build_problem(robot: Any, path: Any, limits: Limits, gridpoints: Any) -> tuple:
    """The LP data (``_Problem``) and final gridpoints (rest and ramp points added) for
    ``gridpoints`` (a count or an array), as ``time_optimal_jerk`` builds them; for the
    benchmark's NLP reference."""
    to = importlib.import_module("planners.time_optimal")
    gp = to.make_gridpoints(path, gridpoints)
    _, gp, prob = _setup(robot, path, gp, limits, path.dof)
    return prob, gp


def _setup(robot: Any, path: Any, gp: np.ndarray, limits: Limits, n: int) -> tuple:
    to = importlib.import_module("planners.time_optimal")
    pp = as_ppoly(path)
    if pp is None:
        fine = np.interp(np.linspace(0, gp.size - 1, 4 * (gp.size - 1) + 1), np.arange(gp.size), gp)
        pp = hermite_resample(path, fine)
    d1 = pp.derivative(1)
    stops = _stops(pp, gp)
    gp = np.union1d(gp, stops)
    gp = np.union1d(gp, _inner_breaks(pp, gp))
    gp = _ramp_gridpoints(gp, np.concatenate([[gp[0]], stops, [gp[-1]]]), d1, limits, n)
    rest = np.isin(gp, stops)
    rest[[0, -1]] = True
    _check_segments(gp, rest)
    d2, d3 = pp.derivative(2), pp.derivative(3)
    ps, pss, psss = d1(gp), d2(gp), d3(gp)
    tb = limits.bounds("torque", n)
    coef = None
    if tb is not None:
        coef = to.torque_coefficients(robot, path, gp)
        coef["ps"], coef["pss"] = ps, pss
    xmax = to._xmax(ps, limits.bounds("velocity", n))
    jb = limits.bounds("jerk", n)
    ab = limits.bounds("acceleration", n)
    return pp, gp, _Problem(gp, rest, ps, pss, psss, ab, tb, jb, coef, xmax)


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
    i = np.searchsorted(x, s, side="left") - 1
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

    def __init__(self, gp, rest, ps, pss, psss, ab, tb, jb, coef, xmax):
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
        L_ps, R_ps = ps[:-1], ps[1:]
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
        cx = np.where(stop[:, None], 0.0, psss[1:])
        c0 = np.where(normal[:, None], -R_ps / hh, np.where(stop[:, None], -R_ps / (3 * hh), 0.0))
        c1 = np.where(
            normal[:, None],
            R_ps / hh + 3 * pss[1:],
            np.where(start[:, None], R_ps / (3 * hh) + 3 * pss[1:], 0.0),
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
        self.g_a = np.concatenate(lin_a, axis=1) if lin_a else np.zeros((mv.size, 0))
        self.g_b = np.concatenate(lin_b, axis=1) if lin_b else np.zeros((mv.size, 0))
        self.g_lo = np.concatenate(lo, axis=1) if lo else np.zeros((mv.size, 0))
        self.g_hi = np.concatenate(hi, axis=1) if hi else np.zeros((mv.size, 0))
        self.viscous = coef is not None and bool(np.any(coef["beta"] != 0))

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

    def lp(
        self, x0: np.ndarray, xcap: np.ndarray, z_guess: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        M, mv = self.M, self.mv
        floor = 1e-9 * max(float(np.max(x0)), 1e-12)
        xr = np.maximum(x0, floor)
        # jerk rows: g + (J / (2 r0^3)) x_k <= 1.5 J / r0 and the lower one
        r0 = np.sqrt(xr[self.jk])
        nj = self.jk.size
        slope_hi = self.jhi / (2 * r0**3)
        slope_lo = self.jlo / (2 * r0**3)
        rows = np.arange(nj)
        A_j_cols = np.concatenate([self.jk, self.ju0, self.ju1])
        A_j_rows = np.tile(rows, 3)
        A_hi = sp.csr_matrix(
            (np.concatenate([self.jcx + slope_hi, self.jc0, self.jc1]), (A_j_rows, A_j_cols)),
            shape=(nj, 2 * M),
        )
        A_lo = sp.csr_matrix(
            (-np.concatenate([self.jcx + slope_lo, self.jc0, self.jc1]), (A_j_rows, A_j_cols)),
            shape=(nj, 2 * M),
        )
        b_hi, b_lo = 1.5 * self.jhi / r0, -1.5 * self.jlo / r0
        blocks, rhs = [A_hi, A_lo], [b_hi, b_lo]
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
        HI, LO = np.concatenate(ghi, axis=1), np.concatenate(glo, axis=1)
        m = A_.shape[1]
        if m:
            gr = np.arange(mv.size * m)
            colx = np.repeat(mv, m)
            colu = M + colx
            up = sp.csr_matrix(
                (
                    np.concatenate([B_up.reshape(-1), A_.reshape(-1)]),
                    (np.tile(gr, 2), np.concatenate([colx, colu])),
                ),
                shape=(gr.size, 2 * M),
            )
            dn = sp.csr_matrix(
                (
                    -np.concatenate([B_dn.reshape(-1), A_.reshape(-1)]),
                    (np.tile(gr, 2), np.concatenate([colx, colu])),
                ),
                shape=(gr.size, 2 * M),
            )
            fin_hi, fin_lo = np.isfinite(HI.reshape(-1)), np.isfinite(LO.reshape(-1))
            blocks += [up[fin_hi], dn[fin_lo]]
            rhs += [HI.reshape(-1)[fin_hi], -LO.reshape(-1)[fin_lo]]
        A_ub = sp.vstack(blocks, format="csr")
        b_ub = np.concatenate(rhs)
        self._last_rows = (A_ub, b_ub)
        cost = np.concatenate([self._gradient(xr), np.zeros(M)])
        cost /= np.max(np.abs(cost))
        ub_x = np.minimum(self.xmax, xcap)
        ub_x[self.rest] = 0.0
        bounds = np.zeros((2 * M, 2))
        bounds[:M, 1] = ub_x
        bounds[M:, 0], bounds[M:, 1] = -np.inf, np.inf
        bounds[M + np.flatnonzero(self.rest)] = 0.0
        # row generation: most of the ~4n rows per gridpoint never bind, so the LP
        # starts with those near binding at the guess z_guess and adds every row the
        # solution violates until none does (the same optimum as with all rows)
        scale = np.abs(b_ub) + 1e-12
        if z_guess is None:
            sel = np.ones(b_ub.size, dtype=bool)
        else:
            sel = A_ub @ z_guess >= b_ub - 0.5 * scale
        tol = 1e-9 * scale
        for _ in range(20):
            res = linprog(
                cost,
                A_ub=A_ub[sel],
                b_ub=b_ub[sel],
                A_eq=self.A_eq,
                b_eq=self.b_eq,
                bounds=bounds,
                method="highs",
            )
            if res.status != 0 or res.x is None:
                raise InfeasibleError(
                    f"jerk-limited TOPP: the linear program failed ({res.message})"
                )
            z = res.x
            viol = (A_ub @ z > b_ub + tol) & ~sel
            self.rounds += 1
            if not viol.any():
                break
            sel |= A_ub @ z >= b_ub - 0.5 * scale
        return np.maximum(z[:M], 0.0), z[M:]

    def slp(self, x_init: np.ndarray, iterations: int, rtol: float):
        x_lin = x_init.copy()
        cap = np.full(self.M, np.inf)
        best = None
        history = []
        rho = 0.5
        self.rounds = 0
        z_guess = None  # the first LP with every row: the second-order profile is no guide
        for _ in range(iterations):
            x, u = self.lp(x_lin, cap, z_guess)
            z_guess = np.concatenate([x, u])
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
        return best[1], best[2], history


def _compose(pp: PPoly, gp: np.ndarray, x: np.ndarray, u: np.ndarray, rest: np.ndarray):
    """The exact q(t) = p(s(t)) PPoly for the quintic Hermite time law, and the
    gridpoint times (N + 1,)."""
    from planners.time_optimal import _polymul, _taylor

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
    # quintic Hermite of s(tau) on each interval: ascending coefficients (N, 6)
    T = dt[:, None]
    y0, y1 = gp[:-1], gp[1:]
    v0, v1 = sd[:-1] * dt, sd[1:] * dt
    a0, a1 = u[:-1] * dt**2, u[1:] * dt**2
    dy = y1 - y0
    c3 = 10 * dy - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1
    c4 = -15 * dy + 8 * v0 + 7 * v1 + 1.5 * a0 - a1
    c5 = 6 * dy - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1
    step = np.stack([np.zeros_like(y0), v0, a0 / 2, c3, c4, c5], axis=1) / T ** np.arange(
        6
    )  # Delta(tau) = s(tau) - s_i, ascending in tau
    deg = pp.c.shape[0] - 1
    taylor = _taylor(pp, gp[:-1])  # (N, deg + 1, n)
    P = gp.size - 1
    powers = np.zeros((P, 5 * deg + 1, deg + 1))
    power = np.ones((P, 1))
    for k in range(deg + 1):
        powers[:, : power.shape[1], k] = power
        if k < deg:
            power = _polymul(power, step)
    out = np.matmul(powers, taylor)  # (P, 5 deg + 1, n)
    t_in = t[np.searchsorted(gp, gp_in)]  # at the LP's gridpoints
    return PPoly(np.ascontiguousarray(out[:, ::-1, :].transpose(1, 0, 2)), t), t_in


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


def _scale_needed(robot: Any, traj: Trajectory, limits: Limits, margin: float = 1e-4) -> float:
    """The time scale k >= 1 that brings every dense sample of ``check`` within the limits."""
    from planners.time_optimal import measure

    rep = check(robot, traj, limits)
    k = 1.0
    target = 1.0 - margin
    jerk = float(np.max(rep.utilisation["jerk"]))
    if not np.isfinite(jerk):
        raise InfeasibleError(
            "jerk-limited TOPP: the output has an acceleration jump", limit="jerk"
        )
    k = max(k, (jerk / target) ** (1 / 3))
    kinds = [kd for kd in ("velocity", "acceleration", "torque") if kd in rep.utilisation]
    if any(float(np.max(rep.utilisation[kd])) > target for kd in kinds):
        k2, _ = measure(robot, traj, limits, margin=margin)
        k = max(k, k2)
    return k
