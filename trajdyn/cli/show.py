"""``trajdyn show``: the 3-D page of a trajectory file written earlier (``trajdyn plan``'s
trajectory.json or any ROS JointTrajectory JSON), optionally opened in a browser."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from trajdyn.cli import _common as c

EXAMPLE = """examples:
  trajdyn show trajdyn-out/trajectory.json
  trajdyn show trajectory.json --robot ur5 --out ur5.html --open
  trajdyn show trajectory.json --robot my_arm.urdf --scene scene.yaml
"""


SHOW_TEXT = """\
write (and --open) the 3-D page of a trajectory file

Write one self-contained HTML page of TRAJECTORY.json: the robot moving (play,
pause, speed, a time slider), the tool path through the waypoints, the scene's
obstacles and the joints' velocity and torque utilisation against time. The robot,
its locked joints, the limits and the waypoints are those trajectory.json records
(trajdyn plan writes them); --robot overrides.
"""


def add_parser(sub: Any) -> None:
    p = c.add_command(sub, "show", SHOW_TEXT, EXAMPLE)
    p.add_argument("trajectory", metavar="TRAJECTORY.json", help="the trajectory file")
    p.add_argument(
        "--robot",
        metavar="NAME|PATH.urdf",
        help="the robot (default: the one the file names)",
    )
    c.add_fix_joint_option(p)
    p.add_argument(
        "--scene", metavar="FILE.yaml", help="obstacles to draw: a MoveIt planning-scene YAML"
    )
    p.add_argument(
        "--base-frame",
        metavar="NAME",
        help="the frame the scene file calls the robot's base (e.g. base_link)",
    )
    p.add_argument(
        "--out",
        metavar="PATH.html",
        help="the page to write (default: motion.html beside TRAJECTORY.json)",
    )
    p.add_argument("--open", action="store_true", help="open the page in the default browser")
    p.set_defaults(func=run)


def _robot(args: Any, extra: dict) -> Any:
    spec = args.robot or extra.get("robot_arg")
    if not spec:
        raise c.UserError(f"{args.trajectory} names no robot; give --robot NAME|PATH.urdf")
    fixed = c.parse_fix_joints(args.fix_joint) if args.fix_joint else None
    if fixed is None and not args.robot:
        given = extra.get("fixed_joints") or {}
        fixed = {k: (None if v is None else float(v)) for k, v in given.items()}
    robot = c.load_robot(spec, "--robot", fixed)
    if extra.get("effort_terms") and not any(
        extra["effort_terms"].get(k) for k in ("viscous", "coulomb")
    ):
        robot = robot.without_friction()  # planned with --no-friction
    return robot


def _scene(path: str | None, base_frame: str | None = None) -> Any:
    if not path:
        return None
    import planners

    try:
        return planners.Scene.from_yaml(path, base_frame=base_frame)
    except (OSError, ValueError) as exc:
        raise c.UserError(f"--scene: {exc}") from None


def run(args: Any) -> int:
    import planners
    from planners.viewer import write_html
    from trajdyn.cli import trajfile

    if not os.path.isfile(args.trajectory):
        raise c.UserError(f"TRAJECTORY.json: no such file: {args.trajectory}")
    traj, extra = trajfile.read_json(args.trajectory)
    robot = _robot(args, extra)
    if robot.n != traj.n:
        raise c.UserError(
            f"--robot: {robot.name} has {robot.n} joints, {args.trajectory} has {traj.n}"
        )
    kinds = {k: v for k, v in (extra.get("limits") or {}).items() if k in ("velocity", "torque")}
    limits = planners.Limits(**kinds) if kinds else None
    wp = extra.get("waypoints")
    waypoints = np.asarray(wp, float) if wp and np.shape(wp)[-1] == robot.n else None
    out = args.out or os.path.join(os.path.dirname(os.path.abspath(args.trajectory)), "motion.html")
    if not os.path.isdir(os.path.dirname(os.path.abspath(out))):
        raise c.UserError(f"--out: folder {os.path.dirname(os.path.abspath(out))} does not exist")
    spec = str(args.robot or extra.get("robot_arg") or "")
    urdf = spec if spec.lower().endswith(".urdf") and os.path.isfile(spec) else None
    try:
        path = write_html(
            out,
            traj,
            robot,
            scene=_scene(args.scene, args.base_frame),
            limits=limits,
            waypoints=waypoints,
            urdf=urdf,
        )
    except ValueError as exc:
        raise c.UserError(str(exc)) from None
    print(f"wrote {path} ({path.stat().st_size / 1e6:.2f} MB)")
    if args.open:
        import webbrowser

        if not webbrowser.open(path.resolve().as_uri()):
            print("no browser to open it here; open the file in one")
    return 0
