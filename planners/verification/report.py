"""Dense re-sampling of a trajectory against limits: peak utilisation and violations."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from planners.clearance import ClearanceReport, clearance_check
from planners.limits import KINDS, Limits, joint_label, unit
from planners.trajectory import Trajectory
from planners.verification.exact import (
    KIN_RTOL,
    TORQUE_RTOL,
    accel_jumps,
    default_samples,
    samples_per_piece,
    verify,
)
from planners.verification.tool import path_deviation, tool_report


@dataclass(frozen=True)
class Violation:
    """One limit exceeded: ``kind`` (``"torque"``, ...), ``joint`` index (from 0; the
    message counts from 1 and names the joint: ``joint_name``), the ``time``
    (s) of the worst sample, its ``value``, the ``limit`` it crossed and the
    ``utilisation`` (value / limit, > 1)."""

    kind: str
    joint: int
    time: float
    value: float
    limit: float
    utilisation: float
    joint_name: str = ""

    def __str__(self) -> str:
        return (
            f"{self.kind} of {joint_label(self.joint, self.joint_name)} reaches "
            f"{self.value:.6g} {unit(self.kind)} at t = {self.time:.6g} s, "
            f"limit {self.limit:.6g} ({self.utilisation:.4%})"
        )


@dataclass(frozen=True)
class ToolViolation(Violation):
    """A tool limit exceeded (``kind`` one of ``planners.limits.TOOL_KINDS``, ``joint``
    -1): the norm ``value`` at ``time``, or its bound between samples."""

    def __str__(self) -> str:
        return (
            f"{self.kind} reaches {self.value:.6g} {unit(self.kind)} at t = {self.time:.6g} s, "
            f"limit {self.limit:.6g} ({self.utilisation:.4%})"
        )


@dataclass(frozen=True)
class CheckReport:
    """What ``check`` found.

    ``utilisation[kind]``: (n,) peak |value| / limit per joint (for a (lower,
    upper) pair, value / upper or value / lower, whichever is larger);
    ``peak_time[kind]``: (n,) the times of those peaks; ``violations``: every
    (kind, joint) whose utilisation exceeds 1 + ``rtol``; ``samples``: the
    number of times evaluated. ``kind`` covers the given limits and
    ``"position"`` (the robot's ``qlim``, where finite); a tool limit's entry is
    (1,) (a norm). ``extra``: ``"tool_bound"`` (each tool limit's utilisation
    bound between samples), ``"deviation"`` ((m, rad) from a path's geometry).
    ``clearance``: with a scene, what ``planners.clearance_check`` proved (``None``
    without one).
    """

    utilisation: dict[str, np.ndarray]
    peak_time: dict[str, np.ndarray]
    violations: list[Violation]
    samples: int
    rtol: float
    extra: dict = field(default_factory=dict)
    clearance: ClearanceReport | None = None

    @property
    def ok(self) -> bool:
        """No limit exceeded, and with a scene the clearance proven at every time."""
        return not self.violations and (self.clearance is None or self.clearance.ok)

    @property
    def peak(self) -> float:
        """The largest utilisation over all joints and limits."""
        vals = [float(np.max(u)) for u in self.utilisation.values() if u.size]
        return max(vals) if vals else 0.0

    def worst(self) -> Violation | None:
        return max(self.violations, key=lambda v: v.utilisation) if self.violations else None

    def summary(self) -> dict:
        return {
            "ok": self.ok,
            "samples": self.samples,
            "utilisation": {k: v.tolist() for k, v in self.utilisation.items()},
            "violations": [str(v) for v in self.violations],
            **({"clearance": str(self.clearance)} if self.clearance is not None else {}),
        }

    def __str__(self) -> str:
        lines = [f"check: {self.samples} samples, {'ok' if self.ok else 'VIOLATED'}"]
        for k, u in self.utilisation.items():
            lines.append(f"  {k:12s} peak " + " ".join(f"{x:7.3%}" for x in u))
        lines += [f"  ! {v}" for v in self.violations]
        if self.clearance is not None:
            lines.append(f"  {self.clearance}")
        return "\n".join(lines)


def check(
    robot: Any,
    trajectory: Trajectory,
    limits: Limits,
    samples: int | None = None,
    rtol: float = TORQUE_RTOL,
    kin_rtol: float = KIN_RTOL,
    *,
    scene: Any = None,
    clearance: float = 0.005,
    geometry: Any = None,
    path: Any = None,
) -> CheckReport:
    """Measure ``trajectory`` against ``limits`` with the exact verifier
    (``planners.verification.exact``).

    Position (the robot's ``qlim``, where finite), velocity, acceleration and
    jerk: the exact extremes of every polynomial piece (from the roots of its
    derivative), violated above ``1 + kin_rtol``. Torque (``trajdyn.rne`` on
    ``robot``, friction and motor inertia included; ``robot`` may be ``None``
    when ``limits`` has no torque limit): about ``samples`` evaluations (default
    ``default_samples``: at least 10x the planner's grid) spread over the
    pieces, split where a joint velocity changes sign and evaluated with the
    one-sided friction of the motion there, with an error bound between
    samples; violated where the sampled torque or the bound exceeds
    ``1 + rtol``. With a jerk limit, an acceleration jump at a breakpoint counts
    as an infinite jerk. Tool limits (``planners.verification.tool``): the norms
    of the tool's velocity and acceleration on the same density, violated where
    the sampled norm or its bound between samples exceeds ``1 + rtol``; the tool
    frame is ``trajectory.info["tool"]`` where the planner put it, else
    ``robot.tool``. ``path``: a ``planners.CartesianPath`` the trajectory
    follows: its deviation from the geometry goes in ``extra["deviation"]``.
    ``scene`` (a ``planners.Scene``): also prove that the robot keeps
    ``clearance`` (m) from every obstacle between samples too
    (``planners.clearance_check``, with the robot's ``geometry``: default capsules
    along its links). Returns a ``CheckReport``.
    """
    n = trajectory.n
    if not isinstance(limits, Limits):
        raise ValueError(f"limits: expected planners.Limits, got {type(limits).__name__}")
    limits.check_n(n)
    if limits.torque is not None and robot is None:
        raise ValueError("robot: needed to check torque limits")
    if robot is not None and robot.n != n:
        raise ValueError(f"robot has {robot.n} joints, trajectory {n}")
    if samples is None:
        samples = default_samples(trajectory)
    samples = int(samples)
    if samples < 2:
        raise ValueError(f"samples: expected at least 2, got {samples}")
    ver = verify(robot, trajectory, limits, per_piece=samples_per_piece(trajectory, samples))
    violations: list[Violation] = []
    extra: dict = {}
    names = tuple(trajectory.joint_names)
    for kind in ("position", *KINDS):
        if kind not in ver.util:
            continue
        u = ver.util[kind]
        tol = rtol if kind == "torque" else kin_rtol
        for j in np.flatnonzero(u > 1.0 + tol):
            val = float(ver.value[kind][j])
            if kind == "position":
                ql = np.asarray(robot.qlim, dtype=float)[j]
                lim = ql[1] if val >= ql.mean() else ql[0]
            else:
                lo, hi = limits.bounds(kind, n)
                lim = hi[j] if val >= 0 else lo[j]
            violations.append(
                Violation(
                    kind, int(j), float(ver.time[kind][j]), val, float(lim), float(u[j]), names[j]
                )
            )
    if "jerk" in ver.util:
        extra["accel_jump"] = accel_jumps(trajectory)[0]
    util = {k: ver.util[k] for k in ("position", *KINDS) if k in ver.util}
    peak_t = {k: ver.time[k] for k in util}
    if limits.tool_given():
        if robot is None:
            raise ValueError("robot: needed to check tool limits")
        frame = trajectory.info.get("tool")
        kin = robot if frame is None else replace(robot, tool=np.asarray(frame, dtype=float))
        per = max(3, samples_per_piece(trajectory, samples) | 1)
        bounds = {}
        for kind, (u, b, t, _) in tool_report(kin, trajectory, limits, per).items():
            util[kind], peak_t[kind], bounds[kind] = np.array([u]), np.array([t]), b
            if max(u, b) > 1.0 + rtol:
                lim = getattr(limits, kind)
                violations.append(ToolViolation(kind, -1, t, max(u, b) * lim, lim, max(u, b)))
        extra["tool_bound"] = bounds
    if path is not None:
        extra["deviation"] = path_deviation(path)
    count = ver.samples or 2 * (len(trajectory.pp.x) - 1)
    proof = None
    if scene is not None:
        if robot is None:
            raise ValueError("robot: needed to check the clearance from a scene")
        proof = clearance_check(robot, trajectory, scene, clearance, geometry=geometry)
    return CheckReport(util, peak_t, violations, int(count), rtol, extra, proof)
