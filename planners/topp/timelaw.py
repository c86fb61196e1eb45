"""The time law of a path parametrization: q(t) = p(s(t)) as an exact piecewise
polynomial, from the path velocities sd at the gridpoints (``planners.time_optimal``).

Between gridpoints the path acceleration is constant (toppra's
``ParametrizeConstAccel``; its spline parametrizer is known to violate the
constraints, toppra#41, #56, #150), so s(t) is quadratic and a cubic path
piece becomes a degree-6 polynomial in t. Where both ends of an interval sit on
the velocity limit curve, a quintic time law follows the curve instead, holding
the limiting joint's acceleration at zero (no zig-zag of the acceleration around
zero at the limit, as toppra's constant-acceleration pieces show on the maximum
velocity curve: tests/planners/test_planners_cruise.py).
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from scipy.interpolate import PPoly

from planners.errors import InfeasibleError
from planners.path import as_ppoly, hermite_resample
from planners.verification.polynomials import reduce2
from trajdyn import native

_SOURCE = Path(__file__).with_name("_timelaw.c")
_LOADED: list[ModuleType | None] = []


def compiled_timelaw() -> ModuleType | None:
    """The C composition of ``planners/topp/_timelaw.c``, compiled into trajdyn's cache at
    first use (``trajdyn.native.load_source``); ``None`` where no C compiler works or
    ``TRAJDYN_NO_COMPILE`` is set: ``compose``'s NumPy runs instead."""
    if native.disabled():
        return None
    if not _LOADED:
        _LOADED.append(
            native.load_source("_timelaw", native.c_source("_timelaw", _SOURCE.read_text()))
        )
    return _LOADED[0]


def parametrize(path: Any, gridpoints: np.ndarray, sd: np.ndarray, velocity: Any = None) -> PPoly:
    """q(t) = p(s(t)) as an exact PPoly for the constant-acceleration parametrization.

    Between gridpoints s(t) = s_i + v_i tau + u_i tau^2 / 2 with
    u_i = (sd_{i+1}^2 - sd_i^2) / (2 (s_{i+1} - s_i)); the intervals are split
    where s crosses a breakpoint of the path's PPoly, and each piece is the
    path's polynomial composed with that quadratic (degree 2 deg). Paths
    without an exposed PPoly are first resampled as quintic Hermite splines
    on the gridpoints refined fourfold.

    ``velocity``: the joint velocity bounds (lo, hi) of (n,) each, or None. Where
    both ends of an interval are on the velocity limit (a cruise), the chord of
    x = sd^2 would swing the limiting joint's acceleration by +-p' x'' h / 4
    within every interval and jump at every gridpoint (toppra's zig-zag on the
    maximum velocity curve). There the time law is instead the quintic Hermite
    through (s, sd, sdd) at both ends, sdd = -p_j'' x / p_j' (the limiting joint
    j's acceleration zero), over the time the limit curve itself takes
    (Gauss-Legendre on 1 / sqrt(x_max(s))): the cruise holds the limit with
    zero acceleration to the quadrature's accuracy, and the pieces are of degree
    5 deg (all of them, when there is a cruise).
    """
    return _parametrize(path, gridpoints, sd, velocity)[0]


def _parametrize(
    path: Any,
    gridpoints: np.ndarray,
    sd: np.ndarray,
    velocity: Any,
    derivatives: tuple | None = None,
):
    """``parametrize``, and its cruise intervals (N,) and their end path accelerations
    sdd (N + 1,), for the verification's torque interpolation. ``derivatives``: p' and
    p'' (N + 1, n) at the gridpoints where the caller has them (the TOPP's own)."""
    ss = np.asarray(gridpoints, dtype=float)
    sd = np.asarray(sd, dtype=float)
    pp = as_ppoly(path)
    if pp is None:
        fine = np.interp(np.linspace(0, ss.size - 1, 4 * (ss.size - 1) + 1), np.arange(ss.size), ss)
        pp = hermite_resample(path, fine)
    x = sd**2
    ds = ss[1:] - ss[:-1]
    u = (x[1:] - x[:-1]) / (2 * ds)
    dt = 2 * ds / (sd[:-1] + sd[1:])
    cruise, sdd = _cruise(pp, ss, x, velocity, derivatives)
    if cruise.any():
        dt = dt.copy()
        dt[cruise] = _cruise_times(pp, ss, sd, cruise, velocity)
    if not np.isfinite(dt).all():
        k = int(np.flatnonzero(~np.isfinite(dt))[0])
        raise InfeasibleError(
            f"the path velocity is zero on a whole interval at s = {ss[k]:.6g}",
            where=float(ss[k]),
        )
    t = np.concatenate([[0.0], np.cumsum(dt)])
    # split at the path's breakpoints inside grid intervals
    bx = np.asarray(pp.x, dtype=float)
    inner = bx[(bx > ss[0]) & (bx < ss[-1])]
    inner = inner[~in_sorted(inner, ss)]
    if inner.size:
        i_of = np.searchsorted(ss, inner, side="right") - 1
        d = inner - ss[i_of]
        disc = np.maximum(sd[i_of] ** 2 + 2 * u[i_of] * d, 0.0)
        tau = 2 * d / (sd[i_of] + np.sqrt(disc))
        T0 = np.concatenate([t[:-1], t[i_of] + tau])
        S0 = np.concatenate([ss[:-1], inner])
        I0 = np.concatenate([np.arange(ss.size - 1), i_of])
        order = np.lexsort((S0, T0))
        T0, S0, I0 = T0[order], S0[order], I0[order]
        V0 = sd[I0] + u[I0] * (T0 - t[I0])
        U0 = u[I0]
    else:  # every grid interval on one polynomial piece (make_gridpoints sees to it)
        T0, S0, V0, U0 = t[:-1], ss[:-1], sd[:-1], u
        I0 = np.arange(ss.size - 1)
    T1 = np.concatenate([T0[1:], [t[-1]]])
    keep = T1 - T0 > 1e-14 * max(1.0, t[-1])
    if not keep.all():
        T0, S0, V0, U0, I0 = T0[keep], S0[keep], V0[keep], U0[keep], I0[keep]
    breaks = np.concatenate([T0, [t[-1]]])
    P = S0.size
    # ds(tau) = V0 tau + U0 tau^2 / 2, ascending coefficients (P, 3); a cruise piece's
    # is its quintic time law (a cruise interval is one piece)
    step = np.stack([np.zeros(P), V0, U0 / 2], axis=1)
    if cruise.any():
        step = np.concatenate([step, np.zeros((P, 3))], axis=1)
        k = np.flatnonzero(cruise[I0])
        i = I0[k]
        step[k] = quintic_step(ds[i], dt[i], sd[i], sd[i + 1], sdd[i], sdd[i + 1])
    return compose(pp, S0, step, breaks), cruise, sdd


def sorted_union(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.union1d(a, b)`` for arrays without NaN, not both empty: the sorted distinct
    values of both, without ``np.unique``'s dispatch."""
    u = np.concatenate([a, b])
    u.sort()
    keep = np.empty(u.size, dtype=bool)
    keep[0] = True
    np.not_equal(u[1:], u[:-1], out=keep[1:])
    return u[keep]


def in_sorted(v: np.ndarray, ss: np.ndarray) -> np.ndarray:
    """``np.isin(v, ss)`` for an increasing ``ss`` (binary search, no sort): (len(v),)."""
    if ss.size == 0:
        return np.zeros(np.shape(v), dtype=bool)
    j = np.minimum(np.searchsorted(ss, v), ss.size - 1)
    return ss[j] == v


def compose(
    pp: PPoly, s0: np.ndarray, step: np.ndarray, breaks: np.ndarray, compiled: bool = True
) -> PPoly:
    """q(t) = p(s(t)) exactly, piece by piece: p's Taylor expansion at ``s0`` (P,) in
    powers of ``step`` (P, m), the ascending coefficients in the piece's local time of
    s(tau) - s0; ``breaks`` (P + 1,) the pieces' times. In C where
    ``planners/topp/_timelaw.c`` builds (``compiled``), else NumPy: the same sums, equal
    to round-off."""
    c = pp.c  # read once: scipy's property converts on every read
    deg = c.shape[0] - 1
    lib = compiled_timelaw() if compiled else None
    if lib is not None:
        c = np.ascontiguousarray(c, dtype=float)
        x = np.asarray(pp.x, dtype=float)
        s0 = np.asarray(s0, dtype=float)
        i = np.minimum(np.maximum(np.searchsorted(x, s0, side="right") - 1, 0), x.size - 2)
        P, m = step.shape
        out = np.empty(((m - 1) * deg + 1, P, c.shape[2]))
        lib.compose(
            P, deg + 1, x.size - 1, c.shape[2], m, c, i.astype(np.int64), s0 - x[i],
            np.ascontiguousarray(step, dtype=float), out,
        )  # fmt: skip
        return PPoly.construct_fast(out, np.asarray(breaks, dtype=float))
    taylor = _taylor(pp, s0)  # (P, deg+1, n): p's Taylor coefficients at s0
    P = s0.size
    powers = np.zeros((P, (step.shape[1] - 1) * deg + 1, deg + 1))
    power = np.ones((P, 1))
    for k in range(deg + 1):
        powers[:, : power.shape[1], k] = power
        if k < deg:
            power = _polymul(power, step)
    out = np.matmul(powers, taylor)  # (P, (m - 1) deg + 1, n), ascending powers of tau
    return PPoly(np.ascontiguousarray(out[:, ::-1, :].transpose(1, 0, 2)), breaks)


def _cruise(
    pp: PPoly,
    ss: np.ndarray,
    x: np.ndarray,
    velocity: Any,
    derivatives: tuple | None = None,
    compiled: bool = True,
):
    """The grid intervals (N,) whose both ends are on the velocity limit and that hold
    no breakpoint of the path, and the path acceleration sdd (N + 1,) that keeps the
    limiting joint's acceleration zero at the gridpoints (zero elsewhere);
    ``derivatives``: p', p'' at ``ss`` (else evaluated). The gridpoint test in C where
    ``planners/topp/_timelaw.c`` builds (``compiled``), else NumPy: bit for bit."""
    none = np.zeros(ss.size - 1, dtype=bool), np.zeros(ss.size)
    if velocity is None or ss.size < 2:
        return none
    ps, pss = (pp(ss, 1), pp(ss, 2)) if derivatives is None else derivatives
    lo, hi = velocity
    lib = compiled_timelaw() if compiled else None
    if lib is not None:
        f = np.ascontiguousarray
        N1, n = ps.shape
        on, sdd, j = np.empty(N1), np.empty(N1), np.empty(N1)
        lib.cruise(
            N1, n, f(ss, float), f(x, float), f(ps, float), f(pss, float),
            f(np.broadcast_to(lo, (n,)), float), f(np.broadcast_to(hi, (n,)), float), on, sdd, j,
        )  # fmt: skip
        cruise = (on[:-1] != 0) & (on[1:] != 0) & (j[:-1] == j[1:])
        return _without_breakpoints(pp, ss, cruise, sdd, none)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        r = np.where(ps > 0, hi / ps, np.where(ps < 0, lo / ps, np.inf))
    j = np.argmin(r, axis=1)
    rows = np.arange(ss.size)
    with np.errstate(over="ignore"):  # a tiny p' gives inf: no bound there
        xmax = r[rows, j] ** 2
    # on the limit to the LP solvers' accuracy (toppra's seidel: ~1e-7 in sd)
    on = np.isfinite(xmax) & (x > 0) & (x >= xmax * (1 - 1e-5))
    with np.errstate(divide="ignore", invalid="ignore"):
        sdd = np.where(on, -pss[rows, j] * x / ps[rows, j], 0.0)
    sdd = np.where(np.isfinite(sdd), sdd, 0.0)
    # sdd must lie between the chord slopes u of the two intervals at the gridpoint:
    # the TOPP made both feasible there and the acceleration and torque rows at a
    # gridpoint are linear in u for its x, so everything between is feasible too
    # (this also leaves out a switch of the limiting joint, where x_max has a kink)
    u = (x[1:] - x[:-1]) / (2 * (ss[1:] - ss[:-1]))
    u_lo = np.minimum(np.r_[u[0], u], np.r_[u, u[-1]])
    u_hi = np.maximum(np.r_[u[0], u], np.r_[u, u[-1]])
    # (with 1e-3 of the gap: at a cruise's first gridpoint the curve's sdd can sit a
    # hair below the cruise chord's, far from the accelerating interval's)
    tol = 1e-3 * (u_hi - u_lo) + 1e-9 * (np.abs(u_lo) + np.abs(u_hi) + 1e-12)
    on &= (sdd >= u_lo - tol) & (sdd <= u_hi + tol)
    cruise = on[:-1] & on[1:] & (j[:-1] == j[1:])
    return _without_breakpoints(pp, ss, cruise, sdd, none)


def _without_breakpoints(pp: PPoly, ss: np.ndarray, cruise: np.ndarray, sdd: np.ndarray, none):
    """``_cruise``'s intervals less those holding a breakpoint of the path inside; ``none``
    where no cruise is left."""
    if not cruise.any():
        return none
    bx = np.asarray(pp.x, dtype=float)
    inner = bx[(bx > ss[0]) & (bx < ss[-1]) & ~in_sorted(bx, ss)]
    if inner.size:
        cruise[np.searchsorted(ss, inner, side="right") - 1] = False
    if not cruise.any():
        return none
    return cruise, sdd


def _cruise_times(
    pp: PPoly, ss: np.ndarray, sd: np.ndarray, cruise: np.ndarray, velocity: Any
) -> np.ndarray:
    """The time the velocity-limit curve takes over each cruise interval, Gauss-Legendre
    (8 nodes) on 1 / (rho(s) sd_max(s)), rho = sd / sd_max at the ends (1 to the LP's
    accuracy) interpolated linearly, so the time agrees with the end speeds given."""
    i = np.flatnonzero(cruise)
    nodes, weights = _GAUSS8
    h = ss[i + 1] - ss[i]
    sig = (nodes + 1) / 2
    s = np.concatenate([ss[i, None] + h[:, None] * sig, ss[i, None], ss[i + 1, None]], axis=1)
    ps = pp(s.reshape(-1), 1)
    lo, hi = velocity
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        r = np.where(ps > 0, hi / ps, np.where(ps < 0, lo / ps, np.inf))
    sdmax = reduce2(np.minimum, r, 1).reshape(s.shape)
    rho0, rho1 = sd[i] / sdmax[:, -2], sd[i + 1] / sdmax[:, -1]
    rho = rho0[:, None] + (rho1 - rho0)[:, None] * sig
    return h * np.sum(weights / 2 / (rho * sdmax[:, :-2]), axis=1)


_GAUSS8 = np.polynomial.legendre.leggauss(8)  # nodes and weights on [-1, 1]


def quintic_step(h, T, v0, v1, a0, a1) -> np.ndarray:
    """Ascending coefficients in tau (K, 6) of s(tau) - s_0 for the quintic with
    s(T) - s_0 = h, sd = v0, v1 and sdd = a0, a1 at tau = 0, T."""
    V0, V1, A0, A1 = v0 * T, v1 * T, a0 * T**2, a1 * T**2
    c3 = 10 * h - 6 * V0 - 4 * V1 - 1.5 * A0 + 0.5 * A1
    c4 = -15 * h + 8 * V0 + 7 * V1 + 1.5 * A0 - A1
    c5 = 6 * h - 3 * V0 - 3 * V1 - 0.5 * A0 + 0.5 * A1
    unit = np.stack([np.zeros_like(h), V0, A0 / 2, c3, c4, c5], axis=1)
    return unit / T[:, None] ** np.arange(6)


def _taylor(pp: PPoly, s: np.ndarray) -> np.ndarray:
    """p^(k)(s) / k! for k = 0 .. deg, (len(s), deg+1, n), from the PPoly's own
    coefficients (the piece to the right of a breakpoint, as PPoly evaluates):
    T_k = sum over m >= k of C(m, k) a_m d^(m - k), d the offset into the piece."""
    x = np.asarray(pp.x, dtype=float)
    i = np.minimum(np.maximum(np.searchsorted(x, s, side="right") - 1, 0), x.size - 2)
    d = s - x[i]
    c = np.asarray(pp.c)
    deg = c.shape[0] - 1
    a = c[::-1, i, :].transpose(1, 0, 2)  # (len(s), deg+1, n), a_m in row m
    dpow = d[:, None] ** np.arange(deg + 1)  # (len(s), deg+1)
    binom, shift = _taylor_weights(deg)
    W = binom * dpow[:, shift]  # (len(s), deg+1, deg+1)
    return np.matmul(W, a)


@functools.lru_cache(maxsize=16)
def _taylor_weights(deg: int) -> tuple[np.ndarray, np.ndarray]:
    """C(m, k) where m >= k (else 0) and the power m - k (clipped at 0), both
    (deg+1, deg+1) indexed [k, m]: ``_taylor``'s constant factors, read-only."""
    k, m = np.meshgrid(np.arange(deg + 1), np.arange(deg + 1), indexing="ij")
    binom = np.where(
        m >= k, [[math.comb(mm, kk) for mm in range(deg + 1)] for kk in range(deg + 1)], 0
    )
    shift = np.clip(m - k, 0, deg)
    binom.flags.writeable = False
    shift.flags.writeable = False
    return binom, shift


def _polymul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Row-wise product of ascending-coefficient polynomials: (P, a), (P, b) -> (P, a + b - 1)."""
    out = np.zeros((p.shape[0], p.shape[1] + q.shape[1] - 1))
    for i in range(q.shape[1]):
        out[:, i : i + p.shape[1]] += p * q[:, i : i + 1]
    return out
