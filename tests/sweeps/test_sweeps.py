"""Sweeps in-process: case files, malformed cases, resume, tuning cases, the command line."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import sweeps
from sweeps.__main__ import main
from sweeps.engine import choose_group_size, make_groups

LIMITS = {"velocity": 2.0, "acceleration": 5.0, "torque": [40.0, 20.0]}


def case(i: int, **kw) -> dict:
    rng = np.random.default_rng(i)
    d = {
        "id": f"c{i}",
        "robot": "planar2r",
        "waypoints": rng.uniform(-1, 1, (3, 2)).round(4).tolist(),
        "limits": LIMITS,
        "options": {"gridpoints": 10},
    }
    d.update(kw)
    return d


def write_jsonl(path, rows) -> None:
    path.write_text("".join((r if isinstance(r, str) else json.dumps(r)) + "\n" for r in rows))


def test_malformed_cases_reported_with_their_line_others_run(tmp_path):
    f = tmp_path / "cases.jsonl"
    rows = [
        case(0),
        '{"id": "broken", "robot": "planar2r", "waypoints": [[0, 0], [1, 1]',  # line 2
        {k: v for k, v in case(2).items() if k != "waypoints"},  # line 3
        case(3, robot="no_such_robot"),  # line 4
        case(4, waypoints=[[0, 0, 0], [1, 1, 1]]),  # line 5: 3 joints on a 2-joint arm
        case(5, options={"gridpoint": 10}),  # line 6: misspelt option
        "",  # blank line 7: skipped
        case(7),  # line 8
        case(8, limits={"torque": [5.0, 5.0]}, waypoints=[[1.5, 0], [1.4, 0.1]]),  # line 9
        case(9, limits={"velocity": -1.0}),  # line 10
    ]
    write_jsonl(f, rows)
    res = sweeps.plan(f, out=tmp_path / "r.jsonl", progress=False)
    by_line = {r["line"]: r for r in res.records}
    assert sorted(by_line) == [1, 2, 3, 4, 5, 6, 8, 9, 10]
    assert by_line[1]["status"] == by_line[8]["status"] == "ok"
    for line, words in {
        2: "invalid JSON",
        3: "waypoints: missing",
        4: "unknown model 'no_such_robot'",
        5: "expected 2 joints",
        6: "gridpoint",
        10: "velocity",
    }.items():
        rec = by_line[line]
        assert rec["status"] == "error", rec
        assert rec["error"].startswith(f"line {line}: "), rec
        assert words in rec["error"], rec
    assert by_line[2]["id"] == "line-2"  # unreadable: the id comes from its line
    assert by_line[9]["status"] == "infeasible" and by_line[9]["limit"] == "torque"
    assert sorted(res.malformed) == ["c2", "c3", "c4", "c5", "c9", "line-2"]


def test_yaml_and_json_list_cases_keep_their_lines(tmp_path):
    import yaml

    rows = [case(0), case(1, waypoints=[[0, 0]]), case(2)]
    yf = tmp_path / "cases.yaml"
    yf.write_text(yaml.safe_dump(rows, default_flow_style=False))
    res = sweeps.plan(yf, progress=False)
    bad = res.records[1]
    assert bad["status"] == "error" and "K >= 2" in bad["error"]
    assert yf.read_text().splitlines()[bad["line"] - 1].startswith("- ")
    jf = tmp_path / "cases.json"
    jf.write_text("[\n" + ",\n".join(json.dumps(r) for r in rows) + "\n]\n")
    res = sweeps.plan(jf, progress=False)
    assert [r["line"] for r in res.records] == [2, 3, 4]
    assert [r["status"] for r in res.records] == ["ok", "error", "ok"]
    no_ids = [{k: v for k, v in r.items() if k != "id"} for r in rows]
    res = sweeps.plan(no_ids, progress=False)
    assert [r["id"] for r in res.records] == ["line-1", "line-2", "line-3"]


def test_duplicate_ids_and_bad_arguments_raise():
    with pytest.raises(ValueError, match="duplicate id 'c1' on lines 1 and 2"):
        sweeps.plan([case(1), case(1)], progress=False)
    with pytest.raises(ValueError, match="kind"):
        sweeps.sweep("fly", [case(1)])
    with pytest.raises(ValueError, match="workers"):
        sweeps.plan([case(1)], workers=-1)
    with pytest.raises(ValueError, match="group_size"):
        sweeps.plan([case(1)], group_size=0)
    with pytest.raises(ValueError, match="cases: no file"):
        sweeps.plan("/nonexistent/cases.jsonl")


def test_bad_out_path(tmp_path):
    with pytest.raises(ValueError, match="is not a file"):
        sweeps.plan([case(1)], out=tmp_path, progress=False)
    with pytest.raises(ValueError, match="out: no folder"):
        sweeps.plan([case(1)], out=tmp_path / "missing" / "r.jsonl", progress=False)


def test_resume_computes_only_the_rest(tmp_path):
    cases = [case(i) for i in range(10)]
    out = tmp_path / "r.jsonl"
    seen = []

    def stop(rec):
        seen.append(rec["id"])
        if len(seen) == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweeps.plan(cases, out=out, on_record=stop, progress=False)
    assert [json.loads(s)["id"] for s in out.read_text().splitlines()] == seen
    with open(out, "a") as fh:  # a line cut short by a crash
        fh.write('{"id": "c4", "status": "o')
    res = sweeps.plan(cases, out=out, progress=False)
    assert res.skipped == seen
    assert res.computed == [f"c{i}" for i in range(4, 10)]
    lines = [json.loads(s) for s in out.read_text().splitlines()]
    assert [r["id"] for r in lines] == [c["id"] for c in cases]  # input order, one each
    again = sweeps.plan(cases, out=out, progress=False)
    assert again.computed == [] and len(again.skipped) == 10
    assert again.records == lines
    cases[7]["options"] = {"gridpoints": 12}  # edited under the same id: run again
    edited = sweeps.plan(cases, out=out, progress=False)
    assert edited.computed == ["c7"] and len(edited.skipped) == 9
    assert [json.loads(s)["id"] for s in out.read_text().splitlines()] == [c["id"] for c in cases]


def test_resume_runs_errors_again_and_keeps_foreign_lines(tmp_path):
    out = tmp_path / "r.jsonl"
    write_jsonl(
        out,
        [
            {"id": "c0", "line": 1, "status": "error", "error": "worker died"},
            {"id": "other", "line": 9, "status": "ok", "result": {}},
        ],
    )
    res = sweeps.plan([case(0), case(1)], out=out, progress=False)
    assert res.computed == ["c0", "c1"]
    ids = [json.loads(s)["id"] for s in out.read_text().splitlines()]
    assert ids == ["c0", "c1", "other"]


def test_outputs_and_methods():
    res = sweeps.plan(
        [
            case(0, output="points", output_dt=0.1),
            case(1, method="jerk_limited", limits={**LIMITS, "jerk": 50.0}),
            case(2, robot={"model": "planar2r", "args": {"m2": 0.5}}),
        ],
        progress=False,
    )
    pts, jl, light = (r["result"] for r in res.records)
    assert pts["trajectory"]["points"][1]["time_from_start"] == {"sec": 0, "nanosec": 100000000}
    assert jl["method"] == "jerk_limited" and jl["duration"] > 0
    assert light["duration"] > 0
    assert "timings" not in light["info"]


def test_urdf_robot_relative_to_the_cases_file(tmp_path):
    import shutil
    from pathlib import Path

    (tmp_path / "robots").mkdir()
    src = Path(__file__).parents[1] / "data" / "testbot.urdf"
    shutil.copy(src, tmp_path / "robots" / "bot.urdf")
    row = {
        "id": "u",
        "robot": "robots/bot.urdf",  # from the cases file's folder
        "waypoints": [[0.0, 0.0, 0.0, 0.0], [0.3, 0.2, 0.1, 0.2]],
        "limits": {"from_robot": True, "acceleration": 5.0},
        "options": {"gridpoints": 10},
    }
    f = tmp_path / "cases.jsonl"
    write_jsonl(f, [row, {**row, "id": "v", "robot": "robots/missing.urdf"}])
    ok, missing = sweeps.plan(f, progress=False).records
    assert ok["status"] == "ok", ok
    assert missing["status"] == "error" and "no URDF file" in missing["error"]


def test_tune_case(tmp_path):
    tune_case = {
        "id": "t0",
        "robot": "planar2r",
        "trajectory": {"quintic": {"q0": [0.0, 0.0], "q1": [0.5, -0.3], "T": 0.3, "hold": 0.05}},
        "controller": "computed_torque",
        "gains": [{"wn": 20.0, "zeta": 1.0}, {"Kp": [900.0, 900.0], "Kd": [60.0, 60.0]}],
        "variant": ["nominal", {"payload": 0.5, "name": "half kg"}],
        "dt": 0.005,
        "integral": False,
    }
    planned = {
        **tune_case,
        "id": "t1",
        "trajectory": {"waypoints": [[0, 0], [0.5, -0.3]], "limits": LIMITS},
        "gains": {"wn": 30.0, "zeta": 1.0},
        "variant": None,
    }
    res = sweeps.tune([tune_case, planned, {**tune_case, "id": "t2", "controller": "pid"}])
    a, b, bad = res.records
    assert a["status"] == "ok", a
    assert len(a["result"]["rows"]) == 4 and a["result"]["best"] in (0, 1)
    assert {r["variant"] for r in a["result"]["rows"]} == {"nominal", "half kg"}
    assert b["status"] == "ok", b
    assert b["result"]["reference_duration"] > 0
    assert bad["status"] == "error" and "controller" in bad["error"]


def test_tune_case_with_integral_action():
    from controllers import tune

    base = {
        "robot": "planar2r",
        "trajectory": {"quintic": {"q0": [0.0, 0.0], "q1": [0.5, -0.3], "T": 0.3, "hold": 0.05}},
        "controller": "computed_torque",
        "dt": 0.005,
    }
    pid = {"Kp": [900.0, 900.0], "Kd": [60.0, 60.0], "Ki": [4000.0, 4000.0]}
    cases = [
        {**base, "id": "auto", "gains": {"wn": 20.0, "zeta": 1.0}, "integral": "auto"},
        {**base, "id": "given", "gains": pid},
        {**base, "id": "bad", "gains": {**pid, "Ki": [1.0]}},
        {**base, "id": "bad2", "gains": pid, "integral": "yes"},
    ]
    auto, given, bad, bad2 = sweeps.tune(cases).records
    assert auto["status"] == "ok", auto
    r = auto["result"]
    # PD and its PID twin both ran; the pick says which and carries its Ki
    assert len(r["rows"]) == 2 and {row["integral"] for row in r["rows"]} == {True, False}
    twin = tune.gains(2, wn=20.0, zeta=1.0, integral=True, integral_pole=10.0, report=False)
    if r["integral"]:
        np.testing.assert_allclose(r["gains"]["Ki"], twin.Ki, rtol=1e-12)
    else:
        assert r["gains"]["Ki"] is None
    assert given["status"] == "ok", given
    g = given["result"]
    assert g["integral"] is True and g["rows"][0]["integral"] is True
    np.testing.assert_allclose(g["gains"]["Ki"], [4000.0, 4000.0])
    assert bad["status"] == "error" and "gains.Ki" in bad["error"]
    assert bad2["status"] == "error" and "integral" in bad2["error"]


def test_group_size_rule():
    # overhead-bound: 10 ms tasks, 50 ms cases -> >= 4 cases per task
    assert choose_group_size(1000, 2, 0.05, 0.010) == 64  # capped
    assert choose_group_size(50, 2, 0.05, 0.010) == 7  # 4 tasks per worker
    assert choose_group_size(12, 2, 0.05, 0.010) == 4  # overhead bound
    assert choose_group_size(3, 2, 0.05, 0.010) == 2  # never fewer tasks than workers
    assert choose_group_size(10, 2, 5.0, 0.010) == 2
    # 1000 workers: the scheduler must not become the bottleneck (2 * 1000 * 0.01 / 0.05)
    assert choose_group_size(10**7, 1000, 0.05, 0.010) == 400
    cs = sweeps.load_cases(
        [case(0), case(1, robot="planar3r", waypoints=[[0, 0, 0], [1, 1, 1]])]
        + [case(i) for i in range(2, 5)],
        "plan",
    )
    groups = make_groups(cs, 2)
    assert [[c.id for c in g] for g in groups] == [["c0", "c2"], ["c1"], ["c3", "c4"]]


def test_cli_main_and_module(tmp_path, capsys):
    f = tmp_path / "cases.jsonl"
    write_jsonl(f, [case(0), case(1), case(2, waypoints=[[0, 0]])])
    assert main(["plan", str(f), "--workers", "0"]) == 1  # one case is an error
    out = capsys.readouterr()
    assert "3 cases (2 ok, 0 infeasible, 1 error)" in out.out
    assert "line 3:" in out.err
    res_file = tmp_path / "cases.results.jsonl"
    assert len(res_file.read_text().splitlines()) == 3
    assert main(["plan", str(f), "--quiet", "--workers", "0"]) == 1
    assert capsys.readouterr().out == ""
    assert main(["plan", str(tmp_path / "none.jsonl")]) == 2
    assert "CASES_FILE: no file" in capsys.readouterr().err
    assert main(["plan", str(f), "--workers", "1", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    write_jsonl(f, [case(0), case(1)])
    p = subprocess.run(
        [sys.executable, "-m", "sweeps", "plan", str(f), "--quiet", "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    assert [json.loads(s)["status"] for s in (tmp_path / "o").read_text().splitlines()] == [
        "ok",
        "ok",
    ]


def test_in_process_sweeps_run_blas_single_threaded():
    from threadpoolctl import threadpool_info

    from sweeps._threads import single_blas_thread

    blas = [x for x in threadpool_info() if x["user_api"] == "blas"]
    before = [x["num_threads"] for x in blas]
    with single_blas_thread():
        inside = [x["num_threads"] for x in threadpool_info() if x["user_api"] == "blas"]
        assert inside and all(n == 1 for n in inside)
    after = [x["num_threads"] for x in threadpool_info() if x["user_api"] == "blas"]
    assert after == before
