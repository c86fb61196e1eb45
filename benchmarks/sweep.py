"""Throughput of a planning sweep: in-process (serial) versus a LocalCluster of 2 workers.

The same N time-optimal planning cases (Puma 560 with its drives' torque
limits, 3 random waypoints each, 30 gridpoints) run serially (in-process,
inside one of the cluster's worker processes, so with the single BLAS thread
Dask gives its workers: the baseline of the efficiency) and on
``sweeps.local_cluster(2)`` (2 single-threaded worker processes on 127.0.0.1;
cluster start and the workers' first imports timed apart and excluded, as a
long sweep pays them once). The ``in_process`` row is the same serial sweep
in this process (``sweeps`` limits BLAS to one thread there too). Reported:

- serial and cluster throughput (cases/s), speedup and scaling efficiency
  (speedup / workers);
- the per-case compute cost c (the records' own ``elapsed_s``) and the
  per-task overhead o, measured two ways: a stream of no-op tasks through the
  scheduler (its pipeline cost per task), and the sweep's own idle share,
  (workers x wall - compute) / tasks;
- per run, the CPU time the computing threads got over their wall time (CPU
  share: below 1 where the cores are shared with other processes) and the
  workers' busy fraction (compute / (workers x wall));
- with ``--scan``, the cluster sweep at 1 case per task beside the chosen size;
- a K-machine projection for a sweep of a million cases from c, o and the
  group size g that ``choose_group_size`` picks for 16 K workers: the
  workers give 16 K e / c cases/s (e the cluster workers' busy fraction: what
  Dask's overhead and the tail leave, without this machine's CPU sharing),
  the one scheduler at most g / o_sched cases/s (o_sched the no-op cost per
  task), whichever is lower.

    python -m benchmarks.sweep [--quick] [--cases N] [--scan] [--repeat N] [--out FILE]

The machine this runs on may be shared: the load average before and after is
recorded with the numbers.
"""

from __future__ import annotations

import json
import math
import os
import platform
import sys
import time
from typing import Any

import numpy as np

from benchmarks import _cli
from sweeps.engine import choose_group_size

PROJECTION_CASES = 1_000_000

PUMA_LIMITS = {
    "velocity": [2.0, 2.0, 2.0, 4.0, 4.0, 4.0],
    "acceleration": [6.0, 6.0, 6.0, 12.0, 12.0, 12.0],
}


def make_cases(n: int, seed: int = 0, gridpoints: int = 30) -> list[dict]:
    """``n`` Puma 560 planning cases (3 waypoints within the joint limits' inner half)."""
    rng = np.random.default_rng(seed)
    base = np.array([0.0, 0.6, -0.8, 0.0, 0.3, 0.0])
    out = []
    for i in range(n):
        W = base + rng.uniform(-0.5, 0.5, (3, 6))
        out.append(
            {
                "id": f"b{i:05d}",
                "robot": "puma",
                "waypoints": W.round(5).tolist(),
                "limits": {**PUMA_LIMITS, "from_robot": True},
                "options": {"gridpoints": gridpoints},
            }
        )
    return out


def _noop(x: Any) -> Any:
    return x


def _warm() -> int:
    import planners  # noqa: F401
    import sweeps.jobs  # noqa: F401

    return os.getpid()


def _serial(items: list[dict]) -> dict:
    """The sweep in-process, run inside a worker (one BLAS thread, as the workers have)."""
    import sweeps

    sweeps.plan(items[:2], workers=0, progress=False)
    t0 = time.perf_counter()
    res = sweeps.plan(items, workers=0, progress=False)
    wall = time.perf_counter() - t0
    return {"wall": wall, "records": res.records, "tasks": res.tasks}


def scheduler_overhead(client: Any, tasks: int) -> dict:
    """Wall time per no-op task through the scheduler (submit, run, result back)."""
    from distributed import as_completed

    fs = [client.submit(_noop, i, pure=False) for i in range(10)]
    client.gather(fs)
    t0 = time.perf_counter()
    fs = [client.submit(_noop, i, pure=False) for i in range(tasks)]
    for f in as_completed(fs, loop=client.loop):
        f.result()
    wall = time.perf_counter() - t0
    return {"tasks": tasks, "wall_s": wall, "per_task_ms": 1e3 * wall / tasks}


def _sweep_row(res: Any, n: int, wall: float) -> dict:
    compute = sum(r.get("elapsed_s", 0.0) for r in res.records)
    cpu = sum(r.get("cpu_s", 0.0) for r in res.records)
    idle = max(0.0, res.workers * wall - compute)
    return {
        "cases": n,
        "wall_s": wall,
        "cases_per_s": n / wall,
        "compute_s": compute,
        "per_case_compute_ms": 1e3 * compute / n,
        "per_case_cpu_ms": 1e3 * cpu / n,
        "cpu_share": cpu / compute if compute > 0 else None,
        "worker_busy": compute / (res.workers * wall),
        "workers": res.workers,
        "group_size": res.group_size,
        "tasks": res.tasks,
        "overhead_per_task_ms": 1e3 * idle / max(1, res.tasks),
        "status": res.counts(),
    }


def _median_row(rows: list[dict]) -> dict:
    rows = sorted(rows, key=lambda r: r["wall_s"])
    out = dict(rows[len(rows) // 2])
    out["walls_s"] = [r["wall_s"] for r in rows]
    return out


def projection(case_s: float, task_s: float, busy: float, n_cases: int) -> list[dict]:
    """Cases/s of an ``n_cases`` sweep on K machines of 16 cores, each core a worker.

    Group size g from ``choose_group_size`` with the measured c and o; the
    workers give ``K 16 e / c`` cases/s (e = ``busy``), the scheduler at most
    ``g / o``; the sweep gets the lower of the two.
    """
    rows = []
    cores = 16
    for K in (1, 2, 4, 8, 16, 64, 256):
        W = K * cores
        g = choose_group_size(n_cases, W, case_s, task_s)
        compute = W * busy / case_s
        ceiling = g / task_s
        rate = min(compute, ceiling)
        rows.append(
            {
                "machines": K,
                "cores_per_machine": cores,
                "group_size": g,
                "compute_bound_cases_per_s": compute,
                "scheduler_bound_cases_per_s": ceiling,
                "cases_per_s": rate,
                "bound": "compute" if compute <= ceiling else "scheduler",
                "sweep_s": n_cases / rate,
            }
        )
    return rows


def run(
    quick: bool = False,
    cases: int | None = None,
    workers: int = 2,
    scan: bool = False,
    seed: int = 0,
    repeat: int | None = None,
) -> dict:
    """Measure serial and LocalCluster throughput; returns a JSON-serialisable dict.

    ``quick``: 40 cases (default 200), 100 no-op tasks (default 500), one
    repeat (default 3: serial and cluster alternate, the median run by wall
    time is reported). ``scan``: also run the cluster sweep at 1 case per task.
    """
    import distributed

    import sweeps

    n = cases or (40 if quick else 200)
    repeat = repeat or (1 if quick else 3)
    items = make_cases(n, seed)
    out: dict = {
        "benchmark": "sweep",
        "quick": quick,
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
            "dask": distributed.__version__,
            "loadavg_before": list(os.getloadavg()),
        },
        "workload": "time_optimal, Puma 560 with torque limits, 3 waypoints, 30 gridpoints",
    }
    sweeps.plan(items[:2], workers=0, progress=False)  # warm this process
    t0 = time.perf_counter()
    here = sweeps.plan(items, workers=0, progress=False)
    out["in_process"] = _sweep_row(here, n, time.perf_counter() - t0)

    t0 = time.perf_counter()
    cluster = sweeps.local_cluster(workers)
    client = distributed.Client(cluster, set_as_default=False)
    started = time.perf_counter()
    try:
        client.run(_warm)
        warm = make_cases(2 * workers, seed + 1)
        sweeps.plan(warm, client=client, group_size=1, progress=False)  # kernels built
        ready = time.perf_counter()
        out["cluster_start_s"] = started - t0
        out["worker_warmup_s"] = ready - started
        first = next(iter(client.scheduler_info()["workers"]))
        rows: dict[str, list] = {"serial": [], "cluster": [], "cluster_group_1": []}
        for _ in range(max(1, repeat)):  # alternate, so a change of load hits both
            ser = client.submit(_serial, items, workers=[first], pure=False).result()
            serial = sweeps.SweepResult(records=ser["records"], tasks=ser["tasks"])
            rows["serial"].append(_sweep_row(serial, n, ser["wall"]))
            t0 = time.perf_counter()
            res = sweeps.plan(items, client=client, progress=False)
            rows["cluster"].append(_sweep_row(res, n, time.perf_counter() - t0))
            if scan:
                t0 = time.perf_counter()
                one = sweeps.plan(items, client=client, group_size=1, progress=False)
                rows["cluster_group_1"].append(_sweep_row(one, n, time.perf_counter() - t0))
        for k, v in rows.items():
            if v:
                out[k] = _median_row(v)
        out["noop_tasks"] = scheduler_overhead(client, 100 if quick else 500)

        def durations(rr: Any) -> list:
            return [r.get("result", {}).get("duration") for r in rr.records]

        out["cluster_equals_serial"] = durations(res) == durations(serial) == durations(here)
    finally:
        client.close()
        cluster.close()
    s, c = out["serial"], out["cluster"]
    speedup = c["cases_per_s"] / s["cases_per_s"]
    out["speedup"] = speedup
    out["efficiency"] = speedup / c["workers"]
    case_s = s["compute_s"] / n
    task_s = out["noop_tasks"]["per_task_ms"] / 1e3
    out["per_case_s"] = case_s
    out["scheduler_per_task_s"] = task_s
    out["projection_cases"] = PROJECTION_CASES
    # Dask's own efficiency: the workers' busy fraction (on this shared machine the
    # wall-clock efficiency also carries the CPU share the other processes leave)
    out["efficiency_dask"] = c["worker_busy"]
    out["projection"] = projection(case_s, task_s, min(1.0, c["worker_busy"]), PROJECTION_CASES)
    out["machine"]["loadavg_after"] = list(os.getloadavg())
    return out


def table(r: dict) -> str:
    """The result as Markdown."""
    lines = [
        f"workload: {r['workload']}; {r['serial']['cases']} cases; {r['machine']['cpus']} CPUs, "
        f"load average {r['machine']['loadavg_before'][0]:.2f} before, "
        f"{r['machine']['loadavg_after'][0]:.2f} after (shared machine)",
        "",
        "| run | workers | cases/task | tasks | wall s | cases/s | compute ms/case "
        "| CPU ms/case | CPU share | workers busy | overhead ms/task |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name in ("in_process", "serial", "cluster", "cluster_group_1"):
        if name not in r:
            continue
        x = r[name]
        lines.append(
            f"| {name} | {x['workers']} | {x['group_size']} | {x['tasks']} | {x['wall_s']:.2f} "
            f"| {x['cases_per_s']:.1f} | {x['per_case_compute_ms']:.1f} "
            f"| {x['per_case_cpu_ms']:.1f} | {x['cpu_share']:.2f} | {x['worker_busy']:.2f} "
            f"| {x['overhead_per_task_ms']:.1f} |"
        )
    lines += [
        "",
        f"speedup {r['speedup']:.2f}, efficiency {r['efficiency']:.2f} (wall clock; the "
        f"workers got {r['cluster']['cpu_share']:.2f} of a core each), Dask efficiency "
        f"(workers busy) {r['efficiency_dask']:.2f}; "
        f"LocalCluster start {r['cluster_start_s']:.1f} s + worker warm-up "
        f"{r['worker_warmup_s']:.1f} s (excluded); no-op task through the scheduler "
        f"{r['noop_tasks']['per_task_ms']:.2f} ms; cluster results equal serial: "
        f"{r['cluster_equals_serial']}",
        "",
        f"projection: c = {1e3 * r['per_case_s']:.1f} ms/case, o = "
        f"{1e3 * r['scheduler_per_task_s']:.2f} ms/task, e = workers busy (dedicated cores "
        f"assumed), a sweep of {r['projection_cases']} cases",
        "",
        "| machines x cores | cases/task | compute-bound cases/s | scheduler-bound cases/s "
        "| projected cases/s | sweep s |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for p in r["projection"]:
        lines.append(
            f"| {p['machines']} x {p['cores_per_machine']} | {p['group_size']} "
            f"| {p['compute_bound_cases_per_s']:.0f} | {p['scheduler_bound_cases_per_s']:.0f} "
            f"| {p['cases_per_s']:.0f} ({p['bound']}) | {p['sweep_s']:.0f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = _cli.parser("benchmarks.sweep", __doc__)
    parser.add_argument("--quick", action="store_true", help="40 cases, 100 no-op tasks")
    parser.add_argument("--cases", type=int, help="number of planning cases")
    parser.add_argument("--scan", action="store_true", help="also 1 case per task")
    parser.add_argument("--repeat", type=int, help="runs of each (default 3, quick 1)")
    parser.add_argument("--out", default="sweep.json", help="JSON output (default sweep.json)")
    args = parser.parse_args(argv)
    if args.cases is not None and args.cases < 4:
        print("error: --cases: expected at least 4", file=sys.stderr)
        return 2
    result = run(quick=args.quick, cases=args.cases, scan=args.scan, repeat=args.repeat)
    print(table(result))
    with open(args.out, "w") as f:
        json.dump(result, f, indent=1, default=lambda x: None if math.isnan(x) else x)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
