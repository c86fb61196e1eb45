"""time_optimal: TOPP-RA with batched trajdyn torque coefficients."""

import numpy as np
import pytest
import toppra
import toppra.algorithm as ta
import toppra.constraint as tc

import trajdyn
from planners import InfeasibleError, JointPath, Limits, check, time_optimal
from trajdyn import models

PUMA_TAU = np.array([97.6, 186.4, 89.4, 24.2, 20.1, 21.3])
W_PUMA = np.array(
    [
        [0.0, 0.3, -0.5, 0.0, 0.2, 0.0],
        [0.8, 0.9, -1.2, 0.5, -0.4, 1.0],
        [1.5, 0.2, -0.3, -0.6, 0.6, 2.0],
        [2.0, 0.6, -0.9, 0.3, 0.0, 1.0],
    ]
)
PUMA_LIM = Limits(velocity=np.full(6, 4.0), acceleration=np.full(6, 60.0), torque=PUMA_TAU)


def toppra_standard(robot, path, gridpoints, limits):
    """toppra run the standard way: per-gridpoint trajdyn.rne callback."""
    n = robot.n
    cons = []
    for kind, cls in (
        ("velocity", tc.JointVelocityConstraint),
        ("acceleration", tc.JointAccelerationConstraint),
    ):
        b = limits.bounds(kind, n)
        if b is not None:
            cons.append(cls(np.stack(b, axis=1)))
    lo, hi = limits.bounds("torque", n)
    cons.append(
        tc.JointTorqueConstraint(
            lambda q, qd, qdd: trajdyn.rne(robot, q, qd, qdd), np.stack([lo, hi], 1), np.zeros(n)
        )
    )
    inst = ta.TOPPRA(
        cons,
        path,
        gridpoints=gridpoints,
        solver_wrapper="seidel",
        parametrizer="ParametrizeConstAccel",
    )
    return inst.compute_trajectory(0, 0)


@pytest.mark.parametrize("grid", [100, 200])
def test_duration_matches_toppra_and_check_passes(grid):
    r = models.puma560().without_friction()
    tr = time_optimal(r, W_PUMA, PUMA_LIM, gridpoints=grid)
    ref = toppra_standard(r, JointPath(W_PUMA), np.array(tr.info["gridpoints"]), PUMA_LIM)
    assert tr.duration == pytest.approx(ref.duration, rel=5e-3)
    rep = check(r, tr, PUMA_LIM)
    assert rep.ok, str(rep)
    assert rep.samples >= 10 * tr.info["grid"]
    # the torque limit is active: some joint sits at its limit
    assert np.max(rep.utilisation["torque"]) > 0.99
    # waypoints are passed (at the path's waypoint positions)
    q = tr.sample(np.linspace(0, tr.duration, 4001)).q
    for w in W_PUMA:
        assert np.min(np.linalg.norm(q - w, axis=1)) < 2e-3
    assert np.allclose(tr.sample(0.0).q, W_PUMA[0]) and np.allclose(
        tr.sample(tr.duration).q, W_PUMA[-1]
    )
    assert np.allclose(tr.sample([0.0, tr.duration]).qd, 0.0, atol=1e-9)


def test_viscous_and_coulomb_friction_sound():
    r = models.puma560()
    tr = time_optimal(r, W_PUMA, PUMA_LIM, gridpoints=80)
    rep = check(r, tr, PUMA_LIM)
    assert rep.ok, str(rep)
    assert tr.info["viscous"] == "tangent bound"
    bare = time_optimal(r.without_friction(), W_PUMA, PUMA_LIM, gridpoints=80)
    assert tr.duration > bare.duration  # friction costs time
    assert tr.duration < 1.1 * bare.duration  # but the bound is not wildly conservative


def test_seven_joint_panda_and_toppra_interpolator():
    r = models.panda()
    lim = Limits.from_robot(r, acceleration=np.full(7, 15.0))
    W = np.array(
        [
            [0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.5],
            [0.6, 0.2, -0.4, -1.5, 0.5, 2.0, -0.5],
            [1.2, -0.3, 0.3, -2.4, -0.4, 1.2, 1.0],
        ]
    )
    path = toppra.SplineInterpolator(np.linspace(0, 1, 3), W)
    tr = time_optimal(r, path, lim, gridpoints=80)
    rep = check(r, tr, lim)
    assert rep.ok, str(rep)
    assert np.allclose(tr.sample(tr.duration).q, W[-1], atol=1e-9)
    mine = time_optimal(r, JointPath(W, s=np.linspace(0, 1, 3)), lim, gridpoints=80)
    assert mine.duration == pytest.approx(tr.duration, rel=1e-9)


def test_nonzero_start_and_end_path_velocity():
    r = models.puma560().without_friction()
    path = JointPath(W_PUMA)
    tr = time_optimal(r, path, PUMA_LIM, gridpoints=80, sd_start=0.5, sd_end=0.3)
    assert np.allclose(tr.sample(0.0).qd, path(0.0, 1) * 0.5, atol=1e-9)
    assert np.allclose(tr.sample(tr.duration).qd, path(path.path_interval[1], 1) * 0.3, atol=1e-9)
    assert check(r, tr, PUMA_LIM).ok
    with pytest.raises(InfeasibleError, match="sd_start"):
        time_optimal(r, path, PUMA_LIM, gridpoints=80, sd_start=50.0)


def test_gravity_infeasible_waypoint_raises():
    r = models.puma560()
    lim = Limits(velocity=np.full(6, 3.0), torque=np.array([97.6, 20.0, 89.4, 24.2, 20.1, 21.3]))
    with pytest.raises(InfeasibleError) as e:
        time_optimal(r, W_PUMA, lim, gridpoints=50)
    assert e.value.limit == "torque" and e.value.joint == 1
    assert "gravity" in str(e.value)


def test_velocity_only_and_bad_arguments():
    r = models.puma560()
    lim = Limits(velocity=np.full(6, 2.0))
    tr = time_optimal(r, W_PUMA, lim, gridpoints=60)
    rep = check(r, tr, lim)
    assert rep.ok and np.max(rep.utilisation["velocity"]) > 0.99
    with pytest.raises(ValueError):
        time_optimal(r, W_PUMA, Limits(velocity=np.ones(5)))
    with pytest.raises(ValueError):
        time_optimal(r, W_PUMA[:, :5], lim)
    with pytest.raises(ValueError):
        time_optimal(r, W_PUMA, lim, sd_start=-1.0)
    with pytest.raises(ValueError):
        time_optimal(r, "path", lim)


@pytest.mark.parametrize("friction", [False, True])
def test_auto_grid_duration_close_to_the_converged_one(friction):
    """The default grid ("auto") gives a TOPP duration within 0.1 % of a 8001-point
    grid's (converged to ~1e-5 here: the excess falls as 1 / N), with fewer points."""
    r = models.puma560() if friction else models.puma560().without_friction()
    W = np.vstack([W_PUMA, W_PUMA[0]]) if friction else W_PUMA
    lim = PUMA_LIM if not friction else Limits(
        velocity=[3, 3, 3, 5, 5, 5], acceleration=[15, 15, 15, 30, 30, 30], torque=PUMA_TAU
    )
    auto = time_optimal(r, W, lim)
    fine = time_optimal(r, W, lim, gridpoints=8001, verify=False)
    coarse = time_optimal(r, W, lim, gridpoints=100, verify=False)
    rel = auto.info["topp_duration"] / fine.info["topp_duration"] - 1
    assert 0 <= rel < 1e-3, rel
    # the estimate is an over-estimate of the 201-point grid's excess, and a fixed
    # 100-point grid is far off
    assert coarse.info["topp_duration"] / fine.info["topp_duration"] - 1 > 2e-3
    assert auto.info["grid"] < 2000
    assert check(r, auto, lim).ok


def test_auto_grid_rejects_unknown_words():
    with pytest.raises(ValueError, match="gridpoints"):
        time_optimal(None, W_PUMA, Limits(velocity=np.ones(6)), gridpoints="fine")
