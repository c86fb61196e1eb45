"""Time-optimal path parametrization (TOPP-RA) under joint velocity, acceleration and
torque limits, with the torque coefficients from batched trajdyn.

The two TOPP-RA passes run in ``planners.reachability`` (vectorised over the
gridpoints; the default ``solver="trajdyn"``) or in toppra's own ``TOPPRA``
(``solver="seidel"`` or another toppra solver wrapper) on the same constraints:
the profiles agree to round-off (tests/test_planners_reach.py), ours in a
quarter of the time.

Along a path q = p(s) with path velocity sd and x = sd^2, u = sdd:

    qd = p' sd,   qdd = p' u + p'' x,
    tau = a(s) u + b(s) x + c(s) + beta(s) sd,

    a = M(p) p'                       = rne0(p, 0, p')
    b = M(p) p'' + C(p, p') p'        = rne0(p, p', p'')
    c = G(p) + Tc(sign p')            (gravity and Coulomb friction: fixed along the path)
    beta = B p'                       (viscous friction, linear in sd, not in x)

with ``rne0`` the RNE of the frictionless robot without gravity (motor inertia
kept): ``trajdyn.path_torque`` gives a, b and G in one batched call.

Viscous friction is not linear in (u, x) (toppra issue 92). It is bounded
soundly by linear functions of x: sqrt is concave, so its tangent at any
x0 > 0, ``sd <= (sqrt(x0) + x / sqrt(x0)) / 2``, is a global upper bound, and
its chord on [0, x_max] (x_max from the velocity limit) a lower bound,
``sd >= x / sqrt(x_max)``. The torque's upper row takes whichever bound
over-estimates beta sd, the lower row whichever under-estimates it, so every
pass is conservative. A first pass without viscous friction gives x0; the
second pass re-solves with tangents at that x0, tight where the profile stays
near it (``viscous_passes`` sets the number of tangent passes).

Output parametrizer (``planners.parametrize``): constant acceleration over each
grid interval, as toppra's ``ParametrizeConstAccel`` (its spline parametrizer
is known to violate the constraints, toppra issues 41, 56, 150), composed
exactly with the path, and a quintic time law on the intervals that cruise at
the velocity limit; the returned ``Trajectory`` is exactly q(p(s(t))). The
default grid is chosen where the duration needs it (``auto_gridpoints``).
TOPP-RA enforces the
constraints at the gridpoints (interpolation discretization: both ends of each
interval); between them they can be exceeded slightly. With ``verify`` (the
default) the passes hold every limit 1e-4 inside and the velocity bound of
each gridpoint is lowered so that the joint velocities also hold at each
interval's quarter points (``_between``), which removes most of those
overshoots; then
``planners.verify`` checks the output exactly (kinematic extremes from the
roots of each piece's derivative; torque with one-sided friction at every
velocity zero crossing and an error bound between samples), and an interval
that still exceeds a limit is repaired locally: the limit is tightened at its
two gridpoints by what it was exceeded by and a window of gridpoints around
it is re-solved with the profile outside kept (``_repair``; issue 16 D: a
uniform slow-down cost 1.7 % for a 0.56 % overshoot at one place). Where a
joint velocity changes sign inside the path (p'_j(s) = 0), that path position
becomes a gridpoint and its torque rows take the worse Coulomb sign of the
two sides (issue 16 C). The returned trajectory passes the verifier or the
planner raises ``InfeasibleError``; a rest at either end is exact (zero
velocity, ``trajectory.exact_rest``), so the torque there is gravity and
inertia only, without a round-off sign switching on Coulomb friction.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import toppra.algorithm as talgo
import toppra.constraint as tc
from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate

import trajdyn
from planners import reachability
from planners.limits import InfeasibleError, Limits
from planners.parametrize import _parametrize, parametrize  # noqa: F401  (parametrize: API)
from planners.path import JointPath, as_ppoly
from planners.repair import repair
from planners.trajectory import Trajectory, exact_rest
from planners.verify import has_friction, joint_label

_MARGIN = 1e-4  # plan this far inside every limit when verifying (see _repair)

SOLVERS = ("trajdyn", "seidel", "hotqpoases", "qpoases", "ecos", "cvxpy")  # ours, then toppra's
_DISCRETIZATION = {
    "interpolation": tc.DiscretizationType.Interpolation,
    "collocation": tc.DiscretizationType.Collocation,
}


class TorqueCoefficients(tc.LinearConstraint):
    """A toppra constraint with precomputed coefficients at the gridpoints.

    ``a``, ``b``, ``c``: (N + 1, m); the constraint is ``F (a u + b x + c) <= g``
    with the constant ``F`` (k, m) and ``g`` (k,). Built for one gridpoint array
    only: ``compute_constraint_params`` raises if asked for another.
    """

    def __init__(
        self,
        gridpoints: np.ndarray,
        a: np.ndarray,
        b: np.ndarray,
        c: np.ndarray,
        F: np.ndarray,
        g: np.ndarray,
        discretization: str = "interpolation",
    ) -> None:
        super().__init__()
        self.gridpoints = np.asarray(gridpoints, dtype=float)
        self.a, self.b, self.c, self.F, self.g = a, b, c, F, g
        self.dof = a.shape[1]
        self.identical = True
        self.set_discretization_type(_DISCRETIZATION[discretization])

    def compute_constraint_params(self, path: Any, gridpoints: np.ndarray, *args, **kwargs):
        gp = np.asarray(gridpoints, dtype=float)
        if gp.shape != self.gridpoints.shape or not np.allclose(gp, self.gridpoints, 0, 1e-12):
            raise ValueError("TorqueCoefficients: built for other gridpoints")
        if self.discretization_type == tc.DiscretizationType.Collocation:
            return self.a, self.b, self.c, self.F, self.g, None, None
        return canlinear_colloc_to_interpolate(
            self.a, self.b, self.c, self.F, self.g, None, None, gp, identical=True
        )


def torque_coefficients(
    robot: Any, path: Any, gridpoints: np.ndarray, reuse: tuple | None = None
) -> dict:
    """a, b, c, beta (N + 1, n) of the torque along ``path`` at ``gridpoints`` (see module doc).

    Two batched trajdyn calls: ``path_torque`` (a, b and gravity from one
    kernel) and ``friction`` at p' and 2 p' (viscous and Coulomb apart).
    ``reuse``: (gridpoints, coefficients) of an earlier call; the gridpoints they
    share are copied, only the others evaluated (the auto grid's refinement).
    """
    gp = np.asarray(gridpoints, dtype=float)
    if reuse is None:
        raw = _raw_coefficients(robot, path, gp)
    else:
        gp_old, old = reuse
        j = np.minimum(np.searchsorted(gp_old, gp), gp_old.size - 1)
        hit = gp_old[j] == gp
        fresh = _raw_coefficients(robot, path, gp[~hit]) if not hit.all() else None
        raw = {}
        for k in _RAW:
            v = np.empty((gp.size, *old[k].shape[1:]))
            v[hit] = old[k][j[hit]]
            if fresh is not None:
                v[~hit] = fresh[k]
            raw[k] = v
    ps, G = raw["ps"], raw["G"]
    c = G + raw["coulomb"]
    c_hi, c_lo = c, c
    if has_friction(robot):
        # where p'_j changes sign (a joint velocity crosses zero, gridpoints added by
        # _with_crossings) or vanishes, Coulomb friction takes either sign on the two
        # sides: both rows take the worse one (one-sided limits of the motion)
        scale = np.max(np.abs(ps), axis=0) + 1e-300
        flip = np.abs(ps) <= 1e-9 * scale
        flip[1:] |= np.sign(ps[1:]) * np.sign(ps[:-1]) < 0
        if np.any(flip):
            tiny = np.full(ps.shape[1], 1e-300)
            c_pos, c_neg = trajdyn.friction(robot, tiny), trajdyn.friction(robot, -tiny)
            c_hi = np.where(flip, G + np.maximum(c_pos, c_neg), c)
            c_lo = np.where(flip, G + np.minimum(c_pos, c_neg), c)
    return {**raw, "c": c, "c_hi": c_hi, "c_lo": c_lo}


_RAW = ("p", "ps", "pss", "a", "b", "G", "beta", "coulomb")  # per gridpoint, independent


def _raw_coefficients(robot: Any, path: Any, gp: np.ndarray) -> dict:
    p, ps, pss = path(gp, 0), path(gp, 1), path(gp, 2)
    a, b, G = trajdyn.path_torque(robot, p, ps, pss)
    if not has_friction(robot):
        beta = coulomb = np.zeros_like(a)
    else:
        N1 = p.shape[0]
        F = trajdyn.friction(robot, np.concatenate([ps, 2.0 * ps]))
        F1, F2 = F[:N1], F[N1:]
        beta = F2 - F1  # B p'
        coulomb = F1 - beta
    return {"p": p, "ps": ps, "pss": pss, "a": a, "b": b, "G": G, "beta": beta, "coulomb": coulomb}


def with_crossings(path: Any, gp: np.ndarray) -> np.ndarray:
    """``gp`` with the path positions where some p'_j(s) changes sign added (there a joint
    velocity crosses zero and its Coulomb friction flips; issue 16 C)."""
    from planners.verify import velocity_roots

    pp = as_ppoly(path)
    if pp is None:
        return gp
    pi, th = velocity_roots(pp)
    if pi.size == 0:
        return gp
    x = np.asarray(pp.x, dtype=float)
    s = x[pi] + th * np.diff(x)[pi]
    s = s[(s > gp[0]) & (s < gp[-1])]
    if s.size == 0:
        return gp
    out = np.union1d(gp, s)
    keep = np.concatenate([[True], np.diff(out) > 1e-9 * (gp[-1] - gp[0])])
    keep[-1] = True
    out = out[keep]
    out[0], out[-1] = gp[0], gp[-1]
    return out


def _as_path(robot: Any, waypoints_or_path: Any, path_kind: str) -> Any:
    if isinstance(waypoints_or_path, np.ndarray | list | tuple):
        qlim = np.asarray(robot.qlim, dtype=float) if robot is not None else np.array([np.inf])
        return JointPath(
            waypoints_or_path, kind=path_kind, qlim=qlim if np.all(np.isfinite(qlim)) else None
        )
    if not (hasattr(waypoints_or_path, "path_interval") and callable(waypoints_or_path)):
        raise ValueError(
            "waypoints_or_path: expected a (K, n) array, a planners.JointPath or a toppra "
            f"interpolator, got {type(waypoints_or_path).__name__}"
        )
    return waypoints_or_path


def make_gridpoints(path: Any, gridpoints: Any) -> np.ndarray:
    """Gridpoints: an explicit increasing array, or a count spread uniformly over the
    path interval with the path's own breakpoints (its waypoints) added."""
    s0, s1 = (float(x) for x in path.path_interval)
    if np.ndim(gridpoints) == 0:
        N = int(gridpoints)
        if N < 2:
            raise ValueError(f"gridpoints: expected at least 2, got {gridpoints}")
        gp = np.linspace(s0, s1, N)
        pp = as_ppoly(path)
        if pp is not None:
            # the path's breakpoints join the grid (each grid interval then lies on
            # one polynomial piece); a uniform point closer than a hundredth of the
            # spacing to one of them is dropped
            bx = np.asarray(pp.x, dtype=float)
            bx = bx[(bx > s0) & (bx < s1)]
            near = np.zeros(gp.size, dtype=bool)
            if bx.size:
                j = np.clip(np.searchsorted(bx, gp), 1, bx.size) - 1
                gap = np.minimum(
                    np.abs(gp - bx[j]), np.abs(gp - bx[np.minimum(j + 1, bx.size - 1)])
                )
                near = gap <= 1e-2 * (s1 - s0) / N
                near[[0, -1]] = False
            gp = np.union1d(gp[~near], bx)
        return gp
    gp = np.asarray(gridpoints, dtype=float)
    if gp.ndim != 1 or gp.size < 2 or np.any(np.diff(gp) <= 0):
        raise ValueError("gridpoints: expected a count or a strictly increasing array")
    if abs(gp[0] - s0) > 1e-12 or abs(gp[-1] - s1) > 1e-12:
        raise ValueError(f"gridpoints: must span the path interval [{s0}, {s1}]")
    gp = gp.copy()
    gp[0], gp[-1] = s0, s1
    return gp


AUTO_START = 201  # gridpoints of the estimating solve
AUTO_TOLERANCE = 6e-4  # the local split's target excess (it over-delivers: 0.01-0.06 %)
AUTO_MAX = 4001
THIRD_ORDER_GRIDPOINTS = 400  # "auto" with a jerk limit (planners.topp3: an LP per plan)


def auto_gridpoints(
    path: Any,
    grid: Callable[[int], np.ndarray],
    coefficients: Callable[..., dict | None],
    topp_sd: Callable[[np.ndarray, dict | None], np.ndarray],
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
    the converged duration on the benchmark arms and a Puma with friction. Tried
    and dropped: a non-uniform grid equidistributing the measured excess with
    fewer points (2-30 % slow: sparse stretches lose more than the model says),
    and a uniform refinement to the estimate (the same accuracy with 2-10x the
    points). ``coefficients(gp, reuse=None)``: the torque coefficients (None
    without torque limits; ``reuse``: an earlier grid's, see ``torque_coefficients``);
    ``topp_sd(gp, coef)``: TOPP-RA's path velocities with the plan's
    bounds. Returns the gridpoints, their coefficients and ``info``: the estimated
    excess of the uniform grid and (``"_x_first"``) the first pass's x = sd^2 on
    the returned grid (the uniform grid's, linear in s in between): the viscous
    tangent pass starts from it rather than from a first pass of its own.
    """
    gp = grid(AUTO_START)
    coef = coefficients(gp)
    keep = np.zeros(gp.size, dtype=bool)
    keep[::2] = True
    keep[-1] = True
    pp = as_ppoly(path)
    if pp is not None:  # the waypoints stay in the coarse grid too
        keep[np.isin(gp, np.asarray(pp.x, dtype=float))] = True
    sd_f = topp_sd(gp, coef)
    sub = None if coef is None else {k: v[keep] for k, v in coef.items()}
    sd_c = topp_sd(gp[keep], sub)
    T, T_coarse = _duration(gp, sd_f), _duration(gp[keep], sd_c)
    if not (np.isfinite(T) and T > 0 and np.isfinite(T_coarse)):
        return gp, coef, {"grid_estimate": None, "grid_tolerance": AUTO_TOLERANCE, "_x_first": None}
    estimate = max(0.0, (T_coarse - T) / T)
    dt_f = 2 * np.diff(gp) / (sd_f[:-1] + sd_f[1:])
    dt_c = 2 * np.diff(gp[keep]) / (sd_c[:-1] + sd_c[1:])
    pair = np.cumsum(keep)[:-1] - 1  # the coarse interval of each fine one
    loss = np.maximum(dt_c - np.bincount(pair, weights=dt_f, minlength=dt_c.size), 0.0)
    root = np.sqrt(loss)
    m = np.ceil(root * np.sum(root) / (AUTO_TOLERANCE * T))[pair]
    m = np.clip(m, 1, None)
    m = np.maximum(1, np.floor(m / max(1.0, float(np.sum(m)) / AUTO_MAX))).astype(int)
    x_first = sd_f**2
    if np.any(m > 1):
        frac = (np.arange(m.sum()) - np.repeat(np.cumsum(m) - m, m)) / np.repeat(m, m)
        gp_new = np.append(np.repeat(gp[:-1], m) + frac * np.repeat(np.diff(gp), m), gp[-1])
        x_first = np.interp(gp_new, gp, x_first)  # x is linear in s between gridpoints
        coef = coefficients(gp_new, None if coef is None else (gp, coef))
        gp = gp_new
    info = {"grid_estimate": estimate, "grid_tolerance": AUTO_TOLERANCE, "_x_first": x_first}
    return gp, coef, info


def time_optimal(
    robot: Any,
    waypoints_or_path: Any,
    limits: Limits,
    *,
    gridpoints: Any = "auto",
    sd_start: float = 0.0,
    sd_end: float = 0.0,
    path_kind: str = "cubic",
    discretization: str = "interpolation",
    viscous_passes: int = 1,
    solver: str = "trajdyn",
    verify: bool = True,
) -> Trajectory:
    """The fastest motion along a path under joint velocity, acceleration and torque limits.

    ``robot``: a ``trajdyn.Robot`` (torques from its dynamics, friction and motor
    inertia included; ``None`` for kinematic limits only).
    ``waypoints_or_path``: a (K, n) array of waypoints (made
    into ``JointPath(waypoints, kind=path_kind)`` with the robot's position
    limits checked), a ``JointPath``, or any toppra interpolator (used as
    given). ``limits``: ``planners.Limits``; velocity, acceleration and torque
    are enforced (jerk is not: use ``jerk_limited``). ``gridpoints``: ``"auto"``
    (default: as dense as the duration needs to be within about 0.1 % of the
    converged one, ``auto_gridpoints``), a count (spread uniformly, the
    waypoints added) or an explicit array over ``path.path_interval``.
    ``sd_start``, ``sd_end``: path velocities ds/dt at the ends (joint
    velocity = p'(s) sd). ``discretization``: toppra's
    ``"interpolation"`` (default, both ends of each interval) or
    ``"collocation"``. ``solver``: ``"trajdyn"`` (default: ``planners.reachability``,
    both passes vectorised) or one of toppra's solver wrappers (``"seidel"``,
    ``"hotqpoases"``, ...) to run toppra's own ``TOPPRA`` on the same constraints;
    they agree to round-off (tests/test_planners_reach.py) with ``verify=False``.
    ``verify``: plan 1e-4 inside the limits, verify exactly with
    ``planners.verify`` and repair locally where a piece still exceeds a limit
    (module docstring); ``False`` returns TOPP-RA's profile on the given
    limits unchecked.

    Returns a ``Trajectory`` (method ``"time_optimal"``); its ``info`` has the
    gridpoints, the path velocities, the duration before verification
    (``topp_duration``), the verified peak utilisations (``verified``), the
    number of repair rounds and the timings. Raises ``InfeasibleError``
    (which limit, joint, path position) when no parametrization exists, e.g.
    where gravity alone needs more torque than the limit.
    """
    t_start = time.perf_counter()
    if not isinstance(limits, Limits):
        raise ValueError(f"limits: expected planners.Limits, got {type(limits).__name__}")
    if robot is None and limits.torque is not None:
        raise ValueError("robot: needed for torque limits")
    if solver not in SOLVERS:
        raise ValueError(f"solver: expected one of {SOLVERS}, got {solver!r}")
    if discretization not in _DISCRETIZATION:
        raise ValueError(f"discretization: expected one of {tuple(_DISCRETIZATION)}")
    for name, v in (("sd_start", sd_start), ("sd_end", sd_end)):
        if not np.isfinite(v) or v < 0:
            raise ValueError(f"{name}: expected a non-negative path velocity, got {v}")
    path = _as_path(robot, waypoints_or_path, path_kind)
    n = path.dof if robot is None else robot.n
    limits.check_n(n)
    if path.dof != n:
        raise ValueError(f"path has {path.dof} joints, robot {n}")
    if isinstance(gridpoints, str) and gridpoints != "auto":
        raise ValueError(f"gridpoints: expected a count, an array or 'auto', got {gridpoints!r}")
    if limits.jerk is not None:  # third order: planners.topp3
        auto = isinstance(gridpoints, str)
        gp = make_gridpoints(path, THIRD_ORDER_GRIDPOINTS if auto else gridpoints)
        return _third_order(robot, path, gp, limits, sd_start, sd_end, verify)
    if not limits.given() or limits.given() == ["jerk"]:
        raise ValueError("limits: give at least one of velocity, acceleration, torque")
    names = tuple(getattr(robot, "joint_names", [f"joint{k + 1}" for k in range(n)]))
    timings: dict[str, float] = {}
    tb = limits.bounds("torque", n)
    crossings = tb is not None and has_friction(robot)

    def grid(count: Any) -> np.ndarray:
        gp = make_gridpoints(path, count)
        return with_crossings(path, gp) if crossings and np.ndim(count) == 0 else gp

    def coefficients(gp: np.ndarray, reuse: tuple | None = None) -> dict | None:
        if tb is None:
            return None
        t0 = time.perf_counter()
        coef = torque_coefficients(robot, path, gp, reuse)
        if sd_start == 0 and has_friction(robot):
            # starting from rest: at t = 0 itself the joints have no friction yet (the
            # instant after, they have the motion's), so both rows hold G alone too
            coef["c_hi"] = coef["c_hi"].copy()
            coef["c_lo"] = coef["c_lo"].copy()
            coef["c_hi"][0] = np.maximum(coef["c_hi"][0], coef["G"][0])
            coef["c_lo"][0] = np.minimum(coef["c_lo"][0], coef["G"][0])
        timings["coefficients_s"] = timings.get("coefficients_s", 0.0) + time.perf_counter() - t0
        _static_check(path, gp, coef, tb, names, rest=(sd_start == 0, sd_end == 0))
        return coef

    def topp_sd(gp: np.ndarray, coef: dict | None) -> np.ndarray:
        # the first pass alone (no viscous tangent pass): where the grid loses
        # time is what the estimate needs
        return _solve(
            path, gp, limits, coef, False, sd_start, sd_end, discretization, 0, solver,
            inner=verify,
        )[0]

    if isinstance(gridpoints, str):
        t0 = time.perf_counter()
        gp, coef, grid_info = auto_gridpoints(path, grid, coefficients, topp_sd)
        x_first = grid_info.pop("_x_first")
        timings["grid_s"] = time.perf_counter() - t0
    else:
        gp = grid(gridpoints)
        coef, grid_info, x_first = coefficients(gp), {}, None
    viscous = coef is not None and bool(np.any(coef["beta"] != 0))
    timings["solve_s"] = 0.0

    state: dict = {}

    def build(sd: np.ndarray, passes: list, lim: Limits) -> Trajectory:
        t0 = time.perf_counter()
        vel = lim.bounds("velocity", n)
        if verify and vel is not None:  # the passes held it _MARGIN inside (_own_pass)
            vel = (vel[0] * (1.0 - _MARGIN), vel[1] * (1.0 - _MARGIN))
        pp, cruise, sdd = _parametrize(path, gp, sd, vel)
        if sd_start == 0 or sd_end == 0:
            pp = exact_rest(pp, start=sd_start == 0, end=sd_end == 0)
        info = {
            "grid": int(gp.size),
            "gridpoints": gp.tolist(),
            "sd": sd.tolist(),
            "topp_duration": float(pp.x[-1]),
            "pass_durations": passes,
            "discretization": discretization,
            "viscous": "tangent bound" if viscous else "none",
            "time_scale": 1.0,
            **grid_info,
        }
        if cruise.any():  # intervals on the velocity limit: quintic time law (parametrize)
            info["cruise"] = cruise.tolist()
            info["cruise_sdd"] = sdd.tolist()
        timings["parametrize_s"] = timings.get("parametrize_s", 0.0) + time.perf_counter() - t0
        return Trajectory(pp, names, "time_optimal", info)

    def plan(lim: Limits) -> Trajectory:
        t0 = time.perf_counter()
        sd, passes, x0, solve = _solve(
            path,
            gp,
            lim,
            coef,
            viscous,
            sd_start,
            sd_end,
            discretization,
            viscous_passes,
            solver,
            inner=verify,
            x_first=x_first,
        )
        state.update(sd=sd, x0=x0, solve=solve, passes=passes)
        timings["solve_s"] += time.perf_counter() - t0
        return build(sd, passes, lim)

    state["replan"] = plan
    state["path_checked"] = (
        isinstance(path, JointPath)
        and getattr(path, "qlim", None) is not None
        and robot is not None
        and np.array_equal(np.asarray(path.qlim), np.asarray(robot.qlim))
    )
    traj = plan(limits)
    if verify:
        t0 = time.perf_counter()
        traj = repair(robot, traj, limits, gp, state, build, sd_start, sd_end, solver)
        timings["verify_s"] = time.perf_counter() - t0
    traj.info["timings"] = {**timings, "total_s": time.perf_counter() - t_start}
    return traj


def _third_order(robot, path, gp, limits, sd_start, sd_end, verify) -> Trajectory:
    from planners.topp3 import time_optimal_jerk

    if sd_start or sd_end:
        raise ValueError("sd_start, sd_end: with a jerk limit the motion is rest to rest (0, 0)")
    if limits.given() == ["jerk"]:
        raise ValueError("limits: give at least one of velocity, acceleration, torque")
    names = tuple(getattr(robot, "joint_names", [f"joint{k + 1}" for k in range(path.dof)]))
    return time_optimal_jerk(robot, path, gp, limits, names=names, verify=verify)


def _solve(
    path: Any,
    gp: np.ndarray,
    limits: Limits,
    coef: dict | None,
    viscous: bool,
    sd_start: float,
    sd_end: float,
    discretization: str,
    viscous_passes: int,
    solver: str,
    inner: bool = False,
    x_first: np.ndarray | None = None,
) -> tuple[np.ndarray, list[float], np.ndarray | None, Callable]:
    """Path velocities at the gridpoints, (N + 1,), the duration of each pass, the
    viscous tangent point of the last pass (``None`` without viscous friction)
    and the pass function (for ``_repair``'s windowed re-solves).

    The first pass leaves viscous friction out; each further pass bounds it by
    tangents at the previous pass's x (module docstring). Tangents at a profile
    that is too fast can exclude every speed somewhere (their offset
    beta sqrt(x0) / 2 at small x; issue 16 A): the tangent points are then
    lowered tenfold until the pass succeeds (as x0 -> 0 the rows tend to the
    static load, which ``_static_check`` has admitted), and the passes that
    follow take their tangents at that feasible profile, which stays feasible
    for them (the tangent is exact at its point), so they only get faster.
    ``x_first``: a first pass's x = sd^2 at ``gp`` already at hand (the auto
    grid's, interpolated): with viscous friction the tangent passes start from
    it and the first pass is not solved again.
    """
    n = path.dof
    tb = limits.bounds("torque", n)
    vb = limits.bounds("velocity", n)
    torque = coef is not None and tb is not None
    xmax = _xmax(coef["ps"] if coef is not None else path(gp, 1), vb)
    problem = _Problem(path, gp, limits, coef, xmax, sd_start, sd_end, discretization, inner)
    solve = _own_pass(problem) if solver == "trajdyn" else _toppra_pass(problem, solver)
    passes = []
    if viscous and torque and x_first is not None:
        sd = np.sqrt(np.maximum(x_first, 0.0))
    else:
        sd = solve(None)
    x0 = None
    if viscous and torque:
        for _ in range(max(1, int(viscous_passes))):
            passes.append(_duration(gp, sd))
            x0 = np.maximum(sd**2, 1e-6 * max(float(np.max(sd**2)), 1e-12))
            for attempt in range(9):
                try:
                    sd = solve(x0)
                    break
                except InfeasibleError:
                    if attempt == 8:
                        raise
                    x0 = x0 * 0.1
    passes.append(_duration(gp, sd))
    return sd, passes, x0, solve


class _Problem(NamedTuple):
    """What one TOPP-RA pass solves, whichever solver runs it."""

    path: Any
    gp: np.ndarray
    limits: Limits
    coef: dict | None
    xmax: np.ndarray | None  # (N + 1,) from the velocity limits, None without them
    sd_start: float
    sd_end: float
    discretization: str
    inner: bool = False  # plan 1e-4 inside the limits, velocity also inside intervals


def _toppra_pass(problem: _Problem, solver: str) -> Callable:
    """One pass through toppra's ``TOPPRA`` (``solver`` names its solver wrapper)."""
    path, gp, limits, coef, xmax, sd_start, sd_end, discretization, _ = problem
    n = path.dof
    constraints: list = []
    vb = limits.bounds("velocity", n)
    if vb is not None:
        constraints.append(tc.JointVelocityConstraint(np.stack(vb, axis=1)))
    ab = limits.bounds("acceleration", n)
    if ab is not None:
        constraints.append(
            tc.JointAccelerationConstraint(
                np.stack(ab, axis=1), discretization_scheme=_DISCRETIZATION[discretization]
            )
        )
    tb = limits.bounds("torque", n)

    def solve(x0: np.ndarray | None, tight: Any = None, *_: Any) -> np.ndarray:
        if tight:
            raise ValueError("local tightening needs solver='trajdyn'")
        cons = list(constraints)
        if coef is not None and tb is not None:
            cons.append(_split_torque(gp, coef, tb[0], tb[1], x0, xmax, discretization))
        inst = talgo.TOPPRA(cons, path, gridpoints=gp, solver_wrapper=solver)
        inst.compute_parameterization(sd_start, sd_end)
        data = inst.problem_data
        if data.return_code != talgo.ParameterizationReturnCode.Ok:
            _diagnose(data, gp, sd_start, sd_end)
        return np.asarray(data.sd_vec, dtype=float)

    return solve


def _own_pass(problem: _Problem) -> Callable:
    """One pass through ``planners.reachability`` on the same constraints.

    The returned ``solve(x0, tight=None, window=None, ends=None)``: ``x0`` the
    viscous tangent point (``None``: first pass); ``tight`` per kind (N + 1, n)
    factors (<= 1) on the limits at each gridpoint; ``window`` (i0, i1) solves
    only gridpoints i0..i1 from x = ``ends[0]`` to ``ends[1]`` (and returns x
    there); without it the whole path, returning sd.
    """
    path, gp, limits, coef, xmax, sd_start, sd_end, discretization, inner = problem
    n = path.dof
    ps = coef["ps"] if coef is not None else path(gp, 1)
    pss = coef["pss"] if coef is not None else path(gp, 2)
    ab = limits.bounds("acceleration", n)
    vb = limits.bounds("velocity", n)
    # the limits as TOPP-RA holds them at the gridpoints (velocity also at midpoints,
    # below), 1e-4 inside: between those points p' turns and the joint velocity, the
    # acceleration and the torque overshoot by ~1e-5, which verification would then
    # have to repair all along a stretch at a limit (issue 16 D); the margin costs at
    # most 1e-4 of the duration
    vmargin = 1.0 - _MARGIN if inner else 1.0
    x_max = np.full(gp.size, np.inf) if xmax is None else xmax * vmargin**2
    tb = limits.bounds("torque", n)
    ps_in = None
    if vb is not None and gp.size > 2:  # p' inside each interval, (N, 3, n)
        s_in = gp[:-1, None] + np.diff(gp)[:, None] * np.asarray(_INSIDE)
        ps_in = path(s_in.reshape(-1), 1).reshape(gp.size - 1, len(_INSIDE), n)

    plain_between: list[np.ndarray] = []

    def solve(
        x0: np.ndarray | None,
        tight: dict | None = None,
        window: tuple | None = None,
        ends: tuple | None = None,
    ) -> np.ndarray:
        tight = tight or {}
        a, b, lo, hi = [], [], [], []
        if ab is not None:  # qdd = p' u + p'' x
            f = tight.get("acceleration", 1.0)
            a.append(ps)
            b.append(pss)
            lo.append(np.broadcast_to(ab[0] * f * vmargin, ps.shape))
            hi.append(np.broadcast_to(ab[1] * f * vmargin, ps.shape))
        xm = x_max
        fv = tight.get("velocity")
        if fv is not None and vb is not None:
            xm = np.minimum(x_max, _xmax(ps, (vb[0] * fv, vb[1] * fv)) * vmargin**2)
        if inner and vb is not None and gp.size > 2:
            if fv is None:  # the same for every untightened pass (viscous passes)
                if not plain_between:
                    plain_between.append(_between(xm, ps_in, vb, None, vmargin))
                xm = plain_between[0]
            else:
                xm = _between(xm, ps_in, vb, fv, vmargin)
        if coef is not None and tb is not None:
            f = tight.get("torque", 1.0)
            tlo, thi = tb[0] * f * vmargin, tb[1] * f * vmargin
            if x0 is None:  # one two-sided row per joint
                a.append(coef["a"])
                b.append(coef["b"])
                lo.append(tlo - coef["c_lo"])
                hi.append(thi - coef["c_hi"])
            else:  # viscous: upper and lower rows differ
                tq = _split_torque(gp, coef, tb[0], tb[1], x0, xmax, discretization)
                inf = np.full((gp.size, n), np.inf)
                a += [tq.a[:, :n], tq.a[:, n:]]
                b += [tq.b[:, :n], tq.b[:, n:]]
                lo += [-inf, tlo - tq.c[:, n:]]
                hi += [thi - tq.c[:, :n], inf]
        empty = [np.zeros((gp.size, 0))]
        rows = [np.concatenate(r or empty, axis=1) for r in (a, b, lo, hi)]
        interpolation = discretization == "interpolation"
        if window is None:
            sl, xs, xe = slice(None), sd_start**2, sd_end**2
        else:
            sl, (xs, xe) = slice(window[0], window[1] + 1), ends
        x, _ = reachability.solve(
            gp[sl],
            *(r[sl] for r in rows),
            xm[sl],
            float(xs),
            float(xe),
            interpolation=interpolation,
        )
        if window is not None:
            return x
        return np.sqrt(np.maximum(x, 0.0))

    return solve


_INSIDE = (0.25, 0.5, 0.75)  # where the velocity limit is also looked at in an interval


def _between(
    xm: np.ndarray, ps_in: np.ndarray, vb: tuple, fv: np.ndarray | None, vmargin: float
) -> np.ndarray:
    """``xm`` (N + 1,) lowered so the joint velocities hold inside the intervals too.

    TOPP-RA bounds x = sd^2 at the gridpoints; between them x is linear in s
    and p' turns, so with both ends at their bound a joint velocity
    p'_j(s) sqrt(x(s)) can exceed its limit (~1e-5 on a curved path at the
    velocity limit; issue 16 D). At quarter points s_q of each interval, two
    pairs of end bounds each keep x(s_q) (a convex combination of the ends' x)
    within B_q = min_j v_j^2 / p'_j(s_q)^2: (a) both ends' bounds divided by
    phi = max_q x_bound(s_q) / B_q, tight where both ends sit at a smooth limit
    curve (a cruise); (b) both ends capped at min_q B_q, tight where one end's
    bound is far above the other's (near a reversal, where (a) alone made a
    coarse grid 2.5 % slow and (b) alone a cruise 0.5 % slow). Each interval
    takes the pair that keeps more of the bounds at the ends that can bind, each
    gridpoint the smaller of its two intervals' bounds.
    """
    lo, hi = vb
    if fv is not None:
        f = np.minimum(fv[:-1], fv[1:])[:, None, :]
        lo, hi = lo * f, hi * f
    lam = np.asarray(_INSIDE)[None, :, None]
    vlim = np.where(ps_in > 0, hi, -lo) * vmargin
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        bq = np.min(np.where(ps_in != 0, vlim**2 / ps_in**2, np.inf), axis=2)  # (N, 3)
        xl = xm[:-1, None] * (1 - lam[..., 0]) + xm[1:, None] * lam[..., 0]  # (N, 3)
        phi = np.nanmax(np.where(np.isfinite(xl), xl / bq, np.inf), axis=1)
    phi = np.where(np.isfinite(phi), np.maximum(phi, 1.0), np.inf)
    cap = np.min(bq, axis=1)
    # (a) only where phi is finite (an infinite end bound, p' = 0 there, leaves b)
    finite = np.isfinite(phi)
    safe = np.where(finite, phi, 1.0)
    a0 = np.where(finite, xm[:-1] / safe, -np.inf)
    a1 = np.where(finite, xm[1:] / safe, -np.inf)
    b0, b1 = np.minimum(xm[:-1], cap), np.minimum(xm[1:], cap)
    # what each pair keeps of the bounds, judged at the ends that can bind: an end
    # whose bound is over 4x the other's is left out (the profile is held below it
    # by something else there, e.g. near a reversal)
    with np.errstate(invalid="ignore", divide="ignore"):
        low = np.minimum(xm[:-1], xm[1:])
        r0 = np.where(xm[:-1] <= 4 * low, b0 / xm[:-1], np.inf)
        r1 = np.where(xm[1:] <= 4 * low, b1 / xm[1:], np.inf)
        use_a = finite & (1.0 / safe >= np.minimum(r0, r1))
    e0, e1 = np.where(use_a, a0, b0), np.where(use_a, a1, b1)
    out = xm.copy()
    out[:-1] = np.minimum(out[:-1], e0)
    out[1:] = np.minimum(out[1:], e1)
    return out


def _duration(gp: np.ndarray, sd: np.ndarray) -> float:
    v = sd[:-1] + sd[1:]
    with np.errstate(divide="ignore"):
        return float(np.sum(2 * np.diff(gp) / v))


def _xmax(ps: np.ndarray, vb: Any) -> np.ndarray | None:
    """The largest x = sd^2 the velocity limits allow at each gridpoint, (N + 1,)."""
    if vb is None:
        return None
    lo, hi = vb
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        r = np.where(ps > 0, hi / ps, np.where(ps < 0, lo / ps, np.inf))
        return np.min(r, axis=1) ** 2  # a tiny p' gives inf: no bound there


def _split_torque(
    gp: np.ndarray,
    coef: dict,
    lo: np.ndarray,
    hi: np.ndarray,
    x0: np.ndarray | None,
    xmax: np.ndarray | None,
    discretization: str,
) -> TorqueCoefficients:
    """lo <= a u + b x + c + beta sd <= hi with beta sd bounded linearly in x.

    Without ``x0`` the viscous term is left out (the first pass). Rows: the
    upper bound uses an over-estimate of beta sd, the lower bound an
    under-estimate (module docstring); the constraint vector is (2n,).
    """
    a, b, beta = coef["a"], coef["b"], coef["beta"]
    n = a.shape[1]
    b_up, c_up = b.copy(), coef.get("c_hi", coef["c"]).copy()
    b_lo, c_lo = b.copy(), coef.get("c_lo", coef["c"]).copy()
    if x0 is not None:
        r0 = np.sqrt(x0)[:, None]
        tan_b, tan_c = beta / (2 * r0), beta * r0 / 2  # beta * tangent
        if xmax is not None and np.all(np.isfinite(xmax)):
            chord_b = beta / np.sqrt(np.maximum(xmax, 1e-300))[:, None]
        else:
            chord_b = np.zeros_like(beta)
        pos = beta >= 0
        # over-estimate of beta sd: tangent where beta >= 0, chord where beta < 0
        b_up += np.where(pos, tan_b, chord_b)
        c_up += np.where(pos, tan_c, 0.0)
        # under-estimate: chord where beta >= 0, tangent where beta < 0
        b_lo += np.where(pos, chord_b, tan_b)
        c_lo += np.where(pos, 0.0, tan_c)
    A = np.concatenate([a, a], axis=1)
    B = np.concatenate([b_up, b_lo], axis=1)
    C = np.concatenate([c_up, c_lo], axis=1)
    eye = np.eye(n)
    F = np.block([[eye, np.zeros((n, n))], [np.zeros((n, n)), -eye]])
    g = np.concatenate([hi, -lo])
    return TorqueCoefficients(gp, A, B, C, F, g, discretization)


def _static_check(
    path: Any,
    gp: np.ndarray,
    coef: dict,
    tb: tuple,
    names: Any = None,
    rest: tuple = (False, False),
) -> None:
    """Gravity and Coulomb friction alone must fit the torque limits everywhere on the
    path: moving however slowly, the drive needs them (leaving a rest waypoint
    included: the one-sided limit of the motion that follows). At a rest end
    (``rest``: start, end) the drive holds gravity alone: friction helps no
    joint at rest (one model everywhere, as ``rne`` at qd = 0)."""
    lo, hi = tb
    c_hi, c_lo = coef.get("c_hi", coef["c"]), coef.get("c_lo", coef["c"])
    G = coef["G"]
    for end, at_rest in ((0, rest[0]), (-1, rest[1])):
        if not at_rest:
            continue
        over = np.maximum((G[end] - hi) / hi, (lo - G[end]) / -lo)
        if np.any(over > 0):
            j = int(np.argmax(over))
            k = 1 if end == 0 else len(getattr(path, "waypoints", [])) or "the last"
            raise InfeasibleError(
                f"torque: {joint_label(j, names)} needs {G[end, j]:.6g} N m to hold still "
                f"against gravity at rest at waypoint {k}; its limit is "
                f"{hi[j] if G[end, j] > 0 else lo[j]:.6g} N m",
                limit="torque",
                joint=j,
                where=float(gp[end]),
            )
    over = np.maximum((c_hi - hi) / hi, (lo - c_lo) / -lo)
    if np.all(over <= 0):
        return
    i, j = np.unravel_index(int(np.argmax(over)), over.shape)
    s = float(gp[i])
    where = f"at path position s = {s:.6g} (gridpoint {i})"
    ss_w = getattr(path, "ss_waypoints", None)
    if ss_w is not None:
        k = int(np.argmin(np.abs(np.asarray(ss_w) - s)))
        if abs(ss_w[k] - s) < 1e-9:
            where = f"at waypoint {k + 1} (s = {s:.6g})"
    up = (c_hi[i, j] - hi[j]) / hi[j] >= (lo[j] - c_lo[i, j]) / -lo[j]
    need, lim = (c_hi[i, j], hi[j]) if up else (c_lo[i, j], lo[j])
    raise InfeasibleError(
        f"torque: {joint_label(int(j), names)} needs {need:.6g} N m against gravity "
        f"and Coulomb friction to move however slowly {where}; its limit is {lim:.6g} N m",
        limit="torque",
        joint=int(j),
        where=s,
    )


def _diagnose(data: Any, gp: np.ndarray, sd_start: float, sd_end: float) -> None:
    K = data.K
    if K is not None and not np.isnan(K).any():
        if not (K[0, 0] - 1e-9 <= sd_start**2 <= K[0, 1] + 1e-9):
            raise InfeasibleError(
                f"sd_start: path velocity {sd_start:.6g} at s = {gp[0]:.6g} cannot be "
                f"brought to the end within the limits (at most {np.sqrt(max(K[0, 1], 0)):.6g})",
                limit="sd_start",
                where=float(gp[0]),
            )
        raise InfeasibleError(
            "toppra's forward pass failed (numerical trouble); try other gridpoints",
            where=None,
        )
    bad = int(np.flatnonzero(np.isnan(K).any(axis=1))[-1]) if K is not None else 0
    raise InfeasibleError(
        f"no path velocity satisfies the limits at s = {gp[bad]:.6g} (gridpoint {bad}) "
        f"that can reach the end with sd_end = {sd_end:.6g}",
        where=float(gp[bad]),
    )
