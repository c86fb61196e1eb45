"""``trajdyn plan --poses``: tool poses, read from a file or built in, planned along a
``planners.CartesianPath`` by ``planners.time_optimal`` under the tool limits.

A pose file (docs/formats.md) holds one tool pose a row: the position (m) and
the orientation as a quaternion (x, y, z, w, ROS order) or roll-pitch-yaw
(``R = Rz(yaw) Ry(pitch) Rx(roll)``, URDF's convention, in ``units``), and per row
the segment that reaches it (``line``, ``arc`` with its ``via`` point, ``joint``)
and an optional blend radius (m) rounding the corner at that pose. The first row
is the start pose (IK from the ``start`` configuration, or the robot's first
built-in waypoint). ``--poses rectangle`` is the built-in set: a 0.2 m x 0.12 m
rectangle with corners rounded at 0.03 m in the horizontal plane through the
start pose, driven at a constant tool speed (0.1 m/s unless ``--tool-speed``).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from planners.cartesian import pose_rows as pr
from planners.cartesian.pose_rows import PoseRow, matrix_quat
from trajdyn.cli import _common as c

RECTANGLE = "rectangle"
RECTANGLE_SIZE = (0.2, 0.12)  # m, along world x and y
RECTANGLE_BLEND = 0.03  # m
RECTANGLE_SPEED = 0.1  # m/s
# where the Puma 560 starts its rectangle (deg): the elbow bent well away from
# straight, so the whole rectangle is within reach and clear of singular poses
PUMA_RECTANGLE_START_DEG = (0.0, 45.0, -150.0, 0.0, -45.0, 0.0)


@dataclass(frozen=True)
class Poses:
    """The rows, their ``units`` (of roll-pitch-yaw and ``start``), ``source`` (the file
    or "built-in rectangle"), ``start`` (n,) rad/m or None, ``speed`` (the built-in
    set's constant tool speed, m/s, or None)."""

    rows: list[PoseRow]
    units: str
    source: str
    start: np.ndarray | None = None
    speed: float | None = None


CSV_POSITION = ("x", "y", "z")
CSV_QUAT = ("qx", "qy", "qz", "qw")
CSV_RPY = ("roll", "pitch", "yaw")
CSV_OPTIONAL = ("kind", "blend", "via_x", "via_y", "via_z")


def _csv_entries(text: str, path: str) -> tuple[list[dict], list[str], str | None]:
    header, entries, wheres = None, [], []
    table, units = c.csv_rows(text, path)
    for lineno, cells in table:
        where = f"--poses {path} line {lineno}"
        if header is None:
            header = [x.lower() for x in cells]
            allowed = set(CSV_POSITION + CSV_QUAT + CSV_RPY + CSV_OPTIONAL)
            bad = [x for x in header if x not in allowed]
            if bad or not set(CSV_POSITION) <= set(header):
                raise c.UserError(
                    f"{where}: expected a header row x,y,z then qx,qy,qz,qw or roll,pitch,yaw "
                    f"(optional {','.join(CSV_OPTIONAL)}), got {','.join(cells)}"
                )
            continue
        if len(cells) != len(header):
            raise c.UserError(f"{where}: expected {len(header)} columns, got {len(cells)}")
        cell = dict(zip(header, cells, strict=True))

        def num(name: str, cell: dict = cell, where: str = where) -> float:
            try:
                return float(cell[name])
            except ValueError:
                raise c.UserError(f"{where}: {name}: {cell[name]!r} is not a number") from None

        entry: dict = {"position": [num(x) for x in CSV_POSITION]}
        if all(x in cell and cell[x] for x in CSV_QUAT):
            entry["quaternion"] = [num(x) for x in CSV_QUAT]
        if all(x in cell and cell[x] for x in CSV_RPY):
            entry["rpy"] = [num(x) for x in CSV_RPY]
        if cell.get("kind"):
            entry["kind"] = cell["kind"].lower()
        if cell.get("blend"):
            entry["blend"] = num("blend")
        if any(cell.get(x) for x in ("via_x", "via_y", "via_z")):
            entry["via"] = [num(x) for x in ("via_x", "via_y", "via_z")]
        entries.append(entry)
        wheres.append(where)
    return entries, wheres, units


def load_poses(path: str, units_flag: str | None) -> Poses:
    """Pose rows from a YAML, JSON or CSV file (``--poses``); see docs/formats.md."""
    if not os.path.isfile(path):
        raise c.UserError(f"--poses: no such file: {path} (or --poses {RECTANGLE}, built in)")
    ext = os.path.splitext(path)[1].lower()
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    start = None
    if ext == ".csv":
        entries, wheres, units = _csv_entries(text, path)
    elif ext in (".json", ".yaml", ".yml"):
        try:
            if ext == ".json":
                doc = json.loads(text)
            else:
                import yaml

                doc = yaml.safe_load(text)
        except Exception as exc:  # json.JSONDecodeError, yaml.YAMLError
            raise c.UserError(
                f"--poses {path}: malformed file: {str(exc).splitlines()[0]}"
            ) from None
        if not isinstance(doc, dict) or not isinstance(doc.get("poses"), list):
            raise c.UserError(f"--poses {path}: expected a 'poses' entry (a list of rows)")
        extra = sorted(set(doc) - {"poses", "units", "start"})
        if extra:
            raise c.UserError(
                f"--poses {path}: unknown key(s) {extra}; expected poses, units, start"
            )
        units = c._units(doc["units"], f"--poses {path}") if "units" in doc else None
        entries = doc["poses"]
        wheres = [f"--poses {path} pose {k + 1}" for k in range(len(entries))]
        start = doc.get("start")
    else:
        raise c.UserError(f"--poses {path}: unknown format {ext!r}; expected .yaml, .json or .csv")
    if units is not None and units_flag is not None and units != units_flag:
        raise c.UserError(f"--poses {path}: the file says units {units}, --units says {units_flag}")
    units = units or units_flag
    if len(entries) < 2:
        raise c.UserError(f"--poses {path}: expected a start pose and at least one more row")
    try:
        rows = pr.parse_rows(entries, units, lambda k: wheres[k])
    except ValueError as exc:
        raise c.UserError(f"{exc} (units: 'units: deg' in the file or --units)"
                          if "say the units" in str(exc) else str(exc)) from None  # fmt: skip
    if start is not None:
        if units is None:
            raise c.UserError(f"--poses {path}: say the units of 'start': 'units: deg' or rad")
        try:
            count = len(start) if isinstance(start, list) else -1
            start = np.array(pr.numbers(start, count, f"--poses {path}: start"))
        except ValueError as exc:
            raise c.UserError(str(exc)) from None
    return Poses(rows, units or "rad", path, start)


def rectangle(T0: np.ndarray, start: np.ndarray | None = None) -> Poses:
    """The built-in set: a rectangle with rounded corners in the horizontal plane through
    ``T0`` (4, 4), starting and ending at ``T0`` in the middle of one long side."""
    w, h = RECTANGLE_SIZE

    def at(dx: float, dy: float) -> np.ndarray:
        T = np.array(T0, dtype=float)
        T[:3, 3] += (dx, dy, 0.0)
        return T

    corners = [at(w / 2, 0), at(w / 2, h), at(-w / 2, h), at(-w / 2, 0)]
    rows = [PoseRow("start", at(0, 0), None, None, "pose 1")]
    rows += [
        PoseRow("line", T, None, RECTANGLE_BLEND, f"pose {k + 2}") for k, T in enumerate(corners)
    ]
    rows.append(PoseRow("line", at(0, 0), None, None, "pose 6"))
    return Poses(rows, "rad", f"built-in {RECTANGLE}", start, RECTANGLE_SPEED)


def tool_offset(args: Any, robot: Any, fixed: Any) -> np.ndarray | None:
    """``--tool LINK``: the link's pose in the robot's last frame (a URDF robot, through
    Pinocchio, as ``trajdyn.urdf`` resolves a tool link), or None without it."""
    name = getattr(args, "tool", None)
    if not name:
        return None
    spec = str(args.robot)
    if not spec.lower().endswith(".urdf"):
        raise c.UserError(
            f"--tool {name}: a tool link needs a URDF robot (--robot FILE.urdf); the built-in "
            f"{robot.name} has no links to name"
        )
    from trajdyn import Robot

    kw = {"fixed_joints": fixed} if fixed else {}
    try:
        with_tool = Robot.from_urdf(spec, tool=name, **kw)
    except ValueError as exc:
        raise c.UserError(f"--tool {name}: {exc}") from None
    return np.linalg.solve(np.asarray(robot.tool, dtype=float), np.asarray(with_tool.tool))


def _start(robot: Any, key: str, poses: Poses, tool: np.ndarray | None) -> np.ndarray:
    """The start configuration: IK of the first pose from ``start`` (or the robot's first
    built-in waypoint), on that configuration's branch."""
    seed = poses.start
    if seed is None:
        seed = c.default_waypoints(robot, key).q[0]
    else:
        if seed.shape != (robot.n,):
            raise c.UserError(f"--poses {poses.source}: start: expected {robot.n} joint positions")
        if poses.units == "deg":
            rev = np.array([link.revolute for link in robot.links])
            seed = np.where(rev, np.deg2rad(seed), seed)
    try:
        return pr.start_configuration(robot, poses.rows[0], seed, tool)
    except ValueError as exc:
        raise c.UserError(str(exc)) from None


def tool_limits(args: Any, poses: Poses) -> tuple[dict, float | None]:
    """(``Limits`` keywords of ``--tool-speed`` / ``--tool-acceleration``, the constant tool
    speed asked for or None)."""
    kw: dict = {}
    for flag, attr, unit in (
        ("--tool-speed", "tool_speed", "m/s"),
        ("--tool-acceleration", "tool_acceleration", "m/s^2"),
    ):
        v = getattr(args, attr, None)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise c.UserError(f"{flag}: expected a positive {unit}, got {v}")
    if args.tool_speed is not None:
        kw["tool_velocity"] = float(args.tool_speed)
    elif poses.speed is not None:
        kw["tool_velocity"] = poses.speed
    if args.tool_acceleration is not None:
        kw["tool_acceleration"] = float(args.tool_acceleration)
    speed = kw.get("tool_velocity")
    return kw, speed


def make_pose_plan(args: Any, robot: Any, key: str, fixed: Any, lim: dict, src: dict) -> dict:
    """``plan --poses``: the path, the limits and the time-optimal trajectory along it.

    Returns the ``plan.make_plan`` dict with ``poses`` (``Poses``), ``path``
    (``planners.CartesianPath``), ``tool`` (the offset or None), ``tool_limits``
    (the tool ``Limits`` keywords) and ``tool_speed`` (what was asked and the planner's
    report of where it is not held, or None).
    """
    if args.method != "time-optimal":
        raise c.UserError(
            f"--poses: --method {args.method} does not plan tool poses; --method time-optimal does"
        )
    for flag in ("scene", "waypoints"):
        if getattr(args, flag, None):
            raise c.UserError(f"--poses: --{flag} is not taken with tool poses")
    tool = tool_offset(args, robot, fixed)
    if args.poses == RECTANGLE:
        import trajdyn as td

        seed = (
            np.deg2rad(PUMA_RECTANGLE_START_DEG)
            if key == "puma560"
            else c.default_waypoints(robot, key).q[0]
        )
        T_start = td.fkine(robot, seed) @ (np.eye(4) if tool is None else tool)
        poses = rectangle(T_start, seed)
    else:
        poses = load_poses(args.poses, args.units)
    import planners

    kw, speed = tool_limits(args, poses)
    q0 = _start(robot, key, poses, tool)
    try:
        segs = pr.segments(robot, poses.rows, q0, tool)
        path = planners.CartesianPath(robot, q0, segs, tool=tool)
    except ValueError as exc:  # CartesianPathError: the segment, the arc length, the pose
        prefix = f"--poses {poses.source} "
        msg = pr.rename_segments(str(exc), poses.rows, prefix)
        raise c.UserError(
            msg if msg.startswith("--poses") else prefix.rstrip() + ": " + msg
        ) from None
    enforced = tuple(k for k in ("velocity", "acceleration", "torque") if k in lim)
    limits = planners.Limits(**{k: lim[k] for k in enforced}, **kw)
    try:
        traj = planners.time_optimal(
            robot, path, limits, gridpoints=args.gridpoints, tool_speed=speed
        )
    except planners.InfeasibleError as exc:
        raise c.UserError(f"infeasible (time-optimal): {exc}") from None
    except ValueError as exc:
        raise c.UserError(f"time-optimal: {exc}") from None
    report = planners.check(robot, traj, limits, path=path)
    wp_q = np.array([path(s) for s in _row_s(path, poses)])
    waypoints = c.Waypoints(wp_q, poses.units, poses.source, None)
    return {
        "scene": None,
        "robot": robot,
        "fixed": fixed,
        "key": key,
        "waypoints": waypoints,
        "limits": lim,
        "sources": src,
        "enforced": enforced,
        "traj": traj,
        "report": report,
        "poses": poses,
        "path": path,
        "tool": tool,
        "tool_limits": kw,
        "tool_speed": traj.info.get("tool_speed"),
    }


def _row_s(path: Any, poses: Poses) -> list[float]:
    """The path positions of the rows' poses: the start, then each segment's end (a
    blended corner's pose is cut off: the nearest point of its blend)."""
    labels = getattr(path, "_labels", None) or []
    ss = path.ss_waypoints
    out = [float(ss[0])]
    for k in range(len(poses.rows) - 1):
        ends = [j for j, lab in enumerate(labels) if lab.startswith(f"segments[{k}]")]
        j = ends[-1] if ends else k
        if labels[j].endswith("(its blend)"):  # the middle of the blend
            out.append(float(0.5 * (ss[j] + ss[j + 1])))
        else:
            out.append(float(ss[j + 1]))
    return out


def table_lines(plan: dict) -> list[str]:
    """The tool's lines of the table: utilisation of the tool limits, the deviation, and
    where the constant speed asked for is not held."""
    rep = plan["report"]
    util = rep.utilisation
    lines = ["", "tool (one frame; peak |value| / limit):"]
    units = {"tool_velocity": "m/s", "tool_acceleration": "m/s^2"}
    for k, unit in units.items():
        if k in util:
            lim = plan["tool_limits"][k]
            lines.append(f"  {k:<18}{float(util[k][0]):>8.1%}   limit {lim:g} {unit}")
        else:
            lines.append(f"  {k:<18}{'-':>8}   not limited")
    dev = rep.extra.get("deviation")
    if dev is not None:
        lines.append(f"  path deviation    {float(dev[0]):.3g} m, {float(dev[1]):.3g} rad")
    ts = plan.get("tool_speed")
    if ts:
        lines.append(
            f"  constant tool speed {ts['commanded']:g} m/s: held over {ts['held']:.1%} of the path"
        )
        for b in ts["below"]:
            a0, a1 = b["arc_length"]
            lines.append(
                f"    below it from s = {b['s'][0]:.4g} to {b['s'][1]:.4g} (arc length "
                f"{a0:.4g}-{a1:.4g}): {b['limit']} (down to {b['speed']:.3g} m/s)"
            )
    return lines


def tool_samples(plan: dict, t: np.ndarray) -> np.ndarray:
    """The tool poses at times ``t`` (N,): (N, 7) position (m) and quaternion (x, y, z, w)."""
    import trajdyn as td

    q = plan["traj"].sample(t).q
    T = td.fkine(plan["path"].robot, q)
    return np.array([[*Ti[:3, 3], *matrix_quat(Ti[:3, :3])] for Ti in T])


def add_json(plan: dict, json_path: str) -> None:
    """The tool's poses in trajectory.json: under ``trajdyn.tool`` the frame (4, 4, in
    the robot's last frame), the rows' poses (K, 7) and one pose a point (N, 7)."""
    with open(json_path, encoding="utf-8") as fh:
        doc = json.load(fh)
    t = np.array([p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"]
                  for p in doc["points"]])  # fmt: skip
    tool = plan["tool"]
    doc["trajdyn"]["tool"] = {
        "frame": (np.eye(4) if tool is None else tool).tolist(),
        "waypoint_poses": [[*r.T[:3, 3], *matrix_quat(r.T[:3, :3])] for r in plan["poses"].rows],
        "waypoint_kinds": [r.kind for r in plan["poses"].rows],
        "poses": tool_samples(plan, t).tolist(),
        "limits": plan["tool_limits"],
        "tool_speed": plan.get("tool_speed"),
        "deviation": list(map(float, plan["report"].extra.get("deviation", ()))),
    }
    with open(json_path, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1)
        fh.write("\n")


def figure_data(plan: dict, samples: int = 1500) -> dict:
    """What ``plots.plan_figure`` draws of the tool: times, speed (m/s), its limit, the
    path's points (N, 3) and the rows' positions (K, 3)."""
    import trajdyn as td

    traj = plan["traj"]
    t = np.linspace(0.0, traj.duration, samples)
    smp = traj.sample(t)
    kin = plan["path"].robot
    J = td.jacobian(kin, smp.q)
    speed = np.linalg.norm(np.einsum("kij,kj->ki", J[:, :3], smp.qd), axis=1)
    pts = td.fkine(kin, smp.q)[:, :3, 3]
    return {
        "t": t,
        "speed": speed,
        "limit": plan["tool_limits"].get("tool_velocity"),
        "points": pts,
        "poses": np.array([r.T[:3, 3] for r in plan["poses"].rows]),
    }
