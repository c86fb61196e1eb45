"""Event-driven integration of the stick-slip dynamics (``trajdyn.fdyn`` with dry friction).

Within a phase the set of stuck joints is fixed (``trajdyn.stickslip.modes``) and the
dynamics are smooth, so an adaptive SciPy integrator takes its normal steps; a phase
ends at an event: a slipping joint's velocity reaching zero, or a stuck joint's
holding torque reaching a bound. The event functions are compared at points of each
step no more than ``EVENT_GAP`` of it apart and a sign change is located by Brent's
method (the model and the argument are in ``trajdyn.stickslip``'s docstring).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.integrate
from scipy.integrate import OdeSolver
from scipy.optimize import brentq

from trajdyn.robot import Robot
from trajdyn.stickslip import _EPS, STUCK, Bounds, _Terms, _tolerance, constrained, modes

#: The largest gap, as a fraction of the step, between two points of a step at
#: which the event functions are compared. An event function that dips below
#: zero and back inside one step (a holding torque that passes its bound for
#: part of a long, smooth step) changes sign between two such points, where it
#: is then located; SciPy's ``solve_ivp`` compares only the step's ends.
#: DifferentialEquations.jl's ``ContinuousCallback`` samples its interpolant
#: the same way (``interp_points = 10``). The points are the solver's stages,
#: and points of the dense output where two stages are further apart: DOP853,
#: ``fdyn``'s default, has none further apart than 4/15 of the step, so that it
#: pays no extra evaluation.
EVENT_GAP = 0.3


def _solver_class(method: str) -> type[OdeSolver]:
    cls = getattr(scipy.integrate, method, None) if isinstance(method, str) else None
    if not (isinstance(cls, type) and issubclass(cls, OdeSolver)) or cls is OdeSolver:
        raise ValueError(
            f"method: expected a SciPy solver name (RK45, RK23, DOP853, Radau, BDF, LSODA), "
            f"got {method!r}"
        )
    return cls


class _Output:
    """The states ``integrate`` returns: at ``t_eval`` (from each step's dense
    output), or at the integrator's steps and the events."""

    def __init__(self, t_eval: np.ndarray | None, T: float) -> None:
        if t_eval is not None:
            t_eval = np.atleast_1d(np.asarray(t_eval, dtype=float))
            if t_eval.ndim != 1:
                raise ValueError(f"t_eval: expected a 1-D array of times, got {t_eval.shape}")
            if t_eval.size and (t_eval[0] < 0.0 or t_eval[-1] > T or np.any(np.diff(t_eval) <= 0)):
                raise ValueError(f"t_eval: expected increasing times in [0, T = {T:g}] s")
        self.t_eval = t_eval
        self.next = 0
        self.ts: list[np.ndarray] = []
        self.ys: list[np.ndarray] = []

    def point(self, t: float, x: np.ndarray) -> None:
        """A state the integration passes through exactly (the start, an event)."""
        if self.t_eval is None:
            self.ts.append(np.array([t]))
            self.ys.append(x[:, None].copy())
        elif self.next < self.t_eval.size and self.t_eval[self.next] <= t:
            self.ts.append(np.array([t]))
            self.ys.append(x[:, None].copy())
            self.next += 1

    def step(self, t: float, x: np.ndarray, sol: Callable, *, event: bool = False) -> None:
        """A step ending at ``t`` in ``x``; ``sol`` its dense output; ``event``: the
        step ends at an event, whose state follows as a ``point``."""
        if self.t_eval is None:
            if not event:
                self.point(t, x)
            return
        stop = int(np.searchsorted(self.t_eval, t, side="right"))
        if stop > self.next:
            tk = self.t_eval[self.next : stop]
            self.ts.append(tk)
            self.ys.append(np.asarray(sol(tk)).reshape(x.size, tk.size))
            self.next = stop

    def result(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.concatenate(self.ts) if self.ts else np.zeros(0)
        y = np.concatenate(self.ys, axis=1) if self.ys else np.zeros((2 * n, 0))
        return t, y[:n].T, y[n:].T


def integrate(
    robot: Robot,
    T: float,
    q0: np.ndarray,
    qd0: np.ndarray,
    torque_fn: Callable[[float, np.ndarray, np.ndarray], np.ndarray],
    gravity: np.ndarray,
    *,
    t_eval: np.ndarray | None,
    rtol: float,
    atol: float,
    method: str,
    max_evaluations: int,
    on_limit: Callable[[float], Exception],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Event-driven stick-slip integration over [0, T] with a SciPy ``OdeSolver``.

    ``torque_fn(t, q, qd) -> (n,)`` checked by the caller; ``on_limit(t)`` the
    exception to raise once ``max_evaluations`` right-hand sides (all phases
    together) are spent. Returns times (K,), q (K, n), qd (K, n) as ``fdyn``.

    Each phase (``_phase``) is integrated step by step with the solver; its
    event functions (``_Events``) are compared at points of each step no more
    than ``EVENT_GAP`` of it apart, and the first sign change is located with
    Brent's method, as ``solve_ivp`` locates one between a step's ends.

    Every phase advances: the set that ``modes`` solves at an event is
    consistent there, so each event function of the next phase starts
    positive (a moving joint's ``s qd``, a released joint's ``s qdd``, which
    ``modes`` requires strictly) or non-negative (a holding torque within its
    bound's tolerance). Only a holding torque exactly at the tolerance's edge
    starts at zero, and if it goes on growing its phase ends at once with the
    joint released, accelerating; that phase then advances. A negative start
    (an inconsistent set) raises ``RuntimeError``.
    """
    n = robot.n
    fr = Bounds.of(robot)
    terms = _Terms(robot, gravity)
    solver_cls = _solver_class(method)
    out = _Output(t_eval, T)
    count = 0

    def evaluate(t: float, x: np.ndarray, mode: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nonlocal count
        count += 1
        if count > max_evaluations:
            raise on_limit(t)
        q, qd = x[:n], x[n:]
        terms(q, qd, torque_fn(t, q, qd))
        return constrained(terms.M, terms.b, mode, fr)

    t0, x = 0.0, np.concatenate([q0, qd0]).astype(float)
    terms(x[:n], x[n:], torque_fn(0.0, x[:n], x[n:]))
    mode, qdd0, _ = modes(terms.M, terms.b, x[n:], fr)
    tol = _tolerance(terms.b, fr)
    out.point(0.0, x)
    while t0 < T:
        cache: dict = {}

        def forces(t: float, x: np.ndarray, mode: np.ndarray = mode, cache: dict = cache):
            key = (t, x.tobytes())
            if key not in cache:
                cache.clear()
                cache[key] = evaluate(t, x, mode)
            return cache[key]

        def rhs(t: float, x: np.ndarray, mode: np.ndarray = mode) -> np.ndarray:
            qdd, _ = forces(t, x)
            qd = np.where(mode == STUCK, 0.0, x[n:])
            return np.concatenate([qd, qdd])

        events = _Events(mode, x[n:], qdd0, t0, fr, tol, forces)
        te, x, k = _phase(rhs, events, t0, x, T, solver_cls, rtol, atol, out)
        if k is None:
            break
        guess = mode.copy()
        slipping, stuck = events.slipping, events.stuck
        if k < len(slipping):
            i = slipping[k]
            x[n + i] = 0.0  # the velocity reached zero: the joint may stick here
            guess[i] = STUCK
        else:
            j, side = divmod(k - len(slipping), 2)
            guess[stuck[j]] = 1.0 if side == 0 else -1.0
        out.point(te, x)
        t0 = te
        terms(x[:n], x[n:], torque_fn(te, x[:n], x[n:]))
        mode, qdd0, _ = modes(terms.M, terms.b, x[n:], fr, guess)
        tol = _tolerance(terms.b, fr)
    return out.result(n)


class _Events:
    """The event functions of one phase, all at once: ``(t, x) -> g`` (E,); a
    component reaching zero from above ends the phase.

    ``slipping`` (S,): the slipping joints with dry friction, one function each:
    ``s qd_i``, or for a joint released from rest at ``t0`` its mean
    acceleration since, ``s qd_i / (t - t0)`` (``s qdd_i`` at ``t0``), which is
    positive at the release where ``s qd_i`` is zero: its first zero after
    ``t0`` is the velocity's. ``stuck`` (K,): the stuck joints, two functions
    each, ``hi + tol - f_i`` and ``f_i - lo + tol`` (the holding torque's
    margins to the bounds, ``tol`` as ``modes`` judged the phase's set).
    """

    def __init__(self, mode, qd0, qdd0, t0, fr: Bounds, tol: float, forces: Callable) -> None:
        self.slipping = np.flatnonzero((mode != STUCK) & fr.dry)
        self.stuck = np.flatnonzero(mode == STUCK)
        self.s = mode[self.slipping]
        self.released = qd0[self.slipping] == 0.0
        self.qdd0 = qdd0[self.slipping]
        self.t0, self.forces = t0, forces
        self.n = qd0.size
        self.size = self.slipping.size + 2 * self.stuck.size
        self._velocity = qd0.size + self.slipping
        self._hi = fr.hi[self.stuck] + tol
        self._lo = fr.lo[self.stuck] - tol
        self._any_released = bool(self.released.any())

    def __call__(self, t: float, x: np.ndarray) -> np.ndarray:
        S = self.slipping.size
        g = np.empty(self.size)
        v = x[self._velocity]
        if self._any_released:
            if t > self.t0:
                v = np.where(self.released, v / (t - self.t0), v)
            else:
                v = np.where(self.released, self.qdd0, v)
        g[:S] = self.s * v
        if self.stuck.size:
            f = self.forces(t, x)[1][self.stuck]
            g[S::2] = self._hi - f
            g[S + 1 :: 2] = f - self._lo
        return g

    def joint(self, k: int) -> int:
        """The joint of event function ``k``."""
        S = self.slipping.size
        return int(self.slipping[k] if k < S else self.stuck[(k - S) // 2])


def _phase(fun, events: _Events, t0: float, x0: np.ndarray, T: float, solver_cls, rtol, atol, out):
    """Integrate one phase from ``(t0, x0)`` to ``T`` or its earliest event.

    Returns ``(t, x, k)``: the end, its state and the index of the event that
    ended the phase (``None`` at ``T``); the steps go to ``out``. Within a
    step the event functions are compared at the solver's own evaluations
    (its stages: free, the forces are at hand) and, where those leave a gap of
    more than ``EVENT_GAP`` of the step, at points of the dense output; a sign
    change seen at a stage is confirmed on the dense output, and the first
    confirmed one is located there by Brent's method.
    """
    seen: list[tuple[float, np.ndarray]] = []

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        dx = fun(t, x)
        if events.size:
            seen.append((t, events(t, x)))
        return dx

    solver = solver_cls(rhs, t0, x0, T, rtol=rtol, atol=atol)
    left = events(t0, x0) if events.size else None  # exact: on the solution
    if events.size and np.any(left < 0):  # see ``integrate``: the set is consistent
        k = int(np.argmin(left))
        raise RuntimeError(
            f"fdyn: the stick-slip set at t = {t0:.6g} s is inconsistent at joint "
            f"{events.joint(k) + 1} (event function {left[k]:.3g} < 0)"
        )
    while True:
        seen.clear()
        message = solver.step()
        if solver.status == "failed":
            raise RuntimeError(f"fdyn: integration failed: {message}")
        ta, tb = solver.t_old, solver.t
        dense = _Dense(solver)
        if events.size:
            hit, left = _first_event(events, seen, ta, tb, solver.y, left, dense)
            if hit is not None:
                te, k = hit
                xe = dense(te)
                out.step(te, xe, dense, event=True)
                return te, xe.copy(), k
        out.step(tb, solver.y, dense)
        if solver.status == "finished":
            return tb, solver.y.copy(), None


class _Dense:
    """A step's dense output, made on first use."""

    def __init__(self, solver: OdeSolver) -> None:
        self._solver, self._sol = solver, None

    def __call__(self, t):
        if self._sol is None:
            self._sol = self._solver.dense_output()
        return self._sol(t)


def _down(g0: np.ndarray, g1: np.ndarray) -> np.ndarray:
    """Components that reach zero from above between two points."""
    return (g0 >= 0) & (g1 <= 0) & ((g0 > 0) | (g1 < 0))


def _first_event(events: _Events, seen, ta, tb, yb, left, dense):
    """The step's first event ``(t, k)`` (or ``None``) and the event functions at ``tb``.

    ``seen``: ``(t, g)`` at the solver's evaluations in the step (at its stage
    states, which approximate the solution: a sign change there is checked on
    the dense output); ``left``: the event functions on the solution at ``ta``.
    """
    g_end = events(tb, yb)
    pts = sorted((r for r in seen if ta < r[0] < tb), key=lambda r: r[0])
    pts.append((tb, g_end))
    gap = EVENT_GAP * (tb - ta)
    t_left, prev, t_prev = ta, left, ta
    for t, g in pts:
        fill = int(np.ceil((t - t_prev) / gap - 1e-9)) - 1
        for tf in t_prev + (t - t_prev) * np.arange(1, fill + 1) / (fill + 1):
            gf = events(tf, dense(tf))
            if _down(left, gf).any():
                return _locate(events, dense, t_left, tf, left, gf), g_end
            t_left, left, prev = tf, gf, gf
        if g.min() <= 0 and (_down(prev, g).any() or _down(left, g).any()):
            exact = g if t == tb else events(t, dense(t))
            if _down(left, exact).any():
                return _locate(events, dense, t_left, t, left, exact), g_end
            t_left, left = t, exact
        prev, t_prev = g, t
    return None, g_end


def _locate(events: _Events, dense, a: float, b: float, ga: np.ndarray, gb: np.ndarray):
    """The earliest zero in ``[a, b]`` of the components that change sign there."""
    hits = []
    for k in np.flatnonzero(_down(ga, gb)):
        fk = lambda t, k=k: events(t, dense(t))[k]  # noqa: E731
        # the ends' values again, from the dense output (equal to ``ga``, ``gb`` but for
        # rounding, which can only put the zero at an end)
        if fk(a) <= 0:
            hits.append((a, int(k)))
        elif fk(b) >= 0:
            hits.append((b, int(k)))
        else:
            hits.append((brentq(fk, a, b, xtol=4 * _EPS, rtol=4 * _EPS), int(k)))
    return min(hits)
