"""benchmarks/scenes.py runs at a tiny size and reports both pipelines."""

from __future__ import annotations

import json

import numpy as np

from benchmarks import scenes
from trajdyn import geometry


def test_queries_are_clear_with_the_line_blocked():
    robot, g, scene, _ = scenes.setup()
    pairs = scenes.queries(robot, g, scene, 3, seed=1)
    for pair in pairs:
        assert geometry.distance(robot, g, pair, scene.obstacles).distance.min() >= 0.01
        u = np.linspace(0, 1, 200)[:, None]
        line = pair[0] + u * (pair[1] - pair[0])
        shelf = geometry.distance(robot, g, line, scene.obstacles, self_collision=False)
        assert shelf.distance.min() < 0.005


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
        if row["ours"]["ok"] and row["optimal"]["ok"]:  # never longer than its warm start
            assert row["optimal"]["duration"] <= row["ours"]["duration"] * 1.05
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
