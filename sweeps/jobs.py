"""What a task runs: one group of cases on one robot, each case to one result record.

``run_group`` is the function sent to the Dask workers (and called directly
in-process): it never raises for a case; a planner's ``InfeasibleError``
gives ``status: "infeasible"``, any other exception ``status: "error"``.
Records hold only JSON-safe values; non-finite floats become ``null``.
"""

from __future__ import annotations

import json
import math
import time
from typing import Any

import numpy as np

from sweeps.cases import DEFAULT_CONTROLLER


def jsonable(x: Any) -> Any:
    """``x`` with numpy values made plain Python and NaN/inf made ``None``."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.generic):
        return jsonable(x.item())
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if x is None or isinstance(x, bool | int | str):
        return x
    return str(x)


def _summary_info(info: dict) -> dict:
    """The planner's scalar report entries (arrays and timings left out)."""
    out = {}
    for k, v in info.items():
        if k == "timings":
            continue
        if isinstance(v, bool | int | float | str | np.generic):
            out[k] = v
        elif isinstance(v, dict) and all(
            isinstance(x, int | float | np.generic) for x in v.values()
        ):
            out[k] = v
    return out


def plan_trajectory(robot: Any, spec: dict) -> Any:
    """The ``planners.Trajectory`` of a planning spec (waypoints, limits, method, options)."""
    import planners
    from planners.limit_specs import limits_from_spec

    if "poses" in spec:
        return pose_trajectory(robot, spec)
    W = np.asarray(spec["waypoints"], dtype=float)
    lim = limits_from_spec(spec.get("limits"), robot)
    opts = dict(spec.get("options") or {})
    if spec.get("scene") is not None:
        opts.update(_scene_options(robot, spec))
    method = spec.get("method", "time_optimal")
    if method == "time_optimal":
        # a jerk limit in a case asks for it to hold: third order unless the options say
        opts.setdefault("order", 3 if lim.jerk is not None else 2)
        return planners.time_optimal(robot, W, lim, **opts)
    if method == "jerk_limited":
        return planners.jerk_limited(robot, W, lim, **opts)
    if method == "optimal":
        return planners.optimal(robot, W, lim, **opts)
    raise ValueError(f"method: unknown {method!r}")


def pose_trajectory(robot: Any, spec: dict) -> Any:
    """A ``poses`` case: the rows' ``planners.CartesianPath`` from ``start``, planned by
    ``time_optimal`` with the tool limits (``tool_speed``: the tool's speed limit and the
    constant speed asked for, as ``trajdyn plan --tool-speed``)."""
    import dataclasses

    import planners
    from planners.cartesian import pose_rows
    from planners.limit_specs import limits_from_spec
    from sweeps.cases import pose_start

    poses = spec["poses"]
    rows = pose_rows.parse_rows(poses["rows"], poses.get("units"), lambda k: f"poses.rows[{k}]")
    tool = None if poses.get("tool") is None else np.asarray(poses["tool"], dtype=float)
    q0 = pose_rows.start_configuration(robot, rows[0], pose_start(poses, robot), tool)
    try:
        path = planners.CartesianPath(
            robot, q0, pose_rows.segments(robot, rows, q0, tool), tool=tool
        )
    except ValueError as exc:
        raise ValueError(pose_rows.rename_segments(str(exc), rows)) from None
    lim = limits_from_spec(spec.get("limits"), robot)
    speed = poses.get("tool_speed")
    tool_kw = {"tool_velocity": speed, "tool_acceleration": poses.get("tool_acceleration")}
    lim = dataclasses.replace(lim, **{k: v for k, v in tool_kw.items() if v})
    opts = dict(spec.get("options") or {})
    opts.setdefault("tool_speed", speed)
    opts.pop("order", None)
    return planners.time_optimal(robot, path, lim, **opts)


def _scene_options(robot: Any, spec: dict) -> dict:
    """The planner's ``scene``, ``clearance`` and ``geometry`` (a URDF robot's
    ``<collision>`` shapes; a model's capsules by default) of a case."""
    from sweeps.cases import build_scene, scene_key

    sc = spec["scene"]
    key = scene_key(sc) if not isinstance(sc, dict) or "obstacles" not in sc else None
    if key is None:
        key = json.dumps(sc, sort_keys=True)
    out = {"scene": build_scene(key), "clearance": float(spec.get("clearance", 0.005))}
    urdf = spec.get("robot_urdf")
    if urdf is not None:
        from trajdyn import geometry

        out["geometry"] = geometry.from_urdf(
            urdf["urdf"], robot, fixed_joints=urdf.get("fixed_joints")
        )
    return out


def plan_result(robot: Any, spec: dict) -> dict:
    """Plan one case; the result mapping (duration, report, trajectory if asked)."""
    traj = plan_trajectory(robot, spec)
    res: dict = {
        "method": traj.method,
        "duration": traj.duration,
        "pieces": len(traj.pp.x) - 1,
        "info": _summary_info(traj.info),
    }
    proof = traj.info.get("clearance")
    if proof is not None:  # what the planner proved about the scene
        res["clearance"] = {
            k: jsonable(proof[k])
            for k in ("clearance", "min_distance", "lower_bound", "time", "link", "obstacle")
            if k in proof
        }
    if "poses" in spec and traj.info.get("tool_speed") is not None:
        res["tool_speed"] = jsonable(traj.info["tool_speed"])
    out = spec.get("output", "summary")
    if out == "pp":
        res["trajectory"] = {
            "joint_names": list(traj.joint_names),
            "breakpoints": np.asarray(traj.pp.x).tolist(),
            "coefficients": np.asarray(traj.pp.c).tolist(),
        }
    elif out == "points":
        doc = json.loads(traj.to_json(dt=spec.get("output_dt"), robot=robot))
        res["trajectory"] = doc
    return res


def _reference(robot: Any, tspec: dict) -> Any:
    if "quintic" in tspec:
        from controllers.testing import quintic

        q = tspec["quintic"]
        return quintic(robot, q["q0"], q["q1"], float(q["T"]), float(q.get("hold", 0.0)))
    return plan_trajectory(robot, tspec)


def _variants(robot: Any, spec: Any) -> dict:
    """Named plants from a case's ``variant``: "nominal", "all" (``plant_variations``),
    ``{"payload": kg, "mass": factor, "friction": factor, "name": ...}`` or a list of those."""
    from controllers import tune

    if spec is None or spec == "nominal":
        return {"nominal": robot}
    if spec == "all":
        return tune.plant_variations(robot)
    items = spec if isinstance(spec, list) else [spec]
    out = {}
    for v in items:
        if v == "nominal":
            out["nominal"] = robot
            continue
        if not isinstance(v, dict):
            raise ValueError(f"variant: expected 'nominal', 'all' or a mapping, got {v!r}")
        bad = set(v) - {"payload", "mass", "friction", "name"}
        if bad:
            raise ValueError(f"variant: unknown keys {sorted(bad)}")
        p, m, f = (
            float(v.get("payload", 0.0)),
            float(v.get("mass", 1.0)),
            float(v.get("friction", 1.0)),
        )
        name = v.get("name") or f"payload {p:g} kg, mass x{m:g}, friction x{f:g}"
        out[str(name)] = tune.with_payload(tune.scaled(robot, m, f), p)
    return out


def _candidates(robot: Any, spec: Any) -> list:
    import numpy as np

    from controllers import tune

    out = []
    for g in spec if isinstance(spec, list) else [spec]:
        if "Kp" in g:
            if g.get("Ki") is None:
                out.append((g["Kp"], g["Kd"]))
                continue
            # a PID given as gains: Kp, Kd, Ki per joint (1/s^2, 1/s, 1/s^3) or one each
            kp, kd, ki = (
                np.broadcast_to(np.asarray(g[k], dtype=float), (robot.n,)).copy()
                for k in ("Kp", "Kd", "Ki")
            )
            wn = np.sqrt(np.abs(kp))
            out.append(tune.Gains(kp, kd, wn, kd / (2 * wn), method="given", Ki=ki))
        else:
            out.append(tune.gains(robot.n, report=False, **g))
    return out


def tune_result(robot: Any, spec: dict, refs: dict) -> dict:
    """Simulate one tuning case (every gain candidate on every plant variant) with
    ``controllers.tune.robust``; the pick, the per-candidate summary and the rows."""
    from controllers import tune

    key = json.dumps(spec["trajectory"], sort_keys=True)
    if key not in refs:  # one planned reference per task and trajectory
        refs[key] = _reference(robot, spec["trajectory"])
    ref = refs[key]
    rr = tune.robust(
        robot,
        ref,
        _candidates(robot, spec["gains"]),
        variants=_variants(robot, spec.get("variant")),
        controller=spec.get("controller", DEFAULT_CONTROLLER),
        dt=float(spec.get("dt", 1e-3)),
        tau_max=spec.get("tau_max"),
        t_final=spec.get("t_final"),
        noise=spec.get("noise"),
        seed=spec.get("seed", 0),
        max_error=spec.get("max_error"),
        integral=spec.get("integral", "auto"),
        integral_ratio=float(spec.get("integral_ratio", 0.5)),
    )
    g = rr.gains
    return {
        "reference_duration": ref.duration,
        "best": rr.best,
        "feasible": rr.feasible,
        "infeasible_reason": rr.reason or None,
        "gains": {"Kp": g.Kp, "Kd": g.Kd, "Ki": g.Ki if g.integral else None},
        "integral": rr.integral,
        "integral_note": rr.integral_note or None,
        "summary": rr.summary,
        "rows": rr.rows,
    }


def run_case(kind: str, robot: Any, spec: dict, refs: dict | None = None) -> dict:
    """One case's record body: ``status`` and ``result`` or ``error`` (never raises)."""
    from planners import InfeasibleError

    t0, c0 = time.perf_counter(), time.thread_time()
    try:
        if kind == "plan":
            body = {"status": "ok", "result": plan_result(robot, spec)}
        else:
            body = {
                "status": "ok",
                "result": tune_result(robot, spec, {} if refs is None else refs),
            }
    except InfeasibleError as exc:
        body = {"status": "infeasible", "error": str(exc)}
        for k in ("limit", "where"):
            if getattr(exc, k, None) is not None:
                body[k] = getattr(exc, k)
        j = getattr(exc, "joint", None)
        if isinstance(j, int | np.integer) and 0 <= j < robot.n:  # counted from 1, and named
            body["joint"] = int(j) + 1
            body["joint_name"] = robot.joint_names[j]
    except Exception as exc:  # a bad case must not stop the sweep
        body = {"status": "error", "error": f"{type(exc).__name__}: {exc}"}
        if kind == "tune":
            from controllers.tune import TuningError

            if isinstance(exc, TuningError):  # every candidate diverged: a result, not a bug
                body = {"status": "infeasible", "limit": "diverged", "error": str(exc)}
                body["result"] = {"summary": exc.result.summary, "rows": exc.result.rows}
    body["elapsed_s"] = time.perf_counter() - t0
    body["cpu_s"] = time.thread_time() - c0
    return jsonable(body)


_ROBOTS: dict = {}  # robots seen by this process (tasks bring unpickled copies)


def run_group(kind: str, robot: Any, cases: list[tuple[str, int, dict]]) -> list[dict]:
    """Run a group of ``(id, line, spec)`` cases on one robot; one record per case, in order.

    All cases of a group share the robot object (its compiled dynamics
    kernels are built once per worker process) and, for tuning, the planned
    reference trajectory.
    """
    robot = _ROBOTS.setdefault(robot, robot)  # one instance per worker: its kernels stay cached
    refs: dict = {}
    out = []
    for cid, line, spec in cases:
        out.append({"id": cid, "line": line, **run_case(kind, robot, spec, refs)})
    return out
