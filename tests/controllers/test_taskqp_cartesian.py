"""TaskQP on a Cartesian reference (``controllers.ToolReference``) and simulate's tool errors.

Oracles: Pinocchio's frame placement (``pin.framesForwardKinematics`` of the
``tool`` frame, not ``trajdyn.fkine`` that the code uses) for the tool's pose
along the simulated run and along the reference's joint path; the line written
out here (start + u * direction) for the geometric pose; finite differences of
the reference's own samples for its time derivatives; the FK-of-the-joint-
reference law (TaskQP without a Cartesian reference) for the Cartesian law's
torques.

The goal case: the Panda on a 0.3 m line at 0.5 m/s, a 2 kg payload the
controller does not know (``tune.with_payload``), 1 kHz, PID gains from
``tune.gains``: the tool within 1 mm during the motion and 0.1 mm 0.5 s after.

A few examples by default; ``TRAJDYN_PROPERTY_EXAMPLES=200`` for more.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given
from hypothesis import strategies as st
from properties import property_settings
from tool_frames import arm, placements

import controllers
import planners
import trajdyn as td
from controllers import TaskQP, ToolReference, simulate, testing, tool_vector, tune

SETTINGS = property_settings(5)
DT = 1e-3
Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785])  # the Panda, elbow bent, wrist clear
LINE = np.array([0.0, 0.3, 0.0])  # m, in the world frame
SPEED, ACCEL = 0.5, 2.5  # m/s, m/s^2
PAYLOAD = 2.0  # kg, at the tool point, unknown to the controller
WN = 80.0  # rad/s, zeta = 1, integral pole wn / 2 (tune.gains' default)


def angles(Ra: np.ndarray, Rb: np.ndarray) -> np.ndarray:
    R = Ra @ np.swapaxes(Rb, -1, -2)
    return np.array([np.linalg.norm(pin.log3(r)) for r in R.reshape(-1, 3, 3)])


@functools.cache
def line_path(length: float = 0.3):
    robot = arm("panda")[0]
    T1 = td.fkine(robot, Q0).copy()
    T1[:3, 3] += LINE / np.linalg.norm(LINE) * length
    return planners.CartesianPath(robot, Q0, [("line", T1)])


@functools.cache
def goal_run(tool_reference: bool = True):
    path = line_path()
    ref = ToolReference(path, SPEED, ACCEL)
    plant = tune.with_payload(path.robot, PAYLOAD)
    gt = tune.gains(6, wn=WN, zeta=1.0, integral=True, dt=DT, report=False)
    gp = tune.gains(7, wn=WN, zeta=1.0, integral=True, dt=DT, report=False)
    ctl = TaskQP(
        path.robot,
        gp.Kp,
        gp.Kd,
        DT,
        Ki=gp.Ki,
        Kp_task=gt.Kp,
        Kd_task=gt.Kd,
        Ki_task=gt.Ki,
        tool_reference=tool_reference,
    )
    return ref, simulate(plant, ctl, ref, t_final=ref.duration + 0.5)


def test_goal_panda_line_with_an_unknown_payload():
    ref, res = goal_run()
    s = res.stats
    assert not s["diverged"] and s["fallbacks"] == 0 and s["saturated_periods"] == 0
    assert ref.peak_speed[0] == pytest.approx(SPEED)  # the line reaches its speed
    motion = res.t <= ref.duration
    assert np.max(res.tool_position_error[motion]) <= 1e-3
    assert res.t[-1] == pytest.approx(ref.duration + 0.5)
    assert s["tool"]["position_end"] <= 1e-4
    assert s["tool"]["position_max"] <= 1e-3
    # the payload matters: with the model's gravity only, the start sags by millimetres
    # (the controller's integral removes it), so the goal is not met by a perfect model
    assert s["tool"]["position_max"] > 1e-4


def test_tool_errors_against_pinocchio():
    ref, res = goal_run()
    P = placements("panda", res.q)
    # the reference pose: the line written out, the start orientation held
    T0 = td.fkine(ref.robot, Q0)
    _, u, _, _ = ref.arc_length(np.minimum(res.t, ref.duration))
    d = LINE / np.linalg.norm(LINE)
    G_p = T0[:3, 3] + u[:, None] * d
    np.testing.assert_allclose(res.tool_pose_ref[:, :3, 3], G_p, atol=1e-12)
    R0 = np.broadcast_to(T0[:3, :3], (len(u), 3, 3))
    np.testing.assert_allclose(res.tool_pose_ref[:, :3, :3], R0, atol=1e-12)
    dp = np.linalg.norm(P[:, :3, 3] - G_p, axis=1)
    dr = angles(T0[:3, :3], P[:, :3, :3])
    np.testing.assert_allclose(res.tool_position_error, dp, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(res.tool_orientation_error, dr, rtol=1e-6, atol=1e-10)
    s = res.stats["tool"]
    assert s["position_max"] == pytest.approx(dp.max(), rel=1e-9)
    assert s["position_rms"] == pytest.approx(np.sqrt(np.mean(dp**2)), rel=1e-9)
    assert s["position_end"] == pytest.approx(dp[-1], rel=1e-6, abs=1e-12)
    assert s["orientation_max"] == pytest.approx(dr.max(), rel=1e-6)
    assert s["orientation_rms"] == pytest.approx(np.sqrt(np.mean(dr**2)), rel=1e-6)
    assert s["orientation_end"] == pytest.approx(dr[-1], rel=1e-5, abs=1e-12)


def test_joint_reference_tracks_the_line():
    """The reference's joint path puts Pinocchio's tool on the line (to the path's
    tolerance), and its velocity and acceleration are the time derivatives of its samples."""
    path = line_path()
    ref = ToolReference(path, SPEED, ACCEL)
    t = np.linspace(0.0, ref.duration, 401)
    js, ts = ref.sample(t), ref.tool_sample(t)
    P = placements("panda", js.q)
    np.testing.assert_allclose(P[:, :3, 3], ts.pose[:, :3, 3], atol=2e-6)
    assert angles(P[:, :3, :3], ts.pose[:, :3, :3]).max() < 2e-5
    # central differences: O(h) where the path's third derivative jumps (its pieces' ends)
    h = 1e-6
    a, b = ref.sample(t[1:-1] - h), ref.sample(t[1:-1] + h)
    np.testing.assert_allclose((b.q - a.q) / (2 * h), js.qd[1:-1], atol=1e-6)
    np.testing.assert_allclose((b.qd - a.qd) / (2 * h), js.qdd[1:-1], atol=1e-4)
    # the twist is the line's direction times the speed; the speed law peaks at SPEED
    d = LINE / np.linalg.norm(LINE)
    np.testing.assert_allclose(ts.twist[:, :3], np.outer(ts.twist[:, :3] @ d, d), atol=1e-12)
    np.testing.assert_allclose(ts.twist[:, 3:], 0.0, atol=1e-12)
    assert np.max(ts.twist[:, :3] @ d) == pytest.approx(SPEED)
    assert np.max(np.abs(ts.acceleration[:, :3] @ d)) <= ACCEL * (1 + 1e-9)
    # the joint velocity moves Pinocchio's tool at the reference twist (the path's tolerance)
    _, model, data, fid = arm("panda")
    for qk, qdk, vk in zip(js.q[::20], js.qd[::20], ts.twist[::20], strict=True):
        pin.computeJointJacobians(model, data, qk)
        pin.framesForwardKinematics(model, data, qk)
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
        np.testing.assert_allclose(J @ qdk, vk, atol=1e-4 * SPEED)


def test_line_joint_move_and_arc():
    """Three segments, each from rest to rest: the tool reference of the joint move is
    Pinocchio's tool on the joint line, of the arc the circle; the joint reference's
    derivatives are its samples' (central differences)."""
    robot = arm("panda")[0]
    T0 = td.fkine(robot, Q0)
    T1 = T0.copy()
    T1[:3, 3] += [0.0, 0.05, 0.0]
    q2 = Q0 + np.array([0.05, 0.05, 0.0, 0.05, 0.0, -0.05, 0.1])
    T2 = td.fkine(robot, q2)
    T3 = T2.copy()
    T3[:3, 3] += [0.0, 0.0, 0.06]
    via = T2[:3, 3] + [0.02, 0.0, 0.03]
    path = planners.CartesianPath(robot, Q0, [("line", T1), ("joint", q2), ("arc", via, T3)])
    ref = ToolReference(path, 0.2, 1.0)
    assert ref.segment_times.size == 4
    t = np.linspace(0.0, ref.duration, 601)
    js, ts = ref.sample(t), ref.tool_sample(t)
    P = placements("panda", js.q)
    np.testing.assert_allclose(P[:, :3, 3], ts.pose[:, :3, 3], atol=2e-6)
    assert angles(P[:, :3, :3], ts.pose[:, :3, :3]).max() < 2e-5
    k, _, ud, _ = ref.arc_length(t)
    ends = ref.arc_length(ref.segment_times)
    np.testing.assert_allclose(ends[2], 0.0, atol=1e-12)  # at rest at each junction
    np.testing.assert_array_equal(ends[0], [0, 1, 2, 2])  # each segment starts at u = 0
    np.testing.assert_allclose(ends[1], [0, 0, 0, np.diff(path.ss_waypoints)[-1]], atol=1e-12)
    on_arc = k == 2
    seg = path._segments[2]
    radius = np.linalg.norm(ts.pose[on_arc, :3, 3] - seg.center, axis=1)
    np.testing.assert_allclose(radius, seg.radius, atol=1e-12)
    speed = np.linalg.norm(ts.twist[on_arc, :3], axis=1)
    np.testing.assert_allclose(speed, ud[on_arc], atol=1e-12)
    # the arc's acceleration: centripetal v^2 / r plus the tangential u''
    tangent = ts.twist[on_arc, :3] / np.maximum(speed, 1e-300)[:, None]
    a_n = ts.acceleration[on_arc, :3] - tangent * ref.arc_length(t[on_arc])[3][:, None]
    np.testing.assert_allclose(np.linalg.norm(a_n, axis=1), speed**2 / seg.radius, atol=1e-9)
    h = 1e-6
    a, b = ref.sample(t[1:-1] - h), ref.sample(t[1:-1] + h)
    np.testing.assert_allclose((b.q - a.q) / (2 * h), js.qd[1:-1], atol=1e-6)
    np.testing.assert_allclose((b.qd - a.qd) / (2 * h), js.qdd[1:-1], atol=2e-4)
    c, d = ref.tool_sample(t[1:-1] - h), ref.tool_sample(t[1:-1] + h)
    fd_p = (d.pose[:, :3, 3] - c.pose[:, :3, 3]) / (2 * h)
    np.testing.assert_allclose(fd_p, ts.twist[1:-1, :3], atol=1e-6)
    np.testing.assert_allclose((d.twist - c.twist) / (2 * h), ts.acceleration[1:-1], atol=2e-4)


@SETTINGS
@given(
    speed=st.floats(0.05, 1.0),
    accel=st.floats(0.5, 10.0),
    length=st.sampled_from([0.05, 0.3]),
)
def test_time_law_property(speed, accel, length):
    """The arc-length law against its integral and derivative taken numerically, and the
    speed and acceleration it promises."""
    ref = ToolReference(line_path(length), speed, accel)
    t = np.linspace(0.0, ref.duration, 4001)
    _, u, ud, udd = ref.arc_length(t)
    assert u[0] == 0.0 and u[-1] == pytest.approx(length, abs=1e-12)
    assert ud[0] == 0.0 and ud[-1] == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.diff(u) >= -1e-15)
    # trapezoidal integral of u' and u'' (O(h^2))
    h = t[1] - t[0]
    u_int = np.concatenate([[0.0], np.cumsum(0.5 * h * (ud[1:] + ud[:-1]))])
    ud_int = np.concatenate([[0.0], np.cumsum(0.5 * h * (udd[1:] + udd[:-1]))])
    np.testing.assert_allclose(u_int, u, atol=1e-5 * length + 1e-9)
    np.testing.assert_allclose(ud_int, ud, atol=1e-4 * speed)
    assert ud.max() <= speed * (1 + 1e-12)
    assert np.abs(udd).max() <= accel * (1 + 1e-6)
    # the speed is reached when the line is long enough for both ramps (each covers
    # v Ta / 2 with Ta = 1.875 v / a), else the peak is the one that fills the line
    need = 1.875 * speed**2 / accel
    peak = speed if length >= need else np.sqrt(length * accel / 1.875)
    assert ud.max() == pytest.approx(peak, rel=1e-6)


def _fk_reference(robot, traj):
    """The tool motion of a joint trajectory, computed outside the law (trajdyn.fkine,
    jacobian, jacobian_dot): an object simulate takes as a Cartesian reference."""

    class FKReference:
        duration = traj.duration

        def __init__(self):
            self.robot = robot

        def sample(self, t):
            return traj.sample(t)

        def tool_sample(self, t):
            q, qd, qdd = traj.sample(t)[:3]
            q, qd, qdd = (np.atleast_2d(x) for x in (q, qd, qdd))
            J = td.jacobian(robot, q).reshape(-1, 6, robot.n)
            tw = np.einsum("kij,kj->ki", J, qd)
            acc = np.einsum("kij,kj->ki", J, qdd) + td.jacobian_dot(robot, q, qd).reshape(-1, 6)
            return td.fkine(robot, q).reshape(-1, 4, 4), tw, acc

    return FKReference()


@pytest.mark.parametrize("integral", [False, True])
def test_fk_reference_gives_todays_torques(integral):
    arm = testing.arm7()
    q1 = Q0 + np.array([0.4, 0.3, -0.3, 0.3, 0.4, -0.3, 0.5])
    traj = testing.quintic(arm, Q0, q1, 0.3, hold=0.05)
    kw = {"Kp_task": 900.0, "Kd_task": 60.0}
    if integral:
        kw.update(Ki=50.0, Ki_task=3000.0)
    plant = tune.with_payload(arm, 1.0)  # errors for the integral to act on
    today = simulate(plant, TaskQP(arm, 100.0, 20.0, DT, **kw), traj)
    cart = simulate(
        plant, TaskQP(arm, 100.0, 20.0, DT, tool_reference=True, **kw), _fk_reference(arm, traj)
    )
    assert today.stats["fallbacks"] == 0
    np.testing.assert_allclose(cart.tau_cmd, today.tau_cmd, rtol=0, atol=1e-9)
    np.testing.assert_allclose(cart.q, today.q, rtol=0, atol=1e-9)
    # and the one-call interface: the same command from (pose, twist, acceleration)
    c = TaskQP(arm, 100.0, 20.0, DT, tool_reference=True, **kw)
    d = TaskQP(arm, 100.0, 20.0, DT, **kw)
    q, qd, qdd = traj.sample(0.1)[:3]
    T, tw, acc = (x[0] for x in _fk_reference(arm, traj).tool_sample(0.1))
    qm = q + 1e-3
    tau = c(qm, qd, q, qd, qdd, tool=(T, tw, acc))
    np.testing.assert_allclose(tau, d(qm, qd, q, qd, qdd), rtol=0, atol=1e-9)


def test_tool_errors_of_a_joint_reference():
    """Without a Cartesian reference the tool's reference pose is fkine of q_ref."""
    arm = testing.arm7()
    q1 = Q0 + np.array([0.2, 0.1, -0.1, 0.2, 0.1, -0.1, 0.2])
    traj = testing.quintic(arm, Q0, q1, 0.2)
    res = simulate(tune.with_payload(arm, 1.0), controllers.ComputedTorque(arm, 400.0, 40.0), traj)
    P, Pr = placements("panda", res.q), placements("panda", res.q_ref)
    dp = np.linalg.norm(P[:, :3, 3] - Pr[:, :3, 3], axis=1)
    np.testing.assert_allclose(res.tool_position_error, dp, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(
        res.tool_orientation_error, angles(Pr[:, :3, :3], P[:, :3, :3]), rtol=1e-6, atol=1e-10
    )
    assert res.stats["tool"]["position_max"] > 1e-5  # the payload shows


def test_bad_input():
    path = line_path()
    arm = path.robot
    for bad in (0.0, -1.0, float("nan"), float("inf"), "fast"):
        with pytest.raises(ValueError, match="speed"):
            ToolReference(path, bad, 1.0)
        with pytest.raises(ValueError, match="acceleration"):
            ToolReference(path, 1.0, bad)
    with pytest.raises(ValueError, match="path"):
        ToolReference(np.zeros((3, 7)), 0.5, 1.0)
    with pytest.raises(ValueError, match="tool_reference"):
        TaskQP(arm, 100.0, 20.0, DT, tool_reference="yes")
    c = TaskQP(arm, 100.0, 20.0, DT, tool_reference=True)
    d = TaskQP(arm, 100.0, 20.0, DT)
    z = np.zeros(7)
    T = td.fkine(arm, Q0)
    with pytest.raises(ValueError, match="tool"):
        c(Q0, z, Q0, z, z)
    with pytest.raises(ValueError, match="tool"):
        d(Q0, z, Q0, z, z, tool=(T, np.zeros(6), np.zeros(6)))
    with pytest.raises(ValueError, match="tool"):
        c(Q0, z, Q0, z, z, tool=T)
    with pytest.raises(ValueError, match="twist"):
        c(Q0, z, Q0, z, z, tool=(T, np.zeros(3), np.zeros(6)))
    with pytest.raises(ValueError, match="acceleration"):
        c(Q0, z, Q0, z, z, tool=(T, np.zeros(6), np.full(6, np.nan)))
    skew = T.copy()
    skew[:3, :3] *= 1.1
    with pytest.raises(ValueError, match="pose"):
        tool_vector(skew, np.zeros(6), np.zeros(6))
    with pytest.raises(ValueError, match="pose"):
        tool_vector(np.eye(3), np.zeros(6), np.zeros(6))
    # a Cartesian controller on a joint trajectory, and on another tool frame
    traj = testing.quintic(arm, Q0, Q0 + 0.1, 0.05)
    with pytest.raises(ValueError, match="tool_sample"):
        simulate(arm, c, traj)
    offset = np.eye(4)
    offset[2, 3] = 0.1
    shifted = dataclasses.replace(arm, tool=np.asarray(arm.tool) @ offset)
    with pytest.raises(ValueError, match="tool frame"):
        simulate(
            arm,
            TaskQP(shifted, 100.0, 20.0, DT, tool_reference=True),
            ToolReference(path, SPEED, ACCEL),
        )


def test_tool_vector_layout():
    rng = np.random.default_rng(3)
    R = pin.exp3(rng.normal(size=3))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, rng.normal(size=3)
    v, a = rng.normal(size=6), rng.normal(size=6)
    x = tool_vector(T, v, a)
    np.testing.assert_array_equal(x[:3], T[:3, 3])
    np.testing.assert_array_equal(x[3:12].reshape(3, 3, order="F"), R)
    np.testing.assert_array_equal(x[12:18], v)
    np.testing.assert_array_equal(x[18:], a)
    X = tool_vector(np.stack([T, T]), np.stack([v, v]), np.stack([a, a]))
    assert X.shape == (2, 24)
    np.testing.assert_array_equal(X[1], x)


def test_tool_errors_of_a_diverged_run():
    """A run that leaves the finite numbers reports the tool's errors up to its last
    finite state."""
    arm = testing.arm7()
    traj = testing.quintic(arm, Q0, Q0 + 0.05, 0.2)
    # Kd dt = 10: the sampled loop is unstable (|1 - Kd dt| > 1)
    res = simulate(arm, controllers.ComputedTorque(arm, 1e2, 1e4), traj, saturate=False)
    assert res.stats["diverged"]
    finite = np.isfinite(res.tool_position_error)
    assert finite[0] and not finite[-1]
    s = res.stats["tool"]
    assert all(np.isfinite(v) for v in s.values())
    assert s["position_max"] == pytest.approx(np.nanmax(res.tool_position_error))
    assert s["position_end"] == res.tool_position_error[finite][-1]


def test_joint_reference_on_a_blended_path():
    """Through a blend the path runs at du/ds = 1 (no rest): the reference's joint path
    still puts Pinocchio's tool at the reference pose, on every piece."""
    robot = arm("panda")[0]
    T0 = td.fkine(robot, Q0)
    T1, T2 = T0.copy(), T0.copy()
    T1[:3, 3] += [0.0, 0.15, 0.0]
    T2[:3, 3] += [0.0, 0.15, -0.12]
    path = planners.CartesianPath(robot, Q0, [("line", T1), ("line", T2)], blend=0.04)
    ref = ToolReference(path, 0.3, 2.0)
    t = np.linspace(0.0, ref.duration, 601)
    js, ts = ref.sample(t), ref.tool_sample(t)
    P = placements("panda", js.q)
    np.testing.assert_allclose(P[:, :3, 3], ts.pose[:, :3, 3], atol=2e-6)
    assert angles(P[:, :3, :3], ts.pose[:, :3, :3]).max() < 2e-5
    h = 1e-6
    a, b = ref.sample(t[1:-1] - h), ref.sample(t[1:-1] + h)
    np.testing.assert_allclose((b.q - a.q) / (2 * h), js.qd[1:-1], atol=1e-6)
