"""Planning around obstacles with ``optimal`` and ``jerk_limited``, and the NLP's distance rows.

Oracles the planners do not use: the ball cover against points sampled inside
each shape; the rows' distances against closed forms (point to sphere and to
box in numpy) and coal's own distances (cylinder, capsule, and the robot's
capsules against every obstacle: the rows must bound them from below); every
returned motion re-sampled 1e5 times with the closed-form capsule-ball
distance in numpy. A few property examples by default;
``TRAJDYN_PROPERTY_EXAMPLES=50`` for more.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from capsule_oracle import ball_min
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import planners
from planners.ocp import obstacles
from planners.scene import Obstacle, Scene, pose
from trajdyn import geometry, models
from trajdyn.shapes import Shape

RC, CLEAR = 0.05, 0.005
BALL = ((1.2, 0.6, 0.0), 0.2)  # on the sweep of joint 1 from 0 to 1.2 rad


def _arm():
    robot = models.planar2r()
    return robot, geometry.capsules(robot, radius=RC)


def _limits(jerk: bool = False) -> planners.Limits:
    return planners.Limits(
        velocity=[2.0, 2.0],
        acceleration=[5.0, 5.0],
        torque=[40.0, 20.0],
        jerk=[50.0, 50.0] if jerk else None,
    )


def _inside(s: Shape, rng, count: int) -> np.ndarray:
    """Points uniformly inside shape ``s`` (its frame's parent frame), (count, 3)."""
    if s.kind == "box":
        local = rng.uniform(-0.5, 0.5, (count, 3)) * np.array(s.dimensions)
    else:
        r = s.dimensions[-1]
        h = 0.0 if s.kind == "sphere" else s.dimensions[0]
        ext = h / 2 + (r if s.kind != "cylinder" else 0.0)
        local = rng.uniform(-1, 1, (8 * count, 3)) * np.array([r, r, ext])
        radial = np.hypot(local[:, 0], local[:, 1])
        if s.kind == "cylinder":
            keep = radial <= r
        else:
            z = np.clip(local[:, 2], -h / 2, h / 2)
            keep = np.hypot(radial, local[:, 2] - z) <= r
        local = local[keep][:count]
    return local @ s.pose[:3, :3].T + s.pose[:3, 3]


@pytest.mark.parametrize("kind", ["sphere", "capsule", "cylinder", "box"])
def test_ball_cover_contains_each_shape(kind):
    rng = np.random.default_rng(1)
    R = pose((0.1, -0.2, 0.3), (0.2, 0.3, 0.1, np.sqrt(1 - 0.14)))
    dims = {"sphere": (0.07,), "capsule": (0.4, 0.05), "cylinder": (0.3, 0.06)}
    s = Shape("s", kind, dims.get(kind, (0.3, 0.1, 0.05)), R)
    g = geometry.RobotGeometry(((), (s,)), ("base", "link1"), (), ("j1",))
    balls = obstacles.cover(g)
    pts = _inside(s, rng, 20_000)
    d = np.linalg.norm(pts[:, None, :] - balls.centre[None], axis=2) - balls.radius[None]
    assert np.all(d.min(axis=1) <= 1e-12)  # every point in some ball
    if kind in ("capsule", "cylinder"):  # and the cover reaches at most EXCESS beyond
        assert balls.radius.max() <= s.dimensions[1] + obstacles.EXCESS + 1e-12


def test_primitive_distances_against_closed_forms_and_coal():
    import coal

    rng = np.random.default_rng(2)
    T = pose((0.3, 0.1, -0.2), (0.0, 0.0, np.sin(0.4), np.cos(0.4)))
    shapes = [
        Obstacle.sphere("s", 0.2, T),
        Obstacle.box("b", (0.4, 0.2, 0.6), T),
        Obstacle.cylinder("c", 0.5, 0.15, T),
        Obstacle.capsule("k", 0.5, 0.15, T),
    ]
    pts = rng.uniform(-1.0, 1.0, (300, 3))
    base = np.eye(4)
    for o in shapes:
        d = np.array([float(obstacles.primitive_distance(o, p, base)) for p in pts])
        local = (pts - T[:3, 3]) @ T[:3, :3]
        if o.kind == "sphere":
            ref = np.linalg.norm(local, axis=1) - 0.2
        elif o.kind == "box":
            q = np.abs(local) - np.array([0.2, 0.1, 0.3])
            ref = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
        else:  # coal: a point as a tiny sphere, outside only (coal's depth differs inside)
            geom = coal.Cylinder(0.15, 0.5) if o.kind == "cylinder" else coal.Capsule(0.15, 0.5)
            ref = np.empty(len(pts))
            tiny = coal.Sphere(1e-9)
            for k, p in enumerate(pts):
                req, res = coal.DistanceRequest(), coal.DistanceResult()
                tf = coal.Transform3s(T[:3, :3].copy(), T[:3, 3].copy())
                coal.distance(geom, tf, tiny, coal.Transform3s(np.eye(3), p.copy()), req, res)
                ref[k] = res.min_distance
            out = ref > 1e-3
            d, ref = d[out], ref[out]
        np.testing.assert_allclose(d, ref, atol=2e-6, err_msg=o.kind)


def test_rows_bound_the_true_distances_from_below():
    robot = models.panda()
    g = geometry.capsules(robot, radius=0.06)
    scene = Scene(
        (
            Obstacle.box("shelf", (0.3, 1.0, 0.04), pose((0.5, 0.0, 0.4))),
            Obstacle.sphere("ball", 0.1, pose((0.3, 0.4, 0.6))),
            Obstacle.cylinder("can", 0.3, 0.05, pose((0.4, -0.3, 0.3))),
        )
    )
    rng = np.random.default_rng(3)
    q = rng.uniform(robot.qlim[:, 0], robot.qlim[:, 1], (400, robot.n))
    balls = obstacles.cover(g)
    rows = obstacles.distances(robot, balls, scene.obstacles, q)
    pm = geometry.pair_model(robot, g, scene.obstacles, True)
    true, _ = pm.distances(q, points=False)
    nb, no = len(balls.moving), len(scene.obstacles)
    scene_rows = rows[:, : nb * no].reshape(len(q), nb, no)
    for k in range(no):  # link-obstacle: min over the balls <= min over the link's shapes
        cols = pm.obstacle == k
        t, a = true[:, cols].min(axis=1), scene_rows[:, :, k].min(axis=1)
        assert np.all(a[t > 0] <= t[t > 0] + 1e-9)
        assert np.max(t[t > 0] - a[t > 0]) <= obstacles.EXCESS + 0.01  # and close to them
    self_rows = rows[:, nb * no : nb * no + len(balls.pairs)]
    t, a = true[:, pm.obstacle < 0].min(axis=1), self_rows.min(axis=1)
    assert np.all(a[t > 0] <= t[t > 0] + 1e-9)
    # each link's hull row: below every row of that link's balls against the obstacle
    hull = rows[:, nb * no + len(balls.pairs) :].reshape(len(q), len(balls.hull_link), no)
    assert hull.shape[1] == robot.n  # every moving link has its hull
    ball_link = balls.link[balls.moving]
    gap = np.stack(
        [
            scene_rows[:, ball_link == i, :].min(axis=1) - hull[:, h, :]
            for h, i in enumerate(balls.hull_link)
        ]
    )
    assert np.all(gap >= -1e-9) and np.max(gap) > 0.05  # below, and strictly for long links


def test_optimal_plans_around_a_ball_shorter_than_its_warm_start():
    robot, g = _arm()
    scene = Scene((Obstacle.sphere("ball", BALL[1], pose(BALL[0])),))
    w = np.array([[0.0, 0.0], [1.2, 0.0]])
    lim = _limits()
    warm = planners.time_optimal(robot, w, lim, scene=scene, clearance=CLEAR, geometry=g, seed=3)
    traj = planners.optimal(robot, w, lim, scene=scene, clearance=CLEAR, geometry=g, seed=3)
    assert traj.method == "optimal" and traj.info["clearance"]["ok"]
    assert traj.duration < warm.duration
    t = np.linspace(0, traj.duration, 100_000)
    assert ball_min(robot, g, traj.sample(t).q, [BALL]) >= CLEAR  # the independent oracle
    assert planners.check(robot, traj, lim, scene=scene, clearance=CLEAR, geometry=g).ok


def test_optimal_past_its_time_limit_returns_the_proven_warm_start():
    robot, g = _arm()
    scene = Scene((Obstacle.sphere("ball", BALL[1], pose(BALL[0])),))
    w = np.array([[0.0, 0.0], [1.2, 0.0]])
    kw = dict(scene=scene, clearance=CLEAR, geometry=g, seed=3)
    traj = planners.optimal(robot, w, _limits(), time_limit=1e-3, **kw)
    assert traj.method == "time_optimal" and "time limit" in traj.info["optimal"]["reason"]
    assert traj.info["clearance"]["ok"]
    t = np.linspace(0, traj.duration, 100_000)
    assert ball_min(robot, g, traj.sample(t).q, [BALL]) >= CLEAR
    with pytest.raises(planners.ConvergenceError, match="time limit"):  # no scene: no fallback
        planners.optimal(robot, w, _limits(), time_limit=1e-3)
    with pytest.raises(ValueError, match="time_limit: expected a positive time"):
        planners.optimal(robot, w, _limits(), time_limit=0.0)


def test_jerk_limited_plans_around_a_ball():
    robot, g = _arm()
    scene = Scene((Obstacle.sphere("ball", BALL[1], pose(BALL[0])),))
    w = np.array([[0.0, 0.0], [1.2, 0.0]])
    lim = _limits(jerk=True)
    traj = planners.jerk_limited(robot, w, lim, scene=scene, clearance=CLEAR, geometry=g, seed=3)
    info = traj.info["clearance"]
    assert info["ok"] and info["legs"] == ["RRTConnect"]
    t = np.linspace(0, traj.duration, 100_000)
    assert ball_min(robot, g, traj.sample(t).q, [BALL]) >= CLEAR
    assert planners.check(robot, traj, lim, scene=scene, clearance=CLEAR, geometry=g).ok
    np.testing.assert_allclose(traj.sample([0.0, traj.duration]).q, w, atol=1e-9)


def test_scene_bad_input():
    robot, g = _arm()
    scene = Scene((Obstacle.sphere("ball", BALL[1], pose(BALL[0])),))
    w = [[0.0, 0.0], [1.2, 0.0]]
    with pytest.raises(ValueError, match="clearance: must be a non-negative"):
        planners.optimal(robot, w, _limits(), scene=scene, geometry=g, clearance=-1.0)
    with pytest.raises(ValueError, match="scene: optimal plans around obstacles for minimum"):
        planners.optimal(
            robot, w, _limits(), scene=scene, geometry=g, objective="effort", duration=2.0
        )
    hit = Scene((Obstacle.sphere("ball", 0.2, pose([1.5, 0.0, 0.0])),))
    start_hits = [[0.0, 0.0], [1.0, 0.0]]
    with pytest.raises(ValueError, match=r"waypoints\[0\] \(the start\) is in collision"):
        planners.optimal(robot, start_hits, _limits(), scene=hit, geometry=g)
    with pytest.raises(ValueError, match=r"waypoints\[0\] \(the start\) is in collision"):
        planners.jerk_limited(robot, start_hits, _limits(jerk=True), scene=hit, geometry=g)
    with pytest.raises(ValueError, match="velocities, accelerations"):
        planners.jerk_limited(
            robot, w, _limits(jerk=True), scene=scene, geometry=g, velocities=np.zeros((2, 2))
        )


EXAMPLES = int(os.environ.get("TRAJDYN_PROPERTY_EXAMPLES", "0") or 0)


@settings(
    max_examples=EXAMPLES or 4,
    deadline=None,
    derandomize=not EXAMPLES,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(seed=st.integers(0, 10_000))
def test_property_planners_never_return_a_colliding_motion(seed):
    """Random balls and a random start and goal: whatever comes back is clear on 1e5
    samples (or the planner raises, naming the cause)."""
    robot, g = _arm()
    rng = np.random.default_rng(seed)
    balls = []
    for k in range(2):
        ang, rad = rng.uniform(-np.pi, np.pi), rng.uniform(0.8, 1.6)
        balls.append(((rad * np.cos(ang), rad * np.sin(ang), 0.0), rng.uniform(0.05, 0.2)))
    scene = Scene(tuple(Obstacle.sphere(f"b{k}", r, pose(c)) for k, (c, r) in enumerate(balls)))
    w = rng.uniform(-np.pi, np.pi, (2, 2))
    if ball_min(robot, g, w, balls) < 2 * CLEAR:
        event("start or goal in collision")
        return
    for planner, jerk in (("optimal", False), ("jerk_limited", True)):
        fn = planners.jerk_limited if jerk else planners.optimal
        try:
            traj = fn(robot, w, _limits(jerk), scene=scene, clearance=CLEAR, geometry=g, seed=seed)
        except (planners.InfeasibleError, planners.ConvergenceError) as exc:
            event(f"{planner} raised: {str(exc)[:40]}")
            continue
        event(f"{planner}: {traj.method}")
        t = np.linspace(0, traj.duration, 100_000)
        assert ball_min(robot, g, traj.sample(t).q, balls) >= CLEAR - 1e-9
        np.testing.assert_allclose(traj.sample([0.0, traj.duration]).q, w, atol=1e-9)
