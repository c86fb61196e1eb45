"""Optimal control of the arm's dynamics with CasADi (Opti, IPOPT): minimum time or effort.

Direct multiple shooting on the symbolic forward dynamics of ``trajdyn.symbolic``
(traced from the same RNE source as the numeric dynamics, friction and motor
inertia included):

- ``intervals`` N equal intervals of length h = T / N; states x_k = (q_k, qd_k)
  at the N + 1 nodes; torque tau_k constant on each interval (the control);
- x_{k+1} = RK4(x_k, tau_k, h) with ``substeps`` Runge-Kutta steps per interval;
- bounds: the robot's position limits at every node, the velocity limits at
  every sub-step end (``stage_velocity=True`` adds the Runge-Kutta stages: less
  overshoot between nodes, a shorter result, but a harder NLP: on the UR5 test
  case 618 IPOPT iterations instead of ~130),
  the torque limits on every tau_k, and optional acceleration limits at both
  ends of every interval; each shrunk by ``margin`` (relative) so that the
  returned trajectory, which interpolates the integrator's states, still holds
  the limits between the nodes;
- ``objective="time"``: minimise T (free); ``"effort"``: T = ``duration`` fixed,
  minimise the integrated squared torque h sum_k |tau_k|^2;
- optional intermediate ``waypoints`` (M, n): q at nodes evenly spaced in k.

The initial guess comes from ``time_optimal`` along a spline through start,
waypoints and goal (time-scaled to ``duration`` for "effort"), sampled at the
nodes (states) and interval midpoints (torques); every Runge-Kutta stage
acceleration starts at the forward dynamics of its own stage (explicit RK4 on
the guess), so the RNE residuals start at zero.

The NLP is scaled so that IPOPT sees O(1) unknowns and constraints: T = T_ref s
(T_ref the guess's duration), torques over their limits, velocities over their
limits, stage accelerations over their limits (or the guess's peaks), RNE
residuals over the torque limits. Unscaled, the benchmark's Puma 560 and UR5
min-time cases hit the 1000-iteration limit at 20 intervals; scaled they take
~50-100 iterations at 50. IPOPT stops at ``tol`` or after 10 acceptable
iterations in a row (scaled error 1e-5, constraints 1e-6: at 50 intervals the
duration is then within ~2e-4 of where hundreds more iterations creep to);
``info["status"]`` says which (``Solve_Succeeded``, ``Solved_To_Acceptable_Level``).

Coulomb friction enters ``rne`` through sign(qd), which IPOPT sees as piecewise
constant (zero derivative; the Puma 560 with friction hit the iteration limit
at 50 intervals). ``friction_eps="auto"`` (the default) replaces it inside the
NLP by tanh(qd / 0.05) for a robot with Coulomb friction; a number, or a list
(solved in turn, each warm-started from the last; ``None`` is the exact sign),
chooses the smoothing. The returned trajectory is always rebuilt and verified
on the exact model, so the smoothing shows up as ``info["time_scale"]`` > 1
(the exact friction needs more torque near rest and at velocity reversals).

The Runge-Kutta stages are implicit in the accelerations: each stage's
acceleration is a decision variable with the residual rne(q, qd, a) - tau = 0,
so no mass matrix is inverted symbolically (the explicit forward dynamics
make IPOPT's derivatives several times dearer). ``expand`` turns the problem
into SX (cheaper iterations, dearer set-up).

The returned ``Trajectory`` is piecewise quintic on the Runge-Kutta sub-steps:
on each sub-step it matches the integrator's positions and velocities at both
ends and the accelerations of the forward dynamics with that interval's
torque, so its inverse-dynamics torques at the sub-step nodes equal tau_k.
For a rest-to-rest motion it is then re-sampled densely and, where the
interpolated motion exceeds a limit between nodes (a velocity limit is held
only at the sub-step ends), slowed down uniformly by the smallest factor that
holds every limit (``info["time_scale"]``).
"""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np
from scipy.interpolate import PPoly

import trajdyn
import trajdyn.symbolic as tsym
from planners.limits import InfeasibleError, Limits
from planners.path import JointPath
from planners.trajectory import Trajectory
from trajdyn.chain import chain

OBJECTIVES = ("time", "effort")


def _rne_function(robot: Any, friction_eps: float | None) -> ca.Function:
    """rne(q, qd, a, g), with Coulomb friction's sign(qd) replaced by tanh(qd / eps)
    when ``friction_eps`` is given and the robot has Coulomb friction."""
    ch = chain(robot)
    if friction_eps is None or not np.any(ch.Tc):
        return tsym.rne(robot)
    n = robot.n
    base = tsym.rne(robot.without_friction())
    q, qd, a, g = (ca.SX.sym(s, k) for s, k in (("q", n), ("qd", n), ("a", n), ("g", 3)))
    sgn = ca.tanh(qd / friction_eps)
    hd, hs = 0.5 * (ch.Tc[:, 0] - ch.Tc[:, 1]), 0.5 * (ch.Tc[:, 0] + ch.Tc[:, 1])
    F = ca.DM(ch.B_visc) * qd + ca.DM(hd) * sgn + ca.DM(hs) * sgn * sgn
    return ca.Function("rne_smooth", [q, qd, a, g], [base(q, qd, a, g) + F])


class ConvergenceError(RuntimeError):
    """IPOPT stopped without a solution and without proving the problem infeasible
    (iteration limit, failed restoration, ...): the motion may well exist.

    Attributes: ``status`` (IPOPT's return status), ``solves`` (one dict per
    NLP solved: friction smoothing, status, iterations). Also reachable as
    ``planners.optimal.ConvergenceError``.
    """

    def __init__(self, message: str, *, status: str = "", solves: list | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.solves = solves or []


# IPOPT statuses that mean the constraints admit no point (locally)
_INFEASIBLE = ("Infeasible_Problem_Detected",)


def _failure(status: str, objective: str, runs: list) -> Exception:
    if status in _INFEASIBLE:
        return InfeasibleError(
            f"optimal: IPOPT found no solution ({status}); "
            + ("the duration may be too short, or " if objective == "effort" else "")
            + "the limits may admit no motion between these states",
            where=status,
        )
    its = sum(r["iterations"] for r in runs)
    return ConvergenceError(
        f"optimal: IPOPT did not converge ({status}, {its} iterations); the problem may "
        "still be feasible: try fewer intervals (e.g. 20), substeps=1, a larger max_iter, "
        "friction_eps for a robot with Coulomb friction, or ipopt_options "
        '(e.g. {"mu_strategy": "adaptive"})',
        status=status,
        solves=runs,
    )


def _friction_schedule(robot: Any, friction_eps: Any) -> list:
    """The Coulomb smoothings to solve in turn (None: the exact sign(qd))."""
    has = bool(np.any(chain(robot).Tc))
    if isinstance(friction_eps, str):
        if friction_eps != "auto":
            raise ValueError(
                f'friction_eps: expected "auto", a number or a list, got {friction_eps!r}'
            )
        return list(_AUTO_EPS) if has else [None]
    if friction_eps is None:
        return [None]
    eps = [
        None if e is None else float(e)
        for e in np.atleast_1d(np.asarray(friction_eps, dtype=object))
    ]
    for e in eps:
        if e is not None and not (np.isfinite(e) and e > 0):
            raise ValueError(f"friction_eps: expected positive numbers, got {friction_eps!r}")
    return eps if has else [None]


_AUTO_EPS = (0.05,)


def _implicit_rk4(
    robot: Any,
    substeps: int,
    tau_scale: np.ndarray,
    acc_scale: np.ndarray,
    friction_eps: Any = "auto",
) -> ca.Function:
    """(x, tau, h, A) -> (substep end states (2n, substeps), stage residuals (n, 4 substeps),
    stage velocities (n, 3 substeps)).

    A (n, 4 substeps) holds the stage accelerations, divided by ``acc_scale``,
    as unknowns; a residual is (rne(q, qd, a) - tau) / tau_scale at a stage's
    state, so no mass matrix is inverted symbolically (cheap derivatives; the
    stage accelerations are the forward dynamics once the residuals vanish).
    """
    n = robot.n
    rne = _rne_function(robot, friction_eps)
    g = ca.DM(np.asarray(robot.gravity, dtype=float))
    ts, acs = ca.DM(tau_scale), ca.DM(acc_scale)
    x, u, h = ca.SX.sym("x", 2 * n), ca.SX.sym("u", n), ca.SX.sym("h")
    A = ca.SX.sym("A", n, 4 * substeps)
    dt = h / substeps
    z = x
    ends, res, vel = [], [], []
    for i in range(substeps):
        a = [A[:, 4 * i + j] * acs for j in range(4)]
        stages = [z]
        k = []
        for j in range(4):
            zj = stages[j]
            res.append((rne(zj[:n], zj[n:], a[j], g) - u) / ts)
            k.append(ca.vertcat(zj[n:], a[j]))
            if j < 3:
                stages.append(z + (dt / 2 if j < 2 else dt) * k[j])
                vel.append(stages[-1][n:])
        z = z + dt / 6 * (k[0] + 2 * k[1] + 2 * k[2] + k[3])
        ends.append(z)
    return ca.Function(
        "irk4", [x, u, h, A], [ca.horzcat(*ends), ca.horzcat(*res), ca.horzcat(*vel)]
    )


def _stage_accels(robot: Any, X: np.ndarray, U: np.ndarray, h: float, substeps: int) -> np.ndarray:
    """The explicit RK4 stage accelerations from every node with its torque, laid out
    as the implicit scheme's unknowns: (n, 4 substeps N)."""
    n = robot.n
    N = U.shape[1]
    tau = U.T
    dt = h / substeps
    z = X[:, :-1].T.copy()
    out = np.zeros((N, substeps, 4, n))

    def acc(zz: np.ndarray) -> np.ndarray:
        return trajdyn.accel(robot, zz[:, :n], zz[:, n:], tau)

    for i in range(substeps):
        ks = []
        zj = z
        for j in range(4):
            a = acc(zj)
            out[:, i, j] = a
            ks.append(np.hstack([zj[:, n:], a]))
            if j < 3:
                zj = z + (dt / 2 if j < 2 else dt) * ks[j]
        z = z + dt / 6 * (ks[0] + 2 * ks[1] + 2 * ks[2] + ks[3])
    return out.reshape(N, 4 * substeps, n).transpose(2, 0, 1).reshape(n, -1)


def _rk4_numeric(robot: Any, X: np.ndarray, U: np.ndarray, h: float, substeps: int) -> np.ndarray:
    """Explicit RK4 with trajdyn.accel from every node: sub-step states (N, substeps + 1, 2n)."""
    n = robot.n
    tau = U.T
    dt = h / substeps
    z = X[:, :-1].T.copy()
    out = [z]

    def f(zz: np.ndarray) -> np.ndarray:
        return np.hstack([zz[:, n:], trajdyn.accel(robot, zz[:, :n], zz[:, n:], tau)])

    for _ in range(substeps):
        k1 = f(z)
        k2 = f(z + dt / 2 * k1)
        k3 = f(z + dt / 2 * k2)
        k4 = f(z + dt * k3)
        z = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(z)
    return np.stack(out, axis=1)


def _vector(value: Any, n: int, name: str) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {n} numbers") from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name}: expected a finite array of shape ({n},), got {v.shape}")
    return v


def optimal(
    robot: Any,
    start: Any,
    goal: Any,
    limits: Limits,
    objective: str = "time",
    intervals: int = 50,
    *,
    duration: float | None = None,
    waypoints: Any = None,
    start_velocity: Any = None,
    goal_velocity: Any = None,
    substeps: int = 1,
    margin: float = 2e-3,
    warm_start: bool = True,
    expand: bool = True,
    stage_velocity: bool = False,
    verify: bool = True,
    max_iter: int = 1000,
    tol: float = 1e-8,
    verbose: bool = False,
    friction_eps: Any = "auto",
    ipopt_options: dict | None = None,
) -> Trajectory:
    """The minimum-time (or minimum-effort) motion of ``robot`` from ``start`` to ``goal``.

    ``start``, ``goal``: joint positions (n,); ``start_velocity``,
    ``goal_velocity``: (n,), default rest. ``limits``: ``planners.Limits`` with
    a torque limit (required) and optional velocity and acceleration limits
    (jerk is not limited: torque is piecewise constant). ``objective``:
    ``"time"`` (free final time) or ``"effort"`` (``duration`` required).
    ``intervals``: shooting intervals N; ``substeps``: RK4 steps per interval
    (default 1: at 50 intervals 2 substeps cost 2-5x the time and the Puma 560
    with friction no longer converged; 2 holds the velocity limits more tightly
    between nodes on coarse grids).
    ``waypoints``: (M, n) positions to pass, at evenly spaced nodes.

    Returns a ``Trajectory`` (method ``"optimal"``); ``info`` has the node
    times, states and torques, the objective, IPOPT's status and iteration
    count (``info["solves"]``: one entry per NLP), and the warm start's
    duration. ``friction_eps``: see the module docstring; ``ipopt_options``:
    extra IPOPT options (they override the defaults, e.g. ``{"mu_strategy":
    "adaptive"}``).

    Raises ``InfeasibleError`` (a ``ValueError``) when a start, goal or
    waypoint is outside the limits or IPOPT proves the NLP infeasible
    (``Infeasible_Problem_Detected``, e.g. a too short ``duration``), and
    ``ConvergenceError`` (a ``RuntimeError``, also ``optimal.ConvergenceError``)
    when IPOPT stops otherwise (iteration limit, failed restoration): the
    motion may exist; the message says what to try. Never returns an
    unconverged trajectory.
    """
    t_start = time.perf_counter()
    n = robot.n
    if objective not in OBJECTIVES:
        raise ValueError(f"objective: expected one of {OBJECTIVES}, got {objective!r}")
    if not isinstance(limits, Limits):
        raise ValueError(f"limits: expected planners.Limits, got {type(limits).__name__}")
    limits.check_n(n)
    tb = limits.bounds("torque", n)
    if tb is None:
        raise ValueError("limits: optimal needs a torque limit (torque is the control)")
    N = int(intervals)
    if N < 2:
        raise ValueError(f"intervals: expected at least 2, got {intervals}")
    if objective == "effort":
        if duration is None:
            raise ValueError('duration: required for objective="effort"')
        duration = float(duration)
        if not np.isfinite(duration) or duration <= 0:
            raise ValueError(f"duration: expected a positive number, got {duration}")
    q0, q1 = _vector(start, n, "start"), _vector(goal, n, "goal")
    v0 = np.zeros(n) if start_velocity is None else _vector(start_velocity, n, "start_velocity")
    v1 = np.zeros(n) if goal_velocity is None else _vector(goal_velocity, n, "goal_velocity")
    W = np.zeros((0, n))
    if waypoints is not None:
        W = np.asarray(waypoints, dtype=float).reshape(-1, n)
        if not np.all(np.isfinite(W)):
            raise ValueError("waypoints: contains NaN or infinite values")
    nodes = [round((i + 1) * N / (len(W) + 1)) for i in range(len(W))]
    ql = np.asarray(robot.qlim, dtype=float)
    for name, q in (
        ("start", q0),
        ("goal", q1),
        *((f"waypoints[{i}]", w) for i, w in enumerate(W)),
    ):
        bad = np.flatnonzero((q < ql[:, 0]) | (q > ql[:, 1]))
        if bad.size:
            j = int(bad[0])
            raise InfeasibleError(
                f"{name}: joint {j} at {q[j]:.6g} is outside its limits {ql[j].tolist()}",
                limit="position",
                joint=j,
                where=name,
            )
    # gravity must be holdable at the rest states
    for name, q, v in (("start", q0, v0), ("goal", q1, v1)):
        if not np.any(v):
            G = trajdyn.gravload(robot, q)
            over = np.flatnonzero((G > tb[1]) | (G < tb[0]))
            if over.size:
                j = int(over[0])
                raise InfeasibleError(
                    f"{name}: joint {j} needs {G[j]:.6g} N m to hold against gravity; "
                    f"its limit is {tb[1][j]:.6g} N m",
                    limit="torque",
                    joint=j,
                    where=name,
                )

    shrink = 1.0 - margin
    lo_t, hi_t = tb[0] * shrink, tb[1] * shrink
    vb = limits.bounds("velocity", n)
    ab = limits.bounds("acceleration", n)

    # warm start
    t0 = time.perf_counter()
    guess = _guess(robot, q0, q1, W, limits, N, duration, warm_start, v0, v1)
    t_guess = time.perf_counter() - t0

    # Scaling: IPOPT sees O(1) unknowns and constraints. T = T_ref s (s ~ 1),
    # torques over their limits, velocities over their limits (or the guess's
    # peak), stage accelerations over their limits (or the guess's peak), the
    # RNE residuals in units of the torque limits.
    tsc = np.maximum(np.abs(tb[0]), np.abs(tb[1]))
    qd_peak = np.max(np.abs(guess["X"][n:]), axis=1)
    vsc = np.maximum(vb[1], -vb[0]) if vb is not None else np.maximum(qd_peak, 1e-2 + 0 * qd_peak)
    vsc = np.maximum(vsc, 1e-3)
    h_guess = (guess["T"] if objective == "time" else duration) / N
    A0 = _stage_accels(robot, guess["X"], guess["U"], h_guess, substeps)
    if ab is not None:
        asc = np.maximum(ab[1], -ab[0])
    else:
        asc = np.maximum(np.max(np.abs(A0), axis=1), 1.0)
    Tref = float(guess["T"]) if objective == "time" else float(duration)
    sx = np.concatenate([np.ones(n), vsc])

    def solve(init: dict, eps: float | None, iters: int) -> dict:
        opti = ca.Opti()
        Xs_ = opti.variable(2 * n, N + 1)
        Us_ = opti.variable(n, N)
        As_ = opti.variable(n, 4 * substeps * N)
        X = ca.diag(ca.DM(sx)) @ Xs_
        U = ca.diag(ca.DM(tsc)) @ Us_
        if objective == "time":
            S = opti.variable()
            opti.subject_to(opti.bounded(1e-3 / Tref, S, 1e3 / Tref))
            opti.set_initial(S, init["T"] / Tref)
            T = Tref * S
            opti.minimize(S)
        else:
            T = duration
        h = T / N
        step = _implicit_rk4(robot, substeps, tsc, asc, eps)
        F = step.map(N, "serial")
        ends, res, svel = F(X[:, :N], U, h, As_)
        opti.subject_to(ca.vec(res) == 0)
        isx = ca.DM(1.0 / sx)
        opti.subject_to(Xs_[:, 1:] == ca.diag(isx) @ ends[:, substeps - 1 :: substeps])
        opti.subject_to(Xs_[:n, 0] == q0)
        opti.subject_to(Xs_[n:, 0] == v0 / vsc)
        opti.subject_to(Xs_[:n, N] == q1)
        opti.subject_to(Xs_[n:, N] == v1 / vsc)
        for k, w in zip(nodes, W, strict=True):
            opti.subject_to(Xs_[:n, k] == w)
        opti.subject_to(opti.bounded(ca.repmat(lo_t / tsc, 1, N), Us_, ca.repmat(hi_t / tsc, 1, N)))
        finite = np.isfinite(ql).all(axis=1)
        if finite.any():
            idx = np.flatnonzero(finite).tolist()
            opti.subject_to(
                opti.bounded(
                    ca.repmat(ql[idx, 0], 1, N + 1), Xs_[idx, :], ca.repmat(ql[idx, 1], 1, N + 1)
                )
            )
        if vb is not None:
            # at the sub-step ends, and optionally at the Runge-Kutta stages (mid-step)
            vel = ca.horzcat(ends[n:, :], svel) if stage_velocity else ends[n:, :]
            m = (4 if stage_velocity else 1) * N * substeps
            ivs = ca.diag(ca.DM(1.0 / vsc))
            opti.subject_to(
                opti.bounded(
                    ca.repmat(vb[0] * shrink / vsc, 1, m),
                    ivs @ vel,
                    ca.repmat(vb[1] * shrink / vsc, 1, m),
                )
            )
        if ab is not None:
            m = 4 * substeps * N
            opti.subject_to(
                opti.bounded(
                    ca.repmat(ab[0] * shrink / asc, 1, m),
                    As_,
                    ca.repmat(ab[1] * shrink / asc, 1, m),
                )
            )
        if objective == "effort":
            opti.minimize(h * ca.sumsqr(U) / float(np.sum(tsc**2)))
        opti.set_initial(Xs_, init["X"] / sx[:, None])
        opti.set_initial(Us_, init["U"] / tsc[:, None])
        opti.set_initial(As_, init["A"] / asc[:, None])
        ipopt = {
            "print_level": 5 if verbose else 0,
            "max_iter": int(iters),
            "tol": tol,
            "constr_viol_tol": 1e-9,
            # at 50 intervals IPOPT reaches the optimum to ~1e-4 in T within ~100
            # iterations, then creeps (dual infeasibility ~5e-6, negative curvature)
            # for hundreds more: stop at 10 acceptable iterations in a row
            "acceptable_tol": 1e-5,
            "acceptable_iter": 10,
            "acceptable_constr_viol_tol": 1e-6,
        }
        ipopt.update(ipopt_options or {})
        opti.solver(
            "ipopt", {"print_time": verbose, "ipopt.sb": "yes", "expand": bool(expand)}, ipopt
        )
        try:
            sol = opti.solve()
            get = sol.value
            ok = True
        except RuntimeError:
            get = opti.debug.value
            ok = False
        stats = opti.stats()
        out = {
            "ok": ok,
            "status": stats.get("return_status", ""),
            "iterations": int(stats.get("iter_count", -1)),
            "X": np.asarray(get(X)).reshape(2 * n, N + 1),
            "U": np.asarray(get(U)).reshape(n, N),
            "A": np.asarray(get(As_)).reshape(n, -1) * asc[:, None],
            "T": float(get(T)) if objective == "time" else float(duration),
        }
        out["objective_value"] = out["T"] if objective == "time" else float(get(h * ca.sumsqr(U)))
        return out

    eps_list = _friction_schedule(robot, friction_eps)
    init = {"T": Tref, "X": guess["X"], "U": guess["U"], "A": A0}
    t0 = time.perf_counter()
    runs = []
    for eps in eps_list:
        r = solve(init, eps, int(max_iter))
        runs.append({"friction_eps": eps, "status": r["status"], "iterations": r["iterations"]})
        if not r["ok"]:
            raise _failure(r["status"], objective, runs)
        init = r
    t_solve = time.perf_counter() - t0
    status = r["status"]
    Xs, Us, Tv, obj_value = r["X"], r["U"], r["T"], r["objective_value"]
    Xs[:n, N], Xs[n:, N] = q1, v1
    pp = _ppoly(robot, Xs, Us, Tv, substeps)
    info = {
        "time_scale": 1.0,
        "grid": N * substeps,
        "objective": objective,
        "objective_value": obj_value,
        "status": status,
        "iterations": sum(x["iterations"] for x in runs),
        "solves": runs,
        "node_times": (np.arange(N + 1) * Tv / N).tolist(),
        "torques": Us.T.tolist(),
        "warm_start_duration": guess.get("T0"),
        "margin": margin,
        "timings": {
            "warm_start_s": t_guess,
            "solve_s": t_solve,
            "total_s": time.perf_counter() - t_start,
        },
    }
    traj = Trajectory(pp, tuple(robot.joint_names), "optimal", info)
    if verify and not np.any(v0) and not np.any(v1):
        # rest to rest: slow down uniformly where the interpolated motion exceeds a
        # limit between the nodes (velocity overshoot within an interval)
        from planners.time_optimal import measure

        k, peaks = measure(robot, traj, limits)
        traj.info["sampled_peaks"] = peaks
        if k > 1.0:
            traj = traj.scaled(k)
    if verify:  # planners.verify: exact kinematic extremes, torque with an error bound
        from planners.verify import require

        require(robot, traj, limits, "optimal")
    return traj


def _guess(
    robot: Any,
    q0: np.ndarray,
    q1: np.ndarray,
    W: np.ndarray,
    limits: Limits,
    N: int,
    duration: float | None,
    warm_start: bool,
    v0: np.ndarray,
    v1: np.ndarray,
) -> dict:
    n = robot.n
    pts = np.vstack([q0, W, q1])
    tr = None
    if warm_start and not np.any(v0) and not np.any(v1):
        kin = Limits(
            velocity=limits.velocity, acceleration=limits.acceleration, torque=limits.torque
        )
        try:
            tr = _time_optimal(robot, pts, kin)
        except (InfeasibleError, ValueError):
            tr = None
    if tr is not None:
        T0 = tr.duration
        T = T0 if duration is None else duration
        s = tr.scaled(T / T0)
        t = np.linspace(0, T, N + 1)
        smp = s.sample(t)
        tm = (t[:-1] + t[1:]) / 2
        m = s.sample(tm)
        tau = trajdyn.rne(robot, m.q, m.qd, m.qdd)
        lo, hi = limits.bounds("torque", n)
        X = np.vstack([smp.q.T, smp.qd.T])
        return {"T": T, "T0": T0, "X": X, "U": np.clip(tau, lo, hi).T}
    T = duration if duration is not None else 1.0
    lam = np.linspace(0, 1, N + 1)
    q = q0[:, None] + (q1 - q0)[:, None] * lam[None, :]
    qd = np.tile((q1 - q0)[:, None] / T, (1, N + 1))
    G = trajdyn.gravload(robot, q.T[:-1])
    return {"T": T, "T0": None, "X": np.vstack([q, qd]), "U": G.T}


def _time_optimal(robot: Any, pts: np.ndarray, lim: Limits) -> Trajectory:
    from planners.time_optimal import time_optimal

    kinds = ("cubic", "pchip")
    for kind in kinds:
        try:
            return time_optimal(robot, JointPath(pts, kind=kind, qlim=None), lim, gridpoints=100)
        except InfeasibleError:
            if kind == kinds[-1]:
                raise
    raise AssertionError("unreachable")


def _ppoly(robot: Any, X: np.ndarray, U: np.ndarray, T: float, substeps: int) -> PPoly:
    """Quintic Hermite pieces on the RK4 sub-steps (positions, velocities from the
    integrator, accelerations from the forward dynamics with the interval's torque)."""
    n = robot.n
    N = U.shape[1]
    h = T / N
    dt = h / substeps
    # states at every sub-step start and end: (N, substeps + 1, 2n)
    Z = _rk4_numeric(robot, X, U, h, substeps)
    Z[:, -1, :] = X[:, 1:].T  # the solver's nodes (continuity to its tolerance)
    q, qd = Z[..., :n].reshape(-1, n), Z[..., n:].reshape(-1, n)
    tau = np.repeat(U.T, substeps + 1, axis=0)
    # Coulomb friction switches with sign(qd), nothing at qd = 0: where a joint is at
    # rest (the rest states), take the one-sided limit in the direction it moves on
    # that sub-step, so the interpolant's acceleration is the one the motor sees
    # just after (before) it, not the frictionless one at the instant itself.
    Q = Z[..., :n]
    step = np.concatenate([Q[:, 1:] - Q[:, :-1], Q[:, -1:] - Q[:, -2:-1]], axis=1)
    rest = (np.abs(qd) < 1e-12) & (step.reshape(-1, n) != 0)
    qd_eval = np.where(rest, 1e-12 * np.sign(step.reshape(-1, n)), qd)
    qdd = trajdyn.accel(robot, q, qd_eval, tau)
    q, qd, qdd = (a.reshape(N, substeps + 1, n) for a in (q, qd, qdd))
    y0, y1 = q[:, :-1].reshape(-1, n), q[:, 1:].reshape(-1, n)
    v0, v1 = qd[:, :-1].reshape(-1, n) * dt, qd[:, 1:].reshape(-1, n) * dt
    a0, a1 = qdd[:, :-1].reshape(-1, n) * dt**2, qdd[:, 1:].reshape(-1, n) * dt**2
    c3 = 10 * (y1 - y0) - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1
    c4 = -15 * (y1 - y0) + 8 * v0 + 7 * v1 + 1.5 * a0 - a1
    c5 = 6 * (y1 - y0) - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1
    coefs = np.stack([c5 / dt**5, c4 / dt**4, c3 / dt**3, a0 / 2 / dt**2, v0 / dt, y0])
    x = np.arange(N * substeps + 1) * dt
    x[-1] = T
    return PPoly(coefs, x)


optimal.ConvergenceError = ConvergenceError  # type: ignore[attr-defined]
