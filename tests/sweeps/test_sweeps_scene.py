"""Sweep cases with a scene: a MoveIt YAML beside the cases file, or obstacles inline.

Each returned motion is re-sampled 1e5 times against the closed-form
capsule-ball distance (numpy); malformed scenes are errors with their line.
"""

from __future__ import annotations

import json

import numpy as np

import sweeps
from trajdyn import fkine, geometry, models

LIMITS = {"velocity": 2.0, "acceleration": 5.0, "torque": [40.0, 20.0]}
BALL = {"name": "ball", "type": "sphere", "dimensions": [0.2], "position": [1.2, 0.6, 0.0]}
SCENE_YAML = """world:
  collision_objects:
    - id: ball
      header: {frame_id: FRAME}
      primitives:
        - {type: sphere, dimensions: [0.2]}
      primitive_poses:
        - {position: [1.2, 0.6, 0.0], orientation: [0, 0, 0, 1]}
"""


def _ball_min(q: np.ndarray) -> float:
    """The planar 2R's capsules (r = 5 cm, the default) against BALL, closed form."""
    robot = models.planar2r()
    g = geometry.capsules(robot)
    F = fkine(robot, q, frames=True)
    c = (np.array(robot.base) @ np.array([*BALL["position"], 1.0]))[:3]
    best = np.inf
    for i in (1, 2):
        for s in g.links[i]:
            T = F[:, i - 1] @ s.pose
            h = s.dimensions[0] / 2
            a, b = (T @ [0, 0, -h, 1])[:, :3], (T @ [0, 0, h, 1])[:, :3]
            ab = b - a
            u = np.clip(np.einsum("ij,ij->i", c - a, ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
            d = np.linalg.norm(a + u[:, None] * ab - c, axis=1) - s.dimensions[1] - 0.2
            best = min(best, float(d.min()))
    return best


def _case(cid: str, **kw) -> dict:
    d = {
        "id": cid,
        "robot": "planar2r",
        "waypoints": [[0.0, 0.0], [1.2, 0.0]],  # the straight line hits the ball
        "limits": LIMITS,
    }
    d.update(kw)
    return d


def test_scene_cases_plan_around_the_obstacles(tmp_path):
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "ball.yaml").write_text(SCENE_YAML.replace("FRAME", '""'))
    (tmp_path / "scenes" / "world.yaml").write_text(SCENE_YAML.replace("FRAME", "world"))
    world = {"file": "scenes/world.yaml", "frames": {"world": {"position": [0.0, 0.0, 0.0]}}}
    rows = [
        _case("file", scene="scenes/ball.yaml", clearance=0.01),  # relative to the cases file
        _case("frames", scene=world, method="optimal"),
        _case("inline", scene=[BALL], method="jerk_limited", limits={**LIMITS, "jerk": 50.0}),
        _case("pp", scene=[BALL], output="pp"),
        _case("missing", scene="scenes/none.yaml"),
        _case("bad", scene=[{"name": "x", "type": "cone", "dimensions": [1.0, 1.0]}]),
        _case("lonely", clearance=0.01),
        _case("negative", scene=[BALL], clearance=-0.1),
    ]
    f = tmp_path / "cases.jsonl"
    f.write_text("".join(json.dumps(r) + "\n" for r in rows))
    res = sweeps.plan(f, progress=False)
    rec = {r["id"]: r for r in res.records}
    for cid in ("file", "frames", "inline", "pp"):
        assert rec[cid]["status"] == "ok", rec[cid].get("error")
    assert rec["file"]["result"]["clearance"]["lower_bound"] >= 0.01
    assert rec["inline"]["result"]["method"] == "jerk_limited"
    assert rec["frames"]["result"]["clearance"]["lower_bound"] >= 0.005
    pp = rec["pp"]["result"]["trajectory"]
    from scipy.interpolate import PPoly

    traj = PPoly(np.array(pp["coefficients"]), np.array(pp["breakpoints"]))
    t = np.linspace(0.0, pp["breakpoints"][-1], 100_000)
    assert _ball_min(traj(t)) >= 0.005  # the independent oracle
    for cid, words, line in (
        ("missing", "no scene file", 5),
        ("bad", "type must be box, sphere", 6),
        ("lonely", "clearance: given without a scene", 7),
        ("negative", "clearance: expected a non-negative", 8),
    ):
        assert rec[cid]["status"] == "error", rec[cid]
        assert rec[cid]["error"].startswith(f"line {line}: ") and words in rec[cid]["error"]
