"""Geometric joint-space paths q = p(s) through waypoints, evaluated like toppra's interpolators."""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from numpy import polynomial as P
from scipy.interpolate import PchipInterpolator, PPoly
from scipy.linalg import solve_banded

from planners.errors import InfeasibleError

KINDS = ("cubic", "pchip")


def waypoint_array(waypoints: Any, n: int | None = None, name: str = "waypoints") -> np.ndarray:
    """A finite (K, n) float array with K >= 2."""
    try:
        w = np.asarray(waypoints, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a (K, n) array of joint positions") from None
    if w.ndim != 2 or w.shape[0] < 2:
        raise ValueError(f"{name}: expected shape (K, n) with K >= 2, got {w.shape}")
    if n is not None and w.shape[1] != n:
        raise ValueError(f"{name}: expected {n} joints per waypoint, got {w.shape[1]}")
    if not np.isfinite(w).all():
        raise ValueError(f"{name}: contains NaN or infinite values")
    return w


class PiecewisePath:
    """A joint path q = p(s) held as piecewise polynomials in s, read as toppra reads a
    path: ``path(s, order)`` (order 0..3; ``s`` scalar or (N,), out (n,) or (N, n)),
    ``path_interval``, ``duration``, ``eval``/``evald``/``evaldd``. A subclass sets
    ``ss_waypoints`` (the breakpoints' s, from 0) and ``_d`` (p and its first three
    derivatives as ``PPoly``)."""

    ss_waypoints: np.ndarray
    _d: list

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([self.ss_waypoints[0], self.ss_waypoints[-1]])

    @property
    def duration(self) -> float:
        return float(self.ss_waypoints[-1] - self.ss_waypoints[0])

    def __call__(self, path_positions: Any, order: int = 0) -> np.ndarray:
        if order not in (0, 1, 2, 3):
            raise ValueError(f"order: expected 0, 1, 2 or 3, got {order}")
        s = np.asarray(path_positions)
        if s.ndim == 1 and s.dtype == float:
            lib = _sampling()
            fast = self._plain()[order] if lib is not None else None
            if fast is not None:  # scipy's own evaluation without its per-call overhead
                c, x = fast
                d1, P, n = c.shape
                out = np.empty((s.size, n))
                lib.ppval(P, d1, n, s.size, c, x, np.ascontiguousarray(s), out)
                return out
        return self._d[order](path_positions)

    def _plain(self) -> list:
        """Per derivative order, (c, x) of its PPoly where ``_sampling.ppval`` evaluates it
        as scipy does (real float64 coefficients (k, m, n), C-contiguous, increasing
        breakpoints, extrapolated), else None; looked at once (``_d`` is fixed once
        built)."""
        plain = self.__dict__.get("_plain_cache")
        if plain is None:
            plain = [_plain_arrays(pp) for pp in self._d]
            self.__dict__["_plain_cache"] = plain
        return plain

    def eval(self, ss: Any) -> np.ndarray:
        return self(ss, 0)

    def evald(self, ss: Any) -> np.ndarray:
        return self(ss, 1)

    def evaldd(self, ss: Any) -> np.ndarray:
        return self(ss, 2)



def _plain_arrays(pp: PPoly) -> tuple | None:
    c, x = pp.c, pp.x
    ok = (
        pp.extrapolate is True
        and c.ndim == 3
        and c.dtype == float
        and c.flags.c_contiguous
        and x.dtype == float
        and x.flags.c_contiguous
        and x.size >= 2
        and bool(np.all(x[1:] >= x[:-1]))
        and x[-1] > x[0]
    )
    return (c, x) if ok else None


def _sampling() -> Any:
    """``planners.verification.polynomials.compiled_sampling()`` (imported on first use:
    the verification imports this module's users), kept once it has loaded: its
    ``ppval`` gives scipy's values, so whether it runs never changes a result and
    needs no ``TRAJDYN_NO_COMPILE`` look-up per call."""
    if not _SAMPLING:
        from planners.verification.polynomials import compiled_sampling

        lib = compiled_sampling()
        if lib is None:
            return None
        _SAMPLING.append(lib)
    return _SAMPLING[0]


_SAMPLING: list = []


def _derivatives(pp: PPoly, orders: int) -> tuple[list, list]:
    """``pp`` and its derivatives of order 1 .. ``orders``, each ``pp.derivative(k)``'s
    coefficients (the same products: the falling factorials are small integers), and
    each one's (c, x) arrays (read once: scipy's properties convert on every read)."""
    c, x = pp.c, pp.x
    out, arrays = [pp], [(c, x)]
    for nu in range(1, orders + 1):
        if c.shape[0] <= nu:
            d = pp.derivative(nu)
            out.append(d)
            arrays.append((d.c, d.x))
            continue
        c2 = c[:-nu].copy()
        c2 *= _falling(c.shape[0], nu, c2.ndim)
        out.append(PPoly.construct_fast(c2, x, pp.extrapolate))
        arrays.append((c2, x))
    return out, arrays


@functools.lru_cache(maxsize=64)
def _falling(k: int, nu: int, ndim: int) -> np.ndarray:
    """perm(m, nu) for the powers m = k - 1 .. nu (the ``nu``-th derivative's factors of
    descending coefficients), shaped (k - nu, 1, ...) to ``ndim`` axes; read-only."""
    f = np.array([math.perm(m, nu) for m in range(k - 1, nu - 1, -1)], dtype=float)
    f = f.reshape((-1,) + (1,) * (ndim - 1))
    f.flags.writeable = False
    return f


class JointPath(PiecewisePath):
    """A path ``q = p(s)`` through waypoints ``(K, n)``, passing through each exactly.

    ``s`` is the cumulative joint-space chord length (``s_k - s_{k-1} =
    |q_k - q_{k-1}|``, so ``|p'(s)|`` is close to 1) unless ``s`` (K,) is given;
    ``path_interval = (s_0, s_{K-1})``. Waypoints that repeat their predecessor
    are rejected.

    ``kind``:

    - ``"cubic"`` (default): a C2 cubic spline (not-a-knot; two waypoints give
      the straight line, three a parabola). Cubic splines can overshoot between
      waypoints, so with ``qlim`` (n, 2) every joint's extrema between waypoints
      are checked and an overshoot raises ``InfeasibleError`` (use ``"pchip"``).
    - ``"pchip"``: monotone piecewise cubic Hermite (C1), shape-preserving: each
      joint stays between its two neighbouring waypoint values, so it never
      overshoots limits that the waypoints respect. Its curvature jumps at the
      waypoints, which the time-optimal planner handles (gridpoints there).

    ``path(s, order)`` returns ``(n,)`` for a scalar s, ``(N, n)`` for an array,
    for ``order`` 0, 1, 2 (and 3); as ``toppra.SplineInterpolator``, so any
    toppra algorithm takes it. ``pp`` is the underlying scipy ``PPoly``.
    """

    def __init__(
        self,
        waypoints: Any,
        s: Any = None,
        kind: str = "cubic",
        qlim: Any = None,
    ) -> None:
        w = waypoint_array(waypoints)
        if kind not in KINDS:
            raise ValueError(f"kind: expected one of {KINDS}, got {kind!r}")
        steps = np.linalg.norm(w[1:] - w[:-1], axis=1)
        if s is None:
            if (steps <= 1e-12).any():
                k = int(np.flatnonzero(steps <= 1e-12)[0]) + 1
                raise ValueError(f"waypoints: waypoint {k} repeats waypoint {k - 1}")
            s = np.concatenate([[0.0], np.cumsum(steps)])
        else:
            s = np.asarray(s, dtype=float)
            if s.shape != (w.shape[0],) or not np.all(np.isfinite(s)) or np.any(np.diff(s) <= 0):
                raise ValueError(f"s: expected {w.shape[0]} strictly increasing finite values")
        self.waypoints = w
        self.ss_waypoints = s
        self.kind = kind
        # s is finite and strictly increasing, the coefficients finite float64 (k, m, n)
        # and C-contiguous: PPoly's checks hold by construction
        s = np.ascontiguousarray(s, dtype=float)
        if w.shape[0] == 2:
            c = np.stack([(w[1:] - w[:-1]) / (s[1:] - s[:-1])[:, None], w[:-1]])
            pp = PPoly.construct_fast(c, s)
        elif kind == "cubic":
            pp = PPoly.construct_fast(np.ascontiguousarray(not_a_knot(s, w)), s)
        else:
            pc = PchipInterpolator(s, w)
            pp = PPoly(pc.c, pc.x)
        self.pp = pp
        self._d, arrays = _derivatives(pp, 3)
        if kind == "cubic" or w.shape[0] == 2:  # what _plain would find, known here
            self.__dict__["_plain_cache"] = arrays
        self.qlim = None  # the joint limits whose exact extrema were checked, (n, 2)
        if qlim is not None:
            self._check_limits(np.asarray(qlim, dtype=float))
            self.qlim = np.asarray(qlim, dtype=float)

    @property
    def dof(self) -> int:
        return self.waypoints.shape[1]

    def _check_limits(self, qlim: np.ndarray) -> None:
        n = self.dof
        if qlim.shape != (n, 2):
            raise ValueError(f"qlim: expected shape ({n}, 2), got {qlim.shape}")
        lo, hi = qlim[:, 0], qlim[:, 1]
        outside = (self.waypoints < lo) | (self.waypoints > hi)
        if outside.any():  # the first waypoint outside, its first joint outside
            k, j = (int(v[0]) for v in np.nonzero(outside))
            # bad input, not an infeasible timing: no timing moves a waypoint
            raise ValueError(
                f"waypoint {k + 1}: joint {j + 1} at {self.waypoints[k, j]:.6g} is outside "
                f"its limits [{lo[j]:.6g}, {hi[j]:.6g}]"
            )
        qmin, qmax, smin, smax = self.extrema()
        if not ((qmin < lo) | (qmax > hi)).any():
            return
        for j in range(n):
            for val, s_at, over in (
                (qmin[j], smin[j], qmin[j] < lo[j]),
                (qmax[j], smax[j], qmax[j] > hi[j]),
            ):
                if over:
                    seg = int(np.searchsorted(self.ss_waypoints, s_at, side="right")) - 1
                    raise InfeasibleError(
                        f"path: the {self.kind} spline overshoots joint {j + 1}'s limits "
                        f"[{lo[j]:.6g}, {hi[j]:.6g}] between waypoints {seg + 1} and {seg + 2} "
                        f"(reaches {val:.6g} at s = {s_at:.6g}); use kind='pchip' "
                        "(shape-preserving) or add waypoints",
                        limit="position",
                        joint=j,
                        where=float(s_at),
                    )

    def extrema(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per joint: min and max of p_j(s) over the path and the s where they occur."""
        n = self.dof
        plain = self._plain()[0]
        c, x = plain if plain is not None else (self.pp.c, self.pp.x)
        if c.shape[0] <= 4:
            return _cubic_extrema(self.pp, arrays=(c, x))
        qmin, qmax = np.empty(n), np.empty(n)
        smin, smax = np.empty(n), np.empty(n)
        for j in range(n):
            pj = PPoly(c[:, :, j], x)
            cand = [x]
            roots = pj.derivative().roots(extrapolate=False)
            if roots.size:
                cand.append(roots[np.isfinite(roots)])
            ss = np.concatenate(cand)
            vals = pj(ss)
            i, k = int(np.argmin(vals)), int(np.argmax(vals))
            qmin[j], smin[j], qmax[j], smax[j] = vals[i], ss[i], vals[k], ss[k]
        return qmin, qmax, smin, smax


def not_a_knot(s: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The coefficients (4, K - 1, n) of the C2 not-a-knot cubic spline through
    waypoints ``w`` (K, n) at ``s`` (K,), K >= 3, as ``scipy.interpolate.CubicSpline(s,
    w, bc_type="not-a-knot").c`` (three waypoints: the parabola through them).

    The same equations as scipy's for the slopes m at the waypoints: continuity of
    the second derivative at each inner waypoint, and of the third at the second
    and the last but one, 3 (dx_k slope_{k-1} + dx_{k-1} slope_k) =
    dx_k m_{k-1} + 2 (dx_{k-1} + dx_k) m_k + dx_{k-1} m_{k+1}; solved densely for
    a few waypoints (``numpy.linalg.solve``: scipy's small dense solve costs
    ~5 ms per call on some machines, more than the whole plan), banded beyond."""
    dx = s[1:] - s[:-1]
    slope = (w[1:] - w[:-1]) / dx[:, None]
    K = s.size
    if K == 3:  # the parabola: m_0 + m_1 = 2 slope_0, m_1 + m_2 = 2 slope_1
        d0, d1 = float(dx[0]), float(dx[1])
        A = np.array([[1.0, 1.0, 0.0], [d1, 2 * (d0 + d1), d0], [0.0, 1.0, 1.0]])
        b = np.empty((3, w.shape[1]))
        np.multiply(slope[0], 2.0, out=b[0])
        np.multiply(slope[1], d0, out=b[1])
        b[1] += d1 * slope[0]
        b[1] *= 3.0
        np.multiply(slope[1], 2.0, out=b[2])
        m = np.linalg.solve(A, b)
    else:
        band = np.zeros((3, K))  # solve_banded's (upper, diagonal, lower) rows
        band[1, 1:-1] = 2 * (dx[:-1] + dx[1:])
        band[0, 2:] = dx[:-1]
        band[-1, :-2] = dx[1:]
        b = np.empty_like(w)
        b[1:-1] = 3 * (dx[1:, None] * slope[:-1] + dx[:-1, None] * slope[1:])
        d0, d1 = s[2] - s[0], s[-1] - s[-3]
        band[1, 0], band[0, 1] = dx[1], d0
        b[0] = ((dx[0] + 2 * d0) * dx[1] * slope[0] + dx[0] ** 2 * slope[1]) / d0
        band[1, -1], band[-1, -2] = dx[-2], d1
        b[-1] = (dx[-1] ** 2 * slope[-2] + (2 * d1 + dx[-1]) * dx[-2] * slope[-1]) / d1
        if K <= 64:
            A = np.diag(band[1]) + np.diag(band[0, 1:], 1) + np.diag(band[-1, :-1], -1)
            m = np.linalg.solve(A, b)
        else:
            m = solve_banded((1, 1), band, b, overwrite_ab=True, check_finite=False)
    h = dx[:, None]
    t = m[:-1] + m[1:]
    t -= 2 * slope
    t /= h
    out = np.empty((4, *slope.shape))
    np.divide(t, h, out=out[0])
    np.subtract(slope, m[:-1], out=out[1])
    out[1] /= h
    out[1] -= t
    out[2] = m[:-1]
    out[3] = w[:-1]
    return out


def _cubic_extrema(
    pp: PPoly, compiled: bool = True, arrays: tuple | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``JointPath.extrema`` for pieces of degree <= 3, all joints at once: the candidates
    are the breakpoints and the roots of each piece's quadratic derivative inside it.
    ``compiled``: in C where ``planners/verification/_sampling.c`` builds (the same
    operations, bit for bit), else NumPy. ``arrays``: ``pp``'s (c, x) where the caller
    holds them."""
    from planners.verification.polynomials import compiled_sampling

    c, x = (pp.c, pp.x) if arrays is None else arrays
    c = np.asarray(c, dtype=float)
    x = np.asarray(x, dtype=float)
    lib = compiled_sampling() if compiled else None
    if lib is not None:
        out = tuple(np.empty(c.shape[2]) for _ in range(4))
        d1, P, n = c.shape
        lib.cubic_extrema(P, d1, n, np.ascontiguousarray(c), np.ascontiguousarray(x), *out)
        return out
    cc = np.zeros((4, *c.shape[1:]))
    cc[4 - c.shape[0] :] = c  # (4, P, n), descending powers of the offset d into a piece
    h = (x[1:] - x[:-1])[:, None]
    A, B, C = 3.0 * cc[0], 2.0 * cc[1], cc[2]  # p' = A d^2 + B d + C
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = B * B - 4.0 * A * C
        sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
        qq = -0.5 * (B + np.where(B >= 0, 1.0, -1.0) * sq)  # the stable pair q / A, C / q
        quad = A != 0
        r1 = np.where(quad, qq / A, np.where(B != 0, -C / B, np.nan))
        r2 = np.where(quad, C / qq, np.nan)
    d = np.stack([np.zeros_like(A), r1, r2])  # (3, P, n)
    d = np.where(np.isfinite(d) & (d >= 0) & (d <= h), d, 0.0)
    vals = ((cc[0] * d + cc[1]) * d + cc[2]) * d + cc[3]
    at = x[:-1, None] + d
    last = ((cc[0, -1] * h[-1] + cc[1, -1]) * h[-1] + cc[2, -1]) * h[-1] + cc[3, -1]  # the end
    vals = np.concatenate([vals.reshape(-1, c.shape[2]), last[None]])
    at = np.concatenate([at.reshape(-1, c.shape[2]), np.full((1, c.shape[2]), x[-1])])
    i, k = np.argmin(vals, axis=0), np.argmax(vals, axis=0)
    j = np.arange(c.shape[2])
    return vals[i, j], vals[k, j], at[i, j], at[k, j]


def as_ppoly(path: Any) -> PPoly | None:
    """The path's piecewise polynomial in s, where it exposes one exactly."""
    if isinstance(path, JointPath):
        return path.pp
    cspl = getattr(path, "cspl", None)
    if isinstance(cspl, PPoly):
        return PPoly(cspl.c, cspl.x)
    if isinstance(path, PPoly):
        return path
    coeff = getattr(path, "coeff", None)  # toppra's PolynomialPath: one polynomial in s
    if coeff is not None and hasattr(path, "s_start") and hasattr(path, "s_end"):
        c = np.atleast_2d(np.asarray(coeff, dtype=float))  # (n, deg + 1), ascending in s
        s0, s1 = float(path.s_start), float(path.s_end)
        # re-expand about s0: PPoly's pieces are polynomials in s - s0
        local = np.stack([P.Polynomial(ci)(P.Polynomial([s0, 1.0])).coef for ci in c])
        local = np.pad(local, ((0, 0), (0, c.shape[1] - local.shape[1])))
        return PPoly(local[:, ::-1].T[:, None, :], np.array([s0, s1]))
    return None


def hermite_resample(path: Any, gridpoints: np.ndarray) -> PPoly:
    """A quintic Hermite PPoly in s matching p, p', p'' of ``path`` at ``gridpoints``.

    For interpolators that expose no polynomial pieces: error O(h^6) in the
    grid spacing h (with a fine grid, round-off level for smooth paths).
    """
    s = np.asarray(gridpoints, dtype=float)
    p0, p1, p2 = (np.atleast_2d(path(s, k)) for k in (0, 1, 2))
    h = (s[1:] - s[:-1])[:, None]
    y0, y1 = p0[:-1], p0[1:]
    v0, v1 = p1[:-1] * h, p1[1:] * h
    a0, a1 = p2[:-1] * h**2, p2[1:] * h**2
    # quintic on t in [0, 1] with given value, slope, curvature at both ends
    c0, c1, c2 = y0, v0, a0 / 2
    c3 = 10 * (y1 - y0) - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1
    c4 = -15 * (y1 - y0) + 8 * v0 + 7 * v1 + 1.5 * a0 - a1
    c5 = 6 * (y1 - y0) - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1
    coefs = np.stack([c5 / h**5, c4 / h**4, c3 / h**3, c2 / h**2, c1 / h, c0])
    return PPoly(coefs, s)
