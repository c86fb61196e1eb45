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
  keep the torque inside the limits.

Modules: ``placement`` (``Gains``, ``spec``, ``gains``), ``analysis``
(``check``: python-control's figures of one loop), ``responses`` (closed-form
step figures), ``sampled`` (``discrete``, ``max_stable_wn``), ``variants``
(plant variants), ``selection`` (``robust`` and its candidates).
"""

from controllers.tune.analysis import check
from controllers.tune.placement import Gains, gains, joint_damping, spec
from controllers.tune.responses import analytic_step, bandwidth_factor, zeta_from_overshoot
from controllers.tune.sampled import discrete, max_stable_wn
from controllers.tune.selection import (
    RobustResult,
    TuningError,
    candidates,
    integral_twins,
    robust,
)
from controllers.tune.variants import (
    PAYLOAD_FRACTION,
    default_payload,
    plant_variations,
    scaled,
    with_payload,
)

__all__ = [
    "PAYLOAD_FRACTION",
    "Gains",
    "RobustResult",
    "TuningError",
    "analytic_step",
    "bandwidth_factor",
    "candidates",
    "check",
    "default_payload",
    "discrete",
    "gains",
    "integral_twins",
    "joint_damping",
    "max_stable_wn",
    "plant_variations",
    "robust",
    "scaled",
    "spec",
    "with_payload",
    "zeta_from_overshoot",
]
