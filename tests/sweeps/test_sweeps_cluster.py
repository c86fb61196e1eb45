"""Sweeps on a real LocalCluster: 2 single-threaded worker processes on 127.0.0.1 only."""

from __future__ import annotations

import json
import os
import signal

import distributed  # a hard dependency (dask[distributed]): no skip
import numpy as np
import pytest

import planners
import sweeps
from trajdyn.models import planar2r

pytestmark = pytest.mark.cluster

LIMITS = {"velocity": 2.0, "acceleration": 5.0, "torque": [40.0, 20.0]}


def plan_cases(n: int, seed: int = 0, output: str = "pp") -> list[dict]:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        W = rng.uniform(-1.0, 1.0, (3, 2)).round(4).tolist()
        out.append(
            {
                "id": f"c{i:03d}",
                "robot": "planar2r",
                "waypoints": W,
                "limits": LIMITS,
                "options": {"gridpoints": 12},
                "output": output,
            }
        )
    return out


@pytest.fixture(scope="module")
def client():
    cluster = sweeps.local_cluster(2)
    c = distributed.Client(cluster, set_as_default=False)
    try:
        info = c.scheduler_info()
        assert c.scheduler.address.startswith("tcp://127.0.0.1:")
        assert all(a.startswith("tcp://127.0.0.1:") for a in info["workers"])
        assert len(info["workers"]) == 2
        c.run(lambda: __import__("sweeps.jobs") and None)  # warm the imports
        yield c
    finally:
        c.close()
        cluster.close()


def test_cluster_sweep_matches_one_by_one(client, tmp_path):
    cases = plan_cases(50)
    out = tmp_path / "r.jsonl"
    res = sweeps.plan(cases, client=client, out=out, progress=False)
    assert res.mode == "client" and res.workers == 2 and res.tasks >= 4
    assert [r["id"] for r in res.records] == [c["id"] for c in cases]  # input order
    robot = planar2r()
    lim = planners.Limits(velocity=2.0, acceleration=5.0, torque=[40.0, 20.0])
    for case, rec in zip(cases, res.records, strict=True):
        assert rec["status"] == "ok", rec
        traj = planners.time_optimal(robot, np.array(case["waypoints"]), lim, gridpoints=12)
        got = rec["result"]
        assert got["duration"] == traj.duration
        assert got["trajectory"]["breakpoints"] == traj.pp.x.tolist()
        assert got["trajectory"]["coefficients"] == traj.pp.c.tolist()
    lines = [json.loads(s) for s in out.read_text().splitlines()]
    assert [r["id"] for r in lines] == [c["id"] for c in cases]
    assert lines == res.records


def test_cluster_resume_after_interrupt(client, tmp_path):
    cases = plan_cases(16, seed=3, output="summary")
    out = tmp_path / "r.jsonl"
    seen = []

    def stop(rec):
        seen.append(rec["id"])
        if len(seen) >= 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweeps.plan(cases, client=client, out=out, group_size=2, on_record=stop, progress=False)
    first = [json.loads(s)["id"] for s in out.read_text().splitlines()]
    assert 4 <= len(first) < 16 and len(set(first)) == len(first)
    res = sweeps.plan(cases, client=client, out=out, progress=False)
    assert sorted(res.skipped) == sorted(first)
    assert sorted(res.computed) == sorted({c["id"] for c in cases} - set(first))
    lines = [json.loads(s) for s in out.read_text().splitlines()]
    assert [r["id"] for r in lines] == [c["id"] for c in cases]
    assert all(r["status"] == "ok" for r in lines)


def test_existing_scheduler_address_with_progress(client, tmp_path, capsys):
    address = client.scheduler.address
    assert address.startswith("tcp://127.0.0.1:")
    cases = plan_cases(6, seed=5, output="summary")
    res = sweeps.plan(cases, scheduler=address, out=tmp_path / "r.jsonl", progress=True)
    assert res.mode == f"scheduler {address}" and res.workers == 2
    assert res.counts() == {"ok": 6}
    assert "sweep plan" in capsys.readouterr().err  # the tqdm bar, fed by the tasks
    assert len(client.scheduler_info()["workers"]) == 2  # the cluster is left running


class _Unloadable:
    """Pickles, but fails to unpickle on the worker: the task itself errs."""

    def __reduce__(self):
        return (int, ("not a robot",))


def test_failed_task_records_its_cases_as_errors(client):
    from sweeps.engine import SweepResult, _run_dask

    good = sweeps.load_cases(plan_cases(2, output="summary"), "plan")
    bad = [
        sweeps.Case(id=f"x{i}", line=10 + i, spec={}, robot=_Unloadable(), group="bad")
        for i in range(2)
    ]
    got: list = []
    _run_dask("plan", good + bad, client, 2, SweepResult(records=[]), got.extend)
    by_id = {r["id"]: r for r in got}
    assert sorted(by_id) == ["c000", "c001", "x0", "x1"]
    assert by_id["c000"]["status"] == "ok"
    for k in ("x0", "x1"):
        assert by_id[k]["status"] == "error" and by_id[k]["error"].startswith("task failed: ")


def test_killed_worker_loses_and_duplicates_nothing(client, tmp_path):
    # last in this module: it kills one of the fixture's workers (its nanny restarts it)
    cases = plan_cases(40, seed=7, output="summary")
    out = tmp_path / "r.jsonl"
    sched = client.cluster.scheduler if hasattr(client, "cluster") else None
    killed: dict = {}

    def kill_one(rec):
        if killed:
            return
        workers = sched.workers if sched is not None else {}
        for addr, ws in list(workers.items()):
            busy = [ts.key for ts in ws.processing]
            if busy:
                killed.update(address=addr, pid=ws.pid, keys=busy)
                os.kill(ws.pid, signal.SIGKILL)
                return

    res = sweeps.plan(
        cases, client=client, out=out, group_size=2, on_record=kill_one, progress=False
    )
    assert killed, "no worker was busy when the first result arrived"
    ids = [r["id"] for r in res.records]
    assert ids == [c["id"] for c in cases]
    assert all(r["status"] == "ok" for r in res.records), [
        r for r in res.records if r["status"] != "ok"
    ]
    lines = [json.loads(s) for s in out.read_text().splitlines()]
    assert [r["id"] for r in lines] == ids  # exactly one line per case
    # the killed worker's tasks were rerun elsewhere
    assert killed["address"] not in client.scheduler_info()["workers"]
    again = sweeps.plan(cases, workers=0, progress=False)
    assert [r["result"]["duration"] for r in again.records] == [
        r["result"]["duration"] for r in res.records
    ]
