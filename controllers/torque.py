"""PD plus gravity and computed torque (inverse dynamics) control.

Each period is one call of a CasADi function with the model, the gains and the
limits folded in (``controllers._laws``): no NumPy arithmetic per period.
"""

from __future__ import annotations

import warnings
from typing import Any

import casadi as ca
import numpy as np

from controllers import _laws
from controllers._model import Evaluator
from controllers.base import Controller, clock, positive
from trajdyn.robot import Robot

FRICTION_MODES = ("reference", "measured", "none")


def friction_mode(mode: Any) -> str:
    """Normalise a friction-compensation choice; see ``ComputedTorque``."""
    if mode is True:
        return "reference"
    if mode is False or mode is None:
        return "none"
    if mode not in FRICTION_MODES:
        raise ValueError(f"friction: expected one of {FRICTION_MODES} or a bool, got {mode!r}")
    return mode


def jit_compile(fn: ca.Function) -> ca.Function:
    """``fn`` compiled to machine code by CasADi's JIT and the system C compiler.

    About 1 s per law to build; the law then runs ~10x faster than in CasADi's
    virtual machine (e.g. 1.6 us instead of 18 us for the 7-joint JointQP law).
    Raises whatever CasADi raises when no compiler works.
    """
    opts = {
        "jit": True,
        "compiler": "shell",
        "jit_options": {"flags": ["-O2"], "verbose": False},
        "jit_temp_suffix": True,
    }
    sx = fn.sx_in()
    return ca.Function(fn.name() + "_jit", sx, fn.call(sx), opts)


class _LawController(Controller):
    """A controller whose whole per-period arithmetic is one compiled law.

    ``jit=True`` compiles the law to machine code (``jit_compile``); when that
    fails (no C compiler) it warns and keeps CasADi's virtual machine.
    ``self.jit`` says which runs.
    """

    jit = False

    def _set_law(self, fn: Any, symmetric: tuple[int, ...] = (), jit: bool = False) -> None:
        self.jit = False
        if jit:
            try:
                fn = jit_compile(fn)
                self.jit = True
            except Exception as exc:
                warnings.warn(
                    f"{type(self).__name__}: JIT compilation failed ({exc}); "
                    "using CasADi's virtual machine",
                    RuntimeWarning,
                    stacklevel=3,
                )
        self._ev = Evaluator(fn, symmetric)
        self._x = self._ev.inputs[0]
        self._out = self._ev.outputs

    def _eval(self, q, qd, q_ref, qd_ref, qdd_ref) -> list:
        if self.has_integral:
            np.concatenate((q, qd, q_ref, qd_ref, qdd_ref, self.integral), out=self._x)
        else:
            np.concatenate((q, qd, q_ref, qd_ref, qdd_ref), out=self._x)
        return self._ev()

    def _integ(self) -> dict | None:
        """The integral's constants for ``controllers._laws`` (None without integral action)."""
        return {"Ki": self.Ki, "dt": self.dt} if self.has_integral else None

    def _torque_law_step(self, q, qd, q_ref, qd_ref, qdd_ref) -> np.ndarray:
        """One period of a PD / computed-torque law: the command, then the integral's update."""
        t0 = clock()
        out = self._eval(q, qd, q_ref, qd_ref, qdd_ref)
        if self.has_integral:
            np.copyto(self.integral, out[1])
            np.greater(out[2], 0.5, out=self.integral_active)
        self.last_dyn_ns = clock() - t0
        return out[0].copy()


class PDGravity(_LawController):
    """``tau = Kp e + Kd ed + Ki z + G(q)`` with ``e = q_ref - q``, ``ed = qd_ref - qd``,
    ``z`` the integral of ``e`` (PID plus gravity).

    ``Kp`` (N m/rad), ``Kd`` (N m s/rad) and ``Ki`` (N m/(rad s)) are *torque*
    gains, scalar or (n,) (``controllers.tune.Gains.torque_gains`` converts
    error-dynamics gains); ``G`` is the model's gravity torque. ``Ki`` (default
    none) needs ``dt``, the control period (s); the integral stops on a joint
    whose unsaturated torque is at ``tau_max`` in the direction its error
    pushes (see ``controllers.base``). ``saturate=True`` clips the command to
    ``tau_max`` (default the model's limits). ``jit``: compile the law to
    machine code (see ``jit_compile``). ``friction``: the model's joint friction as
    a feedforward ``F``, as for ``ComputedTorque``; default ``"none"`` (PD plus
    gravity alone); ``"reference"`` adds ``B qd_ref`` and the Coulomb torque in
    the direction of ``qd_ref + (Kp / Kd) e`` (what ``trajdyn tune`` uses: on a
    joint whose damping dominates its inertia the PD gains, scaled by that
    inertia, cannot hold the reference against ``B qd_ref`` alone).
    """

    def __init__(
        self,
        robot: Robot,
        Kp: Any,
        Kd: Any,
        *,
        Ki: Any = None,
        dt: float | None = None,
        friction: Any = "none",
        tau_max: Any = None,
        saturate: bool = False,
        jit: bool = False,
    ) -> None:
        super().__init__(robot, Kp, Kd, tau_max)
        self.dt = None if dt is None else positive(dt, "dt")
        self._set_integral(Ki, self.n, self.dt)
        self.saturate = bool(saturate)
        self.friction = friction_mode(friction)
        law = _laws.pd_law(
            robot, self.Kp, self.Kd, self.tau_max, self.saturate, self._integ(), self.friction
        )
        self._set_law(law, jit=jit)

    def compute(self, q, qd, q_ref, qd_ref, qdd_ref) -> np.ndarray:
        return self._torque_law_step(q, qd, q_ref, qd_ref, qdd_ref)


class ComputedTorque(_LawController):
    """``tau = M(q) (qdd_ref + Kd ed + Kp e) + C(q, qd) qd + G(q) + F`` with the controller's model.

    ``Kp`` (1/s^2) and ``Kd`` (1/s) are the gains of the error dynamics
    ``e'' + Kd e' + Kp e = 0`` (``Kp = wn^2``, ``Kd = 2 zeta wn``; see
    ``controllers.tune``). ``F`` is the model's joint friction (motor inertia is
    always in M): ``friction="reference"`` (default) is a feedforward from the
    reference, the viscous part ``B qd_ref`` and the Coulomb direction from
    ``qd_ref + (Kp/Kd) e``, so the Coulomb term neither chatters with the
    measured velocity around zero nor leaves the arm stuck in the friction
    dead band when the reference stops with an error left, and the viscous
    term feeds no sampled velocity back (issue 15: on a joint with
    ``B dt / M >> 1``, the xArm7's wrist, ``B qd_k`` held over a period costs
    the loop all but ``(1 - exp(-x)) / x`` of its authority, and a model ``B``
    a fraction above the plant's makes it unstable; ``controllers._laws.friction``).
    The plant's damping then adds ``B`` to the error dynamics' damping:
    ``M e'' + (M Kd + B) e' + M Kp e = 0`` with an exact model.
    ``"measured"`` uses the measured velocity (exactly ``rne(q, qd, qdd_des)``,
    the error dynamics exactly ``e'' + Kd e' + Kp e = 0`` in continuous time);
    ``"none"`` (or False) leaves friction out.
    ``saturate=True`` clips the command to ``tau_max``. The whole law is one
    model evaluation per period; ``jit=True`` compiles it to machine code.

    ``Ki`` (1/s^3, scalar or (n,); default none) adds ``Ki z`` to the
    acceleration, ``z`` the integral of ``e``: the error dynamics become
    ``e''' + Kd e'' + Kp e' + Ki e = 0`` (``controllers.tune.gains(...,
    integral=True)`` places the third pole). It needs ``dt`` (s); joint j's
    integral stops while ``M[:, j] e_j`` would push a torque at ``tau_max``
    further out (``controllers.base``).
    """

    def __init__(
        self,
        robot: Robot,
        Kp: Any,
        Kd: Any,
        *,
        Ki: Any = None,
        dt: float | None = None,
        friction: Any = "reference",
        tau_max: Any = None,
        saturate: bool = False,
        jit: bool = False,
    ) -> None:
        super().__init__(robot, Kp, Kd, tau_max)
        self.dt = None if dt is None else positive(dt, "dt")
        self._set_integral(Ki, self.n, self.dt)
        self.friction = friction_mode(friction)
        self.saturate = bool(saturate)
        law = _laws.ct_law(
            robot, self.Kp, self.Kd, self.friction, self.tau_max, self.saturate, self._integ()
        )
        self._set_law(law, jit=jit)

    def compute(self, q, qd, q_ref, qd_ref, qdd_ref) -> np.ndarray:
        return self._torque_law_step(q, qd, q_ref, qd_ref, qdd_ref)
