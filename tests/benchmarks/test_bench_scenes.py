"""benchmarks/scenes.py runs at a tiny size and reports both pipelines."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

import planners
from benchmarks import scenes
from trajdyn import fkine, geometry


def test_queries_are_clear_with_the_line_blocked():
    robot, g, scene, _ = scenes.setup()
    pairs = scenes.queries(robot, g, scene, 3, seed=1)
    for pair in pairs:
        assert geometry.distance(robot, g, pair, scene.obstacles).distance.min() >= 0.01
        u = np.linspace(0, 1, 200)[:, None]
        line = pair[0] + u * (pair[1] - pair[0])
        shelf = geometry.distance(robot, g, line, scene.obstacles, self_collision=False)
        assert shelf.distance.min() < 0.005


def test_under_pick_goals_are_below_the_table_top():
    """table_under_pick: the table scene at table_pick's offsets; every goal's tool
    point is under the table top (the YAML's box at z = 0.7 m, 0.04 m thick, 1.2 x
    2 m around (1.05, 0) in the scene frame, moved by the base offset), the start
    and goal 1 cm clear, an obstacle on the straight line between them."""
    assert scenes.SCENES["table_under_pick"] == scenes.SCENES["table"]
    for name in ("panda", "ur5"):
        robot, g, scene, _ = scenes.setup("table_under_pick", name)
        ox, oy, oz = scenes.SCENES["table"][1][name]
        pairs = scenes.queries(robot, g, scene, 2, below="table_top")
        for pair in pairs:
            tool = fkine(robot, pair[1])[:3, 3]
            assert tool[2] < 0.7 - 0.02 + oz
            assert abs(tool[0] - 1.05 - ox) <= 0.6 and abs(tool[1] - oy) <= 1.0
            assert geometry.distance(robot, g, pair, scene.obstacles).distance.min() >= 0.01
            u = np.linspace(0, 1, 200)[:, None]
            line = pair[0] + u * (pair[1] - pair[0])
            shelf = geometry.distance(robot, g, line, scene.obstacles, self_collision=False)
            assert shelf.distance.min() < 0.005
    assert scenes.under(robot, scene, "table_top", np.array(pairs)[:, 1]).all()  # batched
    res = scenes.run(1, scene_name="table_under_pick", robot_name="ur5", with_optimal=False)
    assert res["rows"][0]["ours"]["ok"], res["rows"][0]["ours"]["cause"]
    with pytest.raises(ValueError, match="axis-aligned box"):
        scenes.under(robot, scene, "Can1", pairs[0])


def test_run_tiny_and_cli(tmp_path, capsys):
    res = scenes.run(quick=True)
    assert res["queries"] == 2 and len(res["rows"]) == 2
    for row in res["rows"]:
        for who in ("ours", "peer", "optimal"):
            r = row[who]
            assert r["s"] > 0 and isinstance(r["ok"], bool)
            assert r["ok"] or r["cause"]  # a failure says why
            if r["ok"]:
                assert r["min_distance"] >= scenes.CLEARANCE and r["duration"] > 0
        opt = row["optimal"]
        if opt["ok"]:  # never longer than its own warm start (its path, timed)
            assert opt["duration"] <= opt["warm_start_duration"] * (1 + 1e-9)
    out = tmp_path / "scenes.json"
    assert scenes.main(["--quick", "--no-optimal", "--robot", "ur5", "--out", str(out)]) == 0
    assert "success" in capsys.readouterr().out
    assert json.loads(out.read_text())["benchmark"] == "scenes"


def test_every_scene_loads_in_front_of_the_robot():
    """Each MotionBenchMaker scene parses, and its obstacles sit where each robot's
    problem puts them (some within 1 m of the base), the scene frame's offset the
    problem's (the obstacles move with it)."""
    for name in scenes.SCENES:
        for robot in scenes.ROBOTS:
            _, _, scene, _ = scenes.setup(name, robot)
            centres = np.array([o.pose[:3, 3] for o in scene.obstacles])
            assert len(scene) >= 3
            assert np.min(np.linalg.norm(centres, axis=1)) < 1.0, (name, robot)
        _, _, panda, _ = scenes.setup(name, "panda")
        _, _, ur5, _ = scenes.setup(name, "ur5")
        shift = np.subtract(scenes.SCENES[name][1]["ur5"], scenes.SCENES[name][1]["panda"])
        np.testing.assert_allclose(
            ur5.obstacles[0].pose[:3, 3] - panda.obstacles[0].pose[:3, 3], shift, atol=1e-12
        )


def test_bound_is_ruckigs_rest_to_rest_time():
    """The joint-wise bound against ruckig's time-optimal single-joint profile (a jerk
    limit so high that it is the bang-bang one), the slowest joint."""
    from ruckig import InputParameter, Result, Ruckig, Trajectory

    robot, _, _, limits = scenes.setup("bookshelf_small", "panda")
    rng = np.random.default_rng(2)
    for _ in range(5):
        pair = rng.uniform(robot.qlim[:, 0], robot.qlim[:, 1], (2, robot.n))
        pair[1, :3] = pair[0, :3] + rng.uniform(-0.05, 0.05, 3)  # short moves too
        n = robot.n
        inp = InputParameter(n)
        inp.current_position, inp.target_position = pair[0].tolist(), pair[1].tolist()
        inp.current_velocity = inp.current_acceleration = [0.0] * n
        inp.target_velocity = inp.target_acceleration = [0.0] * n
        inp.max_velocity = limits.bounds("velocity", n)[1].tolist()
        inp.max_acceleration = limits.bounds("acceleration", n)[1].tolist()
        inp.max_jerk = [1e9] * n
        traj = Trajectory(n)
        assert Ruckig(n).calculate(inp, traj) == Result.Working
        assert scenes.bound(robot, limits, pair) == pytest.approx(traj.duration, rel=1e-5)


def test_ur5_checks_self_collision():
    robot, g, scene, _ = scenes.setup("bookshelf_small", "ur5")
    assert len(g.pairs) > 0
    assert robot.qlim[2].tolist() == pytest.approx([-np.pi, np.pi])
    for pair in scenes.queries(robot, g, scene, 2, seed=3):
        assert geometry.distance(robot, g, pair).distance.min() >= 0.01  # self, too


def test_workers_pinned_and_bad_input():
    res = scenes.run(quick=True, with_optimal=False, workers=2)
    serial = scenes.run(quick=True, with_optimal=False)
    # the cores the rows ran on: with two tasks a faster worker may take both
    allowed = sorted(os.sched_getaffinity(0))[:2]
    assert res["workers"] == 2 and set(res["cores"]) <= set(allowed)
    assert {r["core"] for r in res["rows"]} == set(res["cores"])
    assert [r["query"] for r in res["rows"]] == [0, 1]
    for a, b in zip(res["rows"], serial["rows"], strict=True):  # the same queries, seeds
        assert a["bound"] == b["bound"]
        assert a["ours"]["ok"] == b["ours"]["ok"]
    with pytest.raises(ValueError, match="workers: 99 exceeds"):
        scenes.run(quick=True, workers=99)
    with pytest.raises(ValueError, match="workers: expected a positive integer"):
        scenes.run(quick=True, workers=0)


def test_jerk_limit_is_held_by_ours_at_third_order(monkeypatch):
    """``--jerk``: ours plans at third order and its motion is re-checked against every
    limit; the check's own jerk is compared with a finite difference of the sampled
    acceleration here, so the third-order output is checked by a second route."""
    planned = []
    real = planners.time_optimal

    def spy(*args, **kwargs):
        traj = real(*args, **kwargs)
        planned.append((kwargs.get("order"), traj))
        return traj

    monkeypatch.setattr(planners, "time_optimal", spy)
    res = scenes.run(1, scene_name="box", robot_name="panda", with_optimal=False, jerk=300.0)
    assert res["jerk"] == 300.0
    row = res["rows"][0]["ours"]
    assert row["ok"], row["cause"]
    order, traj = planned[0]
    assert order == 3
    t = np.linspace(0.0, traj.duration, 20001)
    qdd = traj.pp.derivative(2)(t)
    jerk = np.diff(qdd, axis=0) / np.diff(t)[:, None]
    assert np.abs(jerk).max() <= 300.0 * (1 + 1e-3)
    with pytest.raises(ValueError, match="jerk"):
        scenes.setup("box", "panda", jerk=-1.0)
