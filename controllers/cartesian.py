"""A Cartesian reference for the task-space controllers: ``ToolReference``.

A ``planners.CartesianPath`` is timed here by its segments' arc length ``u``
(m along a line or an arc, rad for a pure turn, the joint-space length of a
joint move), as MoveIt Pilz's LIN and CIRC time theirs: per segment, rest to
rest, a trapezoid in speed whose ramps are quintic smoothsteps,

    ramp up (0 <= tau <= Ta):  u' = v sigma(tau / Ta),  sigma(x) = 10x^3 - 15x^4 + 6x^5,

so the acceleration is continuous and peaks at ``1.875 v / Ta`` (``Ta`` is set
so that this is the acceleration limit), a cruise at ``v``, and the mirror
ramp down. A segment too short to reach ``v`` peaks at
``v = sqrt(L a / 1.875)`` with no cruise.

The tool reference comes from the segment geometry at ``u(t)``, not from the
joint path: pose ``G(u)``, twist ``G'(u) u'`` and acceleration
``G''(u) u'^2 + G'(u) u''`` (world frame, linear rows first; ``G'`` the
geometry's twist per unit arc length). On a joint move it is ``fkine``, ``J qd``
and ``J qdd + Jdot qd`` of the joint line. The joint reference (for the
posture task and the joint limits) is the path's own ``q(s)`` at the ``s``
whose arc length is ``u`` (the path's parameter is the smoothstep of ``u``,
inverted here) and its exact time derivatives (``ToolReference._joint``: the
chain rule through the inverse, well conditioned up to the junctions, where
``du/ds = 0``). The joint reference's tool is the geometric one to the path's
tolerance (``CartesianPath.tolerance``).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

import trajdyn as td

_RAMP_PEAK = 1.875  # max sigma' of the quintic smoothstep (at x = 1/2)


class ToolSample(NamedTuple):
    """The tool reference at the sampled times: ``pose`` (N, 4, 4) or (4, 4), ``twist`` and
    ``acceleration`` (N, 6) or (6,) (m/s, rad/s; m/s^2, rad/s^2; world frame, linear first)."""

    pose: np.ndarray
    twist: np.ndarray
    acceleration: np.ndarray


class JointSample(NamedTuple):
    """The joint reference: ``q``, ``qd``, ``qdd`` (N, n) or (n,)."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


def _smoothstep(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """sigma, sigma' and the integral of sigma from 0, at x in [0, 1]."""
    x2 = x * x
    return (
        x2 * x * (10 - 15 * x + 6 * x2),
        30 * x2 * (1 - x) ** 2,
        x2 * x2 * (2.5 - 3 * x + x2),
    )


class ToolReference:
    """``path`` (a ``planners.CartesianPath``) timed at tool ``speed`` and ``acceleration``.

    ``speed`` (m/s, > 0) and ``acceleration`` (m/s^2, > 0) bound each segment's
    arc-length rate (rad/s and rad/s^2 on a pure turn or a joint move); see the
    module docstring for the profile. As a trajectory for ``controllers.simulate``:
    ``duration`` (s) and ``sample(t) -> JointSample`` (q, qd, qdd of the path,
    (n,) or (N, n)); the tool: ``tool_sample(t) -> ToolSample``; ``robot`` is the
    path's robot (its tool frame the path's). Times outside [0, duration] give
    the end (or start) at rest. ``segment_times`` (K + 1,): the segment ends (s);
    ``peak_speed`` (K,): the speed each segment reaches.
    """

    def __init__(self, path: Any, speed: float, acceleration: float) -> None:
        segs = getattr(path, "_segments", None)
        if segs is None or not hasattr(path, "ss_waypoints") or not hasattr(path, "robot"):
            raise ValueError(f"path: expected a planners.CartesianPath, got {type(path).__name__}")
        for name, v in (("speed", speed), ("acceleration", acceleration)):
            if isinstance(v, bool) or not (isinstance(v, int | float) and np.isfinite(v) and v > 0):
                raise ValueError(f"{name}: expected a positive finite number, got {v!r}")
        self.path = path
        self.robot = path.robot
        self.speed, self.acceleration = float(speed), float(acceleration)
        lengths = np.diff(np.asarray(path.ss_waypoints, dtype=float))
        v = np.minimum(self.speed, np.sqrt(lengths * self.acceleration / _RAMP_PEAK))
        ramp = _RAMP_PEAK * v / self.acceleration
        cruise = np.maximum(lengths - v * ramp, 0.0) / v
        self._L, self._v, self._Ta, self._Tc = lengths, v, ramp, cruise
        self.peak_speed = v
        self.segment_times = np.concatenate([[0.0], np.cumsum(2 * ramp + cruise)])

    @property
    def duration(self) -> float:
        return float(self.segment_times[-1])

    def arc_length(self, t: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(segment index, u, u', u'') at times ``t`` (N,): the time law."""
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        k = np.clip(np.searchsorted(self.segment_times, t, side="right") - 1, 0, self._L.size - 1)
        tau = t - self.segment_times[k]
        L, v, Ta, Tc = self._L[k], self._v[k], self._Ta[k], self._Tc[k]
        T = 2 * Ta + Tc
        up, down = tau < Ta, tau > Ta + Tc
        s_up, d_up, i_up = _smoothstep(np.clip(tau / Ta, 0, 1))
        s_dn, d_dn, i_dn = _smoothstep(np.clip((T - tau) / Ta, 0, 1))
        u = np.where(up, v * Ta * i_up, np.where(down, L - v * Ta * i_dn, v * (tau - Ta / 2)))
        ud = np.where(up, v * s_up, np.where(down, v * s_dn, v))
        udd = np.where(up, v * d_up / Ta, np.where(down, -v * d_dn / Ta, 0.0))
        return k, np.clip(u, 0.0, L), ud, udd

    def _at(self, t: Any) -> tuple[JointSample, ToolSample]:
        scalar = np.ndim(t) == 0
        k, u, ud, udd = self.arc_length(t)
        path, robot = self.path, self.robot
        n, N = robot.n, u.size
        q, qd, qdd = np.zeros((N, n)), np.zeros((N, n)), np.zeros((N, n))
        pose, tw, acc = np.zeros((N, 4, 4)), np.zeros((N, 6)), np.zeros((N, 6))
        for j in np.unique(k):
            m = k == j
            seg = path._segments[j]
            L = self._L[j]
            if isinstance(seg, np.ndarray):  # a joint move: the straight joint line
                qa, qb = path._joint_ends[j]
                dq = (qb - qa) / L
                q[m] = qa + np.outer(u[m], dq)
                qd[m] = np.outer(ud[m], dq)
                qdd[m] = np.outer(udd[m], dq)
                pose[m] = td.fkine(robot, q[m])
                J = td.jacobian(robot, q[m]).reshape(-1, 6, n)
                tw[m] = np.einsum("kij,kj->ki", J, qd[m])
                acc[m] = np.einsum("kij,kj->ki", J, qdd[m]) + td.jacobian_dot(
                    robot, q[m], qd[m]
                ).reshape(-1, 6)
                continue
            pose[m] = seg.pose(u[m])
            g1, g2 = seg.twist(u[m])
            tw[m] = g1 * ud[m, None]
            acc[m] = g2 * ud[m, None] ** 2 + g1 * udd[m, None]
            q[m], qd[m], qdd[m] = self._joint(j, u[m], ud[m], udd[m], g1)
        js, ts = JointSample(q, qd, qdd), ToolSample(pose, tw, acc)
        if scalar:
            js = JointSample(*(x[0] for x in js))
            ts = ToolSample(*(x[0] for x in ts))
        return js, ts

    def _joint(self, j: int, u: np.ndarray, ud: np.ndarray, udd: np.ndarray, g1: np.ndarray):
        """q, qd, qdd (N, n) on line or arc segment ``j`` at its arc lengths ``u`` (N,).

        The path's own law ``u = L sigma(x)``, ``x = (s - s_j) / L`` (a smoothstep between
        rests, straight through a tangent junction: ``CartesianPath.path_position``):
        ``sd = u' / sigma'``, ``qd = q_u u'`` where
        ``q_u = p'(s) / sigma'(x)``, and ``qdd = p''(s) sd^2 + q_u (u'' - sigma''(x) sd^2 / L)``
        (the bracket is ``sigma' sdd``, of the order of ``u''``: no cancellation).
        Where ``sigma'`` vanishes (within 1e-9 of a junction, at rest to ~1e-10) ``q_u``
        is its limit, ``J^+ G'(u)``, the path's own derivative at its junction samples.
        """
        path, L = self.path, self._L[j]
        s, sg1, sg2 = path.path_position(j, u)
        sg2 = sg2 * L
        q = path(s)
        ok = sg1 > 1e-9
        sd = np.where(ok, ud / np.where(ok, sg1, 1.0), 0.0)
        q_u = path(s, 1) / np.where(ok, sg1, 1.0)[:, None]
        if not ok.all():
            Jp = np.linalg.pinv(td.jacobian(self.robot, q[~ok]).reshape(-1, 6, self.robot.n))
            q_u[~ok] = np.einsum("kij,kj->ki", Jp, g1[~ok])
        qd = q_u * ud[:, None]
        qdd = path(s, 2) * (sd * sd)[:, None] + q_u * (udd - sg2 * sd * sd / L)[:, None]
        return q, qd, qdd

    def sample(self, t: Any) -> JointSample:
        """The joint reference at ``t`` (s, scalar or (N,)): q, qd, qdd ((n,) or (N, n))."""
        return self._at(t)[0]

    def tool_sample(self, t: Any) -> ToolSample:
        """The tool reference at ``t`` (s, scalar or (N,)): pose, twist, acceleration."""
        return self._at(t)[1]
