"""Plants of the closed loop: dry friction that sticks, stiff damping."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from random_robots import random_robot

import trajdyn
from controllers import ComputedTorque, PDGravity, simulate, testing
from controllers.laws.compiled import Evaluator
from controllers.plants import RobotPlant, as_plant, stiff_substeps
from controllers.plants.robot import rk4_fn
from trajdyn import models

EXAMPLES = int(os.environ.get("TRAJDYN_PROPERTY_EXAMPLES", "8"))
DATA = Path(__file__).parents[1] / "data"
STIFF = DATA / "stiff_damping_arm.urdf"


def _dry(robot):
    return np.array([abs(x.G) * x.Tc[0] for x in robot.links])


@pytest.mark.parametrize("law", ["pd", "ct"])
def test_plant_at_rest_under_a_torque_below_friction_stays_put(puma, law):
    q0 = np.array([0.3, -0.4, 0.5, 0.2, -0.3, 0.1])
    hold = testing.quintic(puma, q0, q0, 0.5)
    ctrl = PDGravity(puma, 50.0, 5.0) if law == "pd" else ComputedTorque(puma, 100.0, 20.0)
    # gravity compensated by the controller, and a push of 60 % of each joint's friction
    push = 0.6 * _dry(puma)
    res = simulate(puma, ctrl, hold, 1e-3, disturbance=push, saturate=False)
    np.testing.assert_array_equal(res.q, np.broadcast_to(q0, res.q.shape))
    np.testing.assert_array_equal(res.qd, 0.0)
    assert np.ptp(res.tau_applied, axis=0).max() < 1e-9  # no chatter in the torque
    # the same push on the sign(qd) model (no sticking) moves the arm and chatters
    step = Evaluator(rk4_fn(puma, 1e-3))
    q, qd = q0.copy(), np.zeros(6)
    for _ in range(50):
        step.inputs[0][:], step.inputs[1][:] = q, qd
        step.inputs[2][:] = trajdyn.gravload(puma, q) + push
        q, qd = (x.copy() for x in step())
    assert np.abs(q - q0).max() > 1e-6


def test_plant_step_matches_fdyn_through_stick_and_release(puma):
    plant = RobotPlant(puma)
    q0 = np.array([0.3, -0.4, 0.5, 0.2, -0.3, 0.1])
    # joint 1 coasting into its friction (stops inside the period), joint 2 released from rest
    qd0 = np.array([0.004, 0.0, 0.0, 0.0, 0.0, 0.0])
    tau = trajdyn.gravload(puma, q0) + np.array([0.0, 20.0, 0.0, 0.0, 0.0, 0.0])
    q, qd = q0, qd0
    for _ in range(5):
        q, qd = plant.step(q, qd, tau, 1e-3)
    _, qf, qdf = trajdyn.fdyn(puma, 5e-3, q0, qd0, torque=tau, t_eval=[5e-3], rtol=1e-12,
                              atol=1e-14)
    np.testing.assert_allclose(q, qf[-1], atol=1e-10)
    np.testing.assert_allclose(qd, qdf[-1], atol=1e-8)
    assert qd[0] == 0.0 and qd[1] > 0  # joint 1 stuck, joint 2 moving


def test_frictionless_plant_is_plain_rk4(puma):
    bare = puma.without_friction()
    rng = np.random.default_rng(3)
    q, qd, tau = rng.uniform(-1, 1, (3, 6))
    step = Evaluator(rk4_fn(bare, 1e-3, 2))
    step.inputs[0][:], step.inputs[1][:], step.inputs[2][:] = q, qd, tau
    expected = [x.copy() for x in step()]
    got = RobotPlant(bare, substeps=2).step(q, qd, tau, 1e-3)
    np.testing.assert_array_equal(got[0], expected[0])
    np.testing.assert_array_equal(got[1], expected[1])


def test_stiff_urdf_damping_is_stable_at_the_control_period():
    robot = testing.with_limits(trajdyn.Robot.from_urdf(str(STIFF)), tau_max=50.0)
    # the last joint: 2 N m s/rad on 1.4e-4 kg m^2, explicit RK4 needs h < 0.19 ms
    lam = 2.0 / trajdyn.inertia(robot, np.zeros(3))[2, 2]
    assert lam > 1.4e4 and stiff_substeps(robot, np.zeros(3), 1e-3) >= np.ceil(1e-3 * lam / 2)
    # one plain RK4 step per period blows up
    viscous = robot.with_links([dataclasses.replace(x, Tc=(0.0, 0.0)) for x in robot.links])
    step = Evaluator(rk4_fn(viscous, 1e-3, 1))
    q, qd = np.zeros(3), np.array([0.0, 0.0, 1.0])
    for _ in range(20):
        step.inputs[0][:], step.inputs[1][:], step.inputs[2][:] = q, qd, np.zeros(3)
        q, qd = (x.copy() for x in step())
    assert not np.all(np.abs(qd) < 1e3)
    # the plant takes sub-steps from the stiffest mode, and agrees with fdyn
    q0, qd0, tau = np.array([0.2, 0.3, 0.1]), np.array([0.5, -0.3, 1.0]), np.array([1.0, 2.0, 0.3])
    for r in (robot, viscous):
        plant = RobotPlant(r)
        q, qd = q0, qd0
        for _ in range(10):
            q, qd = plant.step(q, qd, tau, 1e-3)
        _, qf, qdf = trajdyn.fdyn(r, 1e-2, q0, qd0, torque=tau, t_eval=[1e-2], method="Radau",
                                  rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(q, qf[-1], atol=1e-7)
        np.testing.assert_allclose(qd, qdf[-1], atol=1e-6)


@pytest.mark.parametrize("scale", [1.0, 0.5])  # the xArm7's wrist ratio, and a Z1-like half
def test_stiff_urdf_closed_loop_converges_as_dt_shrinks(scale):
    base = trajdyn.Robot.from_urdf(str(STIFF))
    robot = base.with_links([dataclasses.replace(x, B=x.B * scale) for x in base.links])
    q1 = np.array([0.6, -0.5, 1.0])
    traj = testing.quintic(robot, np.zeros(3), q1, 0.5, hold=0.1)
    finals = []
    for dt in (1e-3, 5e-4, 2.5e-4):
        # PD + gravity: computed torque would compensate 2 N m s/rad from a velocity held over
        # a period, which destabilises the *controller* (B dt / M = 14), not the plant
        pd = PDGravity(robot, [300.0, 300.0, 200.0], [30.0, 30.0, 0.1])
        res = simulate(robot, pd, traj, dt, saturate=False)
        assert not res.stats["diverged"] and res.stats["max_error_all"] < 0.2
        finals.append(res.q[-1])
    d1, d2 = np.abs(finals[0] - finals[1]).max(), np.abs(finals[1] - finals[2]).max()
    assert d2 < d1 and d2 < 1e-3, (d1, d2)


def test_as_plant_checks():
    robot = models.planar2r()
    assert isinstance(as_plant(robot), RobotPlant)
    with pytest.raises(ValueError, match=r"plant: expected a trajdyn\.Robot"):
        as_plant("robot")
    with pytest.raises(ValueError, match="substeps"):
        as_plant(RobotPlant(robot), substeps=2)
    with pytest.raises(ValueError, match="substeps"):
        RobotPlant(robot, substeps=0)


@settings(max_examples=EXAMPLES, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 3), dry=st.floats(0.05, 3.0))
def test_random_plants_step_as_fdyn_integrates(seed, n, dry):
    # fixed RK4 steps with events found by bisection against the adaptive event-driven fdyn
    base = random_robot(seed, n=n, friction=True)
    rng = np.random.default_rng(seed)
    robot = base.with_links(
        [
            dataclasses.replace(
                x, Tc=(dry * rng.uniform(0.2, 1) / abs(x.G), -dry * rng.uniform(0.2, 1) / abs(x.G))
            )
            for x in base.links
        ]
    )
    q0 = rng.uniform(-1, 1, n)
    qd0 = np.where(rng.uniform(size=n) < 0.5, 0.0, rng.uniform(-0.5, 0.5, n))
    tau = trajdyn.gravload(robot, q0) + rng.uniform(-2, 2, n) * dry
    plant = RobotPlant(robot)
    q, qd = q0, qd0
    for _ in range(20):
        q, qd = plant.step(q, qd, tau, 1e-3)
    _, qf, qdf = trajdyn.fdyn(robot, 0.02, q0, qd0, torque=tau, t_eval=[0.02], rtol=1e-12,
                              atol=1e-14)
    np.testing.assert_allclose(q, qf[-1], atol=1e-8)
    np.testing.assert_allclose(qd, qdf[-1], atol=1e-6)
