"""The sampled loop: the error dynamics under a zero-order hold at the control period."""

from __future__ import annotations

import functools
import math
from typing import Any

import control
import numpy as np

_B = np.array([[0.0], [1.0]])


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
