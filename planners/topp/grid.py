"""TOPP gridpoints: uniform, explicit or chosen where the duration needs them."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from planners.path import as_ppoly
from planners.topp.timelaw import in_sorted, sorted_union


def make_gridpoints(path: Any, gridpoints: Any) -> np.ndarray:
    """Gridpoints: an explicit increasing array, or a count spread uniformly over the
    path interval with the path's own breakpoints (its waypoints) added."""
    s0, s1 = (float(x) for x in path.path_interval)
    if np.ndim(gridpoints) == 0:
        N = int(gridpoints)
        if N < 2:
            raise ValueError(f"gridpoints: expected at least 2, got {gridpoints}")
        gp = _linspace(s0, s1, N)
        pp = as_ppoly(path)
        if pp is not None:
            # the path's breakpoints join the grid (each grid interval then lies on
            # one polynomial piece); a uniform point closer than a hundredth of the
            # spacing to one of them is dropped
            bx = np.asarray(pp.x, dtype=float)
            bx = bx[(bx > s0) & (bx < s1)]
            near = np.zeros(gp.size, dtype=bool)
            if bx.size:
                j = np.minimum(np.maximum(np.searchsorted(bx, gp), 1), bx.size) - 1
                gap = np.minimum(
                    np.abs(gp - bx[j]), np.abs(gp - bx[np.minimum(j + 1, bx.size - 1)])
                )
                near = gap <= 1e-2 * (s1 - s0) / N
                near[[0, -1]] = False
            gp = sorted_union(gp[~near], bx)
        return gp
    gp = np.asarray(gridpoints, dtype=float)
    if gp.ndim != 1 or gp.size < 2 or np.any((gp[1:] - gp[:-1]) <= 0):
        raise ValueError("gridpoints: expected a count or a strictly increasing array")
    if abs(gp[0] - s0) > 1e-12 or abs(gp[-1] - s1) > 1e-12:
        raise ValueError(f"gridpoints: must span the path interval [{s0}, {s1}]")
    gp = gp.copy()
    gp[0], gp[-1] = s0, s1
    return gp


def _linspace(s0: float, s1: float, N: int) -> np.ndarray:
    """``np.linspace(s0, s1, N)`` (N >= 2) for floats, its operations in its order
    without its dispatch: k step + s0 with step = (s1 - s0) / (N - 1), the last s1."""
    y = np.arange(N, dtype=float)
    delta = s1 - s0
    step = delta / (N - 1)
    if step == 0:  # numpy's denormal case
        y /= N - 1
        y *= delta
    else:
        y *= step
    y += s0
    y[-1] = s1
    return y


AUTO_START = 201  # gridpoints of the estimating solve
AUTO_TOLERANCE = 6e-4  # the local split's target excess (it over-delivers: 0.01-0.06 %)
AUTO_MAX = 4001
# "auto" with a jerk limit (planners.topp.third_order: an LP per plan)
THIRD_ORDER_GRIDPOINTS = 400


def auto_gridpoints(
    path: Any,
    grid: Callable[[int], np.ndarray],
    coefficients: Callable[[np.ndarray], dict | None],
    topp_sd: Callable[[np.ndarray, dict | None, np.ndarray], tuple[np.ndarray, np.ndarray]],
) -> tuple[np.ndarray, dict | None, dict]:
    """Gridpoints where the duration needs them, for a duration within about 0.1 %
    of the converged one (the limit of ever finer grids).

    TOPP-RA's interpolation discretization holds u = sdd constant over each
    interval with the constraints at both of its ends (and, when verifying, the
    velocity limit also inside each interval), which costs time: T(N) ~ T* + C / N
    overall. A uniform grid of ``AUTO_START`` points (the waypoints and friction
    reversals added, ``grid``) and its every other point (the same coefficients,
    no new dynamics) measure where: loss_j, the coarse time of coarse interval j
    less the fine time of its two halves. Splitting those halves into m_j parts
    each brings their excess to about loss_j / m_j; m_j ~ sqrt(loss_j) minimises
    the points for a total of ``AUTO_TOLERANCE`` T (at most ``AUTO_MAX``). The
    grid never gets coarser than the uniform one. Measured (``python -m
    benchmarks.planning --default-grid``): 281-423 points, 0.007-0.06 % over
    the converged duration on the benchmark arms and a Puma with friction. Why split
    intervals rather than re-grid: equidistributing the measured excess over fewer
    points leaves sparse stretches that lose more time than the estimate says (2-30 %
    over), and refining uniformly to the estimate needs 2-10x the points for the same
    accuracy. ``coefficients(gp)``: the torque coefficients (None without
    torque limits);
    ``topp_sd(gp, coef, keep)``: TOPP-RA's path velocities with the plan's bounds on
    ``gp`` and on its sub-grid ``gp[keep]`` (the same rows at the kept gridpoints;
    ``coef`` those of ``gp``). Returns the
    gridpoints, their coefficients and ``info``: the estimated excess of the uniform
    grid and (``"_x_first"``) the first pass's x = sd^2 on the returned grid (the
    uniform grid's, linear in s in between): the viscous tangent pass starts from it
    rather than from a first pass of its own.
    """
    gp = grid(AUTO_START)
    coef = coefficients(gp)
    keep = np.zeros(gp.size, dtype=bool)
    keep[::2] = True
    keep[-1] = True
    pp = as_ppoly(path)
    if pp is not None:  # the waypoints stay in the coarse grid too
        keep[in_sorted(gp, np.asarray(pp.x, dtype=float))] = True
    sd_f, sd_c = topp_sd(gp, coef, keep)
    with np.errstate(divide="ignore"):  # the intervals' times, _duration's terms
        dt_f = 2 * (gp[1:] - gp[:-1]) / (sd_f[:-1] + sd_f[1:])
        dt_c = 2 * np.diff(gp[keep]) / (sd_c[:-1] + sd_c[1:])
    T, T_coarse = float(np.sum(dt_f)), float(np.sum(dt_c))
    if not (np.isfinite(T) and T > 0 and np.isfinite(T_coarse)):
        return gp, coef, {"grid_estimate": None, "grid_tolerance": AUTO_TOLERANCE, "_x_first": None}
    estimate = max(0.0, (T_coarse - T) / T)
    pair = np.cumsum(keep)[:-1] - 1  # the coarse interval of each fine one
    loss = np.maximum(dt_c - np.bincount(pair, weights=dt_f, minlength=dt_c.size), 0.0)
    root = np.sqrt(loss)
    m = np.ceil(root * np.sum(root) / (AUTO_TOLERANCE * T))[pair]
    m = np.maximum(m, 1)
    m = np.maximum(1, np.floor(m / max(1.0, float(np.sum(m)) / AUTO_MAX))).astype(int)
    x_first = sd_f**2
    if (m > 1).any():
        frac = (np.arange(m.sum()) - np.repeat(np.cumsum(m) - m, m)) / np.repeat(m, m)
        gp_new = np.append(np.repeat(gp[:-1], m) + frac * np.repeat(gp[1:] - gp[:-1], m), gp[-1])
        x_first = np.interp(gp_new, gp, x_first)  # x is linear in s between gridpoints
        coef = coefficients(gp_new)
        gp = gp_new
    info = {"grid_estimate": estimate, "grid_tolerance": AUTO_TOLERANCE, "_x_first": x_first}
    return gp, coef, info



def _duration(gp: np.ndarray, sd: np.ndarray) -> float:
    v = sd[:-1] + sd[1:]
    with np.errstate(divide="ignore"):
        return float(np.sum(2 * (gp[1:] - gp[:-1]) / v))


