"""What every subcommand shares: user errors, robots, waypoint and limit files, progress.

Nothing heavy is imported at module level (planners, controllers and matplotlib
are imported inside the functions that need them), so ``trajdyn --help`` and
``trajdyn robots`` start fast.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from trajdyn import robot_specs

BUILTIN = robot_specs.BUILTIN

# Default limits of `trajdyn plan` for the Puma 560, whose model has none.
# Torque (N m, at the joint): the values commonly used in time-optimal planning
# studies of the Puma 560. Velocity, acceleration and jerk are this project's
# choice: speeds a Puma reaches comfortably, and acceleration and jerk high
# enough that the torque limit, not the kinematic ones, binds on the big joints.
PUMA_LIMITS = {
    "velocity": [3.0, 3.0, 3.0, 5.0, 5.0, 5.0],  # rad/s
    "acceleration": [15.0, 15.0, 15.0, 30.0, 30.0, 30.0],  # rad/s^2
    "jerk": [100.0, 100.0, 100.0, 200.0, 200.0, 200.0],  # rad/s^3
    "torque": list(robot_specs.PUMA_TAU_MAX),  # N m
}
# Franka Emika Panda: acceleration and jerk limits from Franka's datasheet
# (the model carries its velocity and torque limits).
PANDA_LIMITS = {
    "acceleration": [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0],  # rad/s^2
    "jerk": [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0],  # rad/s^3
}
# Any other robot: the limits its model carries; where it has none,
#   velocity     = DEFAULT_VELOCITY rad/s,
#   acceleration = velocity / ACCEL_TIME   (full speed in ACCEL_TIME seconds),
#   jerk         = acceleration / JERK_TIME (full acceleration in JERK_TIME seconds),
# and no torque limit.
DEFAULT_VELOCITY = 2.0
ACCEL_TIME = 0.25
JERK_TIME = 0.1

# The built-in waypoints of `trajdyn plan` for the Puma 560 (degrees): from a
# working pose out to the left, over to the right and back.
PUMA_WAYPOINTS_DEG = [
    [0.0, 30.0, -120.0, 0.0, 45.0, 0.0],
    [60.0, 60.0, -90.0, 45.0, -30.0, 90.0],
    [-30.0, 100.0, -150.0, -45.0, 60.0, -60.0],
    [0.0, 30.0, -120.0, 0.0, 45.0, 0.0],
]


class UserError(Exception):
    """A mistake in the command line or its input files: one line, exit code 2."""


@dataclass
class Waypoints:
    """Waypoints read from a file or built in: ``q`` (K, n) in radians (m for
    prismatic joints), the ``units`` they were given in, where each came from
    (``lines``: file line numbers, or None), and the ``source`` (path or "built-in")."""

    q: np.ndarray
    units: str
    source: str
    lines: list[int] | None = None

    def label(self, k: int) -> str:
        """Waypoint ``k`` (0-based) as the user counts it: 1-based, with its file line."""
        where = f" (line {self.lines[k]})" if self.lines else ""
        return f"waypoint {k + 1}{where}"


# ---------------------------------------------------------------- robots


def parse_fix_joints(items: Any) -> dict[str, float | None]:
    """``--fix-joint NAME[=VALUE]`` flags (a list of strings, or None) as ``{name: value}``.

    VALUE in rad (revolute) or m (prismatic), or degrees with a ``deg`` suffix
    (``j7=30deg``); without it the joint is locked at its neutral position (0).
    """
    out: dict[str, float | None] = {}
    for item in items or ():
        name, sep, text = str(item).partition("=")
        name = name.strip()
        if not name:
            raise UserError(f"--fix-joint {item!r}: expected NAME or NAME=VALUE")
        value = None
        if sep:
            t = text.strip().lower()
            k = 1.0
            if t.endswith("deg"):
                t, k = t[:-3].strip(), math.pi / 180
            try:
                value = float(t) * k
            except ValueError:
                raise UserError(
                    f"--fix-joint {item!r}: VALUE must be a number (rad or m, or e.g. 30deg)"
                ) from None
            if not math.isfinite(value):
                raise UserError(f"--fix-joint {item!r}: VALUE must be finite")
        if name in out:
            raise UserError(f"--fix-joint: joint {name!r} given twice")
        out[name] = value
    return out


def fix_joint_flags(names: Any) -> str:
    """The command-line flags that lock ``names``: ``--fix-joint a --fix-joint b``."""
    return " ".join(f"--fix-joint {x}" for x in names)


def load_robot(spec: str, flag: str = "--robot", fixed: dict | None = None) -> Any:
    """A built-in model by name, or a URDF file by path (``--robot``), with the
    ``fixed`` joints (``parse_fix_joints``) locked.

    A URDF whose ``<mimic>`` joints are not all locked is refused with the
    ``--fix-joint`` flags that lock the gripper (the mimic joints and the
    joints they follow).
    """
    from trajdyn import Robot, urdf

    fixed = dict(fixed or {})
    kw = {"fixed_joints": fixed} if fixed else {}
    name = robot_specs.builtin_name(spec)
    if name is not None:
        try:  # locked through Pinocchio: the same reduction a URDF gets (exact round trip)
            return robot_specs.builtin(name, fixed_joints=fixed or None)
        except ValueError as exc:
            raise UserError(_fix_message(f"{flag} {spec}", exc)) from None
    looks_like_path = spec.lower().endswith(".urdf") or os.sep in spec or os.path.exists(spec)
    if not looks_like_path:
        raise UserError(
            f"{flag}: unknown robot {spec!r}; built-in robots are {', '.join(BUILTIN)}, "
            "or give the path of a .urdf file"
        )
    if not os.path.isfile(spec):
        raise UserError(f"{flag}: no such URDF file: {spec}")
    try:
        grip = urdf.gripper_joints(spec)
        mimic = [j for j, why in grip.items() if why.startswith("mimics") and j not in fixed]
        if mimic:
            lock = [j for j, why in grip.items() if why.startswith("mimic") and j not in fixed]
            raise UserError(
                f"{flag}: cannot load {spec}: joints {mimic} mimic other joints (<mimic>), "
                "and trajdyn has no coupled joints; lock the gripper with "
                f"{fix_joint_flags(lock)} (NAME=VALUE to lock it elsewhere than 0)"
            )
        return Robot.from_urdf(spec, **kw)
    except ValueError as exc:
        raise UserError(_fix_message(f"{flag}: cannot load {spec}", exc)) from None


def _fix_message(where: str, exc: Exception) -> str:
    """A loader's message, its keyword (``fixed_joints``) named as the flag."""
    msg = (
        str(exc)
        .replace("fixed_joints=[...]", "--fix-joint NAME")
        .replace("fixed_joints:", "--fix-joint:")
    )
    return f"{where}: {msg}"


def add_fix_joint_option(p: Any) -> None:
    p.add_argument(
        "--fix-joint",
        action="append",
        default=None,
        metavar="NAME[=VALUE]",
        help="lock this joint (repeatable), e.g. a gripper's fingers: at 0, or at VALUE "
        "(rad or m; 30deg for degrees); `trajdyn robots FILE` lists the gripper joints",
    )


def robot_key(robot: Any, spec: str) -> str:
    """The built-in model a ``--robot`` spec names (its default limits and rated
    payload: ``puma`` is the ``puma560``), or '' for a URDF."""
    name = robot_specs.builtin_name(spec)
    return "" if name is None else robot_specs.MODEL_OF.get(name, name)


# ---------------------------------------------------------------- waypoints


def default_waypoints(robot: Any, key: str) -> Waypoints:
    """The built-in waypoints: the Puma 560's set, else a deterministic tour of
    the joint ranges (mid-range -+ 30 % of the half range, +-1 rad without limits)."""
    if key == "puma560":
        return Waypoints(np.deg2rad(PUMA_WAYPOINTS_DEG), "deg", "built-in")
    ql = np.asarray(robot.qlim, dtype=float)
    finite = np.isfinite(ql).all(axis=1)
    safe = np.where(finite[:, None], ql, 0.0)
    mid = safe.mean(axis=1)
    half = np.where(finite, np.minimum((safe[:, 1] - safe[:, 0]) / 2, math.pi), math.pi / 3)
    n = robot.n
    alt = np.array([1.0 if j % 2 == 0 else -1.0 for j in range(n)])
    fr = [np.full(n, -0.3) * alt, np.full(n, 0.3) * alt, np.full(n, 0.1) * alt, -0.3 * alt]
    return Waypoints(np.array([mid + f * half for f in fr]), "rad", "built-in")


def _units(value: Any, where: str) -> str:
    u = str(value).strip().lower()
    if u in ("deg", "degree", "degrees"):
        return "deg"
    if u in ("rad", "radian", "radians"):
        return "rad"
    raise UserError(f"{where}: units must be 'deg' or 'rad', got {value!r}")


def _resolve_units(in_file: str | None, flag: str | None, path: str) -> str:
    if in_file and flag and in_file != flag:
        raise UserError(f"--waypoints {path}: the file says units {in_file}, --units says {flag}")
    units = in_file or flag
    if units is None:
        raise UserError(
            f"--waypoints {path}: say the units: a 'units: deg' (or rad) entry in the file, "
            "a '# units: deg' line in a CSV, or --units deg|rad"
        )
    return units


def load_waypoints(path: str, robot: Any, units_flag: str | None) -> Waypoints:
    """Waypoints from a JSON, YAML or CSV file (``--waypoints``); see docs/formats.md.

    JSON/YAML: ``{"units": "deg", "waypoints": [[...], ...]}`` or a bare list of
    rows (then ``--units``). CSV: one waypoint per row, ``#`` comments, an
    optional header row of joint names, ``# units: deg`` or ``--units``.
    Prismatic joints are always in metres. Raises ``UserError`` naming the line.
    """
    if not os.path.isfile(path):
        raise UserError(f"--waypoints: no such file: {path}")
    ext = os.path.splitext(path)[1].lower()
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    if ext == ".csv":
        rows, lines, units = _read_csv(text, path, robot.n)
    elif ext in (".json", ".yaml", ".yml"):
        rows, lines, units = _read_tree(text, path, ext)
    else:
        raise UserError(
            f"--waypoints {path}: unknown format {ext!r}; expected .json, .yaml or .csv"
        )
    units = _resolve_units(units, units_flag, path)
    n = robot.n
    if len(rows) < 2:
        raise UserError(f"--waypoints {path}: expected at least 2 waypoints, got {len(rows)}")
    q = np.empty((len(rows), n))
    for k, row in enumerate(rows):
        where = f"--waypoints {path} " + (f"line {lines[k]}" if lines else f"waypoint {k + 1}")
        if not isinstance(row, list | tuple):
            raise UserError(f"{where}: expected a list of {n} numbers, got {row!r}")
        if len(row) != n:
            raise UserError(
                f"{where}: expected {n} numbers (one per joint of {robot.name}), got {len(row)}"
            )
        for j, v in enumerate(row):
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise UserError(f"{where}: joint {j + 1}: {v!r} is not a finite number")
            q[k, j] = float(v)
    if units == "deg":
        rev = np.array([link.revolute for link in robot.links])
        q[:, rev] = np.deg2rad(q[:, rev])
    return Waypoints(q, units, path, lines)


def csv_rows(text: str, path: str) -> tuple[list[tuple[int, list[str]]], str | None]:
    """The (line number, cells) of a CSV file's rows, blank and ``#`` lines skipped, and
    the units a ``# units: deg`` comment line gives (None where none does)."""
    rows, units = [], None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            body = line.lstrip("#").strip()
            if body.lower().startswith("units"):
                units = _units(body.split(":", 1)[-1].split("=", 1)[-1], f"{path} line {lineno}")
            continue
        rows.append((lineno, [x.strip() for x in next(csv.reader([line]))]))
    return rows, units


def _read_csv(text: str, path: str, n: int) -> tuple[list, list[int], str | None]:
    rows, lines = [], []
    header_seen = False
    table, units = csv_rows(text, path)
    for lineno, cells in table:
        vals = []
        for c in cells:
            try:
                vals.append(float(c))
            except ValueError:
                vals.append(None)
        if any(v is None for v in vals):
            if not rows and not header_seen and all(v is None for v in vals):
                header_seen = True  # a header row of joint names
                continue
            bad = next(i for i, v in enumerate(vals) if v is None)
            raise UserError(
                f"--waypoints {path} line {lineno}: column {bad + 1}: "
                f"{cells[bad]!r} is not a number"
            )
        rows.append(vals)
        lines.append(lineno)
    return rows, lines, units


def _read_tree(text: str, path: str, ext: str) -> tuple[list, list[int] | None, str | None]:
    lines = None
    if ext == ".json":
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise UserError(
                f"--waypoints {path} line {exc.lineno} column {exc.colno}: "
                f"malformed JSON: {exc.msg}"
            ) from None
    else:
        import yaml

        try:
            node = yaml.compose(text, Loader=yaml.SafeLoader)
            doc = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            at = f" line {mark.line + 1} column {mark.column + 1}" if mark else ""
            problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
            raise UserError(f"--waypoints {path}{at}: malformed YAML: {problem}") from None
        lines = _yaml_row_lines(node)
    units = None
    if isinstance(doc, dict):
        if "waypoints" not in doc:
            raise UserError(
                f"--waypoints {path}: expected a 'waypoints' entry (a list of rows), "
                f"found keys {sorted(doc)}"
            )
        if "units" in doc:
            units = _units(doc["units"], f"--waypoints {path}")
        rows = doc["waypoints"]
    else:
        rows = doc
    if not isinstance(rows, list):
        raise UserError(
            f"--waypoints {path}: expected a list of waypoints, got {type(rows).__name__}"
        )
    if lines is not None and len(lines) != len(rows):
        lines = None
    return rows, lines, units


def _yaml_row_lines(node: Any) -> list[int] | None:
    """1-based line of each waypoint row in a composed YAML document."""
    import yaml

    if isinstance(node, yaml.MappingNode):
        for key, value in node.value:
            if getattr(key, "value", None) == "waypoints":
                node = value
                break
        else:
            return None
    if not isinstance(node, yaml.SequenceNode):
        return None
    return [item.start_mark.line + 1 for item in node.value]


def check_waypoints(robot: Any, wp: Waypoints) -> None:
    """Every waypoint inside the robot's joint limits and none repeating the one
    before it, else ``UserError`` saying which."""
    ql = np.asarray(robot.qlim, dtype=float)
    names = robot.joint_names
    steps = np.linalg.norm(np.diff(wp.q, axis=0), axis=1)
    if np.any(steps <= 1e-12):
        k = int(np.flatnonzero(steps <= 1e-12)[0]) + 1
        raise UserError(
            f"--waypoints {wp.source}: {wp.label(k)} repeats the waypoint before it; remove it"
        )
    for k, q in enumerate(wp.q):
        bad = np.flatnonzero((q < ql[:, 0]) | (q > ql[:, 1]))
        if bad.size:
            j = int(bad[0])
            deg = wp.units == "deg" and robot.links[j].revolute
            f = np.rad2deg if deg else (lambda x: x)
            unit = "deg" if deg else ("rad" if robot.links[j].revolute else "m")
            raise UserError(
                f"--waypoints {wp.source}: {wp.label(k)}: joint {j + 1} ({names[j]}) at "
                f"{f(q[j]):.6g} {unit} is outside its limits "
                f"[{f(ql[j, 0]):.6g}, {f(ql[j, 1]):.6g}] {unit}"
            )


# ---------------------------------------------------------------- limits

KINDS = ("velocity", "acceleration", "jerk", "torque")


def default_limits(robot: Any, key: str) -> tuple[dict, dict]:
    """(limits, sources): per kind an (n,) list (SI units), and where each came from."""
    if key == "puma560":
        src = "trajdyn plan's Puma 560 defaults"
        return {k: list(v) for k, v in PUMA_LIMITS.items()}, dict.fromkeys(KINDS, src)
    lim: dict = {}
    src: dict = {}
    qd = np.asarray(robot.qd_max, dtype=float)
    if np.all(np.isfinite(qd)):
        lim["velocity"], src["velocity"] = qd.tolist(), "robot model"
    else:
        v = np.where(np.isfinite(qd), qd, DEFAULT_VELOCITY)
        lim["velocity"] = v.tolist()
        src["velocity"] = f"default {DEFAULT_VELOCITY:g} rad/s where the model has none"
    if key == "panda":
        lim.update({k: list(v) for k, v in PANDA_LIMITS.items()})
        src.update(dict.fromkeys(PANDA_LIMITS, "Franka datasheet"))
    else:
        acc = np.asarray(lim["velocity"]) / ACCEL_TIME
        lim["acceleration"] = acc.tolist()
        src["acceleration"] = f"velocity / {ACCEL_TIME:g} s"
        lim["jerk"] = (acc / JERK_TIME).tolist()
        src["jerk"] = f"acceleration / {JERK_TIME:g} s"
    tau = np.asarray(robot.tau_max, dtype=float)
    if np.all(np.isfinite(tau)):
        lim["torque"], src["torque"] = tau.tolist(), "robot model"
    elif np.any(np.isfinite(tau)):
        lim["torque"] = np.where(np.isfinite(tau), tau, 1e9).tolist()
        src["torque"] = "robot model (1e9 where it has none)"
    return lim, src


def read_limits_file(path: str, n: int) -> dict:
    """Limits from a JSON or YAML file: ``{"velocity": [...], "torque": 50, ...}``
    (SI units: rad/s, rad/s^2, rad/s^3, N m; a number applies to every joint)."""
    if not os.path.isfile(path):
        raise UserError(f"--limits: no such file: {path}")
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    try:
        if path.lower().endswith((".yaml", ".yml")):
            import yaml

            doc = yaml.safe_load(text)
        else:
            doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UserError(f"--limits {path} line {exc.lineno}: malformed JSON: {exc.msg}") from None
    except Exception as exc:  # yaml.YAMLError
        raise UserError(f"--limits {path}: malformed YAML: {str(exc).splitlines()[0]}") from None
    from planners.limit_specs import parse_limits

    try:
        parsed = parse_limits(doc, n, where=f"--limits {path}", bounds=False, ignore=("units",))
    except ValueError as exc:
        raise UserError(str(exc)) from None
    return {k: None if v is None else v.tolist() for k, v in parsed.items()}


def limits_for(robot: Any, key: str, args: Any) -> tuple[dict, dict]:
    """The limits of a command: the defaults, a ``--limits`` file over them, then
    the ``--*-scale`` flags. Returns (limits per kind, source per kind)."""
    lim, src = default_limits(robot, key)
    if getattr(args, "limits", None):
        for kind, v in read_limits_file(args.limits, robot.n).items():
            if v is None:
                lim.pop(kind, None)
                src.pop(kind, None)
            else:
                lim[kind], src[kind] = v, args.limits
    for kind in KINDS:
        k = getattr(args, f"{kind}_scale", None)
        if k is None or k == 1.0:
            continue
        if not (math.isfinite(k) and k > 0):
            raise UserError(f"--{kind}-scale: expected a positive factor, got {k}")
        if kind in lim:
            lim[kind] = [x * k for x in lim[kind]]
            src[kind] = f"{src[kind]}, x{k:g}"
    return lim, src


def add_limit_options(p: Any) -> None:
    g = p.add_argument_group("limits")
    g.add_argument(
        "--limits",
        metavar="FILE",
        help="JSON/YAML file of limits over the defaults, SI units, e.g. "
        '{"velocity": [3, 3, 3, 5, 5, 5], "torque": 50}; null drops a limit',
    )
    for kind in KINDS:
        g.add_argument(
            f"--{kind}-scale",
            type=float,
            default=None,
            metavar="K",
            help=f"multiply the {kind} limits by K",
        )


# ---------------------------------------------------------------- output


def out_dir(path: str) -> str:
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out: cannot create {path}: {exc.strerror}") from None
    return path


def write_json(path: str, doc: Any) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1, sort_keys=False)
        fh.write("\n")


@contextmanager
def progress(total: int, desc: str, quiet: bool) -> Iterator[Any]:
    """A tqdm bar on stderr, off with ``--quiet``; yields it (``update``, ``set_postfix_str``)."""
    from tqdm import tqdm

    bar = tqdm(
        total=total,
        desc=desc,
        disable=quiet,
        file=sys.stderr,
        leave=False,
        dynamic_ncols=True,
    )
    try:
        yield bar
    finally:
        bar.close()


def note(msg: str, quiet: bool = False) -> None:
    if not quiet:
        print(msg, file=sys.stderr)


def add_command(sub: Any, name: str, text: str, example: str) -> Any:
    """The ``argparse`` parser of one subcommand. ``text``: its summary line (shown in
    ``trajdyn --help``), a blank line, then its description (shown, line breaks kept,
    with ``example`` in ``trajdyn NAME --help``)."""
    summary, _, description = text.strip().partition("\n\n")
    return sub.add_parser(
        name,
        help=summary,
        description=description.strip(),
        epilog=example,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
