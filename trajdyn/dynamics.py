"""Inverse dynamics (``rne``), the Lagrange form tau = M(q) qdd + C(q, qd) qd + G(q) + F(qd),
and forward dynamics.

``rne``, M, C and G are compiled from the one RNE source (``trajdyn.newton_euler``,
traced by ``trajdyn.symbolic``), so they agree to round-off. Each first offers
its arguments to the robot's compiled module where one is loaded
(``trajdyn.native``), which gives the same bits or declines; a decline takes
the ordinary path here. ``F`` is the joint friction; motor inertia is part of
M. Every function takes single states ``(n,)`` or batches ``(N, n)`` and
returns the matching shape (matrices gain two trailing axes).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from trajdyn import _checks, _kernel, event_driven, native, stickslip
from trajdyn.chain import chain
from trajdyn.kinematics import fkine
from trajdyn.newton_euler import coulomb
from trajdyn.robot import Robot


def _eval(robot: Robot, name: str, inputs: tuple, single: bool) -> np.ndarray:
    """The kernel's first output; a single state takes the lean path (``evaluate_one``)."""
    if single:
        return _kernel.evaluate_one(robot, name, [x[0] if x.ndim == 2 else x for x in inputs])[0]
    return _kernel.evaluate(robot, name, inputs)[0]


def _single(x: np.ndarray, single: bool) -> np.ndarray:
    return x[0] if single else x


def rne(
    robot: Robot,
    q: Any,
    qd: Any,
    qdd: Any,
    gravity: Any = None,
) -> np.ndarray:
    """Joint torques (N m, or N for a prismatic joint) by recursive Newton-Euler.

    ``q``, ``qd``, ``qdd``: shape ``(n,)`` or ``(N, n)`` (rad, rad/s, rad/s^2; m for
    prismatic joints). ``gravity``: (3,) world-frame gravity, default the
    robot's. Includes motor inertia ``G^2 Jm qdd`` and joint friction, as the
    Robotics Toolbox's ``rne`` does (``robot.without_friction()`` drops friction).
    Returns the shape of ``q``.
    """
    tau = (native.FAST.get(id(robot)) or native.miss(robot)).rne(q, qd, qdd, gravity)
    if tau is not None:  # None: declined (not plain finite float64), checked below
        return tau
    (q, qd, qdd), single = _checks.states(robot.n, q=q, qd=qd, qdd=qdd)
    g = _gravity(robot, gravity)
    if single:
        return _kernel.evaluate_one(robot, "rne", (q[0], qd[0], qdd[0], g))[0]
    return _kernel.evaluate(robot, "rne", (q, qd, qdd, g))[0]


def _gravity(robot: Robot, gravity: Any) -> np.ndarray:
    if gravity is None:
        return chain(robot).gravity
    return _checks.finite_array(gravity, "gravity", (3,))


def inertia(robot: Robot, q: Any) -> np.ndarray:
    """Joint-space inertia matrix M(q), (n, n) or (N, n, n), motor inertia G^2 Jm included."""
    M = (native.FAST.get(id(robot)) or native.miss(robot)).inertia(q)
    if M is not None:
        return M
    (q,), single = _checks.states(robot.n, q=q)
    return _eval(robot, "inertia", (q,), single)


def coriolis(robot: Robot, q: Any, qd: Any) -> np.ndarray:
    """Coriolis and centrifugal matrix C(q, qd), (n, n) or (N, n, n), with C qd = V.

    Built from the Christoffel symbols of M, so dM/dt - 2C is skew-symmetric.
    """
    C = (native.FAST.get(id(robot)) or native.miss(robot)).coriolis(q, qd)
    if C is not None:
        return C
    (q, qd), single = _checks.states(robot.n, q=q, qd=qd)
    return _eval(robot, "coriolis", (q, qd), single)


def gravload(robot: Robot, q: Any, gravity: Any = None) -> np.ndarray:
    """Gravity torque G(q), (n,) or (N, n). ``gravity``: (3,) world frame, default the robot's."""
    G = (native.FAST.get(id(robot)) or native.miss(robot)).gravload(q, gravity)
    if G is not None:
        return G
    (q,), single = _checks.states(robot.n, q=q)
    return _eval(robot, "gravload", (q, _gravity(robot, gravity)), single)


def path_torque(
    robot: Robot, q: Any, qs: Any, qss: Any, gravity: Any = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The torque along a path q = p(s) as a(s) sdd + b(s) sd^2 + G(s) + friction.

    ``q``, ``qs``, ``qss``: p(s), p'(s), p''(s), each (n,) or (N, n). Returns
    ``(a, b, G)`` of that shape: a = M(q) qs, b = M(q) qss + C(q, qs) qs (motor
    inertia included, friction not: add ``friction(robot, qs * sd)``), G the
    gravity torque. The coefficients of time-optimal path parametrization
    (TOPP), from one compiled kernel; equal to ``rne`` of the frictionless
    robot with (0, qs) and (qs, qss) and no gravity, and ``gravload``.
    """
    abG = (native.FAST.get(id(robot)) or native.miss(robot)).path_torque(q, qs, qss, gravity)
    if abG is not None:
        n = robot.n
        return tuple(np.ascontiguousarray(abG[..., k * n : (k + 1) * n]) for k in range(3))
    (q, qs, qss), single = _checks.states(robot.n, q=q, qs=qs, qss=qss)
    inputs = (q, qs, qss, _gravity(robot, gravity))
    if single:
        a, b, G = _kernel.evaluate_one(
            robot, "path_torque", [x[0] if x.ndim == 2 else x for x in inputs]
        )
        return a, b, G
    a, b, G = _kernel.evaluate(robot, "path_torque", inputs)
    return a, b, G


def friction(robot: Robot, qd: Any) -> np.ndarray:
    """Joint friction torque F(qd) = G^2 B qd + |G| Tc(sign qd), (n,) or (N, n).

    Sign convention: the torque the drive must add to overcome friction, as it
    enters ``rne`` (the Robotics Toolbox's ``friction`` returns its negative).
    """
    (qd,), single = _checks.states(robot.n, qd=qd)
    ch = chain(robot)
    F = ch.B_visc * qd + coulomb(ch.Tc[:, 0], ch.Tc[:, 1], np.sign(qd))
    return _single(F, single)


def itorque(robot: Robot, q: Any, qdd: Any) -> np.ndarray:
    """Inertial torque M(q) qdd, (n,) or (N, n)."""
    (q, qdd), single = _checks.states(robot.n, q=q, qdd=qdd)
    M = _kernel.evaluate(robot, "inertia", (q,))[0]
    return _single(np.einsum("nij,nj->ni", M, qdd), single)


def accel(robot: Robot, q: Any, qd: Any, tau: Any, gravity: Any = None) -> np.ndarray:
    """Forward dynamics: joint accelerations qdd = M^-1 (tau - C qd - G - F), (n,) or (N, n).

    ``tau``: applied joint torques (N m, N). Friction and motor inertia are
    those of the robot, exactly as ``rne`` includes them, so
    ``rne(q, qd, accel(q, qd, tau)) == tau``.
    """
    qdd = (native.FAST.get(id(robot)) or native.miss(robot)).accel(q, qd, tau, gravity)
    if qdd is not None:
        return qdd
    (q, qd, tau), single = _checks.states(robot.n, q=q, qd=qd, tau=tau)
    if single:  # one state: CasADi's symbolic solve in its VM, 5-7x faster than NumPy's here
        return _eval(robot, "accel", (q, qd, tau, _gravity(robot, gravity)), True)
    h = rne(robot, q, qd, np.zeros_like(q), gravity)
    M = _kernel.evaluate(robot, "inertia", (q,))[0]
    return np.linalg.solve(M, (tau - h)[..., None])[..., 0]


Torque = None | np.ndarray | Callable[[float, np.ndarray, np.ndarray], Any]


def fdyn(
    robot: Robot,
    T: float,
    q0: Any,
    qd0: Any,
    torque: Torque = None,
    *,
    t_eval: Any = None,
    gravity: Any = None,
    rtol: float = 1e-9,
    atol: float = 1e-11,
    method: str = "DOP853",
    max_evaluations: int = 200_000,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integrate the forward dynamics from (q0, qd0) over [0, T] s with SciPy.

    ``torque``: ``None`` (zero), a constant (n,) vector, or a function
    ``torque(t, q, qd) -> (n,)``. ``t_eval``: output times (default: the
    integrator's steps). Returns times (K,), q (K, n) and qd (K, n).

    Dry friction sticks: a robot with Coulomb friction is integrated
    event-driven by ``trajdyn.stickslip`` (a joint at rest stays stuck while
    its holding torque, solved with the other joints' motion, is within
    ``|G| Tc``; slipping joints feel the toolbox's ``G^2 B qd + |G| Tc(sign qd)``),
    so the integrator never chatters at qd = 0. After ``max_evaluations``
    right-hand-side evaluations (all phases together) this raises
    ``RuntimeError`` rather than run on: the dynamics are then stiff for the
    method (viscous damping large for a light link), try ``method="Radau"``.
    Raises ``ValueError`` for bad arguments.
    """
    T = _checks.positive(T, "T")
    n = robot.n
    (q0, qd0), _ = _checks.states(n, q0=q0, qd0=qd0)
    if q0.shape[0] != 1:
        raise ValueError(f"q0: fdyn integrates one initial state, got a batch of {q0.shape[0]}")
    if torque is None:
        torque_fn: Callable = lambda t, q, qd: np.zeros(n)  # noqa: E731
    elif callable(torque):
        torque_fn = torque
    else:
        const = _checks.finite_array(torque, "torque", (n,))
        torque_fn = lambda t, q, qd: const  # noqa: E731
    g = _gravity(robot, gravity)
    evaluations = 0

    def limit(t: float) -> RuntimeError:
        return RuntimeError(
            f"fdyn: stopped after {max_evaluations} evaluations at t = {t:.6g} s of {T:g} s; "
            f"the dynamics are stiff for {method} (viscous damping large for a light link?): "
            'try method="Radau", or raise max_evaluations'
        )

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        nonlocal evaluations
        evaluations += 1
        if evaluations > max_evaluations:
            raise limit(t)
        q, qd = x[:n], x[n:]
        tau = _checks.finite_array(torque_fn(t, q, qd), "torque(t, q, qd)", (n,))
        return np.concatenate([qd, accel(robot, q, qd, tau, g)])

    if t_eval is not None:
        t_eval = _checks.finite_array(t_eval, "t_eval")
    if stickslip.has_dry_friction(robot):
        return event_driven.integrate(
            robot,
            T,
            q0[0],
            qd0[0],
            lambda t, q, qd: _checks.finite_array(torque_fn(t, q, qd), "torque(t, q, qd)", (n,)),
            g,
            t_eval=t_eval,
            rtol=rtol,
            atol=atol,
            method=method,
            max_evaluations=max_evaluations,
            on_limit=limit,
        )
    sol = solve_ivp(
        rhs,
        (0.0, T),
        np.concatenate([q0[0], qd0[0]]),
        method=method,
        t_eval=t_eval,
        rtol=rtol,
        atol=atol,
    )
    if not sol.success:
        raise RuntimeError(f"fdyn: integration failed: {sol.message}")
    return sol.t, sol.y[:n].T, sol.y[n:].T


def energy(robot: Robot, q: Any, qd: Any, gravity: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """Kinetic and potential energy (J): ``K = qd^T M qd / 2`` (motor inertia included),
    ``P = -sum_i m_i g^T c_i`` with c_i the world centre of mass of link i.

    Returns two arrays of shape () or (N,).
    """
    (q, qd), single = _checks.states(robot.n, q=q, qd=qd)
    M = _kernel.evaluate(robot, "inertia", (q,))[0]
    K = 0.5 * np.einsum("ni,nij,nj->n", qd, M, qd)
    frames = fkine(robot, q, frames=True)  # (N, n, 4, 4)
    r = np.array([(*link.r, 1.0) for link in robot.links])  # (n, 4)
    com = np.einsum("nkij,kj->nki", frames, r)[..., :3]
    m = np.array([link.m for link in robot.links])
    P = -np.einsum("k,nki,i->n", m, com, _gravity(robot, gravity))
    return (K[0], P[0]) if single else (K, P)
