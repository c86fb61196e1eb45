"""Ranges and roots of polynomial pieces, batched: the exact kinematic extremes.

On each piece of a ``Trajectory`` (local time tau = h theta, theta in [0, 1]) the
r-th derivative is a polynomial g(theta). Its Bernstein coefficients on [0, 1]
bound its range (the convex-hull property), so most pieces are cleared by one
batched matrix product; on the others the extremes are the values at the ends and
at the real roots of g' in (0, 1), found as the eigenvalues of the companion
matrices (batched by degree). The peaks are exact to round-off, not sampled.

The torque samples' states, utilisations and error bounds run in C where a
compiler works (``compiled_sampling``: ``planners/verification/_sampling.c``,
built into trajdyn's cache at first use), else in NumPy; the two agree to
round-off (``tests/test_verification_native.py``).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any, NamedTuple

import numpy as np

from planners.trajectory import _derivative_matrix
from trajdyn import native

_SOURCE = Path(__file__).with_name("_sampling.c")
_LOADED: list[ModuleType | None] = []


def compiled_sampling() -> ModuleType | None:
    """The C loops of ``planners/verification/_sampling.c`` (torque sample states,
    utilisations and error bounds), compiled into trajdyn's cache at first use
    (``trajdyn.native.load_source``); ``None`` where no C compiler works or
    ``TRAJDYN_NO_COMPILE`` is set: the NumPy code runs instead."""
    if native.disabled():
        return None
    if not _LOADED:
        _LOADED.append(
            native.load_source("_sampling", native.c_source("_sampling", _SOURCE.read_text()))
        )
    return _LOADED[0]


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
    # ascending order copied first: a product over a reversed view runs ~2x slower
    asc = np.ascontiguousarray(c[deg - order :: -1])
    return (asc * f[:, :, None]).transpose(1, 2, 0)


@functools.lru_cache(maxsize=64)
def _perm(deg: int, order: int) -> np.ndarray:
    """perm(m, order) for m = order .. deg: the factors of the order-th derivative."""
    return np.array([math.perm(m, order) for m in range(order, deg + 1)], dtype=float)


def reduce2(ufunc: np.ufunc, a: np.ndarray, axis: int) -> np.ndarray:
    """``ufunc.reduce(a, axis)`` of a 2-D array through its contiguous transpose: the same
    values for the exact reductions (max, min, any, all, NaN propagating alike), but NumPy
    2 reduces a 2-D array with a short axis 3-7x slower in its own layout (measured,
    NumPy 2.4: a (1902, 6) max over axis 0 in 62 us, through the transpose in 11 us;
    over axis 1 of (317, 6), 16 us against 4 us)."""
    return ufunc.reduce(np.ascontiguousarray(a.T), axis=1 - axis)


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


class PieceArrays(NamedTuple):
    """A PPoly's coefficients ``c`` (deg+1, P, n) and breakpoints ``x`` (P + 1,) as
    arrays, read once: what the functions here read of a ``pp`` (scipy's ``.c`` and
    ``.x`` convert on every read); any of them takes it in place of the PPoly."""

    c: np.ndarray
    x: np.ndarray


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
    pp: Any,
    order: int,
    hi_thr: Any = None,
    lo_thr: Any = None,
    *,
    g: np.ndarray | None = None,
    compiled: bool = True,
) -> PieceRange:
    """Extremes of the ``order``-th time derivative of each piece of ``pp``.

    ``hi_thr``, ``lo_thr``: (n,) thresholds: pieces whose Bernstein upper bound
    exceeds ``hi_thr`` (lower bound below ``lo_thr``) get their exact interior
    maximum (minimum); default: each joint's largest (smallest) end value over
    all pieces, which makes the per-joint peak exact. ``g``: the pieces'
    ``theta_coefficients`` of that order where the caller has them. ``compiled``:
    the end values and Bernstein bounds of every piece in C where it builds
    (``compiled_sampling``; the same to round-off), else NumPy; only the pieces that
    need their interior extremes build their coefficients then.
    """
    x = np.asarray(pp.x, dtype=float)
    h = x[1:] - x[:-1]
    lib = compiled_sampling() if compiled else None
    if lib is not None:
        c = np.ascontiguousarray(pp.c, dtype=float)
        d1, P, n = c.shape
        k = max(d1 - order, 1)
        vmax, vmin, thmax, thmin, bmax, bmin = (np.empty((P, n)) for _ in range(6))
        lib.ranges(P, d1, n, order, c, h, vmax, vmin, thmax, thmin, bmax, bmin)
    else:
        if g is None:
            g = theta_coefficients(pp, order)
        _, n, k = g.shape
        b = _bernstein_t(g)
        v0, v1 = b[0], b[-1]
        bmin, bmax = b.min(axis=0), b.max(axis=0)
        vmax, vmin = np.maximum(v0, v1), np.minimum(v0, v1)
        thmax = np.where(v1 > v0, 1.0, 0.0)
        thmin = np.where(v1 < v0, 1.0, 0.0)
    if hi_thr is None:
        hi_thr = reduce2(np.maximum, vmax, 0)
    if lo_thr is None:
        lo_thr = reduce2(np.minimum, vmin, 0)
    need_hi = (bmax > np.asarray(hi_thr)) & (bmax > vmax)
    need_lo = (bmin < np.asarray(lo_thr)) & (bmin < vmin)
    if k > 2 and (need_hi.any() or need_lo.any()):
        # tighter bounds first: the Bernstein coefficients of the four quarters
        pi, ji = np.nonzero(need_hi | need_lo)
        qlo, qhi = _quarter_range(_rows_of(pp, order, g, pi, ji))
        hthr = np.broadcast_to(np.asarray(hi_thr, dtype=float), (n,))[ji]
        lthr = np.broadcast_to(np.asarray(lo_thr, dtype=float), (n,))[ji]
        need_hi[pi, ji] &= qhi > np.maximum(hthr, vmax[pi, ji])
        need_lo[pi, ji] &= qlo < np.minimum(lthr, vmin[pi, ji])
    need = need_hi | need_lo
    if k > 2 and need.any():
        pi, ji = np.nonzero(need)
        gs = _rows_of(pp, order, g, pi, ji)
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


def _rows_of(
    pp: Any, order: int, g: np.ndarray | None, pi: np.ndarray, ji: np.ndarray
) -> np.ndarray:
    """The ``theta_coefficients`` (M, deg + 1 - order) of pieces ``pi`` and joints ``ji``
    (M,): rows of ``g`` where given, else built for those alone."""
    if g is not None:
        return g[pi, ji]
    c = np.asarray(pp.c, dtype=float)
    deg = c.shape[0] - 1
    if order > deg:
        return np.zeros((pi.size, 1))
    h = np.diff(np.asarray(pp.x, dtype=float))[pi]
    hp = h[:, None] ** np.arange(deg + 1 - order)
    return c[deg - order :: -1, pi, ji].T * (_perm(deg, order) * hp)


def velocity_roots(
    pp: Any, rest_tol: float = 1e-12, g: np.ndarray | None = None, compiled: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Where a joint velocity changes sign inside a piece: piece indices and theta
    (both (R,)), every joint's crossings together. Ends of pieces are excluded
    (a piece's end is its own sample). A velocity whose Bernstein bounds keep it
    within ``rest_tol`` of the joint's largest speed on one side of zero has no
    crossing that counts (it is at rest there, as ``torque_check`` takes it): a
    piece that ends at rest up to round-off is not searched. ``g``: the pieces'
    ``theta_coefficients`` of order 1 where at hand. ``compiled``: the Bernstein
    bounds in C where ``_sampling.c`` builds (the same sums in a fixed order rather
    than one BLAS product: equal to round-off), else NumPy."""
    pieces, theta, _ = velocity_scan(pp, rest_tol, g, compiled)
    return pieces, theta


def velocity_scan(
    pp: Any, rest_tol: float = 1e-12, g: np.ndarray | None = None, compiled: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``velocity_roots`` and each piece's and joint's largest |theta coefficient| of
    the velocity (P, n) (``theta_coefficients(pp, 1)``'s, bit for bit)."""
    x = np.asarray(pp.x, dtype=float)
    h = x[1:] - x[:-1]
    lib = compiled_sampling() if compiled else None
    if lib is not None:
        c = np.ascontiguousarray(pp.c, dtype=float)
        d1, P, n = c.shape
        bmin, bmax, amax = (np.empty((P, n)) for _ in range(3))
        lib.velocity_bounds(P, d1, n, c, x, bmin, bmax, amax)
    else:
        if g is None:
            g = theta_coefficients(pp, 1)
        bmin, bmax = bernstein_range(g)
        amax = np.abs(np.moveaxis(g, -1, 0)).max(axis=0)  # (P, n); g is coefficient-first
    # in velocity units (theta coefficients are velocity times the piece's duration)
    inv_h = 1.0 / np.maximum(h, 1e-300)[:, None]
    big = amax * inv_h
    tol = rest_tol * reduce2(np.maximum, big, 0)
    cand = (bmin * inv_h < -tol) & (bmax * inv_h > tol)
    if not cand.any():
        return np.zeros(0, dtype=int), np.zeros(0), amax
    pi, ji = np.nonzero(cand)
    if g is not None:
        rows = g[pi, ji]
    else:  # those rows of theta_coefficients(pp, 1), the same products
        c = np.asarray(pp.c, dtype=float)
        deg = c.shape[0] - 1
        f = _perm(deg, 1)[:, None] * _h_powers(pp, c.shape[0])[:deg]
        rows = (c[deg - 1 :: -1, pi, ji] * f[:, pi]).T
    th = unit_roots(rows)
    keep = np.isfinite(th) & (th > 1e-12) & (th < 1 - 1e-12)
    pieces = np.broadcast_to(pi[:, None], th.shape)[keep]
    return pieces, th[keep], amax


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
