"""CasADi versions of the dynamics, traced from the one RNE source.

Each function returns a cached ``casadi.Function`` of SX expressions (so it can
be embedded in an ``Opti`` problem, differentiated or code-generated):

- ``rne(robot)``: ``(q, qd, qdd, g) -> tau``, friction and motor inertia included;
- ``inertia(robot)``: ``q -> M`` (n x n, motor inertia on the diagonal);
- ``gravload(robot)``: ``(q, g) -> G``;
- ``path_torque(robot)``: ``(q, qs, qss, g) -> (a, b, G)``, the torque along a
  path as a sdd + b sd^2 + G (+ friction), for time-optimal parametrization;
- ``coriolis(robot)``: ``(q, qd) -> C`` with ``C qd = V``, from the Christoffel
  symbols of M, so that ``dM/dt - 2 C`` is skew-symmetric;
- ``accel(robot)``: ``(q, qd, tau, g) -> qdd``, the forward dynamics;
- ``fkine(robot)``: ``q -> T`` tool pose (4x4, world frame); ``jacobian(robot)``:
  ``q -> J`` geometric Jacobian (6 x n, world frame, linear rows first);
  ``jacobian_dot(robot)``: ``(q, qd) -> Jdot qd`` (6,);
- ``frames(robot)``: ``q -> F``, every link frame's pose side by side (4 x 4n);
- ``friction(robot, qd, sign)``: the joint friction expression (not a Function).

All vectors are column vectors of length n (``g``: 3, world frame). The numeric
functions in ``trajdyn.dynamics`` and ``trajdyn.kinematics`` are compiled from
these same expressions.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from trajdyn.chain import chain
from trajdyn.newton_euler import coulomb, rne_source
from trajdyn.robot import Robot


def _elements(x: ca.SX) -> list:
    return [x[i] for i in range(x.shape[0])]


def _zeros(n: int) -> list:
    return [0.0] * n


@functools.lru_cache(maxsize=64)
def rne(robot: Robot) -> ca.Function:
    n = robot.n
    q, qd, qdd, g = (ca.SX.sym(name, k) for name, k in (("q", n), ("qd", n), ("qdd", n), ("g", 3)))
    tau = rne_source(chain(robot), _elements(q), _elements(qd), _elements(qdd), _elements(g), ca)
    return ca.Function(
        "rne", [q, qd, qdd, g], [ca.cse(ca.vertcat(*tau))], ["q", "qd", "qdd", "g"], ["tau"]
    )


def _inertia_expr(robot: Robot, q: ca.SX) -> ca.SX:
    # Column j is the RNE with qdd = e_j and no velocity or gravity: the unit
    # accelerations are constants, so most of the recursion folds away.
    n = robot.n
    ch, qs = chain(robot), _elements(q)
    cols = []
    for j in range(n):
        e = [1.0 if k == j else 0.0 for k in range(n)]
        cols.append(ca.vertcat(*rne_source(ch, qs, _zeros(n), e, _zeros(3), ca)))
    M = ca.horzcat(*cols)
    # symmetrise from the lower triangle (exactly symmetric in floating point)
    return ca.tril(M) + ca.tril(M, False).T


@functools.lru_cache(maxsize=64)
def path_torque(robot: Robot) -> ca.Function:
    """``(q, qs, qss, g) -> (a, b, G)``: along a path q = p(s) (qs = p', qss = p''),
    tau = a sdd + b sd^2 + G + friction(qs sd), with a = M qs and
    b = M qss + C(q, qs) qs (motor inertia in M, no friction; a and b from the
    RNE with unit path rates, G from it at rest). One Function so that the three
    share their trigonometry and rotations."""
    inputs, outs = _path_torque(robot)
    return ca.Function("path_torque", inputs, outs, ["q", "qs", "qss", "g"], ["a", "b", "G"])


@functools.lru_cache(maxsize=64)
def path_torque_stacked(robot: Robot) -> ca.Function:
    """``path_torque`` with one output, ``vertcat(a, b, G)`` (3n,): the same expressions
    (the same values, bit for bit) for ``trajdyn.native``, whose functions have one."""
    inputs, outs = _path_torque(robot)
    return ca.Function("path_torque", inputs, [ca.vertcat(*outs)], ["q", "qs", "qss", "g"], ["abG"])


def _path_torque(robot: Robot) -> tuple[list, list]:
    n = robot.n
    q, qs, qss, g = (ca.SX.sym(name, k) for name, k in (("q", n), ("qs", n), ("qss", n), ("g", 3)))
    bare, qe, qse = chain(robot.without_friction()), _elements(q), _elements(qs)
    a = rne_source(bare, qe, _zeros(n), qse, _zeros(3), ca)
    b = rne_source(bare, qe, qse, _elements(qss), _zeros(3), ca)
    G = rne_source(chain(robot), qe, _zeros(n), _zeros(n), _elements(g), ca, drive=False)
    return [q, qs, qss, g], ca.cse([ca.vertcat(*a), ca.vertcat(*b), ca.vertcat(*G)])


@functools.lru_cache(maxsize=64)
def inertia(robot: Robot) -> ca.Function:
    q = ca.SX.sym("q", robot.n)
    M = ca.densify(_inertia_expr(robot, q))
    return ca.Function("inertia", [q], [ca.cse(M)], ["q"], ["M"])


@functools.lru_cache(maxsize=64)
def gravload(robot: Robot) -> ca.Function:
    n = robot.n
    q, g = ca.SX.sym("q", n), ca.SX.sym("g", 3)
    G = rne_source(chain(robot), _elements(q), _zeros(n), _zeros(n), _elements(g), ca, drive=False)
    return ca.Function("gravload", [q, g], [ca.cse(ca.vertcat(*G))], ["q", "g"], ["G"])


@functools.lru_cache(maxsize=64)
def coriolis(robot: Robot) -> ca.Function:
    n = robot.n
    q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
    M = _inertia_expr(robot, q)
    dM = [ca.jacobian(M[:, k], q) for k in range(n)]  # dM[k][i, j] = dM_ik / dq_j
    C = ca.SX(n, n)
    for i in range(n):
        for j in range(n):
            # Christoffel symbols of the first kind:
            # c_ijk = (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) / 2
            C[i, j] = 0.5 * sum((dM[j][i, k] + dM[k][i, j] - dM[k][j, i]) * qd[k] for k in range(n))
    return ca.Function("coriolis", [q, qd], [ca.cse(ca.densify(C))], ["q", "qd"], ["C"])


@functools.lru_cache(maxsize=64)
def accel(robot: Robot) -> ca.Function:
    n = robot.n
    q, qd, tau, g = (ca.SX.sym(name, k) for name, k in (("q", n), ("qd", n), ("tau", n), ("g", 3)))
    h = rne(robot)(q, qd, ca.SX.zeros(n), g)
    qdd = ca.solve(inertia(robot)(q), tau - h)
    return ca.Function("accel", [q, qd, tau, g], [qdd], ["q", "qd", "tau", "g"], ["qdd"])


def _joint_frames(robot: Robot, q: ca.SX) -> list[ca.SX]:
    """World poses of the joint frames: T_i = T_{i-1} P_i J(q_i) (see ``trajdyn.chain``)."""
    ch = chain(robot)
    T = ca.SX.eye(4)
    out = []
    for i in range(robot.n):
        P = ca.SX(np.eye(4))
        P[:3, :3], P[:3, 3] = ch.R[i], ch.p[i]
        Jq = ca.SX.eye(4)
        if ch.revolute[i]:
            c, s = ca.cos(q[i]), ca.sin(q[i])
            Jq[0, 0], Jq[0, 1], Jq[1, 0], Jq[1, 1] = c, -s, s, c
        else:
            Jq[2, 3] = q[i]
        T = ca.mtimes(ca.mtimes(T, P), Jq)
        out.append(T)
    return out


def _tool_expr(robot: Robot, q: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Tool pose T (4x4) and geometric Jacobian J (6 x n) as expressions of q."""
    ch = chain(robot)
    frames_ = _joint_frames(robot, q)
    T = ca.mtimes(frames_[-1], ca.SX(ch.tool))
    p = T[:3, 3]
    cols = []
    for i, Ti in enumerate(frames_):
        z, o = Ti[:3, 2], Ti[:3, 3]
        if ch.revolute[i]:
            cols.append(ca.vertcat(ca.cross(z, p - o), z))
        else:
            cols.append(ca.vertcat(z, ca.SX.zeros(3)))
    return T, ca.horzcat(*cols)


@functools.lru_cache(maxsize=64)
def fkine(robot: Robot) -> ca.Function:
    q = ca.SX.sym("q", robot.n)
    T, _ = _tool_expr(robot, q)
    return ca.Function("fkine", [q], [ca.cse(ca.densify(T))], ["q"], ["T"])


@functools.lru_cache(maxsize=64)
def jacobian(robot: Robot) -> ca.Function:
    q = ca.SX.sym("q", robot.n)
    _, J = _tool_expr(robot, q)
    return ca.Function("jacobian", [q], [ca.cse(ca.densify(J))], ["q"], ["J"])


@functools.lru_cache(maxsize=64)
def jacobian_dot(robot: Robot) -> ca.Function:
    q, qd = ca.SX.sym("q", robot.n), ca.SX.sym("qd", robot.n)
    _, J = _tool_expr(robot, q)
    # J depends on q only, so Jdot qd = d(J qd)/dq qd
    Jdqd = ca.jtimes(ca.mtimes(J, qd), q, qd)
    return ca.Function("jacobian_dot", [q, qd], [ca.cse(ca.densify(Jdqd))], ["q", "qd"], ["Jdqd"])


@functools.lru_cache(maxsize=64)
def frames(robot: Robot) -> ca.Function:
    q = ca.SX.sym("q", robot.n)
    ch = chain(robot)
    F = ca.horzcat(*[ca.mtimes(T, ca.SX(ch.B[i])) for i, T in enumerate(_joint_frames(robot, q))])
    return ca.Function("frames", [q], [ca.cse(ca.densify(F))], ["q"], ["F"])


def friction(robot: Robot, qd: ca.SX, sign: ca.SX) -> ca.SX:
    """Joint friction ``G^2 B qd + |G| Tc(sign)`` (n,), with the Coulomb direction ``sign``.

    ``sign`` is ``sign(qd)`` for the model itself; a controller may take the
    direction from its reference instead.
    """
    ch = chain(robot)
    terms = [
        float(ch.B_visc[i]) * qd[i] + coulomb(float(ch.Tc[i, 0]), float(ch.Tc[i, 1]), sign[i])
        for i in range(robot.n)
    ]
    return ca.vertcat(*terms)
