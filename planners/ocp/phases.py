"""The optimal-control planner's phases: one per segment between consecutive waypoints.

Phase p runs from waypoint p to waypoint p + 1 (the start and goal are the
first and last) with its own duration T_p, a decision variable, and its own
N_p equal intervals: the optimiser moves time between segments freely, and
the velocity and acceleration at an interior waypoint are free (the node is
shared by the two phases, so they are continuous there). ``allocate`` spreads
the intervals over the phases in proportion to the warm start's segment
durations; ``bounds`` turns the limits, the fixed positions and the end
velocities into IPOPT's ``lbx``/``ubx``/``lbg``/``ubg`` (every number that
changes between calls is a bound or a parameter, so one cached solver serves
them all), with ``Tightening`` the per-sample back-offs of the repair loop.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planners.limits import Limits
from planners.ocp.transcription import KIN_THETAS, Layout

# relative back-off of the limits that the transcription holds exactly (node
# bounds): IPOPT's bound_relax_factor is set to 0, this keeps round-off inside
KIN_MARGIN = 1e-6


def allocate(durations: np.ndarray, total: int, minimum: int = 4) -> tuple[int, ...]:
    """Intervals per phase, about ``total`` in all, in proportion to ``durations`` (P,),
    at least ``minimum`` each."""
    d = np.maximum(np.asarray(durations, dtype=float), 1e-9)
    raw = total * d / d.sum()
    N = np.maximum(minimum, np.floor(raw)).astype(int)
    # hand the remainder to the phases that lost most to the floor
    rest = total - int(N.sum())
    if rest > 0:
        for i in np.argsort(-(raw - np.floor(raw)))[:rest]:
            N[i] += 1
    return tuple(int(x) for x in N)


@dataclass
class Tightening:
    """The repair loop's per-sample back-offs (1: none).

    ``tau``: (n_tau,) factor on the torque bounds of each torque sample;
    ``qd``: (K + 1, n) and ``qd_mid``: (K, n) factors on the velocity bounds at
    the nodes and mid-interval; ``acc``: (K + 1, n) or (K, n) factors on the
    acceleration bounds (node states for order 3, controls for order 2);
    ``q`` (K + 1, n) and ``q_mid`` (K, n): absolute back-offs of the position
    limits (rad or m).
    """

    layout: Layout
    tau: np.ndarray = field(init=False)
    qd: np.ndarray = field(init=False)
    qd_mid: np.ndarray = field(init=False)
    acc: np.ndarray = field(init=False)
    q: np.ndarray = field(init=False)
    q_mid: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        L = self.layout
        K, n = L.K, L.n
        m = len(L.torque_thetas)
        self.tau = np.ones(n * (m * K + (1 if L.order == 3 else 0)))
        self.qd = np.ones((K + 1, n))
        self.qd_mid = np.ones((K, n))
        self.acc = np.ones((K + 1 if L.order == 3 else K, n))
        self.q = np.zeros((K + 1, n))
        self.q_mid = np.zeros((K, n))


def scales(
    layout: Layout, limits: Limits, guess: dict, tref: np.ndarray
) -> tuple[np.ndarray, dict]:
    """The NLP's parameter vector p = (Tref (P,), vsc, asc, csc, tsc (n,) each) and the scales.

    Velocity, acceleration and jerk scales are their limits (symmetric
    magnitude) where given, else the warm start's peaks; the order-3 control
    without a jerk limit is scaled by asc over the guess's mean interval.
    """
    n = layout.n
    tb = limits.bounds("torque", n)
    tsc = np.maximum(np.abs(tb[0]), np.abs(tb[1]))

    def mag(kind: str, peak: np.ndarray, floor: float) -> np.ndarray:
        b = limits.bounds(kind, n)
        if b is not None:
            return np.maximum(np.abs(b[0]), np.abs(b[1]))
        return np.maximum(peak, floor)

    vsc = mag("velocity", np.max(np.abs(guess["qd"]), axis=0), 1e-2)
    asc = mag("acceleration", np.max(np.abs(guess["qdd"]), axis=0), 1.0)
    if layout.order == 2:
        csc = asc
    else:
        h = float(np.sum(tref)) / layout.K
        csc = mag("jerk", asc / h, 1.0)
    p = np.concatenate([tref, vsc, asc, csc, tsc])
    return p, {"vsc": vsc, "asc": asc, "csc": csc, "tsc": tsc}


def bounds(
    layout: Layout,
    robot: Any,
    limits: Limits,
    points: np.ndarray,
    v0: np.ndarray,
    v1: np.ndarray,
    sc: dict,
    tref: np.ndarray,
    duration: float | None,
    margin: float,
    tight: Tightening,
) -> dict:
    """lbx, ubx, lbg, ubg of the NLP (scaled), see ``planners.ocp_transcription``.

    ``points``: (P + 1, n) the start, the waypoints and the goal (fixed node
    positions); ``v0``, ``v1``: end velocities (the end accelerations are free
    for order 3 unless at rest, where they start and end at zero so that the
    jerk stays bounded); ``duration``: the fixed total of ``"effort"``;
    ``margin``: relative back-off of the torque limits at the samples.
    """
    L = layout
    K, n, order, P = L.K, L.n, L.order, L.P
    inf = np.inf
    ql = np.asarray(robot.qlim, dtype=float)
    qlo = np.where(np.isfinite(ql[:, 0]), ql[:, 0], -inf)
    qhi = np.where(np.isfinite(ql[:, 1]), ql[:, 1], inf)
    vb = limits.bounds("velocity", n)
    ab = limits.bounds("acceleration", n)
    jb = limits.bounds("jerk", n)
    tb = limits.bounds("torque", n)
    kin = 1.0 - KIN_MARGIN

    lz = np.full((K + 1, L.ns), -inf)
    uz = np.full((K + 1, L.ns), inf)
    # a back-off never closes the range (at most 45 % of it from each side)
    room = np.where(np.isfinite(qhi - qlo), 0.45 * (qhi - qlo), np.inf)
    tight.q = np.minimum(tight.q, room)
    tight.q_mid = np.minimum(tight.q_mid, room)
    lz[:, :n] = qlo + tight.q
    uz[:, :n] = qhi - tight.q
    if vb is not None:
        lz[:, n : 2 * n] = vb[0] * kin * tight.qd / sc["vsc"]
        uz[:, n : 2 * n] = vb[1] * kin * tight.qd / sc["vsc"]
    if order == 3 and ab is not None:
        lz[:, 2 * n :] = ab[0] * kin * tight.acc / sc["asc"]
        uz[:, 2 * n :] = ab[1] * kin * tight.acc / sc["asc"]
    nodes = L.node_offsets()
    for k, w in zip(nodes, points, strict=True):
        lz[k, :n] = uz[k, :n] = w
    for k, v in ((0, v0), (K, v1)):
        lz[k, n : 2 * n] = uz[k, n : 2 * n] = v / sc["vsc"]
    if order == 3:
        # at rest the acceleration starts (ends) at zero: a jump there is an
        # infinite jerk
        for k, v in ((0, v0), (K, v1)):
            if not np.any(v):
                lz[k, 2 * n :] = uz[k, 2 * n :] = 0.0
    lu = np.full((K, n), -inf)
    uu = np.full((K, n), inf)
    cb = ab if order == 2 else jb
    if cb is not None:
        f = kin * (tight.acc if order == 2 else 1.0)
        lu[:] = cb[0] * f / sc["csc"]
        uu[:] = cb[1] * f / sc["csc"]
    if duration is None:
        ls, us = np.full(P, 1e-3), np.full(P, 1e3)
    elif P == 1:
        ls = us = np.array([duration / tref[0]])
    else:
        ls, us = np.full(P, 1e-6), np.full(P, 1e6)
    lbx = np.concatenate([lz.reshape(-1), lu.reshape(-1), ls])
    ubx = np.concatenate([uz.reshape(-1), uu.reshape(-1), us])

    m = len(L.torque_thetas)
    n_tau = n * (m * K + (1 if order == 3 else 0))
    shrink = (1.0 - margin) * tight.tau
    tlo = np.tile(tb[0] / sc["tsc"], n_tau // n) * shrink
    thi = np.tile(tb[1] / sc["tsc"], n_tau // n) * shrink
    m_in = len(KIN_THETAS)
    # per interval: positions at the inner thetas, then (order 3) velocities there
    qlo_k = np.tile(qlo + tight.q_mid, (1, m_in))
    qhi_k = np.tile(qhi - tight.q_mid, (1, m_in))
    klo, khi = [qlo_k], [qhi_k]
    if order == 3:
        if vb is not None:
            klo.append(np.tile(vb[0] * kin * tight.qd_mid / sc["vsc"], (1, m_in)))
            khi.append(np.tile(vb[1] * kin * tight.qd_mid / sc["vsc"], (1, m_in)))
        else:
            klo.append(np.full((K, m_in * n), -inf))
            khi.append(np.full((K, m_in * n), inf))
    klo = [np.hstack(klo)]
    khi = [np.hstack(khi)]
    extra = [float(duration)] if (duration is not None and P > 1) else []
    elo, ehi = list(extra), list(extra)
    if L.rest_rows:  # the instants at rest at either end (free where that end moves)
        for v in (v0, v1):
            rest = not np.any(v)
            elo += list(tb[0] / sc["tsc"] * (1.0 - margin) if rest else np.full(n, -inf))
            ehi += list(tb[1] / sc["tsc"] * (1.0 - margin) if rest else np.full(n, inf))
    zeros = np.zeros(L.ns * K)
    lbg = np.concatenate([zeros, tlo, klo[0].reshape(-1), elo])
    ubg = np.concatenate([zeros, thi, khi[0].reshape(-1), ehi])
    return {"lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
