"""Each controller's whole per-period arithmetic as one CasADi function.

A control period needs the model at one state (M, h, G, kinematics) and a few
dozen vector operations on top (errors, friction, bounds, the QP's data). On
arrays of 6 or 7 numbers every NumPy call costs about a microsecond, so those
operations would cost more than the model. Here they are traced, with the
controller's constants (gains, limits, dt) folded in, into one SX function of
the stacked input ``x = [q, qd, q_ref, qd_ref, qdd_ref]`` (5n,), evaluated by
CasADi's virtual machine in one call (``controllers.laws.compiled.Evaluator``).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from controllers.laws.compiled import tool_kinematics
from controllers.laws.integral import saturation, windup_update
from trajdyn import symbolic
from trajdyn.chain import chain
from trajdyn.robot import Robot

BIG = 1e20  # "no limit": large, yet every bound built from it stays below OSQP's 1e30


def _split(n: int, m: int = 0) -> tuple[ca.SX, tuple[ca.SX, ...]]:
    """``x = [q, qd, q_ref, qd_ref, qdd_ref, z]``: five (n,) blocks and the integral state (m,)."""
    x = ca.SX.sym("x", 5 * n + m)
    return x, (*(x[i * n : (i + 1) * n] for i in range(5)), x[5 * n :])


def _size(integ: dict | None) -> int:
    return 0 if integ is None else int(np.asarray(integ["Ki"]).size)


def _c(v: np.ndarray) -> ca.DM:
    return ca.DM(np.asarray(v, dtype=float).reshape(-1, 1))


def _sat(tau: ca.SX, tau_max: np.ndarray) -> ca.SX:
    lim = _c(np.minimum(tau_max, BIG))
    return ca.fmin(ca.fmax(tau, -lim), lim)


def friction(
    robot: Robot, mode: str, lam: np.ndarray, qd: ca.SX, qd_ref: ca.SX, e: ca.SX
) -> tuple[ca.SX | float, ca.SX | float]:
    """The model's joint friction: ``(applied, at_measured)``, (n,) each (or 0.0 for none).

    ``applied``: the friction torque the law adds (see ``controllers.laws.torque.ComputedTorque``).
    ``mode="reference"``: the viscous part ``B qd_ref`` and the Coulomb direction
    ``sign(qd_ref + lam e)``, ``lam = Kp / Kd``; ``"measured"``: ``B qd + Tc sign(qd)``
    (the model exactly); ``"none"``: 0. ``at_measured``: the same Coulomb term with
    the viscous part at the measured velocity, the model's friction for the
    period's prediction of the acceleration (the QP's rows); equal to
    ``applied`` except in ``"reference"`` mode on a robot with viscous damping.

    Why the reference velocity: compensating ``B qd`` with the
    sampled, held measurement is a positive velocity feedback of gain ``B``
    that the plant's own damping cancels only in continuous time. Where
    ``B dt / M`` is large (xArm7, Z1 wrists: 14 at 1 ms) the plant's damping
    settles within a period against the held ``B qd_k``, so the controller
    keeps ``(1 - exp(-x)) / x`` (1/14) of its authority (``J v`` moves the
    velocity by ``phi dt v``, not ``dt v``), and a model ``B`` above the
    plant's by more than ``M Kd`` (0.3 % there) is an unstable loop.
    ``B qd_ref`` is a feedforward: it feeds no measurement back, and the
    plant's damping then acts on the velocity error as extra damping.
    """
    ch = chain(robot)
    if mode == "none" or not (np.any(ch.B_visc) or np.any(ch.Tc)):
        return 0.0, 0.0
    if mode == "reference":
        s = ca.sign(qd_ref + _c(lam) * e)
        return symbolic.friction(robot, qd_ref, s), symbolic.friction(robot, qd, s)
    f = symbolic.friction(robot, qd, ca.sign(qd))
    return f, f


def _feedforward(robot: Robot, mode: str, M: ca.SX, applied, at_measured) -> ca.SX | float:
    """``M^-1 (applied - at_measured)`` (n,): the reference-velocity viscous feedforward as
    an acceleration, for the QP's targets; 0.0 when the two terms are the same."""
    if mode != "reference" or not np.any(chain(robot).B_visc):
        return 0.0
    return ca.solve(M, applied - at_measured)


def _dyn(robot: Robot, q: ca.SX, qd: ca.SX) -> tuple[ca.SX, ca.SX]:
    """M(q) and h = C qd + G of the frictionless model."""
    free = robot.without_friction()
    g = ca.DM(np.asarray(robot.gravity))
    n = robot.n
    M = symbolic.inertia(free)(q)
    h = symbolic.rne(free)(q, qd, ca.SX.zeros(n), g)
    return M, h


def _fn(name: str, x: ca.SX, outs: list, *more: ca.SX) -> ca.Function:
    # one cse over all outputs: M, h and the bounds feed several outputs, and a cse per
    # output would rebuild them in each (the function then evaluates them twice)
    return ca.Function(name, [x, *more], ca.cse([ca.densify(o) for o in outs]))


def pd_law(
    robot: Robot,
    Kp,
    Kd,
    tau_max,
    saturate: bool,
    integ: dict | None = None,
    mode: str = "none",
    inertia: str | None = None,
) -> ca.Function:
    """``x -> tau = A (Kp e + Kd ed + Ki z) + G(q) + F``; with ``integ`` also ``(z_next, allow)``.

    ``A``: the identity (``inertia=None``: torque gains) or, with
    ``inertia="reference"``, the model's inertia at the reference ``M(q_ref)``.
    ``F``: the friction feedforward of ``mode`` (``friction``'s ``applied``; Coulomb
    direction from ``qd_ref + (Kp / Kd) e``).

    ``integ``: ``{"Ki": (n,), "dt": s}``; the integral ``z`` of ``e`` is the last
    block of ``x``. With ``A = I`` it enters joint j's torque alone, so joint j
    integrates unless its unsaturated torque is at the limit ``tau_max`` in the
    direction ``e_j`` pushes; with ``A = M(q_ref)`` joint j integrates unless
    ``A[:, j] e_j`` pushes a torque at its limit further out (``windup_update``).
    """
    n = robot.n
    x, (q, qd, qr, qdr, _, z) = _split(n, _size(integ))
    G = symbolic.gravload(robot)(q, ca.DM(np.asarray(robot.gravity)))
    e = qr - q
    v = _c(Kp) * e + _c(Kd) * (qdr - qd)
    if integ is not None:
        v = v + _c(integ["Ki"]) * z
    A = None if inertia is None else symbolic.inertia(robot)(qr)
    base = G + friction(robot, mode, np.asarray(Kp) / np.asarray(Kd), qd, qdr, e)[0]
    fb = v if A is None else ca.mtimes(A, v)
    tau = base + fb
    if A is None or not saturate:
        out = _sat(tau, tau_max) if saturate else tau
    else:
        out = _sat(base + _feasible_share(base, fb, tau_max) * fb, tau_max)
    if integ is None:
        return _fn("pd_law", x, [out])
    lim = _c(np.minimum(tau_max, BIG))
    s = saturation(tau, -lim, lim)
    own = s if A is None else ca.DM.zeros(n)
    z_next, allow = windup_update(z, e, integ["dt"], s, A, own)
    return _fn("pid_law", x, [out, z_next, allow])


def _feasible_share(base: ca.SX, fb: ca.SX, tau_max: np.ndarray) -> ca.SX:
    """The largest ``alpha`` in [0, 1] with ``|base + alpha fb| <= tau_max`` on every row
    where ``|base| <= tau_max`` (0 where ``base`` alone is out: the clip then acts).

    Scaling the feedback keeps its direction; clipping each row of a feedback
    coupled through ``M(q_ref)`` turns it, and can push a joint away from its
    reference (the Panda with an unknown 2 kg at the tool under PD 400 / 40:
    2.2 rad max error with per-row clipping, 0.38 rad scaled, 0.30 rad with no
    torque limits at all).
    """
    lim = _c(np.minimum(tau_max, BIG))
    room = ca.if_else(fb > 0, lim - base, -lim - base)  # the share's bound per row times fb
    safe = ca.fabs(fb) > 1e-300
    share = ca.if_else(safe, room / ca.if_else(safe, fb, 1.0), 1.0)
    return ca.fmax(ca.fmin(ca.mmin(ca.fmin(share, 1.0)), 1.0), 0.0)


def ct_law(
    robot: Robot, Kp, Kd, mode: str, tau_max, saturate: bool, integ: dict | None = None
) -> ca.Function:
    """``x -> tau = M (qdd_ref + Kd ed + Kp e + Ki z) + h + F``; with ``integ`` also
    ``(z_next, allow)``: the integral enters every torque through M, so joint j
    integrates unless ``M[:, j] e_j`` pushes a torque at its limit further out."""
    n = robot.n
    x, (q, qd, qr, qdr, qddr, z) = _split(n, _size(integ))
    M, h = _dyn(robot, q, qd)
    e = qr - q
    v = qddr + _c(Kd) * (qdr - qd) + _c(Kp) * e
    if integ is not None:
        v = v + _c(integ["Ki"]) * z
    f_applied, _ = friction(robot, mode, np.asarray(Kp) / np.asarray(Kd), qd, qdr, e)
    tau = ca.mtimes(M, v) + h + f_applied
    out = [_sat(tau, tau_max) if saturate else tau]
    if integ is not None:
        lim = _c(np.minimum(tau_max, BIG))
        s = saturation(tau, -lim, lim)
        out.extend(windup_update(z, e, integ["dt"], s, M, ca.DM.zeros(n)))
    return _fn("pid_ct_law" if integ else "ct_law", x, out)


def _damped_horizon(robot: Robot, M: ca.SX, T: float) -> tuple[ca.SX | float, ca.SX | float]:
    """``(phi, psi)`` (n,): how a start acceleration ``qdd`` moves a damped joint over
    ``T`` s, ``qd(T) = qd + T phi qdd``, ``q(T) = q + T qd + T^2 psi qdd``.

    With joint j's own rate ``x = B_j T / M_jj(q)`` (its viscous term exact over
    the hold, the rest of the dynamics frozen): ``phi = (1 - e^-x) / x`` and
    ``psi = (x - 1 + e^-x) / x^2``; ``(1, 1/2)`` (Euler's prediction) without
    damping. At ``x`` = 14 (the xArm7's wrist at 1 ms) Euler's velocity bound
    would be 14 times too tight, and a plant damped more than the model would
    stall far below the velocity limit against it. Diagonal: the
    coupling through ``M^-1`` is left out (exact for one joint).
    """
    B = np.asarray(chain(robot).B_visc, dtype=float)
    if not np.any(B):
        return 1.0, 0.5
    x = _c(B * T) / ca.diag(M)
    small = x < 1e-6
    xs = ca.if_else(small, 1.0, x)  # no 0/0 in the unused branch
    em1 = -ca.expm1(-xs)  # 1 - e^-x, exact for small x
    phi = ca.if_else(small, 1 - x / 2, em1 / xs)
    psi = ca.if_else(small, 0.5 - x / 6, (xs - em1) / (xs * xs))
    return phi, psi


def _bounds(
    q: ca.SX, qd: ca.SX, h: ca.SX, lim: dict, damped: tuple = (1.0, 0.5), bias=None
) -> tuple[ca.SX, ca.SX]:
    """l, u of the QP rows [torque (n); qdd box (n)].

    Box: ``qd + dt phi qdd`` inside +-qd_max and ``q + H qd + H^2 psi qdd`` inside
    qlim, ``damped = (phi, psi)`` from ``_damped_horizon`` (the velocity row's at
    ``dt``, the position row's at ``H``); ``(1, 1/2)``: Euler's prediction.
    ``bias`` (n,): the last period's velocity prediction error, added to the
    velocity row's prediction (``JointQP``'s velocity-row correction).
    """
    tau_hi = _c(np.minimum(lim["tau_max"], BIG))
    dt, H = lim["dt"], lim["horizon"]
    phi, psi = damped[0], damped[1]
    vmax = _c(np.minimum(lim["qd_max"], BIG))
    qlo = _c(np.clip(lim["qlim"][:, 0], -BIG, BIG))
    qhi = _c(np.clip(lim["qlim"][:, 1], -BIG, BIG))
    if isinstance(phi, float) and isinstance(psi, float):  # the undamped rows: Euler's prediction
        v_hi, cp = vmax / dt, 2.0 / H**2
        v = qd / dt
        t = (q + H * qd) * cp
        lo = ca.fmax(-v_hi - v, qlo * cp - t)
        hi = ca.fmin(v_hi - v, qhi * cp - t)
    else:
        kv, kp = 1.0 / (dt * phi), 1.0 / (H * H * psi)
        t = q + H * qd
        v = qd if bias is None else qd + bias
        lo = ca.fmax((-vmax - v) * kv, (qlo - t) * kp)
        hi = ca.fmin((vmax - v) * kv, (qhi - t) * kp)
    # already outside a limit, the two bounds cross: aim at their midpoint
    bad = lo > hi
    mid = 0.5 * (lo + hi)
    lo, hi = ca.if_else(bad, mid, lo), ca.if_else(bad, mid, hi)
    return ca.vertcat(-tau_hi - h, lo), ca.vertcat(tau_hi - h, hi)


def _rows_damping(robot: Robot, M: ca.SX, lim: dict) -> tuple:
    """``(phi at dt, psi at the horizon)`` for ``_bounds``."""
    phi, _ = _damped_horizon(robot, M, lim["dt"])
    _, psi = _damped_horizon(robot, M, lim["horizon"])
    return phi, psi


def _ax(M: ca.SX, n: int) -> ca.SX:
    """The values of A = [M; I] in CSC order: per column j, M[:, j] then 1."""
    return ca.vertcat(*[ca.vertcat(M[:, j], ca.DM.ones(1)) for j in range(n)])


def joint_qp_law(
    robot: Robot,
    Kp,
    Kd,
    mode: str,
    lim: dict,
    reg: float,
    integ: dict | None = None,
    observe: bool = False,
) -> ca.Function:
    """``x -> (Ax, c, l, u, M, h, qdd_des)`` of ``JointQP``'s QP (P = (1 + reg) I is constant);
    with ``integ``, ``qdd_des`` has ``+ Ki z`` and ``e`` is appended (read by
    ``joint_qp_windup_law``). ``observe``: ``x`` ends with the velocity rows' bias
    (n,) after ``z``, and ``dt phi`` (n,, the velocity change per unit ``qdd``) is
    appended last."""
    n = robot.n
    m = _size(integ)
    x, (q, qd, qr, qdr, qddr, tail) = _split(n, m + (n if observe else 0))
    z, bias = (tail[:m], tail[m:]) if observe else (tail, None)
    M, h0 = _dyn(robot, q, qd)
    e = qr - q
    f_applied, f_meas = friction(robot, mode, np.asarray(Kp) / np.asarray(Kd), qd, qdr, e)
    h = h0 + f_meas
    qdd_des = qddr + _c(Kd) * (qdr - qd) + _c(Kp) * e
    qdd_des = qdd_des + _feedforward(robot, mode, M, f_applied, f_meas)
    if integ is not None:
        qdd_des = qdd_des + _c(integ["Ki"]) * z
    damped = _rows_damping(robot, M, lim)
    lo, hi = _bounds(q, qd, h, lim, damped, bias)
    out = [_ax(M, n), -qdd_des, lo, hi, M, h, qdd_des]
    if integ is not None:
        out.append(e)
    if observe:
        out.append(lim["dt"] * damped[0] * ca.DM.ones(n))
    return _fn("joint_qp_law", x, out)


def _rotvec(R: ca.SX) -> ca.SX:
    s = 0.5 * ca.vertcat(R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1])
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    sn = ca.sqrt(ca.sumsqr(s))
    return s * (ca.atan2(sn, c) / ca.fmax(sn, 1e-12))


def task_qp_law(
    robot: Robot,
    Kp,
    Kd,
    mode: str,
    lim: dict,
    reg: float,
    Kp_task,
    Kd_task,
    weight,
    w_posture: float,
    integ: dict | None = None,
    tool_reference: bool = False,
) -> ca.Function:
    """``x -> (Px, c, Ax, l, u, M, h, qdd_post)`` of ``TaskQP``'s QP (Px: upper triangle, CSC).

    With ``integ`` (``Ki``: (n + 6,), posture then task axes) the last block of
    ``x`` is ``z = [z_posture (n), z_task (6)]``: ``qdd_post`` gains
    ``Ki[:n] z_posture``, ``xdd_des`` gains ``Ki[n:] z_task``, and the errors
    ``[e; err_task]`` (n + 6,) are appended (for ``task_qp_windup_law``).

    The task reference is the tool motion of the joint reference (``fkine``,
    ``J qd_ref``, ``J qdd_ref + Jdot qd_ref`` at ``q_ref``), or with
    ``tool_reference`` a second input ``ref`` (24,) = ``[p_r (3), R_r (9, column
    by column), v_r (6), a_r (6)]`` (world frame, linear first): the function is
    then ``(x, ref) -> ...``.
    """
    n = robot.n
    x, (q, qd, qr, qdr, qddr, z) = _split(n, _size(integ))
    M, h0 = _dyn(robot, q, qd)
    e = qr - q
    f_applied, f_meas = friction(robot, mode, np.asarray(Kp) / np.asarray(Kd), qd, qdr, e)
    h = h0 + f_meas
    ff = _feedforward(robot, mode, M, f_applied, f_meas)
    qdd_post = qddr + _c(Kd) * (qdr - qd) + _c(Kp) * e + ff
    p, R, J = tool_kinematics(robot, q)
    jdqd = ca.jtimes(ca.mtimes(J, qd), q, qd)
    if tool_reference:
        ref = ca.SX.sym("tool_ref", 24)
        pr, Rr, vr, ar = ref[:3], ca.reshape(ref[3:12], 3, 3), ref[12:18], ref[18:]
    else:
        pr, Rr, Jr = tool_kinematics(robot, qr)
        vr = ca.mtimes(Jr, qdr)
        ar = ca.mtimes(Jr, qddr) + ca.jtimes(vr, qr, qdr)
    err = ca.vertcat(pr - p, _rotvec(ca.mtimes(Rr, R.T)))
    xdd_des = ar + _c(Kd_task) * (vr - ca.mtimes(J, qd)) + _c(Kp_task) * err
    if not isinstance(ff, float):  # the same joint-space shift of the task's optimum
        xdd_des = xdd_des + ca.mtimes(J, ff)
    if integ is not None:
        Ki = np.asarray(integ["Ki"], dtype=float)
        qdd_post = qdd_post + _c(Ki[:n]) * z[:n]
        xdd_des = xdd_des + _c(Ki[n:]) * z[n:]
    WJ = ca.mtimes(ca.diag(_c(weight)), J)
    P = ca.mtimes(J.T, WJ) + (w_posture + reg) * ca.DM.eye(n)
    c = -(ca.mtimes(WJ.T, xdd_des - jdqd) + w_posture * qdd_post)
    Px = ca.vertcat(*[P[: j + 1, j] for j in range(n)])
    lo, hi = _bounds(q, qd, h, lim, _rows_damping(robot, M, lim))
    out = [Px, c, _ax(M, n), lo, hi, M, h, qdd_post]
    out = [*out, ca.vertcat(e, err)] if integ is not None else out
    return _fn("task_qp_law", x, out, *([ref] if tool_reference else []))
