"""Exact verification of piecewise-polynomial trajectories against joint limits.

Every planner returns a ``Trajectory``: a scipy ``PPoly`` whose pieces are
polynomials in time. Kinematic limits are checked exactly, the torque densely
with an error bound:

- **Position, velocity, acceleration, jerk.** On each piece (local time
  tau = h theta, theta in [0, 1]) the r-th derivative is a polynomial g(theta).
  Its Bernstein coefficients on [0, 1] bound its range (the convex-hull
  property), so most pieces are cleared by one batched matrix product; on the
  others the extremes are the values at the ends and at the real roots of g'
  in (0, 1), found as the eigenvalues of the companion matrices (batched by
  degree). The peaks are exact to round-off, not sampled.
- **Torque.** The torque is ``trajdyn.rne`` along the motion, smooth inside a
  piece except where a joint velocity changes sign (Coulomb friction jumps).
  Each piece is split at the velocity roots of every joint (from the same
  batched roots), each part is sampled at its ends and inside, and friction
  is evaluated one-sided: with the sign of the motion inside the part, so the
  torque just after a crossing (and on leaving rest) counts with the friction
  that must be overcome there. Between two samples the torque can exceed the
  larger of them by at most delta^2 max|tau''| / 8; with delta^2 tau''
  estimated by the samples' second differences, a part's largest sample plus
  the largest such excess bounds it, and a part whose bound crosses the limit
  where its samples do not is re-sampled twice as densely (up to
  ``refinements`` times).
- **Friction at rest.** A joint at rest (zero velocity over a whole part)
  needs gravity only (no Coulomb friction, as ``trajdyn.rne`` at qd = 0);
  leaving rest needs the friction of the motion that follows, the one-sided
  limit.

``planners.check`` reports from here; every planner calls ``verify`` before
returning (``time_optimal`` also uses the per-piece utilisations to slow
down only where needed).
"""


from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from planners.errors import InfeasibleError
from planners.limits import Limits, has_friction, joint_label
from planners.trajectory import Trajectory
from planners.verification.polynomials import (
    PieceArrays,
    PieceRange,
    _h_powers,
    _pieces_eval,
    _theta_coefficients,
    compiled_sampling,
    piece_range,
    reduce2,
    velocity_scan,
)

KIN_RTOL = 1e-9  # relative tolerance on position, velocity, acceleration and jerk
TORQUE_RTOL = 1e-6  # relative tolerance on torque
_ORDER = {"position": 0, "velocity": 1, "acceleration": 2, "jerk": 3}


@dataclass(frozen=True)
class TorqueCheck:
    """What ``torque_check`` found. Per piece and joint (P, n): ``util`` the largest
    sampled utilisation, ``bound`` the upper bound between samples (>= util);
    per joint (n,): ``peak`` the sampled torque of largest utilisation, its
    ``time`` and utilisation ``peak_util``; ``samples`` the number evaluated."""

    util: np.ndarray
    bound: np.ndarray
    peak: np.ndarray
    time: np.ndarray
    peak_util: np.ndarray
    samples: int


def torque_check(
    robot: Any,
    traj: Trajectory,
    bounds: tuple[np.ndarray, np.ndarray],
    per_piece: int = 11,
    *,
    refinements: int = 6,
    rtol: float = TORQUE_RTOL,
    target: float = 1.0,
    peak_tol: float | None = None,
    coefficients: dict | None = None,
    compiled: bool = True,
    screen: float | None = None,
    arrays: PieceArrays | None = None,
) -> TorqueCheck:
    """Torque utilisation of ``traj`` on ``robot`` against ``bounds`` (lower, upper) (n,).

    See the module docstring: pieces split at velocity zero crossings, one-sided
    friction, ``per_piece`` (odd, >= 3) samples per part and a second-difference
    error bound, refined where the bound crosses ``target (1 + rtol)`` but the
    samples do not. With ``peak_tol``, also where the bound exceeds the joint's
    largest sample by more than that (utilisation), so the reported peak is
    within ``peak_tol`` of the true one. ``coefficients``: ``theta_coefficients`` of
    orders 0 and (used with friction only) 1 by order, where the caller has them.
    ``compiled``: the sample states, utilisations and bounds in C where it builds
    (``compiled_sampling``; the same to round-off), else NumPy. ``screen`` (without
    ``peak_tol``): every part is first sampled 3 times (its ends and middle); a part
    whose bound from those stays within ``screen`` of ``target`` (1 + rtol) on every
    joint is done, the others are sampled ``per_piece`` times as without it (their
    bound from those samples alone). The 3-sample bound has under-estimated a part's
    dense maximum by up to 1.4e-3 of a limit (the benchmark arms at 100 gridpoints;
    5 samples: never), so a screen of 0.95 leaves 35 times that. ``arrays``:
    ``traj.pp``'s, where the caller has them.
    """
    import trajdyn

    lo, hi = (np.asarray(b, dtype=float) for b in bounds)
    pp = traj.pp if arrays is None else arrays
    x = np.asarray(pp.x, dtype=float)
    hh = x[1:] - x[:-1]
    P, n = x.size - 1, traj.n
    k = max(3, int(per_piece) | 1)
    if coefficients is None:
        c = np.asarray(pp.c, dtype=float)
        hp = _h_powers(pp, c.shape[0])
        coefficients = {r: _theta_coefficients(c, hp, r) for r in (0, 1)}
    frictionless = not has_friction(robot)
    if frictionless:  # no Coulomb jump: smooth through zero velocity
        rp, rth = np.zeros(0, dtype=int), np.zeros(0)
    else:
        g1 = coefficients.get(1)
        if g1 is None and not (compiled and compiled_sampling() is not None):
            c = np.asarray(pp.c, dtype=float)
            g1 = _theta_coefficients(c, _h_powers(pp, c.shape[0]), 1)
        rp, rth, amax = velocity_scan(pp, g=g1, compiled=compiled)
    # parts: (piece, theta0, theta1) between consecutive cuts of each piece
    if rp.size:
        cut_p = np.concatenate([np.arange(P), np.arange(P), rp])
        cut_t = np.concatenate([np.zeros(P), np.ones(P), rth])
        order = np.lexsort((cut_t, cut_p))
        cut_p, cut_t = cut_p[order], cut_t[order]
        same = cut_p[1:] == cut_p[:-1]
        part_p = cut_p[:-1][same]
        th0, th1 = cut_t[:-1][same], cut_t[1:][same]
        wide = th1 - th0 > 1e-14
        part_p, th0, th1 = part_p[wide], th0[wide], th1[wide]
    else:  # one part per piece
        part_p, th0, th1 = np.arange(P), np.zeros(P), np.ones(P)
    # joint velocity scale for "at rest"
    if not frictionless:
        # the largest |coefficient| of each joint (over the coefficients first: with the
        # theta coefficients stored coefficient-first, an elementwise maximum)
        vscale = reduce2(np.maximum, amax, 0)
        vscale /= np.maximum(hh.max(), 1e-300)
    g0t = np.moveaxis(coefficients[0], -1, 0)  # (deg+1, P, n)
    nparts = part_p.size
    util_store = np.full((nparts, n), -np.inf)
    bound_store = np.full((nparts, n), np.inf)
    peak_u = np.full(n, -np.inf)
    peak = np.zeros(n)
    peak_t = np.zeros(n)
    samples = 0
    lim = target * (1.0 + rtol)
    inv_hi, inv_lo = 1.0 / hi, 1.0 / lo
    inv_abs = np.maximum(inv_hi, -inv_lo)
    todo = np.arange(nparts)
    screening = screen is not None and peak_tol is None and k > 3
    kk = 3 if screening else k
    lib = compiled_sampling() if compiled else None
    if lib is not None:
        g0c = np.ascontiguousarray(g0t)
        vs = vscale if not frictionless else np.zeros(0)
    for _ in range(refinements + 1 + screening):
        if todo.size == 0:
            break
        sel = slice(None) if todo.size == nparts else todo  # all parts: views, no copies
        pidx, a0, a1 = part_p[sel], th0[sel], th1[sel]
        S = pidx.size
        if lib is not None:
            theta = np.empty((S, kk))
            q, qd, qdd = (np.empty((S, kk, n)) for _ in range(3))
            qd_f, s = (qd, None) if frictionless else (np.empty((S, kk, n)), np.empty((S, 1, n)))
            lib.sample(
                S, kk, g0c.shape[0], P, n, g0c, hh[pidx], np.asarray(pidx, dtype=np.int64), a0, a1,
                _unit_grid(kk), vs, theta, q, qd, qdd,
                qd_f if s is not None else np.zeros(0), s if s is not None else np.zeros(0),
            )  # fmt: skip
        else:
            theta = a0[:, None] + (a1 - a0)[:, None] * _unit_grid(kk)[None, :]
            whole = (a0 == 0.0) & (a1 == 1.0)
            q, qd, qdd = _pieces_eval(g0t, pidx, hh[pidx], theta, whole)  # (S, kk, n) each
            if frictionless:
                qd_f = qd
            else:
                # the sign of the motion inside the part (its middle sample); rest where ~0
                mid = qd[:, kk // 2]  # (S, n)
                s = np.where(np.abs(mid) > 1e-12 * vscale, np.sign(mid), 0.0)[:, None, :]
                qd_f = np.where(np.sign(qd) == s, qd, s * 1e-300)
        tau = trajdyn.rne(robot, q.reshape(-1, n), qd_f.reshape(-1, n), qdd.reshape(-1, n))
        tau = np.ascontiguousarray(tau.reshape(S, kk, n), dtype=float)
        samples += S * kk
        if lib is not None:
            r, ru, rb = np.empty((S, kk, n)), np.empty((S, n)), np.empty((S, n))
            best, i = np.empty(n), np.empty(n, dtype=np.int64)
            lib.reduce(S, kk, n, tau, inv_hi, inv_lo, inv_abs, r, ru, rb, best, i, 0)
        else:
            r = np.maximum(tau * inv_hi, tau * inv_lo)  # (S, kk, n)
        if not frictionless:
            # a joint exactly at rest at a sample (a rest start, where the motion leaves
            # it with some acceleration): the drive's torque at that instant has no
            # friction, the instant after has the friction of the motion; both count.
            # Such samples (a joint exactly at zero velocity, in motion in its part)
            # are few: the zeros found flat, then their rows (S kk), sorted
            zero = np.flatnonzero(qd == 0.0)
            rest = zero[s[zero // (kk * n), 0, zero % n] != 0.0] // n  # non-decreasing
            rest = rest[np.concatenate([[True], rest[1:] != rest[:-1]])] if rest.size else rest
            if rest.size:
                si, ki = np.divmod(rest, kk)
                # the joints exactly at rest without friction, the others with the
                # motion's (a round-off velocity of the wrong sign at a rest end once
                # gave a joint the opposite Coulomb torque: 118 % of a feasible limit)
                vel = np.where(qd[si, ki] == 0.0, 0.0, qd_f[si, ki])
                plain = trajdyn.rne(robot, q[si, ki], vel, qdd[si, ki])
                r[si, ki] = np.maximum(r[si, ki], np.maximum(plain * inv_hi, plain * inv_lo))
                samples += si.size
        if lib is not None:
            lib.reduce(S, kk, n, tau, inv_hi, inv_lo, inv_abs, r, ru, rb, best, i, 1)
        else:
            ru = r.max(axis=1)
            # between two samples the torque exceeds the larger by at most
            # delta^2 max|tau''| / 8 ~ |second difference| / 8: per part, the largest
            # sample plus the largest such excess bounds the whole part
            d2 = np.abs(tau[:, 2:] - 2 * tau[:, 1:-1] + tau[:, :-2]).max(axis=1)  # (S, n)
            rb = ru + d2 * inv_abs / 8.0
            flat = r.reshape(-1, n)
            i = np.argmax(flat, axis=0)
            best = flat[i, np.arange(n)]
        util_store[sel] = np.maximum(util_store[sel], ru)
        bound_store[sel] = np.maximum(np.minimum(bound_store[sel], rb), util_store[sel])
        better = best > peak_u
        if better.any():
            si, ki = np.divmod(i, kk)
            tt = x[pidx[si]] + theta[si, ki] * hh[pidx[si]]
            peak_u = np.where(better, best, peak_u)
            peak = np.where(better, tau.reshape(-1, n)[i, np.arange(n)], peak)
            peak_t = np.where(better, tt, peak_t)
        if screening:  # the parts near a limit: sampled per_piece times afresh
            todo = todo[reduce2(np.logical_or, bound_store[sel] > screen * lim, 1)]
            bound_store[todo] = np.inf
            screening, kk = False, k
            continue
        again = (bound_store[sel] > lim) & (util_store[sel] <= lim)
        if peak_tol is not None:
            again |= bound_store[sel] > peak_u + peak_tol
        again = reduce2(np.logical_or, again, 1)
        todo = todo[again]
        kk = 2 * kk - 1
    if not rp.size:  # one part per piece
        return TorqueCheck(util_store, bound_store, peak, peak_t, peak_u, samples)
    util = np.zeros((P, n))
    bound = np.zeros((P, n))
    if nparts:  # part_p is sorted: each piece's parts are contiguous
        first = np.flatnonzero(np.concatenate([[True], part_p[1:] != part_p[:-1]]))
        util[part_p[first]] = np.maximum.reduceat(util_store, first, axis=0)
        bound[part_p[first]] = np.maximum.reduceat(bound_store, first, axis=0)
    return TorqueCheck(util, bound, peak, peak_t, peak_u, samples)


@functools.lru_cache(maxsize=16)
def _unit_grid(k: int) -> np.ndarray:
    """linspace(0, 1, k), read-only: the samples' places within a part."""
    u = np.linspace(0.0, 1.0, k)
    u.flags.writeable = False
    return u


# ---------------------------------------------------------------- the verifier


@dataclass(frozen=True)
class Verification:
    """What ``verify`` found, per limit kind (``"position"``, ``"velocity"``, ...):

    ``piece_util[kind]``: (P, n) utilisation of each piece (exact for the
    kinematic kinds wherever it can matter, the error bound for torque);
    ``util[kind]``: (n,) peak utilisation per joint; ``time[kind]``: (n,) when;
    ``value[kind]``: (n,) the value there; ``tol[kind]``: the relative
    tolerance; ``samples``: torque samples evaluated. For position, the
    utilisation is 0 at mid-range and 1 at either joint limit.
    """

    piece_util: dict
    util: dict
    time: dict
    value: dict
    tol: dict
    samples: int
    names: tuple

    def violations(self) -> list[tuple[str, int]]:
        """(kind, joint) pairs above 1 + their tolerance."""
        out = []
        for kind, u in self.util.items():
            for j in np.flatnonzero(u > 1.0 + self.tol[kind]):
                out.append((kind, int(j)))
        return out

    @property
    def ok(self) -> bool:
        return not self.violations()

    def message(self) -> str:
        """One line per violation, joints counted from 1 and named."""
        lines = []
        for kind, j in self.violations():
            lines.append(
                f"{kind} of {joint_label(j, self.names)} reaches {self.value[kind][j]:.6g} at "
                f"t = {self.time[kind][j]:.6g} s ({self.util[kind][j]:.4%} of its limit)"
            )
        return "; ".join(lines)


def _kin_util(rng: PieceRange, lo: np.ndarray, hi: np.ndarray, position: bool) -> tuple:
    """(P, n) utilisation from a PieceRange, and per-piece value/time at the worst side."""
    if position:
        mid, half = (hi + lo) / 2, np.maximum((hi - lo) / 2, 1e-300)
        u_hi, u_lo = (rng.vmax - mid) / half, (mid - rng.vmin) / half
    else:
        u_hi, u_lo = rng.vmax / hi, rng.vmin / lo
    top = u_hi >= u_lo
    return (
        np.where(top, u_hi, u_lo),
        np.where(top, rng.vmax, rng.vmin),
        np.where(top, rng.tmax, rng.tmin),
    )


def verify(
    robot: Any,
    traj: Trajectory,
    limits: Limits,
    *,
    per_piece: int | None = None,
    position: bool = True,
    target: float = 1.0,
    kinds: tuple | None = None,
    exact_peak: bool = True,
    compiled: bool = True,
    screen: float | None = None,
) -> Verification:
    """Verify ``traj`` against ``limits`` and (with ``robot``, where finite) the robot's
    joint position limits. See the module docstring.

    ``per_piece``: torque samples per piece part (default from ``check``'s
    density). ``target``: every piece whose bound reaches ``target`` times a
    limit gets its exact extreme (torque: is refined until its samples or its
    bound settle against ``target``). ``exact_peak``: also make each joint's
    peak exact (``check``); without it (planners), a piece whose Bernstein
    bound stays within ``target`` (1 + tolerance) is cleared without roots and
    reports its larger end value. ``kinds``: restrict to these limit kinds.
    Jerk: an acceleration jump at a breakpoint is an infinite jerk.
    ``compiled``: the torque samples (``torque_check``) and the kinematic pieces'
    end values and Bernstein bounds (``piece_range``) in C where it builds (the
    same to round-off), else NumPy. ``screen``: ``torque_check``'s (without
    ``exact_peak``): parts whose 3-sample bound stays within it of a limit are not
    sampled further.
    """
    n = traj.n
    # read once: every function below reads the pieces' c and x
    pp = PieceArrays(np.asarray(traj.pp.c, dtype=float), np.asarray(traj.pp.x, dtype=float))
    c = pp.c
    hp = _h_powers(pp, c.shape[0])
    coef: dict = {}

    def theta_coef(order: int) -> np.ndarray:
        if order not in coef:
            coef[order] = _theta_coefficients(c, hp, order)
        return coef[order]

    piece_util: dict = {}
    util: dict = {}
    when: dict = {}
    value: dict = {}
    tol: dict = {}
    todo: list = []
    if position and robot is not None:
        ql = np.asarray(robot.qlim, dtype=float)
        if np.isfinite(ql).all():
            todo.append(("position", ql[:, 0], ql[:, 1]))
    for kind in ("velocity", "acceleration", "jerk"):
        b = limits.bounds(kind, n)
        if b is not None:
            todo.append((kind, b[0], b[1]))
    for kind, lo, hi in todo:
        if kinds is not None and kind not in kinds:
            continue
        order = _ORDER[kind]
        # the compiled ranges need no coefficients (only the pieces that need roots
        # build theirs): those at hand are passed, no others built
        g = theta_coef(order) if exact_peak or not compiled else coef.get(order)
        tgt = target if exact_peak else target * (1.0 + KIN_RTOL)
        if kind == "position":
            hthr, lthr = lo + tgt * (hi - lo), hi - tgt * (hi - lo)
        else:
            hthr, lthr = tgt * hi, tgt * lo
        if exact_peak:
            ends = np.concatenate([g[:, :, 0], g.sum(axis=2)])
            hthr = np.minimum(ends.max(axis=0), hthr)
            lthr = np.maximum(ends.min(axis=0), lthr)
        rng = piece_range(pp, order, hthr, lthr, g=g, compiled=compiled)
        u, v, t = _kin_util(rng, lo, hi, kind == "position")
        if kind == "jerk":
            jump, jt = accel_jumps(traj)
            big = jump > 1e-9 * np.maximum(1.0, np.abs(hi))
            j_idx = np.argmax(u, axis=0)
            uj = u[j_idx, np.arange(n)]
            util[kind] = np.where(big, np.inf, uj)
            when[kind] = np.where(big, jt, t[j_idx, np.arange(n)])
            value[kind] = np.where(big, np.inf, v[j_idx, np.arange(n)])
        else:
            j_idx = np.argmax(u, axis=0)
            util[kind] = u[j_idx, np.arange(n)]
            when[kind] = t[j_idx, np.arange(n)]
            value[kind] = v[j_idx, np.arange(n)]
        piece_util[kind] = u
        tol[kind] = KIN_RTOL
    samples = 0
    tb = limits.bounds("torque", n)
    if tb is not None and (kinds is None or "torque" in kinds):
        if robot is None:
            raise ValueError("robot: needed to check torque limits")
        per = per_piece if per_piece is not None else samples_per_piece(traj)
        need_g1 = has_friction(robot) and not (compiled and compiled_sampling() is not None)
        tc = torque_check(
            robot,
            traj,
            tb,
            per,
            target=target,
            peak_tol=1e-4 if exact_peak else None,
            # order 1 (friction) only for NumPy: the compiled scan needs none
            coefficients={r: theta_coef(r) for r in ((0, 1) if need_g1 else (0,))},
            compiled=compiled,
            screen=None if exact_peak else screen,
            arrays=pp,
        )
        piece_util["torque"] = tc.bound
        # the sampled peak (refined to within 1e-4 with exact_peak); the bound where it
        # alone crosses the limit
        bmax = reduce2(np.maximum, tc.bound, 0)
        util["torque"] = np.where(
            bmax > 1.0 + TORQUE_RTOL,
            np.maximum(tc.peak_util, bmax),
            (tc.peak_util if exact_peak else np.maximum(tc.peak_util, bmax)),
        )
        when["torque"] = tc.time
        value["torque"] = tc.peak
        tol["torque"] = TORQUE_RTOL
        samples = tc.samples
    return Verification(piece_util, util, when, value, tol, samples, tuple(traj.joint_names))


def samples_per_piece(trajectory: Trajectory, samples: int | None = None) -> int:
    """Samples per polynomial piece for about ``samples`` in all (default
    ``default_samples``), both ends of each piece included."""
    if samples is None:
        samples = default_samples(trajectory)
    return max(2, math.ceil(samples / (len(trajectory.pp.x) - 1)) + 1)


def default_samples(trajectory: Trajectory) -> int:
    """10x the planner's own grid (``info["grid"]``, else the number of pieces), >= 1000."""
    grid = int(trajectory.info.get("grid", 0) or 0)
    pieces = len(trajectory.pp.x) - 1
    return max(1000, 10 * max(grid, pieces))


def accel_jumps(trajectory: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Per joint: the largest jump of acceleration at an interior breakpoint and its time."""
    x = np.asarray(trajectory.pp.x)
    n = trajectory.n
    if x.size < 3:
        return np.zeros(n), np.zeros(n)
    d2 = trajectory.derivatives()[1]
    c = np.asarray(d2.c)
    h = x[1:-1] - x[:-2]
    deg = c.shape[0] - 1
    left = np.zeros((h.size, n))
    for i in range(deg + 1):
        left = left * h[:, None] + c[i, :-1, :]
    right = c[-1, 1:, :]
    jump = np.abs(right - left)
    k = np.argmax(jump, axis=0)
    return jump[k, np.arange(n)], x[1:-1][k]


def infeasible(ver: Verification, planner: str) -> InfeasibleError:
    """The ``InfeasibleError`` for a plan that ``ver`` found over a limit (the first)."""
    kind, j = ver.violations()[0]
    return InfeasibleError(
        f"{planner}: the planned motion breaks its limits: {ver.message()}",
        limit=kind,
        joint=j,
        where=float(ver.time[kind][j]),
    )
