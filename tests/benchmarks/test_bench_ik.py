"""The IK benchmark runs at a tiny size; its success counts agree with an FK re-check."""

import json

import numpy as np

import trajdyn as td
from benchmarks import ik as bench
from trajdyn.models import ur5


def test_ik_benchmark_tiny(tmp_path):
    result = bench.run(targets_per_robot=12, batch=30)
    assert set(result["robots"]) == {"puma560", "ur5", "panda", "humanoid_arm"}
    for r in result["robots"].values():
        assert r["targets"] == 12
        assert r["trajdyn_success"] == 1.0  # every target is reachable
        assert r["trajdyn_us"] > 0 and r["trajdyn_iterations"] > 0
        if result["peer"] is not None:
            assert r["peer_us"] > 0 and 0.0 <= r["peer_success"] <= 1.0
            assert np.isclose(r["ratio"], r["trajdyn_us"] / r["peer_us"])
    b = result["batch"]
    assert b["targets"] == 30 and b["trajdyn_success"] == 1.0 and b["numpy_success"] == 1.0
    assert b["same_answers"] and b["threads"] >= 1 and b["one_thread_cpu_s"] > 0
    text = bench.table(result)
    assert "| puma560 | 6 | 12 | 100.00 % |" in text
    out = tmp_path / "ik.json"
    assert bench.main(["--targets", "3", "--batch", "4", "--no-peer", "--out", str(out)]) == 0
    saved = json.loads(out.read_text())
    assert saved["peer"] is None and saved["robots"]["ur5"]["targets"] == 3


def test_success_check_catches_a_miss():
    """The benchmark's Pinocchio re-check fails a pose 2e-6 m off and a joint outside its limit."""
    robot = ur5()
    model = robot.to_pinocchio()
    q = np.array([[0.1, -1.0, 1.2, 0.3, 0.4, 0.5]] * 3)
    T = td.fkine(robot, q)
    T[1, 0, 3] += 2e-6
    q[2, 0] = 7.0  # beyond +2 pi
    assert bench.success(robot, model, q, T).tolist() == [True, False, False]
