"""jerk_limited: ruckig segments joined through waypoints, torque-feasible with a robot."""

import numpy as np
import pytest

from planners import InfeasibleError, Limits, check, jerk_limited, time_optimal
from trajdyn import models

PUMA_TAU = np.array([97.6, 186.4, 89.4, 24.2, 20.1, 21.3])
W = np.array(
    [
        [0.0, 0.3, -0.5, 0.0, 0.2, 0.0],
        [0.8, 0.9, -1.2, 0.5, -0.4, 1.0],
        [1.5, 0.2, -0.3, -0.6, 0.6, 2.0],
        [2.0, 0.6, -0.9, 0.3, 0.0, 1.0],
    ]
)
KIN = Limits(velocity=np.full(6, 4.0), acceleration=np.full(6, 60.0), jerk=np.full(6, 600.0))
FULL = Limits(velocity=KIN.velocity, acceleration=KIN.acceleration, jerk=KIN.jerk, torque=PUMA_TAU)


def waypoint_times(tr):
    return np.concatenate([[0.0], np.cumsum(tr.info["segment_durations"])])


def fd_jerk(tr, m=100_001):
    t = np.linspace(0, tr.duration, m)
    a = tr.sample(t).qdd
    return np.max(np.abs(np.diff(a, axis=0) / np.diff(t)[:, None]), axis=0)


def test_kinematic_limits_and_waypoints():
    tr = jerk_limited(None, W, KIN)
    assert tr.method == "jerk_limited"
    ts = waypoint_times(tr)
    assert np.max(np.abs(tr.sample(ts).q - W)) < 1e-8
    assert np.allclose(tr.sample([0.0, tr.duration]).qd, 0.0, atol=1e-12)
    rep = check(None, tr, KIN)
    assert rep.ok, str(rep)
    assert np.max(rep.utilisation["jerk"]) == pytest.approx(1.0, abs=1e-6)
    assert np.all(fd_jerk(tr) <= 600.0 * (1 + 1e-6))
    # it does not stop at the interior waypoints
    assert np.max(np.abs(tr.sample(ts[1:-1]).qd)) > 0.5
    # acceleration is continuous (no jumps at breakpoints)
    assert rep.extra["accel_jump"].max() < 1e-6
    # close to the (infinite-jerk) kinematic time-optimal profile
    assert tr.info["vs_time_optimal"] < 1.2


def test_torque_limited_puma():
    r = models.puma560()
    tr = jerk_limited(r, W, FULL)
    ts = waypoint_times(tr)
    assert np.max(np.abs(tr.sample(ts).q - W)) < 1e-8
    rep = check(r, tr, FULL)
    assert rep.ok, str(rep)
    assert np.all(fd_jerk(tr) <= 600.0 * (1 + 1e-6))
    # without the torque scaling the same kinematic plan breaks the torque limit
    assert not check(r, jerk_limited(None, W, KIN), FULL).ok
    # no slower than necessary: within a stated factor of the time-optimal duration
    topt = time_optimal(
        r, W, Limits(velocity=KIN.velocity, acceleration=KIN.acceleration, torque=PUMA_TAU)
    )
    assert tr.duration <= 1.5 * topt.duration
    assert tr.info["vs_time_optimal"] == pytest.approx(tr.duration / topt.duration, rel=1e-2)
    # a torque limit is active: some segment was scaled and some joint sits at its limit
    assert min(tr.info["segment_scales"]) < 1.0
    assert np.max(rep.utilisation["torque"]) > 0.98


def test_seven_joint_panda_rest_to_rest_and_explicit_velocities():
    r = models.panda()
    lim = Limits.from_robot(r, acceleration=np.full(7, 40.0), jerk=np.full(7, 1000.0))
    q0 = np.array([0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.5])
    q1 = np.array([1.0, 0.3, -0.5, -1.2, 0.6, 2.2, -0.5])
    tr = jerk_limited(r, np.stack([q0, q1]), lim)
    assert np.allclose(tr.sample(tr.duration).q, q1, atol=1e-8)
    assert check(r, tr, lim).ok
    W3 = np.stack([q0, (q0 + q1) / 2, q1])
    v = np.zeros((3, 7))
    v[1] = (q1 - q0) / np.max(np.abs(q1 - q0)) * 1.0
    tr = jerk_limited(r, W3, lim, velocities=v)
    assert np.allclose(tr.sample(waypoint_times(tr)[1]).q, W3[1], atol=1e-8)
    assert check(r, tr, lim).ok


def test_bad_arguments():
    with pytest.raises(ValueError, match="jerk"):
        jerk_limited(None, W, Limits(velocity=np.ones(6), acceleration=np.ones(6)))
    with pytest.raises(ValueError):
        jerk_limited(None, W[:, :5], KIN)
    with pytest.raises(ValueError):
        jerk_limited(None, W[:1], KIN)
    r = models.puma560()
    weak = Limits(
        velocity=KIN.velocity,
        acceleration=KIN.acceleration,
        jerk=KIN.jerk,
        torque=np.array([97.6, 20.0, 89.4, 24.2, 20.1, 21.3]),
    )
    with pytest.raises(InfeasibleError) as e:
        jerk_limited(r, W, weak)
    assert e.value.limit == "torque" and e.value.joint == 1


def _numbers(text: str, shape=None) -> np.ndarray:
    a = np.array([float(x) for x in text.split()])
    return a if shape is None else a.reshape(shape)


def test_stopping_at_the_waypoints_scales_the_torque_again():
    # a case of tests/planners/test_planners_property.py (TRAJDYN_PROPERTY_EXAMPLES=300): ruckig's
    # motion through the waypoint states leaves joint 1's position limit, so the fallback
    # stops at every waypoint; kept, the torque scales of the other motion would put this
    # feasible problem 7 % over joint 5's torque limit
    W7 = _numbers(
        """-1.16336591 -0.66338086 -2.16536807 -2.48237984 0.78244285 2.06898693 1.6375123
        2.21280185 -0.52392973 -1.79447115 -2.02221519 -0.85684804 0.69795211 1.36572977
        -1.96643579 0.94702349 -0.28623527 -0.42984176 -1.53414731 0.50591374 -1.66727345
        -0.50403235 -0.09158745 -0.84063382 -2.17546755 1.93779306 1.00601711 1.14251622""",
        (4, 7),
    )
    vel, acc, jerk, tau = _numbers(
        """2.91778637 1.03391838 2.81506093 1.82962316 1.62251058 1.78657616 2.79010378
        14.47593494 29.52033063 21.74468692 12.8389674 15.48166551 11.07819184 25.32811806
        177.81974924 288.85401205 256.89413619 294.02679499 142.94306285 143.19470241 282.53042757
        30.49591343 71.63323977 20.53912741 28.84210757 2.27150392 1.52907968 0.14433863""",
        (4, 7),
    )
    lim = Limits(velocity=vel, acceleration=acc, jerk=jerk, torque=tau)
    robot = models.panda()
    tr = jerk_limited(robot, W7, lim, gridpoints=40)
    rep = check(robot, tr, lim)  # the exact verifier, every limit and the joint limits
    assert rep.ok, str(rep)
    assert np.allclose(tr.sample(waypoint_times(tr)).qd, 0.0, atol=1e-9)  # it stops there


def test_a_path_where_gravity_breaks_a_limit_is_left_for_straight_lines():
    # a case of tests/planners/test_planners_property.py (TRAJDYN_PROPERTY_EXAMPLES=800): ruckig's
    # time-synchronised motion through the waypoints curves through a pose where the UR5's
    # wrist 1 needs 1.16383 N m against gravity and friction (limit 1.16300); on the
    # straight lines between the waypoints it needs at most 0.91 of it
    W3 = _numbers(
        """-0.31557066 2.24460032 -2.63600831 -2.40120905 0.88005753 -3.28621051
        2.93587193 -2.58456513 -0.4040235 0.3877435 4.57596013 1.61770129
        4.30590766 0.73051119 -2.55761374 -0.57098508 2.43046189 -4.53006105""",
        (3, 6),
    )
    vel, acc, jerk, tau = _numbers(
        """2.63731994 1.60459103 1.5823703 2.05837501 1.9880976 2.86851888
        19.47396882 28.51852149 16.38637683 26.51138098 8.49870028 24.34398479
        193.57588843 127.69483571 175.49948179 58.74389154 190.48938246 144.00030673
        30.80742308827798 90.7370868428014 27.779502767477037 1.1629992278714063
        0.28690476915970997 0.0025816913514540908""",
        (4, 6),
    )
    lim = Limits(velocity=vel, acceleration=acc, jerk=jerk, torque=tau)
    robot = models.ur5()
    tr = jerk_limited(robot, W3, lim, gridpoints=40)
    assert check(robot, tr, lim).ok
    # it stops at the waypoints and moves on the straight lines between them
    ts = waypoint_times(tr)
    for k in range(2):
        t = np.linspace(ts[k], ts[k + 1], 200)
        q = tr.sample(t).q
        lam = np.clip((q - W3[k]) @ (W3[k + 1] - W3[k]) / np.sum((W3[k + 1] - W3[k]) ** 2), 0, 1)
        line = W3[k] + lam[:, None] * (W3[k + 1] - W3[k])
        assert np.max(np.abs(q - line)) < 1e-6
