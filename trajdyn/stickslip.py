"""Dry friction that sticks: stick-slip forward dynamics.

The toolbox's Coulomb model, ``F = G^2 B qd + |G| Tc(sign qd)`` with nothing at
``qd = 0``, has no sticking phase: a joint that friction should hold chatters
around ``qd = 0`` and an adaptive integrator crawls. Here dry friction is a
set-valued law at rest, as in a physics engine (MuJoCo's ``frictionloss``):

- a *slipping* joint (``qd != 0``, or released from rest in direction ``s``)
  feels ``G^2 B qd + |G| Tc(s)``, the toolbox's law (``Tc+`` for ``s = +1``,
  ``Tc-`` for ``s = -1``);
- a *stuck* joint has ``qd = 0`` and ``qdd = 0``, and its dry friction is
  whatever holds it, ``f``, as long as ``Tc- <= f <= Tc+`` (static friction
  equal to the Coulomb level, as the toolbox has no separate static level).

With coupled joints the stuck set is found consistently (``modes``): with
``M qdd = b - f``, ``b = tau - C qd - G - G^2 B qd``, the stuck joints'
accelerations are zero, the others' follow from the reduced system, and a
joint at rest sticks only if its holding torque ``f = b - M qdd`` (which
depends on the other joints' accelerations) is inside its bounds; a joint
released with ``s`` must accelerate in direction ``s``. This is the box
complementarity problem of Gauss' principle with dry friction (strictly convex
as M is positive definite, so the consistent set is unique); it is solved by an
active-set iteration from the previous set, with an exhaustive search as the
fallback.

Integration is *event-driven* (``trajdyn.event_driven.integrate``, used by ``trajdyn.fdyn``): within
a phase the set is fixed and the dynamics are smooth, so an adaptive
integrator takes its normal steps; a phase ends at an event: a slipping joint's
velocity reaching zero, or a stuck joint's holding torque reaching a bound.
There the set is solved again. The event functions are compared at points of
each step no more than ``EVENT_GAP`` of it apart (the integrator's own stages,
filled in from its dense output) and a sign change is located by Brent's
method, so that a holding torque that passes its bound and comes back within
one long step still ends the phase; a joint released from rest is watched
through its mean acceleration since the release, which is positive at the
release (where its velocity is zero) and has the velocity's zeros after it.
Chosen over Karnopp's velocity band because nothing depends on a band width
(no drift of "stuck" joints inside the band, no chatter when a step crosses
the band), stuck joints are held exactly, and the result converges to the
exact stick-slip solution with the integrator's tolerance. ``Stepper`` is the
same scheme with fixed RK4 steps, zero-order-hold torque and the events
located by bisection inside the step, for the control loop's plant
(``controllers.plant.RobotPlant``).

Sign convention as ``trajdyn.friction``: the torque the drive must add, so the
power dissipated by friction is ``sum(F qd) >= 0``.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from trajdyn import symbolic
from trajdyn.chain import chain
from trajdyn.robot import Robot

STUCK = 0


@functools.lru_cache(maxsize=64)
def _terms_fn(robot: Robot) -> ca.Function:
    """``(q, qd, tau, g) -> (M, b)``, ``b = tau - C qd - G - G^2 B qd`` (no dry friction)."""
    n = robot.n
    q, qd, tau, g = (ca.SX.sym(s, k) for s, k in (("q", n), ("qd", n), ("tau", n), ("g", 3)))
    M, b = _terms_expr(robot, q, qd, tau, g)
    return ca.Function("stickslip_terms", [q, qd, tau, g], [ca.densify(M), b])


def _terms_expr(robot: Robot, q, qd, tau, g) -> tuple:
    M = symbolic.inertia(robot)(q)
    h = symbolic.rne(robot.without_friction())(q, qd, ca.SX.zeros(robot.n), g)
    return M, tau - h - ca.DM(chain(robot).B_visc) * qd


@functools.lru_cache(maxsize=64)
def _phase_fn(robot: Robot) -> ca.Function:
    """``(q, qd, tau, w, s, g) -> (qdd, f)`` in one stick-slip phase (``constrained``).

    ``w`` (n,): 1 for a stuck joint, 0 for a slipping one; ``s`` (n,) in {-1, 1}:
    the slipping direction. The stuck joints' rows and columns of M are replaced
    by the identity, so their accelerations are exactly zero.
    """
    n = robot.n
    q, qd, tau, w, s = (ca.SX.sym(x, n) for x in ("q", "qd", "tau", "w", "s"))
    g = ca.SX.sym("g", 3)
    M, b = _terms_expr(robot, q, qd, tau, g)
    ch = chain(robot)
    hi, lo = ca.DM(ch.Tc[:, 0]), ca.DM(ch.Tc[:, 1])
    fc = 0.5 * (hi - lo) * s + 0.5 * (hi + lo) * s * s
    P = ca.diag(1 - w)
    A = ca.mtimes(ca.mtimes(P, M), P) + ca.diag(w)
    qdd = (1 - w) * _spd_solve(A, (1 - w) * (b - fc))  # exactly zero where stuck
    f = w * (b - ca.mtimes(M, qdd)) + (1 - w) * fc
    return ca.Function("stickslip_phase", [q, qd, tau, w, s, g], [qdd, f])


def _spd_solve(A: ca.SX, r: ca.SX) -> ca.SX:
    """``A^-1 r`` for a symmetric positive definite ``A`` by an unrolled LDL^T
    factorisation (a third of the operations of CasADi's symbolic QR)."""
    n = A.shape[0]
    L = [[None] * n for _ in range(n)]
    D = [None] * n
    for j in range(n):
        D[j] = A[j, j] - sum((L[j][k] * L[j][k] * D[k] for k in range(j)), ca.SX(0))
        for i in range(j + 1, n):
            s = A[i, j] - sum((L[i][k] * L[j][k] * D[k] for k in range(j)), ca.SX(0))
            L[i][j] = s / D[j]
    y = [None] * n
    for i in range(n):
        y[i] = r[i] - sum((L[i][k] * y[k] for k in range(i)), ca.SX(0))
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = y[i] / D[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), ca.SX(0))
    return ca.vertcat(*x)


@functools.lru_cache(maxsize=64)
def _rk4_fn(robot: Robot) -> ca.Function:
    """``(q, qd, tau, w, s, g, h) -> (q1, qd1, f1)``: one RK4 step of ``h`` s in a phase,
    and the dry friction torques at its end (holding torques of the stuck joints)."""
    n = robot.n
    ph = _phase_fn(robot)
    q, qd, tau, w, s = (ca.MX.sym(x, n) for x in ("q", "qd", "tau", "w", "s"))
    g, h = ca.MX.sym("g", 3), ca.MX.sym("h")
    v1 = (1 - w) * qd
    a1 = ph(q, v1, tau, w, s, g)[0]
    v2 = v1 + 0.5 * h * a1
    a2 = ph(q + 0.5 * h * v1, v2, tau, w, s, g)[0]
    v3 = v1 + 0.5 * h * a2
    a3 = ph(q + 0.5 * h * v2, v3, tau, w, s, g)[0]
    v4 = v1 + h * a3
    a4 = ph(q + h * v3, v4, tau, w, s, g)[0]
    q1 = q + (1 - w) * (h / 6 * (v1 + 2 * v2 + 2 * v3 + v4))
    v = (1 - w) * (v1 + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4))
    f1 = ph(q1, v, tau, w, s, g)[1]
    return ca.Function("stickslip_rk4", [q, qd, tau, w, s, g, h], [q1, v, f1])


@functools.lru_cache(maxsize=256)
def _fused_fn(robot: Robot, m: int) -> ca.Function:
    """``(q, qd, tau, w, s, g, h) -> (q_m, qd_m, event)``: ``m`` RK4 steps of ``h`` s in
    one phase; ``event`` > 0 if at the end of any of them a slipping joint's velocity
    has reversed or a stuck joint's holding torque is outside its bounds."""
    n = robot.n
    step = _rk4_fn(robot)
    fr = Bounds.of(robot)
    q, qd, tau, w, s = (ca.MX.sym(x, n) for x in ("q", "qd", "tau", "w", "s"))
    g, h = ca.MX.sym("g", 3), ca.MX.sym("h")
    hi, lo, dry = ca.DM(fr.hi), ca.DM(fr.lo), ca.DM(fr.dry.astype(float))
    slip = dry * (1 - w)
    big = 1e30
    event = ca.MX(-big)
    x, v = q, qd
    for _ in range(m):
        x, v, f = step(x, v, tau, w, s, g, h)
        e_slip = slip * (-s * v) - (1 - slip) * big
        e_hold = w * (ca.fmax(f - hi, lo - f) - fr.tol) - (1 - w) * big
        event = ca.fmax(event, ca.fmax(ca.mmax(e_slip), ca.mmax(e_hold)))
    return ca.Function("stickslip_fused", [q, qd, tau, w, s, g, h], [x, v, event])


class _Buffer:
    """Single-state evaluation of a CasADi function into preallocated arrays."""

    def __init__(self, fn: ca.Function) -> None:
        self.inputs = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.outputs = [np.zeros(fn.nnz_out(j)) for j in range(fn.n_out())]
        buf, self._trigger = fn.buffer()
        for i, a in enumerate(self.inputs):
            buf.set_arg(i, memoryview(a))
        for j, r in enumerate(self.outputs):
            buf.set_res(j, memoryview(r))
        self._buf = buf

    def __call__(self, *args: np.ndarray) -> list[np.ndarray]:
        for a, x in zip(self.inputs, args, strict=True):
            a[:] = x
        self._trigger()
        return self.outputs


class _Terms:
    """``_terms_fn`` at one state: call ``(q, qd, tau)``, then read ``M`` (n, n) and ``b`` (n,)."""

    def __init__(self, robot: Robot, gravity: np.ndarray) -> None:
        self._ev = _Buffer(_terms_fn(robot))
        self.g = np.array(gravity, dtype=float)
        n = robot.n
        # symmetric: the column-major storage is the same matrix
        self.M = self._ev.outputs[0].reshape(n, n)
        self.b = self._ev.outputs[1]

    def __call__(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> None:
        self._ev(q, qd, tau, self.g)


@dataclass(frozen=True)
class Bounds:
    """Joint-side dry friction: ``hi = |G| Tc+ >= 0``, ``lo = |G| Tc- <= 0`` (n,);
    ``dry`` (n,) bool: the joints that have any (the others never stick); ``tol``
    (N m): a holding torque breaks away only beyond its bound by more than this
    (1e-9 of the largest bound), so that a torque exactly at the bound holds."""

    hi: np.ndarray
    lo: np.ndarray
    dry: np.ndarray
    tol: float

    @classmethod
    def of(cls, robot: Robot) -> Bounds:
        ch = chain(robot)
        hi, lo = ch.Tc[:, 0].copy(), ch.Tc[:, 1].copy()
        tol = 1e-9 * (1.0 + max(float(hi.max()), float(-lo.min())))
        return cls(hi=hi, lo=lo, dry=(hi > 0) | (lo < 0), tol=tol)

    def coulomb(self, s: np.ndarray) -> np.ndarray:
        """The slipping law's dry part for directions ``s`` in {-1, 0, 1} (n,)."""
        return np.where(s > 0, self.hi, np.where(s < 0, self.lo, 0.0))


def has_dry_friction(robot: Robot) -> bool:
    """Whether any joint has Coulomb friction (so that it can stick)."""
    return bool(np.any(Bounds.of(robot).dry))


def constrained(
    M: np.ndarray, b: np.ndarray, mode: np.ndarray, fr: Bounds
) -> tuple[np.ndarray, np.ndarray]:
    """Accelerations and dry friction torques for a given set of modes.

    ``mode`` (n,): 0 stuck, +-1 slipping in that direction. Returns ``qdd`` (n,),
    zero for stuck joints, and ``f`` (n,): the slipping law's dry part where
    slipping, the holding torque ``b - M qdd`` where stuck; ``M qdd = b - f``.
    """
    stuck = mode == STUCK
    f = fr.coulomb(mode)
    qdd = np.zeros_like(b)
    free = ~stuck
    if free.all():
        qdd = np.linalg.solve(M, b - f)
        return qdd, f
    if free.any():
        qdd[free] = np.linalg.solve(M[np.ix_(free, free)], (b - f)[free])
    f = np.where(stuck, b - M @ qdd, f)
    return qdd, f


def _violation(
    M: np.ndarray, b: np.ndarray, mode: np.ndarray, at_rest: np.ndarray, fr: Bounds, tol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``qdd``, ``f`` and the per-joint inconsistency (N m; <= 0 when consistent).

    A stuck joint is consistent with its holding torque up to ``tol`` past a
    bound; a joint released from rest only if it accelerates strictly the way
    it was released (``push > 0``): with zero acceleration its holding torque is
    at the bound and it sticks, so that the released phase's event function
    (``_Events``, ``s qdd`` at the release) starts positive.
    """
    qdd, f = constrained(M, b, mode, fr)
    stuck = mode == STUCK
    v = np.full(b.shape, -np.inf)
    over = np.maximum(f - fr.hi, fr.lo - f)
    v = np.where(stuck, over - tol, v)
    released = at_rest & ~stuck
    push = mode * qdd * np.diag(M)
    v = np.where(released, np.where(push > 0, -push, tol - push), v)
    return qdd, f, v


def _tolerance(b: np.ndarray, fr: Bounds) -> float:
    """How far past its bound a holding torque still holds at a state with terms
    ``b`` (N m): ``Bounds.tol``, or 1e-10 of ``|b|`` where that is larger."""
    return max(fr.tol, 1e-10 * (1.0 + float(np.abs(b).max())))


def modes(
    M: np.ndarray,
    b: np.ndarray,
    qd: np.ndarray,
    fr: Bounds,
    guess: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The consistent stick-slip set at one state: ``(mode, qdd, f)``, each (n,).

    ``M`` (n, n), ``b`` (n,): see ``_terms_fn``; ``qd`` (n,): the joint
    velocities (a joint with dry friction and ``qd == 0`` exactly may stick);
    ``guess``: modes to start from (e.g. the previous phase's, or a joint
    released at a bound event). Moving joints slip in the direction of their
    velocity; each joint at rest is stuck if its holding torque (given the
    other joints' accelerations) is within ``[lo, hi]``, else it slips the way
    the excess pushes it. A holding torque beyond its bound by less than
    ``Bounds.tol`` (1e-9 of the largest bound, or 1e-10 of ``|b|``) still holds,
    and such near-ties keep the guess; a joint released from rest must
    accelerate strictly in its direction (at zero acceleration it sticks).
    """
    n = b.shape[0]
    at_rest = fr.dry & (qd == 0)
    mode = np.where(fr.dry, np.sign(qd), 1.0)  # joints without dry friction never stick
    if guess is not None:
        mode = np.where(at_rest, guess, mode)
    else:
        mode = np.where(at_rest, 0.0, mode)
    tol = _tolerance(b, fr)
    idx = np.flatnonzero(at_rest)
    for _ in range(4 * len(idx) + 2):
        qdd, f, v = _violation(M, b, mode, at_rest, fr, tol)
        worst = int(np.argmax(v))
        if v[worst] <= 0:
            return mode, qdd, f
        if mode[worst] == STUCK:
            mode[worst] = 1.0 if f[worst] > fr.hi[worst] else -1.0
        else:
            mode[worst] = STUCK
    # the active-set walk cycled: search every assignment of the joints at rest
    best, best_v = None, np.inf
    for combo in itertools.product((0.0, 1.0, -1.0), repeat=len(idx)):
        trial = mode.copy()
        trial[idx] = combo
        qdd, f, v = _violation(M, b, trial, at_rest, fr, tol)
        worst = float(v.max()) if n else 0.0
        if worst <= 0:
            return trial, qdd, f
        if worst < best_v:
            best, best_v = trial, worst
    if best is None:
        # every violation is NaN: the state is no longer finite (a diverging closed loop);
        # return NaN as the fixed-step plants do, for the caller's divergence check
        nan = np.full(n, np.nan)
        return mode, nan, nan.copy()
    qdd, f = constrained(M, b, best, fr)
    return best, qdd, f


_EPS = float(np.finfo(float).eps)


# -- fixed-step integration (the control loop's plant) --------------------------------


class Stepper:
    """RK4 steps of the stick-slip dynamics with a constant torque, events inside a step.

    ``step(q, qd, tau, h)`` advances one step of ``h`` s: the stick-slip set is
    solved at the start (from the previous step's, ``modes``), one RK4 step is
    taken with it (``_rk4_fn``, one CasADi call), and if a slipping joint's
    velocity changed sign or a stuck joint's holding torque left its bounds
    during the step, the earliest such event is located by bisection on the
    step length, the state is advanced to it (the joint's velocity set to
    zero), the set solved again and the rest of the step taken the same way.
    """

    def __init__(self, robot: Robot, gravity: np.ndarray) -> None:
        self.n = robot.n
        self.fr = Bounds.of(robot)
        self.g = np.array(gravity, dtype=float)
        self._terms = _Terms(robot, gravity)
        self._rk4 = _Buffer(_rk4_fn(robot))
        self._robot = robot
        self._fused: dict = {}
        self.mode = None

    def reset(self) -> None:
        self.mode = None

    def _advance(self, q, qd, tau, mode, h):
        w = (mode == STUCK).astype(float)
        s = np.where(mode < 0, -1.0, 1.0)
        q1, qd1, f1 = self._rk4(q, qd, tau, w, s, self.g, h)
        return q1.copy(), qd1.copy(), f1.copy()

    def _crossing(self, qd1, f1, mode) -> float:
        """The largest event function at the end state (> 0: an event in the step)."""
        fr = self.fr
        slip = (mode != STUCK) & fr.dry
        held = mode == STUCK
        g1 = np.where(slip, -mode * qd1, -np.inf)
        g2 = np.where(held, np.maximum(f1 - fr.hi, fr.lo - f1) - fr.tol, -np.inf)
        return float(max(g1.max(), g2.max()))

    def _modes(self, q, qd, tau, guess):
        if not np.any(self.fr.dry & (qd == 0)):  # every joint moving: nothing to solve
            return np.where(self.fr.dry, np.sign(qd), 1.0)
        self._terms(q, qd, tau)
        return modes(self._terms.M, self._terms.b, qd, self.fr, guess)[0]

    def advance(self, q, qd, tau, dt: float, m: int):
        """``m`` steps of ``dt / m`` s: one fused CasADi call when no event occurs in
        them (the usual case), else step by step with the events located."""
        mode = self._modes(q, qd, tau, self.mode)
        key = m
        if key not in self._fused:
            self._fused[key] = _Buffer(_fused_fn(self._robot, m))
        w = (mode == STUCK).astype(float)
        s = np.where(mode < 0, -1.0, 1.0)
        q1, qd1, event = self._fused[key](q, qd, tau, w, s, self.g, dt / m)
        if event[0] <= 0:
            self.mode = mode
            return q1.copy(), qd1.copy()
        h = dt / m
        for _ in range(m):
            q, qd = self.step(q, qd, tau, h)
        return q, qd

    def step(self, q, qd, tau, h: float, max_events: int = 16):
        """One step of ``h`` s from ``(q, qd)`` (n,) under ``tau`` (n,); returns ``(q, qd)``."""
        fr = self.fr
        rest = h
        guess = self.mode
        for _ in range(max_events):
            mode = self._modes(q, qd, tau, guess)
            q1, qd1, f1 = self._advance(q, qd, tau, mode, rest)
            if self._crossing(qd1, f1, mode) <= 0:
                self.mode = mode
                return q1, qd1
            lo, hi = 0.0, rest  # an event lies in (lo, hi]: bisect on the step length
            while hi - lo > 1e-12 * h:
                mid = 0.5 * (lo + hi)
                qm, qdm, fm = self._advance(q, qd, tau, mode, mid)
                if self._crossing(qdm, fm, mode) > 0:
                    hi, q1, qd1, f1 = mid, qm, qdm, fm
                else:
                    lo = mid
            q, qd = q1, qd1
            guess = mode.copy()
            crossed = (mode != STUCK) & fr.dry & (mode * qd <= 0)
            qd = np.where(crossed, 0.0, qd)
            guess[crossed] = STUCK
            held = mode == STUCK
            guess = np.where(held & (f1 > fr.hi + fr.tol), 1.0, guess)
            guess = np.where(held & (f1 < fr.lo - fr.tol), -1.0, guess)
            rest -= hi
            if rest <= 1e-12 * h:
                self.mode = self._modes(q, qd, tau, guess)
                return q, qd
        # too many events in one step (a Zeno-like cascade): finish it in the last set
        mode = self._modes(q, qd, tau, guess)
        q1, qd1, _ = self._advance(q, qd, tau, mode, rest)
        self.mode = mode
        return q1, qd1
