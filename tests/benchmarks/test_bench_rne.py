"""The RNE benchmark runs at tiny sizes and trajdyn's torques agree with Pinocchio's."""

import json

import numpy as np
import pinocchio as pin

import trajdyn as td
from benchmarks import rne as bench


def test_rne_benchmark_tiny(tmp_path, monkeypatch):
    # no compilation here (tests/trajdyn/test_native.py covers the compiled path): a cold
    # cache would take ~25 s of gcc for the four arms
    monkeypatch.setenv("TRAJDYN_NO_COMPILE", "1")
    result = bench.run(quick=True, sizes=(1, 3, 300), budget=0.002)
    assert not any(r["compiled"] for r in result["robots"].values())
    assert set(result["robots"]) == {"puma560", "ur5", "panda", "humanoid_arm"}
    for r in result["robots"].values():
        assert [row["N"] for row in r["batch"]] == [1, 3, 300]
        for row in r["batch"]:
            assert row["max_abs_diff"] < 1e-9  # both paths, against Pinocchio
            assert row["trajdyn_us"] > 0 and row["numpy_us"] > 0 and row["pin_cpp_us"] > 0
        assert r["latency"]["rne_us"] > 0
        for f in bench.FUNCTIONS:
            lat = r["latency"][f]
            assert lat["trajdyn_us"] > 0 and lat["ordinary_us"] > 0 and lat["pin_us"] > 0
    text = bench.table(result)
    assert "| puma560 | 300 |" in text
    assert "| humanoid_arm | jacobian |" in text
    out = tmp_path / "rne.json"
    assert bench.main(["--sizes", "2", "--budget", "0.001", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["robots"]["ur5"]["batch"][0]["N"] == 2


def test_humanoid_arm_is_full_and_matches_pinocchio():
    robot = bench.humanoid_arm()
    assert robot.n == 7
    for link in robot.links:
        I = np.array(link.I)
        assert np.all(np.abs(I[np.triu_indices(3, 1)]) > 1e-3 * np.trace(I))  # products
        assert np.all(np.abs(link.r) > 1e-3)  # off every axis
    model = robot.to_pinocchio()
    data = model.createData()
    rng = np.random.default_rng(2)
    q, qd, qdd = rng.uniform(-2, 2, (3, 7))
    tau = pin.rnea(model, data, q, qd, qdd)
    assert np.max(np.abs(td.rne(robot, q, qd, qdd) - tau)) < 1e-9 * max(1, np.abs(tau).max())
