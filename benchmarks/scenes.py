"""Planning around obstacles: the Panda and the UR5 in MotionBenchMaker's scenes.

The scenes are MotionBenchMaker's (``bookshelf small`` in ``tests/data``, the
others in ``benchmarks/data``: bookshelf tall and thin, box, cage, table),
placed as its problems for each robot place them (``base_offset`` of
``configs/problems/<scene>_<robot>.yaml``: the scene frame's pose in the
robot's base frame, e.g. 0.2 m ahead and 0.7 m below it for the Panda's
small bookshelf; ``table`` is its ``table_pick`` problem, ``table_under_pick``
the same table and offset with every goal's tool point under the table top:
below its lower face, within its footprint, as that problem's goals are). The robots are
trajdyn's Panda and UR5 DH models with capsules along their links
(``trajdyn.geometry.capsules``), self-collision on for both: the Panda's of
6 cm radius; the UR5's with its upper arm and forearm beside the DH line as
in its URDF (``UR5_OFFSETS``) and radii covering its housings
(``UR5_RADII``), its elbow within +-pi rad as ur_description limits it (past
that the forearm folds through the upper arm: the capsules say so, and a
+-2 pi elbow splits the free space in three). The UR5's DH base frame stands
for the URDF's ``base_link`` (both at the foot of the base, z up).
Queries: start and goal drawn uniformly in the joint limits, each at least
1 cm clear of the shelf and of the arm itself, with the straight joint-space
line between them within the 5 mm clearance of an obstacle somewhere (200
samples).

- ours: ``planners.pathfinding.collision_free_path`` (OMPL's RRT-Connect with
  trajdyn's proven motion checks, simplified, smoothed and proven), then
  ``planners.time_optimal`` under the Panda's velocity and torque limits
  (acceleration 10 rad/s^2); success when ``clearance_check`` proves the
  timed motion 5 mm clear;
- the MoveIt-style peer, run here: OMPL's RRT-Connect with its own discrete
  motion validator (states checked 5 mm clear at OMPL's default resolution),
  ``simplifySolution``, then toppra (``TOPPRA`` with the same limits and a
  per-gridpoint ``trajdyn.rne`` torque constraint) along its cubic spline
  through the vertices; success judged by the same proven check;
- optimal: ``planners.optimal`` with the scene (its own collision-free path
  and warm start, the obstacle rows in the NLP, proven), the same limits,
  ``time_limit`` 85 % of the query's (past it, it returns its proven warm
  start: ``method`` says which came back).

With ``--jerk J`` every joint's jerk is limited
too: ours plans at third order along its path (``time_optimal(order=3)``) and
``optimal`` holds it in its NLP; the peer has no jerk limit (toppra knows
none; MoveIt smooths afterwards with Ruckig, leaving the path) and is judged
by the clearance alone. Ours and optimal are re-checked against every limit
(``planners.check``, exact). A query succeeds when the motion comes back proven clear within
``time_limit`` (5 s) of wall time; every failure is listed with its cause.
Reported: success rates, median planning time (path + timing, wall, s),
median motion duration, and the median of the per-query duration ratios
against the peer over the queries both solve; beside them ``bound``, the
joint-wise bang-bang time (each joint alone from rest to rest under its
velocity and acceleration limits, the slowest one), which no motion between
the query's configurations can beat whatever its path: ``bound / peer`` is
the most any planner could gain on the peer, ``optimal / bound`` how close
``optimal`` comes to it.

``--workers K`` runs the queries in K processes, each pinned to its own core
(``os.sched_setaffinity``) with one BLAS thread, so a query's wall time is
that of one core as in a serial run (the cores used are reported); K at most
the cores this process may use.

    python -m benchmarks.scenes [--robot panda|ur5|all] [--scene NAME|all] [--queries N]
                                [--workers K] [--no-optimal] [--quick] [--out FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.interpolate import PPoly

import planners
from benchmarks.planning import toppra_standard
from planners.clearance import clearance_check
from planners.pathfinding import collision_free_path
from planners.scene import Scene, pose
from trajdyn import fkine, geometry, models

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "benchmarks" / "data"
# name -> (file, per robot the problem's base_offset position: MotionBenchMaker's
# configs/problems/<scene>_<robot>.yaml; every orientation there is the identity)
SCENES = {
    "bookshelf_small": (
        ROOT / "tests" / "data" / "bookshelf_small.yaml",
        {"panda": (0.2, 0.0, -0.7), "ur5": (0.0, 0.0, -0.75)},
    ),
    "bookshelf_tall": (
        DATA / "bookshelf_tall.yaml",
        {"panda": (0.3, 0.0, -0.7), "ur5": (0.1, 0.1, -0.9144)},
    ),
    "bookshelf_thin": (
        DATA / "bookshelf_thin.yaml",
        {"panda": (-0.1, 0.0, -0.7), "ur5": (0.0, 0.0, -0.9144)},
    ),
    "box": (DATA / "box.yaml", {"panda": (-0.15, 0.0, -1.02), "ur5": (0.0, 0.0, -1.1)}),
    "cage": (DATA / "cage.yaml", {"panda": (0.0, 0.0, -0.18), "ur5": (0.0, 0.0, -0.8)}),
    "table": (DATA / "table.yaml", {"panda": (0.1, 0.1, -0.5), "ur5": (0.0, 0.0, -0.75)}),
    "table_under_pick": (
        DATA / "table.yaml",
        {"panda": (0.1, 0.1, -0.5), "ur5": (0.0, 0.0, -0.75)},
    ),
}
# scenes whose query goals put the tool under an obstacle (MotionBenchMaker's
# table_under_pick: goals beneath the table top): scene -> that obstacle's name
UNDER = {"table_under_pick": "table_top"}
ROBOTS = {"panda": models.panda, "ur5": models.ur5}
CLEARANCE = 0.005
RADIUS = 0.06
# the UR5 URDF's (ur_description) shoulder offset 0.13585 m and elbow offset -0.1197 m:
# the upper arm 0.13585 m and the forearm 0.01615 m out along the shoulder axis
UR5_OFFSETS = (0.0, 0.13585, 0.01615, 0.0, 0.0, 0.0)
# m: the base column, the shoulder and upper arm, the forearm, the three wrists (a
# cover of the housings, within about 1 cm; the URDF's meshes are the exact shapes)
UR5_RADII = (0.075, 0.06, 0.04, 0.04, 0.04, 0.04)
# optimal's own time limit, of the query's: the rest for its verification and proof
OPTIMAL_SHARE = 0.85


def setup(
    name: str = "bookshelf_small", robot_name: str = "panda", jerk: float | None = None
) -> tuple[Any, Any, Scene, planners.Limits]:
    if name not in SCENES:
        raise ValueError(f"scene: expected one of {sorted(SCENES)}, got {name!r}")
    if robot_name not in ROBOTS:
        raise ValueError(f"robot: expected one of {sorted(ROBOTS)}, got {robot_name!r}")
    path, offsets = SCENES[name]
    offset = offsets[robot_name]
    robot = ROBOTS[robot_name]()
    if robot_name == "ur5":
        links = list(robot.links)
        links[2] = dataclasses.replace(links[2], qlim=(-math.pi, math.pi))
        robot = robot.with_links(links)
        g = geometry.capsules(robot, radius=UR5_RADII, offsets=UR5_OFFSETS)
    else:
        g = geometry.capsules(robot, radius=RADIUS)
    scene = Scene.from_yaml(path, frames={"base_link": pose(offset)})
    if jerk is not None and not (math.isfinite(jerk) and jerk > 0):
        raise ValueError(f"jerk: expected a positive limit (rad/s^3), got {jerk!r}")
    limits = planners.Limits.from_robot(
        robot,
        acceleration=np.full(robot.n, 10.0),
        jerk=None if jerk is None else np.full(robot.n, float(jerk)),
    )
    return robot, g, scene, limits


def under(robot: Any, scene: Scene, name: str, q: np.ndarray) -> np.ndarray:
    """(M,) bool: whether the tool point (``trajdyn.fkine``'s origin) at (M, n)
    configurations ``q`` is below box obstacle ``name``'s lower face and within its
    footprint (the box axis-aligned in the base frame, as MotionBenchMaker's table)."""
    box = next(o for o in scene.obstacles if o.name == name)
    if box.kind != "box" or not np.allclose(box.pose[:3, :3], np.eye(3)):
        raise ValueError(f"under: {name!r} must be an axis-aligned box, got a {box.kind}")
    half = np.asarray(box.dimensions) / 2
    centre = box.pose[:3, 3]
    p = fkine(robot, np.atleast_2d(q))[:, :3, 3]
    inside = np.all(np.abs(p[:, :2] - centre[:2]) <= half[:2], axis=1)
    return inside & (p[:, 2] < centre[2] - half[2])


def queries(
    robot: Any, g: Any, scene: Scene, count: int, seed: int = 0, below: str | None = None
) -> list[np.ndarray]:
    """``count`` (start, goal) pairs as described in the module docstring; with
    ``below`` (an obstacle's name) each goal puts the tool under it (``under``)."""
    rng = np.random.default_rng(seed)
    pm = geometry.pair_model(robot, g, scene.obstacles)
    shelf = pm.obstacle >= 0  # link-obstacle pairs
    lim = robot.qlim
    out: list[np.ndarray] = []
    for _ in range(200_000):
        if len(out) == count:
            return out
        pair = rng.uniform(lim[:, 0], lim[:, 1], (2, robot.n))
        if below is not None and not under(robot, scene, below, pair[1])[0]:
            continue
        if pm.distances(pair, points=False)[0].min() < 0.01:
            continue
        u = np.linspace(0.0, 1.0, 200)[:, None]
        line = pair[0] + u * (pair[1] - pair[0])
        if pm.distances(line, points=False)[0][:, shelf].min() < CLEARANCE:
            out.append(pair)
    raise RuntimeError(f"only {len(out)} of {count} queries in 200000 draws")


def ours(
    robot: Any, g: Any, scene: Scene, limits: Any, pair: np.ndarray, seed: int, time_limit: float
) -> dict:
    t0 = time.perf_counter()
    try:
        found = collision_free_path(
            robot, pair, scene, geometry=g, clearance=CLEARANCE, time_limit=time_limit, seed=seed
        )
        t_path = time.perf_counter() - t0
        order = 2 if limits.jerk is None else 3
        traj = planners.time_optimal(robot, found.path, limits, order=order)
    except (planners.InfeasibleError, ValueError) as exc:
        return {"ok": False, "cause": str(exc)[:160], "s": time.perf_counter() - t0}
    s = time.perf_counter() - t0
    rep = clearance_check(robot, traj, scene, CLEARANCE, geometry=g)
    limits_ok = planners.check(robot, traj, limits).ok  # every limit, exactly
    return {
        "ok": bool(rep.ok) and limits_ok and s <= time_limit,
        "cause": _cause(rep, s, time_limit) if limits_ok else "a limit exceeded",
        "s": s,
        "path_s": t_path,
        "duration": traj.duration,
        "min_distance": rep.min_distance,
        "legs": list(found.legs),
        "vertices": len(found.waypoints),
    }


def _cause(rep: Any, s: float, time_limit: float) -> str:
    if not rep.ok:
        return str(rep)[:160]
    return "" if s <= time_limit else f"over the {time_limit:g} s budget ({s:.3g} s)"


def optimal(
    robot: Any, g: Any, scene: Scene, limits: Any, pair: np.ndarray, seed: int, time_limit: float
) -> dict:
    """``planners.optimal`` with the scene: its own path, warm start and obstacle rows."""
    t0 = time.perf_counter()
    try:
        traj = planners.optimal(
            robot, pair, limits, scene=scene, geometry=g, clearance=CLEARANCE, seed=seed,
            time_limit=OPTIMAL_SHARE * time_limit,
        )  # fmt: skip
    except (planners.InfeasibleError, planners.ConvergenceError, ValueError) as exc:
        return {
            "ok": False,
            "cause": f"{type(exc).__name__}: {str(exc)[:160]}",
            "s": time.perf_counter() - t0,
        }
    s = time.perf_counter() - t0
    rep = clearance_check(robot, traj, scene, CLEARANCE, geometry=g)
    limits_ok = planners.check(robot, traj, limits).ok
    return {
        "ok": bool(rep.ok) and limits_ok and s <= time_limit,
        "cause": _cause(rep, s, time_limit) if limits_ok else "a limit exceeded",
        "s": s,
        "duration": traj.duration,
        "min_distance": rep.min_distance,
        "method": traj.method,
        "fallback": traj.info.get("optimal", {}).get("reason", "")[:160],
        # the warm start's duration (the motion itself where it came back)
        "warm_start_duration": traj.info.get("warm_start_duration", traj.duration),
    }


def peer(
    robot: Any, g: Any, scene: Scene, limits: Any, pair: np.ndarray, seed: int, time_limit: float
) -> dict:
    """OMPL with its discrete validator, then toppra on the cubic spline: MoveIt's way."""
    import toppra
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    pm = geometry.pair_model(robot, g, scene.obstacles)
    n = robot.n
    t0 = time.perf_counter()
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed))
        space = ob.RealVectorStateSpace(n)
        rb = ob.RealVectorBounds(n)
        for j in range(n):
            rb.setLow(j, float(robot.qlim[j, 0]))
            rb.setHigh(j, float(robot.qlim[j, 1]))
        space.setBounds(rb)
        ss = og.SimpleSetup(space)

        def valid(state: Any) -> bool:
            q = np.array([[state[j] for j in range(n)]])
            return bool(pm.distances(q, points=False)[0].min() >= CLEARANCE)

        ss.setStateValidityChecker(valid)
        start, goal = space.allocState(), space.allocState()
        for j in range(n):
            start[j], goal[j] = float(pair[0, j]), float(pair[1, j])
        ss.setStartAndGoalStates(start, goal)
        ss.setPlanner(og.RRTConnect(ss.getSpaceInformation()))
        ss.solve(float(time_limit))
        if not ss.haveExactSolutionPath():
            return {"ok": False, "cause": "no path", "s": time.perf_counter() - t0}
        ss.simplifySolution(0.5)
        sol = ss.getSolutionPath()
        W = np.array([[sol.getState(i)[j] for j in range(n)] for i in range(sol.getStateCount())])
    finally:
        ou.setLogLevel(level)
    s_way = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(W, axis=0), axis=1))])
    path = toppra.SplineInterpolator(s_way, W)
    try:
        out = toppra_standard(robot, path, None, limits, "trajdyn")
    except RuntimeError as exc:
        return {"ok": False, "cause": str(exc), "s": time.perf_counter() - t0}
    s = time.perf_counter() - t0
    cs = out.cspl
    traj = planners.Trajectory(PPoly(cs.c, cs.x - cs.x[0]), robot.joint_names, "toppra")
    rep = clearance_check(robot, traj, scene, CLEARANCE, geometry=g)
    return {
        "ok": bool(rep.ok) and s <= time_limit,
        "cause": _cause(rep, s, time_limit),
        "s": s,
        "duration": traj.duration,
        "min_distance": rep.min_distance,
    }


def bound(robot: Any, limits: Any, pair: np.ndarray) -> float:
    """The joint-wise bang-bang time (s) from ``pair[0]`` to ``pair[1]`` at rest: the
    slowest joint alone under |qd| <= v, |qdd| <= a (its limits' larger magnitudes), a
    lower bound on every motion between them (module docstring)."""
    n = robot.n
    v = np.max(np.abs(limits.bounds("velocity", n)), axis=0)
    a = np.max(np.abs(limits.bounds("acceleration", n)), axis=0)
    d = np.abs(pair[1] - pair[0])
    cruise = d >= v * v / a  # reaches its velocity limit
    t = np.where(cruise, d / v + v / a, 2.0 * np.sqrt(np.where(cruise, 0.0, d) / a))
    return float(np.max(t))


def _summary(rows: list[dict]) -> dict:
    ok = [r for r in rows if r["ok"]]
    return {
        "success": len(ok) / len(rows) if rows else math.nan,
        "median_s": float(np.median([r["s"] for r in ok])) if ok else math.nan,
        "median_duration": float(np.median([r["duration"] for r in ok])) if ok else math.nan,
        **(
            {"optimised": sum(r["method"] == "optimal" for r in ok) / len(ok) if ok else math.nan}
            if any("method" in r for r in rows)
            else {}
        ),
    }


def _ratio(rows: list[dict], who: str) -> float:
    both = [r for r in rows if r.get(who, {}).get("ok") and r["peer"]["ok"]]
    ratio = [r[who]["duration"] / r["peer"]["duration"] for r in both]
    return float(np.median(ratio)) if ratio else math.nan


def _bound_ratios(rows: list[dict]) -> dict:
    """Medians of bound / peer (the peer's successes) and optimal / bound (optimal's)."""
    peer = [r["bound"] / r["peer"]["duration"] for r in rows if r["peer"]["ok"]]
    opt = [r["optimal"]["duration"] / r["bound"] for r in rows if r.get("optimal", {}).get("ok")]
    return {
        "bound_peer_ratio": float(np.median(peer)) if peer else math.nan,
        **({"optimal_bound_ratio": float(np.median(opt))} if opt else {}),
    }


@functools.lru_cache(maxsize=4)
def _setup(
    scene_name: str, robot_name: str, jerk: float | None = None
) -> tuple[Any, Any, Scene, planners.Limits]:
    return setup(scene_name, robot_name, jerk)


def _query(task: tuple) -> dict:
    """One query's row: ours, the peer and (``with_optimal``) optimal on ``pair``."""
    scene_name, robot_name, k, pair, time_limit, with_optimal, jerk = task
    robot, g, scene, limits = _setup(scene_name, robot_name, jerk)
    row = {
        "query": k,
        "bound": bound(robot, limits, pair),
        "ours": ours(robot, g, scene, limits, pair, k, time_limit),
        "peer": peer(robot, g, scene, limits, pair, k, time_limit),
    }
    if with_optimal:
        row["optimal"] = optimal(robot, g, scene, limits, pair, k, time_limit)
    return row


def _pin(cores: Any) -> None:
    """A worker's set-up: its own core (one from ``cores``, a queue), one BLAS thread."""
    from threadpoolctl import threadpool_limits

    core = cores.get()
    os.sched_setaffinity(0, {core})
    threadpool_limits(1)
    global _CORE
    _CORE = core


_CORE: int | None = None


def _pinned_query(task: tuple) -> dict:
    row = _query(task)
    row["core"] = _CORE
    return row


def _parallel(tasks: list[tuple], workers: int) -> list[dict]:
    """``_query`` over ``tasks`` in ``workers`` processes, each pinned to its own core."""
    import multiprocessing as mp

    cores = sorted(os.sched_getaffinity(0))
    if workers > len(cores):
        raise ValueError(
            f"workers: {workers} exceeds the {len(cores)} cores this process may use "
            f"({cores}); each worker needs a core of its own for honest timings"
        )
    ctx = mp.get_context("spawn")
    queue = ctx.Manager().Queue()
    for c in cores[:workers]:
        queue.put(c)
    env = {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    os.environ.update(OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    try:
        with ctx.Pool(workers, initializer=_pin, initargs=(queue,)) as pool:
            rows = pool.map(_pinned_query, tasks, chunksize=1)
    finally:
        for k, v in env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return sorted(rows, key=lambda r: r["query"])


def run(
    queries_count: int = 20,
    quick: bool = False,
    time_limit: float = 5.0,
    scene_name: str = "bookshelf_small",
    robot_name: str = "panda",
    with_optimal: bool = True,
    workers: int = 1,
    jerk: float | None = None,
) -> dict:
    if quick:
        queries_count = 2
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers: expected a positive integer, got {workers!r}")
    robot, g, scene, _ = setup(scene_name, robot_name, jerk)
    tasks = [
        (scene_name, robot_name, k, pair, time_limit, with_optimal, jerk)
        for k, pair in enumerate(
            queries(robot, g, scene, queries_count, below=UNDER.get(scene_name))
        )
    ]
    rows = [_query(t) for t in tasks] if workers == 1 else _parallel(tasks, workers)
    who = ("ours", "peer", "optimal") if with_optimal else ("ours", "peer")
    return {
        "benchmark": "scenes",
        "python": platform.python_version(),
        "robot": robot_name,
        "scene": f"{scene_name} (MotionBenchMaker), {robot_name} capsules "
        + (f"r = {RADIUS * 100:g} cm" if robot_name != "ur5" else "(UR5_RADII, UR5_OFFSETS)"),
        "clearance": CLEARANCE,
        "time_limit": time_limit,
        "jerk": jerk,
        "queries": len(rows),
        "workers": workers,
        "cores": sorted({r["core"] for r in rows}) if workers > 1 else None,
        **{w: _summary([r[w] for r in rows]) for w in who},
        "median_duration_ratio": _ratio(rows, "ours"),
        **({"optimal_duration_ratio": _ratio(rows, "optimal")} if with_optimal else {}),
        **_bound_ratios(rows),
        "rows": rows,
    }


LABELS = {
    "ours": "collision_free_path + time_optimal",
    "peer": "OMPL + toppra",
    "optimal": "optimal (scene rows in the NLP)",
}


def _print(res: dict) -> None:
    cores = f", workers pinned to cores {res['cores']}" if res["cores"] else ""
    print(f"{res['scene']}, {res['queries']} queries, clearance {CLEARANCE * 1e3:g} mm{cores}:")
    for who, label in LABELS.items():
        if who not in res:
            continue
        s = res[who]
        print(
            f"  {label:38s} success {s['success']:6.1%}  median {s['median_s']:.3f} s  "
            f"median duration {s['median_duration']:.3f} s"
            + (f"  optimised {s['optimised']:.0%}" if "optimised" in s else "")
        )
    ratio = res["median_duration_ratio"]
    print(f"  duration time_optimal / peer (median, both solved): {ratio:.3f}")
    if "optimal_duration_ratio" in res:
        ratio = res["optimal_duration_ratio"]
        print(f"  duration optimal / peer (median, both solved): {ratio:.3f}")
    print(
        "  joint-wise bound / peer (median, peer solved; the most any planner can gain): "
        f"{res['bound_peer_ratio']:.3f}"
        + (
            f"; optimal / bound {res['optimal_bound_ratio']:.3f}"
            if "optimal_bound_ratio" in res
            else ""
        )
    )
    for r in res["rows"]:
        for who in LABELS:
            if who in r and not r[who]["ok"]:
                print(f"  query {r['query']} {who}: {r[who]['cause']}")
            elif r.get(who, {}).get("fallback"):
                print(f"  query {r['query']} {who} returned its warm start: {r[who]['fallback']}")
    sys.stdout.flush()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.scenes", description=__doc__)
    ap.add_argument("--robot", default="panda", help=f"{sorted(ROBOTS)} or all")
    ap.add_argument("--scene", default="bookshelf_small", help=f"{sorted(SCENES)} or all")
    ap.add_argument("--queries", type=int, default=20, help="start/goal pairs (default 20)")
    ap.add_argument("--time-limit", type=float, default=5.0, help="wall time per query (s)")
    ap.add_argument("--workers", type=int, default=1, help="processes, each pinned to its own core")
    ap.add_argument("--no-optimal", action="store_true", help="leave planners.optimal out")
    ap.add_argument(
        "--jerk", type=float, default=None,
        help="a jerk limit (rad/s^3, every joint): ours and optimal hold it (third order)",
    )  # fmt: skip
    ap.add_argument("--quick", action="store_true", help="tiny sizes (for the tests)")
    ap.add_argument("--out", default=None, help="write the results as JSON here")
    args = ap.parse_args(argv)
    names = sorted(SCENES) if args.scene == "all" else [args.scene]
    robots = sorted(ROBOTS) if args.robot == "all" else [args.robot]
    results = []
    for rb in robots:
        for name in names:  # each printed as it completes: a long run shows its progress
            res = run(
                args.queries, args.quick, args.time_limit, name, rb, not args.no_optimal,
                args.workers, args.jerk,
            )  # fmt: skip
            results.append(res)
            _print(res)
    if args.out:
        out = results[0] if len(results) == 1 else {"benchmark": "scenes", "scenes": results}
        Path(args.out).write_text(json.dumps(out, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
