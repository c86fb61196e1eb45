"""planners.cartesian.CartesianPath against Pinocchio's frame placement.

The oracle: ``robot.to_pinocchio()`` and its ``tool`` frame placed by
``pin.framesForwardKinematics`` (not ``trajdyn.fkine``, which the path uses),
and the segment geometry written out here (a line's points, a circle's
centre and radius, the slerp angle). Start configurations are drawn away
from the limits and the wrist singularities, moves of a few centimetres and
tenths of a radian, so every drawn path is followable.

A few examples by default; ``TRAJDYN_PROPERTY_EXAMPLES=200`` for more.
"""

from __future__ import annotations

import itertools

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, assume, example, given
from hypothesis import strategies as st
from properties import property_settings
from tool_frames import arm, placements

import planners
import trajdyn as td
from benchmarks.tool import start_configuration
from planners.cartesian import CartesianPath, CartesianPathError

SETTINGS = property_settings(6, HealthCheck.filter_too_much)
DEV_P, DEV_R = 1e-5, 1e-4  # the bound the tool's deviation must meet (m, rad)


def angle(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    R = np.swapaxes(Ra, -1, -2) @ Rb
    return np.abs(np.array([np.linalg.norm(pin.log3(r)) for r in R.reshape(-1, 3, 3)]))


def rot(axis, a):
    return pin.exp3(np.asarray(axis, float) / np.linalg.norm(axis) * a)


@SETTINGS
@given(name=st.sampled_from(("ur5", "panda")), seed=st.integers(0, 2**31 - 1))
def test_line_arc_joint_follow_the_geometry(name, seed):
    robot = arm(name)[0]
    rng = np.random.default_rng(seed)
    q0 = start_configuration(name, robot, rng)
    T0 = td.fkine(robot, q0)
    # the ends are poses of configurations near q0: inside the workspace
    q1 = q0 + rng.uniform(-0.15, 0.15, robot.n)
    q2 = q1 + rng.uniform(-0.15, 0.15, robot.n)
    T1, T2 = td.fkine(robot, q1), td.fkine(robot, q2)
    # away from singular configurations (there the path raises, by design)
    smin = np.linalg.svd(td.jacobian(robot, np.stack((q0, q1, q2))), compute_uv=False)[:, -1]
    assume(smin.min() > 0.05)
    mid = 0.5 * (T1[:3, 3] + T2[:3, 3])
    bulge = np.cross(T2[:3, 3] - T1[:3, 3], rng.normal(size=3))
    via = mid + 0.3 * np.linalg.norm(T2[:3, 3] - T1[:3, 3]) * bulge / np.linalg.norm(bulge)
    try:
        path = CartesianPath(robot, q0, [("line", T1), ("arc", via, T2), ("joint", q0)])
    except CartesianPathError as err:
        # the failures a drawn path may meet, each confirmed by the oracle: a point
        # near a singular configuration, or a joint limit in the way
        if "singular" in str(err):
            assert_singular(name, err, 1000.0)
        else:
            assert "at its limit" in str(err)
            lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
            assert np.minimum(err.q - lo, hi - err.q).min() <= 0.05
        return
    s3 = path.ss_waypoints[-1]
    assert np.allclose(path(0.0), q0) and np.allclose(path(s3), q0)
    # dense in every piece, not only at the check points
    x = path.cspl.x
    ss = np.unique(np.concatenate([np.linspace(a, b, 12) for a, b in itertools.pairwise(x)]))
    q = path(ss)
    P = placements(name, q)
    # the line: on the segment from T0 to T1, orientation by slerp, at arc length u(s)
    seg, u = path.arc_length(ss)
    on = seg == 0
    L1 = np.linalg.norm(T1[:3, 3] - T0[:3, 3])
    expect = T0[:3, 3] + (u[on] / L1)[:, None] * (T1[:3, 3] - T0[:3, 3])
    assert np.abs(P[on, :3, 3] - expect).max() <= DEV_P
    w = pin.log3(T0[:3, :3].T @ T1[:3, :3])
    R_expect = np.array([T0[:3, :3] @ pin.exp3(w * ui / L1) for ui in u[on]])
    assert angle(P[on, :3, :3], R_expect).max() <= DEV_R
    # the arc: on the circle through T1, via, T2 (centre and radius by the oracle)
    arc = seg == 1
    a, b = via - T1[:3, 3], T2[:3, 3] - T1[:3, 3]
    n = np.cross(a, b)
    A = np.array([a, b, n])
    rhs = np.array([a @ a / 2, b @ b / 2, 0.0])
    c = T1[:3, 3] + np.linalg.solve(A, rhs)
    r = np.linalg.norm(T1[:3, 3] - c)
    pts = P[arc, :3, 3]
    assert np.abs(np.linalg.norm(pts - c, axis=1) - r).max() <= DEV_P
    assert np.abs((pts - c) @ (n / np.linalg.norm(n))).max() <= DEV_P
    # through the via point (not round the other way): within a sample spacing of it
    spacing = np.linalg.norm(np.diff(pts, axis=0), axis=1).max()
    assert np.linalg.norm(pts - via, axis=1).min() <= spacing
    # continuity on the branch: no jump between neighbouring dense points of the
    # line and the arc (the joint move is one quintic piece, sampled coarsely here)
    cart = seg < 2
    assert np.abs(np.diff(q[cart], axis=0)).max() < 0.05
    assert path.max_deviation[0] <= 1e-6 and path.max_deviation[1] <= 1e-5
    # at rest (in s) at every junction: the planners stop there
    assert np.abs(path(path.ss_waypoints, 1)).max() < 1e-9


def test_time_optimal_along_a_line_keeps_the_tool_on_it():
    name = "ur5"
    robot = arm(name)[0]
    q0 = np.array([0.3, -1.2, 1.4, -1.6, -1.5, 0.2])
    T0 = td.fkine(robot, q0)
    T1 = T0.copy()
    T1[:3, 3] += (0.2, -0.1, 0.05)
    T1[:3, :3] = rot((0, 0, 1), 0.4) @ T0[:3, :3]
    path = CartesianPath(robot, q0, [("line", T1)])
    limits = planners.Limits(
        velocity=robot.qd_max, acceleration=np.full(6, 4.0), torque=robot.tau_max
    )
    traj = planners.time_optimal(robot, path, limits)
    assert planners.check(robot, traj, limits).ok
    t = np.linspace(0, traj.duration, 4001)
    P = placements(name, traj.sample(t).q)[:, :3, 3]
    d = (T1[:3, 3] - T0[:3, 3]) / np.linalg.norm(T1[:3, 3] - T0[:3, 3])
    off = (P - T0[:3, 3]) - np.outer((P - T0[:3, 3]) @ d, d)
    # the time scaling samples the path's PPoly; the tool stays on the line
    assert np.linalg.norm(off, axis=1).max() <= DEV_P
    assert np.allclose(P[-1], T1[:3, 3], atol=DEV_P)


def test_tool_offset_is_the_frame_followed():
    robot = arm("ur5")[0]
    q0 = np.array([0.3, -1.2, 1.4, -1.6, -1.5, 0.2])
    tool = np.eye(4)
    tool[:3, 3] = (0.0, 0.05, 0.12)
    T0 = td.fkine(robot, q0) @ tool
    T1 = T0.copy()
    T1[:3, 3] += (0.0, 0.0, -0.08)
    path = CartesianPath(robot, q0, [("line", T1)], tool=tool)
    ss = np.linspace(*path.path_interval, 301)
    P = placements("ur5", path(ss)) @ tool
    assert np.allclose(path.pose(0.0), T0)
    assert np.abs(P[:, :3, 3] - path.pose(ss)[:, :3, 3]).max() <= DEV_P
    assert np.abs(P[:, :2, 3] - T0[:2, 3]).max() <= DEV_P  # straight down


def test_pure_turn_is_parameterised_by_its_angle():
    robot = arm("panda")[0]
    q0 = np.array([0.2, -0.3, 0.1, -2.0, 0.1, 1.8, 0.5])
    T0 = td.fkine(robot, q0)
    T1 = T0.copy()
    T1[:3, :3] = T0[:3, :3] @ rot((1, 0, 0), 0.5)
    path = CartesianPath(robot, q0, [("line", T1)])
    assert np.isclose(path.duration, 0.5)
    P = placements("panda", path(np.linspace(0, 0.5, 101)))
    assert np.abs(P[:, :3, 3] - T0[:3, 3]).max() <= DEV_P
    assert angle(P[-1:, :3, :3], T1[None, :3, :3]).max() <= DEV_R


def test_unreachable_and_singular_poses_name_the_arc_length():
    robot = arm("ur5")[0]
    q0 = np.array([0.3, -1.2, 1.4, -1.6, -1.5, 0.2])
    T0 = td.fkine(robot, q0)
    far = T0.copy()
    far[:3, 3] = T0[:3, 3] + 2.0 * T0[:3, 3] / np.linalg.norm(T0[:3, 3])
    # the continuation runs up to the workspace boundary, where the arm is stretched:
    # a singular point there, or the first pose beyond it out of reach
    with pytest.raises(
        CartesianPathError, match=r"segments\[0\]: (.*out of reach|a singular point).*arc length"
    ) as e:
        CartesianPath(robot, q0, [("line", far)])
    err = e.value
    assert isinstance(err, ValueError) and 0 < err.arc_length < 2.0
    assert err.pose.shape == (4, 4) and err.segment == 0
    assert np.linalg.norm(err.pose[:3, 3] - T0[:3, 3]) > 0.1
    if "singular" in str(err):
        assert_singular("ur5", err, 1000.0)
    # a line ending at the straight-elbow singularity (q3 = 0)
    q_end = np.array([0.3, -0.9, 0.0, -1.6, -1.5, 0.2])
    q_start = np.array([0.3, -1.0, 0.4, -1.6, -1.5, 0.2])
    with pytest.raises(CartesianPathError, match="singular") as e:
        CartesianPath(robot, q_start, [("line", td.fkine(robot, q_end))])
    assert_singular("ur5", e.value, 1000.0)


def assert_singular(name: str, err: CartesianPathError, max_rate: float) -> None:
    """By the oracle: the configuration of a 'singular point' reaches its pose and the
    Jacobian's smallest singular value there is under 1 / max_rate (a joint rate above
    max_rate per unit arc length needs that)."""
    _, model, data, fid = arm(name)
    P = placements(name, err.q[None])[0]
    assert np.abs(P[:3, 3] - err.pose[:3, 3]).max() <= 1e-5
    J = pin.computeFrameJacobian(model, data, err.q, fid, pin.LOCAL_WORLD_ALIGNED)
    assert np.linalg.svd(J, compute_uv=False)[-1] < 1.0 / max_rate


def test_bad_input():
    robot = arm("ur5")[0]
    q0 = np.array([0.3, -1.2, 1.4, -1.6, -1.5, 0.2])
    T0 = td.fkine(robot, q0)
    T1 = T0.copy()
    T1[:3, 3] += (0.05, 0, 0)
    bad = T1.copy()
    bad[:3, :3] *= 1.1
    for args, kwargs, match in (
        (([("line", bad)],), {}, r"segments\[0\]: T: not a rigid transform"),
        (([("arc", T1[:3, 3] + (0.1, 0, 0), T1)],), {}, r"segments\[0\]: .*collinear"),
        (([("line", T0)],), {}, r"segments\[0\]: .*equals the start"),
        (([("circle", T1)],), {}, r"segments\[0\]: expected"),
        (([("line", T1), ("joint", np.zeros(5))],), {}, r"segments\[1\]: expected 6"),
        (([],), {}, "segments: expected at least one"),
        (([("line", T1, 0.01)],), {}, r"segments\[0\]: blend .*no next"),
        (([("line", T1, -1.0), ("line", T0)],), {}, r"segments\[0\]: blend: expected"),
        (([("line", T1)],), {"tool": np.eye(3)}, "tool"),
        (([("line", T1)],), {"tolerance": (0, 1e-5)}, "tolerance"),
    ):
        with pytest.raises(ValueError, match=match):
            CartesianPath(robot, q0, *args, **kwargs)
    with pytest.raises(ValueError, match="q0"):
        CartesianPath(robot, np.full(6, 7.0), [("line", T1)])
    path = CartesianPath(robot, q0, [("line", T1)])
    with pytest.raises(ValueError, match="order"):
        path(0.0, 4)


def moved(T: np.ndarray, d) -> np.ndarray:
    """``T`` translated by ``d`` in the world frame."""
    out = T.copy()
    out[:3, 3] += d
    return out


@SETTINGS
@given(
    name=st.sampled_from(("ur5", "panda")),
    seed=st.integers(0, 2**31 - 1),
    frac=st.floats(0.1, 0.45),
)
@example(name="ur5", seed=47633, frac=0.25)  # its second line leaves the workspace by 2.8 um
def test_blend_stays_on_the_lines_and_inside_its_sphere(name, seed, frac):
    robot = arm(name)[0]
    rng = np.random.default_rng(seed)
    q0 = start_configuration(name, robot, rng)
    assume(np.linalg.svd(td.jacobian(robot, q0), compute_uv=False)[-1] > 0.05)
    T0 = td.fkine(robot, q0)
    d1, d2 = rng.normal(size=3), rng.normal(size=3)
    d1, d2 = 0.08 * d1 / np.linalg.norm(d1), 0.08 * d2 / np.linalg.norm(d2)
    turn = np.arccos(np.clip(d1 @ d2 / 0.0064, -1, 1))
    assume(0.3 < turn < 2.6)
    T1 = moved(T0, d1)
    T1[:3, :3] = rot(rng.normal(size=3), rng.uniform(0, 0.2)) @ T1[:3, :3]
    T2 = moved(T1, d2)
    T2[:3, :3] = rot(rng.normal(size=3), rng.uniform(0, 0.2)) @ T2[:3, :3]
    r = frac * 0.08
    try:
        path = CartesianPath(robot, q0, [("line", T1, r), ("line", T2)])
    except CartesianPathError as err:
        if "singular" in str(err):
            assert_singular(name, err, 1000.0)
        elif "out of reach" in str(err):  # near the workspace's boundary: truly so
            # no branch of the UR5's closed form (a 2.8 um miss at seed 47633), no
            # restart of the global IK on the Panda reaches the pose either
            reach = td.ik_closed_form if name == "ur5" else td.ik
            assert not reach(robot, err.pose).ok
        else:
            assert "at its limit" in str(err)
        return
    assert [len(path.ss_waypoints), path.rest.tolist()] == [
        4,
        [[True, False], [False, False], [False, True]],
    ]
    x = path.cspl.x
    ss = np.unique(np.concatenate([np.linspace(a, b, 10) for a, b in itertools.pairwise(x)]))
    P = placements(name, path(ss))
    seg, u = path.arc_length(ss)
    corner = T1[:3, 3]
    e1, e2 = d1 / 0.08, d2 / 0.08
    A, B = corner - r * e1, corner + r * e2  # where the sphere of radius r cuts the lines
    # the first line up to A, the second from B: on the lines, orientation by their slerps
    for k, Ta, Tb, start_u in ((0, T0, T1, 0.0), (2, T1, T2, r)):
        on = seg == k
        ua = start_u + u[on]
        dirn = (Tb[:3, 3] - Ta[:3, 3]) / 0.08
        assert np.abs(P[on, :3, 3] - (Ta[:3, 3] + ua[:, None] * dirn)).max() <= DEV_P
        w = pin.log3(Ta[:3, :3].T @ Tb[:3, :3])
        R = np.array([Ta[:3, :3] @ pin.exp3(w * v / 0.08) for v in ua])
        assert angle(P[on, :3, :3], R).max() <= DEV_R
    on = seg == 0
    # the corner itself is cut off
    assert np.linalg.norm(P[on, :3, 3] - corner, axis=1).min() >= r - DEV_P
    # the blend: inside the sphere, in the corner's plane, from A to B, by arc length
    mid = seg == 1
    pts = P[mid, :3, 3]
    assert np.linalg.norm(pts - corner, axis=1).max() <= r + DEV_P
    nrm = np.cross(e1, e2) / np.linalg.norm(np.cross(e1, e2))
    assert np.abs((pts - corner) @ nrm).max() <= DEV_P
    ends = placements(name, path(path.ss_waypoints[1:3]))[:, :3, 3]
    assert np.allclose(ends, [A, B], atol=DEV_P)
    fine = np.linspace(*path.ss_waypoints[1:3], 4001)
    G = path.pose(fine)[:, :3, 3]
    chords = np.linalg.norm(np.diff(G, axis=0), axis=1).sum()  # an arc length from below
    assert np.isclose(path.ss_waypoints[2] - path.ss_waypoints[1], chords, rtol=1e-6)
    # orientation continuous through the blend: no step between neighbouring dense samples
    steps = angle(P[:-1, :3, :3], P[1:, :3, :3])
    assert steps.max() <= 2.0 * (np.diff(ss).max() * 10 + 1e-6)
    # running through both junctions: q' continuous and not zero there
    for s_j in path.ss_waypoints[1:3]:
        left, right = path(s_j - 1e-9, 1), path(s_j + 1e-9, 1)
        assert np.abs(left - right).max() <= 1e-5 * np.abs(left).max()
        J = td.jacobian(robot, path(s_j))
        assert np.isclose(np.linalg.norm(J[:3] @ left), 1.0, rtol=1e-4)  # unit tool speed


def test_blend_is_crossed_near_the_tool_speed_limit():
    name = "ur5"
    robot = arm(name)[0]
    q0 = np.array([0.3, -1.2, 1.4, -1.6, -1.5, 0.2])
    T0 = td.fkine(robot, q0)
    T1 = moved(T0, (0.15, 0, 0))
    T2 = moved(T1, (0, 0.15, 0))
    path = CartesianPath(robot, q0, [("line", T1), ("line", T2)], blend=0.05)
    v = 0.25
    limits = planners.Limits(
        velocity=robot.qd_max,
        acceleration=np.full(6, 6.0),
        torque=robot.tau_max,
        tool_velocity=v,
        tool_acceleration=3.0,
    )
    traj = planners.time_optimal(robot, path, limits)
    assert planners.check(robot, traj, limits, path=path).ok
    t = np.linspace(0, traj.duration, 20001)
    P = placements(name, traj.sample(t).q)[:, :3, 3]
    speed = np.linalg.norm(np.diff(P, axis=0), axis=1) / np.diff(t)
    mid = 0.5 * (P[1:] + P[:-1])
    A, B = T1[:3, 3] - (0.05, 0, 0), T1[:3, 3] + (0, 0.05, 0)  # the blend sphere's cuts
    for X in (A, B):  # where the tool crosses the junctions
        k = int(np.argmin(np.linalg.norm(mid - X, axis=1)))
        assert speed[k] > 0.5 * v
    assert speed.max() <= v * (1 + 1e-3)
    # with a constant tool speed asked for, it is held through the blend
    held = planners.time_optimal(robot, path, limits, tool_speed=0.2)
    P = placements(name, held.sample(t / traj.duration * held.duration).q)[:, :3, 3]
    tt = t / traj.duration * held.duration
    speed = np.linalg.norm(np.diff(P, axis=0), axis=1) / np.diff(tt)
    mid = 0.5 * (P[1:] + P[:-1])
    on_arc = np.linalg.norm(mid - T1[:3, 3], axis=1) < 0.05  # inside the blend's sphere
    assert on_arc.sum() > 100
    assert np.abs(speed[on_arc] / 0.2 - 1).max() <= 0.01


def test_a_line_tangent_to_an_arc_runs_through():
    robot = arm("ur5")[0]
    q0 = np.array([0.3, -1.2, 1.4, -1.6, -1.5, 0.2])
    T0 = td.fkine(robot, q0)
    T1 = moved(T0, (0.1, 0, 0))
    # a quarter circle of radius 0.05 leaving T1 along +x, turning towards +y
    c = T1[:3, 3] + (0, 0.05, 0)
    via = c + 0.05 * np.array([np.sin(np.pi / 4), -np.cos(np.pi / 4), 0])
    T2 = moved(T0, c - T0[:3, 3] + (0.05, 0, 0))
    T3 = moved(T2, (0, 0.1, 0))
    path = CartesianPath(robot, q0, [("line", T1), ("arc", via, T2), ("line", T3)])
    assert path.rest.tolist() == [[True, False], [False, False], [False, True]]
    # path_position inverts arc_length; du/ds by central differences of arc_length
    ss = np.linspace(*path.path_interval, 41)[1:-1]
    k, u = path.arc_length(ss)
    for j in range(3):
        m = k == j
        s_back, du, _ = path.path_position(j, u[m])
        assert np.allclose(s_back, ss[m], atol=1e-12)
        h = 1e-6
        fd = (path.arc_length(ss[m] + h)[1] - path.arc_length(ss[m] - h)[1]) / (2 * h)
        assert np.allclose(du, fd, atol=1e-6)
    P = placements("ur5", path(np.linspace(*path.path_interval, 801)))
    assert np.abs(P[:, 2, 3] - T0[2, 3]).max() <= DEV_P  # a planar path


def test_bad_blends_are_named():
    robot = arm("ur5")[0]
    q0 = np.array([0.3, -1.2, 1.4, -1.6, -1.5, 0.2])
    T0 = td.fkine(robot, q0)
    T1, T2 = moved(T0, (0.05, 0, 0)), moved(T0, (0.05, 0.1, 0))
    for segs, kw, match in (
        ([("line", T1, 0.06), ("line", T2)], {}, r"segments\[0\]: blend: .*longer than"),
        ([("line", T1), ("line", T2)], {"blend": 0.05}, r"segments\[0\]: blend: .*longer than"),
        ([("line", T1, 0.01), ("joint", q0)], {}, r"segments\[0\]: blend 0.01: only a corner"),
        ([("line", T1), ("line", T0)], {"blend": 0.01}, "reverses"),
        ([("line", T1, {"radius": 1}), ("line", T2)], {}, r"segments\[0\]: blend: expected"),
    ):
        with pytest.raises(ValueError, match=match):
            CartesianPath(robot, q0, segs, **kw)


@SETTINGS
@given(
    name=st.sampled_from(("ur5", "panda")),
    seed=st.integers(0, 2**31 - 1),
    v=st.floats(0.05, 0.2),
)
def test_a_wide_blend_is_crossed_at_speed(name, seed, v):
    """time_optimal under a tool speed limit keeps more than half of it at both ends of a
    wide blend (a rest there would force zero), on random corners of 0.3-1.6 rad."""
    robot = arm(name)[0]
    rng = np.random.default_rng(seed)
    q0 = start_configuration(name, robot, rng)
    assume(np.linalg.svd(td.jacobian(robot, q0), compute_uv=False)[-1] > 0.1)
    T0 = td.fkine(robot, q0)
    d1, d2 = rng.normal(size=3), rng.normal(size=3)
    d1, d2 = 0.1 * d1 / np.linalg.norm(d1), 0.1 * d2 / np.linalg.norm(d2)
    assume(0.3 < np.arccos(np.clip(d1 @ d2 / 0.01, -1, 1)) < 1.6)
    T1 = moved(T0, d1)
    T2 = moved(T1, d2)
    try:
        path = CartesianPath(robot, q0, [("line", T1), ("line", T2)], blend=0.04)
    except CartesianPathError:
        assume(False)
    limits = planners.Limits(
        velocity=robot.qd_max,
        acceleration=np.full(robot.n, 10.0),
        torque=robot.tau_max,
        tool_velocity=v,
    )
    traj = planners.time_optimal(robot, path, limits)
    t = np.linspace(0, traj.duration, 6001)
    P = placements(name, traj.sample(t).q)[:, :3, 3]
    speed = np.linalg.norm(np.diff(P, axis=0), axis=1) / np.diff(t)
    mid = 0.5 * (P[1:] + P[:-1])
    for X in placements(name, path(path.ss_waypoints[1:3]))[:, :3, 3]:  # blend ends
        k = int(np.argmin(np.linalg.norm(mid - X, axis=1)))
        assert speed[k] > 0.5 * v
    assert speed.max() <= v * (1 + 1e-3)
