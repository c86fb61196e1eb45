"""The optimal-control planner's verification: dense check, repair, and the last slow-down.

The NLP holds its limits at sample points (``planners.ocp_transcription``);
between them a torque, position or velocity can peak over its limit. The
returned trajectory is sampled densely on the exact model (Coulomb friction
with its true sign) piece by piece, one piece per interval, and

1. ``repair``: wherever an interval exceeds a limit (or comes within the
   margin of it), that interval's bounds are tightened by the excess: the
   torque samples' bounds by the factor the dense peak exceeded them by, the
   position limits at its nodes and midpoint by the overshoot, the velocity
   and acceleration bounds likewise; the caller re-solves warm-started. A
   limit crossed between nodes is the planner's to repair, never the user's
   infeasibility.
2. ``slow_down``: what is left after the repairs (usually nothing) is taken
   out by the smallest uniform time scale k >= 1 (t -> k t: velocities / k,
   accelerations / k^2, jerks / k^3, the dynamic torque / k^2, gravity and
   friction held), confirmed by ``verify``.

``verify`` is the one call that decides; it is ``planners.check`` today and
is kept in one small function so an exact verifier can replace it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import trajdyn
from planners.limits import Limits
from planners.ocp.phases import Tightening
from planners.trajectory import Trajectory
from planners.verification.exact import samples_per_piece
from planners.verification.report import CheckReport, check


def verify(robot: Any, traj: Trajectory, limits: Limits) -> CheckReport:
    """The dense verdict on ``traj`` (every given limit and the position limits)."""
    return check(robot, traj, limits)


def _dense(robot: Any, traj: Trajectory) -> tuple[np.ndarray, Any, np.ndarray]:
    """``check``'s samples, piece by piece: times (P, k), a Sample of (P, k, n) arrays, torques."""
    k = samples_per_piece(traj)
    t, smp = traj.piece_samples(k)
    tau = trajdyn.rne(robot, smp.q, smp.qd, smp.qdd)
    P = len(traj.pp.x) - 1
    shape = (P, k, traj.n)
    return t.reshape(P, k), type(smp)(*(a.reshape(shape) for a in smp)), tau.reshape(shape)


def interval_peaks(robot: Any, traj: Trajectory, limits: Limits) -> dict[str, np.ndarray]:
    """Per interval and joint, (K, n): the utilisation (peak / limit) of velocity,
    acceleration and torque, and the position overshoot beyond the limits (rad or m,
    negative inside)."""
    n = traj.n
    _, smp, tau = _dense(robot, traj)
    out: dict[str, np.ndarray] = {}
    for kind, v in (("velocity", smp.qd), ("acceleration", smp.qdd), ("torque", tau)):
        b = limits.bounds(kind, n)
        if b is not None:
            out[kind] = np.max(np.maximum(v / b[1], v / b[0]), axis=1)
    ql = np.asarray(robot.qlim, dtype=float)
    with np.errstate(invalid="ignore"):
        over = np.maximum(smp.q - ql[:, 1], ql[:, 0] - smp.q)
    out["position"] = np.nan_to_num(np.max(over, axis=1), nan=-np.inf)
    return out


# a dense peak above this utilisation is repaired (``check`` fails above 1 + 1e-6)
_EXCEEDED = 1.0 - 1e-7


def repair(tight: Tightening, peaks: dict[str, np.ndarray], margin: float) -> bool:
    """Tighten ``tight`` where ``peaks`` exceed a limit (utilisation above 1 - 1e-7, or
    a position beyond its limits), to 1 - ``margin`` of it there; returns whether
    anything was tightened."""
    L = tight.layout
    K, n, m = L.K, L.n, len(L.torque_thetas)
    # some headroom, so that the next solve does not land on the same peak again
    target = 1.0 - max(margin, 1e-4)
    changed = False
    tq = peaks.get("torque")
    if tq is not None:
        over = tq > _EXCEEDED
        if np.any(over):
            # twice the excess: the peak moves when the bounds move, and halving
            # it per re-solve would take many
            f = np.where(over, target / (2.0 * np.maximum(tq, 1e-12) - 1.0), 1.0)  # (K, n)
            # this interval's samples and, for order 3, the node it ends on
            t = tight.tau[: n * m * K].reshape(K, m, n)
            t *= f[:, None, :]
            if L.order == 3:
                tight.tau[n * m * K :] *= f[-1]
            changed = True
    pos = peaks["position"]
    if np.any(pos > 0):
        add = np.where(pos > 0, pos * 3.0 + 1e-5, 0.0)
        tight.q[:-1] += add
        tight.q[1:] += add
        tight.q_mid += add
        changed = True
    v = peaks.get("velocity")
    if v is not None and np.any(v > _EXCEEDED):
        f = np.where(v > _EXCEEDED, target / (2.0 * v - 1.0), 1.0)
        tight.qd[:-1] *= f
        tight.qd[1:] *= f
        tight.qd_mid *= f
        changed = True
    a = peaks.get("acceleration")
    if a is not None and np.any(a > _EXCEEDED):
        f = np.where(a > _EXCEEDED, target / (2.0 * a - 1.0), 1.0)
        if L.order == 3:
            tight.acc[:-1] *= f
            tight.acc[1:] *= f
        else:
            tight.acc *= f
        changed = True
    return changed


def slow_down(robot: Any, traj: Trajectory, limits: Limits) -> tuple[Trajectory, CheckReport]:
    """``traj`` slowed uniformly by the smallest factor that passes ``verify`` (1 if it
    passes already), and that verdict. Only for motions at rest at both ends."""
    rep = verify(robot, traj, limits)
    if rep.ok:
        return traj, rep
    k = _factor(robot, traj, limits)
    for _ in range(8):
        cand = traj.scaled(k)
        rep = verify(robot, cand, limits)
        if rep.ok:
            return cand, rep
        k *= 1.0 + 2e-4
    return cand, rep


def _factor(robot: Any, traj: Trajectory, limits: Limits, margin: float = 2e-5) -> float:
    n = traj.n
    _, smp, tau = _dense(robot, traj)
    target = 1.0 - margin
    k = 1.0
    for kind, v, power in (
        ("velocity", smp.qd, 1.0),
        ("acceleration", smp.qdd, 2.0),
        ("jerk", smp.jerk, 3.0),
    ):
        b = limits.bounds(kind, n)
        if b is not None:
            r = float(np.max(np.maximum(v / b[1], v / b[0])))
            k = max(k, (r / target) ** (1.0 / power))
    tb = limits.bounds("torque", n)
    if tb is not None:
        q, qd = smp.q.reshape(-1, n), smp.qd.reshape(-1, n)
        T = tau.reshape(-1, n)
        static = trajdyn.gravload(robot, q) + trajdyn.friction(robot, qd)
        dyn = T - static
        hi, lo = tb[1] * target, tb[0] * target
        with np.errstate(divide="ignore", invalid="ignore"):
            need = np.where(dyn > 0, dyn / (hi - static), np.where(dyn < 0, dyn / (lo - static), 0))
        need = np.where(np.isfinite(need) & (need > 0), need, 0.0)
        k = max(k, float(np.sqrt(np.max(need, initial=0.0))))
    return k
