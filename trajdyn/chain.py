"""A robot's constant geometry in the form every algorithm uses.

Whatever the link convention, the transform from link frame i-1 to link frame i
is written ``A_i J(q_i) B_i`` with constant ``A_i``, ``B_i`` and the joint motion
``J`` a rotation about (revolute) or a translation along (prismatic) the local z
axis. The algorithms work in the *joint frames* (the frame right after ``J``,
whose z axis is the joint axis), linked by the constant placements
``P_1 = base A_1`` and ``P_i = B_{i-1} A_i``, as Pinocchio's joint placements do.
Inertial parameters are re-expressed in the joint frames here, once.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from trajdyn.robot import Link, Robot


def rotx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return _h(np.array([[1, 0, 0], [0, c, -s], [0, s, c]]))


def rotz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return _h(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]))


def transl(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def _h(R: np.ndarray, p: np.ndarray | None = None) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    if p is not None:
        T[:3, 3] = p
    return T


def z_onto(u: np.ndarray, tol: float = 1e-15) -> np.ndarray:
    """(3, 3) rotation taking the z axis onto the unit (3,) vector ``u`` (Rodrigues);
    ``u`` within ``tol`` of +z or -z gets the identity or the half turn about x."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ u)
    if c > 1 - tol:
        return np.eye(3)
    if c < -1 + tol:
        return np.diag([1.0, -1.0, -1.0])
    k = np.cross(z, u)
    s = float(np.linalg.norm(k))
    k = k / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * K @ K


def snap(x: np.ndarray, tol: float = 1e-14) -> np.ndarray:
    """Round values within ``tol`` of 0, +1 or -1 to them exactly.

    DH angles such as pi/2 leave cos = 6e-17 behind; snapping lets the symbolic
    RNE drop those terms structurally (a real zero costs no flops).
    """
    y = np.array(x, dtype=float)
    for v in (0.0, 1.0, -1.0):
        y[np.abs(y - v) < tol] = v
    return y


def link_ab(link: Link) -> tuple[np.ndarray, np.ndarray]:
    """The constant transforms ``(A, B)`` around the joint motion of ``link``."""
    rev = link.revolute
    theta = link.theta + (link.offset if rev else 0.0)
    d = link.d + (0.0 if rev else link.offset)
    if link.convention == "sdh":
        # Rz(theta) Tz(d) Tx(a) Rx(alpha): the joint's Rz/Tz commute to the front.
        return np.eye(4), rotz(theta) @ transl(z=d) @ transl(x=link.a) @ rotx(link.alpha)
    if link.convention == "mdh":
        return rotx(link.alpha) @ transl(x=link.a) @ rotz(theta) @ transl(z=d), np.eye(4)
    Ra = _h(z_onto(np.array(link.axis)))
    return np.array(link.origin) @ Ra @ rotz(theta) @ transl(z=d), Ra.T


@dataclass(frozen=True)
class Chain:
    """Per-joint constants in joint frames; arrays have a leading joint axis (n, ...).

    - ``R``, ``p``: rotation (n, 3, 3) and translation (n, 3) of the placement P_i
      of joint frame i in joint frame i-1 (frame 0: the world).
    - ``B``: (n, 4, 4) link frame i in joint frame i.
    - ``revolute``: (n,) bool.
    - ``m``: (n,) mass; ``h``: (n, 3) first moment m c; ``Io``: (n, 3, 3) inertia
      about the joint frame origin, all in joint frame i.
    - ``Jm``, ``B_visc``: (n,) joint-side motor inertia G^2 Jm and viscous G^2 B;
      ``Tc``: (n, 2) joint-side Coulomb |G| (Tc+, Tc-).
    - ``tool``: (4, 4) tool frame in joint frame n (B_n tool).
    - ``gravity``: (3,) the robot's gravity, world frame.
    """

    R: np.ndarray
    p: np.ndarray
    B: np.ndarray
    revolute: np.ndarray
    m: np.ndarray
    h: np.ndarray
    Io: np.ndarray
    Jm: np.ndarray
    B_visc: np.ndarray
    Tc: np.ndarray
    tool: np.ndarray
    gravity: np.ndarray


@functools.lru_cache(maxsize=256)
def chain(robot: Robot) -> Chain:
    """The joint-frame form of ``robot`` (cached per robot)."""
    n = robot.n
    R, p, B = np.zeros((n, 3, 3)), np.zeros((n, 3)), np.zeros((n, 4, 4))
    m, h, Io = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3, 3))
    prev = np.array(robot.base)
    for i, link in enumerate(robot.links):
        A, Bi = link_ab(link)
        P = snap(prev @ A)
        R[i], p[i] = P[:3, :3], P[:3, 3]
        B[i] = snap(Bi)
        prev = B[i]
        Rb, pb = B[i][:3, :3], B[i][:3, 3]
        c = Rb @ np.array(link.r) + pb
        Ic = Rb @ np.array(link.I) @ Rb.T
        m[i] = link.m
        h[i] = link.m * c
        # parallel-axis theorem: inertia about the joint frame origin
        Io[i] = Ic + link.m * (float(c @ c) * np.eye(3) - np.outer(c, c))
    G = np.array([x.G for x in robot.links])
    return Chain(
        R=R,
        p=p,
        B=B,
        revolute=np.array([x.revolute for x in robot.links]),
        m=m,
        h=h,
        Io=Io,
        Jm=G**2 * np.array([x.Jm for x in robot.links]),
        B_visc=G**2 * np.array([x.B for x in robot.links]),
        Tc=np.abs(G)[:, None] * np.array([x.Tc for x in robot.links]),
        tool=snap(B[-1] @ np.array(robot.tool)),
        gravity=_frozen(np.array(robot.gravity)),
    )


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a
