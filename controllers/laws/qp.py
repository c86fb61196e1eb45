"""QP torque control with OSQP: ``JointQP`` and ``TaskQP``.

Decision variables: the joint accelerations ``qdd`` alone; the torque is
eliminated through the dynamics equality, ``tau = M(q) qdd + h(q, qd)``. So the
QP per period is

    minimise    1/2 qdd^T P qdd + c^T qdd
    subject to  -tau_max - h <= M qdd <= tau_max - h        (torque limits)
                qdd_lo <= qdd <= qdd_hi                       (position, velocity limits)

Why not (qdd, tau) with ``M qdd - tau = -h`` as an equality: that doubles the
variables and adds n equality rows for nothing; the KKT system OSQP factors
every period is 3n instead of 5n, and tau = M qdd + h holds exactly rather
than to the ADMM tolerance. What OSQP enforces only to its tolerance are the
inequalities; the returned torque is clipped to the limits afterwards (a change
of at most that tolerance).

Friction and the reference-velocity feedforward (``friction="reference"``,
the default): ``h`` in the rows is the model at the *measured*
state, ``h = C qd + G + B qd + Tc(s)`` (``s`` the Coulomb direction the law
takes from the reference), so ``qdd`` is the acceleration the model predicts
for the torque ``tau = M qdd + h``, the torque that is applied. The viscous
feedforward ``B qd_ref`` is not put into ``h`` (the rows would then bound a
torque ``M qdd + h_ref`` whose predicted acceleration is not ``qdd``, and the
velocity and position rows would be off by ``M^-1 B (qd_ref - qd)``, the
most when the arm is held at a velocity limit below the reference's): it
moves the *target* instead, ``qdd_des += M^-1 B (qd_ref - qd)`` (and for
``TaskQP`` the posture target by that and the task target by ``J`` times
it). Unconstrained, the optimum is then the computed-torque command with the
feedforward, ``tau = M (qdd_ref + Kd ed + Kp e) + C qd + G + B qd_ref + Tc(s)``;
constrained, the torque rows bound exactly the torque applied and the
velocity and position rows the model's prediction of its acceleration.

Velocity-row correction (``JointQP``, on a robot with joint damping and a
finite velocity limit): the velocity row's prediction gains the last period's
prediction error, ``qd_k - (qd_{k-1} + dt phi qdd_{k-1})`` (``velocity_bias``,
not integrated: one period's error, so it tracks a changing mismatch and
stays bounded). Without it, a plant damped more than the model stalls below
the limit: the row holds the torque at what reaches the limit *on the model*
(the stiff wrist with 1.5 times the model's damping ran at 2/3 of its limit).
With it the plant comes to the limit, where the bias is the model's error of
the period's step.

The joint position and velocity limits become per-period bounds on qdd as in
TSID: ``qd + dt qdd`` inside +-qd_max and ``q + H qd + H^2 qdd / 2`` inside
qlim with H = ``limit_horizon`` (default dt). Where the two conflict (the
state is already outside), the bound is the midpoint.

All the per-period arithmetic (model, errors, friction, bounds, the QP's
vectors and matrix values) is one compiled CasADi call (``controllers.laws.expressions``).

OSQP is set up once, in ``__init__``, with the full sparsity pattern (every
entry of M kept, explicit zeros included; OSQP cannot change a pattern). Each
period updates values only: q, l, u and the values of A (``JointQP``'s
P = (1 + reg) I is constant; ``TaskQP`` also updates the values of P's dense
upper triangle). The updates go to the OSQP workspace directly
(``update_data_vec``/``update_data_mat`` of the solver the ``osqp.OSQP``
wrapper holds; the wrapper's ``update``/``solve`` spend ~30 us per period on
Python bookkeeping), with the public ``update``/``solve`` as the fallback
path if that object is missing. OSQP warm-starts from the previous solution
(``warm_starting``), and the status is checked. On anything but
``solved`` (infeasible, the iteration limit, a non-finite result) the
controller returns the saturated computed-torque command
``clip(M qdd_des + h, -tau_max, tau_max)``, counts it in ``fallbacks``,
keeps the status in ``last_status`` and re-seeds the warm start; it never
raises inside the loop.

Integral action (``Ki``): the integral enters the QP's target (``qdd_des``,
or for ``TaskQP`` the posture and task targets), and after the solve a second
small compiled function (``controllers.laws.integral``)
reads the applied acceleration and the period's bounds from the same buffers
(no copies) and advances the integral by conditional integration: nothing
integrates in a direction that pushes a bound row (torque or acceleration
bound, to OSQP's tolerance) further out, the fallback's command included.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp

from controllers.laws.base import (
    _state,
    check_reference,
    clock,
    gain_vector,
    limit_vector,
    per_joint,
    positive,
)
from controllers.laws.compiled import LawController, jit_compile
from controllers.laws.expressions import joint_qp_law, task_qp_law
from controllers.laws.integral import joint_qp_windup_law, task_qp_windup_law
from controllers.laws.torque import friction_mode
from trajdyn.chain import chain
from trajdyn.robot import Robot

_SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)


def _bind(fn: Any, inputs: list[np.ndarray]) -> tuple[Any, list[np.ndarray], Any]:
    """``fn``'s buffer call reading ``inputs`` in place (contiguous float arrays of the
    right sizes, kept alive by the caller): (trigger, output arrays, the buffer)."""
    buf, trigger = fn.buffer()
    for i, a in enumerate(inputs):
        assert a.flags.c_contiguous and a.size == fn.nnz_in(i)
        buf.set_arg(i, memoryview(a.reshape(-1)))
    outs = [np.zeros(fn.nnz_out(j)) for j in range(fn.n_out())]
    for j, r in enumerate(outs):
        buf.set_res(j, memoryview(r))
    return trigger, outs, buf


def _settings(eps_abs: float, eps_rel: float, max_iter: int) -> dict:
    return {
        "verbose": False,
        "warm_starting": True,
        "polishing": False,  # polishing refactors and prints; ADMM accuracy suffices
        "eps_abs": float(eps_abs),
        "eps_rel": float(eps_rel),
        "max_iter": int(max_iter),
        "check_termination": 5,
        "adaptive_rho": True,
    }


def constraint_pattern(n: int) -> sp.csc_matrix:
    """A = [M; I] (2n x n) with every entry of the M block kept in the pattern."""
    rows = np.concatenate([np.r_[np.arange(n), n + j] for j in range(n)])
    indptr = np.arange(0, n * (n + 1) + 1, n + 1)
    data = np.ones(n * (n + 1))
    return sp.csc_matrix((data, rows, indptr), shape=(2 * n, n))


def upper_pattern(n: int) -> tuple[sp.csc_matrix, np.ndarray]:
    """The dense upper triangle (CSC, columns in order) and the flat indices into P (n, n)."""
    rows = np.concatenate([np.arange(j + 1) for j in range(n)])
    cols = np.concatenate([np.full(j + 1, j) for j in range(n)])
    indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))])
    P = sp.csc_matrix((np.ones(rows.size), rows, indptr), shape=(n, n))
    return P, rows * n + cols


class _QPController(LawController):
    """Shared set-up, per-period bounds, solve and fallback of the two QP controllers."""

    def __init__(
        self,
        robot: Robot,
        Kp: Any,
        Kd: Any,
        dt: float,
        *,
        tau_max: Any = None,
        qd_max: Any = None,
        qlim: Any = None,
        limit_horizon: float | None = None,
        friction: Any = "reference",
        reg: float = 1e-6,
        eps_abs: float = 1e-6,
        eps_rel: float = 1e-6,
        max_iter: int = 400,
        jit: bool = False,
        Ki: Any = None,
    ) -> None:
        super().__init__(robot, Kp, Kd, tau_max)
        n = self.n
        self.dt = positive(dt, "dt")
        self.horizon = (
            self.dt if limit_horizon is None else positive(limit_horizon, "limit_horizon")
        )
        self.qd_max = limit_vector(qd_max, n, "qd_max", robot.qd_max)
        if qlim is None:
            self.qlim = robot.qlim
        else:
            self.qlim = np.asarray(qlim, dtype=float)
            if self.qlim.shape != (n, 2) or np.any(self.qlim[:, 0] > self.qlim[:, 1]):
                raise ValueError(f"qlim: expected ({n}, 2) with lower <= upper")
        if not (np.isfinite(reg) and reg >= 0):
            raise ValueError(f"reg: expected a non-negative number, got {reg!r}")
        self.reg = float(reg)
        if int(max_iter) < 1:
            raise ValueError("max_iter: expected a positive integer")
        self.friction = friction_mode(friction)
        self._jit = bool(jit)
        self._lim = {
            "tau_max": self.tau_max,
            "qd_max": self.qd_max,
            "qlim": self.qlim,
            "dt": self.dt,
            "horizon": self.horizon,
        }
        self._settings = _settings(
            positive(eps_abs, "eps_abs"), positive(eps_rel, "eps_rel"), max_iter
        )
        self.last_iter = 0
        self._neg_tau_max = -self.tau_max
        self.last_qdd = np.zeros(n)
        self.qp_solves = 0
        self._ki_arg = Ki
        # a bound row within this of its bound counts as binding (OSQP's tolerance, x10)
        self._bound_tol = (10 * self._settings["eps_abs"], 10 * self._settings["eps_rel"])

    def _set_windup(self, fn: Any, err: np.ndarray, M: np.ndarray, l, u) -> None:
        """Bind the integral's update ``fn(z, err, qdd, M, l, u)`` to the law's outputs
        (compiled like the law when the law was)."""
        if self.jit:
            try:
                fn = jit_compile(fn)
            except Exception:  # noqa: S110 - the law compiled, so this will; else keep the VM
                pass
        self._w_qdd = np.zeros(self.n)
        self._w_trigger, self._w_out, self._w_buf = _bind(
            fn, [self.integral, err, self._w_qdd, M, l, u]
        )

    def _windup(self) -> None:
        np.copyto(self._w_qdd, self.last_qdd)
        self._w_trigger()
        np.copyto(self.integral, self._w_out[0])
        np.greater(self._w_out[1], 0.5, out=self.integral_active)

    def _setup(self, P: sp.csc_matrix) -> None:
        n = self.n
        self._P0 = P
        self._A0 = constraint_pattern(n)
        self.solver = osqp.OSQP()
        self.solver.setup(
            P, np.zeros(n), self._A0, -np.ones(2 * n), np.ones(2 * n), **self._settings
        )
        # The wrapper's update() and solve() spend ~30 us per period on Python
        # bookkeeping (derivative caches, an info namespace); the workspace they
        # wrap takes the same calls directly. Use it when it has them.
        raw = getattr(self.solver, "_solver", None)
        names = ("update_data_vec", "update_data_mat", "solve", "info", "solution")
        self._raw = raw if raw is not None and all(hasattr(raw, x) for x in names) else None

    def reset(self) -> None:
        super().reset()
        self.solver.warm_start(x=np.zeros(self.n), y=np.zeros(2 * self.n))
        self.qp_solves = 0

    def _solve(
        self,
        Px: np.ndarray | None,
        c: np.ndarray,
        Ax: np.ndarray,
        l: np.ndarray,
        u: np.ndarray,
        M: np.ndarray,
        h: np.ndarray,
        qdd_fallback: np.ndarray,
    ) -> np.ndarray:
        """Update values, solve, check; the torque command (never raises)."""
        try:
            raw = self._raw
            if raw is not None:
                raw.update_data_vec(q=c, l=l, u=u)
                raw.update_data_mat(P_x=Px, P_i=None, A_x=Ax, A_i=None)
                raw.solve()
                info = raw.info
                status, x = info.status_val, raw.solution.x
                self.last_iter = info.iter
                self.last_status = "solved" if status == _SOLVED else info.status
            else:
                kw = {"q": c, "l": l, "u": u, "Ax": Ax}
                if Px is not None:
                    kw["Px"] = Px
                self.solver.update(**kw)
                res = self.solver.solve(raise_error=False)
                status, x = res.info.status_val, res.x
                self.last_iter = res.info.iter
                self.last_status = res.info.status
        except Exception as exc:  # never raise inside the loop
            status, x = -1, None
            self.last_status = f"error: {exc}"
        self.qp_solves += 1
        if status == _SOLVED and x is not None and math.isfinite(x.sum()):
            tau = M @ x
            tau += h
            # OSQP meets the torque rows to its tolerance: clip that residue away
            np.clip(tau, self._neg_tau_max, self.tau_max, out=tau)
            self.last_qdd = x
            return tau
        self.fallbacks += 1
        n = self.n
        seed = np.clip(qdd_fallback, l[n:], u[n:])
        try:
            self.solver.warm_start(x=seed, y=np.zeros(2 * n))
        except Exception:  # noqa: S110 - a failed re-seed must not stop the loop
            pass
        tau = M @ qdd_fallback + h
        np.clip(tau, -self.tau_max, self.tau_max, out=tau)
        self.last_qdd = qdd_fallback.copy()
        return tau


class JointQP(_QPController):
    """The closest torque-feasible joint acceleration to the computed-torque one.

    ``minimise ||qdd - qdd_des||^2 + reg ||qdd||^2`` with
    ``qdd_des = qdd_ref + Kd ed + Kp e``, subject to the torque limits
    (``tau = M qdd + h``) and the per-period bounds from the joint position and
    velocity limits (module docstring). When the computed-torque command is
    feasible, the result is it (to the solver tolerance and the tiny ``reg``);
    when it is not, the acceleration nearest to it that the torque limits
    allow, not a blindly clipped torque.

    ``robot``: the controller's model; ``Kp``, ``Kd``: error-dynamics gains
    (1/s^2, 1/s) as for ``ComputedTorque``; ``dt``: control period (s);
    ``tau_max``, ``qd_max``, ``qlim``: the limits the QP enforces (default the
    model's; inf / none allowed; a ``qlim`` tighter than the model's is a
    safety margin: the reference may go beyond it, the arm stops there);
    ``friction``: as for ``ComputedTorque``; ``eps_abs``, ``eps_rel``,
    ``max_iter``: OSQP settings; ``jit``: compile the per-period
    arithmetic (model, bounds, QP data) to machine code (``controllers.laws.compiled.jit_compile``).

    ``Ki`` (1/s^3, scalar or (n,); default none): integral action,
    ``qdd_des += Ki z`` with ``z`` the integral of ``e`` (error dynamics
    ``e''' + Kd e'' + Kp e' + Ki e = 0`` while no limit binds). Joint j's
    integral stops for a period in which ``M[:, j] e_j`` pushes a torque row at
    its limit further out or ``e_j`` pushes its own acceleration bound
    (``controllers.laws.integral.joint_qp_windup_law``).

    ``observe`` (set when the model has joint damping and a finite velocity
    limit): the velocity rows take the last period's prediction error
    ``velocity_bias`` (n,, rad/s) into their prediction (module docstring);
    ``reset()`` zeroes it.
    """

    def __init__(self, robot: Robot, Kp: Any, Kd: Any, dt: float, **kwargs: Any) -> None:
        super().__init__(robot, Kp, Kd, dt, **kwargs)
        n = self.n
        self._set_integral(self._ki_arg, n, self.dt)
        integ = {"Ki": self.Ki, "dt": self.dt} if self.has_integral else None
        # the velocity rows' correction: where the joints are damped and a velocity limit is set
        self.observe = bool(np.any(chain(robot).B_visc) and np.any(np.isfinite(self.qd_max)))
        self._set_law(
            joint_qp_law(
                robot, self.Kp, self.Kd, self.friction, self._lim, self.reg, integ, self.observe
            ),
            symmetric=(4,),  # M
            jit=self._jit,
        )
        self.velocity_bias = np.zeros(n)
        self._pred = np.zeros(n)
        self._pred_ok = False
        if self.has_integral:
            o = self._out
            fn = joint_qp_windup_law(n, self.dt, self._bound_tol)
            self._set_windup(fn, o[7], o[4], o[2], o[3])
        P = sp.csc_matrix(
            (np.full(n, 1.0 + self.reg), np.arange(n), np.arange(n + 1)), shape=(n, n)
        )
        self._setup(P)  # P is constant: never updated

    def reset(self) -> None:
        super().reset()
        self.velocity_bias[:] = 0.0
        self._pred_ok = False

    def compute(self, q, qd, q_ref, qd_ref, qdd_ref) -> np.ndarray:
        t0 = clock()
        if self.observe:
            if self._pred_ok:
                np.subtract(qd, self._pred, out=self.velocity_bias)
            np.concatenate(
                (q, qd, q_ref, qd_ref, qdd_ref, self.integral, self.velocity_bias), out=self._x
            )
            outs = self._ev()
        else:
            outs = self._eval(q, qd, q_ref, qd_ref, qdd_ref)
        Ax, c, l, u, M, h, qdd_des = outs[:7]
        t1 = clock()
        tau = self._solve(None, c, Ax, l, u, M, h, qdd_des)
        if self.observe:  # the model's prediction of the next velocity, without the bias
            np.multiply(outs[-1], self.last_qdd, out=self._pred)
            self._pred += qd
            self._pred_ok = True
        if self.has_integral:
            self._windup()
        self.last_dyn_ns = t1 - t0
        self.last_qp_ns = clock() - t1
        return tau


class TaskQP(_QPController):
    """End-effector pose task plus a joint posture task, the same torque-limited QP.

    ``minimise ||W (J qdd + Jdot qd - xdd_des)||^2 + w_posture ||qdd - qdd_post||^2
    + reg ||qdd||^2`` subject to the limits of ``JointQP``. The task reference is
    the tool motion of the joint reference (pose of ``q_ref``, twist
    ``J(q_ref) qd_ref``, acceleration ``J qdd_ref + Jdot qd_ref``), and
    ``xdd_des = a_ref + Kd_task (v_ref - v) + Kp_task [p_ref - p; log(R_ref R^T)]``
    (world frame, linear rows first). The posture target is the joint one,
    ``qdd_post = qdd_ref + Kd ed + Kp e``, with a small weight: it fixes the null
    space of a redundant arm and keeps the QP strictly convex near singularities.

    ``Kp_task`` (1/s^2), ``Kd_task`` (1/s): scalar or (6,); ``task_weight``:
    scalar or (6,) (0 on a row drops that direction, e.g. orientation);
    ``w_posture``: weight of the posture task. Other arguments as ``JointQP``.
    Fallback: the saturated computed-torque command of the posture target.

    Integral action: ``Ki_task`` (1/s^3, scalar or (6,)) on the task axes,
    ``xdd_des += Ki_task z_task`` with ``z_task`` the integral of the pose
    error, and ``Ki`` (n,) on the posture target as in ``JointQP`` (both
    default none). Every integral stops while any QP row is at its bound
    (``controllers.laws.integral.task_qp_windup_law`` says why not per axis). ``integral`` and
    ``Ki`` are stacked the same way, ``[posture (n), task (6)]``.

    Cartesian reference (``tool_reference=True``): the task reference is given
    each period instead of taken from the joint reference's kinematics, straight
    from a Cartesian plan (``controllers.ToolReference``; ``simulate`` passes it):
    ``controller(q, qd, q_ref, qd_ref, qdd_ref, tool=(pose, twist,
    acceleration))`` with the tool pose (4, 4), twist and acceleration (6,) each
    (world frame, linear rows first, of the frame ``fkine(robot, q)`` gives),
    and ``compute(..., tool=ref)`` with ``ref`` the (24,) vector ``tool_vector``
    packs. The joint reference stays the posture target.
    """

    def __init__(
        self,
        robot: Robot,
        Kp: Any,
        Kd: Any,
        dt: float,
        *,
        Kp_task: Any = 400.0,
        Kd_task: Any = 40.0,
        task_weight: Any = 1.0,
        w_posture: float = 1e-2,
        Ki_task: Any = None,
        tool_reference: bool = False,
        **kwargs: Any,
    ) -> None:
        super().__init__(robot, Kp, Kd, dt, **kwargs)
        if not isinstance(tool_reference, bool):
            raise ValueError(f"tool_reference: expected True or False, got {tool_reference!r}")
        self.tool_reference = tool_reference
        n = self.n
        ki = np.zeros(n) if self._ki_arg is None else per_joint(self._ki_arg, n, "Ki", False)
        kt = np.zeros(6) if Ki_task is None else per_joint(Ki_task, 6, "Ki_task", False)
        if np.any(kt < 0):
            raise ValueError(f"Ki_task: expected non-negative gains, got {kt.tolist()}")
        self._set_integral(np.concatenate([ki, kt]), n + 6, self.dt)
        self.Ki_task = kt
        self.Kp_task = gain_vector(Kp_task, 6, "Kp_task")
        self.Kd_task = gain_vector(Kd_task, 6, "Kd_task")
        w = np.broadcast_to(np.asarray(task_weight, dtype=float), (6,)).copy()
        if not np.all(np.isfinite(w)) or np.any(w < 0) or not np.any(w > 0):
            raise ValueError("task_weight: expected non-negative weights, not all zero")
        self.task_weight = w
        self.w_posture = positive(w_posture, "w_posture")
        self._set_law(
            task_qp_law(
                robot,
                self.Kp,
                self.Kd,
                self.friction,
                self._lim,
                self.reg,
                self.Kp_task,
                self.Kd_task,
                self.task_weight,
                self.w_posture,
                {"Ki": self.Ki, "dt": self.dt} if self.has_integral else None,
                tool_reference,
            ),
            symmetric=(5,),  # M
            jit=self._jit,
        )
        self._tool = self._ev.inputs[1] if tool_reference else None
        if self.has_integral:
            o = self._out
            fn = task_qp_windup_law(n, n + 6, self.dt, self._bound_tol)
            self._set_windup(fn, o[8], o[5], o[3], o[4])
        P, tri = upper_pattern(n)
        P.data[:] = np.where(tri % (n + 1) == 0, 1.0, 0.0)  # identity, full upper pattern
        self._setup(P)

    def __call__(
        self, q: Any, qd: Any, q_ref: Any, qd_ref: Any, qdd_ref: Any, tool: Any = None
    ) -> np.ndarray:
        """Torque command (n,); ``tool``: ``(pose (4, 4), twist (6,), acceleration (6,))``,
        required with ``tool_reference`` and refused without it (class docstring)."""
        if not self.tool_reference:
            if tool is not None:
                raise ValueError("tool: this TaskQP was built without tool_reference=True")
            return super().__call__(q, qd, q_ref, qd_ref, qdd_ref)
        if tool is None:
            raise ValueError("tool: a TaskQP with tool_reference=True needs (pose, twist, acc.)")
        if not isinstance(tool, tuple | list) or len(tool) != 3:
            raise ValueError("tool: expected (pose (4, 4), twist (6,), acceleration (6,))")
        ref = tool_vector(*tool)
        args = [
            _state(v, self.n, name)
            for name, v in (("q", q), ("qd", qd), ("q_ref", q_ref), ("qd_ref", qd_ref))
        ]
        args.append(_state(qdd_ref, self.n, "qdd_ref"))
        check_reference(self._qlim, args[2][None], "q_ref")
        return self.compute(*args, tool=ref)

    def compute(self, q, qd, q_ref, qd_ref, qdd_ref, tool=None) -> np.ndarray:
        t0 = clock()
        if self._tool is not None:
            np.copyto(self._tool, tool)
        Px, c, Ax, l, u, M, h, qdd_post = self._eval(q, qd, q_ref, qd_ref, qdd_ref)[:8]
        t1 = clock()
        tau = self._solve(Px, c, Ax, l, u, M, h, qdd_post)
        if self.has_integral:
            self._windup()
        self.last_dyn_ns = t1 - t0
        self.last_qp_ns = clock() - t1
        return tau


def tool_vector(pose: Any, twist: Any, acceleration: Any) -> np.ndarray:
    """A tool reference as ``TaskQP.compute`` takes it: (24,) = ``[p (3), R (9, column by
    column), twist (6), acceleration (6)]`` from the pose (4, 4) and the twist and
    acceleration (6,) (world frame, linear rows first); a batch (N, 4, 4), (N, 6), (N, 6)
    gives (N, 24). ``ValueError`` for wrong shapes, non-finite values or a pose whose
    rotation is not orthonormal."""
    T = np.asarray(pose, dtype=float)
    V = np.asarray(twist, dtype=float)
    A = np.asarray(acceleration, dtype=float)
    single = T.ndim == 2
    if T.shape[-2:] != (4, 4) or T.ndim not in (2, 3):
        raise ValueError(f"pose: expected (4, 4) or (N, 4, 4), got {T.shape}")
    T = T.reshape(-1, 4, 4)
    N = T.shape[0]
    for name, X in (("twist", V), ("acceleration", A)):
        if X.shape != ((6,) if single else (N, 6)):
            want = "(6,)" if single else f"({N}, 6)"
            raise ValueError(f"{name}: expected shape {want}, got {X.shape}")
    V, A = V.reshape(N, 6), A.reshape(N, 6)
    for name, X in (("pose", T), ("twist", V), ("acceleration", A)):
        if not np.all(np.isfinite(X)):
            raise ValueError(f"{name}: contains NaN or infinite values")
    R = T[:, :3, :3]
    if np.abs(R @ np.swapaxes(R, 1, 2) - np.eye(3)).max() > 1e-6 or np.any(np.linalg.det(R) < 0):
        raise ValueError("pose: the rotation is not orthonormal with det +1")
    out = np.concatenate([T[:, :3, 3], np.swapaxes(R, 1, 2).reshape(N, 9), V, A], axis=1)
    return out[0] if single else out
