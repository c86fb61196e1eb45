"""Reference trajectories and a 7-joint arm for tests, examples and benchmarks.

``quintic(robot, q0, q1, T)``: a minimum-jerk (quintic) rest-to-rest motion as a
``planners.Trajectory``. ``arm7()``: a 7-joint arm (``trajdyn.models.panda()``).
``puma()``, ``with_limits``, ``PUMA_TAU_MAX``: as ``trajdyn.robot_specs`` has them.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.interpolate import PPoly

from planners import Trajectory
from trajdyn import robot_specs
from trajdyn.robot import Robot


def quintic(robot: Robot, q0: Any, q1: Any, T: float, hold: float = 0.0) -> Trajectory:
    """Minimum-jerk q(t) from rest at ``q0`` to rest at ``q1`` in ``T`` s, then ``hold`` s still.

    One quintic piece per joint (zero velocity and acceleration at both ends),
    as a ``planners.Trajectory`` (a scipy ``PPoly``).
    """
    q0, q1 = np.asarray(q0, dtype=float), np.asarray(q1, dtype=float)
    d = q1 - q0
    # s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, tau = t / T; PPoly wants descending powers of t
    c = np.zeros((6, 1, robot.n))
    c[0, 0] = 6 * d / T**5
    c[1, 0] = -15 * d / T**4
    c[2, 0] = 10 * d / T**3
    c[5, 0] = q0
    x = [0.0, T]
    if hold > 0:
        ch = np.zeros((6, 1, robot.n))
        ch[5, 0] = q1
        c = np.concatenate([c, ch], axis=1)
        x.append(T + hold)
    return Trajectory(pp=PPoly(c, np.array(x)), joint_names=robot.joint_names, method="quintic")


with_limits = robot_specs.with_limits
puma = robot_specs.puma
PUMA_TAU_MAX = robot_specs.PUMA_TAU_MAX


def arm7() -> Robot:
    """A 7-joint arm: ``trajdyn.models.panda()``, Franka Emika's published
    kinematics, inertial parameters and limits."""
    from trajdyn import models

    return models.panda()
