"""benchmarks/sweep.py runs serial and on a 2-worker LocalCluster, and writes its JSON."""

from __future__ import annotations

import json

from benchmarks import sweep


def test_quick_run_and_cli(tmp_path, capsys):
    out = tmp_path / "sweep.json"
    assert sweep.main(["--quick", "--cases", "8", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "speedup" in printed and "| cluster | 2 |" in printed
    r = json.loads(out.read_text())
    assert r["benchmark"] == "sweep" and r["cluster_equals_serial"] is True
    for row in ("in_process", "serial", "cluster"):
        x = r[row]
        assert x["cases"] == 8 and x["status"] == {"ok": 8}
        # the cases' own compute times fit in the workers' wall time (serial: one after
        # another inside the timed window), and a thread gets at most its wall time of CPU
        assert x["compute_s"] <= x["workers"] * x["wall_s"] * (1 + 1e-9)
        assert x["per_case_cpu_ms"] <= 1.05 * x["per_case_compute_ms"] + 0.5
    assert r["cluster"]["workers"] == 2 and r["serial"]["workers"] == 1
    proj = r["projection"]
    assert [p["machines"] for p in proj][:3] == [1, 2, 4]
    # no projected sweep beats every core computing all the time: K 16 cores, c s per case
    for p in proj:
        ideal = r["projection_cases"] * r["per_case_s"] / (16 * p["machines"])
        assert p["sweep_s"] >= ideal * (1 - 1e-9)
    assert sweep.main(["--cases", "2"]) == 2


def test_cases_are_valid():
    import sweeps

    cs = sweeps.load_cases(sweep.make_cases(3), "plan")
    assert all(c.error is None for c in cs) and len({c.group for c in cs}) == 1
