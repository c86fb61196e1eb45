"""Gains from a per-joint specification: pole placement (or LQR) on the error dynamics."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from controllers.laws.base import per_joint
from controllers.tune.analysis import check
from controllers.tune.responses import analytic_step, bandwidth_factor, zeta_from_overshoot
from trajdyn.robot import Robot

_A = np.array([[0.0, 1.0], [0.0, 0.0]])
_B = np.array([[0.0], [1.0]])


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
