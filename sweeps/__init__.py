"""Planning and tuning sweeps over many cases, on one machine or a Dask cluster.

``sweeps.plan(cases, out=...)`` and ``sweeps.tune(cases, out=...)`` run every
case and return a ``SweepResult`` whose ``records`` are one per case, in input
order. Work goes to a ``LocalCluster`` on 127.0.0.1 (2 worker processes; tiny
sweeps run in-process), to an existing scheduler with ``scheduler="tcp://..."``
or to a given ``client=``; see ``sweeps.engine``. ``trajdyn sweep plan|tune
CASES_FILE`` (``python -m sweeps``) is the command line (``sweeps.cli``).

Cases file: JSON lines (one object per line; blank and ``#`` lines skipped),
a JSON list or a YAML list. Each case may give ``id`` (default
``line-<n>``, n its line), and:

- ``robot``: a model name as ``trajdyn --robot`` takes it
  (``trajdyn.robot_specs``: ``puma560``, ``puma`` = Puma 560 with its drives'
  torque limits, ``ur5``, ``panda``, ``planar2r``, ``planar3r``, ``arm7``), a
  ``.urdf`` path (relative to the cases file) or ``{"model": name, "args":
  {...}, "fixed_joints": [...]}`` / ``{"urdf": path, "fixed_joints": [...], ...}``;
- planning: ``waypoints`` (K, n) rad; ``limits`` ``{"velocity": [...],
  "acceleration": ..., "jerk": ..., "torque": ..., "from_robot": bool,
  "scale": {...}}`` (``planners.limit_specs``: each a number, an (n,) list, a
  [lower, upper] pair or {"lower", "upper"}; absent: the robot's own limits); ``method``
  (``time_optimal`` default, ``jerk_limited``, ``optimal``); ``options``
  (keyword options of that planner, e.g. ``{"gridpoints": 30}``); ``output``:
  ``summary`` (default), ``pp`` (the exact piecewise polynomial) or
  ``points`` (ROS JointTrajectory points every ``output_dt`` s); instead of
  ``waypoints``, ``poses``: ``{"rows": [...], "start": [...], "units", "tool",
  "tool_speed", "tool_acceleration"}`` (``planners.cartesian.pose_rows`` rows from
  ``start``, time-optimal with those tool limits, as ``trajdyn plan --poses``);
  ``scene`` (waypoint cases, every method): plan around obstacles, a MoveIt
  planning-scene YAML path (relative to the cases file), ``{"file": path,
  "frames": {name: {"position", "orientation"}}, "base_frame": name}`` or a
  list of obstacles ``{"name", "type" (box, sphere, cylinder, capsule),
  "dimensions", "position", "orientation"}``; ``clearance`` (m, default
  0.005): proven between samples (the result's ``clearance``); a URDF
  robot's ``<collision>`` shapes, a model's capsules;
- tuning: ``trajectory`` (a planning part as above, or ``{"quintic": {"q0",
  "q1", "T", "hold"}}``), ``controller`` (``joint_qp``, the default as for
  ``trajdyn tune``, ``computed_torque``, ``pd_gravity``), ``gains`` (``{"wn", "zeta"}`` or any
  ``controllers.tune.gains`` spec, ``integral`` included, or ``{"Kp", "Kd"}``
  with an optional ``"Ki"``; a list of them is a candidate set), ``integral``
  (``"auto"``, the default as for ``trajdyn tune``: each PD candidate and its
  PID twin with its third pole at ``integral_ratio`` x wn, default 0.5;
  ``false``: the candidates as given; ``true``: the PID twins only),
  ``variant`` (``"nominal"``, ``"all"`` = ``plant_variations``, its payload
  20 % of the robot's moving mass, ``{"payload": kg, "mass": x, "friction": x}`` or a list), ``dt``,
  ``t_final``, ``tau_max``, ``noise``, ``seed``, ``max_error`` (the tracking
  bound of a feasible candidate, rad; default none). Each case is one
  ``controllers.tune.robust`` run (its result: the pick's ``gains`` with
  ``Kp``, ``Kd`` and ``Ki``, null without integral action, ``integral``,
  ``integral_note``, the summary and the rows); when every candidate diverged
  the case is ``infeasible`` with ``limit: "diverged"``.

A URDF with gripper joints: lock them as ``trajdyn --fix-joint`` does, with
``{"urdf": path, "fixed_joints": ["finger_joint1", ...]}`` (or ``{name:
position}``). Waypoints (and quintic ends) outside the joint limits make the
case an ``error`` (it is wrong as written), before any planning.

Results file: one JSON object per line and case: ``id``, ``line``, ``case``
(a hash of the case's content), ``status`` (``ok`` | ``infeasible`` |
``error``), then ``result`` (ok) or ``error`` (the message; ``line N: ...``
for a malformed case; infeasible cases add ``limit``, ``joint`` (counted
from 1) with ``joint_name``, and ``where``),
``elapsed_s`` (wall time of the case's compute, s) and ``cpu_s`` (CPU time
the computing thread got; below ``elapsed_s`` when the cores are shared). A
rerun with the same ``out`` skips the ids already ``ok`` or ``infeasible``
whose content is unchanged and runs the rest (errors and edited cases
included); before it appends anything it drops the lines it will recompute, so
the file holds one line per case even while a sweep runs or after one is
interrupted.
"""

from __future__ import annotations

from typing import Any

from sweeps.cases import Case, load_cases
from sweeps.engine import SweepResult, choose_group_size, local_cluster, read_results, sweep


def plan(cases: Any, **kwargs: Any) -> SweepResult:
    """A planning sweep: ``sweep("plan", cases, **kwargs)``."""
    return sweep("plan", cases, **kwargs)


def tune(cases: Any, **kwargs: Any) -> SweepResult:
    """A tuning sweep: ``sweep("tune", cases, **kwargs)``."""
    return sweep("tune", cases, **kwargs)


__all__ = [
    "Case",
    "SweepResult",
    "choose_group_size",
    "load_cases",
    "local_cluster",
    "plan",
    "read_results",
    "sweep",
    "tune",
]
