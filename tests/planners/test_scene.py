"""Scenes, robot collision geometry and distance queries against closed forms and coal.

The test arm ``tests/data/shapes_arm.urdf`` carries a box, cylinders and
spheres (one on a fixed joint, one on a locked prismatic joint). Distances are
checked against closed forms (sphere-sphere, box-sphere, capsule-sphere), against
coal's own ``coal.distance`` on the shapes posed by ``trajdyn.fkine``, and the
geometry's placements against Pinocchio's full (unreduced) model.
"""

from __future__ import annotations

import functools
import os

import coal
import numpy as np
import pinocchio as pin
import pytest

import trajdyn
from planners.scene import Obstacle, Scene, pose
from trajdyn import geometry, models
from trajdyn.shapes import _coal
from trajdyn.urdf import from_urdf

DATA = os.path.join(os.path.dirname(os.path.dirname(__file__)), "data")
ARM = os.path.join(DATA, "shapes_arm.urdf")
SRDF = os.path.join(DATA, "shapes_arm.srdf")
SHELF = os.path.join(DATA, "bookshelf_small.yaml")
LOCK = {"finger": 0.02}

CUBE_OBJ = "\n".join(
    ["v 0 0 0", "v 1 0 0", "v 1 1 0", "v 0 1 0", "v 0 0 1", "v 1 0 1", "v 1 1 1", "v 0 1 1"]
    + [
        f"f {a} {b} {c}"
        for a, b, c in (
            (1, 3, 2), (1, 4, 3), (5, 6, 7), (5, 7, 8), (1, 2, 6), (1, 6, 5),
            (2, 3, 7), (2, 7, 6), (3, 4, 8), (3, 8, 7), (4, 1, 5), (4, 5, 8),
        )
    ]
)  # fmt: skip


@functools.cache
def arm(lock: float = 0.02):
    robot = from_urdf(ARM, fixed_joints={"finger": lock})
    return robot, geometry.from_urdf(ARM, robot, fixed_joints={"finger": lock})


def _q(robot, N, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(robot.qlim[:, 0], robot.qlim[:, 1], (N, robot.n))


def _pair(prox, a, b):
    return prox.labels.index((a, b))


def _world(robot, q, link, shape):
    """World poses (N, 4, 4) of a shape on link ``link`` (1-based), by trajdyn.fkine."""
    F = trajdyn.fkine(robot, q, frames=True)[:, link - 1]
    return F @ shape.pose


# --- geometry from the URDF ----------------------------------------------------------


def test_urdf_geometry_shapes_and_links():
    _, g = arm()
    assert g.names == ("base_link", "link1", "link2", "link3")
    kinds = [[(s.name, s.kind, s.dimensions) for s in shapes] for shapes in g.links]
    assert kinds == [
        [("base_link", "box", (0.2, 0.2, 0.1))],
        [("link1", "cylinder", (0.3, 0.05))],
        [("link2", "box", (0.3, 0.06, 0.06)), ("link2_tip", "sphere", (0.05,))],
        [("link3", "cylinder", (0.2, 0.03)), ("finger_link", "sphere", (0.02,))],
    ]


@pytest.mark.parametrize("lock", [0.0, 0.02, 0.04])
def test_placements_match_pinocchio_full_model(lock):
    """Every shape's world pose (trajdyn.fkine x its link-frame pose) equals Pinocchio's
    placement of the same <collision> element in the unreduced model, the finger
    joint set to where it is locked."""
    robot, g = arm(lock)
    model = pin.buildModelFromUrdf(ARM)
    gmodel = pin.buildGeomFromUrdf(model, ARM, pin.GeometryType.COLLISION)
    data, gdata = model.createData(), pin.GeometryData(gmodel)
    for q in _q(robot, 5, seed=1):
        qfull = np.append(q, lock)  # j1, j2, j3, finger
        pin.updateGeometryPlacements(model, data, gmodel, gdata, qfull)
        ref = {
            model.frames[go.parentFrame].name: np.array(gdata.oMg[k].homogeneous)
            for k, go in enumerate(gmodel.geometryObjects)
        }
        F = trajdyn.fkine(robot, q, frames=True)
        for i, shapes in enumerate(g.links):
            for s in shapes:
                T = (np.eye(4) if i == 0 else F[i - 1]) @ s.pose
                np.testing.assert_allclose(T, ref[s.name], atol=1e-12)


def test_self_pairs_adjacent_srdf_and_zero_contact():
    robot, g = arm()
    # non-adjacent links only: (0, 2), (0, 3), (1, 3), every shape pair between them
    assert set(g.pairs) == {(0, 0, 2, 0), (0, 0, 2, 1), (0, 0, 3, 0), (0, 0, 3, 1),
                            (1, 0, 3, 0), (1, 0, 3, 1)}  # fmt: skip
    gs = geometry.from_urdf(ARM, robot, fixed_joints=LOCK, srdf=SRDF)
    assert set(g.pairs) - set(gs.pairs) == {(0, 0, 2, 0)}  # base_link - link2 disabled
    # capsules of the planar 3R (4, 3, 2 m, straight at q = 0): links 1 and 3 are 3 m
    # apart there; radius 1 leaves the pair, radius 1.6 makes it touch and drops it
    r3 = models.planar3r()
    pairs = {(i, j) for i, _, j, _ in geometry.capsules(r3, radius=1.0).pairs}
    assert pairs == {(1, 3)}
    assert geometry.capsules(r3, radius=1.6).pairs == ()


def test_srdf_unknown_link_and_bad_xml(tmp_path):
    robot, _ = arm()
    bad = tmp_path / "bad.srdf"
    bad.write_text('<robot><disable_collisions link1="link1" link2="nolink"/></robot>')
    with pytest.raises(ValueError, match="nolink"):
        geometry.from_urdf(ARM, robot, fixed_joints=LOCK, srdf=bad)
    bad.write_text("<robot><disable_collisions")
    with pytest.raises(ValueError, match="not valid XML"):
        geometry.from_urdf(ARM, robot, fixed_joints=LOCK, srdf=bad)


def test_geometry_for_another_robot_is_an_error():
    robot, _ = arm()
    with pytest.raises(ValueError, match="robot: joints"):
        geometry.from_urdf(ARM, robot)  # finger not locked: 4 joints vs the robot's 3
    with pytest.raises(ValueError, match="geometry: built for joints"):
        geometry.distance(models.planar3r(), arm()[1], np.zeros(3))


def test_urdf_with_a_mesh_that_does_not_load(tmp_path):
    text = open(ARM).read().replace('<sphere radius="0.02"/>', '<mesh filename="broken.stl"/>')
    (tmp_path / "broken.stl").write_text("not a mesh")
    path = tmp_path / "arm.urdf"
    path.write_text(text)
    with pytest.raises(ValueError, match="mesh"):
        geometry.from_urdf(path, fixed_joints=LOCK)


def test_urdf_mesh_collision_loads(tmp_path):
    (tmp_path / "cube.obj").write_text(CUBE_OBJ)
    text = (
        open(ARM)
        .read()
        .replace('<sphere radius="0.02"/>', '<mesh filename="cube.obj" scale="0.1 0.1 0.1"/>')
    )
    path = tmp_path / "arm.urdf"
    path.write_text(text)
    g = geometry.from_urdf(path, fixed_joints=LOCK)
    finger = g.links[3][1]
    assert (
        finger.kind == "mesh" and finger.vertices.shape == (8, 3) and finger.faces.shape == (12, 3)
    )
    np.testing.assert_allclose(finger.vertices.max(axis=0), [0.1, 0.1, 0.1])


# --- capsules for the DH models ------------------------------------------------------


@pytest.mark.parametrize("name", ["panda", "ur5", "puma560"])
def test_capsules_run_through_every_joint_origin_and_the_tool(name):
    """Every link frame origin of fkine, and the tool point, is a capsule axis end of
    the links it joins, at random configurations."""
    robot = getattr(models, name)()
    g = geometry.capsules(robot, radius=0.04)
    for q in _q(robot, 4, seed=2):
        F = trajdyn.fkine(robot, q, frames=True)
        ends = []
        for i, shapes in enumerate(g.links):
            T0 = np.array(robot.base) if i == 0 else F[i - 1]
            for s in shapes:
                if s.kind != "capsule":
                    continue
                T = T0 @ s.pose
                h = s.dimensions[0] / 2
                ends += [(T @ [0, 0, -h, 1])[:3], (T @ [0, 0, h, 1])[:3]]
                assert s.dimensions[1] == 0.04
        ends = np.array(ends)
        targets = [*F[:, :3, 3], trajdyn.fkine(robot, q)[:3, 3]]
        for p in targets:
            gap = np.min(np.linalg.norm(ends - p, axis=1))
            # a zero-length link (a spherical wrist) carries a sphere at its joint
            if gap > 1e-9:
                centres = [
                    (T0 @ s.pose)[:3, 3]
                    for i, shapes in enumerate(g.links)
                    for s in shapes
                    if s.kind == "sphere"
                    for T0 in [np.array(robot.base) if i == 0 else F[i - 1]]
                ]
                gap = np.min(np.linalg.norm(np.array(centres) - p, axis=1))
            assert gap < 1e-9


def test_capsule_radius_must_be_positive():
    with pytest.raises(ValueError, match="radius"):
        geometry.capsules(models.ur5(), radius=-0.01)


# --- distances against closed forms and coal -----------------------------------------


def test_sphere_sphere_distance_closed_form():
    """link2_tip (r = 0.05, on a fixed joint 0.4 m along link2) against a ball: the
    distance of the centres less both radii, batched over configurations."""
    robot, g = arm()
    ball = Obstacle.sphere("ball", 0.08, pose([0.3, 0.2, 0.5]))
    q = _q(robot, 200, seed=3)
    prox = geometry.distance(robot, g, q, [ball])
    k = _pair(prox, "link2_tip", "ball")
    centre = _world(robot, q, 2, g.links[2][1])[:, :3, 3]
    expect = np.linalg.norm(centre - [0.3, 0.2, 0.5], axis=1) - 0.05 - 0.08
    assert (expect < 0).any() and (expect > 0).any()
    np.testing.assert_allclose(prox.all[:, k], expect, atol=1e-9)


def _box_sphere(T_box, half, c, r):
    """Signed distance of a sphere (centre c, radius r) to a box (pose, half sides)."""
    p = T_box[:3, :3].T @ (c - T_box[:3, 3])
    outside = np.abs(p) - half
    if np.any(outside > 0):
        return float(np.linalg.norm(np.maximum(outside, 0.0))) - r
    return float(np.max(outside)) - r  # inside: the nearest face, negative


def test_box_sphere_distance_closed_form():
    robot, g = arm()
    half = np.array(g.links[2][0].dimensions) / 2
    rng = np.random.default_rng(4)
    q = _q(robot, 60, seed=4)
    Tb = _world(robot, q, 2, g.links[2][0])
    signs = []
    for k in range(len(q)):
        # a ball near the box: its centre within 0.1 m of the box's
        c = Tb[k, :3, 3] + Tb[k, :3, :3] @ rng.uniform(-0.2, 0.2, 3) * [1, 0.5, 0.5]
        ball = Obstacle.sphere("ball", 0.02, pose(c))
        prox = geometry.distance(robot, g, q[k], [ball], self_collision=False)
        expect = _box_sphere(Tb[k], half, c, 0.02)
        signs.append(expect > 0)
        assert prox.all[_pair(prox, "link2", "ball")] == pytest.approx(expect, abs=1e-9)
    assert any(signs) and not all(signs)


def test_against_coal_for_every_pair():
    """Each pair's distance equals coal.distance on the two shapes posed by fkine."""
    robot, g = arm()
    obstacles = [
        Obstacle.box(
            "crate", (0.3, 0.2, 0.4), pose([0.35, -0.2, 0.3], [0, 0, 0.3826834, 0.9238795])
        ),
        Obstacle.cylinder("post", 0.6, 0.04, pose([-0.2, 0.3, 0.4], [0.3826834, 0, 0, 0.9238795])),
        Obstacle.capsule("bar", 0.5, 0.03, pose([0.0, -0.35, 0.6], [0, 0.7071068, 0, 0.7071068])),
    ]
    shapes = {s.name: (i, s) for i, ss in enumerate(g.links) for s in ss}
    obs = {o.name: o for o in obstacles}
    q = _q(robot, 25, seed=5)
    prox = geometry.distance(robot, g, q, obstacles)
    F = trajdyn.fkine(robot, q, frames=True)
    req = coal.DistanceRequest()
    for k in range(len(q)):
        for p, (a, b) in enumerate(prox.labels):
            ia, sa = shapes[a]
            Ta = (np.eye(4) if ia == 0 else F[k, ia - 1]) @ sa.pose
            if b in obs:
                sb, Tb = obs[b], obs[b].pose
            else:
                ib, sb = shapes[b]
                Tb = (np.eye(4) if ib == 0 else F[k, ib - 1]) @ sb.pose
            res = coal.DistanceResult()
            ref = coal.distance(
                _coal(coal, sa), coal.Transform3s(Ta[:3, :3], Ta[:3, 3]),
                _coal(coal, sb), coal.Transform3s(Tb[:3, :3], Tb[:3, 3]),
                req, res,
            )  # fmt: skip
            # GJK stops within its tolerance (1e-6) of the distance, from its own start
            assert prox.all[k, p] == pytest.approx(ref, abs=geometry.DIST_TOL)
    assert np.all(prox.distance == prox.all.min(axis=1))
    assert [prox.labels[i] for i in prox.pair[:3]]  # names of the closest pairs


def test_capsule_sphere_closed_form_on_dh_capsules():
    """UR5 capsules against a ball: segment-point distance less both radii."""
    robot = models.ur5()
    g = geometry.capsules(robot, radius=0.05)
    ball = Obstacle.sphere("ball", 0.1, pose([0.3, -0.2, 0.4]))
    q = _q(robot, 100, seed=6)
    prox = geometry.distance(robot, g, q, [ball], self_collision=False)
    s = g.links[3][0]  # elbow link, one capsule
    T = _world(robot, q, 3, s)
    h = s.dimensions[0] / 2
    a, b = (T @ [0, 0, -h, 1])[:, :3], (T @ [0, 0, h, 1])[:, :3]
    c = np.array([0.3, -0.2, 0.4])
    u = np.clip(np.einsum("ij,ij->i", c - a, b - a) / np.einsum("ij,ij->i", b - a, b - a), 0, 1)
    expect = np.linalg.norm(a + u[:, None] * (b - a) - c, axis=1) - 0.05 - 0.1
    np.testing.assert_allclose(prox.all[:, _pair(prox, s.name, "ball")], expect, atol=1e-9)


def test_queries_are_batched_and_collision_agrees_with_distance():
    robot, g = arm()
    ball = Obstacle.sphere("ball", 0.1, pose([0.4, 0.0, 0.45]))
    q = _q(robot, 50, seed=7)
    prox = geometry.distance(robot, g, q, [ball])
    assert prox.distance.shape == (50,) and prox.points.shape == (50, 2, 3)
    hit = geometry.in_collision(robot, g, q, [ball])
    assert hit.shape == (50,) and np.array_equal(hit, prox.distance <= 0)
    assert hit.any() and not hit.all()
    one = geometry.distance(robot, g, q[0], [ball])
    assert np.ndim(one.distance) == 0 and one.distance == prox.distance[0]
    assert isinstance(geometry.in_collision(robot, g, q[0], [ball]), bool)
    # the nearest points are that far apart (outside contact)
    k = np.flatnonzero(prox.distance > 0)
    gap = np.linalg.norm(prox.points[k, 0] - prox.points[k, 1], axis=1)
    np.testing.assert_allclose(gap, prox.distance[k], atol=1e-7)
    margin = geometry.in_collision(robot, g, q, [ball], margin=0.05)
    assert np.array_equal(margin, prox.distance <= 0.05)
    with pytest.raises(ValueError, match="margin"):
        geometry.in_collision(robot, g, q, [ball], margin=-0.01)


# --- meshes ---------------------------------------------------------------------------


def test_mesh_obstacle_against_the_box_closed_form(tmp_path):
    path = tmp_path / "cube.obj"
    path.write_text(CUBE_OBJ)
    T = pose([0.3, -0.6, 0.2], [0, 0, 0.2588190, 0.9659258])
    cube = Obstacle.mesh("cube", path, T, scale=0.4)
    assert cube.vertices.shape == (8, 3) and cube.faces.shape == (12, 3)
    robot, g = arm()
    q = _q(robot, 40, seed=8)
    prox = geometry.distance(robot, g, q, [cube], self_collision=False)
    k = _pair(prox, "link2_tip", "cube")
    centres = _world(robot, q, 2, g.links[2][1])[:, :3, 3]
    Tbox = T @ np.array([[1, 0, 0, 0.2], [0, 1, 0, 0.2], [0, 0, 1, 0.2], [0, 0, 0, 1.0]])
    for j in range(len(q)):
        expect = _box_sphere(Tbox, np.full(3, 0.2), centres[j], 0.05)
        if expect > 0:  # a mesh is its surface: compare outside
            assert prox.all[j, k] == pytest.approx(expect, abs=1e-7)


def test_mesh_that_does_not_load(tmp_path):
    bad = tmp_path / "bad.stl"
    bad.write_text("solid nothing here\n")
    with pytest.raises(ValueError, match=r"bad\.stl"):
        Obstacle.mesh("bad", bad)
    with pytest.raises(ValueError, match="no file"):
        Obstacle.mesh("missing", tmp_path / "missing.obj")


# --- shapes and scenes in Python ------------------------------------------------------


@pytest.mark.parametrize(
    ("kind", "dims", "match"),
    [
        ("cone", (1.0, 1.0), "kind"),
        ("box", (1.0, 1.0), "3 dimensions"),
        ("sphere", (-0.1,), "positive"),
        ("cylinder", (0.2, float("nan")), "NaN"),
    ],
)
def test_bad_shapes(kind, dims, match):
    with pytest.raises(ValueError, match=match):
        Obstacle("x", kind, dims, np.eye(4))


def test_bad_pose_and_mesh_arrays():
    T = np.eye(4)
    T[0, 0] = 2.0
    with pytest.raises(ValueError, match="rotation"):
        Obstacle.box("x", (1, 1, 1), T)
    with pytest.raises(ValueError, match="unit length"):
        pose([0, 0, 0], [0, 0, 0, 2])
    with pytest.raises(ValueError, match="indices"):
        Obstacle("m", "mesh", (), np.eye(4), np.zeros((3, 3)), np.array([[0, 1, 3]]))
    with pytest.raises(ValueError, match="meshes only"):
        Obstacle("s", "sphere", (1.0,), np.eye(4), np.zeros((3, 3)), np.array([[0, 1, 2]]))


def test_scene_in_python():
    s = Scene((Obstacle.box("a", (1, 1, 1)), Obstacle.sphere("b", 0.1)))
    assert s.names == ("a", "b") and s["b"].dimensions == (0.1,)
    assert [o.name for o in s] == ["a", "b"]
    s2 = s.with_obstacles([Obstacle.capsule("c", 0.2, 0.05)])
    assert len(s2) == 3 and len(s) == 2
    with pytest.raises(ValueError, match="second obstacle named 'a'"):
        s.with_obstacles([Obstacle.sphere("a", 0.2)])
    with pytest.raises(ValueError, match="expected an Obstacle"):
        Scene(("shelf",))
    assert s.obstacles[0].pose.flags.writeable is False


def test_quaternion_pose_is_ros_order():
    # 90 degrees about z: x -> y
    T = pose([1, 2, 3], [0, 0, np.sqrt(0.5), np.sqrt(0.5)])
    np.testing.assert_allclose(T[:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], [1, 2, 3])


# --- MoveIt scene YAML -----------------------------------------------------------------


def test_motionbenchmaker_bookshelf():
    s = Scene.from_yaml(SHELF, base_frame="base_link")
    assert s.names == (
        "Can1",
        "Can2",
        "Can3",
        "shelf_bottom",
        "side_left",
        "side_right",
        "shelf_top",
    )
    assert s["Can1"].kind == "cylinder" and s["Can1"].dimensions == (0.14, 0.03)
    np.testing.assert_allclose(s["side_left"].pose[:3, 3], [1, -0.5, 1.15])
    # MotionBenchMaker's Panda stands 0.2 m back and 0.7 m up ("base_offset")
    offset = pose([0.2, 0, -0.7])
    s2 = Scene.from_yaml(SHELF, frames={"base_link": offset})
    np.testing.assert_allclose(s2["shelf_bottom"].pose[:3, 3], [1.2, 0, 0.3])


def test_unknown_frame_is_an_error_naming_the_line():
    with pytest.raises(ValueError, match=r"bookshelf_small.yaml:6: frame 'base_link'"):
        Scene.from_yaml(SHELF)


MOVEIT = """\
name: cell
fixed_frame_transforms:
  - header: {frame_id: world}
    child_frame_id: table_frame
    transform:
      translation: {x: 0.5, y: 0.0, z: 0.0}
      rotation: {x: 0.0, y: 0.0, z: 0.7071068, w: 0.7071068}
world:
  collision_objects:
    - header: {frame_id: table_frame}
      id: table
      pose:
        position: {x: 0.0, y: 0.0, z: 0.2}
        orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}
      primitives:
        - type: 1
          dimensions: [1.0, 0.5, 0.04]
        - type: cylinder
          dimensions: [0.4, 0.02]
      primitive_poses:
        - position: {x: 0.0, y: 0.0, z: 0.0}
          orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}
        - position: {x: 0.1, y: 0.0, z: -0.2}
          orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}
    - id: wedge
      meshes:
        - vertices: [{x: 0, y: 0, z: 0}, {x: 1, y: 0, z: 0}, {x: 0, y: 1, z: 0}, [0, 0, 1]]
          triangles: [{vertex_indices: [0, 1, 2]}, [0, 1, 3], [0, 2, 3], [1, 2, 3]]
      mesh_poses:
        - position: [0, 0, 1]
          orientation: [0, 0, 0, 1]
    - id: cube
      meshes:
        - resource: cube.obj
          scale: [0.5, 0.5, 0.5]
      mesh_poses:
        - position: [2, 0, 0]
          orientation: [0, 0, 0, 1]
"""


def test_moveit_scene_with_frames_object_pose_and_meshes(tmp_path):
    (tmp_path / "cube.obj").write_text(CUBE_OBJ)
    path = tmp_path / "cell.yaml"
    path.write_text(MOVEIT)
    s = Scene.from_yaml(path, base_frame="world")
    assert s.names == ("table/0", "table/1", "wedge", "cube")
    # table frame: 0.5 m along x, turned 90 degrees about z; object 0.2 m up
    np.testing.assert_allclose(s["table/0"].pose[:3, 3], [0.5, 0, 0.2], atol=1e-7)
    np.testing.assert_allclose(s["table/0"].pose[:3, 0], [0, 1, 0], atol=1e-6)
    # the cylinder 0.1 m along the table frame's x (the world's y), 0.2 m down
    np.testing.assert_allclose(s["table/1"].pose[:3, 3], [0.5, 0.1, 0.0], atol=1e-6)
    assert s["table/0"].dimensions == (1.0, 0.5, 0.04)
    assert s["wedge"].vertices.shape == (4, 3) and s["wedge"].faces.shape == (4, 3)
    np.testing.assert_allclose(s["cube"].vertices.max(axis=0), [0.5, 0.5, 0.5])


@pytest.mark.parametrize(
    ("text", "line", "match"),
    [
        ("world:\n  collision_objects:\n    - id: a\n      primitives: [\n", 5, "not valid YAML"),
        ("robot: {}\n", 1, "world"),
        (
            "world:\n  collision_objects:\n    - id: a\n      primitives:\n"
            "        - type: box\n          dimensions: [1, 1]\n"
            "      primitive_poses:\n        - position: [0, 0, 0]\n",
            6,
            "3 dimensions",
        ),
        (
            "world:\n  collision_objects:\n    - id: a\n      primitives:\n"
            "        - type: cone\n          dimensions: [1, 1]\n"
            "      primitive_poses:\n        - position: [0, 0, 0]\n",
            5,
            "primitive type 'cone'",
        ),
        (
            "world:\n  collision_objects:\n    - id: a\n      primitives:\n"
            "        - type: sphere\n          dimensions: [0.1]\n",
            3,
            "1 primitives but 0 primitive_poses",
        ),
        (
            "world:\n  collision_objects:\n    - id: a\n      primitives:\n"
            "        - type: sphere\n          dimensions: [0.1]\n"
            "      primitive_poses:\n        - position: [0, 0, 0]\n"
            "          orientation: [0, 0, 0, 3]\n",
            9,
            "unit length",
        ),
        (
            "world:\n  collision_objects:\n    - id: a\n      primitives:\n"
            "        - type: sphere\n          dimensions: [x]\n"
            "      primitive_poses:\n        - position: [0, 0, 0]\n",
            6,
            "list of numbers",
        ),
        (
            "world:\n  collision_objects:\n    - primitives: []\n",
            3,
            "'id'",
        ),
        (
            "world:\n  collision_objects:\n    - id: a\n      operation: 1\n      primitives: []\n",
            4,
            "operation",
        ),
        (
            "world:\n  collision_objects:\n    - id: m\n      meshes:\n"
            "        - resource: missing.stl\n      mesh_poses:\n        - position: [0, 0, 0]\n",
            5,
            "missing.stl",
        ),
    ],
)
def test_malformed_scene_names_the_line(tmp_path, text, line, match):
    path = tmp_path / "scene.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=match) as info:
        Scene.from_yaml(path)
    assert f"scene.yaml:{line}:" in str(info.value)


def test_missing_scene_file(tmp_path):
    with pytest.raises(ValueError, match="no scene file"):
        Scene.from_yaml(tmp_path / "none.yaml")


def _surface(shape, rng, m=4000):
    """Points sampled on (and in) a primitive, in its parent frame."""
    kind, dims = shape.kind, shape.dimensions
    u = rng.uniform(-1, 1, (m, 3))
    if kind == "box":  # one coordinate pushed onto a face
        half = np.array(dims) / 2
        p = u * half
        axis = rng.integers(0, 3, m)
        p[np.arange(m), axis] = np.sign(u[:, 0]) * half[axis]
    else:
        d = rng.normal(size=(m, 3))
        d /= np.linalg.norm(d, axis=1)[:, None]
        if kind == "sphere":
            p = dims[0] * d
        elif kind == "capsule":
            h, r = dims
            p = r * d + np.c_[np.zeros((m, 2)), rng.choice([-h / 2, h / 2], m)]
        else:  # cylinder: rims and caps
            h, r = dims
            ang = rng.uniform(0, 2 * np.pi, m)
            rad = r * np.sqrt(rng.uniform(0, 1, m))
            rad[: m // 2] = r
            p = np.c_[rad * np.cos(ang), rad * np.sin(ang), rng.uniform(-h / 2, h / 2, m)]
            p[m // 4 :, 2] = rng.choice([-h / 2, h / 2], m - m // 4)
    return p @ shape.pose[:3, :3].T + shape.pose[:3, 3]


@pytest.mark.parametrize("kind", ["box", "sphere", "cylinder", "capsule"])
def test_reach_is_the_farthest_point(kind):
    """Shape.reach (the proof's link radius) bounds every sampled point and is met by one."""
    rng = np.random.default_rng(9)
    dims = {"box": (0.3, 0.2, 0.1), "sphere": (0.1,), "cylinder": (0.4, 0.1), "capsule": (0.4, 0.1)}
    T = pose([0.1, -0.2, 0.3], [0.2, -0.3, 0.1, 0.927362])
    s = Obstacle("x", kind, dims[kind], T)
    for point in ([0, 0, 0], [0.5, 0.1, -0.2], T[:3, 3]):
        far = np.max(np.linalg.norm(_surface(s, rng) - point, axis=1))
        assert far <= s.reach(point) + 1e-12
        assert far >= s.reach(point) - 0.01  # sampling comes within 1 cm of the bound
