"""The sweep engine: group cases, run the groups (in-process or on Dask), write and resume.

See ``sweeps`` for the formats. Where the work runs:

- ``client=``: an existing ``distributed.Client`` (left open);
- ``scheduler="tcp://host:port"``: a client to that scheduler (closed at the end,
  the cluster left running);
- ``workers=0``: in this process, no Dask at all (with one BLAS thread, as
  Dask's workers have: see ``sweeps._threads``);
- otherwise, when the sweep is big enough to pay for starting one (see
  ``estimate_serial_s``), a ``LocalCluster`` of ``workers`` (default 2)
  single-threaded worker processes on 127.0.0.1, without a dashboard, shut
  down at the end; tiny sweeps run in-process.

Results stream to ``out`` (JSON lines) as the tasks finish, in completion
order, flushed per task, so a killed or cancelled sweep keeps what it did;
when the sweep completes the file is rewritten (atomically) in input order.
"""

from __future__ import annotations

import json
import logging
import math
import os
import sys
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from sweeps._threads import single_blas_thread
from sweeps.cases import Case, chunk, load_cases
from sweeps.jobs import run_group

DONE = ("ok", "infeasible")  # statuses a rerun skips; "error" cases are run again

# Measured on the project's 2-core machine under the other engineers' load
# (python -m benchmarks.sweep); see choose_group_size.
TASK_OVERHEAD_S = 0.010  # no-op task through a LocalCluster scheduler: 4.5-12 ms
CLUSTER_START_S = 8.0  # LocalCluster(2 workers) start 2-3 s + the workers' imports 3-5 s
CASE_COST_S = {"time_optimal": 0.02, "jerk_limited": 0.06, "optimal": 2.0}  # Puma, 30 gridpoints
SIM_COST_S = 0.05  # one closed-loop simulation (candidate x variant): Puma, 0.9 s at 2 ms
TASKS_PER_WORKER = 4  # load balance: a straggler or a lost worker costs <= 1/4 of a share
MAX_GROUP = 64  # bounds the work lost with a worker and the records held per task
MAX_OVERHEAD = 0.05  # per-task overhead allowed, as a fraction of the task's compute


@dataclass
class SweepResult:
    """What a sweep did.

    ``records``: one per case, in input order (see ``sweeps`` for the fields);
    ``computed``: ids run this time; ``skipped``: ids already done in ``out``
    (resumed); ``malformed``: ids whose case could not be read or checked;
    ``mode``: "in-process", "local-cluster", "scheduler <address>" or "client";
    ``workers``: worker threads used; ``group_size``, ``tasks``: the batching;
    ``elapsed_s``: wall time (s) including any cluster start.
    """

    records: list[dict]
    computed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    malformed: list[str] = field(default_factory=list)
    mode: str = "in-process"
    workers: int = 1
    group_size: int = 1
    tasks: int = 0
    elapsed_s: float = 0.0

    def counts(self) -> dict[str, int]:
        """Number of records per status."""
        out: dict[str, int] = {}
        for r in self.records:
            out[r["status"]] = out.get(r["status"], 0) + 1
        return out


# ---------------------------------------------------------------- results file


def read_results(path: str | os.PathLike | None) -> dict[str, dict]:
    """Records of a results file by id (the last line of an id wins; unreadable
    lines, such as one cut short by a crash, are ignored). Empty if absent."""
    if path is None or not os.path.exists(path):
        return {}
    if not os.path.isfile(path):
        raise ValueError(f"out: {os.fspath(path)!r} is not a file")
    out: dict[str, dict] = {}
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(rec, dict) and "id" in rec and "status" in rec:
                out[str(rec["id"])] = rec
    return out


class _Writer:
    """Appends records to the results file, one flushed line each."""

    def __init__(self, path: str | os.PathLike | None) -> None:
        self.path = path
        self.fh = None
        if path is None:
            return
        d = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(d):
            raise ValueError(f"out: no folder {d!r} for the results file")
        try:
            self.fh = open(path, "a+b")
        except OSError as exc:
            raise ValueError(f"out: cannot write {os.fspath(path)!r}: {exc.strerror}") from None
        self.fh.seek(0, os.SEEK_END)
        if self.fh.tell() > 0:  # a line cut short by a crash: end it (it is ignored)
            self.fh.seek(-1, os.SEEK_END)
            if self.fh.read(1) != b"\n":
                self.fh.write(b"\n")

    def write(self, records: list[dict]) -> None:
        if self.fh is None:
            return
        data = "".join(json.dumps(r, allow_nan=False) + "\n" for r in records)
        self.fh.write(data.encode("utf-8"))
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def close(self) -> None:
        if self.fh is not None:
            self.fh.close()
            self.fh = None


def _rewrite(path: str | os.PathLike, records: list[dict]) -> None:
    """Replace ``path`` by ``records``, atomically: a temporary file beside it,
    ``<path>.tmp-<pid>``, renamed over it; removed if the writing fails. One left
    by a killed process is removed by the next sweep on ``path`` (``_clean_tmp``)."""
    tmp = f"{os.fspath(path)}.tmp-{os.getpid()}"
    try:
        with open(tmp, "w", encoding="utf-8") as fh:
            for r in records:
                fh.write(json.dumps(r, allow_nan=False) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def _clean_tmp(path: str | os.PathLike) -> list[str]:
    """Remove ``<path>.tmp-<pid>`` files whose process is gone (a sweep killed
    during its final rewrite); returns their paths."""
    d = os.path.dirname(os.path.abspath(path)) or "."
    stem = os.path.basename(os.fspath(path)) + ".tmp-"
    gone = []
    for name in os.listdir(d):
        pid = name[len(stem) :]
        if name.startswith(stem) and pid.isdigit() and int(pid) != os.getpid():
            if not _alive(int(pid)):
                full = os.path.join(d, name)
                os.remove(full)
                gone.append(full)
    return gone


def _line_count(path: str | os.PathLike) -> int:
    with open(path, "rb") as fh:
        return sum(1 for line in fh if line.strip())


# ---------------------------------------------------------------- batching


def estimate_case_s(kind: str, case: Case) -> float:
    """A rough compute time (s) of one case, for the in-process choice and group size."""
    spec = case.spec
    if kind == "plan":
        return CASE_COST_S.get(spec.get("method", "time_optimal"), 0.05)
    g, v = spec.get("gains", []), spec.get("variant")
    ng = len(g) if isinstance(g, list) else 1
    nv = len(v) if isinstance(v, list) else (7 if v == "all" else 1)
    return SIM_COST_S * ng * nv


def estimate_serial_s(kind: str, cases: list[Case]) -> float:
    """Estimated in-process time (s) of ``cases``."""
    return sum(estimate_case_s(kind, c) for c in cases)


def choose_group_size(
    n_cases: int,
    workers: int,
    case_s: float,
    task_overhead_s: float = TASK_OVERHEAD_S,
) -> int:
    """Cases per task.

    The largest of three lower bounds:

    - overhead: the per-task cost stays under ``MAX_OVERHEAD`` (5 %) of the
      task's compute, ``g >= task_overhead_s / (0.05 case_s)``;
    - balance: about ``TASKS_PER_WORKER`` (4) tasks per worker,
      ``g >= n_cases / (4 workers)`` (so the tail, a straggler or a lost
      worker costs at most a quarter of a worker's share), capped at
      ``MAX_GROUP`` (64: bounds the work lost with a worker and the records
      held in one task);
    - scheduler: the one scheduler, handling a task in ``task_overhead_s``,
      stays at most half busy feeding every worker,
      ``g >= 2 workers task_overhead_s / case_s`` (matters from hundreds of
      workers on; it may exceed ``MAX_GROUP``);

    then at most ``n_cases / workers`` (never fewer tasks than workers).
    """
    if n_cases <= 0:
        return 1
    workers = max(1, int(workers))
    c = max(case_s, 1e-6)
    g_overhead = math.ceil(task_overhead_s / (MAX_OVERHEAD * c) - 1e-9)
    g_balance = min(MAX_GROUP, math.ceil(n_cases / (TASKS_PER_WORKER * workers)))
    g_sched = math.ceil(2.0 * workers * task_overhead_s / c - 1e-9)
    g = max(g_overhead, g_balance, g_sched)
    return max(1, min(g, math.ceil(n_cases / workers)))


def make_groups(cases: list[Case], size: int) -> list[list[Case]]:
    """Cases of equal batching key (robot; robot and reference for tuning) in
    consecutive runs of at most ``size``, ordered by their first case's position."""
    by_key: dict[str, list[Case]] = {}
    for c in cases:
        by_key.setdefault(c.group, []).append(c)
    groups = [g for members in by_key.values() for g in chunk(members, size)]
    order = {id(c): k for k, c in enumerate(cases)}
    groups.sort(key=lambda g: order[id(g[0])])
    return groups


# ---------------------------------------------------------------- the sweep


def local_cluster(workers: int = 2) -> Any:
    """A ``distributed.LocalCluster`` on the loopback interface only: ``workers``
    single-threaded worker processes, no dashboards."""
    from distributed import LocalCluster

    return LocalCluster(
        n_workers=int(workers),
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        worker_dashboard_address=None,
        silence_logs=logging.ERROR,
    )


def _worker_threads(client: Any) -> int:
    info = client.scheduler_info()
    return max(1, sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values()))


def sweep(
    kind: str,
    cases: Any,
    *,
    out: str | os.PathLike | None = None,
    scheduler: str | None = None,
    client: Any = None,
    workers: int | None = None,
    group_size: int | None = None,
    progress: bool = True,
    on_record: Callable[[dict], None] | None = None,
    base_dir: str | None = None,
) -> SweepResult:
    """Run a planning (``kind="plan"``) or tuning (``"tune"``) sweep and gather the records.

    ``cases``: a cases file path or a list of case mappings (see ``sweeps``).
    ``out``: the results JSON-lines file; cases already there with status
    "ok" or "infeasible" are skipped (resume), the others run and their lines
    are appended as their tasks finish. ``scheduler``, ``client``, ``workers``:
    where it runs (module docstring). ``group_size``: cases per task (default
    ``choose_group_size``). ``progress``: a tqdm bar on stderr fed by the
    finished tasks. ``on_record``: called with every new record as it is
    written. Returns a ``SweepResult`` with one record per case in input order.
    """
    t_start = time.perf_counter()
    if scheduler is not None and client is not None:
        raise ValueError("scheduler: give a scheduler address or a client, not both")
    if workers is not None and (int(workers) != workers or workers < 0):
        raise ValueError(f"workers: expected a non-negative integer, got {workers!r}")
    if group_size is not None and (int(group_size) != group_size or group_size < 1):
        raise ValueError(f"group_size: expected a positive integer, got {group_size!r}")
    all_cases = load_cases(cases, kind, base_dir)
    if out is not None and os.path.isdir(os.path.dirname(os.path.abspath(out))):
        _clean_tmp(out)
    done = read_results(out)
    new: dict[str, dict] = {}
    res = SweepResult(records=[])
    writer = _Writer(out)
    bar = None

    digests = {c.id: c.digest for c in all_cases}

    def emit(records: list[dict]) -> None:
        records = [
            {"id": r["id"], "line": r["line"], "case": digests[r["id"]], **r} for r in records
        ]
        writer.write(records)
        for r in records:
            new[r["id"]] = r
            if on_record is not None:
                on_record(r)
        if bar is not None:
            bar.update(len(records))
            c = {
                s: sum(1 for r in new.values() if r["status"] == s) for s in ("infeasible", "error")
            }
            bar.set_postfix(c, refresh=False)

    try:
        todo: list[Case] = []
        bad = []
        for c in all_cases:
            prev = done.get(c.id)
            if prev is not None and prev["status"] in DONE and prev.get("case") == c.digest:
                res.skipped.append(c.id)
            elif c.error is not None:
                bad.append({"id": c.id, "line": c.line, "status": "error", "error": c.error})
                res.malformed.append(c.id)
            else:
                todo.append(c)
        if out is not None and os.path.isfile(out):
            # one line per case at every moment: the records about to be recomputed
            # (errors, edited cases) and repeated lines go before any is appended
            ids = {c.id for c in all_cases}
            keep = [done[k] for k in res.skipped] + [r for k, r in done.items() if k not in ids]
            if _line_count(out) != len(keep):
                writer.close()
                _rewrite(out, keep)
                writer = _Writer(out)
        emit(bad)
        own_client = own_cluster = None
        if client is None and scheduler is None:
            tiny = estimate_serial_s(kind, todo) < 2 * CLUSTER_START_S
            if workers == 0 or (workers is None and tiny) or not todo:
                res.mode = "in-process"
            else:
                from distributed import Client

                own_cluster = local_cluster(workers or 2)
                own_client = client = Client(own_cluster, set_as_default=False)
                res.mode = "local-cluster"
        elif scheduler is not None:
            from distributed import Client

            try:
                own_client = client = Client(scheduler, set_as_default=False, timeout=30)
            except (OSError, TimeoutError) as exc:
                raise ValueError(f"scheduler: cannot reach {scheduler!r}: {exc}") from None
            res.mode = f"scheduler {scheduler}"
        else:
            res.mode = "client"
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(todo), unit="case", desc=f"sweep {kind}", file=sys.stderr)
        try:
            if client is None:
                res.workers, res.group_size = 1, 1
                groups = make_groups(todo, 1)
                res.tasks = len(groups)
                refs: dict = {}
                with single_blas_thread():  # as the Dask workers run
                    for g in groups:
                        emit(_run_local(kind, g, refs))
            else:
                _run_dask(kind, todo, client, group_size, res, emit)
        finally:
            if own_client is not None:
                own_client.close()
            if own_cluster is not None:
                own_cluster.close()
    finally:
        if bar is not None:
            bar.close()
        writer.close()
    res.computed = [c.id for c in todo]
    ids = {c.id for c in all_cases}
    res.records = [new.get(c.id) or done[c.id] for c in all_cases]
    if out is not None:
        extra = [r for k, r in done.items() if k not in ids]
        _rewrite(out, res.records + extra)
    res.elapsed_s = time.perf_counter() - t_start
    return res


def _payload(group: list[Case]) -> list[tuple[str, int, dict]]:
    return [(c.id, c.line, c.spec) for c in group]


def _run_local(kind: str, group: list[Case], refs: dict) -> list[dict]:
    from sweeps.jobs import run_case

    return [{"id": c.id, "line": c.line, **run_case(kind, c.robot, c.spec, refs)} for c in group]


def _run_dask(
    kind: str,
    todo: list[Case],
    client: Any,
    group_size: int | None,
    res: SweepResult,
    emit: Callable[[list[dict]], None],
) -> None:
    """Submit one task per group and write each task's records as it finishes.

    A worker that dies takes its running and queued tasks with it; the
    scheduler reruns them on the other workers (up to
    ``distributed.scheduler.allowed-failures`` deaths per task). Only this
    client writes records, once per finished task, so a rerun task gives no
    duplicate. A task that fails anyway (e.g. ``KilledWorker``) records
    every case of its group as an error (run again on the next resume).
    """
    from distributed import as_completed

    res.workers = _worker_threads(client)
    case_s = estimate_serial_s(kind, todo) / max(1, len(todo))
    size = group_size or choose_group_size(len(todo), res.workers, case_s)
    groups = make_groups(todo, size)
    res.group_size, res.tasks = size, len(groups)
    token = uuid.uuid4().hex[:8]
    futures = {}
    for i, g in enumerate(groups):
        f = client.submit(
            run_group, kind, g[0].robot, _payload(g), key=f"sweep-{kind}-{token}-{i}", pure=False
        )
        futures[f.key] = (f, g)
    try:
        for fut in as_completed([f for f, _ in futures.values()], loop=client.loop):
            g = futures[fut.key][1]
            try:
                records = fut.result()
            except Exception as exc:
                msg = f"task failed: {type(exc).__name__}: {exc}".splitlines()[0]
                records = [{"id": c.id, "line": c.line, "status": "error", "error": msg} for c in g]
            emit(records)
    finally:
        client.cancel([f for f, _ in futures.values() if not f.done()])
