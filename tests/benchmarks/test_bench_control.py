"""benchmarks/control.py runs, reports every controller on both arms and writes JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest

from benchmarks import control


@pytest.mark.slow
def test_run_tiny_and_cli(tmp_path, capsys):
    res = control.run(quick=True, periods=30, jit=False)
    assert set(res["arms"]) == {"puma560", "panda"}
    for arm in res["arms"].values():
        assert set(arm["controllers"]) == {
            "PDGravity",
            "ComputedTorque",
            "JointQP",
            "TaskQP",
            "JointQP_naive_fresh_setup",
            "PDGravity+I",
            "ComputedTorque+I",
            "JointQP+I",
            "TaskQP+I",
        }
        for r in arm["controllers"].values():
            assert r["periods"] == 30
            assert 0 < r["median_us"] <= r["p99_us"]
            assert r["dyn_median_us"] > 0
        assert arm["controllers"]["JointQP"]["qp_median_us"] > 0
        assert arm["naive_over_jointqp_median"] > 1.0  # fresh set-up every period costs more
        assert arm["jointqp_vs_naive_max_torque_diff"] < 0.05  # the same QP
    assert res["arms"]["panda"]["n"] == 7 and "goals" in res["arms"]["panda"]
    out = tmp_path / "control.json"
    assert control.main(["--quick", "--periods", "20", "--no-jit", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "JointQP" in printed and "naive / JointQP" in printed
    assert "JointQP+I / JointQP" in printed
    data = json.loads(out.read_text())
    assert data["benchmark"] == "control" and data["arms"]["puma560"]["n"] == 6


def test_accuracy_figures():
    acc = control.accuracy()
    assert acc["ct_perfect_model"]["max_error_rad"][1] < 1e-4
    assert all(0.8 < p < 1.2 for p in acc["ct_perfect_model"]["order"])
    assert acc["mass_mismatch"]["pd_over_ct_rms"] > 3
    assert acc["torque_limited"]["jointqp_max_utilisation"] <= 1 + 1e-12
    assert max(acc["torque_limited"]["ct_peak_utilisation"]) > 1


def test_payload_case_tiny():
    res = control.payload_case(laws=("ComputedTorque",), hold=0.05)
    assert set(res["runs"]) == {
        f"ComputedTorque {g} {p}" for g in ("PD", "PID") for p in ("exact", "payload 2 kg")
    }
    assert res["gains"]["PID"] == [800.0, 50.0, 4000.0]
    for r in res["runs"].values():
        assert not r["diverged"] and r["max_torque_utilisation"] <= 1 + 1e-12
    # the exact model tracks the time-optimal reference to ~1e-3 rad with either
    assert res["runs"]["ComputedTorque PD exact"]["max_error_motion"] < 5e-3
    assert "payload 2 kg" in control.payload_table(res)
    # the case's waypoints are `trajdyn plan`'s for the Panda (the benchmark may not import
    # the CLI, so it builds them itself)
    from trajdyn import models
    from trajdyn.cli import _common

    panda = models.panda()
    assert np.array_equal(control._tour(panda), _common.default_waypoints(panda, "panda").q)


def test_payload_case_targets_on_jointqp():
    """The payload case (the Panda, unknown 2 kg at the tool, reference held 1 s)."""
    res = control.payload_case(laws=("JointQP",))
    run = res["runs"]
    pid, pd = run["JointQP PID payload 2 kg"], run["JointQP PD payload 2 kg"]
    assert pid["end_error"] < 5e-3 < pd["end_error"]  # PD: 5.9e-2; PID: 1.4e-4
    assert pid["max_error_motion"] <= pd["max_error_motion"]  # 0.177 vs 0.196 rad
    assert run["JointQP PID exact"]["end_error"] < 1e-4  # 2e-7
    assert run["JointQP PD exact"]["end_error"] < 1e-4  # the held reference: 1e-10
    for r in run.values():
        assert r["max_torque_utilisation"] <= 1 + 1e-12 and r["fallbacks"] == 0
        assert not r["diverged"]
