"""Integral action with conditional-integration anti-windup, as CasADi expressions.

Each controller with ``Ki`` keeps ``z``, the integral of the position error
(rad s, forward Euler over the control period ``dt``), adds ``Ki z`` to its
law and, after each command, advances ``z`` only where that does not push a
saturated row further out: an integrator stops for the period in which its
increment would push a saturated torque or a bound QP limit further out.

Why conditional integration and not back-calculation: back-calculation feeds
``(tau_applied - tau_cmd) / Tt`` back into the integrator, which needs a
tracking time constant ``Tt`` per joint (one more gain to tune) and a scalar
"unsaturated minus saturated" per joint, which a QP that trades all joints'
accelerations against coupled torque rows does not have. Conditional
integration needs only the sign of each increment's effect on each bound row
(exact for the linear laws here), adds no gain, and gives the guarantee
directly: the integral never moves in a saturated direction.
"""

from __future__ import annotations

import casadi as ca


def saturation(value: ca.SX, lo: ca.SX, hi: ca.SX) -> ca.SX:
    """+1 where ``value`` is at or above ``hi``, -1 at or below ``lo``, else 0 (per row)."""
    return (value >= hi) - (value <= lo)


def windup_update(z: ca.SX, e: ca.SX, dt: float, s_rows: ca.SX, A: ca.SX | None, s_own: ca.SX):
    """Conditional integration: ``(z + dt e * allow, allow)`` per integrator.

    Integrator j's increment ``dt e_j`` moves the saturated rows by
    ``A[:, j] Ki_j dt e_j`` (``A``: how the integral enters those rows, e.g. the
    inertia for a computed-torque law; ``Ki`` > 0 so only its sign matters). It
    is frozen when that moves any row flagged ``s_rows`` (+1 at its upper limit,
    -1 at its lower) further out, or its own flag ``s_own`` (a row acted on by
    integrator j alone, e.g. the PD torque or a QP acceleration bound). Every
    increment left then moves no saturated row outwards, so neither does their
    sum: the integral never grows in a saturated direction.
    """
    m = z.shape[0]
    push = (s_own * e) > 0
    if A is not None:
        for j in range(m):
            push[j] = ca.logic_or(push[j], ca.mmax((s_rows * A[:, j]) * e[j]) > 0)
    allow = 1 - push
    return z + dt * (allow * e), allow


def near_bound(value: ca.SX, lo: ca.SX, hi: ca.SX, tol: tuple[float, float]) -> ca.SX:
    """``saturation`` with the solver's tolerance: within ``abs + rel |bound|`` counts."""
    a, r = tol
    return saturation(value, lo + a + r * ca.fabs(lo), hi - a - r * ca.fabs(hi))


def joint_qp_windup_law(n: int, dt: float, tol: tuple[float, float]) -> ca.Function:
    """``(z, e, qdd, M, l, u) -> (z_next, allow)``: ``JointQP``'s conditional integration.

    ``qdd``: the acceleration applied (the QP's solution or the fallback's);
    ``M`` (n, n), ``l``, ``u`` (2n,): the period's QP data. The integral moves
    ``qdd_des`` by ``Ki dz`` and, P being a multiple of I, the unconstrained
    optimum with it: joint j integrates unless ``M[:, j] e_j`` pushes a torque
    row at its bound further out or ``e_j`` pushes its own acceleration bound.
    A row counts as bound within ``tol`` = (abs, rel) of the bound (OSQP meets
    them to its tolerance only).
    """
    z, e, qdd = ca.SX.sym("z", n), ca.SX.sym("e", n), ca.SX.sym("qdd", n)
    M, l, u = ca.SX.sym("M", n, n), ca.SX.sym("l", 2 * n), ca.SX.sym("u", 2 * n)
    s_tau = near_bound(ca.mtimes(M, qdd), l[:n], u[:n], tol)
    s_box = near_bound(qdd, l[n:], u[n:], tol)
    z_next, allow = windup_update(z, e, dt, s_tau, M, s_box)
    return ca.Function("joint_qp_windup", [z, e, qdd, M, l, u], [z_next, allow])


def task_qp_windup_law(n: int, m: int, dt: float, tol: tuple[float, float]) -> ca.Function:
    """``(z, err, qdd, M, l, u) -> (z_next, allow)``: ``TaskQP``'s conditional integration.

    ``z`` (m,) stacks the posture integral (n,) and the task integral (6,);
    ``err`` (m,) the matching errors. In ``TaskQP`` every integral moves the
    solution through the QP's full Hessian ``J^T W J + w I``, which couples each
    task axis to every joint: no per-axis sign test says which way a bound row
    moves without the active set's sensitivity, so here every integrator
    stops while any row (torque or acceleration bound) is at its bound; that
    never pushes a bound further.
    """
    z, err, qdd = ca.SX.sym("z", m), ca.SX.sym("err", m), ca.SX.sym("qdd", n)
    M, l, u = ca.SX.sym("M", n, n), ca.SX.sym("l", 2 * n), ca.SX.sym("u", 2 * n)
    s = ca.vertcat(
        near_bound(ca.mtimes(M, qdd), l[:n], u[:n], tol), near_bound(qdd, l[n:], u[n:], tol)
    )
    busy = ca.mmax(ca.fabs(s)) > 0
    allow = (1 - busy) * ca.DM.ones(m)
    return ca.Function("task_qp_windup", [z, err, qdd, M, l, u], [z + dt * allow * err, allow])
