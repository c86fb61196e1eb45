"""Collision-free paths through waypoints (OMPL's RRT-Connect, proven by the clearance check).

Every returned path is re-checked independently of ``planners``: 1e5 samples
along its parameter of the closed-form capsule-ball distance in numpy; and
timed by ``planners.time_optimal``, the trajectory too.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import pytest
from capsule_oracle import ball_min
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import planners
from planners.clearance import clearance_check
from planners.pathfinding import collision_free_path
from planners.scene import Obstacle, Scene, pose
from trajdyn import geometry, models

RC, CLEAR = 0.05, 0.005


def _arm():
    robot = models.planar2r()
    return robot, geometry.capsules(robot, radius=RC)


BALL = ((1.2, 0.6, 0.0), 0.2)  # in the base frame: on the sweep of joint 1 from 0 to 1.2 rad


def test_detour_around_a_ball_is_clear_and_timed():
    robot, g = _arm()
    scene = Scene((Obstacle.sphere("ball", BALL[1], pose(BALL[0])),))
    w = np.array([[0.0, 0.0], [1.2, 0.0]])
    u = np.linspace(0, 1, 1000)[:, None]
    assert ball_min(robot, g, w[0] + u * (w[1] - w[0]), [BALL]) < 0  # the straight line hits
    out = collision_free_path(robot, w, scene, geometry=g, clearance=CLEAR, seed=3)
    assert out.legs == ("RRTConnect",)
    np.testing.assert_array_equal(out.waypoints[0], w[0])
    np.testing.assert_array_equal(out.waypoints[-1], w[1])
    assert out.report.ok and out.report.lower_bound >= CLEAR
    s = np.linspace(0, out.path.ss_waypoints[-1], 100_000)
    assert ball_min(robot, g, out.path(s), [BALL]) >= CLEAR
    lim = planners.Limits(velocity=[2.0, 2.0], acceleration=[5.0, 5.0])
    traj = planners.time_optimal(robot, out.path, lim)
    assert clearance_check(robot, traj, scene, CLEAR, geometry=g).ok
    t = np.linspace(0, traj.duration, 100_000)
    assert ball_min(robot, g, traj.sample(t).q, [BALL]) >= CLEAR


def test_free_legs_stay_straight_and_waypoints_are_kept():
    robot, g = _arm()
    scene = Scene((Obstacle.sphere("ball", BALL[1], pose(BALL[0])),))
    w = np.array([[-1.0, 0.5], [-0.2, 0.0], [1.2, 0.0]])  # the first leg is clear
    out = collision_free_path(robot, w, scene, geometry=g, seed=1)
    assert out.legs == ("straight", "RRTConnect")
    for q in w:  # every given waypoint is a vertex, in order
        assert np.min(np.linalg.norm(out.waypoints - q, axis=1)) < 1e-12
    assert out.report.ok
    free = collision_free_path(robot, w[:2], scene, geometry=g)
    assert free.legs == ("straight",) and len(free.waypoints) == 2


def test_same_seed_same_path():
    robot, g = _arm()
    scene = Scene((Obstacle.sphere("ball", BALL[1], pose(BALL[0])),))
    w = [[0.0, 0.0], [1.2, 0.0]]
    a = collision_free_path(robot, w, scene, geometry=g, seed=7)
    b = collision_free_path(robot, w, scene, geometry=g, seed=7)
    np.testing.assert_array_equal(a.waypoints, b.waypoints)


def test_restarts_keep_the_tree_fastest_at_the_velocity_limits():
    """One RRT-Connect tree's simplified detour is a random local optimum: over six
    seeds, five trees a leg give paths faster at the velocity limits (the sum over
    segments of max_j |dq_j|, computed here from the vertices) and faster
    ``time_optimal`` motions than one tree, each still clear at 1e5 samples."""
    robot, g = _arm()
    scene = Scene((Obstacle.sphere("ball", BALL[1], pose(BALL[0])),))
    w = np.array([[0.0, 0.0], [1.2, 0.0]])
    lim = planners.Limits(velocity=[2.0, 2.0], acceleration=[5.0, 5.0])
    cost, dur = {}, {}
    for restarts in (1, 5):
        cost[restarts], dur[restarts] = 0.0, 0.0
        for seed in range(6):
            out = collision_free_path(robot, w, scene, geometry=g, seed=seed, restarts=restarts)
            assert out.report.ok
            s = np.linspace(0, out.path.ss_waypoints[-1], 100_000)
            assert ball_min(robot, g, out.path(s), [BALL]) >= CLEAR
            cost[restarts] += np.sum(np.max(np.abs(np.diff(out.waypoints, axis=0)), axis=1))
            dur[restarts] += planners.time_optimal(robot, out.path, lim).duration
    # one tree's sums vary by 2 % with the OMPL random state left by earlier tests
    assert cost[5] < 0.97 * cost[1] and dur[5] < 0.97 * dur[1], (cost, dur)


def test_start_or_goal_in_collision_names_the_pair():
    robot, g = _arm()
    scene = Scene((Obstacle.sphere("ball", 0.2, pose([1.5, 0.0, 0.0])),))
    with pytest.raises(
        ValueError, match=r"waypoints\[0\] \(the start\) is in collision: link2 - ball"
    ):
        collision_free_path(robot, [[0.0, 0.0], [1.0, 0.0]], scene, geometry=g)
    with pytest.raises(
        ValueError, match=r"waypoints\[1\] \(the goal\) is in collision: link\d - ball"
    ):
        collision_free_path(robot, [[1.0, 0.0], [0.02, 0.0]], scene, geometry=g)


def test_no_path_in_the_time_is_an_infeasible_error():
    """Walls beside the base on both sides of link 1: it cannot turn from 0 to pi."""
    robot, g = _arm()
    walls = Scene(
        (
            Obstacle.box("left", (0.2, 0.2, 0.5), pose([0.0, 0.45, 0.0])),
            Obstacle.box("right", (0.2, 0.2, 0.5), pose([0.0, -0.45, 0.0])),
        )
    )
    t0 = time.perf_counter()
    with pytest.raises(planners.InfeasibleError, match="RRT-Connect found no collision-free path"):
        collision_free_path(robot, [[0.0, 0.0], [math.pi, 0.0]], walls, geometry=g, time_limit=0.3)
    # both trees (the default range's, then the short range's) search within the budget:
    # the search ends at 80 % of it, OMPL's own wall clock stops each solve
    assert time.perf_counter() - t0 < 0.3 + 0.3


def test_bad_input():
    robot, g = _arm()
    with pytest.raises(ValueError, match="waypoints: expected shape"):
        collision_free_path(robot, [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]], None, geometry=g)
    with pytest.raises(ValueError, match="clearance: must be a non-negative"):
        collision_free_path(robot, [[0.0, 0.0], [1.0, 0.0]], None, geometry=g, clearance=-0.1)
    with pytest.raises(ValueError, match="time_limit"):
        collision_free_path(robot, [[0.0, 0.0], [1.0, 0.0]], None, geometry=g, time_limit=0.0)
    with pytest.raises(ValueError, match="restarts: must be a positive integer"):
        collision_free_path(robot, [[0.0, 0.0], [1.0, 0.0]], None, geometry=g, restarts=0)
    ur5 = models.ur5()
    with pytest.raises(ValueError, match=r"waypoints\[1\]: joint shoulder_pan_joint at 7"):
        collision_free_path(ur5, [np.zeros(6), [7.0, 0, 0, 0, 0, 0]], None)


EXAMPLES = int(os.environ.get("TRAJDYN_PROPERTY_EXAMPLES", "0") or 0)


@settings(
    max_examples=EXAMPLES or 6,
    deadline=None,
    derandomize=not EXAMPLES,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    st.sampled_from(["planar2r", "planar3r"]),
    st.integers(1, 4),
    st.integers(0, 2**31 - 1),
)
def test_property_returned_paths_never_collide(name, n_balls, seed):
    """Random balls and collision-free start and goal: a returned path keeps the
    clearance at 1e5 samples (numpy closed form); a failure is an InfeasibleError."""
    robot = getattr(models, name)()
    g = geometry.capsules(robot, radius=RC)
    rng = np.random.default_rng(seed)
    reach = 2.0 if name == "planar2r" else 9.0
    balls = [
        (
            (*rng.uniform(-reach, reach, 2), float(rng.uniform(-0.2, 0.2))),
            float(rng.uniform(0.05, 0.15) * reach),
        )
        for _ in range(n_balls)
    ]
    scene = Scene(tuple(Obstacle.sphere(f"b{k}", r, pose(c)) for k, (c, r) in enumerate(balls)))
    ends = []
    for _ in range(200):
        q = rng.uniform(-math.pi, math.pi, robot.n)
        if (
            ball_min(robot, g, q[None], balls) > CLEAR + 1e-3
            and geometry.distance(robot, g, q).distance > 1e-3
        ):
            ends.append(q)
        if len(ends) == 2:
            break
    if len(ends) < 2:
        return
    try:
        out = collision_free_path(robot, ends, scene, geometry=g, time_limit=1.0, seed=seed)
    except planners.InfeasibleError as exc:
        event("no path: " + str(exc).split(":")[1][:30])
        return
    event("path")
    s = np.linspace(0, out.path.ss_waypoints[-1], 100_000)
    q = out.path(s)
    assert ball_min(robot, g, q, balls) >= CLEAR
    assert geometry.distance(robot, g, q[::50]).distance.min() >= 0.0


def test_time_optimal_and_check_take_the_scene():
    # the planner finds the detour itself, times it and proves it; check reports the
    # same proof, and a path object that collides is refused, never returned
    robot, g = _arm()
    scene = Scene((Obstacle.sphere("ball", BALL[1], pose(BALL[0])),))
    w = np.array([[0.0, 0.0], [1.2, 0.0]])
    lim = planners.Limits(velocity=[2.0, 2.0], acceleration=[5.0, 5.0])
    traj = planners.time_optimal(robot, w, lim, scene=scene, clearance=CLEAR, geometry=g, seed=3)
    info = traj.info["clearance"]
    assert info["legs"] == ["RRTConnect"] and info["lower_bound"] >= CLEAR
    t = np.linspace(0, traj.duration, 100_000)
    assert ball_min(robot, g, traj.sample(t).q, [BALL]) >= CLEAR  # the independent oracle
    rep = planners.check(robot, traj, lim, scene=scene, clearance=CLEAR, geometry=g)
    assert rep.ok and rep.clearance.ok and "clearance proven" in str(rep)
    straight = planners.time_optimal(robot, w, lim)
    bad = planners.check(robot, straight, lim, scene=scene, clearance=CLEAR, geometry=g)
    assert not bad.ok and not bad.violations  # within its limits, but through the ball
    with pytest.raises(planners.InfeasibleError, match="clearance") as err:
        planners.time_optimal(
            robot, planners.JointPath(w), lim, scene=scene, clearance=CLEAR, geometry=g
        )
    assert err.value.limit == "clearance"


def test_a_segment_grazing_its_margin_is_not_proven_and_stays_small():
    """A ball on joint 1's axis above the planar arm is at one distance from it at every
    configuration (the closed form, checked against coal): with the required distance
    1e-7 m below it, no bound settles and the halving stops at ``MAX_OPEN`` pieces,
    not proven; with room to spare the same segment is proven."""
    from planners.pathfinding import _Checker

    robot = models.planar2r()
    g = geometry.capsules(robot, radius=0.05)
    scene = Scene((Obstacle.sphere("ball", 0.1, pose((0.0, 0.0, 0.4))),))
    d = 0.4 - 0.1 - 0.05  # the link points nearest the ball's centre: joint 1's origin
    qa, qb = np.array([-1.0, -0.5]), np.array([1.0, 0.5])
    got = geometry.distance(robot, g, np.linspace(qa, qb, 7), scene.obstacles).distance
    np.testing.assert_allclose(got, d, atol=geometry.DIST_TOL)
    bounds = np.array(robot.qlim, dtype=float)
    tight = _Checker(robot, g, scene.obstacles, d - 1e-7, 0.0, bounds)
    assert not tight.segment(qa, qb, 0.0)
    assert tight.queries <= 2 * _Checker.MAX_OPEN + 2
    roomy = _Checker(robot, g, scene.obstacles, d - 0.05, 0.0, bounds)
    assert roomy.segment(qa, qb, 0.0)
