"""Closed-form step-response figures of the tuned error dynamics.

``analytic_step``: the second-order loop ``wn^2 / (s^2 + 2 zeta wn s + wn^2)``
from its closed-form response; ``pid_step``: the third-order PID loop from the
matrix exponential. ``controllers.tune.check`` sets python-control's measured
figures beside these.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm
from scipy.optimize import brentq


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


def pid_step(Kp: float, Kd: float, Ki: float, threshold: float) -> dict:
    """Exact figures of ``y = 1 - e(t)/e(0)`` for the PID error dynamics (module docstring),
    from the matrix exponential of ``[z, e, e']`` (exact to round-off), for ``check``."""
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
