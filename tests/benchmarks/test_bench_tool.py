"""The tool benchmark runs at a tiny size; its numbers are consistent with their parts."""

import json

import numpy as np

import planners
from benchmarks import tool as bench
from trajdyn.models import ur5


def test_tool_benchmark_tiny(tmp_path):
    result = bench.run(count=1, repeats=1, arms=("ur5",))
    rows = result["rows"]
    assert [r["kind"] for r in rows] == ["line", "arc"]
    for r in rows:
        assert r["ours_ok"]
        assert np.isclose(r["duration_ratio"], r["ours_s"] / r["toppra_s"])
        assert np.isclose(r["pilz_ratio"], r["ours_full_s"] / r["pilz_s"])
        assert 0 < r["pilz_scale"] <= 1
        assert r["tool_velocity_util"] <= 1 + 1e-6
        assert r["deviation"][0] <= 1e-5 and r["deviation"][1] <= 1e-4
    assert "| ur5 | 2 | True |" in bench.table(result)
    out = tmp_path / "tool.json"
    argv = ["--segments", "1", "--repeats", "1", "--robots", "panda", "--out", str(out)]
    assert bench.main(argv) == 0
    assert set(json.loads(out.read_text())["summary"]) == {"panda"}


def test_trapezoid_and_pilz_scaling():
    """The trapezoid covers its length at its speed; the Pilz scale is the largest that
    holds: a touch above it breaks a joint or torque limit."""
    T = bench._trapezoid(0.3, 0.2, 1.0, np.array([0.0, 1.0]))[3]
    assert np.isclose(T, 0.3 / 0.2 + 0.2 / 1.0)
    u, ud, _, _ = bench._trapezoid(0.3, 0.2, 1.0, np.array([T]))
    assert np.isclose(u[0], 0.3) and np.isclose(ud[0], 0.0)
    x = np.linspace(0, 1, 11)
    y = x**3 * (10 - 15 * x + 6 * x**2)
    assert np.allclose(bench._inverse_smoothstep(y), x, atol=1e-12)
    robot = ur5().without_friction()
    _, path = bench.segments("ur5", robot, 1)[0]
    lim = planners.Limits.from_robot(robot)
    p = bench.pilz(robot, path, lim, 3.0, 30.0)
    assert p["scale"] < 1
    assert bench.pilz(robot, path, lim, 3.0 * p["scale"], 30.0 * p["scale"])["scale"] > 0.999
    k = p["scale"] * 1.01
    assert bench.pilz(robot, path, lim, 3.0 * k, 30.0 * k)["scale"] < 1
