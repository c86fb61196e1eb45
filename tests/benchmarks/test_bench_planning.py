"""The planning benchmark runs at tiny sizes and both planners agree on the duration."""

import json

from benchmarks import planning as bench


def test_planning_benchmark_tiny(tmp_path):
    result = bench.run(quick=True, gridpoints=(150,), repeats=1, others=False)
    rows = result["time_optimal"]
    assert {r["robot"] for r in rows} == {"puma560", "ur5", "panda"}
    for r in rows:
        assert abs(r["duration_rel_diff"]) < 5e-3
    assert "| panda | 7 |" in bench.table(result)
    out = tmp_path / "planning.json"
    assert (
        bench.main(["--gridpoints", "50", "--repeats", "1", "--no-others", "--out", str(out)]) == 0
    )
    assert json.loads(out.read_text())["time_optimal"][0]["robot"] == "puma560"


def test_third_order_rows_tiny():
    # jerk-limited time_optimal beside the second order, jerk_limited and the IPOPT
    # reference on the same small grid
    rows = bench.third_order(gridpoints=60, repeats=1, reference_gridpoints=60)
    assert {r["robot"] for r in rows} == {"puma560", "ur5", "panda"}
    for r in rows:
        assert r["check_ok"] and r["duration_ratio"] >= 1.0 - 2e-3
        assert r["reference"]["status"] == "Solve_Succeeded"
        # at 60 gridpoints the slow-down for overshoots between gridpoints costs up to
        # 1.5 % (measured); at 400 it is +0.10 to +0.50 % (docs/benchmarks.md)
        assert abs(r["vs_reference"]) < 3e-2, r
    assert "| panda |" in bench.third_order_table(rows)


def test_default_grid_rows_tiny():
    # the default grid against toppra's default, at a small converged grid
    rows = bench.default_grid_rows(repeats=1, converged=800, friction=False, compiled=False)
    assert {r["robot"] for r in rows} == {"puma560", "ur5", "panda"}
    for r in rows:
        assert r["gridpoints"] >= 201
        # 800 points are not converged: the auto grid can beat them, by little
        assert -2e-3 < r["excess"] < 2e-3, r
    assert "| panda |" in bench.default_grid_table(rows)
