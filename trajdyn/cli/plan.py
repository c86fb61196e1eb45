"""``trajdyn plan``: a torque- and jerk-limited trajectory through waypoints, its
utilisation table, the trajectory as JSON and CSV (ROS JointTrajectory layout), a plot
and the 3-D page."""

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
  trajdyn plan --poses rectangle                # the tool on a rounded rectangle at 0.1 m/s
  trajdyn plan --robot my_arm.urdf --poses seam.yaml --tool tcp_link --tool-speed 0.2
"""


PLAN_TEXT = """\
plan a limited trajectory through waypoints; table, JSON/CSV, plot

Plan a trajectory through waypoints under the robot's velocity, acceleration, jerk
and torque limits. Prints the duration and the peak utilisation of each limit per
joint, and writes trajectory.json, trajectory.csv, plan.png and motion.html (the
motion in 3-D, for a browser) into --out. With --poses, the tool follows lines, arcs
and blended corners through tool poses (time-optimal, under the tool limits too).
"""


def add_parser(sub: Any) -> None:
    p = c.add_command(sub, "plan", PLAN_TEXT, EXAMPLE)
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
    p.add_argument(
        "--no-friction",
        action="store_true",
        help="plan and report without the robot's damping and Coulomb friction (the efforts "
        "and torque limits are then the rigid-body torque and motor inertia only)",
    )
    add_pose_options(p)
    p.add_argument("--no-plot", action="store_true", help="do not write plan.png")
    p.add_argument("--no-html", action="store_true", help="do not write motion.html (the 3-D page)")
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
    c.add_fix_joint_option(p)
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
        help="units of the waypoint file, or of a pose file's roll-pitch-yaw and start "
        "(unless the file says so itself)",
    )
    p.add_argument(
        "--method",
        choices=METHODS,
        default=None,
        help="jerk (the default; time-optimal with --poses): jerk- and torque-limited "
        "(ruckig); time-optimal: fastest along the "
        "path (TOPP-RA; with a jerk limit, jerk-limited third-order TOPP); optimal: "
        "minimum time of the dynamics through the waypoints, each segment its own duration, "
        "jerk-limited when a jerk limit is given (CasADi/IPOPT, seconds; if IPOPT gives no "
        "verdict: exit 2 with its status)",
    )
    p.add_argument(
        "--gridpoints",
        type=_gridpoints,
        default="auto",
        metavar="N|auto",
        help="path grid of the time-optimal planner: a count, or auto (as dense as the "
        "duration needs, within about 0.1 %% of the converged one) (default %(default)s)",
    )
    p.add_argument(
        "--intervals",
        type=int,
        default=50,
        metavar="N",
        help="intervals of --method optimal, spread over the segments (default %(default)s)",
    )
    p.add_argument(
        "--scene",
        metavar="FILE.yaml",
        help="obstacles (a MoveIt planning-scene YAML): plan around them with the clearance "
        "proven between samples (every --method)",
    )
    p.add_argument(
        "--clearance",
        type=float,
        default=0.005,
        metavar="M",
        help="distance the robot keeps from the scene's obstacles, m (default %(default)s)",
    )
    p.add_argument(
        "--base-frame",
        metavar="NAME",
        help="the frame the scene file calls the robot's base (e.g. base_link)",
    )
    c.add_limit_options(p)


def add_pose_options(p: Any) -> None:
    g = p.add_argument_group("tool poses")
    g.add_argument(
        "--poses",
        metavar="FILE|rectangle",
        help="plan the tool along poses instead of joint waypoints: a YAML, JSON or CSV file "
        "of tool poses, one a row (position m, quaternion or roll-pitch-yaw; per row line, "
        "arc or joint and an optional blend radius; see docs/formats.md), or 'rectangle' "
        "(built in: a rectangle with rounded corners at a constant tool speed)",
    )
    g.add_argument(
        "--tool",
        metavar="LINK",
        help="the tool frame of --poses: a link of the URDF robot (default its last link)",
    )
    g.add_argument(
        "--tool-speed",
        type=float,
        metavar="M/S",
        help="the tool's speed limit, and the constant speed asked for along --poses "
        "(the output says where it cannot be held)",
    )
    g.add_argument(
        "--tool-acceleration", type=float, metavar="M/S^2", help="the tool's acceleration limit"
    )


def make_plan(args: Any, bar: Any = None) -> dict:
    """Robot, waypoints, limits and the planned trajectory of a ``plan``-style command line.

    Returns a dict: ``robot``, ``key``, ``waypoints`` (``_common.Waypoints``),
    ``limits`` and ``sources`` (per kind, SI lists), ``enforced`` (the kinds the
    method enforces), ``traj`` (``planners.Trajectory``), ``report``
    (``planners.check`` against the enforced limits).
    """
    fixed = c.parse_fix_joints(getattr(args, "fix_joint", None))
    robot = c.load_robot(args.robot, fixed=fixed)
    if getattr(args, "no_friction", False):
        robot = robot.without_friction()
    key = c.robot_key(robot, args.robot)
    if not key:  # a URDF: say so when a gripper's joint is planned as an arm joint
        from trajdyn import urdf

        free = [j for j in urdf.gripper_joints(args.robot) if j in robot.joint_names]
        if free:
            c.note(
                f"note: {', '.join(free)} look(s) like a gripper's joint(s), planned as arm "
                f"joints here; {c.fix_joint_flags(free)} plans the arm alone"
            )
    poses = getattr(args, "poses", None)
    if args.method is None:
        args.method = "time-optimal" if poses else "jerk"
    if poses is None:
        for flag in ("tool", "tool_speed", "tool_acceleration"):
            if getattr(args, flag, None) is not None:
                raise c.UserError(f"--{flag.replace('_', '-')}: tool options go with --poses")
    else:
        from trajdyn.cli import poses as pose_cli

        lim, src = c.limits_for(robot, key, args)
        if bar is not None:
            bar.set_postfix_str(f"time-optimal along tool poses on {robot.name}")
        plan = pose_cli.make_pose_plan(args, robot, key, fixed, lim, src)
        if bar is not None:
            bar.update(2)
        return plan
    if args.waypoints:
        wp = c.load_waypoints(args.waypoints, robot, args.units)
    else:
        wp = c.default_waypoints(robot, key)
    c.check_waypoints(robot, wp)
    lim, src = c.limits_for(robot, key, args)
    if args.gridpoints != "auto" and args.gridpoints < 2:
        raise c.UserError(f"--gridpoints: expected at least 2, got {args.gridpoints}")
    method = args.method
    enforced = {
        "jerk": ("velocity", "acceleration", "jerk", "torque"),
        # with a jerk limit, third order (planners.topp.third_order) along the path
        "time-optimal": ("velocity", "acceleration", "jerk", "torque"),
        "optimal": ("velocity", "acceleration", "jerk", "torque"),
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

    scene = _scene(args, robot, fixed)

    limits = planners.Limits(**{k: lim[k] for k in enforced})
    if bar is not None:
        bar.set_postfix_str(f"{method} on {robot.name}")
    try:
        traj = _plan(method, robot, wp, limits, args, scene)
    except planners.InfeasibleError as exc:  # its message counts joints from 1 and names them
        raise c.UserError(f"infeasible ({method}): {exc}") from None
    except ValueError as exc:  # input the planner refuses (a waypoint in collision, say)
        raise c.UserError(f"{method}: {exc}") from None
    except RuntimeError as exc:
        from planners import ConvergenceError

        if not isinstance(exc, ConvergenceError):
            raise
        # IPOPT stopped without an answer: not a bug, and not proof of infeasibility
        raise c.UserError(f"{method} did not converge: {exc}") from None
    if bar is not None:
        bar.update()
        bar.set_postfix_str("checking")
    report = planners.check(robot, traj, limits, **(scene or {}))
    if bar is not None:
        bar.update()
    return {
        "scene": scene,
        "robot": robot,
        "fixed": fixed,
        "key": key,
        "waypoints": wp,
        "limits": lim,
        "sources": src,
        "enforced": enforced,
        "traj": traj,
        "report": report,
    }


def _scene(args: Any, robot: Any, fixed: Any) -> dict | None:
    """``--scene``: the planners' keywords (scene, clearance, the robot's geometry: a URDF
    robot's collision elements, capsules along a built-in model's links)."""
    path = getattr(args, "scene", None)
    if not path:
        return None
    import planners
    from trajdyn import geometry

    clearance = float(args.clearance)
    if not (math.isfinite(clearance) and clearance >= 0):
        raise c.UserError(f"--clearance: expected a distance >= 0 m, got {args.clearance}")
    try:
        scene = planners.Scene.from_yaml(path, base_frame=getattr(args, "base_frame", None))
        urdf = str(args.robot)
        geo = (
            geometry.from_urdf(urdf, robot, fixed_joints=fixed or None)
            if urdf.lower().endswith(".urdf")
            else None
        )
    except (OSError, ValueError) as exc:
        raise c.UserError(f"--scene: {exc}") from None
    return {"scene": scene, "clearance": clearance, "geometry": geo}


def _plan(method: str, robot: Any, wp: Any, limits: Any, args: Any, scene: Any = None) -> Any:
    import planners

    if method == "jerk":
        return planners.jerk_limited(
            robot, wp.q, limits, gridpoints=args.gridpoints, **(scene or {})
        )
    if method == "time-optimal":
        # the jerk limits given are meant to hold: third order along the path
        order = 3 if limits.jerk is not None else 2
        return planners.time_optimal(
            robot, wp.q, limits, order=order, gridpoints=args.gridpoints, **(scene or {})
        )
    if args.intervals < 2:
        raise c.UserError(f"--intervals: expected at least 2, got {args.intervals}")
    return planners.optimal(robot, wp.q, limits, intervals=args.intervals, **(scene or {}))


def waypoint_times(traj: Any, waypoints: np.ndarray | None = None) -> list[float] | None:
    """When the trajectory passes its waypoints (s), or None if that is not known.

    Jerk-limited plans keep their segment durations. Other plans: each waypoint
    (K, n) is matched, in order, to the nearest of the trajectory's breakpoints
    (a time-optimal trajectory has one at every path gridpoint and the
    waypoints are gridpoints), else of dense samples.
    """
    seg = traj.info.get("segment_durations")
    if seg:
        return [0.0, *np.cumsum(seg).tolist()]
    if waypoints is None:
        return None
    W = np.asarray(waypoints, dtype=float)
    t = np.asarray(traj.pp.x, dtype=float)
    if t.size < 4 * len(W):
        t = np.linspace(0.0, traj.duration, 50 * len(W) + 1)
    q = traj.sample(t).q
    out, start = [], 0
    for w in W:
        d = np.linalg.norm(q[start:] - w, axis=1)
        k = start + int(np.argmin(d))
        out.append(float(t[k]))
        start = k
    return out


def drive_terms(robot: Any) -> dict:
    """Which terms the efforts of ``robot`` include (``trajdyn.rne`` adds the drive
    terms to the rigid-body torque): ``{"rigid_body", "motor_inertia", "viscous",
    "coulomb"}``, each true or false."""
    links = robot.links
    return {
        "rigid_body": True,
        "motor_inertia": any(x.G * x.G * x.Jm != 0 for x in links),
        "viscous": any(x.B != 0 for x in links),
        "coulomb": any(x.Tc != (0.0, 0.0) for x in links),
    }


def drive_terms_text(robot: Any) -> list[str]:
    """The terms of ``drive_terms`` in words: the table's torque lines."""
    words = {
        "rigid_body": "rigid body",
        "motor_inertia": "motor inertia",
        "viscous": "viscous damping",
        "coulomb": "Coulomb friction",
    }
    terms = drive_terms(robot)
    lines = ["torque = " + " + ".join(words[k] for k, v in terms.items() if v)]
    if terms["viscous"] or terms["coulomb"]:
        lines.append(
            "  (efforts and torque limits; --no-friction plans without damping and friction)"
        )
    else:
        lines[0] += " (efforts and torque limits)"
    return lines


def _order_note(traj: Any) -> str:
    if traj.info.get("order") != 3:
        return ""
    if traj.method != "time_optimal":
        return " (jerk-limited)"
    second = traj.info["second_order_duration"]
    return f" (jerk-limited, third order; without the jerk limit {second:.4f} s)"


def returned_instead(traj: Any) -> dict | None:
    """Why ``--method optimal`` returned another method's plan (its warm start), or None.

    ``{"returned": method, "reason": ..., "optimised_duration": s or None,
    "warm_start_duration": s}`` from ``traj.info["optimal"]``, which the planner
    fills when it hands back its warm start (the optimised motion was not
    shorter after verification, or could not be verified).
    """
    why = traj.info.get("optimal")
    if traj.method == "optimal" or not isinstance(why, dict):
        return None
    d = why.get("duration")
    return {
        "returned": traj.method,
        "reason": str(why.get("reason", "")),
        "optimised_duration": None if d is None else float(d),
        "warm_start_duration": float(traj.duration),
    }


def _returned_line(traj: Any) -> list[str]:
    r = returned_instead(traj)
    if r is None:
        return []
    opt = r["optimised_duration"]
    shown = "no optimised motion" if opt is None else f"the optimised motion {opt:.4f} s"
    warm = r["warm_start_duration"]
    return [
        f"  (--method optimal returned its warm start, {r['returned']} {warm:.4f} s, over "
        f"{shown}: {r['reason']})"
    ]


def table(plan: dict) -> str:
    """The printed table: method, duration, peak utilisation per joint and limit."""
    robot, traj, rep = plan["robot"], plan["traj"], plan["report"]
    wp = plan["waypoints"]
    w = max(12, *(len(x) + 2 for x in robot.joint_names))
    lines = [
        f"robot {robot.name} ({robot.n} joints), {len(wp.q)} "
        + ("tool poses" if "poses" in plan else "waypoints")
        + f" ({wp.source}, {wp.units})",
        f"method {traj.method}{_order_note(traj)}, duration {traj.duration:.4f} s",
        *_returned_line(traj),
        *(
            [
                "  (time-optimal without a jerk limit along a spline through the same waypoints: "
                f"{traj.info['time_optimal_duration']:.4f} s;",
                "   the jerk-limited motion does not follow that spline between the waypoints)",
            ]
            if "time_optimal_duration" in traj.info
            else []
        ),
        *drive_terms_text(robot),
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
    if "poses" in plan:
        from trajdyn.cli import poses as pose_cli

        lines += pose_cli.table_lines(plan)
    if rep.clearance is not None:
        lines.append(str(rep.clearance))
    held = "all limits hold" if not rep.violations else "VIOLATED: "
    lines.append("check: " + held + "; ".join(map(str, rep.violations)))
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
        "fixed_joints": plan.get("fixed") or {},
        "effort_terms": drive_terms(robot),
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
    if returned_instead(traj) is not None:
        meta["optimal"] = returned_instead(traj)
    trajfile.write_json(traj, paths["json"], dt=dt, robot=robot, meta=meta)
    traj.to_csv(paths["csv"], dt=dt, robot=robot)
    if "poses" in plan:
        from trajdyn.cli import poses as pose_cli

        pose_cli.add_json(plan, paths["json"])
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
                waypoint_times=waypoint_times(traj, plan["waypoints"].q),
                jerk_limited="jerk" in plan["enforced"],
                tool=_tool_figure(plan),
            )
        if not args.no_html:
            paths["html"] = write_page(plan, os.path.join(out, "motion.html"))
        bar.update()
    print(table(plan))
    print("wrote " + ", ".join(paths.values()))
    if "html" in paths:
        print(f"motion.html: {os.path.getsize(paths['html']) / 1e6:.2f} MB, open it in a browser")
    return 0 if plan["report"].ok else 1


def _tool_figure(plan: dict) -> dict | None:
    if "poses" not in plan:
        return None
    from trajdyn.cli import poses as pose_cli

    return pose_cli.figure_data(plan)


def write_page(plan: dict, path: str) -> str:
    """The plan's 3-D page (``planners.viewer.write_html``): the arm (a URDF robot
    with its visual meshes), the tool path through the waypoints, and the velocity
    and torque utilisation of the table."""
    import planners
    from planners.viewer import write_html

    kinds = {k: v for k, v in plan["limits"].items() if k in ("velocity", "torque")}
    arg = str(plan.get("robot_arg") or "")
    return str(
        write_html(
            path,
            plan["traj"],
            plan["robot"],
            limits=planners.Limits(**kinds),
            waypoints=plan["waypoints"].q,
            scene=(plan.get("scene") or {}).get("scene"),
            urdf=arg if arg.lower().endswith(".urdf") and os.path.isfile(arg) else None,
        )
    )


def _gridpoints(text: str) -> int | str:
    """``--gridpoints``: a count or ``auto``."""
    if text == "auto":
        return text
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a count or 'auto', got {text!r}") from None
