"""Inverse kinematics: the joint positions that put the tool at a pose, batched.

``ik(robot, target)`` solves ``fkine(q) @ tool = target`` numerically for any
serial arm by damped least squares (Levenberg-Marquardt), the method of the
Robotics Toolbox's ``ik_LM`` family and of TRAC-IK's KDL half:

- error ``e = (p* - p, log(R* R^T))`` (6,), world frame, so that the geometric
  Jacobian ``J`` (``trajdyn.jacobian``, world frame, linear rows first) is its
  derivative to first order; ``E = e^T e / 2``;
- step ``(J^T J + lambda I) dq = J^T e`` with ``lambda = 0.1 E + 1e-9``: the
  error-scaled damping of Chan & Lawrence and of Sugihara ("Solvability-
  unconcerned inverse kinematics by the Levenberg-Marquardt method", IEEE
  T-RO 27(5), 2011), Gauss-Newton's quadratic convergence near a solution, a
  short gradient-like step far from one and a bounded step at singular
  configurations; with the factor 0.1 (``ik_LM``'s Chan default is 1) a
  solve on FK-sampled targets takes 18 steps on the Puma 560 against 28, and
  37 on the Panda against 57, at the same success rate;
- joint limits: the iterate moves freely (revolute joints without limits
  wrapped into [-pi, pi)); a converged solution is turned by whole turns into
  the limits where it can be, and a search whose solution stays outside them
  restarts (clipping every iterate stalls against the Panda's tight limits and
  costs twice the steps), so every answer is inside the limits; a search whose
  iterate lies more than 0.5 (rad, m) outside a joint's limits restarts at
  once (from a random start on the Panda, most searches that end outside the
  limits leave them at the first step); a target that is not reached returns
  the best iterate clipped into them;
- a search stops when both residuals are within tolerance (``ok``), after
  ``iterations`` steps or when a step no longer moves ``q``;
- starts: ``q0`` when given, then the ``library`` configurations (uniform
  inside the limits) whose tool poses lie nearest the target, the nearest 8 in
  turn (distance: ``|dp|^2 + w^2 |R* - R|_F^2``, ``w`` 0.3 times the RMS spread
  of the library's tool points), then uniform random configurations inside
  the limits (TRAC-IK's and ``ik_LM``'s remedy for local minima), at most
  ``searches`` in all. The library and the random configurations are drawn
  once per ``seed``, the same for every target. On FK-sampled Panda targets
  the nearest of 256 converges inside the limits about twice as often as a
  random start, and the solve takes a third of the steps.

The first search starts at ``q0`` when given: a target near ``fkine(q0)``
converges to the solution on ``q0``'s branch, and a revolute joint whose range
spans more than a turn is moved by whole turns to lie nearest ``q0`` (the tool
does not see it). Where a C compiler works, the loop runs compiled per robot
(``trajdyn._ik_compiled``, around CasADi's C of the same ``fkine`` and
``jacobian`` expressions), a batch split in chunks over ``threads`` threads (the
loop releases the GIL; each target is solved alone, so the answers do not
depend on the split); otherwise the NumPy loop solves a batch together,
each step evaluating ``trajdyn.fkine`` and ``trajdyn.jacobian`` on the (N, n)
batch of the targets still searching and solving their damped normal
equations at once. Both take the same steps from the same starts.

Closed forms for the Puma 560 and UR5 geometries, every branch:
``trajdyn.ik_closed_form`` and ``trajdyn.ik_branches`` (``trajdyn.ik_closed_forms``).
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from trajdyn import _checks, _ik_compiled
from trajdyn.kinematics import fkine, jacobian
from trajdyn.robot import Robot

_TWO_PI = 2.0 * np.pi
_K = 0.1
_LAM_MIN = 1e-9
_LEAVE = 0.5  # rad (m): an iterate this far outside a joint's limits restarts
_NEAREST = 8  # library entries tried first
_W_ROT = 0.3  # the rotation's weight in the library distance, times the arm's size
_MIN_CHUNK = 32  # targets per thread below which a batch is not split


class IKError(ValueError):
    """A single target that ``ik(..., strict=True)`` could not reach within tolerance."""


@dataclass(frozen=True)
class IKResult:
    """Joint positions and how well they reach the target(s).

    ``q``: (n,) or (N, n) joint positions (rad, m), inside the joint limits;
    ``ok``: bool or (N,), both residuals within tolerance (position only with
    ``position_only``); ``position_error``: float or (N,), the distance of the
    tool point from the target's (m); ``orientation_error``: float or (N,), the
    angle of the rotation from the tool's orientation to the target's (rad);
    ``iterations``: int or (N,) damped least-squares steps over all searches;
    ``searches``: int or (N,) searches started (restarts + 1).
    """

    q: np.ndarray
    ok: Any
    position_error: Any
    orientation_error: Any
    iterations: Any
    searches: Any


def check_poses(value: Any, name: str = "target") -> tuple[np.ndarray, bool]:
    """``value`` as an (N, 4, 4) array of rigid transforms and whether it was one (4, 4).

    Raises ``ValueError`` naming ``name`` for a wrong shape, NaN, a last row
    other than (0, 0, 0, 1) or a rotation block that is not orthonormal with
    determinant +1 (to 1e-6).
    """
    if type(value) is np.ndarray and value.shape == (4, 4) and value.dtype == np.float64:
        return _check_one(value, name), True
    T = _checks.finite_array(value, name)
    if T.shape == (4, 4):
        return _check_one(T, name), True
    if T.ndim != 3 or T.shape[1:] != (4, 4) or T.shape[0] == 0:
        raise ValueError(f"{name}: expected shape (4, 4) or (N, 4, 4), got {T.shape}")
    bottom = np.abs(T[:, 3] - (0.0, 0.0, 0.0, 1.0)).max(axis=1)
    R = T[:, :3, :3]
    gram = np.abs(R @ R.transpose(0, 2, 1) - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    _pose_errors(name, bottom, gram, det, False)
    return np.ascontiguousarray(T), False


def _check_one(T: np.ndarray, name: str) -> np.ndarray:
    """One (4, 4) float64 pose, checked in Python floats (cheaper than NumPy calls): (1, 4, 4)."""
    a = T.ravel().tolist()
    if not math.isfinite(sum(a)):  # NaN and +-inf survive the sum
        raise ValueError(f"{name}: contains NaN or infinite values")
    r00, r01, r02, _, r10, r11, r12, _, r20, r21, r22, _, b0, b1, b2, b3 = a
    bottom = abs(b0) + abs(b1) + abs(b2) + abs(b3 - 1.0)
    gram = max(
        abs(r00 * r00 + r01 * r01 + r02 * r02 - 1.0),
        abs(r10 * r10 + r11 * r11 + r12 * r12 - 1.0),
        abs(r20 * r20 + r21 * r21 + r22 * r22 - 1.0),
        abs(r00 * r10 + r01 * r11 + r02 * r12),
        abs(r00 * r20 + r01 * r21 + r02 * r22),
        abs(r10 * r20 + r11 * r21 + r12 * r22),
    )
    det = (
        r00 * (r11 * r22 - r12 * r21)
        - r01 * (r10 * r22 - r12 * r20)
        + r02 * (r10 * r21 - r11 * r20)
    )
    if bottom > 1e-9 or gram > 1e-6 or det < 0:
        _pose_errors(name, np.array([bottom]), np.array([gram]), np.array([det]), True)
    return np.ascontiguousarray(T.reshape(1, 4, 4))


def _pose_errors(
    name: str, bottom: np.ndarray, gram: np.ndarray, det: np.ndarray, single: bool
) -> None:
    for bad, what in (
        (bottom > 1e-9, "last row is not (0, 0, 0, 1)"),
        (gram > 1e-6, "rotation block is not orthonormal (R R^T != I to 1e-6)"),
        (det < 0, "rotation block has determinant -1 (a reflection)"),
    ):
        if bad.any():
            k = int(np.argmax(bad))
            where = name if single else f"{name}[{k}]"
            raise ValueError(f"{where}: {what}")


def _check_tool(tool: Any) -> np.ndarray | None:
    if tool is None:
        return None
    T, single = check_poses(tool, "tool")
    if not single:
        raise ValueError(f"tool: expected shape (4, 4), got {T.shape}")
    return T[0]


def rotation_error(R_target: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``log(R_target R^T)`` as rotation vectors (N, 3), world frame; norm = angle (rad).

    Uses the skew part away from a half turn and the symmetric part near it,
    where ``sin(angle)`` no longer fixes the axis.
    """
    E = R_target @ R.transpose(0, 2, 1)
    skew = (E[:, 2, 1] - E[:, 1, 2], E[:, 0, 2] - E[:, 2, 0], E[:, 1, 0] - E[:, 0, 1])
    v = 0.5 * np.stack(skew, 1)
    s = np.linalg.norm(v, axis=1)
    c = 0.5 * (E[:, 0, 0] + E[:, 1, 1] + E[:, 2, 2] - 1.0)
    angle = np.arctan2(s, c)
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(s > 1e-12, angle / s, 1.0)  # angle / sin(angle) -> 1 at 0
    out = v * scale[:, None]
    near_pi = c < -0.99
    if near_pi.any():
        # R = I + sin(a) K + (1 - cos(a)) K^2: (R + R^T)/2 - cos(a) I = (1 - cos(a)) u u^T
        Ek = E[near_pi]
        ck = c[near_pi]
        S = 0.5 * (Ek + Ek.transpose(0, 2, 1)) - ck[:, None, None] * np.eye(3)
        col = np.argmax(np.einsum("kii->ki", S), axis=1)
        u = S[np.arange(len(col)), :, col]
        u /= np.linalg.norm(u, axis=1)[:, None]
        sign = np.sign(np.einsum("ki,ki->k", u, v[near_pi]))
        sign[sign == 0] = 1.0
        out[near_pi] = u * (sign * angle[near_pi])[:, None]
    return out


@functools.lru_cache(maxsize=64)
def _limits(robot: Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(lo, hi) to clip into, (lo, hi) to sample from, per joint (n,)."""
    qlim = robot.qlim
    revolute = np.array([link.revolute for link in robot.links])
    lo, hi = qlim[:, 0].copy(), qlim[:, 1].copy()
    slo = np.where(np.isfinite(lo), lo, np.where(revolute, -np.pi, -1.0))
    shi = np.where(np.isfinite(hi), hi, np.where(revolute, np.pi, 1.0))
    return lo, hi, slo, shi


def _wrap_free(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Revolute joints without limits into [-pi, pi); others untouched."""
    qlim = robot.qlim
    free = np.array([link.revolute for link in robot.links]) & ~np.isfinite(qlim).any(axis=1)
    if free.any():
        q[:, free] = (q[:, free] + np.pi) % _TWO_PI - np.pi
    return q


def _nearest_turns(robot: Robot, q: np.ndarray, q0: np.ndarray) -> np.ndarray:
    """Each revolute joint moved by whole turns to lie nearest ``q0`` inside its limits."""
    lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
    revolute = np.array([link.revolute for link in robot.links])
    k = np.round((q0 - q) / _TWO_PI)
    cand = q + k * _TWO_PI
    # step back towards q by a turn while outside the limits (at most one turn needed
    # when q itself is inside)
    over = cand > hi
    cand = np.where(over, cand - _TWO_PI, cand)
    under = cand < lo
    cand = np.where(under, cand + _TWO_PI, cand)
    inside = (cand >= lo) & (cand <= hi)
    return np.where(revolute & inside, cand, q)


def _into_limits(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Revolute joints moved by whole turns into their limits where that is possible."""
    lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
    revolute = np.array([link.revolute for link in robot.links])
    lo_f = np.where(np.isfinite(lo), lo, -np.pi)
    k = np.ceil((lo_f - q) / _TWO_PI)  # the smallest shift landing at or above lo
    cand = q + k * _TWO_PI
    ok = cand <= hi
    return np.where(revolute & ok & ((q < lo) | (q > hi)), cand, q)


def residuals(
    robot: Robot, q: np.ndarray, target: np.ndarray, tool: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Position (m) and orientation (rad) errors (N,) of ``fkine(q) @ tool`` against (N, 4, 4)."""
    T = fkine(robot, q)
    if T.ndim == 2:
        T = T[None]
    if tool is not None:
        T = T @ tool
    dp = np.linalg.norm(target[:, :3, 3] - T[:, :3, 3], axis=1)
    dr = np.linalg.norm(rotation_error(target[:, :3, :3], T[:, :3, :3]), axis=1)
    return dp, dr


def ik(
    robot: Robot,
    target: Any,
    *,
    q0: Any = None,
    tool: Any = None,
    position_only: bool = False,
    strict: bool = False,
    tol: float = 1e-6,
    tol_orientation: float | None = None,
    iterations: int = 15,
    searches: int = 300,
    library: int = 256,
    seed: int | np.random.Generator | None = 0,
    threads: int | None = None,
    compiled: bool = True,
) -> IKResult:
    """Joint positions putting the tool at ``target``: (4, 4) or a batch (N, 4, 4).

    ``q0``: (n,) or (N, n) start of the first search (clipped into the
    limits); the solution is then the one reached from ``q0`` (its branch)
    with revolute joints at the turn nearest ``q0``. ``tool``: (4, 4) offset
    after the robot's tool (the pose solved for is ``fkine(q) @ tool``).
    ``position_only``: match the tool point only. ``tol``: position tolerance
    (m); ``tol_orientation``: orientation tolerance (rad), default ``tol``.
    ``iterations``: steps per search; ``searches``: searches in all;
    ``library``: configurations whose tool poses are compared with each
    target, the searches (after ``q0``'s) starting at the nearest 8 of them,
    then at random configurations (0: at random ones only; a larger library
    starts nearer but costs ~5 ns per entry and target); ``seed``: of the
    library and the random configurations (one set for the batch, so a
    target's answer does not depend on the others); ``threads``: threads the
    compiled loop splits a batch over (default: the CPUs this process may run
    on; the answers do not depend on it); ``compiled=False``: the NumPy loop
    even where the compiled one is available.

    Returns an ``IKResult`` (shapes follow ``target``). A target that is not
    reached is ``ok=False`` with its residuals said; with ``strict=True`` any
    such target raises ``IKError`` (a ``ValueError``) naming the residuals.
    """
    tol_p = _checks.positive(tol, "tol")
    tol_r = (
        tol_p if tol_orientation is None else _checks.positive(tol_orientation, "tol_orientation")
    )
    it_max = _count(iterations, "iterations")
    s_max = _count(searches, "searches")
    K = _count(library, "library", zero=True)
    n_threads = _threads(threads)
    if compiled and q0 is None and tool is None and type(target) is np.ndarray:
        # one target from the restarts alone: the C module checks it (or declines)
        fast = _ik_compiled.module(robot)
        if fast is not None and isinstance(seed, int) and not isinstance(seed, bool):
            lib_q, lib_F, wr = _library(robot, seed, K, None, position_only)
            out = fast.solve1(
                target, lib_q, lib_F, min(_NEAREST, K), wr, _configs(robot, seed, s_max),
                position_only, tol_p, tol_r, _K, _LAM_MIN, _LEAVE, it_max, s_max,
            )  # fmt: skip
            if out is not None:
                if strict and not out[1]:
                    _raise(True, 0, out[5], out[2], out[3], tol_p, tol_r, position_only)
                return IKResult(*out)
    Tt, single = check_poses(target)
    N, n = len(Tt), robot.n
    tool_T = _check_tool(tool)
    lo, hi, slo, shi = _limits(robot)
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        configs = _configs(robot, int(seed), s_max)
        lib_q, lib_F, wr = _library(robot, int(seed), K, tool_T, position_only)
    else:
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        configs = rng.uniform(slo, shi, (s_max, n))
        lib_q = rng.uniform(slo, shi, (K, n))
        lib_F, wr = _features(robot, lib_q, tool_T, position_only)
    if q0 is None:
        start, q0_arr = None, None
    else:
        q0_arr = _checks.finite_array(q0, "q0")
        if q0_arr.shape == (n,):
            q0_arr = np.broadcast_to(q0_arr, (N, n))
        elif q0_arr.shape != (N, n):
            raise ValueError(f"q0: expected shape ({n},) or ({N}, {n}), got {q0_arr.shape}")
        start = _wrap_free(robot, np.clip(q0_arr, lo, hi))
    lib = (lib_q, lib_F, min(_NEAREST, K), wr)
    fast = _ik_compiled.module(robot) if compiled else None
    if fast is not None:
        q = np.empty((N, n))
        stats = np.empty((N, 5))
        opts = (tool_T, position_only, tol_p, tol_r, _K, _LAM_MIN, _LEAVE, it_max, s_max)

        def part(a: int, b: int) -> None:
            st = None if start is None else start[a:b]
            fast.solve(Tt[a:b], st, *lib, configs, *opts, q[a:b], stats[a:b])

        _split(part, N, n_threads)
        if single and q0 is None and not strict:  # the common single call, in Python floats
            ok1, dp1, dr1, it1, s1 = stats[0].tolist()
            return IKResult(q[0], ok1 > 0, dp1, dr1, int(it1), int(s1))
        dp, dr = stats[:, 1], stats[:, 2]
        ok = stats[:, 0] > 0
        its, nsearch = stats[:, 3].astype(np.int64), stats[:, 4].astype(np.int64)
    else:
        args = (tool_T, position_only, tol_p, tol_r, it_max, s_max)
        q, ok, dp, dr, its, nsearch = _solve(robot, Tt, start, lib, configs, *args)
    if q0_arr is not None:
        q = _nearest_turns(robot, q, q0_arr)
    if strict and not ok.all():
        k = int(np.argmin(ok))
        _raise(single, k, nsearch[k], dp[k], dr[k], tol_p, tol_r, position_only)
    if single:
        return IKResult(q[0], bool(ok[0]), float(dp[0]), float(dr[0]), int(its[0]), int(nsearch[0]))
    return IKResult(q, ok, dp, dr, its, nsearch)


def _threads(threads: int | None) -> int:
    if threads is None:
        try:
            return max(1, len(os.sched_getaffinity(0)))
        except AttributeError:  # no affinity call on this platform
            return os.cpu_count() or 1
    return _count(threads, "threads")


def _split(part: Callable[[int, int], None], N: int, threads: int) -> None:
    """``part(a, b)`` over [0, N) in chunks, on up to ``threads`` threads (the compiled loop
    releases the GIL). Each target is solved alone, so the split does not change a result."""
    threads = min(threads, N // _MIN_CHUNK)
    if threads <= 1:
        part(0, N)
        return
    # chunks a few times smaller than a thread's share: a target's cost varies with its
    # restarts, and the threads take the next chunk as they finish
    size = max(_MIN_CHUNK, -(-N // (8 * threads)))
    with ThreadPoolExecutor(threads) as pool:
        for _ in pool.map(lambda a: part(a, min(N, a + size)), range(0, N, size)):
            pass


def _raise(
    single: bool,
    k: int,
    searches: int,
    dp: float,
    dr: float,
    tol_p: float,
    tol_r: float,
    position_only: bool,
) -> None:
    where = "target" if single else f"target[{k}]"
    raise IKError(
        f"{where}: not reached within tolerance after {int(searches)} searches: "
        f"position residual {dp:.3g} m (tol {tol_p:g}), orientation residual "
        f"{dr:.3g} rad (tol {tol_r:g}{', not required' if position_only else ''})"
    )


@functools.lru_cache(maxsize=64)
def _configs(robot: Robot, seed: int, searches: int) -> np.ndarray:
    """The random start configurations, uniform inside the limits (read-only)."""
    _, _, slo, shi = _limits(robot)
    out = np.random.default_rng(seed).uniform(slo, shi, (searches, robot.n))
    out.flags.writeable = False
    return out


@functools.lru_cache(maxsize=64)
def _library_q(robot: Robot, seed: int, size: int) -> np.ndarray:
    """The library's configurations (size, n), uniform inside the limits (read-only)."""
    _, _, slo, shi = _limits(robot)
    q = np.random.default_rng((seed, 1)).uniform(slo, shi, (size, robot.n))
    q.flags.writeable = False
    return q


@functools.lru_cache(maxsize=64)
def _library_plain(
    robot: Robot, seed: int, size: int, position_only: bool
) -> tuple[np.ndarray, np.ndarray, float]:
    """The library without an extra tool, cached (read-only)."""
    q = _library_q(robot, seed, size)
    F, wr = _features(robot, q, None, position_only)
    F.flags.writeable = False
    return q, F, wr


def _library(
    robot: Robot, seed: int, size: int, tool: np.ndarray | None, position_only: bool
) -> tuple[np.ndarray, np.ndarray, float]:
    """The library (configurations, features, rotation weight) for ``seed`` and ``tool``."""
    if tool is None:
        return _library_plain(robot, seed, size, position_only)
    q = _library_q(robot, seed, size)
    return (q, *_features(robot, q, tool, position_only))


def _features(
    robot: Robot, q: np.ndarray, tool: np.ndarray | None, position_only: bool
) -> tuple[np.ndarray, float]:
    """Tool poses of ``q`` (K, n) as (13, K) features, one a row, and the rotation weight.

    An entry's feature is its tool position (m), ``wr`` times its rotation matrix
    (row-major) and the squared norm of those 12; the squared distance of two
    features weighs an orientation difference of angle a as ``wr^2 * 4 (1 - cos a)``.
    ``wr`` is ``_W_ROT`` times the RMS distance of the library's tool points from
    their mean (the arm's size), 0 with ``position_only``.
    """
    K = len(q)
    F = np.zeros((13, K))
    if K == 0:
        return F, 0.0
    T = fkine(robot, q).reshape(K, 4, 4)
    if tool is not None:
        T = T @ tool
    p = T[:, :3, 3]
    size = float(np.sqrt(((p - p.mean(axis=0)) ** 2).sum(axis=1).mean()))
    wr = 0.0 if position_only else _W_ROT * size
    F[:3] = p.T
    F[3:12] = wr * T[:, :3, :3].reshape(K, 9).T
    F[12] = (F[:12] ** 2).sum(axis=0)
    return F, wr


def _nearest(lib_F: np.ndarray, M: int, wr: float, Tt: np.ndarray) -> np.ndarray:
    """(N, M) indices of the library entries nearest each target, nearest first (ties to
    the lower index), as ``trajdyn._ik_compiled``'s ``td_nearest``."""
    N, K = len(Tt), lib_F.shape[1]
    if M == 0:
        return np.zeros((N, 0), np.int64)
    f = np.concatenate((Tt[:, :3, 3], wr * Tt[:, :3, :3].reshape(N, 9)), axis=1)
    out = np.empty((N, M), np.int64)
    for a in range(0, N, 256):
        d = lib_F[12] - 2.0 * (f[a : a + 256] @ lib_F[:12])  # |f - F|^2 - |f|^2
        part = np.argpartition(d, M - 1, axis=1)[:, :M] if M < K else np.argsort(d, axis=1)
        dk = np.take_along_axis(d, part, axis=1)
        order = np.lexsort((part, dk), axis=1)
        out[a : a + 256] = np.take_along_axis(part, order, axis=1)
    return out


def _count(value: Any, name: str, zero: bool = False) -> int:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, np.integer))
        or value < (0 if zero else 1)
    ):
        kind = "a non-negative" if zero else "a positive"
        raise ValueError(f"{name}: expected {kind} integer, got {value!r}")
    return int(value)


def _solve(
    robot: Robot,
    Tt: np.ndarray,
    start: np.ndarray | None,
    lib: tuple[np.ndarray, np.ndarray, int, float],
    configs: np.ndarray,
    tool: np.ndarray | None,
    position_only: bool,
    tol_p: float,
    tol_r: float,
    it_max: int,
    s_max: int,
) -> tuple[np.ndarray, ...]:
    """Batched damped least squares with restarts (module docstring), NumPy.

    Search s of target k starts at ``start[k]`` (s = 0, when given), then at the
    ``M`` library entries nearest the target, then at ``configs[0]``,
    ``configs[1]``, ...; ``trajdyn._ik_compiled`` runs the same loop in C.
    """
    lib_q, lib_F, M, wr = lib
    N, n = len(Tt), robot.n
    own = 0 if start is None else 1
    order = _nearest(lib_F, M, wr, Tt) if s_max > own else np.zeros((N, 0), np.int64)

    def start_of(k: np.ndarray, s: np.ndarray) -> np.ndarray:
        out = np.empty((len(k), n))
        mine, near = s < own, (s >= own) & (s < own + M)
        far = ~mine & ~near
        if mine.any():
            out[mine] = start[k[mine]]  # type: ignore[index]
        out[near] = lib_q[order[k[near], s[near] - own]]
        out[far] = configs[s[far] - own - M]
        return out

    lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
    q = start_of(np.arange(N), np.zeros(N, np.int64))
    ok = np.zeros(N, bool)
    dp = np.full(N, np.inf)
    dr = np.full(N, np.inf)
    its = np.zeros(N, np.int64)
    nsearch = np.ones(N, np.int64)
    step = np.zeros(N, np.int64)  # steps in the current search
    best = q.copy()
    best_E = np.full(N, np.inf)
    pt, Rt = Tt[:, :3, 3], Tt[:, :3, :3]
    active = np.arange(N)
    eye = np.eye(n)
    m = 3 if position_only else 6
    while active.size:
        ep, er, J = _errors(robot, q[active], pt[active], Rt[active], tool)
        dpa = np.linalg.norm(ep, axis=1)
        dra = np.linalg.norm(er, axis=1)
        e = np.concatenate((ep, er), axis=1)[:, :m]
        E = 0.5 * np.einsum("ki,ki->k", e, e)
        done = dpa <= tol_p
        if not position_only:
            done &= dra <= tol_r
        restart = np.zeros(active.size, bool)
        if done.any():
            di = active[done]
            qs = _into_limits(robot, q[di])
            inside = ((qs >= lo) & (qs <= hi)).all(axis=1)
            q[di[inside]] = qs[inside]
            dp[di[inside]], dr[di[inside]] = dpa[done][inside], dra[done][inside]
            ok[di[inside]] = True
            restart[np.flatnonzero(done)[~inside]] = True
            done[np.flatnonzero(done)[~inside]] = False
        better = ~done & ~restart & (E < best_E[active])
        best[active[better]] = q[active[better]]
        best_E[active[better]] = E[better]
        restart |= ~done & (step[active] >= it_max)
        go = ~done & ~restart
        idx = active[go]
        left = np.zeros(0, np.int64)
        if idx.size:
            Jm = J[go, :m]
            Jt = Jm.transpose(0, 2, 1)
            A = Jt @ Jm + (_K * E[go] + _LAM_MIN)[:, None, None] * eye
            g = np.einsum("kij,kj->ki", Jt, e[go])
            qn = _wrap_free(robot, q[idx] + np.linalg.solve(A, g[..., None])[..., 0])
            finite = np.isfinite(qn).all(axis=1)
            qn[~finite] = q[idx[~finite]]
            moved = np.where(finite, np.abs(qn - q[idx]).max(axis=1), 0.0)
            q[idx] = qn
            its[idx] += 1
            step[idx] += 1
            stuck = moved < 1e-12
            step[idx[stuck]] = it_max + 1
            # far outside the limits: it would converge there, restart at once
            out = _violation(robot, qn) > _LEAVE
            left, idx = idx[out], idx[~out]
        # restarts: the next search where one is left
        ri = np.concatenate((active[restart], left))
        redo = ri[nsearch[ri] < s_max]
        if redo.size:
            q[redo] = start_of(redo, nsearch[redo])
            nsearch[redo] += 1
            step[redo] = 0
        # targets whose step flagged them stuck restart on the next round's check
        active = np.concatenate((idx, redo))
        active.sort()
    fail = ~ok
    if fail.any():
        q[fail] = np.clip(best[fail], lo, hi)
        dp[fail], dr[fail] = residuals(robot, q[fail], Tt[fail], tool)
    return q, ok, dp, dr, its, nsearch


def _violation(robot: Robot, q: np.ndarray) -> np.ndarray:
    """(N,) the most (rad, m) by which a joint of ``q`` (N, n), turned by whole turns into
    its limits where it can be, lies outside them; <= 0 inside."""
    qs = _into_limits(robot, q)
    lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
    return np.maximum(lo - qs, qs - hi).max(axis=1)


def _errors(
    robot: Robot, q: np.ndarray, pt: np.ndarray, Rt: np.ndarray, tool: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position error (N, 3), rotation error (N, 3) and the tool point's Jacobian (N, 6, n)."""
    T = fkine(robot, q)
    J = jacobian(robot, q)
    if T.ndim == 2:
        T, J = T[None], J[None]
    p, R = T[:, :3, 3], T[:, :3, :3]
    if tool is not None:
        r = R @ tool[:3, 3]
        p = p + r
        J = J.copy()
        J[:, :3] += np.cross(J[:, 3:].transpose(0, 2, 1), r[:, None, :]).transpose(0, 2, 1)
        R = R @ tool[:3, :3]
    return pt - p, rotation_error(Rt, R), J
