"""Reading and checking sweep cases: JSON lines, a JSON list or a YAML list.

Each case is a mapping; see ``sweeps`` for the keys of planning and tuning
cases. Every case keeps the line it starts on, so a malformed one is reported
as ``line 7: ...`` and the others still run. Checks done here, before any
work is sent out, are the cheap ones (structure, robot, waypoint shape,
limits, option names); the planners' and controllers' own checks run in the
task and are recorded as the case's ``error``.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from trajdyn import robot_specs

KINDS = ("plan", "tune")
PLAN_METHODS = ("time_optimal", "jerk_limited", "optimal")
CONTROLLERS = ("computed_torque", "joint_qp", "pd_gravity")
DEFAULT_CONTROLLER = "joint_qp"  # as `trajdyn tune`: the QP keeps every plant inside its limits
OUTPUTS = ("summary", "pp", "points")

_PLAN_KEYS = {
    "id",
    "robot",
    "waypoints",
    "poses",
    "limits",
    "method",
    "options",
    "output",
    "output_dt",
    "scene",
    "clearance",
}
_POSE_KEYS = {"rows", "units", "start", "tool", "tool_speed", "tool_acceleration"}
_TUNE_KEYS = {
    "id",
    "robot",
    "trajectory",
    "controller",
    "gains",
    "variant",
    "dt",
    "t_final",
    "tau_max",
    "noise",
    "seed",
    "max_error",
    "integral",
    "integral_ratio",
}
_TRAJ_KEYS = {"waypoints", "limits", "method", "options", "quintic"}


@dataclass
class Case:
    """One case of a sweep.

    ``id``: unique string (given, or ``line-<n>``); ``line``: 1-based line in
    the cases file where it starts (its index + 1 for an in-memory list);
    ``spec``: the case mapping as given; ``error``: why it is malformed
    (``None`` when it can run); ``robot``: the ``trajdyn.Robot`` it runs on
    (the controller's nominal model for tuning), built once per distinct robot
    spec; ``group``: the
    batching key (cases with equal keys may share a task); ``digest``: a hash of
    the case's content (a resumed record is reused only while it matches).
    """

    id: str
    line: int
    spec: dict
    error: str | None = None
    robot: Any = field(default=None, repr=False)
    group: str = ""
    digest: str = ""


# ---------------------------------------------------------------- reading


def read_cases(source: Any) -> list[tuple[int, Any, str | None]]:
    """(line, raw case or None, parse error or None) for every case in ``source``.

    ``source``: a path to a ``.jsonl``/``.json``/``.yaml``/``.yml`` file, or a
    list of mappings (lines are then index + 1). A ``.json`` file may hold
    one list or JSON lines. A file that cannot be split into cases at all
    (e.g. broken YAML) raises ``ValueError``.
    """
    if isinstance(source, list | tuple):
        return [(k + 1, c, None) for k, c in enumerate(source)]
    path = os.fspath(source)
    if not os.path.isfile(path):
        raise ValueError(f"cases: no file at {path!r}")
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    ext = os.path.splitext(path)[1].lower()
    if ext in (".yaml", ".yml"):
        return _read_yaml(text, path)
    stripped = text.lstrip()
    if stripped.startswith("["):
        return _read_json_list(text, path)
    return _read_jsonl(text)


def _read_jsonl(text: str) -> list[tuple[int, Any, str | None]]:
    out = []
    for k, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s or s.startswith("#") or s.startswith("//"):
            continue
        try:
            out.append((k, json.loads(s), None))
        except json.JSONDecodeError as exc:
            out.append((k, None, f"invalid JSON: {exc.msg} (column {exc.colno})"))
    return out


def _read_json_list(text: str, path: str) -> list[tuple[int, Any, str | None]]:
    """Each element of a top-level JSON list with the line it starts on."""
    dec = json.JSONDecoder()
    i = text.index("[") + 1
    out = []

    def skip(i: int) -> int:
        while i < len(text) and text[i] in " \t\r\n":
            i += 1
        return i

    i = skip(i)
    if i < len(text) and text[i] == "]":
        return out
    while True:
        i = skip(i)
        line = text.count("\n", 0, i) + 1
        try:
            obj, i = dec.raw_decode(text, i)
        except json.JSONDecodeError as exc:
            raise ValueError(
                f"{path}: line {exc.lineno}: invalid JSON ({exc.msg}); cannot read the cases"
            ) from None
        out.append((line, obj, None))
        i = skip(i)
        if i < len(text) and text[i] == ",":
            i += 1
            continue
        if i < len(text) and text[i] == "]":
            return out
        raise ValueError(f"{path}: line {text.count(chr(10), 0, i) + 1}: expected ',' or ']'")


def _read_yaml(text: str, path: str) -> list[tuple[int, Any, str | None]]:
    import yaml

    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        raise ValueError(f"{path}: {where}invalid YAML; cannot read the cases") from None
    if node is None:
        return []
    if not isinstance(node, yaml.SequenceNode):
        raise ValueError(f"{path}: expected a YAML list of cases")
    loader = yaml.SafeLoader("")
    out = []
    for item in node.value:
        line = item.start_mark.line + 1
        try:
            out.append((line, loader.construct_document(item), None))
        except yaml.YAMLError as exc:
            out.append((line, None, f"invalid YAML: {exc}"))
    return out


# ---------------------------------------------------------------- robots


ROBOT_NAMES = robot_specs.BUILTIN


def robot_key(spec: Any, base_dir: str = ".") -> str:
    """A canonical string for a robot spec (URDF paths made absolute)."""
    if isinstance(spec, str):
        if spec.lower().endswith(".urdf"):
            return json.dumps({"urdf": os.path.abspath(os.path.join(base_dir, spec))})
        return json.dumps({"model": spec})
    if isinstance(spec, dict):
        d = dict(spec)
        if "urdf" in d:
            d["urdf"] = os.path.abspath(os.path.join(base_dir, str(d["urdf"])))
        return json.dumps(d, sort_keys=True)
    raise ValueError(
        f"robot: expected a model name {ROBOT_NAMES}, a .urdf path or a mapping, got {spec!r}"
    )


@functools.lru_cache(maxsize=64)
def build_robot(key: str) -> Any:
    """The ``trajdyn.Robot`` for a canonical robot key (see ``robot_key``); cached.

    ``{"model": name, "args": {...}, "fixed_joints": [...]}``: a built-in model
    (``ROBOT_NAMES``, ``args`` to its factory, e.g. planar2r's link masses;
    ``fixed_joints`` locked as ``Robot.from_urdf`` locks them);
    ``{"urdf": path, ...}``: ``trajdyn.Robot.from_urdf(path, **rest)``
    (``trajdyn.robot_specs.robot_from_spec``).
    """
    d = json.loads(key)
    try:
        return robot_specs.robot_from_spec(d)
    except ValueError as exc:  # name the case's key, not the Python keyword
        msg = str(exc).replace(
            "fixed_joints=[...]",
            '{"urdf": ..., "fixed_joints": [NAME, ...]} (or {NAME: position})',
        )
        raise ValueError(msg if msg.startswith("robot: ") else f"robot: {msg}") from None


# ---------------------------------------------------------------- scenes


def scene_key(spec: Any, base_dir: str = ".") -> str:
    """A canonical string for a case's ``scene`` (file paths made absolute).

    ``spec``: a MoveIt planning-scene YAML path (relative to the cases file),
    ``{"file": path, "frames": {name: {"position", "orientation"}}, "base_frame":
    name}`` (``planners.Scene.from_yaml``'s options), or a list of inline
    obstacles ``{"name", "type": box|sphere|cylinder|capsule, "dimensions",
    "position", "orientation"}`` (MoveIt's ``SolidPrimitive`` order; position and
    orientation default to the origin and the identity).
    """
    if isinstance(spec, str):
        spec = {"file": spec}
    if isinstance(spec, dict):
        unknown = set(spec) - {"file", "frames", "base_frame"}
        if unknown or "file" not in spec:
            raise ValueError(
                f"scene: a mapping needs 'file' (and optionally 'frames', 'base_frame'), "
                f"got keys {sorted(spec)}"
            )
        d = dict(spec)
        d["file"] = os.path.abspath(os.path.join(base_dir, str(d["file"])))
        return json.dumps(d, sort_keys=True)
    if isinstance(spec, list):
        return json.dumps({"obstacles": spec}, sort_keys=True)
    raise ValueError(
        f"scene: expected a scene YAML path, {{'file': ...}} or a list of obstacles, got {spec!r}"
    )


@functools.lru_cache(maxsize=64)
def build_scene(key: str) -> Any:
    """The ``planners.Scene`` of a canonical scene key (``scene_key``); cached."""
    from planners.scene import Obstacle, Scene, pose

    d = json.loads(key)
    if "file" in d:
        frames = {}
        for name, f in (d.get("frames") or {}).items():
            if not isinstance(f, dict):
                raise ValueError(f"scene.frames[{name!r}]: expected {{position, orientation}}")
            frames[name] = pose(f.get("position", (0, 0, 0)), f.get("orientation", (0, 0, 0, 1)))
        return Scene.from_yaml(d["file"], frames=frames, base_frame=d.get("base_frame"))
    out = []
    for k, o in enumerate(d["obstacles"]):
        if not isinstance(o, dict):
            raise ValueError(f"scene[{k}]: expected a mapping with name, type, dimensions")
        unknown = set(o) - {"name", "type", "dimensions", "position", "orientation"}
        if unknown or not {"type", "dimensions"} <= set(o):
            raise ValueError(
                f"scene[{k}]: expected name, type, dimensions, position, orientation; "
                f"got keys {sorted(o)}"
            )
        T = pose(o.get("position", (0, 0, 0)), o.get("orientation", (0, 0, 0, 1)))
        if o["type"] not in ("box", "sphere", "cylinder", "capsule"):
            raise ValueError(
                f"scene[{k}]: type must be box, sphere, cylinder or capsule, got {o['type']!r}"
            )
        dims = o["dimensions"]
        out.append(
            Obstacle(str(o.get("name", f"obstacle{k}")), o["type"], tuple(np.atleast_1d(dims)), T)
        )
    return Scene(tuple(out))


# ---------------------------------------------------------------- checking


def _planner(method: str) -> Callable[..., Any]:
    import planners

    if method == "optimal":
        from planners import optimal

        return optimal
    return getattr(planners, method)


@functools.lru_cache(maxsize=8)
def planner_options(method: str) -> frozenset:
    """The keyword options a planning case may pass to ``method``."""
    sig = inspect.signature(_planner(method))
    taken = {"robot", "waypoints", "waypoints_or_path", "limits", "start", "goal"}
    return frozenset(p for p in sig.parameters if p not in taken)


def _check_keys(d: dict, allowed: set, what: str) -> None:
    unknown = set(d) - allowed
    if unknown:
        raise ValueError(
            f"{what}: unknown keys {sorted(unknown)}; expected some of {sorted(allowed)}"
        )


@functools.lru_cache(maxsize=1024)
def _check_limits(robot: Any, limits_json: str) -> None:
    """``planners.limit_specs.limits_from_spec`` once per distinct (robot, limits): most
    sweeps share a few."""
    from planners.limit_specs import limits_from_spec

    limits_from_spec(json.loads(limits_json), robot)


def _check_plan_part(d: dict, robot: Any, what: str) -> None:
    from planners.path import waypoint_array

    method = d.get("method", "time_optimal")
    if method not in PLAN_METHODS:
        raise ValueError(f"{what}method: expected one of {PLAN_METHODS}, got {method!r}")
    if "waypoints" not in d:
        raise ValueError(f"{what}waypoints: missing")
    W = waypoint_array(d["waypoints"], robot.n, name=f"{what}waypoints")
    check_joint_limits(robot, W, f"{what}waypoints")
    _check_limits(robot, json.dumps(d.get("limits"), sort_keys=True))
    opts = d.get("options") or {}
    if not isinstance(opts, dict):
        raise ValueError(f"{what}options: expected a mapping")
    bad = set(opts) - planner_options(method)
    if bad:
        raise ValueError(
            f"{what}options: {sorted(bad)} are not options of {method} "
            f"(expected some of {sorted(planner_options(method))})"
        )


def pose_start(d: dict, robot: Any) -> np.ndarray:
    """The start configuration of a ``poses`` part (rad or m; ``units`` deg converts the
    revolute joints)."""
    from planners.cartesian.pose_rows import numbers

    start = np.array(numbers(d["start"], robot.n, "poses.start"))
    if d.get("units") == "deg":
        rev = np.array([link.revolute for link in robot.links])
        start = np.where(rev, np.deg2rad(start), start)
    return start


def _check_pose_part(d: dict, robot: Any) -> None:
    """A plan case along tool poses: ``poses`` = {rows, units, start, tool, tool_speed,
    tool_acceleration} (``planners.cartesian.pose_rows``), time-optimal only."""
    from planners.cartesian import pose_rows

    if "waypoints" in d:
        raise ValueError("poses: give waypoints or poses, not both")
    if d.get("method", "time_optimal") != "time_optimal":
        raise ValueError(f"method: poses are planned by time_optimal, got {d['method']!r}")
    poses = d["poses"]
    if not isinstance(poses, dict):
        raise ValueError("poses: expected a mapping {rows, start, units, tool, tool_speed, ...}")
    _check_keys(poses, _POSE_KEYS, "poses")
    for key in ("rows", "start"):
        if key not in poses:
            raise ValueError(f"poses.{key}: missing")
    if poses.get("units", "rad") not in ("deg", "rad"):
        raise ValueError(f"poses.units: expected 'deg' or 'rad', got {poses['units']!r}")
    pose_rows.parse_rows(poses["rows"], poses.get("units"), lambda k: f"poses.rows[{k}]")
    check_joint_limits(robot, pose_start(poses, robot), "poses.start")
    if "tool" in poses and np.asarray(poses["tool"], dtype=float).shape != (4, 4):
        raise ValueError("poses.tool: expected a 4x4 offset after the robot's tool")
    for key in ("tool_speed", "tool_acceleration"):
        v = poses.get(key)
        if v is not None and not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ValueError(f"poses.{key}: expected a positive number, got {v!r}")
    _check_plan_part({**d, "waypoints": [poses["start"]] * 2}, robot, "")
    from planners.limit_specs import limits_from_spec

    if limits_from_spec(d.get("limits"), robot).jerk is not None:
        raise ValueError("limits: a jerk limit is not enforced along tool poses; leave it out")


def check_joint_limits(robot: Any, q: Any, what: str) -> None:
    """Raise ``ValueError`` if a row of ``q`` (K, n), rad or m, is outside the
    robot's joint limits: the case is wrong (an ``error``), not a motion the
    limits forbid (``infeasible``). Rows and joints counted from 1, joints named."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    ql = np.asarray(robot.qlim, dtype=float)
    out = (q < ql[:, 0]) | (q > ql[:, 1])
    if out.any():
        k, j = (int(x[0]) for x in np.nonzero(out))
        raise ValueError(
            f"{what}[{k + 1}]: joint {j + 1} ({robot.joint_names[j]}) at {q[k, j]:.6g} is "
            f"outside its limits [{ql[j, 0]:.6g}, {ql[j, 1]:.6g}] (rows and joints counted from 1)"
        )


def check_case(kind: str, d: dict, robot: Any) -> None:
    """Raise ``ValueError`` if case ``d`` cannot run (cheap structural checks)."""
    if kind == "plan":
        _check_keys(d, _PLAN_KEYS, "case")
        if "poses" in d:
            _check_pose_part(d, robot)
        else:
            _check_plan_part(d, robot, "")
        if "clearance" in d:
            c = d["clearance"]
            if "scene" not in d:
                raise ValueError("clearance: given without a scene")
            if isinstance(c, bool) or not isinstance(c, int | float) or not c >= 0:
                raise ValueError(f"clearance: expected a non-negative distance (m), got {c!r}")
        if "scene" in d:
            if "poses" in d:
                raise ValueError("scene: for waypoint cases (a poses case's path is fixed)")
            bad = {"scene", "clearance", "geometry"} & set(d.get("options") or {})
            if bad:
                raise ValueError(f"options: {sorted(bad)} go in the case's scene and clearance")
        out = d.get("output", "summary")
        if out not in OUTPUTS:
            raise ValueError(f"output: expected one of {OUTPUTS}, got {out!r}")
        return
    _check_keys(d, _TUNE_KEYS, "case")
    traj = d.get("trajectory")
    if not isinstance(traj, dict):
        raise ValueError("trajectory: missing; give waypoints/limits/method or quintic")
    _check_keys(traj, _TRAJ_KEYS, "trajectory")
    if "quintic" in traj:
        q = traj["quintic"]
        if not isinstance(q, dict) or not {"q0", "q1", "T"} <= set(q):
            raise ValueError("trajectory.quintic: expected a mapping with q0, q1, T (and hold)")
        from planners.path import waypoint_array

        ends = waypoint_array([q["q0"], q["q1"]], robot.n, name="trajectory.quintic q0, q1")
        check_joint_limits(robot, ends, "trajectory.quintic [q0, q1]")
    else:
        _check_plan_part(traj, robot, "trajectory.")
    ctrl = d.get("controller", DEFAULT_CONTROLLER)
    if ctrl not in CONTROLLERS:
        raise ValueError(f"controller: expected one of {CONTROLLERS}, got {ctrl!r}")
    if "gains" not in d:
        raise ValueError("gains: missing; give {'wn': ..., 'zeta': ...} or {'Kp': ..., 'Kd': ...}")
    for g in d["gains"] if isinstance(d["gains"], list) else [d["gains"]]:
        if not isinstance(g, dict) or not (
            {"Kp", "Kd"} <= set(g) or {"wn", "bandwidth", "settling_time"} & set(g)
        ):
            raise ValueError(f"gains: expected {{'wn', 'zeta'}} or {{'Kp', 'Kd'}}, got {g!r}")
    for g in d["gains"] if isinstance(d["gains"], list) else [d["gains"]]:
        if "Kp" in g and g.get("Ki") is not None:
            ki = g["Ki"]
            vals = ki if isinstance(ki, list) else [ki]
            if not all(isinstance(v, int | float) and v >= 0 for v in vals) or (
                isinstance(ki, list) and len(ki) != robot.n
            ):
                raise ValueError(
                    f"gains.Ki: expected a number >= 0 or {robot.n} of them (1/s^3), got {ki!r}"
                )
    if d.get("integral", "auto") not in (False, True, "auto"):
        raise ValueError(f"integral: expected false, true or 'auto', got {d['integral']!r}")
    if "integral_ratio" in d and not (
        isinstance(d["integral_ratio"], int | float) and d["integral_ratio"] > 0
    ):
        raise ValueError(
            f"integral_ratio: expected a positive number (the third pole over wn), "
            f"got {d['integral_ratio']!r}"
        )
    if "max_error" in d and not (isinstance(d["max_error"], int | float) and d["max_error"] > 0):
        raise ValueError(f"max_error: expected a positive bound (rad), got {d['max_error']!r}")
    if "dt" in d and not (isinstance(d["dt"], int | float) and d["dt"] > 0):
        raise ValueError(f"dt: expected a positive control period (s), got {d['dt']!r}")


def load_cases(source: Any, kind: str, base_dir: str | None = None) -> list[Case]:
    """Read and check the cases of a ``kind`` ("plan" or "tune") sweep.

    Malformed cases come back with ``error`` set (``"line N: ..."``) rather
    than raising; duplicate ids raise ``ValueError`` (a resume needs unique
    ids). ``base_dir``: where relative URDF paths start (default: the cases
    file's folder).
    """
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {KINDS}, got {kind!r}")
    if base_dir is None:
        is_file = not isinstance(source, list | tuple)
        base_dir = os.path.dirname(os.path.abspath(os.fspath(source))) if is_file else "."
    cases: list[Case] = []
    seen: dict[str, int] = {}
    for line, raw, err in read_cases(source):
        cid = f"line-{line}"
        if err is None and not isinstance(raw, dict):
            err = f"expected a mapping (a JSON object), got {type(raw).__name__}"
        if err is None and raw.get("id") is not None:
            cid = str(raw["id"])
        if cid in seen:
            raise ValueError(f"cases: duplicate id {cid!r} on lines {seen[cid]} and {line}")
        seen[cid] = line
        case = Case(id=cid, line=line, spec=raw if isinstance(raw, dict) else {})
        case.digest = digest(raw)
        if err is None:
            try:
                if "robot" not in raw:
                    raise ValueError("robot: missing")
                rk = robot_key(raw["robot"], base_dir)
                case.robot = build_robot(rk)
                check_case(kind, raw, case.robot)
                if kind == "plan" and "scene" in raw:  # parsed once here, by its key
                    sk = scene_key(raw["scene"], base_dir)
                    build_scene(sk)
                    case.spec = {**raw, "scene": json.loads(sk)}
                    if "urdf" in json.loads(rk):
                        case.spec["robot_urdf"] = json.loads(rk)
                case.group = rk
                if kind == "tune":  # one planned reference per task
                    case.group = json.dumps([rk, json.dumps(raw["trajectory"], sort_keys=True)])
            except (ValueError, TypeError) as exc:
                err = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if err is not None:
            case.error = f"line {line}: {err}"
        cases.append(case)
    return cases


def digest(raw: Any) -> str:
    """A short hash of a case's content (16 hex digits)."""
    text = json.dumps(raw, sort_keys=True, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def chunk(items: Sequence[Any], size: int) -> list[list[Any]]:
    """``items`` split into consecutive lists of at most ``size``."""
    size = max(1, int(size))
    return [list(items[i : i + size]) for i in range(0, len(items), size)]
