"""``trajdyn plan``: a torque- and jerk-limited trajectory through waypoints, its
utilisation table, the trajectory as JSON and CSV (ROS JointTrajectory layout) and a plot."""

from __future__ import annotations

import argparse
import math
import os
from typing import Any

import numpy as np

from trajdyn.cli import _common as c

METHODS = ("jerk", "time-optimal", "optimal")
EXAMPLE = """examples:
  trajdyn plan                                  # Puma 560, built-in waypoints, jerk-limited
  trajdyn plan --method time-optimal --out out
  trajdyn plan --robot ur5 --waypoints examples/ur5_waypoints.yaml --torque-scale 0.8
  trajdyn plan --robot my_arm.urdf --waypoints path.csv --units deg --limits limits.json
"""


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "plan",
        help="plan a limited trajectory through waypoints; table, JSON/CSV, plot",
        description="Plan a trajectory through waypoints under the robot's velocity, "
        "acceleration, jerk and torque limits. Prints the duration and the peak "
        "utilisation of each limit per joint, and writes trajectory.json, trajectory.csv "
        "and plan.png into --out.",
        epilog=EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_plan_options(p)
    p.add_argument(
        "--out", default="trajdyn-out", metavar="DIR", help="output folder (default %(default)s)"
    )
    p.add_argument(
        "--dt",
        type=float,
        default=0.01,
        metavar="S",
        help="time step of the points in trajectory.json/.csv (default %(default)s s)",
    )
    p.add_argument("--no-plot", action="store_true", help="do not write plan.png")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def add_plan_options(p: Any) -> None:
    p.add_argument(
        "--robot",
        default="puma560",
        metavar="NAME|PATH.urdf",
        help=f"built-in robot ({', '.join(c.BUILTIN)}) or a URDF file (default puma560; "
        "for tune --trajectory, the robot the plan was made for)",
    )
    p.add_argument(
        "--waypoints",
        metavar="FILE",
        help="JSON, YAML or CSV file of joint positions, one waypoint per row "
        "(default: the built-in set for the robot)",
    )
    p.add_argument(
        "--units",
        choices=("deg", "rad"),
        default=None,
        help="units of the waypoint file (unless the file says so itself)",
    )
    p.add_argument(
        "--method",
        choices=METHODS,
        default="jerk",
        help="jerk: jerk- and torque-limited (ruckig); time-optimal: torque-limited, "
        "fastest along the path (TOPP-RA); optimal: minimum time of the dynamics, "
        "waypoints at evenly spaced nodes (CasADi/IPOPT; slow, minutes, and it may "
        "not converge: then exit 2 with IPOPT's status) (default %(default)s)",
    )
    p.add_argument(
        "--gridpoints",
        type=int,
        default=100,
        metavar="N",
        help="path grid of the time-optimal planner (default %(default)s)",
    )
    p.add_argument(
        "--intervals",
        type=int,
        default=20,
        metavar="N",
        help="shooting intervals of --method optimal (default %(default)s)",
    )
    c.add_limit_options(p)


def make_plan(args: Any, bar: Any = None) -> dict:
    """Robot, waypoints, limits and the planned trajectory of a ``plan``-style command line.

    Returns a dict: ``robot``, ``key``, ``waypoints`` (``_common.Waypoints``),
    ``limits`` and ``sources`` (per kind, SI lists), ``enforced`` (the kinds the
    method enforces), ``traj`` (``planners.Trajectory``), ``report``
    (``planners.check`` against the enforced limits).
    """
    robot = c.load_robot(args.robot)
    key = c.robot_key(robot, args.robot)
    if args.waypoints:
        wp = c.load_waypoints(args.waypoints, robot, args.units)
    else:
        wp = c.default_waypoints(robot, key)
    c.check_waypoints(robot, wp)
    lim, src = c.limits_for(robot, key, args)
    if args.gridpoints < 2:
        raise c.UserError(f"--gridpoints: expected at least 2, got {args.gridpoints}")
    method = args.method
    enforced = {
        "jerk": ("velocity", "acceleration", "jerk", "torque"),
        "time-optimal": ("velocity", "acceleration", "torque"),
        "optimal": ("velocity", "acceleration", "torque"),
    }[method]
    enforced = tuple(k for k in enforced if k in lim)
    if method == "jerk":
        missing = [k for k in ("velocity", "acceleration", "jerk") if k not in lim]
        if missing:
            raise c.UserError(
                f"--method jerk needs {', '.join(missing)} limits; give them with --limits"
            )
    if method == "optimal" and "torque" not in lim:
        raise c.UserError("--method optimal needs torque limits; give them with --limits")
    import planners  # after the inputs are checked: mistakes are reported fast

    limits = planners.Limits(**{k: lim[k] for k in enforced})
    if bar is not None:
        bar.set_postfix_str(f"{method} on {robot.name}")
    try:
        traj = _plan(method, robot, wp, limits, args)
    except planners.InfeasibleError as exc:  # its message counts joints from 1 and names them
        raise c.UserError(f"infeasible ({method}): {exc}") from None
    except RuntimeError as exc:
        from planners.optimal import ConvergenceError

        if not isinstance(exc, ConvergenceError):
            raise
        # IPOPT stopped without an answer: not a bug, and not proof of infeasibility
        raise c.UserError(f"{method} did not converge: {exc}") from None
    if bar is not None:
        bar.update()
        bar.set_postfix_str("checking")
    report = planners.check(robot, traj, limits)
    if bar is not None:
        bar.update()
    return {
        "robot": robot,
        "key": key,
        "waypoints": wp,
        "limits": lim,
        "sources": src,
        "enforced": enforced,
        "traj": traj,
        "report": report,
    }


def _plan(method: str, robot: Any, wp: Any, limits: Any, args: Any) -> Any:
    import planners

    if method == "jerk":
        return planners.jerk_limited(wp.q, limits, robot, gridpoints=args.gridpoints)
    if method == "time-optimal":
        return planners.time_optimal(robot, wp.q, limits, gridpoints=args.gridpoints)
    optimal = getattr(planners, "optimal", None)
    if optimal is None:  # not exported by planners/__init__.py yet
        from planners.optimal import optimal
    if args.intervals < 2:
        raise c.UserError(f"--intervals: expected at least 2, got {args.intervals}")
    return optimal(robot, wp.q[0], wp.q[-1], limits, waypoints=wp.q[1:-1], intervals=args.intervals)


def waypoint_times(traj: Any) -> list[float] | None:
    seg = traj.info.get("segment_durations")
    if seg:
        return [0.0, *np.cumsum(seg).tolist()]
    return None


def table(plan: dict) -> str:
    """The printed table: method, duration, peak utilisation per joint and limit."""
    robot, traj, rep = plan["robot"], plan["traj"], plan["report"]
    wp = plan["waypoints"]
    w = max(12, *(len(x) + 2 for x in robot.joint_names))
    lines = [
        f"robot {robot.name} ({robot.n} joints), {len(wp.q)} waypoints ({wp.source}, {wp.units})",
        f"method {traj.method}, duration {traj.duration:.4f} s"
        + (
            f" (time-optimal along the same path: {traj.info['time_optimal_duration']:.4f} s)"
            if "time_optimal_duration" in traj.info
            else ""
        ),
        "",
        "peak utilisation, peak |value| / limit (- : not limited by this method)",
        f"{'joint':<{w}}" + "".join(f"{k:>14}" for k in c.KINDS),
    ]
    util = rep.utilisation
    for j, name in enumerate(robot.joint_names):
        cells = []
        for k in c.KINDS:
            cells.append(f"{util[k][j]:>13.1%} " if k in util else f"{'-':>13} ")
        lines.append(f"{name:<{w}}" + "".join(cells))
    lines.append(
        f"{'max':<{w}}"
        + "".join(
            f"{float(np.max(util[k])):>13.1%} " if k in util else f"{'-':>13} " for k in c.KINDS
        )
    )
    lines.append("")
    lines.append("limits (symmetric, per joint):")
    units = {"velocity": "rad/s", "acceleration": "rad/s^2", "jerk": "rad/s^3", "torque": "N m"}
    for k in c.KINDS:
        if k in plan["limits"]:
            vals = ", ".join(f"{x:g}" for x in plan["limits"][k])
            off = "" if k in plan["enforced"] else f"; not enforced by {traj.method}"
            lines.append(f"  {k:<13}[{vals}] {units[k]}  ({plan['sources'][k]}{off})")
    lines.append(
        "check: "
        + ("all limits hold" if rep.ok else "VIOLATED: " + "; ".join(map(str, rep.violations)))
    )
    return "\n".join(line.rstrip() for line in lines)


def write(plan: dict, out: str, dt: float) -> dict:
    """trajectory.json and trajectory.csv in ``out``; returns their paths."""
    from trajdyn.cli import trajfile

    robot, traj = plan["robot"], plan["traj"]
    paths = {
        "json": os.path.join(out, "trajectory.json"),
        "csv": os.path.join(out, "trajectory.csv"),
    }
    meta = {
        "robot": robot.name,
        "robot_arg": plan.get("robot_arg", robot.name),
        "joint_units": ["rad" if link.revolute else "m" for link in robot.links],
        "waypoints": plan["waypoints"].q.tolist(),
        "waypoints_source": plan["waypoints"].source,
        "limits": plan["limits"],
        "limit_sources": plan["sources"],
        "enforced": list(plan["enforced"]),
        "utilisation": {k: v.tolist() for k, v in plan["report"].utilisation.items()},
        "check_ok": bool(plan["report"].ok),
    }
    if "time_optimal_duration" in traj.info:
        meta["time_optimal_duration"] = float(traj.info["time_optimal_duration"])
    trajfile.write_json(traj, paths["json"], dt=dt, robot=robot, meta=meta)
    traj.to_csv(paths["csv"], dt=dt, robot=robot)
    return paths


def run(args: Any) -> int:
    if not (math.isfinite(args.dt) and args.dt > 0):
        raise c.UserError(f"--dt: expected a positive time step, got {args.dt}")
    out = c.out_dir(args.out)
    with c.progress(4, "trajdyn plan", args.quiet) as bar:
        plan = make_plan(args, bar)
        plan["robot_arg"] = args.robot
        bar.set_postfix_str("writing")
        paths = write(plan, out, args.dt)
        bar.update()
        if not args.no_plot:
            from trajdyn.cli import plots

            bar.set_postfix_str("plotting")
            paths["png"] = os.path.join(out, "plan.png")
            traj = plan["traj"]
            plots.plan_figure(
                plan["robot"],
                traj,
                {k: plan["limits"][k] for k in plan["enforced"]},
                paths["png"],
                title=f"{plan['robot'].name}: {traj.method}, {traj.duration:.3f} s",
                waypoint_times=waypoint_times(traj),
                jerk_limited="jerk" in plan["enforced"],
            )
        bar.update()
    print(table(plan))
    print("wrote " + ", ".join(paths.values()))
    return 0 if plan["report"].ok else 1
