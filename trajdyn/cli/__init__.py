"""The ``trajdyn`` command: ``plan``, ``show``, ``tune``, ``bench``, ``sweep``, ``examples``,
``robots``.

The application edge: the one module that uses ``trajdyn``, ``planners`` and
``controllers`` together; nothing imports it. Each subcommand imports its heavy
dependencies (planners, controllers, matplotlib, the benchmarks) when it runs.

Exit codes: 0 success; 1 the job ran but its check failed (a limit exceeded,
an example off the book); 2 a mistake in the command line or its input (one
line on stderr, no traceback). Anything else is an internal error and keeps
its traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from trajdyn.cli import _common, bench, plan, show, tune

EPILOG = """start here:
  trajdyn plan               plan the Puma 560 through built-in waypoints, write trajdyn-out/
  trajdyn show FILE.json     the 3-D page of a trajectory file (motion.html), --open to view
  trajdyn tune               tune gains on that plan over plant variations
  trajdyn bench --quick      the benchmark suite, small sizes (a minute or two)
  trajdyn sweep plan FILE    many planning cases on Dask, results as JSON lines
  trajdyn robots             the built-in robots
  trajdyn <command> --help   the options of a command, with examples
"""


ROBOTS_TEXT = """\
the built-in robot models, or what a URDF file loads as

Without an argument: one line per built-in robot. With a name or a .urdf path: its
joints, limits, masses, damping and friction, the joints that look like a gripper's
(with the --fix-joint flags that lock them) and the limits `trajdyn plan` would use.
"""


EXAMPLES_TEXT = """\
the textbook's worked examples, trajdyn's numbers beside the book's

The textbook's worked examples (Puma 560 forward dynamics, planar 3R inverse
dynamics and kinematics): the book's values, trajdyn's, and the error. Exit code 1
if any is outside its tolerance.
"""


SWEEP_TEXT = """\
plan or tune over many cases on Dask (a local cluster, or --scheduler)

Run a planning or a tuning job over every case of CASES_FILE on Dask: a local
cluster on 127.0.0.1 by default (tiny sweeps run in this process), or an existing
scheduler with --scheduler. Results go to a JSON lines file, one line per case (id,
status ok|infeasible|error, result or error); a rerun skips the cases already done
there. A malformed or failing case is recorded and the others run.
"""

ROBOTS_EXAMPLE = """\
examples:
  trajdyn robots
  trajdyn robots puma560
  trajdyn robots my_arm.urdf
  trajdyn robots panda.urdf --fix-joint panda_finger_joint1 --fix-joint panda_finger_joint2"""

SWEEP_EXAMPLE = """\
examples:
  trajdyn sweep plan examples/sweeps/plan_planar2r.jsonl
  trajdyn sweep tune examples/sweeps/tune_puma.yaml --workers 2
  trajdyn sweep plan cases.jsonl --scheduler tcp://127.0.0.1:8786"""


def _robots_parser(sub: Any) -> None:
    p = _common.add_command(sub, "robots", ROBOTS_TEXT, ROBOTS_EXAMPLE)
    p.add_argument("robot", nargs="?", metavar="NAME|PATH.urdf", help="show this robot in detail")
    _common.add_fix_joint_option(p)
    p.set_defaults(func=_robots)


def _examples_parser(sub: Any) -> None:
    p = _common.add_command(sub, "examples", EXAMPLES_TEXT, "example:\n  trajdyn examples")
    p.set_defaults(func=_examples)


def _sweep_parser(sub: Any) -> None:
    from sweeps.cli import add_arguments  # argparse only: the engine loads when it runs

    p = _common.add_command(sub, "sweep", SWEEP_TEXT, SWEEP_EXAMPLE)
    add_arguments(p)
    p.set_defaults(func=_sweep)


def _sweep(args: Any) -> int:
    from sweeps.cli import run

    try:
        return run(args)
    except ValueError as exc:  # sweeps.cli.run: a user mistake, one line
        raise _common.UserError(str(exc)) from None


def _examples(args: Any) -> int:
    from trajdyn import examples

    print(examples.report())
    return 0 if all(ex.ok for ex in examples.examples()) else 1


def _fmt_lim(x: float, k: float = 1.0) -> str:
    return "-" if x == float("inf") or x != x else f"{x * k:g}"


def _joint_side_friction(link: Any) -> tuple[float, tuple[float, float]]:
    """(viscous G^2 B, Coulomb (|G| Tc+, |G| Tc-)): the drive terms as the joint feels them."""
    g = link.G
    return float(g * g * link.B), (float(abs(g) * link.Tc[0]), float(abs(g) * link.Tc[1]))


def _robots(args: Any) -> int:
    import math
    import os

    import numpy as np

    if args.robot is None:
        from trajdyn import robot_specs

        print(f"{'name':<10} {'joints':>6}  {'DH':<4} {'mass kg':>8}  limits in the model")
        for name in robot_specs.BUILTIN:
            r = robot_specs.builtin(name)
            have = [
                k
                for k, v in (("position", r.qlim), ("velocity", r.qd_max), ("torque", r.tau_max))
                if np.all(np.isfinite(v))
            ]
            conv = r.links[0].convention
            mass = sum(link.m for link in r.links)
            print(f"{name:<10} {r.n:>6}  {conv:<4} {mass:>8.2f}  {', '.join(have) or 'none'}")
        print("\n`trajdyn robots NAME` or `trajdyn robots PATH.urdf` shows one robot in detail.")
        return 0
    fixed = _common.parse_fix_joints(args.fix_joint)
    grip: dict = {}
    if _common.robot_key(None, args.robot) == "" and os.path.isfile(args.robot):
        from trajdyn import urdf

        try:
            grip = urdf.gripper_joints(args.robot)
        except ValueError as exc:
            raise _common.UserError(f"robot: cannot load {args.robot}: {exc}") from None
    # unlocked <mimic> joints cannot be loaded: show the robot with the gripper locked
    auto = [j for j, why in grip.items() if why.startswith("mimic") and j not in fixed]
    if not any(grip[j].startswith("mimics") for j in auto):
        auto = []
    robot = _common.load_robot(args.robot, "robot", {**fixed, **dict.fromkeys(auto)})
    key = _common.robot_key(robot, args.robot)
    print(f"{robot.name}: {robot.n} joints, gravity {list(robot.gravity)} m/s^2")
    w = max(4, *(len(x) for x in robot.joint_names))
    print(
        f"{'#':>2} {'name':<{w}} {'type':<9} {'DH':<4} {'qlim (deg or m)':<20} "
        f"{'qd_max':>8} {'tau_max':>8} {'mass kg':>8} {'damping':>8} {'friction':>13}"
    )
    for j, link in enumerate(robot.links):
        k = 180 / math.pi if link.revolute else 1.0
        ql = link.qlim
        qls = "-" if ql is None else f"[{ql[0] * k:.4g}, {ql[1] * k:.4g}]"
        b, tc = _joint_side_friction(link)
        fr = f"{tc[0]:.4g}" if tc[0] == -tc[1] else f"{tc[0]:.4g}/{tc[1]:.4g}"
        print(
            f"{j + 1:>2} {robot.joint_names[j]:<{w}} {link.joint:<9} {link.convention:<4} "
            f"{qls:<20} {_fmt_lim(robot.qd_max[j]):>8} {_fmt_lim(robot.tau_max[j]):>8} "
            f"{link.m:>8.3f} {b:>8.4g} {fr:>13}"
        )
    print(f"total mass {sum(link.m for link in robot.links):.3f} kg")
    print(
        "damping: viscous, N m s/rad (N s/m prismatic); friction: Coulomb, N m (N),\n"
        "Tc+/Tc- where they differ; both at the joint (the motor side's times the gear ratio)"
    )
    if any(_joint_side_friction(x) != (0.0, (0.0, 0.0)) for x in robot.links):
        print(
            "`trajdyn plan`'s efforts and torque limits include them on top of the rigid-body\n"
            "torque; `trajdyn plan --no-friction` leaves them out"
        )
    if fixed:
        locks = ", ".join(k if v is None else f"{k}={v:g}" for k, v in fixed.items())
        print(f"locked (--fix-joint): {locks}")
    if grip:
        print("\njoints that look like a gripper's:")
        for j, why in grip.items():
            state = (
                "locked here (its <mimic> cannot be loaded unlocked)"
                if j in auto
                else ("locked" if j in fixed else f"joint {robot.joint_names.index(j) + 1} here")
            )
            print(f"  {j:<{w}}  {why}; {state}")
        todo = [j for j in grip if j not in fixed]
        if todo:
            print(f"plan the arm alone with: {_common.fix_joint_flags(todo)}")
    lim, src = _common.default_limits(robot, key)
    print("\nlimits `trajdyn plan` uses for it (SI units; override with --limits, --*-scale):")
    for kind in _common.KINDS:
        if kind in lim:
            vals = ", ".join(f"{x:g}" for x in lim[kind])
            print(f"  {kind:<13}[{vals}]  ({src[kind]})")
        else:
            print(f"  {kind:<13}none")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="trajdyn",
        description="Rigid-body dynamics, torque-feasible trajectory planning and QP torque "
        "control for robot manipulators.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    from trajdyn import __version__

    p.add_argument("--version", action="version", version=f"trajdyn {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    plan.add_parser(sub)
    show.add_parser(sub)
    tune.add_parser(sub)
    bench.add_parser(sub)
    _sweep_parser(sub)
    _examples_parser(sub)
    _robots_parser(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``trajdyn`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    prog = f"trajdyn {args.command}"
    try:
        return int(args.func(args) or 0)
    except _common.UserError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except ValueError as exc:
        # the planners' InfeasibleError (a ValueError): no motion within the limits
        from planners import InfeasibleError

        if isinstance(exc, InfeasibleError):
            print(f"{prog}: error: infeasible: {exc}", file=sys.stderr)
            return 2
        raise


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
