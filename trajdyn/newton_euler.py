"""The recursive Newton-Euler algorithm written once, over scalars: the one source.

``rne_source`` is written over *scalars*: each joint variable and each vector
component is a Python float (a constant), a NumPy array of shape ``(N,)`` (one
value per state of a batch: structure of arrays) or a CasADi ``SX`` symbol.
The same function therefore

- evaluates a whole batch with NumPy (no loop over states),
- traces to CasADi expressions (``trajdyn.symbolic``), from which the fast
  numeric kernels are compiled (``trajdyn._kernel``, ``trajdyn.native``) that
  ``trajdyn.rne`` and the rest of ``trajdyn.dynamics`` call, and the optimisation
  planners take their dynamics.

This module is the bottom of that stack: it imports only the robot's
description and joint-frame constants (``trajdyn.robot``, ``trajdyn.chain``)
and the argument checks.

Constants are folded as the recursion runs: a product with a structural zero
(a DH twist of pi/2, a joint that turns about z, a massless link) is never
formed, so neither backend pays for it.

The recursion (Luh, Walker and Paul, in moving joint frames; spatial form with
first moments ``h = m c`` and inertia ``Io`` about the frame origin):

outward, with ``w, wd, a`` the angular velocity, angular acceleration and
linear acceleration of the origin of joint frame i (gravity enters as
``a_0 = -g``),

    a'  = a_{i-1} + wd_{i-1} x p_i + w_{i-1} x (w_{i-1} x p_i)      (frame i-1)
    w_i  = Rz^T R_i^T w_{i-1} + z qd_i
    wd_i = Rz^T R_i^T wd_{i-1} + (Rz^T R_i^T w_{i-1}) x z qd_i + z qdd_i
    a_i = Rz^T R_i^T a'

(prismatic: no Rz; the origin slides by z q_i, adding wd x zq + w x (w x zq)
+ 2 w x z qd + z qdd); per link

    f_i = m a_i + wd_i x h + w_i x (w_i x h),   n_i = Io wd_i + w_i x (Io w_i) + h x a_i

inward, ``f_i += X f_{i+1}``, ``n_i += X n_{i+1} + p x X f_{i+1}``, and the joint
torque is the z component of ``n_i`` (revolute) or ``f_i`` (prismatic), plus the
drive terms ``G^2 Jm qdd + G^2 B qd + |G| Tc(sign qd)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from trajdyn import _checks
from trajdyn.chain import Chain, chain
from trajdyn.robot import Robot

Scalar = Any  # float | np.ndarray | casadi.SX


def _const(x: Any) -> bool:
    return isinstance(x, float | int)


def mul(a: Scalar, b: Scalar) -> Scalar:
    if _const(a):
        if a == 0:
            return 0.0
        if a == 1:
            return b
        if a == -1:
            return neg(b)
        if _const(b):
            return float(a * b)
    if _const(b):
        if b == 0:
            return 0.0
        if b == 1:
            return a
        if b == -1:
            return neg(a)
    return a * b


def add(a: Scalar, b: Scalar) -> Scalar:
    if _const(a) and a == 0:
        return b
    if _const(b) and b == 0:
        return a
    if _const(a) and _const(b):
        return float(a + b)
    return a + b


def sub(a: Scalar, b: Scalar) -> Scalar:
    if _const(b) and b == 0:
        return a
    if _const(a) and a == 0:
        return neg(b)
    if _const(a) and _const(b):
        return float(a - b)
    return a - b


def neg(a: Scalar) -> Scalar:
    return float(-a) if _const(a) else -a


def add3(u: Sequence, v: Sequence) -> tuple:
    return (add(u[0], v[0]), add(u[1], v[1]), add(u[2], v[2]))


def cross(u: Sequence, v: Sequence) -> tuple:
    return (
        sub(mul(u[1], v[2]), mul(u[2], v[1])),
        sub(mul(u[2], v[0]), mul(u[0], v[2])),
        sub(mul(u[0], v[1]), mul(u[1], v[0])),
    )


def matvec(M: np.ndarray, v: Sequence) -> tuple:
    """M v for a constant 3x3 ``M`` (floats) and a vector of scalars."""
    out = []
    for row in M:
        acc: Scalar = 0.0
        for c, x in zip(row.tolist(), v, strict=True):
            acc = add(acc, mul(c, x))
        out.append(acc)
    return tuple(out)


def rz(c: Scalar, s: Scalar, v: Sequence) -> tuple:
    """Rz(q) v with c = cos q, s = sin q."""
    return (sub(mul(c, v[0]), mul(s, v[1])), add(mul(s, v[0]), mul(c, v[1])), v[2])


def rzt(c: Scalar, s: Scalar, v: Sequence) -> tuple:
    """Rz(q)^T v."""
    return (add(mul(c, v[0]), mul(s, v[1])), sub(mul(c, v[1]), mul(s, v[0])), v[2])


def coulomb(tc_pos: float, tc_neg: float, sign: Scalar) -> Scalar:
    """Tc+ when sign = 1, Tc- when sign = -1, 0 when sign = 0 (no stiction)."""
    half_diff, half_sum = 0.5 * (tc_pos - tc_neg), 0.5 * (tc_pos + tc_neg)
    return add(mul(half_diff, sign), mul(half_sum, mul(sign, sign)))


def rne_source(
    ch: Chain,
    q: Sequence,
    qd: Sequence,
    qdd: Sequence,
    gravity: Sequence,
    ops: Any,
    drive: bool = True,
) -> list:
    """Joint torques of the RNE over scalars (see the module docstring).

    ``q``, ``qd``, ``qdd``: n scalars each; ``gravity``: 3 scalars (world frame);
    ``ops``: a namespace with ``sin``, ``cos`` and ``sign`` for the scalar type
    (``numpy`` or ``casadi``). ``drive`` adds motor inertia and friction.
    Returns n scalars.
    """
    n = len(q)
    w: tuple = (0.0, 0.0, 0.0)
    wd: tuple = (0.0, 0.0, 0.0)
    a: tuple = tuple(neg(g) for g in gravity)
    forces, moments, rot = [], [], []
    for i in range(n):
        R, p = ch.R[i], ch.p[i]
        Rt = R.T
        pl = p.tolist()
        a = add3(a, add3(cross(wd, pl), cross(w, cross(w, pl))))
        w, wd, a = matvec(Rt, w), matvec(Rt, wd), matvec(Rt, a)
        z_qd = (0.0, 0.0, qd[i])
        if ch.revolute[i]:
            c, s = ops.cos(q[i]), ops.sin(q[i])
            w, wd, a = rzt(c, s, w), rzt(c, s, wd), rzt(c, s, a)
            wd = add3(add3(wd, cross(w, z_qd)), (0.0, 0.0, qdd[i]))
            w = add3(w, z_qd)
            rot.append((c, s))
        else:
            zq = (0.0, 0.0, q[i])
            a = add3(a, add3(cross(wd, zq), cross(w, cross(w, zq))))
            a = add3(a, add3(cross(w, tuple(mul(2.0, x) for x in z_qd)), (0.0, 0.0, qdd[i])))
            rot.append(None)
        h, Io, m = ch.h[i].tolist(), ch.Io[i], float(ch.m[i])
        f = add3(tuple(mul(m, x) for x in a), add3(cross(wd, h), cross(w, cross(w, h))))
        mo = add3(add3(matvec(Io, wd), cross(w, matvec(Io, w))), cross(h, a))
        forces.append(f)
        moments.append(mo)

    tau: list = [0.0] * n
    f_next: tuple = (0.0, 0.0, 0.0)
    n_next: tuple = (0.0, 0.0, 0.0)
    for i in reversed(range(n)):
        f, mo = add3(forces[i], f_next), add3(moments[i], n_next)
        tau[i] = mo[2] if ch.revolute[i] else f[2]
        if drive:
            sgn = 0.0 if _const(qd[i]) and qd[i] == 0 else ops.sign(qd[i])
            tau[i] = add(
                tau[i],
                add(
                    add(mul(float(ch.Jm[i]), qdd[i]), mul(float(ch.B_visc[i]), qd[i])),
                    coulomb(float(ch.Tc[i, 0]), float(ch.Tc[i, 1]), sgn),
                ),
            )
        if i == 0:
            break
        # express this link's wrench in the parent's joint frame
        if rot[i] is not None:
            c, s = rot[i]
            f, mo = rz(c, s, f), rz(c, s, mo)
        else:
            mo = add3(mo, cross((0.0, 0.0, q[i]), f))
        R, pl = ch.R[i], ch.p[i].tolist()
        f_next = matvec(R, f)
        n_next = add3(matvec(R, mo), cross(pl, f_next))
    return tau


def rne_numpy(robot: Robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """The same source evaluated directly on NumPy columns, (N, n) in and out.

    Slower than the compiled kernel ``trajdyn.rne`` uses (no common subexpressions, a
    temporary array per operation); kept to show and test that the one source
    runs vectorised as written.
    """
    (q, qd, qdd), _ = _checks.states(robot.n, q=q, qd=qd, qdd=qdd)
    tau = rne_source(chain(robot), list(q.T), list(qd.T), list(qdd.T), robot.gravity, np)
    return np.stack([np.broadcast_to(t, (q.shape[0],)) for t in tau], axis=1)
