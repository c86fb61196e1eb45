"""The proven clearance check against closed forms and dense sampling.

- A closed form: the planar 2R swept past a ball raised off its plane, whose
  nearest approach (height less both radii) falls between the check's first
  samples; at 5.2 mm the 5 mm clearance is proven, at 4.8 mm the violation is
  found, and the minimum is located within the tolerance.
- A property suite over random robots (planar 2R and 3R, UR5, Panda, a URDF
  chain with a prismatic joint), capsule geometry, random balls placed near a
  random moment of a random spline motion (half of them sized to pass within
  4 mm either side of the clearance): the proven lower bound never exceeds the
  minimum that dense sampling finds (a numpy capsule-ball distance,
  independent of coal and of the bound, at 2e4 samples, 1e5 when
  ``TRAJDYN_PROPERTY_EXAMPLES`` is set), and a motion the check passes never
  comes closer than the clearance at any dense sample.
  Self-collision likewise, with coal's distances at 4000 samples as the oracle.
"""

from __future__ import annotations

import functools
import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given
from hypothesis import strategies as st
from properties import EXAMPLES, property_settings
from scipy.interpolate import CubicSpline, PPoly

import planners
import trajdyn
from planners.clearance import clearance_check, reach
from planners.scene import Obstacle, Scene, pose
from trajdyn import geometry, models
from trajdyn.urdf import from_urdf

DATA = os.path.join(os.path.dirname(os.path.dirname(__file__)), "data")
SETTINGS = property_settings(10, HealthCheck.data_too_large)
DENSE = 100_000


def _traj(waypoints, duration, names):
    w = np.asarray(waypoints, dtype=float)
    t = np.linspace(0.0, duration, len(w))
    cs = CubicSpline(t, w, bc_type="clamped")
    return planners.Trajectory(PPoly(cs.c, cs.x), tuple(names))


# --- the closed form -----------------------------------------------------------------

RC, RS, RHO = 0.05, 0.1, 1.5  # capsule radius, ball radius, ball's distance from the axis
PHI = 0.1234567  # the ball's bearing in the arm's plane, base frame


def _sweep(gap):
    """The planar 2R (in its base frame: along x at q = 0, in the z = 0 plane; the base
    turns that to -y in the world, and the ball with it) swinging joint 1 from -0.5 to
    0.7 rad in 1.3 s, past a ball at bearing PHI, 1.5 m out, raised so the nearest
    approach of link 2's capsule is ``gap``."""
    robot = models.planar2r()
    g = geometry.capsules(robot, radius=RC)
    h = gap + RS + RC
    ball = Obstacle.sphere("ball", RS, pose([RHO * math.cos(PHI), RHO * math.sin(PHI), h]))
    traj = _traj([[-0.5, 0.0], [0.7, 0.0]], 1.3, robot.joint_names)
    return robot, g, Scene((ball,)), traj


def _sweep_distance(traj, gap, t):
    """Closed form: the ball's distance to link 2's axis line is
    sqrt(h^2 + (rho sin(theta - phi))^2) where the foot lies on link 2."""
    h = gap + RS + RC
    theta = traj.sample(t).q[..., 0]
    return np.sqrt(h**2 + (RHO * np.sin(theta - PHI)) ** 2) - RS - RC


@pytest.mark.parametrize("gap", [0.0052, 0.0048])
def test_sweep_past_a_ball_between_samples(gap):
    robot, g, scene, traj = _sweep(gap)
    t = np.linspace(0, traj.duration, DENSE)
    exact = _sweep_distance(traj, gap, t)
    assert exact.min() == pytest.approx(gap, abs=1e-9)  # the sweep passes the bearing
    coarse = _sweep_distance(traj, gap, np.linspace(0, traj.duration, 33))
    assert coarse.min() > 0.0085  # the check's first samples alone would pass the 4.8 mm
    rep = clearance_check(robot, traj, scene, 0.005, geometry=g)
    assert rep.link == "link2" and rep.obstacle == "ball"
    assert rep.lower_bound <= gap <= rep.min_distance <= gap + 1e-3
    t_star = t[np.argmin(exact)]
    assert rep.time == pytest.approx(t_star, abs=1e-3)
    if gap > 0.005:
        assert rep.ok and rep.lower_bound >= 0.005 and not rep.violations
    else:
        assert not rep.ok and "link2 comes within" in rep.violations[0]
        assert "ball" in str(rep)


def test_budget_exhausted_is_reported_unresolved():
    robot, g, scene, traj = _sweep(0.0052)
    rep = clearance_check(robot, traj, scene, 0.005, geometry=g, max_samples=40)
    assert not rep.ok and rep.unresolved and rep.samples == 40
    assert "not proven (the sample budget ran out)" in rep.violations[-1]


def test_no_scene_checks_self_and_empty_geometry_is_trivially_clear():
    robot = models.planar2r()
    traj = _traj([[0.0, 0.0], [1.0, 1.0]], 1.0, robot.joint_names)
    rep = clearance_check(robot, traj, None)
    assert rep.ok and math.isinf(rep.min_distance) and math.isinf(rep.self_distance)


def test_reach_bounds_the_point_speed():
    """|v| of every capsule end <= sum_j r_ij |qd_j| at random states (the Jacobian's
    columns against the reach bound), UR5 and a chain with a prismatic joint."""
    rng = np.random.default_rng(0)
    for robot in (models.ur5(), from_urdf(os.path.join(DATA, "testbot.urdf"))):
        g = geometry.capsules(robot, radius=0.03)
        r = reach(robot, g, q_abs=np.full(robot.n, 0.3))
        for _ in range(20):
            q = rng.uniform(-1, 1, robot.n)
            q[~np.asarray([x.revolute for x in robot.links])] *= 0.3
            qd = rng.normal(size=robot.n)
            eps = 1e-6
            F0 = trajdyn.fkine(robot, q, frames=True)
            F1 = trajdyn.fkine(robot, q + eps * qd, frames=True)
            for i in range(1, robot.n + 1):
                for s in g.links[i]:
                    for p in s.points():
                        x0 = F0[i - 1] @ np.append(p, 1.0)
                        x1 = F1[i - 1] @ np.append(p, 1.0)
                        speed = np.linalg.norm(x1 - x0) / eps
                        assert speed <= r[i] @ np.abs(qd) * (1 + 1e-5) + 1e-9


# --- bad input -----------------------------------------------------------------------


def test_bad_input():
    robot, g, scene, traj = _sweep(0.01)
    for value in (-0.001, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="clearance: must be a non-negative distance"):
            clearance_check(robot, traj, scene, value, geometry=g)
    with pytest.raises(ValueError, match="self_clearance"):
        clearance_check(robot, traj, scene, geometry=g, self_clearance=-1.0)
    with pytest.raises(ValueError, match=r"trajectory: expected a planners\.Trajectory"):
        clearance_check(robot, np.zeros((3, 2)), scene, geometry=g)
    three = _traj([[0, 0, 0], [1, 1, 1]], 1.0, ("a", "b", "c"))
    with pytest.raises(ValueError, match="trajectory: has 3 joints"):
        clearance_check(robot, three, scene, geometry=g)
    with pytest.raises(ValueError, match="scene: obstacle 0"):
        clearance_check(robot, traj, ["shelf"], geometry=g)
    urdf = from_urdf(os.path.join(DATA, "shapes_arm.urdf"), fixed_joints=["finger"])
    with pytest.raises(ValueError, match="geometry: robot has URDF links"):
        clearance_check(urdf, _traj([[0, 0, 0], [1, 1, 1]], 1.0, urdf.joint_names), scene)
    with pytest.raises(ValueError, match="max_samples"):
        clearance_check(robot, traj, scene, geometry=g, max_samples=1)


# --- properties against dense sampling -----------------------------------------------


@functools.cache
def _robot(name):
    if name == "testbot":
        return from_urdf(os.path.join(DATA, "testbot.urdf"))
    return getattr(models, name)()


def _limits(robot):
    lim = robot.qlim.copy()
    lim[~np.isfinite(lim)] = np.sign(lim[~np.isfinite(lim)]) * math.pi
    return np.clip(lim, -math.pi, math.pi)


def _capsule_ball_min(robot, g, traj, balls, S):
    """min over S times and every (link shape, ball) of the closed-form distance."""
    t = np.linspace(0, traj.duration, S)
    q = traj.sample(t).q
    F = trajdyn.fkine(robot, q, frames=True)
    best = np.inf
    for i in range(1, robot.n + 1):
        for s in g.links[i]:
            T = F[:, i - 1] @ s.pose
            if s.kind == "capsule":
                h, rc = s.dimensions
                a = (T @ [0, 0, -h / 2, 1])[:, :3]
                b = (T @ [0, 0, h / 2, 1])[:, :3]
            else:
                rc = s.dimensions[0]
                a = b = T[:, :3, 3]
            ab = b - a
            for c, rs in balls:
                den = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
                u = np.clip(np.einsum("ij,ij->i", c - a, ab) / den, 0.0, 1.0)
                d = np.linalg.norm(a + u[:, None] * ab - c, axis=1) - rc - rs
                best = min(best, float(d.min()))
    return best


@st.composite
def motions(draw):
    name = draw(st.sampled_from(["planar2r", "planar3r", "ur5", "panda", "testbot"]))
    robot = _robot(name)
    lim = _limits(robot)
    K = draw(st.integers(2, 3))
    u = np.array(draw(st.lists(st.floats(0, 1), min_size=K * robot.n, max_size=K * robot.n)))
    w = lim[:, 0] + u.reshape(K, robot.n) * (lim[:, 1] - lim[:, 0])
    duration = draw(st.floats(0.3, 3.0))
    radius = draw(st.floats(0.01, 0.08))
    seed = draw(st.integers(0, 2**31 - 1))
    return robot, w, duration, radius, seed


@SETTINGS
@given(motions(), st.integers(1, 3), st.booleans())
def test_property_proven_bound_never_exceeds_dense_minimum(m, n_balls, graze):
    """Balls beside a random link at a random moment; with ``graze`` each ball's radius
    is then set so that its dense-sampled nearest approach is the clearance + offset
    (a few mm either side: passes and failures both), else left as drawn."""
    robot, w, duration, radius, seed = m
    if np.any(np.linalg.norm(np.diff(w, axis=0), axis=1) < 1e-6):
        return
    rng = np.random.default_rng(seed)
    offset = rng.uniform(-0.004, 0.004)  # uniform: hypothesis' floats favour the ends
    traj = _traj(w, duration, robot.joint_names)
    g = geometry.capsules(robot, radius=radius)
    clearance = 0.005
    S = DENSE if EXAMPLES else 20_000
    F = trajdyn.fkine(robot, traj.sample(rng.uniform(0, duration)).q, frames=True)
    balls = []
    for _ in range(n_balls):
        i = int(rng.integers(1, robot.n + 1))
        s = g.links[i][int(rng.integers(len(g.links[i])))]
        T = F[i - 1] @ s.pose
        rs = float(rng.uniform(0.02, 0.2))
        direction = rng.normal(size=3)
        if s.kind == "capsule":  # a point of the axis, off it at right angles
            axis = T[:3, 2]
            centre = T[:3, 3] + rng.uniform(-0.5, 0.5) * s.dimensions[0] * axis
            direction -= (direction @ axis) * axis
        else:
            centre = T[:3, 3]
        direction /= np.linalg.norm(direction)
        centre = centre + (s.dimensions[-1] + rs + clearance + offset) * direction
        if graze:  # distance to a ball is its centre's distance less its radius
            rs = _capsule_ball_min(robot, g, traj, [(centre, 0.0)], S) - clearance - offset
            if rs < 0.005:
                continue
        balls.append((centre, rs))
    if not balls:
        return
    to_base = np.linalg.inv(np.array(robot.base))  # obstacles are posed in the base frame
    scene = Scene(
        tuple(Obstacle.sphere(f"ball{k}", r, to_base @ pose(c)) for k, (c, r) in enumerate(balls))
    )
    rep = clearance_check(robot, traj, scene, clearance, geometry=g, self_collision=False)
    dense = _capsule_ball_min(robot, g, traj, balls, S)
    assert rep.lower_bound <= dense + 1e-12
    found = rep.min_distance - geometry.DIST_TOL < clearance
    event("proven" if rep.ok else "violation found" if found else "unresolved")
    if rep.ok:
        assert dense >= clearance - 1e-12
    else:
        assert found or rep.unresolved


@SETTINGS
@given(motions())
def test_property_self_collision_bound_against_dense_coal(m):
    robot, w, duration, radius, _ = m
    if np.any(np.linalg.norm(np.diff(w, axis=0), axis=1) < 1e-6):
        return
    traj = _traj(w, duration, robot.joint_names)
    g = geometry.capsules(robot, radius=radius)
    if not g.pairs:
        return
    rep = clearance_check(robot, traj, None, geometry=g, self_clearance=0.002)
    t = np.linspace(0, duration, 4000)
    dense = geometry.distance(robot, g, traj.sample(t).q).distance.min()
    assert rep.self_lower_bound <= dense + geometry.DIST_TOL
    found = rep.self_distance - geometry.DIST_TOL < 0.002
    event("proven" if rep.ok else "violation found" if found else "unresolved")
    if rep.ok:
        assert dense >= 0.002 - geometry.DIST_TOL
