"""Closed-form inverse kinematics of the Puma 560 and UR5 geometries, every branch.

Both arms are standard DH with six revolute joints. The forms are derived for
the link parameters as ``trajdyn.models`` gives them (any lengths, joint
``theta``/``offset`` constants, ``robot.base`` and ``robot.tool``), and every
answer is checked with ``trajdyn.fkine``: ``ok`` says that the branch's
joint positions reach the target within ``tol`` and lie inside the limits.

Puma geometry (alpha = pi/2, 0, -pi/2, pi/2, -pi/2, 0; a = 0, a2, a3, 0, 0, 0;
d = d1, 0, d3, d4, 0, d6; a spherical wrist). With the wrist centre
``p = p6 - d6 z6`` in frame 0, the first three joints give in frame 1
``x1 = a2 c2 + a3 c23 - d4 s23``, ``y1 = a2 s2 + a3 s23 + d4 c23``, ``z1 = d3``
and ``px + i py = e^{i q1} (x1 - i d3)``, ``pz = y1 + d1``:

- shoulder: ``x1 = +-sqrt(px^2 + py^2 - d3^2)`` ("right": x1 >= 0), then
  ``q1 = atan2(py, px) - atan2(-d3, x1)``;
- elbow: a planar two-link arm of lengths a2 and ``L = |(a3, d4)|`` at the
  angle ``phi = atan2(d4, a3)``: ``cos(q3 + phi) = (x1^2 + y1^2 - a2^2 - L^2) /
  (2 a2 L)``, the sign of the sine chosen so that the elbow lies above
  ("up") or below ("down") the line from the shoulder to the wrist centre;
- wrist: ``R_3^T R_6 = Rz(q4) Ry(-q5) Rz(q6)``, ``cos q5 = M22`` with
  ``sin q5 >= 0`` ("noflip") or ``< 0`` ("flip"), ``q4`` from the third column,
  ``q6`` from ``Ry(q5) Rz(-q4) M = Rz(q6)`` (at ``sin q5 = 0`` only
  ``q4 + q6`` is fixed; ``q4`` is then ``q0``'s, or 0).

UR geometry (alpha = pi/2, 0, 0, pi/2, -pi/2, 0; a = 0, a2, a3, 0, 0, 0;
d = d1, 0, 0, d4, d5, d6; joints 2-4 parallel; Hawkins, "Analytic inverse
kinematics for the Universal Robots UR-5/UR-10 arms", 2013, re-derived here).
Joint axes 2-4 lie along ``z1 = (s1, -c1, 0)``; every offset along z1 is d4,
and the tool z axis makes the angle q5 with z1:

- shoulder: ``p5 = p6 - d6 z6`` satisfies ``p5 . z1 = d4``, i.e.
  ``sin(q1 - psi) = d4 / rho`` with ``p5 = rho (cos psi, sin psi)``: "right" is
  ``q1 = psi + asin(d4 / rho)``, "left" ``psi + pi - asin(d4 / rho)``;
- wrist: ``cos q5 = (p6 . z1 - d4) / d6``, "noflip" ``sin q5 >= 0``; ``q6``
  from ``R_6^T z1 = (s5 c6, -s5 s6, c5)`` (``q0``'s, or 0, at ``sin q5 = 0``);
- elbow: frame 4 in frame 1 is ``(a2 c2 + a3 c23, a2 s2 + a3 s23, d4)`` with
  rotation ``Rz(q2 + q3 + q4) Rx(pi/2)``: a planar two-link arm, "up"/"down"
  as for the Puma, and ``q4`` the rest of the sum.

Revolute angles are then put at the whole turn nearest ``q0`` (or 0) inside
the limits where one is; a branch outside them is ``ok=False``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np

from trajdyn import _checks
from trajdyn.chain import link_ab
from trajdyn.inverse_kinematics import (
    IKError,
    IKResult,
    _check_tool,
    _nearest_turns,
    check_poses,
    residuals,
)
from trajdyn.robot import Robot

BRANCHES: tuple[tuple[str, str, str], ...] = tuple(
    itertools.product(("right", "left"), ("up", "down"), ("noflip", "flip"))
)
"""The eight (shoulder, elbow, wrist) branches, in the order of ``IKBranches.q``."""

_SHOULDER = {"right": 1.0, "left": -1.0}
_ELBOW = {"up": 1.0, "down": -1.0}
_WRIST = {"noflip": 1.0, "flip": -1.0}
_HALF_PI = np.pi / 2


@dataclass(frozen=True)
class IKBranches:
    """Every closed-form branch for each target.

    ``q``: (8, n) or (N, 8, n) joint positions (rad), one row per branch of
    ``branches``; ``ok``: (8,) or (N, 8), the branch reaches the target within
    ``tol`` and lies inside the joint limits; ``position_error`` (m) and
    ``orientation_error`` (rad): (8,) or (N, 8), from ``trajdyn.fkine``.
    """

    q: np.ndarray
    ok: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    branches: tuple[tuple[str, str, str], ...] = BRANCHES


def geometry(robot: Robot) -> str | None:
    """``"puma"`` or ``"ur"`` when ``robot`` has that closed-form geometry, else ``None``."""
    links = robot.links
    if robot.n != 6 or any(x.convention != "sdh" or not x.revolute for x in links):
        return None
    alpha = np.array([x.alpha for x in links])
    a = np.array([x.a for x in links])
    d = np.array([x.d for x in links])
    h = _HALF_PI
    zero_a = np.allclose(a[[0, 3, 4, 5]], 0, atol=1e-12)
    if np.allclose(alpha, (h, 0, -h, h, -h, 0), atol=1e-12) and zero_a:
        if np.allclose(d[[1, 4]], 0, atol=1e-12):
            return "puma"
    if np.allclose(alpha, (h, 0, 0, h, -h, 0), atol=1e-12) and zero_a:
        if np.allclose(d[[1, 2]], 0, atol=1e-12) and abs(d[5]) > 1e-12:
            return "ur"
    return None


def ik_branches(
    robot: Robot, target: Any, *, q0: Any = None, tool: Any = None, tol: float = 1e-6
) -> IKBranches:
    """All eight closed-form solutions of a Puma 560 or UR5 geometry (module docstring).

    ``target``: (4, 4) or (N, 4, 4) poses of ``fkine(q) @ tool``; ``q0``: (n,)
    or (N, n), the reference for whole turns (default 0); ``tol``: the
    residual (m and rad) up to which a branch is ``ok``. Raises ``ValueError``
    for a robot of neither geometry.
    """
    kind = geometry(robot)
    if kind is None:
        raise ValueError(
            f"robot: {robot.name!r} has neither the Puma 560 nor the UR5 geometry "
            "(six revolute standard-DH joints with their twists and zero lengths); "
            "use trajdyn.ik"
        )
    Tt, single = check_poses(target)
    N, n = len(Tt), robot.n
    tool_T = _check_tool(tool)
    tol = _checks.positive(tol, "tol")
    ref = _reference(q0, N, n)
    T0 = _to_chain(robot, Tt, tool_T)
    solve = _puma if kind == "puma" else _ur
    theta = solve(robot, T0, ref)  # (N, 8, 6) DH joint angles
    const = np.array([x.theta + x.offset for x in robot.links])
    q = theta - const
    q = (q + np.pi) % (2 * np.pi) - np.pi
    ref8 = np.repeat(ref[:, None], 8, axis=1).reshape(-1, n)
    q = _nearest_turns(robot, q.reshape(-1, n), ref8)
    lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
    inside = ((q >= lo) & (q <= hi)).all(axis=1)
    dp, dr = residuals(robot, q, np.repeat(Tt, 8, axis=0), tool_T)
    ok = inside & (dp <= tol) & (dr <= tol)
    shape = (N, 8)
    out = IKBranches(q.reshape(N, 8, n), ok.reshape(shape), dp.reshape(shape), dr.reshape(shape))
    if single:
        return IKBranches(out.q[0], out.ok[0], out.position_error[0], out.orientation_error[0])
    return out


def ik_closed_form(
    robot: Robot,
    target: Any,
    *,
    shoulder: str | None = None,
    elbow: str | None = None,
    wrist: str | None = None,
    q0: Any = None,
    tool: Any = None,
    tol: float = 1e-6,
    strict: bool = False,
) -> IKResult:
    """One closed-form solution of a Puma 560 or UR5 geometry, as an ``IKResult``.

    ``shoulder`` ("right"/"left"), ``elbow`` ("up"/"down"), ``wrist``
    ("noflip"/"flip"): the branch (module docstring); a label left ``None``
    is free. Of the ``ok`` branches that match, the one nearest ``q0``
    (Euclidean, joint space) when it is given, else the first in
    ``BRANCHES`` order. No match: ``ok=False`` with the residuals of the
    nearest-reaching matching branch; with ``strict=True`` ``IKError``.
    """
    for value, name, labels in (
        (shoulder, "shoulder", _SHOULDER),
        (elbow, "elbow", _ELBOW),
        (wrist, "wrist", _WRIST),
    ):
        if value is not None and value not in labels:
            raise ValueError(f"{name}: expected one of {tuple(labels)} or None, got {value!r}")
    sol = ik_branches(robot, target, q0=q0, tool=tool, tol=tol)
    single = sol.q.ndim == 2
    q, ok = (sol.q[None], sol.ok[None]) if single else (sol.q, sol.ok)
    dp = np.atleast_2d(sol.position_error)
    dr = np.atleast_2d(sol.orientation_error)
    N, n = q.shape[0], robot.n
    match = np.array(
        [
            (shoulder in (None, s)) and (elbow in (None, e)) and (wrist in (None, w))
            for s, e, w in BRANCHES
        ]
    )
    if q0 is None:
        cost = np.broadcast_to(np.arange(8.0), (N, 8))
    else:
        ref = _reference(q0, N, n)
        cost = np.linalg.norm(q - ref[:, None], axis=2)
    miss = dp + dr
    key = np.where(ok & match, cost, np.inf)
    pick = np.argmin(key, axis=1)
    found = np.isfinite(key[np.arange(N), pick])
    fallback = np.argmin(np.where(match, miss, np.inf), axis=1)
    pick = np.where(found, pick, fallback)
    rows = np.arange(N)
    qs, dps, drs = q[rows, pick], dp[rows, pick], dr[rows, pick]
    if strict and not found.all():
        k = int(np.argmin(found))
        where = "target" if single else f"target[{k}]"
        raise IKError(
            f"{where}: no matching closed-form branch reaches it inside the limits: "
            f"position residual {dps[k]:.3g} m, orientation residual {drs[k]:.3g} rad "
            f"(tol {tol:g})"
        )
    zeros = np.zeros(N, np.int64)
    if single:
        return IKResult(qs[0], bool(found[0]), float(dps[0]), float(drs[0]), 0, 1)
    return IKResult(qs, found, dps, drs, zeros, zeros + 1)


def _reference(q0: Any, N: int, n: int) -> np.ndarray:
    if q0 is None:
        return np.zeros((N, n))
    ref = _checks.finite_array(q0, "q0")
    if ref.shape == (n,):
        return np.broadcast_to(ref, (N, n))
    if ref.shape != (N, n):
        raise ValueError(f"q0: expected shape ({n},) or ({N}, {n}), got {ref.shape}")
    return ref


def _to_chain(robot: Robot, Tt: np.ndarray, tool: np.ndarray | None) -> np.ndarray:
    """Targets as the pose of DH frame 6 in frame 0: base^-1 T tool^-1 robot.tool^-1."""
    inv_tool = np.linalg.inv(np.asarray(robot.tool) if tool is None else robot.tool @ tool)
    return np.linalg.inv(np.asarray(robot.base)) @ Tt @ inv_tool


def _dh(robot: Robot, i: int, theta: np.ndarray) -> np.ndarray:
    """Link transforms A_i (..., 4, 4) at DH joint angles ``theta`` (...), less the constants."""
    link = robot.links[i]
    A, B = link_ab(link)
    q = theta - (link.theta + link.offset)
    c, s = np.cos(q), np.sin(q)
    Rz = np.zeros((*q.shape, 4, 4))
    Rz[..., 0, 0], Rz[..., 0, 1], Rz[..., 1, 0], Rz[..., 1, 1] = c, -s, s, c
    Rz[..., 2, 2] = Rz[..., 3, 3] = 1.0
    return A @ Rz @ B


def _planar(x: np.ndarray, y: np.ndarray, l1: float, l2: float, up: np.ndarray):
    """Two-link arm reaching (x, y): (angle of link 1, relative angle of link 2).

    ``up`` (+1/-1): the elbow above/below the line from the origin to (x, y)
    (for x >= 0; mirrored for x < 0), i.e. ``sign(l1 l2 sin(b)) = -up sign(x)``.
    Beyond reach the cosine is clipped (the nearest stretched pose; ``ok`` is
    decided by ``fkine`` afterwards).
    """
    cb = np.clip((x * x + y * y - l1 * l1 - l2 * l2) / (2 * l1 * l2), -1.0, 1.0)
    sx = np.where(x >= 0, 1.0, -1.0)
    sb = -up * sx * np.sign(l1 * l2) * np.sqrt(1.0 - cb * cb)
    b = np.arctan2(sb, cb)
    a = np.arctan2(y, x) - np.arctan2(l2 * sb, l1 + l2 * cb)
    return a, b


def _grid(N: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The (N, 8) shoulder, elbow, wrist signs of ``BRANCHES``."""
    signs = np.array([(_SHOULDER[s], _ELBOW[e], _WRIST[w]) for s, e, w in BRANCHES])  # (8, 3)
    return tuple(np.broadcast_to(signs[:, k], (N, 8)) for k in range(3))  # type: ignore[return-value]


def _puma(robot: Robot, T: np.ndarray, ref: np.ndarray) -> np.ndarray:
    N = len(T)
    L = robot.links
    d1, a2, a3, d3, d4, d6 = L[0].d, L[1].a, L[2].a, L[2].d, L[3].d, L[5].d
    sh, el, wr = _grid(N)
    p = T[:, :3, 3] - d6 * T[:, :3, 2]
    px, py, pz = (np.broadcast_to(p[:, k, None], (N, 8)) for k in range(3))
    r = sh * np.sqrt(np.maximum(px * px + py * py - d3 * d3, 0.0))
    q1 = np.arctan2(py, px) - np.arctan2(-d3, r)
    Lw, phi = np.hypot(a3, d4), np.arctan2(d4, a3)
    q2, b = _planar(r, pz - d1, a2, Lw, el)
    q3 = b - phi
    theta = np.zeros((N, 8, 6))
    theta[..., 0], theta[..., 1], theta[..., 2] = q1, q2, q3
    T03 = _dh(robot, 0, q1) @ _dh(robot, 1, q2) @ _dh(robot, 2, q3)
    M = T03[..., :3, :3].swapaxes(-1, -2) @ T[:, None, :3, :3]  # R_3^T R_6
    # M = Rz(q4) Ry(beta) Rz(q6), beta = -q5: third column (c4 sb, s4 sb, cb)
    sb = -wr * np.hypot(M[..., 0, 2], M[..., 1, 2])  # noflip: sin q5 >= 0
    beta = np.arctan2(sb, M[..., 2, 2])
    singular = np.abs(sb) < 1e-12
    sg = np.where(singular, 1.0, np.sign(sb))
    q4 = np.where(singular, ref[:, None, 3], np.arctan2(M[..., 1, 2] * sg, M[..., 0, 2] * sg))
    # Rz(q6) = Ry(-beta) Rz(-q4) M
    c4, s4 = np.cos(q4), np.sin(q4)
    K0 = c4 * M[..., 0, 0] + s4 * M[..., 1, 0]
    K1 = -s4 * M[..., 0, 0] + c4 * M[..., 1, 0]
    q6 = np.arctan2(K1, np.cos(beta) * K0 - np.sin(beta) * M[..., 2, 0])
    theta[..., 3], theta[..., 4], theta[..., 5] = q4, -beta, q6
    return theta


def _ur(robot: Robot, T: np.ndarray, ref: np.ndarray) -> np.ndarray:
    N = len(T)
    L = robot.links
    a2, a3, d4, d6 = L[1].a, L[2].a, L[3].d, L[5].d
    sh, el, wr = _grid(N)
    p6 = T[:, :3, 3]
    p5 = p6 - d6 * T[:, :3, 2]
    rho = np.hypot(p5[:, 0], p5[:, 1])
    psi = np.arctan2(p5[:, 1], p5[:, 0])
    asn = np.arcsin(np.clip(d4 / np.maximum(rho, 1e-300), -1.0, 1.0))
    q1 = np.where(sh > 0, psi[:, None] + asn[:, None], psi[:, None] + np.pi - asn[:, None])
    s1, c1 = np.sin(q1), np.cos(q1)
    c5 = np.clip((p6[:, None, 0] * s1 - p6[:, None, 1] * c1 - d4) / d6, -1.0, 1.0)
    q5 = wr * np.arccos(c5)
    s5 = np.sin(q5)
    # u = R6^T z1, z1 = (s1, -c1, 0)
    R = T[:, None, :3, :3]
    ux = R[..., 0, 0] * s1 - R[..., 1, 0] * c1
    uy = R[..., 0, 1] * s1 - R[..., 1, 1] * c1
    singular = np.abs(s5) < 1e-12
    sg = np.where(singular, 1.0, np.sign(s5))
    q6 = np.where(singular, ref[:, None, 5], np.arctan2(-uy * sg, ux * sg))
    T14 = (
        np.linalg.inv(_dh(robot, 0, q1))
        @ T[:, None]
        @ np.linalg.inv(_dh(robot, 4, q5) @ _dh(robot, 5, q6))
    )
    q2, q3 = _planar(T14[..., 0, 3], T14[..., 1, 3], a2, a3, el)
    q234 = np.arctan2(T14[..., 1, 0], T14[..., 0, 0])
    theta = np.stack((q1, q2, q3, q234 - q2 - q3, q5, q6), axis=-1)
    return theta
