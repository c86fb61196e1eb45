"""Tool poses as rows (a pose file, a sweep case) to ``CartesianPath`` segments.

A row is a mapping: ``position`` (x, y, z in m) and the orientation as a
``quaternion`` (x, y, z, w, ROS order, unit norm within 1e-6) or ``rpy``
(roll, pitch, yaw, ``R = Rz(yaw) Ry(pitch) Rx(roll)`` as URDF writes it, in
``units``: "deg" or "rad"); ``kind``: the segment that reaches the row's pose
(``line``, default; ``arc`` with its ``via`` point (x, y, z in m); ``joint``, a
joint-space move to the IK of the pose), the first row being the start (kind
``start`` or none); ``blend`` (m): the radius rounding the corner at the row's
pose (``CartesianPath``'s blend at the segment's end).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

import trajdyn as td

KINDS = ("start", "line", "arc", "joint")
FIELDS = ("position", "quaternion", "rpy", "kind", "blend", "via")


@dataclass(frozen=True)
class PoseRow:
    """One row: ``kind`` (one of ``KINDS``), ``T`` (4, 4) the tool pose, ``via`` (3,) for
    an arc, ``blend`` (m) or None, ``where`` (how messages name the row)."""

    kind: str
    T: np.ndarray
    via: np.ndarray | None
    blend: float | None
    where: str


def rpy_matrix(rpy: Any) -> np.ndarray:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` (3, 3) of (roll, pitch, yaw) in rad."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp = math.cos(r), math.sin(r), math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def quat_matrix(q: Any, where: str = "quaternion") -> np.ndarray:
    """The rotation of a unit quaternion (x, y, z, w); a norm off 1 by more than 1e-6
    raises ``ValueError`` (a typo, not a rotation)."""
    x, y, z, w = (float(v) for v in q)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if abs(norm - 1.0) > 1e-6:
        raise ValueError(
            f"{where}: quaternion {[x, y, z, w]} is not a unit quaternion (norm {norm:.6g})"
        )
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_quat(R: np.ndarray) -> list[float]:
    """(x, y, z, w) of a rotation (3, 3), w >= 0."""
    w = math.sqrt(max(0.0, 1 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + R[0, 0] - R[1, 1] - R[2, 2])) / 2, R[2, 1] - R[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - R[0, 0] + R[1, 1] - R[2, 2])) / 2, R[0, 2] - R[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - R[0, 0] - R[1, 1] + R[2, 2])) / 2, R[1, 0] - R[0, 1])
    return [x, y, z, w]


def numbers(value: Any, count: int, where: str) -> list[float]:
    """``count`` finite numbers (a list or tuple), else ``ValueError`` naming ``where``."""
    if not isinstance(value, list | tuple) or len(value) != count:
        raise ValueError(f"{where}: expected {count} numbers, got {value!r}")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ValueError(f"{where}: {v!r} is not a finite number")
    return [float(v) for v in value]


def pose_row(entry: Any, k: int, where: str, units: str | None) -> PoseRow:
    """Row ``k`` (0: the start) from its mapping; see the module docstring."""
    if not isinstance(entry, dict):
        raise ValueError(f"{where}: expected a mapping (position, quaternion or rpy, ...)")
    extra = sorted(set(entry) - set(FIELDS))
    if extra:
        raise ValueError(f"{where}: unknown field(s) {extra}; expected some of {list(FIELDS)}")
    if "position" not in entry:
        raise ValueError(f"{where}: a 'position' (x, y, z in m) is needed")
    T = np.eye(4)
    T[:3, 3] = numbers(entry["position"], 3, f"{where}: position")
    if ("quaternion" in entry) == ("rpy" in entry):
        raise ValueError(f"{where}: give the orientation as 'quaternion' or as 'rpy' (one)")
    if "rpy" in entry:
        a = numbers(entry["rpy"], 3, f"{where}: rpy")
        if units not in ("deg", "rad"):
            raise ValueError(f"{where}: rpy: say the units of its angles (deg or rad)")
        T[:3, :3] = rpy_matrix(np.deg2rad(a) if units == "deg" else a)
    else:
        T[:3, :3] = quat_matrix(numbers(entry["quaternion"], 4, f"{where}: quaternion"), where)
    kind = entry.get("kind") or ("start" if k == 0 else "line")
    kind = "arc" if kind == "arc-via" else kind
    if kind not in KINDS:
        raise ValueError(f"{where}: kind {kind!r}: expected line, arc or joint")
    if k == 0 and kind != "start":
        raise ValueError(f"{where}: the first row is the start pose (kind start or none)")
    if k > 0 and kind == "start":
        raise ValueError(f"{where}: only the first row is the start")
    via = None
    if kind == "arc":
        if entry.get("via") is None:
            raise ValueError(f"{where}: an arc needs its 'via' point (x, y, z in m)")
        via = np.array(numbers(entry["via"], 3, f"{where}: via"))
    elif entry.get("via") is not None:
        raise ValueError(f"{where}: 'via' belongs to an arc row, this one is {kind}")
    blend = entry.get("blend")
    if blend is not None:
        if (
            isinstance(blend, bool)
            or not isinstance(blend, int | float)
            or not (math.isfinite(blend) and blend >= 0)
        ):
            raise ValueError(f"{where}: blend: expected a radius >= 0 m, got {blend!r}")
        blend = float(blend)
    return PoseRow(kind, T, via, blend, where)


def parse_rows(entries: Any, units: str | None, where: Any = None) -> list[PoseRow]:
    """The rows of ``entries`` (a list of mappings); ``where(k)`` names row k (default
    ``"pose {k + 1}"``). At least the start and one more."""
    if not isinstance(entries, list) or len(entries) < 2:
        raise ValueError("poses: expected a list of a start pose and at least one more row")
    name = where or (lambda k: f"pose {k + 1}")
    return [pose_row(e, k, name(k), units) for k, e in enumerate(entries)]


def start_configuration(robot: Any, row: PoseRow, seed: Any, tool: Any = None) -> np.ndarray:
    """The IK of the start row's pose from ``seed`` (n,), on its branch; out of reach
    raises ``ValueError`` with the residual."""
    sol = td.ik(robot, row.T, q0=np.asarray(seed, dtype=float), tool=tool)
    if not np.all(sol.ok):
        raise ValueError(
            f"{row.where}: the start pose is out of reach (IK residual "
            f"{float(sol.position_error):.3g} m, {float(sol.orientation_error):.3g} rad)"
        )
    return np.asarray(sol.q, dtype=float)


def segments(robot: Any, rows: list[PoseRow], q0: np.ndarray, tool: Any = None) -> list:
    """The ``CartesianPath`` segments of the rows after the start. A joint row's target
    is the IK of its pose from the previous joint row's configuration (or ``q0``)."""
    out: list = []
    q_prev = q0
    for row in rows[1:]:
        if row.kind == "joint":
            sol = td.ik(robot, row.T, q0=q_prev, tool=tool)
            if not np.all(sol.ok):
                raise ValueError(
                    f"{row.where}: the pose is out of reach (IK residual "
                    f"{float(sol.position_error):.3g} m, {float(sol.orientation_error):.3g} rad)"
                )
            q_prev = np.asarray(sol.q, dtype=float)
            seg: tuple = ("joint", q_prev)
        elif row.kind == "arc":
            seg = ("arc", row.via, row.T)
        else:
            seg = ("line", row.T)
        out.append(seg if row.blend is None else (*seg, row.blend))
    return out


def rename_segments(message: str, rows: list[PoseRow], prefix: str = "") -> str:
    """A ``CartesianPath`` message with ``segments[k]`` said as the row that ends segment
    k (``prefix`` stripped from the row's name)."""
    import re

    def name(m: re.Match) -> str:
        return rows[int(m.group(1)) + 1].where.removeprefix(prefix)

    return re.sub(r"segments\[(\d+)\]", name, message)
