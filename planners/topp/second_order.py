"""Time-optimal path parametrization (TOPP-RA) under joint velocity, acceleration and
torque limits, with the torque coefficients from batched trajdyn.

The two TOPP-RA passes run in ``planners.topp.passes`` (vectorised over the
gridpoints; the default ``solver="trajdyn"``) or in toppra's own ``TOPPRA``
(``solver="seidel"`` or another toppra solver wrapper) on the same constraints:
the profiles agree to round-off (tests/planners/test_planners_reach.py), ours in a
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

Viscous friction is not linear in (u, x) (toppra#92). It is bounded
soundly by linear functions of x: sqrt is concave, so its tangent at any
x0 > 0, ``sd <= (sqrt(x0) + x / sqrt(x0)) / 2``, is a global upper bound, and
its chord on [0, x_max] (x_max from the velocity limit) a lower bound,
``sd >= x / sqrt(x_max)``. The torque's upper row takes whichever bound
over-estimates beta sd, the lower row whichever under-estimates it, so every
pass is conservative. A first pass without viscous friction gives x0 (with
the auto grid: its estimating solve's, interpolated); each tangent pass
re-solves with tangents at the previous profile, which stays feasible for it
(the tangent is exact there), so every pass is at least as fast as the one
before. The passes stop once the tangents over-estimate the viscous torque at
their own profile by under ``VISCOUS_GAP`` of a limit (the time that still
costs is about half of that) or after ``viscous_passes``: a first x0 that is
far off (heavy viscous friction, or an estimate from a coarser grid, low
where the fine grid is faster) needs a few.

Output parametrizer (``planners.topp.timelaw``): constant acceleration over each
grid interval, as toppra's ``ParametrizeConstAccel`` (its spline parametrizer
is known to violate the constraints, toppra#41, #56, #150), composed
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
``planners.verification`` checks the output exactly (kinematic extremes from the
roots of each piece's derivative; torque with one-sided friction at every
velocity zero crossing and an error bound between samples), and an interval
that still exceeds a limit is repaired locally: the limit is tightened at its
two gridpoints by what it was exceeded by and a window of gridpoints around
it is re-solved with the profile outside kept (``_repair``: local, because a
uniform slow-down costs the whole motion for an overshoot at one place, 1.7 %
of the duration for a 0.56 % overshoot on a UR5 case, where the local repair
stays within 0.5 % of toppra: tests/planners/test_planners_verify.py). The torque
margin is a share of what each row can use beyond its static load
(``_torque_margin``). Where a joint velocity changes sign inside the path
(p'_j(s) = 0), that path position becomes a gridpoint; its rows leaving it
have the Coulomb friction of the motion after it and its rows arriving that
of the motion before (``planners.topp.coefficients``; TOPP-RA's stage k holds
gridpoint k's leaving rows and gridpoint k + 1's arriving rows). The
returned trajectory passes the verifier or the planner raises
``InfeasibleError``; a rest at either end is exact (zero velocity,
``trajectory.exact_rest``), so the torque there is gravity and inertia only,
without a round-off sign switching on Coulomb friction.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import toppra.algorithm as talgo
import toppra.constraint as tc

from planners.errors import InfeasibleError
from planners.limits import Limits, has_friction
from planners.path import JointPath
from planners.topp import passes
from planners.topp.coefficients import (
    DISCRETIZATIONS,
    TorqueCoefficients,
    _static_check,
    torque_coefficients,
    with_crossings,
)
from planners.topp.grid import _duration, auto_gridpoints, make_gridpoints
from planners.topp.slowdowns import repair
from planners.topp.timelaw import _parametrize
from planners.trajectory import Trajectory, exact_rest
from planners.verification.polynomials import reduce2

_MARGIN = 1e-4  # plan this far inside every limit when verifying (see _repair)

SOLVERS = ("trajdyn", "seidel", "hotqpoases", "qpoases", "ecos", "cvxpy")  # ours, then toppra's



def plan(
    robot: Any,
    path: Any,
    limits: Limits,
    *,
    names: tuple[str, ...],
    gridpoints: Any = "auto",
    verify: bool = True,
    sd_start: float = 0.0,
    sd_end: float = 0.0,
    discretization: str = "interpolation",
    viscous_passes: int = 8,
    solver: str = "trajdyn",
    t_start: float | None = None,
    tool: Any = None,
) -> Trajectory:
    """The second-order plan along ``path`` (a toppra-style path with ``dof``), inputs
    checked by ``planners.time_optimal`` (whose docstring says what each option means).
    ``names``: the joint names; ``t_start``: the ``perf_counter`` the timings count from;
    ``tool``: a ``planners.topp.tool.ToolLimits`` (its rows join the passes) or None.

    Three steps: the gridpoints and their torque coefficients (``_grid``), the
    profile on them (``Plan.solve``: TOPP-RA's passes, the viscous tangent passes),
    and with ``verify`` the exact verification and its local repairs
    (``planners.topp.slowdowns.repair``)."""
    t_start = time.perf_counter() if t_start is None else t_start
    pl = Plan(robot, path, names, sd_start, sd_end, discretization, viscous_passes, solver, verify)
    pl.tool = tool
    pl.grid(limits, gridpoints)
    traj, profile = pl.solve(limits)
    if verify:
        t0 = time.perf_counter()
        traj = repair(robot, traj, limits, pl, profile)
        pl.timings["verify_s"] = time.perf_counter() - t0
    traj.info["timings"] = {**pl.timings, "total_s": time.perf_counter() - t_start}
    return traj


class Profile(NamedTuple):
    """A solved profile: path velocities sd at the gridpoints (N + 1,), the duration of
    each pass, the viscous tangent point of the last pass (``None`` without viscous
    friction) and the windowed pass (``_own_pass``'s ``solve``) that re-solves it
    locally, whichever solver produced it."""

    sd: np.ndarray
    passes: list[float]
    x0: np.ndarray | None
    resolve: Callable


@dataclass
class Plan:
    """One second-order plan's fixed inputs and what its steps share: the gridpoints
    (``gp``), their torque coefficients (``coef``), the first pass the auto grid
    solved (``x_first``) and the timings. Scratch space of one ``plan`` call."""

    robot: Any
    path: Any
    names: tuple[str, ...]
    sd_start: float
    sd_end: float
    discretization: str
    viscous_passes: int
    solver: str
    verify: bool
    gp: np.ndarray = field(default_factory=lambda: np.zeros(0))
    coef: dict | None = None
    grid_info: dict = field(default_factory=dict)
    x_first: np.ndarray | None = None
    timings: dict = field(default_factory=dict)
    tool: Any = None  # planners.topp.tool.ToolLimits or None

    @property
    def n(self) -> int:
        return len(self.names)

    @property
    def viscous(self) -> bool:
        return self.coef is not None and bool((self.coef["beta"] != 0).any())

    @property
    def path_checked(self) -> bool:
        """A ``JointPath`` built with the robot's joint limits has checked its exact
        position extremes already (positions depend on the path only)."""
        path, robot = self.path, self.robot
        return (
            isinstance(path, JointPath)
            and getattr(path, "qlim", None) is not None
            and robot is not None
            and np.array_equal(np.asarray(path.qlim), np.asarray(robot.qlim))
        )

    def grid(self, limits: Limits, gridpoints: Any) -> None:
        """The gridpoints (auto or given) and their torque coefficients."""
        tb = limits.bounds("torque", self.n)
        crossings = tb is not None and has_friction(self.robot)

        def grid(count: Any) -> np.ndarray:
            gp = make_gridpoints(self.path, count)
            return with_crossings(self.path, gp) if crossings and np.ndim(count) == 0 else gp

        def coefficients(gp: np.ndarray) -> dict | None:
            return None if tb is None else self._coefficients(gp, tb)

        def topp_sd(
            gp: np.ndarray, coef: dict | None, keep: np.ndarray
        ) -> tuple[np.ndarray, np.ndarray]:
            # the first pass alone (no viscous tangent pass): where the grid loses
            # time is what the estimate needs
            return _first_passes(
                self.path, gp, limits, coef, keep, self.sd_start, self.sd_end,
                self.discretization, self.solver, self.verify, self.tool,
            )  # fmt: skip

        t0 = time.perf_counter()
        if isinstance(gridpoints, str):
            self.gp, self.coef, info = auto_gridpoints(self.path, grid, coefficients, topp_sd)
            self.x_first = info.pop("_x_first")
            self.grid_info = info
            self.timings["grid_s"] = time.perf_counter() - t0
        else:
            self.gp = grid(gridpoints)
            self.coef = coefficients(self.gp)

    def _coefficients(self, gp: np.ndarray, tb: tuple) -> dict:
        t0 = time.perf_counter()
        coef = torque_coefficients(self.robot, self.path, gp)
        if self.sd_start == 0 and has_friction(self.robot):
            # starting from rest: at t = 0 itself the joints have no friction yet (the
            # instant after, they have the motion's), so both rows hold G alone too
            coef["c_hi"] = coef["c_hi"].copy()
            coef["c_lo"] = coef["c_lo"].copy()
            coef["c_hi"][0] = np.maximum(coef["c_hi"][0], coef["G"][0])
            coef["c_lo"][0] = np.minimum(coef["c_lo"][0], coef["G"][0])
        dt = time.perf_counter() - t0
        self.timings["coefficients_s"] = self.timings.get("coefficients_s", 0.0) + dt
        rest = (self.sd_start == 0, self.sd_end == 0)
        _static_check(self.path, gp, coef, tb, self.names, rest=rest)
        return coef

    def solve(self, limits: Limits) -> tuple[Trajectory, Profile]:
        """TOPP-RA's profile under ``limits`` on the plan's grid, and its trajectory."""
        t0 = time.perf_counter()
        profile = _solve(
            self.path,
            self.gp,
            limits,
            self.coef,
            self.viscous,
            self.sd_start,
            self.sd_end,
            self.discretization,
            self.viscous_passes,
            self.solver,
            inner=self.verify,
            x_first=self.x_first,
            tool=self.tool,
            mid=self._mid(limits),
        )
        self.timings["solve_s"] = self.timings.get("solve_s", 0.0) + time.perf_counter() - t0
        return self.build(profile.sd, profile.passes, limits), profile

    def _mid(self, limits: Limits) -> dict | None:
        """The torque coefficients at the grid intervals' midpoints (``_mid_rows``) where
        the plan is verified, has torque limits, runs our passes (toppra's solvers take
        the gridpoints' rows only, and so do the windows that repair theirs) and its
        path is not a ``JointPath``; else None. A joint path's cubic spline bends its
        torque rows by ~1e-5 of a limit between gridpoints (the margin holds it, and
        the verifier repairs the rare interval beyond): the rows there would cost a
        fifth of the plan's time for nothing; a Cartesian path's rest ends bend them by
        percents."""
        if (
            not self.verify
            or self.coef is None
            or self.solver != "trajdyn"
            or self.gp.size < 2
            or isinstance(self.path, JointPath)
        ):
            return None
        if limits.bounds("torque", self.n) is None:
            return None
        t0 = time.perf_counter()
        mid = torque_coefficients(self.robot, self.path, (self.gp[:-1] + self.gp[1:]) / 2)
        dt = time.perf_counter() - t0
        self.timings["coefficients_s"] = self.timings.get("coefficients_s", 0.0) + dt
        return mid

    def build(self, sd: np.ndarray, passes: list, limits: Limits) -> Trajectory:
        """The trajectory of path velocities ``sd`` (N + 1,) at the gridpoints."""
        t0 = time.perf_counter()
        gp = self.gp
        vel = limits.bounds("velocity", self.n)
        if self.verify and vel is not None:  # the passes held it _MARGIN inside (_own_pass)
            vel = (vel[0] * (1.0 - _MARGIN), vel[1] * (1.0 - _MARGIN))
        der = None if self.coef is None else (self.coef["ps"], self.coef["pss"])
        pp, cruise, sdd = _parametrize(self.path, gp, sd, vel, der)
        if self.sd_start == 0 or self.sd_end == 0:
            pp = exact_rest(pp, start=self.sd_start == 0, end=self.sd_end == 0)
        info = {
            "grid": int(gp.size),
            "gridpoints": gp.tolist(),
            "sd": sd.tolist(),
            "topp_duration": float(pp.x[-1]),
            "pass_durations": passes,
            "discretization": self.discretization,
            "viscous": "tangent bound" if self.viscous else "none",
            "time_scale": 1.0,
            **self.grid_info,
        }
        if cruise.any():  # intervals on the velocity limit: quintic time law (timelaw)
            info["cruise"] = cruise.tolist()
            info["cruise_sdd"] = sdd.tolist()
        dt = time.perf_counter() - t0
        self.timings["parametrize_s"] = self.timings.get("parametrize_s", 0.0) + dt
        return Trajectory(pp, self.names, "time_optimal", info)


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
    tool: Any = None,
    mid: dict | None = None,
) -> Profile:
    """The profile (``Profile``) of TOPP-RA's passes with ``solver``.

    The first pass leaves viscous friction out; each further pass bounds it by
    tangents at the previous pass's x (module docstring). Tangents at a profile
    that is too fast can exclude every speed somewhere (their offset
    beta sqrt(x0) / 2 at small x): the tangent points are then
    lowered tenfold until the pass succeeds (as x0 -> 0 the rows tend to the
    static load, which ``_static_check`` has admitted), and the passes that
    follow take their tangents at that feasible profile, which stays feasible
    for them (the tangent is exact at its point), so they only get faster.
    ``x_first``: a first pass's x = sd^2 at ``gp`` already at hand (the auto
    grid's, interpolated): with viscous friction the tangent passes start from
    it and the first pass is not solved again. ``mid``: the torque coefficients at
    the intervals' midpoints (``_mid_rows``; with ``inner`` only), or None.
    """
    n = path.dof
    tb = limits.bounds("torque", n)
    vb = limits.bounds("velocity", n)
    torque = coef is not None and tb is not None
    xmax = _xmax(coef["ps"] if coef is not None else path(gp, 1), vb)
    rows = None if tool is None else tool.at(path, gp, inner)
    problem = _Problem(
        path, gp, limits, coef, xmax, sd_start, sd_end, discretization, inner, rows, mid
    )
    solve = _own_pass(problem) if solver == "trajdyn" else _toppra_pass(problem, solver)
    passes = []
    if viscous and torque and x_first is not None:
        sd = np.sqrt(np.maximum(x_first, 0.0))
    else:
        sd = solve(None)
    x0 = None
    if viscous and torque:
        x_next = _tangent_point(sd)
        for _ in range(max(1, int(viscous_passes))):
            passes.append(_duration(gp, sd))
            x0 = x_next
            for attempt in range(9):
                try:
                    sd = solve(x0)
                    break
                except InfeasibleError:
                    if attempt == 8:
                        raise
                    x0 = x0 * 0.1
            x_next = _tangent_point(sd)
            if _tangent_gap(coef["beta"], x0, x_next, tb) <= VISCOUS_GAP:
                break
    passes.append(_duration(gp, sd))
    # the local repairs re-solve windows with our passes on the same rows, whichever
    # solver produced the profile: they join it where it is kept
    resolve = solve if solver == "trajdyn" else _own_pass(problem)
    return Profile(sd, passes, x0, resolve)


def _first_passes(
    path: Any,
    gp: np.ndarray,
    limits: Limits,
    coef: dict | None,
    keep: np.ndarray,
    sd_start: float,
    sd_end: float,
    discretization: str,
    solver: str,
    inner: bool,
    tool: Any,
) -> tuple[np.ndarray, np.ndarray]:
    """The first pass's path velocities (no viscous friction) on ``gp`` and on its
    sub-grid ``gp[keep]`` (both ends kept). With ``solver="trajdyn"`` the sub-grid
    solve takes the rows already built at its gridpoints (each row depends on its
    gridpoint alone; only the velocity bound inside the intervals, ``_between``, and
    the stages are its own): the same profile as solving it afresh."""
    if solver != "trajdyn" or tool is not None:  # (the tool's speed cap is per interval)
        sub = None if coef is None else {k: v[keep] for k, v in coef.items()}
        fine = _solve(path, gp, limits, coef, False, sd_start, sd_end, discretization, 0,
                      solver, inner=inner, tool=tool)  # fmt: skip
        coarse = _solve(path, gp[keep], limits, sub, False, sd_start, sd_end, discretization,
                        0, solver, inner=inner, tool=tool)  # fmt: skip
        return fine.sd, coarse.sd
    n = path.dof
    xmax = _xmax(coef["ps"] if coef is not None else path(gp, 1), limits.bounds("velocity", n))
    problem = _Problem(path, gp, limits, coef, xmax, sd_start, sd_end, discretization, inner)
    solve = _own_pass(problem)
    return solve(None), solve(None, keep=keep)


VISCOUS_GAP = 1e-4  # tangent passes stop once they over-estimate by this much of a limit


def _tangent_point(sd: np.ndarray) -> np.ndarray:
    """The tangent points x0 (N + 1,) at a profile: x = sd^2, kept off zero (a tangent
    at x0 -> 0 has an infinite slope) by 1e-6 of its largest x."""
    x = sd**2
    return np.maximum(x, 1e-6 * max(float(np.max(x)), 1e-12))


def _tangent_gap(beta: np.ndarray, x0: np.ndarray, x: np.ndarray, tb: tuple) -> float:
    """How far the tangents at ``x0`` over-estimate |beta sd| on the profile ``x`` they
    gave (N + 1,), as a fraction of the torque limit on the tangent's side (the
    upper for beta >= 0, the lower for beta < 0): |beta| (sqrt x0 - sqrt x)^2 /
    (2 sqrt x0). The duration lost to the tangent bound is about half of it
    (a torque limit scaled by 1 - e scales x by about 1 - e); another pass with
    its tangents at ``x`` admits ``x`` and can only be faster."""
    r0, r = np.sqrt(x0)[:, None], np.sqrt(np.maximum(x, 0.0))[:, None]
    over = np.abs(beta) * (r0 - r) ** 2 / (2 * r0)
    lim = np.where(beta >= 0, tb[1], -tb[0])
    return float(np.max(over / lim))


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
    tool: Any = None  # planners.topp.tool.GridRows on gp, or None
    mid: dict | None = None  # torque coefficients at the intervals' midpoints (N,), or None


def _toppra_pass(problem: _Problem, solver: str) -> Callable:
    """One pass through toppra's ``TOPPRA`` (``solver`` names its solver wrapper)."""
    path, gp, limits, coef, xmax, sd_start, sd_end, discretization, _, tool, _ = problem
    n = path.dof
    constraints: list = []
    vb = limits.bounds("velocity", n)
    if vb is not None:
        constraints.append(tc.JointVelocityConstraint(np.stack(vb, axis=1)))
    ab = limits.bounds("acceleration", n)
    if ab is not None:
        constraints.append(
            tc.JointAccelerationConstraint(
                np.stack(ab, axis=1), discretization_scheme=DISCRETIZATIONS[discretization]
            )
        )
    tb = limits.bounds("torque", n)

    def solve(x0: np.ndarray | None, tight: Any = None, *_: Any) -> np.ndarray:
        if tight:
            raise ValueError("local tightening needs solver='trajdyn'")
        cons = list(constraints)
        if coef is not None and tb is not None:
            cons.append(_split_torque(gp, coef, tb[0], tb[1], x0, xmax, discretization))
        if tool is not None:  # the tool rows (planners.topp.tool) as one constraint
            cons.append(_tool_constraint(gp, tool, discretization))
        inst = talgo.TOPPRA(cons, path, gridpoints=gp, solver_wrapper=solver)
        inst.compute_parameterization(sd_start, sd_end)
        data = inst.problem_data
        if data.return_code != talgo.ParameterizationReturnCode.Ok:
            _diagnose(data, gp, sd_start, sd_end)
        return np.asarray(data.sd_vec, dtype=float)

    return solve


def _own_pass(problem: _Problem) -> Callable:
    """One pass through ``planners.topp.passes`` on the same constraints.

    The returned ``solve(x0, tight=None, window=None, ends=None, keep=None)``: ``x0``
    the viscous tangent point (``None``: first pass); ``tight`` per kind (N + 1, n)
    factors (<= 1) on the limits at each gridpoint; ``window`` (i0, i1) solves
    only gridpoints i0..i1 from x = ``ends[0]`` to ``ends[1]`` (and returns x
    there); without it the whole path, returning sd; ``keep`` (N + 1,) bool: the
    whole path on the sub-grid ``gp[keep]`` instead (its ends kept), returning its sd
    (each row depends on its gridpoint alone: the rows there are these rows; the
    velocity bound inside the intervals is the sub-grid's own).
    """
    path, gp, limits, coef, xmax, sd_start, sd_end, discretization, inner, tool, mid = problem
    n = path.dof
    ps = coef["ps"] if coef is not None else path(gp, 1)
    pss = coef["pss"] if coef is not None else path(gp, 2)
    ab = limits.bounds("acceleration", n)
    vb = limits.bounds("velocity", n)
    # the limits as TOPP-RA holds them at the gridpoints (velocity also at midpoints,
    # below), 1e-4 inside: between those points p' turns and the joint velocity, the
    # acceleration and the torque overshoot by ~1e-5, which verification would then
    # have to repair all along a stretch at a limit; the margin costs at
    # most 1e-4 of the duration
    vmargin = 1.0 - _MARGIN if inner else 1.0
    x_max = np.full(gp.size, np.inf) if xmax is None else xmax * vmargin**2
    tb = limits.bounds("torque", n)

    def inside(g: np.ndarray) -> np.ndarray:  # p' inside each interval of g, (N, 3, n)
        s_in = g[:-1, None] + (g[1:] - g[:-1])[:, None] * np.asarray(_INSIDE)
        return path(s_in.reshape(-1), 1).reshape(g.size - 1, len(_INSIDE), n)

    ps_in = inside(gp) if vb is not None and gp.size > 2 else None

    plain_between: list[np.ndarray] = []
    first_rows: list[tuple] = []  # the first pass's rows (x0 None, untightened)

    def solve(
        x0: np.ndarray | None,
        tight: dict | None = None,
        window: tuple | None = None,
        ends: tuple | None = None,
        keep: np.ndarray | None = None,
    ) -> np.ndarray:
        tight = tight or {}
        if keep is not None:
            if x0 is not None or tight or window is not None:
                raise ValueError("keep: only for a first pass on the whole path")
            # a sub-grid has midpoints of its own: the gridpoints' rows alone (cached)
            rows, sided = _assemble(None, {}) if mid is None else _rows(None, {}, False)
            g = gp[keep]
            xm = x_max[keep]
            if inner and vb is not None and g.size > 2:
                xm = _between(xm, inside(g), vb, None, vmargin)
            x, _ = passes.solve(
                g, *(r[keep] for r in rows[:4]), xm, float(sd_start**2), float(sd_end**2),
                interpolation=discretization == "interpolation",
                lo_in=rows[4][keep] if sided else None, hi_in=rows[5][keep] if sided else None,
            )  # fmt: skip
            return np.sqrt(np.maximum(x, 0.0))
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
        if tool is not None:  # the tool's speed (planners.topp.tool)
            xm = np.minimum(xm, tool.xcap)
        rows, sided = _assemble(x0, tight)
        interpolation = discretization == "interpolation"
        if window is None:
            sl, xs, xe = slice(None), sd_start**2, sd_end**2
        else:
            sl, (xs, xe) = slice(window[0], window[1] + 1), ends
        x, _ = passes.solve(
            gp[sl],
            *(r[sl] for r in rows[:4]),
            xm[sl],
            float(xs),
            float(xe),
            interpolation=interpolation,
            lo_in=rows[4][sl] if sided else None,
            hi_in=rows[5][sl] if sided else None,
        )
        if window is not None:
            return x
        return np.sqrt(np.maximum(x, 0.0))

    def _assemble(x0: np.ndarray | None, tight: dict) -> tuple[list, bool]:
        """The rows at the gridpoints (a, b, lo, hi and, with friction, lo_in, hi_in)."""
        if x0 is None and not tight:
            if not first_rows:
                first_rows.append(_rows(x0, tight))
            return first_rows[0]
        return _rows(x0, tight)

    def _rows(x0: np.ndarray | None, tight: dict, midpoints: bool = True) -> tuple[list, bool]:
        # lo_in, hi_in: the rows' bounds arriving at each gridpoint (Coulomb friction
        # at a reversal has the sign of the motion before it); None: as lo, hi
        a, b, lo, hi, lo_in, hi_in = [], [], [], [], [], []
        if ab is not None:  # qdd = p' u + p'' x
            f = tight.get("acceleration", 1.0)
            a.append(ps)
            b.append(pss)
            lo.append(ab[0] * f * vmargin)  # (n,) or (N + 1, n): broadcast by _columns
            hi.append(ab[1] * f * vmargin)
            lo_in.append(lo[-1])
            hi_in.append(hi[-1])
        rows_c = None
        if coef is not None and tb is not None and not (mid is not None and midpoints):
            f = tight.get("torque", 1.0)
            rows_c = _torque_rows(coef, tb[0] * f, tb[1] * f, 1.0 - vmargin, x0, xmax)
        if rows_c is not None:  # the same rows as below, in C
            B_up, B_lo, L, H, L_in, H_in = rows_c
            if x0 is None:
                a.append(coef["a"])
                b.append(coef["b"])
                lo.append(L)
                hi.append(H)
                lo_in.append(L_in)
                hi_in.append(H_in)
            else:
                a += [coef["a"], coef["a"]]
                b += [B_up, B_lo]
                lo += [-np.inf, L]
                hi += [H, np.inf]
                lo_in += [-np.inf, L_in]
                hi_in += [H_in, np.inf]
        elif coef is not None and tb is not None:
            f = tight.get("torque", 1.0)
            tlo, thi = _torque_margin(tb[0] * f, tb[1] * f, coef, 1.0 - vmargin)
            if x0 is None:  # one two-sided row per joint
                a.append(coef["a"])
                b.append(coef["b"])
                lo.append(tlo - coef["c_lo"])
                hi.append(thi - coef["c_hi"])
                lo_in.append(tlo - coef["c_lo_in"])
                hi_in.append(thi - coef["c_hi_in"])
                if mid is not None and midpoints:
                    f_lim = tb[0] * f, tb[1] * f
                    rows_mid = _mid_rows(gp, coef, mid, (tlo, thi), f_lim)
                    for lst, r in zip((a, b, lo, hi, lo_in, hi_in), rows_mid, strict=True):
                        lst.append(r)
            else:  # viscous: upper and lower rows differ
                b_up, b_lo, c_up, c_lo, c_up_in, c_lo_in = _viscous_rows(coef, x0, xmax)
                inf = np.full((gp.size, n), np.inf)
                ninf = -inf
                a += [coef["a"], coef["a"]]
                b += [b_up, b_lo]
                lo += [ninf, tlo - c_lo]
                hi += [thi - c_up, inf]
                lo_in += [ninf, tlo - c_lo_in]
                hi_in += [thi - c_up_in, inf]
        if tool is not None:  # the tool's acceleration (planners.topp.tool)
            tool_lo = tool.lo()
            a, b, lo, hi = [*a, tool.a], [*b, tool.b], [*lo, tool_lo], [*hi, tool.hi]
            lo_in, hi_in = [*lo_in, tool_lo], [*hi_in, tool.hi]  # no friction in them
        # one-sided rows only with friction (else lo_in, hi_in are lo, hi: not built)
        sided = (
            coef is not None
            and tb is not None
            and (
                coef["c_hi_in"] is not coef["c_hi"]
                or (mid is not None and midpoints and x0 is None)
            )
        )
        sets = (a, b, lo, hi, lo_in, hi_in) if sided else (a, b, lo, hi)
        widths = [blk.shape[1] for blk in a]
        return [_columns(r, widths, gp.size) for r in sets], sided

    return solve


def _torque_rows(
    coef: dict, lo: Any, hi: Any, margin: float, x0: np.ndarray | None, xmax: np.ndarray | None
) -> tuple | None:
    """The torque rows' b (upper and lower, with ``x0`` only: else None) and bounds
    (leaving lo, hi and arriving lo_in, hi_in), (N + 1, n) each: ``_torque_margin`` on
    ``lo``, ``hi`` ((n,) or (N + 1, n)) less the constant terms, with ``x0`` those of
    ``_viscous_rows``; one C call of ``planners/topp/_reach.c`` (the same operations,
    bit for bit), or None where it does not build (the caller's NumPy then)."""
    reach = passes.compiled_passes()
    if reach is None:
        return None
    N1, n = coef["a"].shape
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    rows = N1 if lo.ndim == 2 or hi.ndim == 2 else 1
    f = np.ascontiguousarray
    empty = np.zeros(0)
    sx = empty
    if x0 is not None and xmax is not None and np.isfinite(xmax).all():
        sx = np.sqrt(np.maximum(xmax, 1e-300))
    out = [np.empty((N1, n)) for _ in range(6)] if x0 is not None else [None, None] + [
        np.empty((N1, n)) for _ in range(4)
    ]
    reach.torque_rows(
        N1, n, rows, _dense(lo, (rows, n)), _dense(hi, (rows, n)), float(margin),
        float(margin) / _HEADROOM_FULL, _HEADROOM_FLOOR,
        *(f(coef[k], dtype=float) for k in ("c_hi", "c_lo", "c_hi_in", "c_lo_in", "b", "beta")),
        empty if x0 is None else f(x0, dtype=float), sx,
        *(empty if v is None else v for v in out),
    )  # fmt: skip
    return tuple(out)


def _columns(blocks: list, widths: list, rows: int) -> np.ndarray:
    """The blocks side by side, (rows, sum(widths)): block k is broadcast to (rows,
    widths[k]) (a bound the same at every gridpoint may be given as (widths[k],) or a
    number)."""
    out = np.empty((rows, sum(widths)))
    at = 0
    for blk, w in zip(blocks, widths, strict=True):
        out[:, at : at + w] = blk
        at += w
    return out


_BENT = 0.1  # the share of the margin the rows of a bent interval give back (_mid_rows)


def _mid_rows(gp: np.ndarray, coef: dict, mid: dict, inner: tuple, limit: tuple) -> tuple:
    """Torque rows of each stage that hold its whole interval where the torque bends
    between gridpoints: a, b, lo, hi, lo_in, hi_in (N + 1, 3 n) each, rows of the
    interval's first gridpoint.

    Stage i has u constant over its interval and x linear in s (x = x_i + 2 u
    (s - s_i)), so the torque at the interval's start, middle and end is linear in
    (u, x_i): v_0 = a_i u + b_i x_i + c_i, v_1 = (a_m + h b_m) u + b_m x_i + c_m,
    v_2 = (a_{i+1} + 2 h b_{i+1}) u + b_{i+1} x_i + c_{i+1} (h = s_{i+1} - s_i, m
    the midpoint). A torque quadratic over the interval stays within
    max(v) + |D| / 8 of its three values, D = v_0 - 2 v_1 + v_2: so the rows
    v_k - D / 8 (k = 0, 1, 2), held below the upper limit and above the lower,
    bound it (a hump, D < 0, on the upper; a trough on the lower; the other sign
    is held by the gridpoints' own rows). The torque bends in s where the path's
    third derivative meets a large u (a Cartesian path's rest ends, where the path
    law's p' vanishes: the bend reached 3 % of a limit between gridpoints at the
    margin). They are held ``_BENT`` of the way from the gridpoints' bounds
    ``inner`` to the limit ``limit`` (lo, hi; (n,) or (N + 1, n) each), so they
    bind only where the bend |D| / 8 exceeds that share of the margin (on a smooth
    joint path it stays near 1e-5 of a limit), and the rest of the margin holds the
    torque's cubic part
    (up to ~8e-5 of a limit on the tool benchmark's bent intervals; the verifier
    repairs what exceeds it). Arriving
    (``lo_in``, ``hi_in``): free; the last gridpoint has none. ``mid``:
    ``torque_coefficients`` at the N midpoints.
    """
    N1, n = gp.size, coef["a"].shape[1]
    h = (gp[1:] - gp[:-1])[:, None]
    A = (coef["a"][:-1], mid["a"] + h * mid["b"], coef["a"][1:] + 2 * h * coef["b"][1:])
    B = (coef["b"][:-1], mid["b"], coef["b"][1:])
    Chi = (coef["c_hi"][:-1], mid["c_hi"], coef["c_hi_in"][1:])
    Clo = (coef["c_lo"][:-1], mid["c_lo"], coef["c_lo_in"][1:])

    def bent(v: tuple) -> list:  # v_k - (v_0 - 2 v_1 + v_2) / 8, k = 0, 1, 2
        d = (v[0] - 2 * v[1] + v[2]) / 8
        return [vk - d for vk in v]

    tlo, thi = (np.broadcast_to(v, (N1, n))[:-1] for v in inner)
    llo, lhi = (np.broadcast_to(v, (N1, n))[:-1] for v in limit)
    hi_b, lo_b = thi + _BENT * (lhi - thi), tlo + _BENT * (llo - tlo)
    out = []
    for rows in (bent(A), bent(B), [lo_b - c for c in bent(Clo)], [hi_b - c for c in bent(Chi)]):
        last = 0.0 if len(out) < 2 else (-np.inf if len(out) == 2 else np.inf)
        full = np.full((N1, 3 * n), last)
        full[:-1] = np.concatenate(rows, axis=1)
        out.append(full)
    free = np.full((N1, 3 * n), np.inf)
    return (*out, -free, free)


_HEADROOM_FULL = 0.2  # a row with this share of its limit free at rest keeps the whole margin
_HEADROOM_FLOOR = 5e-3  # and the margin is kept for at least this share of free limit


def _torque_margin(lo: Any, hi: Any, coef: dict, margin: float) -> tuple[Any, Any]:
    """The torque bounds ``lo``, ``hi`` ((n,) or (N + 1, n)) moved inside by ``margin``
    of the limit, or less where the row has little headroom over its static load
    (gravity and Coulomb friction, ``c``) at a gridpoint; (N + 1, n) each.

    Between gridpoints the torque exceeds the rows by ~1e-5 of its range, which
    the margin keeps below the limit. A joint whose static load nearly reaches a
    limit has almost none of it left for motion, and a margin of the whole limit
    takes a large share of that (a drive at 99.8 % of its limit at rest lost
    0.7 % of the duration to a 1e-4 margin). The margin is therefore at most
    ``margin / _HEADROOM_FULL`` of the headroom (a row with under that share of
    its limit free loses at most ~margin / (2 _HEADROOM_FULL) of its time), and
    never less than that share of ``_HEADROOM_FLOOR`` of the limit; what still
    overshoots the verifier repairs locally."""
    if margin == 0.0:
        return lo, hi
    up = np.maximum(coef["c_hi"], coef["c_hi_in"])
    dn = np.minimum(coef["c_lo"], coef["c_lo_in"])
    share = margin / _HEADROOM_FULL  # of the headroom, where it is under _HEADROOM_FULL
    m_hi = np.minimum(margin * hi, share * np.maximum(hi - up, _HEADROOM_FLOOR * hi))
    m_lo = np.minimum(-margin * lo, share * np.maximum(dn - lo, -_HEADROOM_FLOOR * lo))
    return lo + m_lo, hi - m_hi


_INSIDE = (0.25, 0.5, 0.75)  # where the velocity limit is also looked at in an interval


def _between(
    xm: np.ndarray,
    ps_in: np.ndarray,
    vb: tuple,
    fv: np.ndarray | None,
    vmargin: float,
    compiled: bool = True,
) -> np.ndarray:
    """``xm`` (N + 1,) lowered so the joint velocities hold inside the intervals too.

    TOPP-RA bounds x = sd^2 at the gridpoints; between them x is linear in s
    and p' turns, so with both ends at their bound a joint velocity
    p'_j(s) sqrt(x(s)) can exceed its limit (~1e-5 on a curved path at the
    velocity limit). At quarter points s_q of each interval, two
    pairs of end bounds each keep x(s_q) (a convex combination of the ends' x)
    within B_q = min_j v_j^2 / p'_j(s_q)^2: (a) both ends' bounds divided by
    phi = max_q x_bound(s_q) / B_q, tight where both ends sit at a smooth limit
    curve (a cruise); (b) both ends capped at min_q B_q, tight where one end's
    bound is far above the other's (near a reversal, where (a) alone made a
    coarse grid 2.5 % slow and (b) alone a cruise 0.5 % slow). Each interval
    takes the pair that keeps more of the bounds at the ends that can bind, each
    gridpoint the smaller of its two intervals' bounds. In C where
    ``planners/topp/_reach.c`` builds (``compiled``), else NumPy; the same
    operations, equal to round-off.
    """
    lo, hi = vb
    if fv is not None:
        f = np.minimum(fv[:-1], fv[1:])[:, None, :]
        lo, hi = lo * f, hi * f
    reach = passes.compiled_passes() if compiled else None
    if reach is not None:
        N, _, n = ps_in.shape
        out = np.empty(N + 1)
        if fv is None:  # one row of bounds for every interval
            lo_c, hi_c = _dense(lo, (n,)), _dense(hi, (n,))
        else:
            lo_c = np.ascontiguousarray(np.reshape(lo, (N, n)), dtype=float)
            hi_c = np.ascontiguousarray(np.reshape(hi, (N, n)), dtype=float)
        reach.between(
            N, n, np.ascontiguousarray(xm, dtype=float),
            np.ascontiguousarray(ps_in, dtype=float), lo_c, hi_c, lo_c.size // n,
            float(vmargin), out,
        )  # fmt: skip
        return out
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




def _xmax(ps: np.ndarray, vb: Any, compiled: bool = True) -> np.ndarray | None:
    """The largest x = sd^2 the velocity limits allow at each gridpoint, (N + 1,);
    ``vb``: the bounds (n,) or (N + 1, n) each. In C where ``planners/topp/_reach.c``
    builds (``compiled``; bit for bit), else NumPy."""
    if vb is None:
        return None
    lo, hi = vb
    reach = passes.compiled_passes() if compiled else None
    if reach is not None and ps.ndim == 2 and ps.shape[0] >= 1 and ps.shape[1] >= 1:
        N1, n = ps.shape
        rows = 1 if np.ndim(lo) < 2 and np.ndim(hi) < 2 else N1
        f = np.ascontiguousarray
        lo_c, hi_c = _dense(lo, (rows, n)), _dense(hi, (rows, n))
        out = np.empty(N1)
        reach.xmax(N1, n, f(ps, dtype=float), lo_c, hi_c, rows, out)
        return out
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        r = np.where(ps > 0, hi / ps, np.where(ps < 0, lo / ps, np.inf))
        return reduce2(np.minimum, r, 1) ** 2  # a tiny p' gives inf: no bound there


def _dense(v: Any, shape: tuple) -> np.ndarray:
    """``v`` broadcast to ``shape``, C-contiguous float64, for the C loops (which read
    its values flat): ``v`` itself where it already holds them in that order (one row
    of bounds for one row), sparing np.broadcast_to's ~5 us."""
    a = np.asarray(v, dtype=float)
    if a.size == math.prod(shape) and a.shape[-1:] == shape[-1:]:
        return np.ascontiguousarray(a)
    return np.ascontiguousarray(np.broadcast_to(a, shape))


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
    A, B, C, C_in = _split_rows(coef, x0, xmax)
    n = coef["a"].shape[1]
    eye = np.eye(n)
    F = np.block([[eye, np.zeros((n, n))], [np.zeros((n, n)), -eye]])
    g = np.concatenate([hi, -lo])
    return TorqueCoefficients(gp, A, B, C, F, g, discretization, c_in=C_in)


def _split_rows(coef: dict, x0: np.ndarray | None, xmax: np.ndarray | None) -> tuple:
    """``_split_torque``'s rows a, b, c and the arriving c (N + 1, 2n) each: the upper
    rows (over-estimated viscous torque) in the first n columns, the lower in the
    last n."""
    a = coef["a"]
    b_up, b_lo, c_up, c_lo, c_up_in, c_lo_in = _viscous_rows(coef, x0, xmax)
    A = np.concatenate([a, a], axis=1)
    B = np.concatenate([b_up, b_lo], axis=1)
    C = np.concatenate([c_up, c_lo], axis=1)
    C_in = np.concatenate([c_up_in, c_lo_in], axis=1)
    return A, B, C, C_in


def _viscous_rows(coef: dict, x0: np.ndarray | None, xmax: np.ndarray | None) -> tuple:
    """The x and constant coefficients of the upper rows (over-estimated viscous
    torque) and of the lower (under-estimated), leaving and arriving: b_up, b_lo,
    c_up, c_lo, c_up_in, c_lo_in (N + 1, n) each (``coef``'s own arrays where
    ``x0`` is None: not to be written to)."""
    b, beta = coef["b"], coef["beta"]
    if x0 is None:
        return b, b, coef["c_hi"], coef["c_lo"], coef["c_hi_in"], coef["c_lo_in"]
    r0 = np.sqrt(x0)[:, None]
    tan_b, tan_c = beta / (2 * r0), beta * r0 / 2  # beta * tangent
    if xmax is not None and np.isfinite(xmax).all():
        chord_b = beta / np.sqrt(np.maximum(xmax, 1e-300))[:, None]
    else:
        chord_b = np.zeros_like(beta)
    pos = beta >= 0
    # over-estimate of beta sd: tangent where beta >= 0, chord where beta < 0;
    # under-estimate: chord where beta >= 0, tangent where beta < 0
    c_pos, c_neg = np.where(pos, tan_c, 0.0), np.where(pos, 0.0, tan_c)
    return (
        b + np.where(pos, tan_b, chord_b),
        b + np.where(pos, chord_b, tan_b),
        coef["c_hi"] + c_pos,
        coef["c_lo"] + c_neg,
        coef["c_hi_in"] + c_pos,
        coef["c_lo_in"] + c_neg,
    )



def _tool_constraint(gp: np.ndarray, tool: Any, discretization: str) -> TorqueCoefficients:
    """The tool rows a u + b x <= hi and the speed cap x <= xcap as one toppra
    constraint F (a u + b x + c) <= 0 (``TorqueCoefficients``)."""
    finite = np.isfinite(tool.xcap)[:, None]  # no cap (the tool at rest in s): 0 <= 0
    cap = np.where(finite, tool.xcap[:, None], 0.0)
    A = np.concatenate([tool.a, np.zeros_like(cap)], axis=1)
    B = np.concatenate([tool.b, finite.astype(float)], axis=1)
    C = np.concatenate([-tool.hi, -cap], axis=1)
    m = A.shape[1]
    return TorqueCoefficients(gp, A, B, C, np.eye(m), np.zeros(m), discretization)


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

