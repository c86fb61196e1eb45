"""time_optimal on a velocity-limited cruise: the limit held with zero acceleration
(no zig-zag of the acceleration around zero at the velocity limit)."""

import numpy as np
import pytest

from planners import JointPath, Limits, check, time_optimal
from planners.topp.second_order import _MARGIN
from planners.topp.timelaw import parametrize
from planners.trajectory import Trajectory
from trajdyn import models

# a long curved move (a cubic spline through three waypoints): joint 1 cruises at its limit
W = np.array(
    [
        [0.0, -1.2, 1.0, -0.5, 0.3, 0.0],
        [1.5, -0.4, 0.5, -0.9, 0.8, 0.4],
        [3.0, -0.8, -0.4, -1.4, 1.2, 1.0],
    ]
)
KIN = Limits(velocity=np.array([0.6, 0.6, 0.7, 0.9, 0.9, 0.9]), acceleration=np.full(6, 3.0))


def cruise_stats(traj, limits, k=1.0, samples=40001, inside=_MARGIN):
    """The limiting joint's acceleration on the samples where it is at its velocity
    limit as planned (``inside`` of it: time_optimal plans _MARGIN inside; within 1e-6,
    the verification's time scale k taken out): the fraction of the motion they
    cover, max |qdd| and the sign changes of qdd there."""
    t = np.linspace(0.0, traj.duration, samples)
    smp = traj.sample(t)
    vb = limits.bounds("velocity", traj.n)[1]
    on = np.abs(smp.qd) >= (1 - 1e-6) * (1 - inside) * vb / k
    j = int(np.argmax(on.sum(axis=0)))
    a = smp.qdd[on[:, j], j]
    s = np.sign(a[np.abs(a) > 1e-10])
    return on[:, j].mean(), float(np.max(np.abs(a))), int(np.sum(s[1:] != s[:-1]))


@pytest.mark.parametrize("grid", [100, 400])
def test_cruise_holds_the_velocity_limit_with_zero_acceleration(grid):
    path = JointPath(W)
    tr = time_optimal(None, path, KIN, gridpoints=grid)
    k = tr.info["time_scale"]
    frac, amax, changes = cruise_stats(tr, KIN, k)
    assert frac > 0.5  # the case is a cruise
    # ~1e-6 of the acceleration limit: the passes hold the velocity limit 1e-4 inside,
    # at interval quarter points too, so a gridpoint can sit 1e-5 below the curve
    assert amax < 1e-5 * 3.0
    assert changes <= 2
    rep = check(None, tr, KIN, samples=50 * grid)
    assert rep.ok, str(rep)
    assert rep.utilisation["velocity"].max() <= 1.0 + 1e-12  # exact (planners.verification)
    # the constant-acceleration pieces on the same profile (toppra's time law) zig-zag,
    # and the cruise time law changes the duration by far less than the verification margin
    gp, sd = np.array(tr.info["gridpoints"]), np.array(tr.info["sd"])
    pp = parametrize(path, gp, sd)
    const_accel = Trajectory(pp, tr.joint_names, "time_optimal", {})
    _, _, changes_const_accel = cruise_stats(const_accel, KIN)
    assert changes_const_accel > 50 and changes <= 2
    assert tr.duration / k == pytest.approx(const_accel.duration, rel=1e-6)


def test_cruise_with_robot_torques():
    """UR5 with its own velocity and (halved) torque limits: the same on a real arm."""
    r = models.ur5()
    lim = Limits.from_robot(
        r, acceleration=np.full(6, 8.0), scale={"torque": 0.5, "velocity": 0.2}
    )
    tr = time_optimal(r, W, lim, gridpoints=200)
    k = tr.info["time_scale"]
    frac, amax, changes = cruise_stats(tr, lim, k)
    assert frac > 0.3
    assert amax < 1e-5 * 8.0  # as above
    assert changes <= 2
    rep = check(r, tr, lim)
    assert rep.ok, str(rep)
