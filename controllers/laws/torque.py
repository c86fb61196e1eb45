"""PD plus gravity and computed torque (inverse dynamics) control.

Each period is one call of a CasADi function with the model, the gains and the
limits folded in (``controllers.laws.expressions``): no NumPy arithmetic per period.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from controllers.laws.base import positive
from controllers.laws.compiled import LawController
from controllers.laws.expressions import ct_law, pd_law
from trajdyn.robot import Robot

FRICTION_MODES = ("reference", "measured", "none")
INERTIA_MODES = (None, "reference")


def friction_mode(mode: Any) -> str:
    """Normalise a friction-compensation choice; see ``ComputedTorque``."""
    if mode is True:
        return "reference"
    if mode is False or mode is None:
        return "none"
    if mode not in FRICTION_MODES:
        raise ValueError(f"friction: expected one of {FRICTION_MODES} or a bool, got {mode!r}")
    return mode


class PDGravity(LawController):
    """``tau = Kp e + Kd ed + Ki z + G(q)`` with ``e = q_ref - q``, ``ed = qd_ref - qd``,
    ``z`` the integral of ``e`` (PID plus gravity).

    ``Kp`` (N m/rad), ``Kd`` (N m s/rad) and ``Ki`` (N m/(rad s)) are *torque*
    gains, scalar or (n,) (``controllers.tune.Gains.torque_gains`` converts
    error-dynamics gains); ``G`` is the model's gravity torque. ``Ki`` (default
    none) needs ``dt``, the control period (s); the integral stops on a joint
    whose unsaturated torque is at ``tau_max`` in the direction its error
    pushes (see ``controllers.laws.integral``). ``saturate=True`` clips the command to
    ``tau_max`` (default the model's limits). ``jit``: compile the law to
    machine code (see ``jit_compile``). ``friction``: the model's joint friction as
    a feedforward ``F``, as for ``ComputedTorque``; default ``"none"`` (PD plus
    gravity alone); ``"reference"`` adds ``B qd_ref`` and the Coulomb torque in
    the direction of ``qd_ref + (Kp / Kd) e`` (what ``trajdyn tune`` uses: on a
    joint whose damping dominates its inertia the PD gains, scaled by that
    inertia, cannot hold the reference against ``B qd_ref`` alone).

    ``inertia="reference"``: ``Kp`` (1/s^2), ``Kd`` (1/s) and ``Ki`` (1/s^3) are
    error-dynamics gains (``controllers.tune.gains``), and the torque gains are
    those times the model's inertia at the reference, evaluated each period:
    ``tau = M(q_ref) (Kp e + Kd ed + Ki z) + G(q) + F``. Where the reference
    holds a configuration ``q*`` they are constant gain matrices, and with an
    exact model the error dynamics linearised there are
    ``e''' + Kd e'' + Kp e' + Ki e = 0`` per joint: the placed poles. Constant
    diagonal torque gains ``m * Kp`` cannot give that on an arm with coupled
    inertia: each mode's stiffness is ``lambda Kp``, ``lambda`` an eigenvalue of
    ``M(q*)^-1 diag(m)``. On the Panda at ``trajdyn plan``'s start with
    ``m = diag M`` there, ``lambda`` runs from 0.40 to 30.6, and the PID's
    slowest pole is -6.6 rad/s instead of -10 (wn = 20, p = 10); with an
    unknown 2 kg at the tool it runs from 0.21 and the slowest pole is
    -2.3 rad/s (below ``lambda = Ki / (Kp Kd)``, 0.1 here, the loop is
    unstable). The integral then enters every torque through ``M(q_ref)``:
    joint j integrates unless ``M(q_ref)[:, j] e_j`` pushes a torque at
    ``tau_max`` further out. Default None: torque gains, as above.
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
        inertia: str | None = None,
    ) -> None:
        super().__init__(robot, Kp, Kd, tau_max)
        self.dt = None if dt is None else positive(dt, "dt")
        self._set_integral(Ki, self.n, self.dt)
        self.saturate = bool(saturate)
        self.friction = friction_mode(friction)
        if inertia not in INERTIA_MODES:
            raise ValueError(f"inertia: expected one of {INERTIA_MODES}, got {inertia!r}")
        self.inertia = inertia
        law = pd_law(
            robot, self.Kp, self.Kd, self.tau_max, self.saturate, self._integ(), self.friction,
            inertia,
        )  # fmt: skip
        self._set_law(law, jit=jit)

    def compute(self, q, qd, q_ref, qd_ref, qdd_ref) -> np.ndarray:
        return self._torque_law_step(q, qd, q_ref, qd_ref, qdd_ref)


class ComputedTorque(LawController):
    """``tau = M(q) (qdd_ref + Kd ed + Kp e) + C(q, qd) qd + G(q) + F`` with the controller's model.

    ``Kp`` (1/s^2) and ``Kd`` (1/s) are the gains of the error dynamics
    ``e'' + Kd e' + Kp e = 0`` (``Kp = wn^2``, ``Kd = 2 zeta wn``; see
    ``controllers.tune``). ``F`` is the model's joint friction (motor inertia is
    always in M): ``friction="reference"`` (default) is a feedforward from the
    reference, the viscous part ``B qd_ref`` and the Coulomb direction from
    ``qd_ref + (Kp/Kd) e``, so the Coulomb term neither chatters with the
    measured velocity around zero nor leaves the arm stuck in the friction
    dead band when the reference stops with an error left, and the viscous
    term feeds no sampled velocity back (on a joint with
    ``B dt / M >> 1``, the xArm7's wrist, ``B qd_k`` held over a period costs
    the loop all but ``(1 - exp(-x)) / x`` of its authority, and a model ``B``
    a fraction above the plant's makes it unstable; ``controllers.laws.expressions.friction``).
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
    further out (``controllers.laws.integral``).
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
        law = ct_law(
            robot, self.Kp, self.Kd, self.friction, self.tau_max, self.saturate, self._integ()
        )
        self._set_law(law, jit=jit)

    def compute(self, q, qd, q_ref, qd_ref, qdd_ref) -> np.ndarray:
        return self._torque_law_step(q, qd, q_ref, qd_ref, qdd_ref)
