"""Gain tuning with python-control: from a per-joint specification to Kp, Kd, checked.

The error dynamics every controller here is tuned for is the double integrator
``e'' = v`` closed by ``v = -Kp e - Kd e'`` (exact for computed torque with a
perfect model; for ``PDGravity`` multiply by the joint inertia). With
``Kp = wn^2`` and ``Kd = 2 zeta wn`` an initial error decays as the standard
second-order system ``wn^2 / (s^2 + 2 zeta wn s + wn^2)`` recovers: the
step response of that transfer function is ``1 - e(t)/e(0)``, and that is
what ``step_info`` measures here (rise time, settling time, overshoot). The
loop ``L(s) = (Kd s + Kp) / s^2`` gives the margins.

- ``gains(n, wn=, zeta=)`` (or ``bandwidth=``, or ``settling_time=`` and
  ``overshoot=``; ``method="place"`` or ``"lqr"``) -> ``Gains`` with a
  per-joint report from python-control beside the analytic values;
- ``discrete(Kp, Kd, dt)`` and ``max_stable_wn(zeta, dt)``: the sampled loop
  at control period dt (zero-order hold, optionally a delay of whole periods);
- integral action (``gains(..., integral=True)``): PID error dynamics
  ``e'' + Kd e' + Kp e + Ki z = 0``, ``z' = e``, with the poles of
  ``(s + p)(s^2 + 2 zeta wn s + wn^2)``, i.e. ``Kd = 2 zeta wn + p``,
  ``Kp = wn^2 + 2 zeta wn p``, ``Ki = p wn^2`` (``control.acker`` on the
  integrator-augmented double integrator); an initial error then decays as
  ``s (s + Kd) / (s^3 + Kd s^2 + Kp s + Ki)`` and a constant load leaves no
  steady-state error (it decays with the slowest pole). The loop
  ``L(s) = (Kd s^2 + Kp s + Ki) / s^3`` gives the margins; ``discrete`` and
  ``max_stable_wn`` take the integrator too;
- ``plant_variations(robot, ...)`` and ``robust(model, trajectory, candidates,
  ...)``: simulate the planned trajectory on each plant variant under each
  candidate and pick the gains with the smallest worst-case tracking error that
  keep the torque inside the limits (in ``controllers.robust``, reachable from
  here as before).
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
from scipy.optimize import brentq

from controllers.base import per_joint
from trajdyn.robot import Robot

_A = np.array([[0.0, 1.0], [0.0, 0.0]])
_B = np.array([[0.0], [1.0]])


# ---------------------------------------------------------------- analytic values


def zeta_from_overshoot(overshoot: float) -> float:
    """Damping ratio of the second-order system with this overshoot (percent, 0 < os < 100)."""
    if not 0 < overshoot < 100:
        raise ValueError(f"overshoot: expected a percentage in (0, 100), got {overshoot!r}")
    x = math.log(overshoot / 100.0)
    return -x / math.sqrt(math.pi**2 + x * x)


def bandwidth_factor(zeta: float) -> float:
    """wb / wn of ``wn^2 / (s^2 + 2 zeta wn s + wn^2)`` (-3 dB bandwidth)."""
    z2 = zeta * zeta
    return math.sqrt(1 - 2 * z2 + math.sqrt(4 * z2 * z2 - 4 * z2 + 2))


def _error(t: np.ndarray | float, wn: float, zeta: float) -> np.ndarray:
    """``e(t) / e(0)`` = 1 - the step response, closed form."""
    t = np.asarray(t, dtype=float)
    if abs(zeta - 1.0) < 1e-9:
        return np.exp(-wn * t) * (1 + wn * t)
    if zeta < 1:
        wd = wn * math.sqrt(1 - zeta * zeta)
        return np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    r = math.sqrt(zeta * zeta - 1)
    p1, p2 = -wn * (zeta - r), -wn * (zeta + r)
    return (p2 * np.exp(p1 * t) - p1 * np.exp(p2 * t)) / (p2 - p1)


def analytic_step(wn: float, zeta: float, threshold: float = 0.02) -> dict:
    """Exact step-response figures of ``wn^2 / (s^2 + 2 zeta wn s + wn^2)``.

    ``overshoot`` (percent) and ``peak_time`` in closed form; ``settling_time``
    (the last time |y - 1| = threshold) and ``rise_time`` (10 % to 90 %) as the
    roots of the closed-form response, not the ``4 / (zeta wn)`` rule of thumb
    (also given, as ``settling_time_approx``).
    """
    if zeta < 1:
        s = math.sqrt(1 - zeta * zeta)
        overshoot = 100 * math.exp(-math.pi * zeta / s)
        peak_time = math.pi / (wn * s)
        # the envelope exp(-zeta wn t) / s bounds |y - 1|: nothing settles later than this
        t_env = -math.log(threshold * s) / (zeta * wn)
    else:
        overshoot, peak_time = 0.0, math.inf
        t_env = 10 * (zeta + 1) / wn
        while abs(_error(t_env, wn, zeta)) > threshold:
            t_env *= 2
    t = np.linspace(0.0, t_env, 20001)
    f = np.abs(_error(t, wn, zeta)) - threshold
    above = np.flatnonzero(f > 0)
    k = above[-1]
    g = lambda x: abs(float(_error(x, wn, zeta))) - threshold  # noqa: E731
    ts = brentq(g, t[k], t[min(k + 1, t.size - 1)], xtol=1e-14) if k + 1 < t.size else t_env

    def crossing(level: float) -> float:
        y = 1 - _error(t, wn, zeta)
        j = int(np.argmax(y >= level))
        return brentq(lambda x: 1 - float(_error(x, wn, zeta)) - level, t[j - 1], t[j])

    return {
        "overshoot": overshoot,
        "peak_time": peak_time,
        "settling_time": float(ts),
        "settling_time_approx": 4.0 / (zeta * wn),
        "rise_time": crossing(0.9) - crossing(0.1),
    }


# ---------------------------------------------------------------- gains from a spec


@dataclass
class Gains:
    """Per-joint gains of the error dynamics and what python-control measures on them.

    ``Kp`` (1/s^2), ``Kd`` (1/s): (n,); ``wn``, ``zeta``: the closed loop's
    natural frequency and damping; ``report``: one dict per joint with
    python-control's ``step_info`` (``rise_time``, ``settling_time``,
    ``overshoot`` in percent, ``peak_time``), the ``analytic`` values, the
    ``margins`` of L(s) = (Kd s + Kp)/s^2 (gain margin, phase margin in
    degrees, crossover frequency) and, with ``dt``, the ``discrete`` view.
    Iterating gives ``Kp, Kd`` (``ComputedTorque(robot, *gains)``). With
    integral action ``Ki`` (1/s^3, (n,)) and ``integral_pole`` (p, rad/s)
    are set (``ComputedTorque(robot, *gains, Ki=gains.Ki, dt=dt)``); else None.
    ``damping``: the joints' ``B / M`` (1/s, (n,)) the gains were placed for, or None.
    """

    Kp: np.ndarray
    Kd: np.ndarray
    wn: np.ndarray
    zeta: np.ndarray
    method: str = "place"
    report: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    Ki: np.ndarray | None = None
    integral_pole: np.ndarray | None = None
    damping: np.ndarray | None = None

    @property
    def integral(self) -> bool:
        """Whether these gains have integral action."""
        return self.Ki is not None and bool(np.any(self.Ki > 0))

    def __iter__(self) -> Iterator[np.ndarray]:
        yield self.Kp
        yield self.Kd

    def table(self) -> str:
        """One line per joint: gains, then python-control's figures beside the analytic ones."""
        head = (
            f"{'joint':>5} {'Kp':>9} {'Kd':>7} {'wn':>7} {'zeta':>5} | {'overshoot %':>15} "
            f"| {'settling s':>17} | {'rise s':>17} | {'PM deg':>6}"
        )
        sub = f"{'':>38}| {'meas.':>7} {'exact':>7} | {'meas.':>8} {'exact':>8} "
        lines = [head, sub + f"| {'meas.':>8} {'exact':>8} |"]
        if self.integral:
            lines[0] += f" {'Ki':>9} {'p':>6}"
        for j, r in enumerate(self.report):
            a = r["analytic"]
            line = (
                f"{j + 1:>5} {self.Kp[j]:>9.4g} {self.Kd[j]:>7.4g} {r['wn']:>7.4g} "
                f"{r['zeta']:>5.2f} | {r['overshoot']:>7.3f} {a['overshoot']:>7.3f} "
                f"| {r['settling_time']:>8.4f} {a['settling_time']:>8.4f} "
                f"| {r['rise_time']:>8.4f} {a['rise_time']:>8.4f} "
                f"| {r['margins']['phase_margin_deg']:>6.1f}"
            )
            if self.integral:
                line += f" {self.Ki[j]:>9.4g} {self.integral_pole[j]:>6.3g}"
            if "discrete" in r:
                d = r["discrete"]
                ok = "stable" if d["stable"][0] else "UNSTABLE"
                line += f"  dt={d['dt']:g}: rho={d['spectral_radius'][0]:.5f} {ok}"
            lines.append(line)
        lines.extend(self.notes)
        return "\n".join(lines)

    def torque_gains(self, inertia: Any) -> tuple[np.ndarray, np.ndarray]:
        """``PDGravity`` gains for these error dynamics: Kp, Kd times the joint inertia
        (``Ki`` likewise: ``m * gains.Ki``).

        ``inertia``: (n,) effective joint inertias (e.g. ``diag M(q)`` at a typical q).
        """
        m = per_joint(inertia, self.Kp.size, "inertia")
        return m * self.Kp, m * self.Kd


def spec(
    n: int,
    *,
    wn: Any = None,
    zeta: Any = None,
    bandwidth: Any = None,
    settling_time: Any = None,
    overshoot: Any = None,
    threshold: float = 0.02,
) -> tuple[np.ndarray, np.ndarray]:
    """(wn, zeta) per joint from one of: ``wn`` and ``zeta``; ``bandwidth`` (rad/s, -3 dB)
    and ``zeta``; ``settling_time`` (s, to ``threshold``) and ``overshoot`` (percent)."""
    if settling_time is not None or overshoot is not None:
        if settling_time is None or overshoot is None or wn is not None or bandwidth is not None:
            raise ValueError("spec: give settling_time together with overshoot, and nothing else")
        ts = per_joint(settling_time, n, "settling_time")
        os_ = per_joint(overshoot, n, "overshoot")
        z = np.array([zeta_from_overshoot(x) for x in os_])
        # exact: settling time scales as 1 / wn, so compute it at wn = 1 and rescale
        wn_ = np.array([analytic_step(1.0, zi, threshold)["settling_time"] for zi in z]) / ts
        return wn_, z
    if zeta is None:
        raise ValueError("spec: zeta is required with wn or bandwidth")
    z = per_joint(zeta, n, "zeta")
    if (wn is None) == (bandwidth is None):
        raise ValueError("spec: give exactly one of wn and bandwidth")
    if wn is not None:
        return per_joint(wn, n, "wn"), z
    wb = per_joint(bandwidth, n, "bandwidth")
    return wb / np.array([bandwidth_factor(x) for x in z]), z


def gains(
    n: int,
    *,
    wn: Any = None,
    zeta: Any = None,
    bandwidth: Any = None,
    settling_time: Any = None,
    overshoot: Any = None,
    method: str = "place",
    dt: float | None = None,
    delay: int = 0,
    threshold: float = 0.02,
    report: bool = True,
    integral: bool = False,
    integral_pole: Any = None,
    damping: Any = None,
) -> Gains:
    """Kp, Kd (and Ki) for ``n`` joints from a specification (see ``spec``), checked.

    ``method="place"``: pole placement on the double integrator (``control.place``
    with the poles of ``s^2 + 2 zeta wn s + wn^2``); ``"lqr"``: ``control.lqr``
    with ``Q = diag(wn^4, wn^2 (4 zeta^2 - 2))``, ``R = 1``, whose optimum is the
    same gains; LQR cannot give zeta < 1/sqrt(2) on a double integrator, so there
    the velocity weight is 0 and the achieved zeta (0.707) is reported in
    ``notes``. ``dt``: also report the sampled loop (``discrete``).

    ``integral=True``: PID, a third real pole at ``-integral_pole`` (rad/s,
    scalar or (n,); default ``wn / 2``: a load is gone within ~4 / p while Kp
    and Kd grow only by ``1 + zeta``, ``1 + 1 / (4 zeta)``); Kp, Kd, Ki from
    ``control.acker`` on ``[z, e, e']`` (module docstring; ``method="place"``
    only).

    ``damping`` a (1/s, scalar or (n,); default none): each joint's own viscous
    rate ``B / M`` (``joint_damping``). Under the controllers' reference-velocity
    feedforward the plant's damping stays in the error dynamics,
    ``e'' + (Kd + a) e' + Kp e = 0``; the gains are placed on that loop for the
    poles of ``s^2 + (2 zeta wn + a) s + wn (wn + a)``, i.e. ``Kd = 2 zeta wn``
    and ``Kp = wn (wn + a)`` (zeta = 1: poles at ``-wn`` and ``-(wn + a)``),
    so the slow pole stays at the spec's ``wn`` however large ``a`` is (issue
    15: the xArm7's wrist, a = 1.4e4 /s, has e' damped at 0.028 /s with
    ``Kp = wn^2``: no position feedback left); with the integral the third pole
    multiplies that. ``a = 0`` is the double integrator (the gains unchanged).
    ``discrete`` checks the sampled loop with ``a`` exactly.
    """
    if damping is not None:
        a = per_joint(damping, n, "damping", positive=False)
        if np.any(a < 0):
            raise ValueError(f"damping: expected non-negative rates, got {a.tolist()}")
        if method != "place":
            raise ValueError(f"method: damping-aware gains are placed with 'place', got {method!r}")
        if np.any(a > 0):
            return _damped_gains(
                n, a, integral, integral_pole, dt, delay, threshold, report,
                wn=wn, zeta=zeta, bandwidth=bandwidth, settling_time=settling_time,
                overshoot=overshoot,
            )  # fmt: skip
    wn_, z = spec(
        n,
        wn=wn,
        zeta=zeta,
        bandwidth=bandwidth,
        settling_time=settling_time,
        overshoot=overshoot,
        threshold=threshold,
    )
    if integral:
        if method != "place":
            raise ValueError(f"method: integral action is placed with 'place', got {method!r}")
        return _pid_gains(n, wn_, z, integral_pole, dt, delay, threshold, report)
    Kp, Kd = np.zeros(n), np.zeros(n)
    notes = []
    for j in range(n):
        if method == "place":
            poles = np.roots([1.0, 2 * z[j] * wn_[j], wn_[j] ** 2])
            if abs(poles[0] - poles[1]) < 1e-9 * wn_[j]:  # place needs distinct poles
                K = np.array([[wn_[j] ** 2, 2 * wn_[j]]])
            else:
                K = control.place(_A, _B, poles)
        elif method == "lqr":
            qv = wn_[j] ** 2 * (4 * z[j] ** 2 - 2)
            if qv < 0:
                notes.append(f"joint {j + 1}: LQR gives zeta >= 0.707; asked {z[j]:.3g}")
                qv = 0.0
            K, _, _ = control.lqr(_A, _B, np.diag([wn_[j] ** 4, qv]), np.eye(1))
        else:
            raise ValueError(f"method: expected 'place' or 'lqr', got {method!r}")
        Kp[j], Kd[j] = float(K[0, 0]), float(K[0, 1])
    wn_out = np.sqrt(Kp)
    z_out = Kd / (2 * wn_out)
    g = Gains(Kp=Kp, Kd=Kd, wn=wn_out, zeta=z_out, method=method, notes=notes)
    if report:
        g.report = [check(Kp[j], Kd[j], dt=dt, delay=delay, threshold=threshold) for j in range(n)]
    return g


def joint_damping(robot: Robot, q: Any) -> np.ndarray:
    """Each joint's own viscous rate ``a_j = B_j / M_jj(q)`` (1/s, (n,)) at ``q`` (n,):
    ``B`` the joint-side damping ``G^2 B`` of the model, ``M`` its inertia (motor
    inertia included). For ``gains(..., damping=)``; 0 where a joint has none."""
    from trajdyn.chain import chain
    from trajdyn.dynamics import inertia

    B = np.asarray(chain(robot).B_visc, dtype=float)
    if not np.any(B):
        return np.zeros(robot.n)
    return B / np.diag(inertia(robot, np.asarray(q, dtype=float)))


def _damped_gains(
    n: int,
    a: np.ndarray,
    integral: bool,
    pole: Any,
    dt: float | None,
    delay: int,
    threshold: float,
    report: bool,
    **kw: Any,
) -> Gains:
    """``gains(..., damping=a)``: Ackermann placement on ``e'' = -a e' + u`` (and ``z' = e``)."""
    wn_, z = spec(n, threshold=threshold, **kw)
    p = (0.5 * wn_ if pole is None else per_joint(pole, n, "integral_pole")) if integral else None
    Kp, Kd, Ki = np.zeros(n), np.zeros(n), np.zeros(n)
    for j in range(n):
        quad = [1.0, 2 * z[j] * wn_[j] + a[j], wn_[j] * (wn_[j] + a[j])]
        poles = np.roots(quad)
        if integral:
            A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -a[j]]])  # [z, e, e']
            K = np.asarray(control.acker(A, [[0.0], [0.0], [1.0]], [*poles, -p[j]])).ravel()
            Ki[j], Kp[j], Kd[j] = (float(x) for x in K.real)
        else:
            A = np.array([[0.0, 1.0], [0.0, -a[j]]])
            K = np.asarray(control.acker(A, _B, poles)).ravel()
            Kp[j], Kd[j] = (float(x) for x in K.real)
    g = Gains(
        Kp=Kp, Kd=Kd, wn=wn_.copy(), zeta=z.copy(), method="place",
        Ki=Ki if integral else None, integral_pole=p, damping=a.copy(),
    )  # fmt: skip
    if report:
        g.report = [
            check(Kp[j], Kd[j], dt=dt, delay=delay, threshold=threshold, Ki=Ki[j], damping=a[j])
            for j in range(n)
        ]
        for j, r in enumerate(g.report):
            r["wn"], r["zeta"] = float(wn_[j]), float(z[j])
            if integral:
                r["integral_pole"] = float(p[j])
    return g


def _pid_gains(
    n: int,
    wn_: np.ndarray,
    z: np.ndarray,
    pole: Any,
    dt: float | None,
    delay: int,
    threshold: float,
    report: bool,
) -> Gains:
    """``gains(..., integral=True)``: pole placement on the integrator-augmented loop."""
    p = 0.5 * wn_ if pole is None else per_joint(pole, n, "integral_pole")
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])  # [z, e, e']
    B = np.array([[0.0], [0.0], [1.0]])
    Kp, Kd, Ki = np.zeros(n), np.zeros(n), np.zeros(n)
    for j in range(n):
        poles = np.concatenate([np.roots([1.0, 2 * z[j] * wn_[j], wn_[j] ** 2]), [-p[j]]])
        K = np.asarray(control.acker(A, B, poles)).ravel()  # Ackermann: repeated poles allowed
        Ki[j], Kp[j], Kd[j] = (float(x) for x in K.real)
    g = Gains(Kp=Kp, Kd=Kd, wn=wn_.copy(), zeta=z.copy(), method="place", Ki=Ki, integral_pole=p)
    if report:
        g.report = [
            check(Kp[j], Kd[j], dt=dt, delay=delay, threshold=threshold, Ki=Ki[j]) for j in range(n)
        ]
        for j, r in enumerate(g.report):  # the spec's quadratic factor, not sqrt(Kp)
            r["wn"], r["zeta"], r["integral_pole"] = float(wn_[j]), float(z[j]), float(p[j])
    return g


def _pid_step(Kp: float, Kd: float, Ki: float, threshold: float) -> dict:
    """Exact figures of ``y = 1 - e(t)/e(0)`` for the PID error dynamics (module docstring),
    from the matrix exponential of ``[z, e, e']`` (exact to round-off), for ``check``."""
    from scipy.linalg import expm

    Acl = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-Ki, -Kp, -Kd]])
    slow = float(np.min(-np.linalg.eigvals(Acl).real))
    if not slow > 0:
        raise ValueError(f"Kp, Kd, Ki: the loop is unstable ({Kp}, {Kd}, {Ki})")
    x0 = np.array([0.0, 1.0, 0.0])
    y = lambda t: 1.0 - float((expm(Acl * t) @ x0)[1])  # noqa: E731
    t_end = -math.log(threshold / 100) / slow
    N = 20001
    Phi = expm(Acl * (t_end / (N - 1)))
    X = np.empty((N, 3))
    X[0] = x0
    for k in range(1, N):
        X[k] = Phi @ X[k - 1]
    t = np.linspace(0.0, t_end, N)
    yy = 1.0 - X[:, 1]
    k = int(np.argmax(yy))
    f = np.abs(yy - 1.0) - threshold
    last = int(np.flatnonzero(f > 0)[-1])
    g = lambda x: abs(y(x) - 1.0) - threshold  # noqa: E731
    ts = brentq(g, t[last], t[last + 1], xtol=1e-14)

    def crossing(level: float) -> float:
        j = int(np.argmax(yy >= level))
        return brentq(lambda x: y(x) - level, t[j - 1], t[j], xtol=1e-14)

    return {
        "overshoot": max(0.0, 100.0 * (yy[k] - 1.0)),
        "peak_time": float(t[k]) if yy[k] > 1.0 else math.inf,
        "settling_time": float(ts),
        "rise_time": crossing(0.9) - crossing(0.1),
        "slowest_pole_rad_s": slow,
    }


def check(
    Kp: float,
    Kd: float,
    *,
    dt: float | None = None,
    delay: int = 0,
    threshold: float = 0.02,
    Ki: float = 0.0,
    damping: float = 0.0,
) -> dict:
    """python-control's view of one joint's loop, beside the analytic values.

    ``Ki`` > 0: the PID loop (module docstring); the "analytic" figures are then
    from the matrix exponential, and ``margins`` those of ``(Kd s^2 + Kp s + Ki)/s^3``.
    ``damping`` a (1/s): the joint's own damping on the error (``gains``); the
    continuous figures are then those of the loop ``e'' + (Kd + a) e' + Kp e``
    (the same closed loop as a double integrator with ``Kd + a``; its margins
    are that equivalent loop's), the discrete one is exact with ``a``.
    """
    a = float(damping)
    if not (a >= 0 and math.isfinite(a)):
        raise ValueError(f"damping: expected a non-negative rate, got {damping!r}")
    if a > 0:
        out = check(Kp, float(Kd) + a, dt=None, delay=delay, threshold=threshold, Ki=Ki)
        if dt is not None:
            out["discrete"] = discrete(Kp, Kd, dt, delay=delay, Ki=Ki, damping=a)
        out["damping"] = a
        return out
    Kp, Kd, Ki = float(Kp), float(Kd), float(Ki)
    if not (Kp > 0 and Kd > 0 and math.isfinite(Kp) and math.isfinite(Kd)):
        raise ValueError(f"Kp, Kd: expected positive gains, got {Kp}, {Kd}")
    if not (Ki >= 0 and math.isfinite(Ki)):
        raise ValueError(f"Ki: expected a non-negative gain, got {Ki}")
    if Ki > 0:
        return _check_pid(Kp, Kd, Ki, dt, delay, threshold)
    wn, zeta = math.sqrt(Kp), Kd / (2 * math.sqrt(Kp))
    ana = analytic_step(wn, zeta, threshold)
    T = np.linspace(0.0, 2.0 * ana["settling_time"], 10001)
    info = control.step_info(control.tf([Kp], [1.0, Kd, Kp]), T, SettlingTimeThreshold=threshold)
    loop = control.tf([Kd, Kp], [1.0, 0.0, 0.0])
    out = {"wn": wn, "zeta": zeta, **_figures(info, ana, loop)}
    if dt is not None:
        out["discrete"] = discrete(Kp, Kd, dt, delay=delay)
    return out


def _figures(info: dict, ana: dict, loop: Any) -> dict:
    """python-control's step figures (``info``), the analytic ones and the margins of
    the open ``loop``, as ``check`` reports them."""
    gm, pm, _, _, wgc, _ = control.stability_margins(loop)
    return {
        "rise_time": float(info["RiseTime"]),
        "settling_time": float(info["SettlingTime"]),
        "overshoot": float(info["Overshoot"]),
        "peak_time": float(info["PeakTime"]),
        "analytic": ana,
        "margins": {
            "gain_margin": float(gm),
            "phase_margin_deg": float(pm),
            "crossover_rad_s": float(wgc),
        },
    }


def _check_pid(
    Kp: float, Kd: float, Ki: float, dt: float | None, delay: int, threshold: float
) -> dict:
    # uniform gains repeat per joint: compute each distinct loop once
    return copy.deepcopy(_check_pid_cached(Kp, Kd, Ki, dt, delay, threshold))


@functools.lru_cache(maxsize=64)
def _check_pid_cached(
    Kp: float, Kd: float, Ki: float, dt: float | None, delay: int, threshold: float
) -> dict:
    ana = _pid_step(Kp, Kd, Ki, threshold)
    T = np.linspace(0.0, 2.0 * ana["settling_time"], 10001)
    den = [1.0, Kd, Kp, Ki]
    info = control.step_info(control.tf([Kp, Ki], den), T, SettlingTimeThreshold=threshold)
    out = {
        "wn": math.sqrt(Kp),
        "zeta": Kd / (2 * math.sqrt(Kp)),
        "Ki": Ki,
        "poles": np.roots(den).tolist(),
        **_figures(info, ana, control.tf([Kd, Kp, Ki], [1.0, 0, 0, 0])),
    }
    if dt is not None:
        out["discrete"] = discrete(Kp, Kd, dt, delay=delay, Ki=Ki)
    return out


# ---------------------------------------------------------------- discrete-time view


@functools.lru_cache(maxsize=64)
def _zoh(dt: float, damping: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``e'' = -a e' + u`` (the double integrator when ``a`` = 0) sampled with a
    zero-order hold (python-control's c2d)."""
    A = np.array([[0.0, 1.0], [0.0, -float(damping)]])
    sysd = control.c2d(control.ss(A, _B, np.eye(2), np.zeros((2, 1))), dt, "zoh")
    return np.asarray(sysd.A), np.asarray(sysd.B)


def _sampled_loop(
    Kp: float, Kd: float, dt: float, delay: int, Ki: float = 0.0, damping: float = 0.0
) -> np.ndarray:
    """The closed-loop matrix of the double integrator under sampled PD, ZOH, delayed.

    ``Ki`` > 0: PID with the controllers' integral, ``z_{k+1} = z_k + dt e_k``
    (the command of period k uses ``z_k``), the state gaining ``z``.
    ``damping`` a (1/s): the joint's own ``B / M`` acting on the error (the
    plant's damping under the controllers' reference-velocity feedforward),
    exact over the period, so ``a dt`` >> 1 (a stiff wrist) is modelled.
    """
    Ad, Bd = _zoh(float(dt), float(damping))
    if Ki > 0:
        # state [x (2); z; u_{k-d} .. u_{k-1}]: u_k = -(Kp x1 + Kd x2 + Ki z)
        N = 3 + delay
        Acl = np.zeros((N, N))
        Acl[:2, :2] = Ad
        Acl[2, 0], Acl[2, 2] = dt, 1.0
        K = np.array([Kp, Kd, Ki])
        if delay == 0:
            Acl[:2, :3] -= Bd @ K[None, :]
            return Acl
        Acl[:2, 3:4] = Bd
        for i in range(3, N - 1):
            Acl[i, i + 1] = 1.0
        Acl[N - 1, :3] = -K
        return Acl
    K = np.array([[Kp, Kd]])
    if delay == 0:
        return Ad - Bd @ K
    # state [x; u_{k-d}, ..., u_{k-1}]: the command computed now acts d periods later
    N = 2 + delay
    Acl = np.zeros((N, N))
    Acl[:2, :2] = Ad
    Acl[:2, 2:3] = Bd
    for i in range(2, N - 1):
        Acl[i, i + 1] = 1.0
    Acl[N - 1, :2] = -K
    return Acl


def discrete(
    Kp: Any, Kd: Any, dt: float, delay: int = 0, Ki: Any = 0.0, damping: Any = 0.0
) -> dict:
    """The sampled loop at control period ``dt`` (s), ZOH, ``delay`` whole periods
    (``Ki``: with the integral, as the controllers update it; ``damping``: each
    joint's ``a = B / M`` (1/s), the plant's own damping on the error, see
    ``gains``).

    Returns ``spectral_radius`` and ``stable`` per joint (lists), and the
    equivalent continuous ``wn``/``zeta`` of the dominant discrete poles.
    """
    dt = float(dt)
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt: expected a positive period, got {dt!r}")
    if int(delay) < 0:
        raise ValueError("delay: expected a non-negative number of periods")
    Kp_, Kd_ = np.atleast_1d(np.asarray(Kp, float)), np.atleast_1d(np.asarray(Kd, float))
    a_ = np.atleast_1d(np.asarray(damping, float))
    if not np.all(np.isfinite(a_) & (a_ >= 0)):
        raise ValueError(f"damping: expected non-negative finite rates, got {a_.tolist()}")
    Kp_, Kd_, Ki_, a_ = np.broadcast_arrays(Kp_, Kd_, np.atleast_1d(np.asarray(Ki, float)), a_)
    rho, wn_eq, z_eq = [], [], []
    for kp, kd, ki, a in zip(Kp_, Kd_, Ki_, a_, strict=True):
        eig = np.linalg.eigvals(_sampled_loop(kp, kd, dt, int(delay), float(ki), float(a)))
        r = float(np.abs(eig).max())
        rho.append(r)
        lam = eig[np.argmax(np.abs(eig))]
        s = np.log(complex(lam)) / dt if abs(lam) > 0 else complex(-np.inf)
        wn_eq.append(float(abs(s)))
        z_eq.append(float(-s.real / abs(s)) if abs(s) > 0 else 1.0)
    return {
        "dt": dt,
        "delay": int(delay),
        "spectral_radius": rho,
        "stable": [r < 1.0 for r in rho],
        "wn_equivalent": wn_eq,
        "zeta_equivalent": z_eq,
    }


def max_stable_wn(
    zeta: float, dt: float, delay: int = 0, integral_ratio: float | None = None
) -> float:
    """The largest wn (rad/s) with ``Kp = wn^2``, ``Kd = 2 zeta wn`` stable at period dt.

    ``integral_ratio`` r: the PID gains of ``gains(..., integral=True)`` with
    the third pole at ``p = r wn``.
    """
    if not zeta > 0:
        raise ValueError(f"zeta: expected a positive damping ratio, got {zeta!r}")
    r = 0.0 if integral_ratio is None else float(integral_ratio)
    if not r >= 0:
        raise ValueError(f"integral_ratio: expected a non-negative ratio, got {integral_ratio!r}")

    def rho(w: float) -> float:
        p = r * w
        A = _sampled_loop(w * w + 2 * zeta * w * p, 2 * zeta * w + p, dt, delay, p * w * w)
        return float(np.abs(np.linalg.eigvals(A)).max())

    lo, hi = 1e-3 / dt, 1e-3 / dt
    while rho(hi) < 1.0:
        lo, hi = hi, hi * 1.5
        if hi > 1e3 / dt:
            return math.inf
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if rho(mid) < 1.0 else (lo, mid)
    return lo


# robust tuning lives in controllers.robust; its names stay reachable from here
# (``tune.robust``, ``tune.plant_variations``, ...), loaded on first use: robust
# imports this module, so importing it here at the top would be circular
_ROBUST = (
    "PAYLOAD_FRACTION",
    "RobustResult",
    "TuningError",
    "candidates",
    "default_payload",
    "integral_twins",
    "plant_variations",
    "robust",
    "scaled",
    "with_payload",
)


def __getattr__(name: str) -> Any:
    if name in _ROBUST:
        from controllers import robust

        return getattr(robust, name)
    raise AttributeError(f"module 'controllers.tune' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_ROBUST])
