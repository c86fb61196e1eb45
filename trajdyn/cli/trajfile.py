"""trajectory.json: a ROS ``trajectory_msgs/JointTrajectory`` with trajdyn's extras,
written by ``trajdyn plan`` and read back by ``trajdyn tune --trajectory``.

Layout (see docs/formats.md)::

    {"joint_names": [...],
     "points": [{"positions": [...], "velocities": [...], "accelerations": [...],
                 "effort": [...], "time_from_start": {"sec": 0, "nanosec": 0}}, ...],
     "trajdyn": {"method": ..., "duration": ..., "dt": ..., "robot": ...,
                 "limits": {...}, "utilisation": {...}, ...,
                 "ppoly": {"breakpoints": [...], "coefficients": [...]}}}

``trajdyn.ppoly`` is the exact piecewise polynomial (scipy ``PPoly``: breakpoints
(m + 1,) in s, coefficients (k, m, n), highest power first); a reader that has
it rebuilds the planned trajectory exactly. A JointTrajectory without it (from
elsewhere) is read as the quintic Hermite interpolant of its points
(positions, velocities, accelerations; cubic Hermite without accelerations,
a cubic spline with positions only).
"""

from __future__ import annotations

import json
import os
from typing import Any

from trajdyn.cli._common import UserError


def write_json(traj: Any, path: str, *, dt: float, robot: Any, meta: dict) -> None:
    """``traj`` as trajectory.json: points every ``dt`` s with efforts from ``robot``."""
    doc = json.loads(traj.to_json(dt=dt, robot=robot))  # the exact ppoly included
    extra = doc.setdefault("trajdyn", {})
    extra["dt"] = dt
    extra.update(meta)
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1)
        fh.write("\n")


def read_json(path: str) -> tuple[Any, dict]:
    """A ``planners.Trajectory`` from trajectory.json, and its ``trajdyn`` extras."""
    from planners import Trajectory

    if not os.path.isfile(path):
        raise UserError(f"--trajectory: no such file: {path}")
    try:
        traj = Trajectory.from_json(path)
        with open(path, encoding="utf-8") as fh:
            extra = json.load(fh).get("trajdyn") or {}
    except ValueError as exc:
        raise UserError(f"--trajectory {path}: {exc}") from None
    traj.info["source"] = path
    return traj, extra
