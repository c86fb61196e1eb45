"""The one trajectory type every planner returns and everything downstream consumes.

A ``Trajectory`` is a piecewise polynomial in time, q(t) for t in [0, duration]
(scipy ``PPoly`` with breakpoints ``pp.x`` and coefficients of shape
(degree + 1, pieces, n)). Every planner's output fits that form exactly: toppra's
and the optimal-control planner's splines, ruckig's cubic jerk phases.
"""

from __future__ import annotations

import csv
import functools
import io
import json
import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from scipy.interpolate import PPoly


class Sample(NamedTuple):
    """Joint positions, velocities, accelerations and jerks at the sampled times.

    Each is (T, n) for an array of T times, or (n,) for a scalar time (rad, rad/s,
    rad/s^2, rad/s^3; m... for prismatic joints).
    """

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    jerk: np.ndarray


@dataclass(frozen=True)
class Trajectory:
    """q(t) as a piecewise polynomial; ``sample(t)`` is vectorised over times.

    ``pp``: a ``scipy.interpolate.PPoly`` of vector value (n,), starting at t = 0.
    ``joint_names``: n names. ``method``: which planner made it. ``info``: the
    planner's report (free-form, JSON-serialisable).
    """

    pp: PPoly
    joint_names: tuple[str, ...]
    method: str = ""
    info: dict = field(default_factory=dict, compare=False)
    _derivs: tuple = field(default=(), init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.pp, PPoly):
            raise ValueError(f"pp: expected a scipy PPoly, got {type(self.pp).__name__}")
        c = np.asarray(self.pp.c)
        if c.ndim != 3:
            raise ValueError(f"pp: coefficients must be (k, m, n), got shape {c.shape}")
        if not np.all(np.isfinite(c)):
            raise ValueError("pp: coefficients contain NaN or infinite values")
        if abs(self.pp.x[0]) > 1e-12:
            raise ValueError(f"pp: must start at t = 0, starts at {self.pp.x[0]}")
        names = tuple(self.joint_names)
        if len(names) != c.shape[2]:
            raise ValueError(f"joint_names: expected {c.shape[2]} names, got {len(names)}")
        object.__setattr__(self, "joint_names", names)

    def derivatives(self) -> tuple:
        """The PPolys of qd, qdd and jerk (``None`` below degree 3), built on first use."""
        if not self._derivs:
            d1 = self.pp.derivative(1)
            d2 = d1.derivative(1)
            d3 = d2.derivative(1) if self.pp.c.shape[0] > 3 else None
            object.__setattr__(self, "_derivs", (d1, d2, d3))
        return self._derivs

    @property
    def n(self) -> int:
        return len(self.joint_names)

    @property
    def duration(self) -> float:
        """Total time (s)."""
        return float(self.pp.x[-1])

    @property
    def breakpoints(self) -> np.ndarray:
        """Times (s) where the polynomial pieces join, shape (m + 1,)."""
        return np.asarray(self.pp.x)

    def sample(self, t: Any) -> Sample:
        """Positions, velocities, accelerations, jerks at times ``t`` (scalar or (T,)).

        Outside [0, duration] the trajectory holds its end state: after the end
        the final position with velocity, acceleration and jerk zero, before 0
        the start position likewise (a controller tracking a held reference
        must not see the last piece's acceleration). At t = 0 and t = duration
        themselves the values are the exact one-sided ones of the first and
        last piece. Jerk is zero where the pieces are cubic or lower.
        """
        t_arr = np.asarray(t, dtype=float)
        if not np.all(np.isfinite(t_arr)):
            raise ValueError("t: contains NaN or infinite values")
        tc = np.clip(t_arr, 0.0, self.duration)
        d1, d2, d3 = self.derivatives()
        q, qd, qdd = self.pp(tc), d1(tc), d2(tc)
        jerk = d3(tc) if d3 is not None else np.zeros_like(q)
        held = (t_arr < 0.0) | (t_arr > self.duration)
        if np.any(held):
            for x in (qd, qdd, jerk):
                x[held] = 0.0
        return Sample(q, qd, qdd, jerk)

    def to_html(
        self, path: Any, robot: Any, *, scene: Any = None, limits: Any = None, **options: Any
    ) -> Any:
        """This trajectory's 3-D page, one offline HTML file (``planners.viewer.write_html``:
        the arm, a time slider, the tool path, the scene, the limits' utilisation)."""
        from planners.viewer import write_html

        return write_html(path, self, robot, scene=scene, limits=limits, **options)

    def at_time(self, t: float) -> Sample:
        """ruckig-style alias of ``sample`` for one time."""
        return self.sample(float(t))

    def torques(self, robot: Any, t: Any) -> np.ndarray:
        """Joint torques along the trajectory at times ``t``: ``trajdyn.rne`` with the
        robot's friction, motor inertia and gravity; (T, n) or (n,)."""
        import trajdyn

        q, qd, qdd, _ = self.sample(t)
        return trajdyn.rne(robot, q, qd, qdd)

    def piece_samples(self, per_piece: int, orders: int = 4) -> tuple[np.ndarray, Sample]:
        """Samples evaluated piece by piece, both ends of every piece included.

        Each polynomial piece is sampled at ``per_piece`` (>= 2) equally spaced
        times with its own coefficients, so one-sided values at breakpoints
        (where accelerations of a time-optimal profile jump) are both seen.
        Returns times (P * per_piece,) and a ``Sample`` of (P * per_piece, n);
        with ``orders`` < 4 the higher derivatives are left as zeros. A velocity
        that vanishes at a piece's end (a joint coming to rest or starting) keeps
        the sign of the motion inside the piece, so sign-based Coulomb friction
        sees the one-sided limit, not the sign of a round-off residue.
        """
        per_piece = max(2, int(per_piece))
        x = np.asarray(self.pp.x)
        h = np.diff(x)
        theta = np.linspace(0.0, 1.0, per_piece)
        tau = h[:, None] * theta[None, :]  # (P, k)
        c = np.asarray(self.pp.c)  # (deg+1, P, n), highest power first
        zero = np.zeros((tau.size, self.n))
        vals = _poly_eval_orders(c, tau, min(orders, 4))  # (orders, n, P, k)
        if orders > 1 and per_piece > 2:
            _one_sided_rest(vals[1])
        # (T, n) views of joint-major memory: per-joint reductions and the dynamics
        # kernels (which read one joint at a time) run over contiguous rows
        out = [vals[order].reshape(self.n, -1).T if order < orders else zero for order in range(4)]
        t = (x[:-1, None] + tau).reshape(-1)
        return t, Sample(*out)

    def scaled(self, factor: float) -> Trajectory:
        """The same path ``factor`` times slower: q_new(t) = q(t / factor)."""
        k = float(factor)
        if not np.isfinite(k) or k <= 0:
            raise ValueError(f"factor: expected a positive number, got {factor}")
        c = np.asarray(self.pp.c)
        deg = c.shape[0] - 1
        powers = np.arange(deg, -1, -1, dtype=float)
        pp = PPoly(c / k ** powers[:, None, None], np.asarray(self.pp.x) * k)
        info = dict(self.info)
        info["time_scale"] = info.get("time_scale", 1.0) * k
        return Trajectory(pp, self.joint_names, self.method, info)

    def points(self, times: Any = None, dt: float | None = None, robot: Any = None) -> list[dict]:
        """ROS ``trajectory_msgs/JointTrajectoryPoint`` dictionaries.

        At ``times`` (s), or every ``dt`` s (end included), or by default at the
        breakpoints. ``effort`` from ``trajdyn.rne`` when ``robot`` is given,
        else empty. ``time_from_start`` as ROS 2 ``{"sec", "nanosec"}``.
        """
        t = self._times(times, dt)
        q, qd, qdd, _ = self.sample(t)
        eff = self.torques(robot, t) if robot is not None else None
        pts = []
        for i, ti in enumerate(t):
            sec = math.floor(ti)
            nsec = min(round((ti - sec) * 1e9), 999_999_999)
            pts.append(
                {
                    "positions": q[i].tolist(),
                    "velocities": qd[i].tolist(),
                    "accelerations": qdd[i].tolist(),
                    "effort": [] if eff is None else eff[i].tolist(),
                    "time_from_start": {"sec": int(sec), "nanosec": int(nsec)},
                }
            )
        return pts

    def to_json(
        self,
        path: Any = None,
        times: Any = None,
        dt: float | None = None,
        robot: Any = None,
    ) -> str:
        """A ROS ``trajectory_msgs/JointTrajectory`` as JSON (joint_names, points).

        Written to ``path`` when given; the JSON text is returned either way.
        The planner's ``method``, ``duration`` and the exact piecewise polynomial
        (``"ppoly"``: breakpoints (m + 1,), coefficients (k, m, n), highest power
        first) ride along under ``"trajdyn"``, so ``from_json`` gets this
        trajectory back exactly; ROS readers ignore the extra key.
        """
        doc = {
            "joint_names": list(self.joint_names),
            "points": self.points(times, dt, robot),
            "trajdyn": {
                "method": self.method,
                "duration": self.duration,
                "ppoly": {
                    "breakpoints": np.asarray(self.pp.x).tolist(),
                    "coefficients": np.asarray(self.pp.c).tolist(),
                },
            },
        }
        text = json.dumps(doc, indent=1)
        if path is not None:
            with open(path, "w", encoding="utf-8") as fh:
                fh.write(text)
        return text

    @classmethod
    def from_json(cls, source: Any) -> Trajectory:
        """A trajectory from ``to_json``'s output or any ROS JointTrajectory JSON.

        ``source``: a file path or the JSON text. With trajdyn's ``"ppoly"`` the
        planned trajectory comes back exactly; otherwise the points are joined by
        quintic Hermite pieces (positions, velocities, accelerations), cubic
        Hermite (no accelerations) or a cubic spline (positions only); ``info``
        then says ``"from_points"``. Raises ``ValueError`` saying what is wrong
        (malformed JSON, missing joint names or positions, times that do not
        increase).
        """
        text = str(source)
        if not text.lstrip().startswith("{"):
            try:
                with open(text, encoding="utf-8") as fh:
                    text = fh.read()
            except OSError as exc:
                raise ValueError(f"source: cannot read {source!r}: {exc.strerror}") from None
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"source: malformed JSON, line {exc.lineno}: {exc.msg}") from None
        if not isinstance(doc, dict) or "joint_names" not in doc or "points" not in doc:
            raise ValueError("source: expected a JointTrajectory with joint_names and points")
        names = tuple(str(x) for x in doc["joint_names"])
        extra = doc.get("trajdyn") or {}
        exact = extra.get("ppoly")
        try:
            if exact is not None:
                pp = PPoly(
                    np.asarray(exact["coefficients"], float),
                    np.asarray(exact["breakpoints"], float),
                )
                info = {"source": "ppoly"}
            else:
                pp = _from_points(doc["points"], len(names))
                info = {"source": "from_points"}
        except (KeyError, TypeError) as exc:
            raise ValueError(f"source: not a readable trajectory: {exc!r}") from None
        return cls(pp, names, str(extra.get("method", "from_json")), info)

    def to_csv(
        self,
        path: Any = None,
        times: Any = None,
        dt: float | None = None,
        robot: Any = None,
    ) -> str:
        """The same points as CSV: ``time_from_start``, then ``position_<joint>``,
        ``velocity_<joint>``, ``acceleration_<joint>`` and (with ``robot``)
        ``effort_<joint>`` columns, one row per point."""
        t = self._times(times, dt)
        q, qd, qdd, _ = self.sample(t)
        cols = [q, qd, qdd]
        heads = ["position", "velocity", "acceleration"]
        if robot is not None:
            cols.append(self.torques(robot, t))
            heads.append("effort")
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["time_from_start"] + [f"{h}_{j}" for h in heads for j in self.joint_names])
        for i, ti in enumerate(t):
            w.writerow([repr(float(ti))] + [repr(float(v)) for c in cols for v in c[i]])
        text = buf.getvalue()
        if path is not None:
            with open(path, "w", encoding="utf-8") as fh:
                fh.write(text)
        return text

    def _times(self, times: Any, dt: float | None) -> np.ndarray:
        if times is not None:
            t = np.atleast_1d(np.asarray(times, dtype=float))
            if t.ndim != 1 or t.size == 0:
                raise ValueError(f"times: expected a non-empty 1-D array, got shape {t.shape}")
            if not np.all(np.isfinite(t)):
                raise ValueError("times: contains NaN or infinite values")
            slack = 1e-9 * max(1.0, self.duration)  # round-off at the ends only
            if t.min() < -slack or t.max() > self.duration + slack:
                raise ValueError(
                    f"times: expected values in [0, {self.duration:.9g}] s (the duration), "
                    f"got {t.min():.9g} .. {t.max():.9g}"
                )
            if np.any(np.diff(t) <= 0):
                raise ValueError("times: expected strictly increasing times (trajectory points)")
            return np.clip(t, 0.0, self.duration)
        if dt is not None:
            dt = float(dt)
            if not np.isfinite(dt) or dt <= 0:
                raise ValueError(f"dt: expected a positive number, got {dt}")
            m = max(1, math.ceil(self.duration / dt - 1e-9))
            return np.minimum(np.arange(m + 1) * dt, self.duration)
        return np.asarray(self.pp.x, dtype=float)


def _from_points(points: Any, n: int) -> PPoly:
    """Hermite pieces through JointTrajectory points (see ``Trajectory.from_json``)."""
    from scipy.interpolate import CubicHermiteSpline, CubicSpline

    if not isinstance(points, list) or len(points) < 2:
        raise ValueError("points: expected at least 2 points")
    try:
        t = np.array(
            [p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"] for p in points],
            dtype=float,
        )
    except (KeyError, TypeError):
        raise ValueError("points: every point needs time_from_start {sec, nanosec}") from None
    if np.any(np.diff(t) <= 0):
        k = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
        raise ValueError(f"points: point {k + 1}: time_from_start does not increase")
    t = t - t[0]

    def column(name: str) -> np.ndarray | None:
        rows = [p.get(name) or [] for p in points]
        if all(len(r) == n for r in rows):
            return np.asarray(rows, dtype=float)
        return None

    q = column("positions")
    if q is None:
        raise ValueError(f"points: every point needs {n} positions")
    v, a = column("velocities"), column("accelerations")
    if v is None:
        cs = CubicSpline(t, q)
        return PPoly(cs.c, cs.x)
    if a is None:
        ch = CubicHermiteSpline(t, q, v)
        return PPoly(ch.c, ch.x)
    h = np.diff(t)[:, None]
    y0, y1, v0, v1 = q[:-1], q[1:], v[:-1] * h, v[1:] * h
    a0, a1 = a[:-1] * h**2, a[1:] * h**2
    c0, c1, c2 = y0, v0, a0 / 2
    c3 = 10 * (y1 - y0) - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1
    c4 = -15 * (y1 - y0) + 8 * v0 + 7 * v1 + 1.5 * a0 - a1
    c5 = 6 * (y1 - y0) - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1
    return PPoly(np.stack([c5 / h**5, c4 / h**4, c3 / h**3, c2 / h**2, c1 / h, c0]), t)


def exact_rest(pp: PPoly, start: bool = True, end: bool = True) -> PPoly:
    """``pp`` with its velocity at the start and/or end exactly zero (a
    planned rest must not leave a round-off velocity of 1e-16, whose sign would
    switch on full Coulomb friction in ``rne``).

    Start: the first piece's linear coefficient is its start velocity, set to 0
    (evaluated exactly at tau = 0). End: a piece's end value is a sum of terms
    whose round-off no coefficient can cancel, so a hold piece (constant
    position q(T), zero velocity and acceleration) of length 1e-12 max(T, 1 s)
    is appended: at t = T (its start, where scipy evaluates) the trajectory is
    exactly at rest, and the duration grows by that picosecond.
    """
    c = np.asarray(pp.c, dtype=float)
    if c.shape[0] < 2:
        return pp
    x = np.asarray(pp.x, dtype=float)
    if end:
        c = np.concatenate([c, np.zeros((c.shape[0], 1, *c.shape[2:]))], axis=1)
    else:
        c = c.copy()
    if start:
        c[-2, 0] = 0.0
    if end:
        T = float(x[-1])
        # q(T) on the last piece as scipy's evaluate_poly1 sums it (ascending powers of
        # s = T - x[-2] by repeated products), so the hold equals pp(T) bit for bit
        s, z, q = T - float(x[-2]), 1.0, np.zeros(c.shape[2:])
        for k in range(c.shape[0] - 1, -1, -1):
            q = q + c[k, -2] * z
            z *= s
        c[-1, -1] = q
        x = np.append(x, T + 1e-12 * max(T, 1.0))
    return PPoly.construct_fast(c, x)


def _one_sided_rest(qd: np.ndarray) -> None:
    """In place on (n, P, k) piece samples: an end value below 1e-9 of its interior
    neighbour takes the neighbour's sign (the one-sided limit of the motion)."""
    for end, inner in ((0, 1), (-1, -2)):
        v, w = qd[:, :, end], qd[:, :, inner]
        flip = (np.abs(v) <= 1e-9 * np.abs(w)) & (v * w < 0)
        if flip.any():
            v[flip] = -v[flip]


def _poly_eval_orders(c: np.ndarray, tau: np.ndarray, orders: int) -> np.ndarray:
    """Derivatives 0 .. ``orders`` - 1 of PPoly pieces ``c`` (deg+1, P, n) at local times
    ``tau`` (P, k): (orders, n, P, k), from one batched matrix product over the
    powers of tau."""
    deg, (P, k), n = c.shape[0] - 1, tau.shape, c.shape[2]
    powers = np.empty((P, deg + 1, k))  # tau^0 .. tau^deg by repeated products
    powers[:, 0] = 1.0
    for m in range(1, deg + 1):
        np.multiply(powers[:, m - 1], tau, out=powers[:, m])
    a = c[::-1].transpose(1, 2, 0)  # (P, n, deg+1), coefficient of tau^m in column m
    coef = np.matmul(a, _derivative_matrix(deg, orders))  # (P, n, orders (deg+1))
    out = np.matmul(coef.reshape(P, n * orders, deg + 1), powers)  # (P, n orders, k)
    return np.ascontiguousarray(out.reshape(P, n, orders, k).transpose(2, 1, 0, 3))


@functools.lru_cache(maxsize=32)
def _derivative_matrix(deg: int, orders: int) -> np.ndarray:
    """(deg+1, orders (deg+1)): ascending coefficients to those of derivatives 0 .. orders-1:
    column r (deg+1) + j takes perm(j + r, r) of the coefficient of tau^(j + r)."""
    D = np.zeros((deg + 1, orders * (deg + 1)))
    for r in range(orders):
        for j in range(deg + 1 - r):
            D[j + r, r * (deg + 1) + j] = math.perm(j + r, r)
    return D
