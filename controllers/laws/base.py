"""The controller interface: built once for a robot and gains, called every period.

``controller(q, qd, q_ref, qd_ref, qdd_ref) -> tau`` checks its arguments and
returns the joint torque command (n,). ``controller.compute(...)`` is the same
without checks, for loops that have validated the reference once (``simulate``
does). Neither raises inside the loop once built: a QP controller that cannot
solve falls back to a saturated computed-torque command and records it.

Each call records where its time went: ``last_dyn_ns`` (the one compiled
evaluation of the model and the control law, including the QP's data) and
``last_qp_ns`` (OSQP update, solve and the torque from its solution; 0 for the
non-QP controllers).

Integral action (``Ki`` > 0 on any joint, or task axis for ``TaskQP``): the
controller keeps ``integral`` (the integral of the position error, rad s,
forward Euler over the control period ``dt``), adds ``Ki * integral`` to its
law and updates it after each command by conditional integration
(``controllers.laws.integral``): an integrator stops for the period in which its
increment would push a saturated torque or a bound QP limit further out.
``integral_active`` says which integrated in the last period; ``reset()``
zeroes the integral.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from trajdyn._checks import positive as positive  # re-exported: one check for the project
from trajdyn.robot import Robot


def _vector(value: Any, n: int, name: str, what: str) -> np.ndarray:
    """``value`` as (n,) floats, a scalar broadcast to every joint; shape errors name ``name``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {what}") from None
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected a scalar or shape ({n},), got {arr.shape}")
    return arr.copy()


def per_joint(value: Any, n: int, name: str, positive: bool = True) -> np.ndarray:
    """A finite value per joint (scalar or (n,)), strictly positive unless ``positive=False``."""
    arr = _vector(value, n, name, f"a number or ({n},) numbers")
    if not np.all(np.isfinite(arr)) or (positive and np.any(arr <= 0)):
        kind = "positive finite" if positive else "finite"
        raise ValueError(f"{name}: expected {kind} values, got {arr.tolist()}")
    return arr


def gain_vector(value: Any, n: int, name: str) -> np.ndarray:
    """A strictly positive, finite gain: scalar or (n,), returned as (n,) floats."""
    return per_joint(value, n, name)


def limit_vector(value: Any, n: int, name: str, default: np.ndarray) -> np.ndarray:
    """A positive limit per joint (scalar or (n,)); inf allowed (no limit)."""
    if value is None:
        return np.asarray(default, dtype=float).copy()
    arr = _vector(value, n, name, "positive numbers")
    if np.any(np.isnan(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name}: limits must be positive, got {arr.tolist()}")
    return arr


def check_robot(robot: Any, name: str = "robot") -> Robot:
    if not isinstance(robot, Robot):
        raise ValueError(f"{name}: expected a trajdyn.Robot, got {type(robot).__name__}")
    return robot


class Controller:
    """Base class: subclasses set ``robot``, ``Kp``, ``Kd`` and implement ``compute``.

    ``robot`` is the controller's *model*; the plant it drives may differ.
    ``tau_max`` (n,): the torque limits the controller knows (inf where none).
    """

    robot: Robot
    Kp: np.ndarray
    Kd: np.ndarray
    tau_max: np.ndarray
    Ki: np.ndarray
    integral: np.ndarray
    integral_active: np.ndarray

    def __init__(self, robot: Robot, Kp: Any, Kd: Any, tau_max: Any = None) -> None:
        self.robot = check_robot(robot)
        n = robot.n
        self.n = n
        self.Kp = gain_vector(Kp, n, "Kp")
        self.Kd = gain_vector(Kd, n, "Kd")
        self.tau_max = limit_vector(tau_max, n, "tau_max", robot.tau_max)
        self._qlim = robot.qlim
        self.last_dyn_ns = 0
        self.last_qp_ns = 0
        self.fallbacks = 0
        self.last_status = "ok"
        self._set_integral(None, 0, None)

    def _set_integral(self, Ki: Any, m: int, dt: Any) -> None:
        """``Ki`` (m,) non-negative (None: no integral action), state zeroed."""
        self.Ki = np.zeros(m) if Ki is None else per_joint(Ki, m, "Ki", positive=False)
        if np.any(self.Ki < 0):
            raise ValueError(f"Ki: expected non-negative gains, got {self.Ki.tolist()}")
        self.has_integral = bool(np.any(self.Ki > 0))
        if self.has_integral and dt is None:
            raise ValueError("dt: the control period (s) is needed with integral action (Ki)")
        self.integral = np.zeros(m if self.has_integral else 0)
        self.integral_active = np.ones(self.integral.size, bool)

    def reset(self) -> None:
        """Forget the state kept between periods (counters, warm starts, the integral)."""
        self.fallbacks = 0
        self.last_status = "ok"
        self.integral[:] = 0.0
        self.integral_active[:] = True

    def __call__(self, q: Any, qd: Any, q_ref: Any, qd_ref: Any, qdd_ref: Any) -> np.ndarray:
        """Torque command (n,) for the measured ``q``, ``qd`` and the reference at this time.

        Raises ``ValueError`` for wrong shapes, non-finite values or a ``q_ref``
        outside the model's joint limits.
        """
        args = []
        for name, value in (("q", q), ("qd", qd), ("q_ref", q_ref), ("qd_ref", qd_ref)):
            args.append(_state(value, self.n, name))
        args.append(_state(qdd_ref, self.n, "qdd_ref"))
        check_reference(self._qlim, args[2][None], "q_ref")
        return self.compute(*args)

    def compute(
        self,
        q: np.ndarray,
        qd: np.ndarray,
        q_ref: np.ndarray,
        qd_ref: np.ndarray,
        qdd_ref: np.ndarray,
    ) -> np.ndarray:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.robot.name!r}, n={self.n})"


def _state(value: Any, n: int, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected ({n},) numbers, got {type(value).__name__}") from None
    if arr.shape != (n,):
        raise ValueError(f"{name}: expected shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or infinite values")
    return arr


def check_reference(qlim: np.ndarray, q_ref: np.ndarray, name: str, tol: float = 1e-9) -> None:
    """``ValueError`` if any row of ``q_ref`` (T, n) leaves the joint limits (n, 2)."""
    lo, hi = qlim[:, 0] - tol, qlim[:, 1] + tol
    bad = (q_ref < lo) | (q_ref > hi)
    if np.any(bad):
        k, j = np.argwhere(bad)[0]
        raise ValueError(
            f"{name}: joint {j + 1} reference {q_ref[k, j]:.6g} is outside its limits "
            f"[{qlim[j, 0]:.6g}, {qlim[j, 1]:.6g}]"
        )


clock = time.perf_counter_ns
