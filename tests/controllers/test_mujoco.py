"""MuJoCo as the plant: MuJoCo's URDF import against trajdyn's."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

import trajdyn
from controllers import ComputedTorque, simulate, testing
from trajdyn import models

mujoco = pytest.importorskip("mujoco", reason='the mujoco extra: pip install ".[mujoco]"')
from controllers.plants import MujocoPlant, MujocoUnavailable  # noqa: E402

DATA = Path(__file__).parents[1] / "data"
TESTBOT = str(DATA / "testbot.urdf")
PANDA = str(DATA / "panda_like.urdf")  # trajdyn.models.panda()'s parameters as a URDF


def _rigid(plant: MujocoPlant) -> MujocoPlant:
    """The plant's model with damping, frictionloss and limit constraints off."""
    plant.model.dof_damping[:] = 0.0
    plant.model.dof_frictionloss[:] = 0.0
    plant.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    return plant


def _states(robot, k=20, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    q = rng.uniform(lo, hi, (k, robot.n))
    return q, rng.uniform(-2, 2, (k, robot.n)), rng.uniform(-5, 5, (k, robot.n))


def _worst_inverse_error(plant, robot, Q, QD, QDD):
    """The largest relative gap, over the states, of MuJoCo's inverse dynamics to ``rne``."""
    worst = 0.0
    for q, qd, qdd in zip(Q, QD, QDD, strict=True):
        tau = trajdyn.rne(robot, q, qd, qdd)
        worst = max(worst, np.abs(plant.inverse(q, qd, qdd) - tau).max() / np.abs(tau).max())
    return worst


def test_mj_inverse_matches_rne_with_full_inertias():
    plant = _rigid(MujocoPlant.from_urdf(TESTBOT, tool="tool0"))
    robot = plant.robot
    bare = robot.without_friction()
    worst = _worst_inverse_error(plant, bare, *_states(robot))
    assert worst < 1e-12, worst


def test_mujoco_damping_is_the_urdf_damping():
    plant = MujocoPlant.from_urdf(TESTBOT, tool="tool0")
    plant.model.dof_frictionloss[:] = 0.0
    plant.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    robot = plant.robot
    B = np.array([x.B for x in robot.links])
    assert np.any(B > 0)
    np.testing.assert_array_equal(plant.model.dof_damping[plant.dadr], B)
    frictionless = robot.with_links([dataclasses.replace(x, Tc=(0.0, 0.0))
                                     for x in robot.links])
    q, qd, qdd = (x[0] for x in _states(robot, 1, seed=4))
    np.testing.assert_allclose(
        plant.inverse(q, qd, qdd), trajdyn.rne(frictionless, q, qd, qdd), rtol=0, atol=1e-12
    )


def test_fixed_joints_and_missing_meshes(tmp_path):
    text = Path(TESTBOT).read_text()
    mesh = '<visual><geometry><mesh filename="package://nowhere/x.stl"/></geometry></visual>'
    coll = '<collision><geometry><mesh filename="meshes/missing.stl"/></geometry></collision>'
    text = text.replace('<link name="link3">', f'<link name="link3">{mesh}{coll}')
    path = tmp_path / "meshy.urdf"
    path.write_text(text)
    with pytest.raises(ValueError):
        mujoco.MjModel.from_xml_path(str(path))  # MuJoCo alone cannot load it
    plant = _rigid(MujocoPlant.from_urdf(str(path), fixed_joints={"j2": 0.4}, tool="tool0"))
    robot = trajdyn.Robot.from_urdf(TESTBOT, fixed_joints={"j2": 0.4}, tool="tool0")
    assert plant.robot.joint_names == robot.joint_names == ["j1", "j3", "j4"]
    bare = robot.without_friction()
    for q, qd, qdd in zip(*_states(robot, 5, seed=2), strict=True):
        np.testing.assert_allclose(
            plant.inverse(q, qd, qdd), trajdyn.rne(bare, q, qd, qdd), rtol=0, atol=1e-12
        )


def test_closed_loop_on_mujoco_tracks_as_on_trajdyn():
    plant = MujocoPlant.from_urdf(TESTBOT, tool="tool0")
    robot = plant.robot
    q0 = np.zeros(robot.n)
    q1 = np.array([0.6, -0.5, 0.1, 0.4])
    traj = testing.quintic(robot, q0, q1, 0.6, hold=0.2)
    ct = ComputedTorque(robot, 400.0, 40.0)
    mj = simulate(plant, ct, traj, 1e-3, saturate=False)
    td = simulate(robot, ComputedTorque(robot, 400.0, 40.0), traj, 1e-3, saturate=False)
    assert not mj.stats["diverged"]
    assert mj.stats["max_error_all"] < 1e-3
    # the same arm in two engines: MuJoCo's Euler steps and soft frictionloss against
    # trajdyn's RK4 and exact stick-slip
    assert np.abs(mj.q - td.q).max() < 1e-3
    assert np.abs(mj.error[-1]).max() < 1e-4


def test_without_mujoco_the_error_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(MujocoUnavailable, match=r'pip install "\.\[mujoco\]"'):
        MujocoPlant.from_urdf(TESTBOT)


def test_variants_match_trajdyn_payload_and_scaling():
    from controllers import tune
    from controllers.plants.mujoco import variations

    plant = MujocoPlant.from_urdf(TESTBOT, tool="tool0")
    names = list(variations(plant, payload=2.0))
    assert names == list(tune.plant_variations(plant.robot, payload=2.0))
    v = _rigid(plant.variant(mass=1.2, payload=2.0, point=np.zeros(3)))
    # trajdyn's payload at the last link's origin: MuJoCo's last body frame is that frame
    bare = tune.with_payload(tune.scaled(plant.robot, mass=1.2), 2.0, point=np.zeros(3))
    bare = bare.without_friction()
    for q, qd, qdd in zip(*_states(bare, 5, seed=3), strict=True):
        np.testing.assert_allclose(
            v.inverse(q, qd, qdd), trajdyn.rne(bare, q, qd, qdd), rtol=0, atol=1e-12
        )
    assert plant.model.body_mass[-1] == pytest.approx(0.5)  # the original is untouched
    f = plant.variant(friction=1.5)
    np.testing.assert_allclose(f.model.dof_frictionloss, 1.5 * plant.model.dof_frictionloss)


@pytest.mark.slow
def test_cli_tune_on_the_mujoco_plant(tmp_path, capsys):
    from trajdyn.cli import main

    args = ["tune", "--robot", TESTBOT, "--plant", "mujoco", "--scales", "1", "--no-plot",
            "-q", "--controller", "computed-torque", "--hold", "0.05", "--max-error", "0.5",
            "--out", str(tmp_path)]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "nominal" in out and "friction x1.5" in out
    assert (tmp_path / "gains.json").exists()
    assert main(["tune", "--plant", "mujoco", "-q", "--out", str(tmp_path)]) == 2
    assert "needs --robot FILE.urdf" in capsys.readouterr().err


def test_stick_slip_against_mujoco_frictionloss():
    # joint 1 pushed below its friction, joint 2 falling against it: MuJoCo's (soft)
    # frictionloss and implicit damping against trajdyn's exact stick-slip and sub-stepped RK4
    path = str(DATA / "stiff_damping_arm.urdf")
    mj = MujocoPlant.from_urdf(path, timestep=5e-5)
    from controllers.plants import RobotPlant

    ours = RobotPlant(mj.robot)
    q0, tau = np.array([0.3, 0.0, 0.0]), np.array([0.3, 0.0, 0.0])  # friction 0.5 N m
    qa, va, qb, vb = q0, np.zeros(3), q0, np.zeros(3)
    for _ in range(500):
        qa, va = mj.step(qa, va, tau, 1e-3)
        qb, vb = ours.step(qb, vb, tau, 1e-3)
    assert qb[0] == 0.3 and abs(qa[0] - 0.3) < 1e-2  # MuJoCo's soft constraint creeps
    assert qb[1] > 0.2 and abs(qa[1] - qb[1]) < 1e-5


def test_an_unstable_mujoco_step_reads_as_diverged(tmp_path, monkeypatch):
    # MuJoCo resets its state after a bad acceleration; the plant must not hide that
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning to ./MUJOCO_LOG.TXT
    plant = MujocoPlant.from_urdf(TESTBOT, tool="tool0")
    q, qd = plant.step(np.zeros(4), np.zeros(4), np.full(4, 1e30), 1e-3)
    assert np.all(np.isnan(q)) and np.all(np.isnan(qd))


def test_panda_urdf_in_mujoco_matches_trajdyns_dh_panda():
    # two independent descriptions of one arm: MuJoCo's import of the URDF, trajdyn's DH model
    plant = _rigid(MujocoPlant.from_urdf(PANDA, tool="panda_link8"))
    panda = models.panda()
    worst = _worst_inverse_error(plant, panda, *_states(panda, 20, seed=5))
    assert worst < 1e-12, worst


def test_joint_qp_closed_loop_on_the_mujoco_panda():
    from controllers import JointQP

    plant = MujocoPlant.from_urdf(PANDA, tool="panda_link8")
    panda = models.panda()
    q0 = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    traj = testing.quintic(panda, q0, q0 + 0.3, 0.5, hold=0.2)
    res = simulate(plant, JointQP(panda, 400.0, 40.0, 1e-3), traj, 1e-3)
    assert not res.stats["diverged"] and res.stats["fallbacks"] == 0
    assert res.stats["max_error_all"] < 1e-3 and np.abs(res.error[-1]).max() < 1e-4


def test_variant_payload_sits_at_the_tool_point_as_trajdyn_puts_it():
    from controllers import tune

    plant = MujocoPlant.from_urdf(TESTBOT, tool="tool0")
    tool = np.asarray(plant.robot.tool)[:3, 3]
    assert np.linalg.norm(tool) > 0.1  # tool0 is 0.12 m past the last joint's frame
    v = _rigid(plant.variant(payload=2.0))
    # the oracle: trajdyn's payload at its tool point (tune.with_payload's default)
    bare = tune.with_payload(plant.robot, 2.0).without_friction()
    for q, qd, qdd in zip(*_states(bare, 5, seed=4), strict=True):
        np.testing.assert_allclose(
            v.inverse(q, qd, qdd), trajdyn.rne(bare, q, qd, qdd), rtol=0, atol=1e-12
        )


def test_combined_variants_are_trajdyn_s_combinations():
    from controllers import tune
    from controllers.plants.mujoco import variations

    plant = MujocoPlant.from_urdf(TESTBOT, tool="tool0")
    mj = variations(plant, payload=2.0, combine=True)
    td = tune.plant_variations(plant.robot, payload=2.0, combine=True)
    assert list(mj) == list(td) and len(mj) == 18
    name = "payload 2 kg, mass x1.2, friction x0.5"
    np.testing.assert_allclose(mj[name].model.dof_damping, 0.5 * plant.model.dof_damping)
    v, bare = _rigid(mj[name]), td[name].without_friction()
    for q, qd, qdd in zip(*_states(bare, 3, seed=5), strict=True):
        np.testing.assert_allclose(
            v.inverse(q, qd, qdd), trajdyn.rne(bare, q, qd, qdd), rtol=0, atol=1e-12
        )


def test_cli_tune_on_every_combination_of_the_mujoco_plants(tmp_path, capsys):
    from trajdyn.cli import main

    args = ["tune", "--robot", TESTBOT, "--plant", "mujoco", "--combine", "--scales", "1",
            "--no-integral", "--no-plot", "-q", "--controller", "computed-torque",
            "--hold", "0.05", "--max-error", "0.5", "--out", str(tmp_path)]  # fmt: skip
    assert main(args) == 0
    import json

    from controllers import tune

    runs = json.loads((tmp_path / "gains.json").read_text())["runs"]
    robot = trajdyn.Robot.from_urdf(TESTBOT)
    want = tune.plant_variations(robot, payload=0.2 * sum(x.m for x in robot.links), combine=True)
    assert [r["variant"] for r in runs] == list(want)
