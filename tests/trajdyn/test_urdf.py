"""URDF and Pinocchio conversion: every case a real URDF has comes out right or raises.

Numbers are checked against Pinocchio's own reading of the same file
(``pin.buildModelFromUrdf``) and against the values written in the files.
"""

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from test_pinocchio import mixed_robot

import trajdyn as td
from trajdyn import urdf
from trajdyn.models import panda, puma560, ur5

DATA = Path(__file__).parents[1] / "data"
TESTBOT = DATA / "testbot.urdf"

INERTIAL = (
    '<inertial><origin xyz="{x} 0.01 0.02"/><mass value="{m}"/>'
    '<inertia ixx="0.01" iyy="0.02" izz="0.015" ixy="0" ixz="0" iyz="0"/></inertial>'
)


def link(name, m=1.0, x=0.05):
    return f'<link name="{name}">{INERTIAL.format(m=m, x=x)}</link>'


def joint(name, parent, child, kind="revolute", axis="0 0 1", xyz="0 0 0.1", limit=True):
    lim = '<limit lower="-1" upper="1" velocity="2" effort="20"/>' if limit else ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{xyz}" rpy="0.1 0.2 0.3"/><axis xyz="{axis}"/>{lim}</joint>'
    )


def write(tmp_path, body, name="r"):
    path = tmp_path / f"{name}.urdf"
    path.write_text(f'<?xml version="1.0"?><robot name="{name}">{body}</robot>')
    return path


GRIPPER = "".join(
    [
        '<link name="base"/>',
        joint("a1", "base", "l1"),
        link("l1", 2.0),
        joint("a2", "l1", "l2", axis="0 1 0"),
        link("l2", 1.5),
        joint("hand_joint", "l2", "hand", kind="fixed"),
        link("hand", 0.7),
        joint("finger_l", "hand", "fl", kind="prismatic", axis="0 1 0"),
        link("fl", 0.1, x=0.0),
        joint("finger_r", "hand", "fr", kind="prismatic", axis="0 -1 0"),
        link("fr", 0.1, x=0.0),
    ]
)


def rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(1.0, np.max(np.abs(b))))


def test_testbot_structure():
    r = td.Robot.from_urdf(TESTBOT, tool="tool0")
    assert r.name == "testbot"
    assert r.joint_names == ["j1", "j2", "j3", "j4"]
    assert [x.joint for x in r.links] == ["revolute", "revolute", "prismatic", "revolute"]
    assert all(x.convention == "urdf" for x in r.links)
    np.testing.assert_allclose(
        [x.axis for x in r.links], [[0, 0, 1], [0, 0.6, 0.8], [-1, 0, 0], [0, -1, 0]], atol=1e-15
    )
    # limits: continuous j2 has no position limit but keeps velocity and effort
    assert r.links[0].qlim == (-2.5, 2.5)
    assert r.links[1].qlim is None
    assert r.links[2].qlim == (-0.2, 0.3)
    np.testing.assert_array_equal(r.qd_max, [3.0, 4.0, 0.5, 2.0])
    np.testing.assert_array_equal(r.tau_max, [50.0, 30.0, 200.0, 10.0])
    # <dynamics damping friction> -> viscous B and Coulomb Tc, gear ratio 1
    assert [x.B for x in r.links] == [0.5, 0.0, 2.0, 0.0]
    assert [x.Tc for x in r.links] == [(0.2, -0.2), (0.0, 0.0), (1.0, -1.0), (0.0, 0.0)]
    assert all(x.G == 1.0 and x.Jm == 0.0 for x in r.links)
    # the tool is the tool0 link, 0.12 m along z of link4
    np.testing.assert_allclose(np.array(r.tool)[:3, 3], [0, 0, 0.12])
    np.testing.assert_allclose(r.gravity, [0, 0, -9.81])


def test_mass_after_fixed_joint_is_merged():
    r = td.Robot.from_urdf(TESTBOT)
    # link2 (2.0 kg) carries link2b (1.5 kg) on a fixed joint
    assert [x.m for x in r.links] == [3.0, 3.5, 1.0, 0.5]
    # the merged centre of mass, in link2's frame: (2.0 c2 + 1.5 T c2b) / 3.5
    T = pin.SE3(pin.rpy.rpyToMatrix(0, 0.5, 0), np.array([0.4, 0, 0]))
    c = (2.0 * np.array([0.2, 0, 0.01]) + 1.5 * T.act(np.array([0, 0.03, 0.02]))) / 3.5
    np.testing.assert_allclose(r.links[1].r, c, rtol=1e-14)
    # and gravity feels it: the world-frame centre of mass of the moving links
    q = np.array([0.3, -0.7, 0.1, 0.4])
    frames = td.fkine(r, q, frames=True)
    com = sum(x.m * (F[:3, :3] @ x.r + F[:3, 3]) for x, F in zip(r.links, frames, strict=True))
    model = pin.buildModelFromUrdf(str(TESTBOT))
    data = model.createData()
    pin.centerOfMass(model, data, urdf.q_to_pinocchio(model, q))
    # Pinocchio's centre of mass leaves out base_link, fixed to the world, as trajdyn does
    assert sum(x.m for x in r.links) == pytest.approx(data.mass[0], rel=1e-14)
    np.testing.assert_allclose(com / data.mass[0], data.com[0], rtol=1e-13)


def test_continuous_joint_is_one_angle():
    model = pin.buildModelFromUrdf(str(TESTBOT))
    assert (model.nq, model.nv) == (5, 4)
    r = td.Robot.from_urdf(TESTBOT)
    assert r.n == 4
    rng = np.random.default_rng(1)
    q = rng.uniform(-np.pi, np.pi, (5, 4))
    qp = urdf.q_to_pinocchio(model, q)
    np.testing.assert_allclose(qp[:, 1], np.cos(q[:, 1]))
    np.testing.assert_allclose(qp[:, 2], np.sin(q[:, 1]))
    np.testing.assert_allclose(urdf.q_from_pinocchio(model, qp), q, rtol=1e-14, atol=1e-15)
    # a full turn of the continuous joint changes nothing
    q2 = q + np.array([0, 2 * np.pi, 0, 0])
    np.testing.assert_allclose(td.fkine(r, q2), td.fkine(r, q), atol=1e-14)


def test_friction_is_what_pinocchio_leaves_out():
    r = td.Robot.from_urdf(TESTBOT)
    model = pin.buildModelFromUrdf(str(TESTBOT))
    data = model.createData()
    rng = np.random.default_rng(2)
    q, qd, qdd = rng.normal(size=(3, 4))
    tau = td.rne(r, q, qd, qdd)
    tau_pin = pin.rnea(model, data, urdf.q_to_pinocchio(model, q), qd, qdd)
    # Pinocchio's rnea has no damping or dry friction: the difference is trajdyn's friction
    np.testing.assert_allclose(tau - td.friction(r, qd), tau_pin, rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(tau - tau_pin)) > 0.1


def test_links_fixed_to_the_world_are_dropped_without_effect(tmp_path):
    heavy = write(
        tmp_path,
        '<link name="world"/><joint name="w" type="fixed"><parent link="world"/>'
        '<child link="plate"/></joint>'
        + link("plate", 50.0)
        + joint("a1", "plate", "l1")
        # a massless joint child holds the mass of the link fixed after it
        + '<link name="l1"/><joint name="f" type="fixed"><parent link="l1"/><child link="l1b"/>'
        '<origin xyz="0.3 0 0"/></joint>' + link("l1b", 2.0),
    )
    r = td.Robot.from_urdf(heavy)
    assert r.n == 1
    assert r.links[0].m == 2.0
    np.testing.assert_allclose(r.links[0].r, [0.35, 0.01, 0.02])


def test_tree_raises_and_fixed_joints_lock_it(tmp_path):
    path = write(tmp_path, GRIPPER)
    with pytest.raises(ValueError, match=r"tree.*finger_l.*finger_r"):
        td.Robot.from_urdf(path)
    r = td.Robot.from_urdf(path, fixed_joints=["finger_l", "finger_r"])
    assert r.joint_names == ["a1", "a2"]
    # hand and both fingers are merged into link 2
    assert r.links[1].m == pytest.approx(1.5 + 0.7 + 0.1 + 0.1, rel=1e-15)
    # agrees with Pinocchio's own reduced model, with the fingers at given positions too
    model = pin.buildModelFromUrdf(str(path))
    for positions in (None, {"finger_l": 0.02, "finger_r": -0.03}):
        q_ref = pin.neutral(model)
        if positions:
            q_ref[2:] = [0.02, -0.03]
            r = td.Robot.from_urdf(path, fixed_joints=positions)
        reduced = pin.buildReducedModel(model, [3, 4], q_ref)
        data = reduced.createData()
        q, qd, qdd = np.random.default_rng(3).normal(size=(3, 2))
        assert rel(td.rne(r, q, qd, qdd), pin.rnea(reduced, data, q, qd, qdd)) < 1e-12
        assert rel(td.inertia(r, q), pin.crba(reduced, data, q)) < 1e-12
    # locking an arm joint moves the fingers' branch onto a1: still a tree
    with pytest.raises(ValueError, match="tree"):
        td.Robot.from_urdf(path, fixed_joints=["a2"])
    with pytest.raises(ValueError, match="no joint named 'thumb'"):
        td.Robot.from_urdf(path, fixed_joints=["thumb"])


def test_fixed_joints_lock_a_continuous_joint_at_an_angle():
    model = pin.buildModelFromUrdf(str(TESTBOT))
    r = td.Robot.from_urdf(TESTBOT, fixed_joints={"j2": 0.7})
    assert r.joint_names == ["j1", "j3", "j4"]
    full = td.Robot.from_urdf(TESTBOT).without_friction()
    q = np.array([0.3, 0.1, -0.2])
    # the locked robot is the full one with q2 = 0.7, statically
    qfull = np.insert(q, 1, 0.7)
    np.testing.assert_allclose(td.fkine(r, q), td.fkine(full, qfull), atol=1e-14)
    g_full = td.gravload(full, qfull)
    np.testing.assert_allclose(td.gravload(r, q), g_full[[0, 2, 3]], atol=1e-12)
    assert model.nq == 5  # the input model is untouched


def test_floating_base_raises(tmp_path):
    with pytest.raises(ValueError, match="floating base"):
        td.Robot.from_pinocchio(pin.buildModelFromUrdf(str(TESTBOT), pin.JointModelFreeFlyer()))
    floating = write(
        tmp_path, '<link name="w"/>' + joint("fly", "w", "b", kind="floating") + link("b")
    )
    with pytest.raises(ValueError, match="floating base"):
        td.Robot.from_urdf(floating)


@pytest.mark.parametrize("kind", ["planar", "spherical"])
def test_unsupported_joint_types_raise(tmp_path, kind):
    body = '<link name="w"/>' + joint("a1", "w", "l1") + link("l1")
    if kind == "planar":
        body += joint("p", "l1", "l2", kind="planar") + link("l2")
        path = write(tmp_path, body)
        with pytest.raises(ValueError, match="JointModelPlanar"):
            td.Robot.from_urdf(path)
    else:
        model = pin.Model()
        model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
        with pytest.raises(ValueError, match="JointModelSpherical"):
            td.Robot.from_pinocchio(model)


def test_bad_arguments_raise(tmp_path):
    with pytest.raises(ValueError, match="no URDF file"):
        td.Robot.from_urdf(tmp_path / "missing.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(ValueError, match="could not parse"):
        td.Robot.from_urdf(bad)
    with pytest.raises(ValueError, match="no frame named 'flange'"):
        td.Robot.from_urdf(TESTBOT, tool="flange")
    with pytest.raises(ValueError, match="not to the last joint"):
        td.Robot.from_urdf(TESTBOT, tool="link2b")
    with pytest.raises(ValueError, match=r"pinocchio\.Model"):
        td.Robot.from_pinocchio("not a model")
    with pytest.raises(ValueError, match="no moving joints"):
        td.Robot.from_pinocchio(pin.Model())


def test_missing_limits_become_none(tmp_path):
    path = write(
        tmp_path,
        '<link name="w"/>' + joint("c", "w", "l1", kind="continuous", limit=False) + link("l1"),
    )
    r = td.Robot.from_urdf(path)
    assert r.links[0].qlim is None
    assert r.links[0].qd_max is None and r.links[0].tau_max is None
    # Pinocchio's sample model: hand-built joints, position limits set
    s = td.Robot.from_pinocchio(pin.buildSampleModelManipulator())
    assert s.n == 6 and s.links[0].qlim == (-3.14, 3.14)


@pytest.mark.parametrize(
    "make", [puma560, ur5, panda, mixed_robot, lambda: td.Robot.from_urdf(TESTBOT)]
)
def test_round_trip_keeps_dynamics(make):
    robot = make()
    model = robot.to_pinocchio()
    back = td.Robot.from_pinocchio(model, tool=urdf.TOOL_FRAME)
    assert back.joint_names == robot.joint_names
    assert back.name == robot.name
    rng = np.random.default_rng(4)
    q, qd, qdd = rng.uniform(-2, 2, (3, 16, robot.n))
    for f, args in (
        (td.rne, (q, qd, qdd)),
        (td.inertia, (q,)),
        (td.gravload, (q,)),
        (td.coriolis, (q, qd)),
        (td.friction, (qd,)),
        (td.fkine, (q,)),
        (td.jacobian, (q,)),
    ):
        assert rel(f(back, *args), f(robot, *args)) < 1e-12, f.__name__
    # motor inertia as armature, joint side G^2 Jm
    G = np.array([x.G for x in robot.links])
    Jm = np.array([x.Jm for x in robot.links])
    np.testing.assert_allclose(model.armature, G**2 * Jm)
    np.testing.assert_allclose([x.Jm for x in back.links], G**2 * Jm)
    # limits survive
    np.testing.assert_array_equal(back.qlim, robot.qlim)
    np.testing.assert_array_equal(back.qd_max, robot.qd_max)
    np.testing.assert_array_equal(back.tau_max, robot.tau_max)
    np.testing.assert_allclose(back.gravity, robot.gravity)


def test_to_pinocchio_frames():
    robot = td.Robot.from_urdf(TESTBOT, tool="tool0")
    model = robot.to_pinocchio()
    assert list(model.names)[1:] == robot.joint_names
    for name in [*urdf.link_frame_names(robot), urdf.TOOL_FRAME, *robot.joint_names]:
        assert model.existFrame(name)
    # URDF links keep their axis: the Pinocchio joint frames are the URDF link frames
    for i, x in enumerate(robot.links, start=1):
        np.testing.assert_allclose(model.jointPlacements[i].homogeneous, x.origin, atol=1e-15)


def test_to_pinocchio_needs_unique_joint_names():
    robot = td.Robot(links=(td.Link(a=1.0, m=1.0, name="j"), td.Link(a=1.0, m=1.0, name="j")))
    with pytest.raises(ValueError, match="unique"):
        robot.to_pinocchio()


def test_mimic_joints_raise_unless_locked(tmp_path):
    body = (
        '<link name="w"/>'
        + joint("a1", "w", "l1")
        + link("l1")
        + joint("f1", "l1", "l2", kind="prismatic", axis="0 1 0")
        + link("l2", 0.1)
        + joint("f2", "l2", "l3", kind="prismatic", axis="0 -1 0").replace(
            "</joint>", '<mimic joint="f1" multiplier="1"/></joint>'
        )
        + link("l3", 0.1)
    )
    path = write(tmp_path, body)
    with pytest.raises(ValueError, match=r"\['f2'\] mimic"):
        td.Robot.from_urdf(path)
    r = td.Robot.from_urdf(path, fixed_joints=["f2"])
    assert r.joint_names == ["a1", "f1"]
