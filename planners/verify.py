"""Exact verification of piecewise-polynomial trajectories against joint limits.

Every planner returns a ``Trajectory``: a scipy ``PPoly`` whose pieces are
polynomials in time. Kinematic limits are checked exactly, the torque densely
with an error bound:

- **Position, velocity, acceleration, jerk.** On each piece (local time
  tau = h theta, theta in [0, 1]) the r-th derivative is a polynomial g(theta).
  Its Bernstein coefficients on [0, 1] bound its range (the convex-hull
  property), so most pieces are cleared by one batched matrix product; on the
  others the extremes are the values at the ends and at the real roots of g'
  in (0, 1), found as the eigenvalues of the companion matrices (batched by
  degree). The peaks are exact to round-off, not sampled.
- **Torque.** The torque is ``trajdyn.rne`` along the motion, smooth inside a
  piece except where a joint velocity changes sign (Coulomb friction jumps).
  Each piece is split at the velocity roots of every joint (from the same
  batched roots), each part is sampled at its ends and inside, and friction
  is evaluated one-sided: with the sign of the motion inside the part, so the
  torque just after a crossing (and on leaving rest) counts with the friction
  that must be overcome there. Between two samples the torque can exceed the
  larger of them by at most delta^2 max|tau''| / 8; with delta^2 tau''
  estimated by the samples' second differences, a part's largest sample plus
  the largest such excess bounds it, and a part whose bound crosses the limit
  where its samples do not is re-sampled twice as densely (up to
  ``refinements`` times).
- **Friction at rest.** A joint at rest (zero velocity over a whole part)
  needs gravity only (no Coulomb friction, as ``trajdyn.rne`` at qd = 0);
  leaving rest needs the friction of the motion that follows, the one-sided
  limit.

``planners.check`` reports from here; every planner calls ``verify`` before
returning (``time_optimal`` also uses the per-piece utilisations to slow
down only where needed).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from planners.limits import InfeasibleError, Limits
from planners.trajectory import Trajectory, _derivative_matrix

KIN_RTOL = 1e-9  # relative tolerance on position, velocity, acceleration and jerk
TORQUE_RTOL = 1e-6  # relative tolerance on torque
_ORDER = {"position": 0, "velocity": 1, "acceleration": 2, "jerk": 3}


def joint_label(j: int, names: Any = None) -> str:
    """``"joint 2 (shoulder)"``: joint index ``j`` (from 0) counted from 1, with its name
    where ``names`` (all joints' names, or this joint's as a str) gives one."""
    name = None
    if isinstance(names, str):
        name = names
    elif names is not None and 0 <= j < len(names):
        name = str(names[j])
    return f"joint {j + 1} ({name})" if name else f"joint {j + 1}"


def has_friction(robot: Any) -> bool:
    """Whether any joint has viscous or Coulomb friction. (Not ``without_friction() is
    robot``: that cache returns an equal robot built earlier, not always this one.)"""
    return any(lk.B != 0 or tuple(lk.Tc) != (0.0, 0.0) for lk in robot.links)


# ---------------------------------------------------------------- polynomial pieces


def theta_coefficients(pp: Any, order: int) -> np.ndarray:
    """Ascending coefficients in theta = tau / h of the ``order``-th time derivative of
    each piece: (P, n, deg + 1 - order) (at least one column)."""
    c = np.asarray(pp.c, dtype=float)
    return _theta_coefficients(c, _h_powers(pp, c.shape[0]), order)


def _h_powers(pp: Any, k: int) -> np.ndarray:
    """h^0 .. h^(k-1) of each piece's duration h: (k, P)."""
    h = np.diff(np.asarray(pp.x, dtype=float))
    hp = np.empty((k, h.size))
    hp[0] = 1.0
    for m in range(1, k):
        np.multiply(hp[m - 1], h, out=hp[m])
    return hp


def _theta_coefficients(c: np.ndarray, hp: np.ndarray, order: int) -> np.ndarray:
    """``theta_coefficients`` from ``pp.c`` and ``_h_powers``: built coefficient-first,
    (deg+1-order, P, n) in memory, returned as its (P, n, .) view (the Bernstein
    products and reductions run over the first axis)."""
    deg = c.shape[0] - 1
    if order > deg:
        return np.zeros((*c.shape[1:], 1))
    f = _perm(deg, order)[:, None] * hp[: deg + 1 - order]
    return (c[deg - order :: -1] * f[:, :, None]).transpose(1, 2, 0)


@functools.lru_cache(maxsize=64)
def _perm(deg: int, order: int) -> np.ndarray:
    """perm(m, order) for m = order .. deg: the factors of the order-th derivative."""
    return np.array([math.perm(m, order) for m in range(order, deg + 1)], dtype=float)


_GEMM_WORK = 1 << 17  # m k N of one BLAS call: below OpenBLAS's threading threshold


def _gemm(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a (m, k) @ b (k, N), in pieces small enough that OpenBLAS runs each on the calling
    thread: a threaded call leaves its workers spinning, which on a loaded machine
    slowed everything after it ~3x (verify at 1000 gridpoints: 24 ms against 7 ms)."""
    m, k = a.shape
    N = b.shape[1]
    if m * k * N <= _GEMM_WORK:
        return a @ b
    if N >= m:
        step = max(1, _GEMM_WORK // (m * k))
        out = np.empty((m, N))
        for i in range(0, N, step):
            np.matmul(a, b[:, i : i + step], out=out[:, i : i + step])
        return out
    step = max(1, _GEMM_WORK // (N * k))
    out = np.empty((m, N))
    for i in range(0, m, step):
        np.matmul(a[i : i + step], b, out=out[i : i + step])
    return out


@functools.lru_cache(maxsize=16)
def _bernstein_matrix(d: int) -> np.ndarray:
    """(d+1, d+1): ascending monomial coefficients on [0, 1] to Bernstein coefficients."""
    B = np.zeros((d + 1, d + 1))
    for i in range(d + 1):
        for k in range(i, d + 1):
            B[i, k] = math.comb(k, i) / math.comb(d, i)
    return B


def bernstein_range(g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of polynomials ``g`` (..., d+1) (ascending, theta in
    [0, 1]) over [0, 1]: the extreme Bernstein coefficients."""
    b = _bernstein_t(g)
    return b.min(axis=0), b.max(axis=0)


def _bernstein_t(g: np.ndarray) -> np.ndarray:
    """The Bernstein coefficients of ``g`` (..., d+1), coefficient first: (d+1, ...). One
    2-D product and reductions over the first axis (over the last, short one, NumPy
    is ~15x slower); row 0 is g(0), row d g(1)."""
    k = g.shape[-1]
    gt = np.moveaxis(g, -1, 0).reshape(k, -1)  # no copy for theta_coefficients' views
    return _gemm(_bernstein_matrix(k - 1).T, gt).reshape(k, *g.shape[:-1])


@functools.lru_cache(maxsize=16)
def _quarter_matrix(d: int) -> np.ndarray:
    """(d+1, 4 (d+1)): ascending coefficients on [0, 1] to the Bernstein coefficients of
    the polynomial on each quarter [q/4, (q+1)/4]."""
    mats = []
    for q in range(4):
        # g(q/4 + t/4) in ascending powers of t: binomial shift then scale
        S = np.zeros((d + 1, d + 1))
        for i in range(d + 1):
            for m in range(i + 1):
                S[i, m] = math.comb(i, m) * (q / 4) ** (i - m) * 0.25**m
        mats.append(S @ _bernstein_matrix(d))
    return np.concatenate(mats, axis=1)


def _quarter_range(g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of polynomials g (M, d+1) on [0, 1] from their four quarters' Bernstein
    coefficients (a quarter of the width: about 16x tighter around an extremum)."""
    b = _gemm(_quarter_matrix(g.shape[-1] - 1).T, g.T)  # (4 (d+1), M)
    return b.min(axis=0), b.max(axis=0)


def _polyval(g: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """g (M, d+1) ascending at theta (M, r): (M, r), Horner."""
    out = np.zeros(theta.shape)
    for i in range(g.shape[1] - 1, -1, -1):
        out = out * theta + g[:, i : i + 1]
    return out


def unit_roots(g: np.ndarray, rel: float = 1e-13) -> np.ndarray:
    """Real roots in [0, 1] of polynomials ``g`` (M, d+1) (ascending): (M, d) with NaN
    where a polynomial has fewer. Leading coefficients below ``rel`` of the largest
    are dropped; companion-matrix eigenvalues, batched by degree, then two Newton
    steps."""
    M, k = g.shape
    d = k - 1
    out = np.full((M, max(d, 1)), np.nan)
    if d < 1 or M == 0:
        return out
    scale = np.max(np.abs(g), axis=1)
    big = np.abs(g) > rel * scale[:, None]
    eff = np.where(big.any(axis=1), d - np.argmax(big[:, ::-1], axis=1), 0)
    for e in np.unique(eff):
        e = int(e)
        if e < 1:
            continue
        rows = np.flatnonzero(eff == e)
        p = g[rows, : e + 1]
        if e == 1:
            r = (-p[:, 0] / p[:, 1])[:, None] + 0j
        elif e == 2:  # the quadratic formula, the stable pair (c / q, q / a)
            c0, b1, a2 = p[:, 0], p[:, 1], p[:, 2]
            disc = (b1 * b1 - 4.0 * a2 * c0).astype(complex)
            q = -0.5 * (b1 + np.where(b1 >= 0, 1.0, -1.0) * np.sqrt(disc))
            with np.errstate(divide="ignore", invalid="ignore"):
                r = np.stack([q / a2, np.where(q != 0, c0 / q, 0.0)], axis=1)
        else:
            C = np.zeros((rows.size, e, e))
            C[:, np.arange(1, e), np.arange(e - 1)] = 1.0
            C[:, :, -1] = -p[:, :e] / p[:, e : e + 1]
            r = np.linalg.eigvals(C)
        re = r.real
        ok = (np.abs(r.imag) <= 1e-6 * (1 + np.abs(re))) & (re > -1e-9) & (re < 1 + 1e-9)
        x = np.where(ok, np.clip(re, 0.0, 1.0), np.nan)
        if e <= 2:  # closed forms, accurate to round-off: no polish
            out[rows, :e] = x
            continue
        dp = p[:, 1:] * np.arange(1, e + 1)
        for _ in range(2):  # Newton polish on the polynomial itself
            xv = np.nan_to_num(x, nan=0.5)
            f, df = _polyval(p, xv), _polyval(dp, xv)
            with np.errstate(divide="ignore", invalid="ignore"):
                step = np.where(np.abs(df) > 0, f / df, 0.0)
            x = np.where(np.isfinite(x), np.clip(x - np.clip(step, -1e-3, 1e-3), 0.0, 1.0), np.nan)
        out[rows, :e] = x
    return out


@dataclass(frozen=True)
class PieceRange:
    """Per piece and joint (P, n): the largest and smallest value of one derivative and
    their times (s). Exact (ends and interior extremes) wherever the Bernstein
    bounds reach the thresholds given to ``piece_range``; elsewhere the larger
    (smaller) end value, and the Bernstein bounds say how far it can be off."""

    vmax: np.ndarray
    tmax: np.ndarray
    vmin: np.ndarray
    tmin: np.ndarray
    bmax: np.ndarray
    bmin: np.ndarray


def piece_range(
    pp: Any, order: int, hi_thr: Any = None, lo_thr: Any = None, *, g: np.ndarray | None = None
) -> PieceRange:
    """Extremes of the ``order``-th time derivative of each piece of ``pp``.

    ``hi_thr``, ``lo_thr``: (n,) thresholds: pieces whose Bernstein upper bound
    exceeds ``hi_thr`` (lower bound below ``lo_thr``) get their exact interior
    maximum (minimum); default: each joint's largest (smallest) end value over
    all pieces, which makes the per-joint peak exact.
    """
    if g is None:
        g = theta_coefficients(pp, order)
    _, n, k = g.shape
    x = np.asarray(pp.x, dtype=float)
    h = np.diff(x)
    b = _bernstein_t(g)
    v0, v1 = b[0], b[-1]
    bmin, bmax = b.min(axis=0), b.max(axis=0)
    vmax, vmin = np.maximum(v0, v1), np.minimum(v0, v1)
    thmax = np.where(v1 > v0, 1.0, 0.0)
    thmin = np.where(v1 < v0, 1.0, 0.0)
    if hi_thr is None:
        hi_thr = vmax.max(axis=0)
    if lo_thr is None:
        lo_thr = vmin.min(axis=0)
    need_hi = (bmax > np.asarray(hi_thr)) & (bmax > vmax)
    need_lo = (bmin < np.asarray(lo_thr)) & (bmin < vmin)
    if k > 2 and (need_hi.any() or need_lo.any()):
        # tighter bounds first: the Bernstein coefficients of the four quarters
        pi, ji = np.nonzero(need_hi | need_lo)
        qlo, qhi = _quarter_range(g[pi, ji])
        hthr = np.broadcast_to(np.asarray(hi_thr, dtype=float), (n,))[ji]
        lthr = np.broadcast_to(np.asarray(lo_thr, dtype=float), (n,))[ji]
        need_hi[pi, ji] &= qhi > np.maximum(hthr, vmax[pi, ji])
        need_lo[pi, ji] &= qlo < np.minimum(lthr, vmin[pi, ji])
    need = need_hi | need_lo
    if k > 2 and need.any():
        pi, ji = np.nonzero(need)
        gs = g[pi, ji]
        dg = gs[:, 1:] * np.arange(1, k)
        th = unit_roots(dg)
        val = _polyval(gs, np.nan_to_num(th, nan=0.0))
        val_hi = np.where(np.isfinite(th), val, -np.inf)
        val_lo = np.where(np.isfinite(th), val, np.inf)
        ih, il = np.argmax(val_hi, axis=1), np.argmin(val_lo, axis=1)
        r = np.arange(pi.size)
        mh, ml = val_hi[r, ih], val_lo[r, il]
        up = need_hi[pi, ji] & (mh > vmax[pi, ji])
        dn = need_lo[pi, ji] & (ml < vmin[pi, ji])
        vmax[pi[up], ji[up]] = mh[up]
        thmax[pi[up], ji[up]] = th[r, ih][up]
        vmin[pi[dn], ji[dn]] = ml[dn]
        thmin[pi[dn], ji[dn]] = th[r, il][dn]
    t0 = x[:-1, None]
    return PieceRange(vmax, t0 + thmax * h[:, None], vmin, t0 + thmin * h[:, None], bmax, bmin)


def velocity_roots(
    pp: Any, rest_tol: float = 1e-12, g: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Where a joint velocity changes sign inside a piece: piece indices and theta
    (both (R,)), every joint's crossings together. Ends of pieces are excluded
    (a piece's end is its own sample). A velocity whose Bernstein bounds keep it
    within ``rest_tol`` of the joint's largest speed on one side of zero has no
    crossing that counts (it is at rest there, as ``torque_check`` takes it): a
    piece that ends at rest up to round-off is not searched."""
    if g is None:
        g = theta_coefficients(pp, 1)
    bmin, bmax = bernstein_range(g)
    # in velocity units (theta coefficients are velocity times the piece's duration)
    inv_h = 1.0 / np.maximum(np.diff(np.asarray(pp.x, dtype=float)), 1e-300)[:, None]
    big = np.abs(np.moveaxis(g, -1, 0)).max(axis=0) * inv_h  # (P, n); g is coefficient-first
    tol = rest_tol * big.max(axis=0)
    cand = (bmin * inv_h < -tol) & (bmax * inv_h > tol)
    if not cand.any():
        return np.zeros(0, dtype=int), np.zeros(0)
    pi, ji = np.nonzero(cand)
    th = unit_roots(g[pi, ji])
    keep = np.isfinite(th) & (th > 1e-12) & (th < 1 - 1e-12)
    pieces = np.broadcast_to(pi[:, None], th.shape)[keep]
    return pieces, th[keep]


# ---------------------------------------------------------------- torque


def _pieces_eval(
    g0t: np.ndarray, piece: np.ndarray, h: np.ndarray, theta: np.ndarray, whole: np.ndarray
) -> np.ndarray:
    """q, qd, qdd at local theta (S, k) of pieces ``piece`` (S,) of the ascending theta
    coefficients ``g0t`` (deg+1, P, n) (coefficient first; of the position), ``h``
    (S,) their durations: (3, S, k, n), C-contiguous (each [r] a batch of states for
    ``trajdyn.rne``'s compiled path). Rows where ``whole`` (S,) is set sample the
    whole piece (theta = linspace(0, 1, k)): one product with a fixed matrix; the
    others take the powers of their own theta."""
    d1, n = g0t.shape[0], g0t.shape[2]
    S, k = theta.shape
    out = np.empty((3, S, k, n))
    w = np.flatnonzero(whole)
    if w.size:
        E = _unit_eval_matrix(d1 - 1, k)  # (3 k, d1)
        v = _gemm(E, g0t[:, piece[w]].reshape(d1, -1)).reshape(3, k, w.size, n)
        out[:, w] = v.transpose(0, 2, 1, 3)
    o = np.flatnonzero(~whole)
    if o.size:
        th = theta[o]
        powers = np.empty((o.size, d1, k))  # theta^0 .. theta^deg
        powers[:, 0] = 1.0
        for m in range(1, d1):
            np.multiply(powers[:, m - 1], th, out=powers[:, m])
        g0 = g0t[:, piece[o]].transpose(1, 2, 0).reshape(o.size * n, d1)
        coef = _gemm(g0, _derivative_matrix(d1 - 1, 3)).reshape(o.size, n, 3, d1)
        v = np.matmul(coef.transpose(0, 2, 1, 3).reshape(o.size, 3 * n, d1), powers)
        out[:, o] = v.reshape(o.size, 3, n, k).transpose(1, 0, 3, 2)
    # theta derivatives to time derivatives: 1 / h^r
    out[1] /= h[:, None, None]
    out[2] /= (h * h)[:, None, None]
    return out


@functools.lru_cache(maxsize=32)
def _unit_eval_matrix(deg: int, k: int) -> np.ndarray:
    """(3 k, deg+1): row r k + j takes ascending coefficients in theta to the r-th
    theta derivative at theta = linspace(0, 1, k)[j]."""
    u = np.linspace(0.0, 1.0, k)
    E = np.zeros((3 * k, deg + 1))
    for r in range(3):
        for m in range(r, deg + 1):
            E[r * k : (r + 1) * k, m] = math.perm(m, r) * u ** (m - r)
    return E


@dataclass(frozen=True)
class TorqueCheck:
    """What ``torque_check`` found. Per piece and joint (P, n): ``util`` the largest
    sampled utilisation, ``bound`` the upper bound between samples (>= util);
    per joint (n,): ``peak`` the sampled torque of largest utilisation, its
    ``time`` and utilisation ``peak_util``; ``samples`` the number evaluated."""

    util: np.ndarray
    bound: np.ndarray
    peak: np.ndarray
    time: np.ndarray
    peak_util: np.ndarray
    samples: int


def torque_check(
    robot: Any,
    traj: Trajectory,
    bounds: tuple[np.ndarray, np.ndarray],
    per_piece: int = 11,
    *,
    refinements: int = 6,
    rtol: float = TORQUE_RTOL,
    target: float = 1.0,
    peak_tol: float | None = None,
    coefficients: dict | None = None,
) -> TorqueCheck:
    """Torque utilisation of ``traj`` on ``robot`` against ``bounds`` (lower, upper) (n,).

    See the module docstring: pieces split at velocity zero crossings, one-sided
    friction, ``per_piece`` (odd, >= 3) samples per part and a second-difference
    error bound, refined where the bound crosses ``target (1 + rtol)`` but the
    samples do not. With ``peak_tol``, also where the bound exceeds the joint's
    largest sample by more than that (utilisation), so the reported peak is
    within ``peak_tol`` of the true one. ``coefficients``: ``theta_coefficients`` of
    orders 0 and 1 by order, where the caller has them.
    """
    import trajdyn

    lo, hi = (np.asarray(b, dtype=float) for b in bounds)
    pp = traj.pp
    x = np.asarray(pp.x, dtype=float)
    P, n = x.size - 1, traj.n
    k = max(3, int(per_piece) | 1)
    if coefficients is None:
        c = np.asarray(pp.c, dtype=float)
        hp = _h_powers(pp, c.shape[0])
        coefficients = {r: _theta_coefficients(c, hp, r) for r in (0, 1)}
    g1 = coefficients[1]
    frictionless = not has_friction(robot)
    if frictionless:  # no Coulomb jump: smooth through zero velocity
        rp, rth = np.zeros(0, dtype=int), np.zeros(0)
    else:
        rp, rth = velocity_roots(pp, g=g1)
    # parts: (piece, theta0, theta1) between consecutive cuts of each piece
    cut_p = np.concatenate([np.arange(P), np.arange(P), rp])
    cut_t = np.concatenate([np.zeros(P), np.ones(P), rth])
    order = np.lexsort((cut_t, cut_p))
    cut_p, cut_t = cut_p[order], cut_t[order]
    same = cut_p[1:] == cut_p[:-1]
    part_p = cut_p[:-1][same]
    th0, th1 = cut_t[:-1][same], cut_t[1:][same]
    wide = th1 - th0 > 1e-14
    part_p, th0, th1 = part_p[wide], th0[wide], th1[wide]
    # joint velocity scale for "at rest"
    if not frictionless:
        vscale = np.abs(np.moveaxis(g1, -1, 0)).max(axis=(0, 1))
        vscale /= np.maximum(np.diff(x).max(), 1e-300)
    g0t = np.moveaxis(coefficients[0], -1, 0)  # (deg+1, P, n)
    hh = np.diff(x)
    nparts = part_p.size
    util_store = np.full((nparts, n), -np.inf)
    bound_store = np.full((nparts, n), np.inf)
    peak_u = np.full(n, -np.inf)
    peak = np.zeros(n)
    peak_t = np.zeros(n)
    samples = 0
    lim = target * (1.0 + rtol)
    inv_hi, inv_lo = 1.0 / hi, 1.0 / lo
    inv_abs = np.maximum(inv_hi, -inv_lo)
    todo = np.arange(nparts)
    kk = k
    for _ in range(refinements + 1):
        if todo.size == 0:
            break
        pidx, a0, a1 = part_p[todo], th0[todo], th1[todo]
        theta = a0[:, None] + (a1 - a0)[:, None] * np.linspace(0.0, 1.0, kk)[None, :]
        whole = (a0 == 0.0) & (a1 == 1.0)
        q, qd, qdd = _pieces_eval(g0t, pidx, hh[pidx], theta, whole)  # (S, kk, n) each
        S = pidx.size
        if frictionless:
            qd_f = qd
        else:
            # the sign of the motion inside the part (its middle sample); rest where ~0
            mid = qd[:, kk // 2]  # (S, n)
            s = np.where(np.abs(mid) > 1e-12 * vscale, np.sign(mid), 0.0)[:, None, :]
            qd_f = np.where(np.sign(qd) == s, qd, s * 1e-300)
        tau = trajdyn.rne(robot, q.reshape(-1, n), qd_f.reshape(-1, n), qdd.reshape(-1, n))
        tau = tau.reshape(S, kk, n)
        samples += S * kk
        r = np.maximum(tau * inv_hi, tau * inv_lo)  # (S, kk, n)
        if not frictionless:
            # a joint exactly at rest at a sample (a rest start, where the motion leaves
            # it with some acceleration): the drive's torque at that instant has no
            # friction, the instant after has the friction of the motion; both count
            rest = np.any((qd == 0.0) & (s != 0.0), axis=2)  # (S, kk)
            if rest.any():
                si, ki = np.nonzero(rest)
                # the joints exactly at rest without friction, the others with the
                # motion's (a round-off velocity of the wrong sign at a rest end once
                # gave a joint the opposite Coulomb torque: 118 % of a feasible limit)
                vel = np.where(qd[si, ki] == 0.0, 0.0, qd_f[si, ki])
                plain = trajdyn.rne(robot, q[si, ki], vel, qdd[si, ki])
                r[si, ki] = np.maximum(r[si, ki], np.maximum(plain * inv_hi, plain * inv_lo))
                samples += si.size
        ru = r.max(axis=1)
        # between two samples the torque exceeds the larger by at most
        # delta^2 max|tau''| / 8 ~ |second difference| / 8: per part, the largest
        # sample plus the largest such excess bounds the whole part
        d2 = np.abs(tau[:, 2:] - 2 * tau[:, 1:-1] + tau[:, :-2]).max(axis=1)  # (S, n)
        rb = ru + d2 * inv_abs / 8.0
        util_store[todo] = np.maximum(util_store[todo], ru)
        bound_store[todo] = np.maximum(np.minimum(bound_store[todo], rb), util_store[todo])
        flat = r.reshape(-1, n)
        i = np.argmax(flat, axis=0)
        best = flat[i, np.arange(n)]
        better = best > peak_u
        if better.any():
            si, ki = np.divmod(i, kk)
            tt = x[pidx[si]] + theta[si, ki] * np.diff(x)[pidx[si]]
            peak_u = np.where(better, best, peak_u)
            peak = np.where(better, tau.reshape(-1, n)[i, np.arange(n)], peak)
            peak_t = np.where(better, tt, peak_t)
        again = (bound_store[todo] > lim) & (util_store[todo] <= lim)
        if peak_tol is not None:
            again |= bound_store[todo] > peak_u + peak_tol
        again = np.any(again, axis=1)
        todo = todo[again]
        kk = 2 * kk - 1
    util = np.zeros((P, n))
    bound = np.zeros((P, n))
    if nparts:  # part_p is sorted: each piece's parts are contiguous
        first = np.flatnonzero(np.concatenate([[True], part_p[1:] != part_p[:-1]]))
        util[part_p[first]] = np.maximum.reduceat(util_store, first, axis=0)
        bound[part_p[first]] = np.maximum.reduceat(bound_store, first, axis=0)
    return TorqueCheck(util, bound, peak, peak_t, peak_u, samples)


# ---------------------------------------------------------------- the verifier


@dataclass(frozen=True)
class Verification:
    """What ``verify`` found, per limit kind (``"position"``, ``"velocity"``, ...):

    ``piece_util[kind]``: (P, n) utilisation of each piece (exact for the
    kinematic kinds wherever it can matter, the error bound for torque);
    ``util[kind]``: (n,) peak utilisation per joint; ``time[kind]``: (n,) when;
    ``value[kind]``: (n,) the value there; ``tol[kind]``: the relative
    tolerance; ``samples``: torque samples evaluated. For position, the
    utilisation is 0 at mid-range and 1 at either joint limit.
    """

    piece_util: dict
    util: dict
    time: dict
    value: dict
    tol: dict
    samples: int
    names: tuple

    def violations(self) -> list[tuple[str, int]]:
        """(kind, joint) pairs above 1 + their tolerance."""
        out = []
        for kind, u in self.util.items():
            for j in np.flatnonzero(u > 1.0 + self.tol[kind]):
                out.append((kind, int(j)))
        return out

    @property
    def ok(self) -> bool:
        return not self.violations()

    def message(self) -> str:
        """One line per violation, joints counted from 1 and named."""
        lines = []
        for kind, j in self.violations():
            lines.append(
                f"{kind} of {joint_label(j, self.names)} reaches {self.value[kind][j]:.6g} at "
                f"t = {self.time[kind][j]:.6g} s ({self.util[kind][j]:.4%} of its limit)"
            )
        return "; ".join(lines)


def _kin_util(rng: PieceRange, lo: np.ndarray, hi: np.ndarray, position: bool) -> tuple:
    """(P, n) utilisation from a PieceRange, and per-piece value/time at the worst side."""
    if position:
        mid, half = (hi + lo) / 2, np.maximum((hi - lo) / 2, 1e-300)
        u_hi, u_lo = (rng.vmax - mid) / half, (mid - rng.vmin) / half
    else:
        u_hi, u_lo = rng.vmax / hi, rng.vmin / lo
    top = u_hi >= u_lo
    return (
        np.where(top, u_hi, u_lo),
        np.where(top, rng.vmax, rng.vmin),
        np.where(top, rng.tmax, rng.tmin),
    )


def verify(
    robot: Any,
    traj: Trajectory,
    limits: Limits,
    *,
    per_piece: int | None = None,
    position: bool = True,
    target: float = 1.0,
    kinds: tuple | None = None,
    exact_peak: bool = True,
) -> Verification:
    """Verify ``traj`` against ``limits`` and (with ``robot``, where finite) the robot's
    joint position limits. See the module docstring.

    ``per_piece``: torque samples per piece part (default from ``check``'s
    density). ``target``: every piece whose bound reaches ``target`` times a
    limit gets its exact extreme (torque: is refined until its samples or its
    bound settle against ``target``). ``exact_peak``: also make each joint's
    peak exact (``check``); without it (planners), a piece whose Bernstein
    bound stays within ``target`` (1 + tolerance) is cleared without roots and
    reports its larger end value. ``kinds``: restrict to these limit kinds.
    Jerk: an acceleration jump at a breakpoint is an infinite jerk.
    """
    from planners.check import per_piece as _per_piece

    n = traj.n
    pp = traj.pp
    c = np.asarray(pp.c, dtype=float)
    hp = _h_powers(pp, c.shape[0])
    coef: dict = {}

    def theta_coef(order: int) -> np.ndarray:
        if order not in coef:
            coef[order] = _theta_coefficients(c, hp, order)
        return coef[order]

    piece_util: dict = {}
    util: dict = {}
    when: dict = {}
    value: dict = {}
    tol: dict = {}
    todo: list = []
    if position and robot is not None:
        ql = np.asarray(robot.qlim, dtype=float)
        if np.all(np.isfinite(ql)):
            todo.append(("position", ql[:, 0], ql[:, 1]))
    for kind in ("velocity", "acceleration", "jerk"):
        b = limits.bounds(kind, n)
        if b is not None:
            todo.append((kind, b[0], b[1]))
    for kind, lo, hi in todo:
        if kinds is not None and kind not in kinds:
            continue
        order = _ORDER[kind]
        g = theta_coef(order)
        tgt = target if exact_peak else target * (1.0 + KIN_RTOL)
        if kind == "position":
            hthr, lthr = lo + tgt * (hi - lo), hi - tgt * (hi - lo)
        else:
            hthr, lthr = tgt * hi, tgt * lo
        if exact_peak:
            ends = np.concatenate([g[:, :, 0], g.sum(axis=2)])
            hthr = np.minimum(ends.max(axis=0), hthr)
            lthr = np.maximum(ends.min(axis=0), lthr)
        rng = piece_range(pp, order, hthr, lthr, g=g)
        u, v, t = _kin_util(rng, lo, hi, kind == "position")
        if kind == "jerk":
            from planners.check import _accel_jumps

            jump, jt = _accel_jumps(traj)
            big = jump > 1e-9 * np.maximum(1.0, np.abs(hi))
            j_idx = np.argmax(u, axis=0)
            uj = u[j_idx, np.arange(n)]
            util[kind] = np.where(big, np.inf, uj)
            when[kind] = np.where(big, jt, t[j_idx, np.arange(n)])
            value[kind] = np.where(big, np.inf, v[j_idx, np.arange(n)])
        else:
            j_idx = np.argmax(u, axis=0)
            util[kind] = u[j_idx, np.arange(n)]
            when[kind] = t[j_idx, np.arange(n)]
            value[kind] = v[j_idx, np.arange(n)]
        piece_util[kind] = u
        tol[kind] = KIN_RTOL
    samples = 0
    tb = limits.bounds("torque", n)
    if tb is not None and (kinds is None or "torque" in kinds):
        if robot is None:
            raise ValueError("robot: needed to check torque limits")
        per = per_piece if per_piece is not None else _per_piece(traj)
        tc = torque_check(
            robot,
            traj,
            tb,
            per,
            target=target,
            peak_tol=1e-4 if exact_peak else None,
            coefficients={r: theta_coef(r) for r in (0, 1)},
        )
        piece_util["torque"] = tc.bound
        # the sampled peak (refined to within 1e-4 with exact_peak); the bound where it
        # alone crosses the limit
        bmax = tc.bound.max(axis=0)
        util["torque"] = np.where(
            bmax > 1.0 + TORQUE_RTOL,
            np.maximum(tc.peak_util, bmax),
            (tc.peak_util if exact_peak else np.maximum(tc.peak_util, bmax)),
        )
        when["torque"] = tc.time
        value["torque"] = tc.peak
        tol["torque"] = TORQUE_RTOL
        samples = tc.samples
    return Verification(piece_util, util, when, value, tol, samples, tuple(traj.joint_names))


def infeasible(ver: Verification, planner: str) -> InfeasibleError:
    """The ``InfeasibleError`` for a plan that ``ver`` found over a limit (the first)."""
    kind, j = ver.violations()[0]
    return InfeasibleError(
        f"{planner}: the planned motion breaks its limits: {ver.message()}",
        limit=kind,
        joint=j,
        where=float(ver.time[kind][j]),
    )


def require(robot: Any, traj: Trajectory, limits: Limits, planner: str) -> Verification:
    """``verify`` and raise ``InfeasibleError`` naming what a returned plan would break."""
    ver = verify(robot, traj, limits)
    if not ver.ok:
        raise infeasible(ver, planner)
    traj.info["verified"] = {k: v.tolist() for k, v in ver.util.items()}
    return ver
