"""python-control's view of one joint's loop, beside the closed-form figures."""

from __future__ import annotations

import copy
import functools
import math
from typing import Any

import control
import numpy as np

from controllers.tune.responses import analytic_step, pid_step
from controllers.tune.sampled import discrete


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
    ana = pid_step(Kp, Kd, Ki, threshold)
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
