"""Per-joint kinematic and torque limits, and how messages name a joint."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from trajdyn._checks import positive

KINDS = ("velocity", "acceleration", "jerk", "torque")
TOOL_KINDS = (
    "tool_velocity",
    "tool_acceleration",
    "tool_angular_velocity",
    "tool_angular_acceleration",
)
_UNITS = {
    "velocity": "rad/s",
    "acceleration": "rad/s^2",
    "jerk": "rad/s^3",
    "torque": "N m",
    "tool_velocity": "m/s",
    "tool_acceleration": "m/s^2",
    "tool_angular_velocity": "rad/s",
    "tool_angular_acceleration": "rad/s^2",
}


def _norm_bound(value: Any, name: str) -> float | None:
    """A bound on a vector's norm: one positive finite number (``None``: not given)."""
    if value is None:
        return None
    if isinstance(value, bool) or np.ndim(value) != 0:
        raise ValueError(f"{name}: expected one positive number (a norm bound), got {value!r}")
    return positive(value, name)


def _bound(value: Any, name: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(lower, upper) arrays from a symmetric (n,) bound or a (lower, upper) pair."""
    if value is None:
        return None
    if isinstance(value, tuple | list) and len(value) == 2 and np.ndim(value[0]) == 1:
        lo, hi = (np.asarray(v, dtype=float) for v in value)
    else:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name}: expected numbers, got {value!r}") from None
        if arr.ndim == 0:
            arr = arr[None]
        if arr.ndim == 2 and arr.shape[0] == 2:
            lo, hi = arr[0], arr[1]
        elif arr.ndim == 1:
            lo, hi = -arr, arr
        else:
            raise ValueError(
                f"{name}: expected shape (n,) or (2, n) (lower, upper), got {arr.shape}"
            )
    if lo.ndim != 1 or lo.shape != hi.shape:
        raise ValueError(f"{name}: lower {lo.shape} and upper {hi.shape} must be two (n,) arrays")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError(f"{name}: limits must be finite, got lower {lo}, upper {hi}")
    if np.any(hi <= 0) or np.any(lo >= 0):
        raise ValueError(
            f"{name}: limits must be positive (upper > 0 > lower), got lower {lo}, upper {hi}"
        )
    lo.setflags(write=False)
    hi.setflags(write=False)
    return lo, hi


@dataclass(frozen=True, eq=False)
class Limits:
    """Per-joint bounds, each optional: ``velocity`` (rad/s), ``acceleration`` (rad/s^2),
    ``jerk`` (rad/s^3), ``torque`` (N m; N for prismatic joints); and bounds on the
    tool's motion, each one positive number bounding a norm: ``tool_velocity``
    (m/s) and ``tool_acceleration`` (m/s^2) of the tool point's linear velocity
    and acceleration, ``tool_angular_velocity`` (rad/s) and
    ``tool_angular_acceleration`` (rad/s^2) of its angular ones (world frame;
    the tool frame is the path's or the robot's, see ``planners.time_optimal``).

    Each is given symmetric, shape ``(n,)`` (a scalar is broadcast to every joint
    when the limits meet a robot or path), or as a ``(lower, upper)`` pair of
    ``(n,)`` arrays with ``upper > 0 > lower``. Stored as that ``(lower, upper)``
    pair. Non-positive or non-finite bounds, or bounds of different lengths,
    raise ``ValueError``.
    """

    velocity: Any = None
    acceleration: Any = None
    jerk: Any = None
    torque: Any = None
    tool_velocity: float | None = None
    tool_acceleration: float | None = None
    tool_angular_velocity: float | None = None
    tool_angular_acceleration: float | None = None

    def __post_init__(self) -> None:
        sizes = {}
        for kind in KINDS:
            b = _bound(getattr(self, kind), kind)
            object.__setattr__(self, kind, b)
            if b is not None and b[0].shape[0] != 1:
                sizes[kind] = b[0].shape[0]
        if len(set(sizes.values())) > 1:
            raise ValueError(f"limits of different lengths: {sizes}")
        for kind in TOOL_KINDS:
            object.__setattr__(self, kind, _norm_bound(getattr(self, kind), kind))

    @classmethod
    def from_robot(
        cls,
        robot: Any,
        *,
        velocity: Any = None,
        acceleration: Any = None,
        jerk: Any = None,
        torque: Any = None,
        scale: dict | None = None,
        **tool: float,
    ) -> Limits:
        """The robot's own velocity and torque limits (``Link.qd_max``, ``tau_max``).

        Keyword bounds override the robot's (acceleration and jerk come only from
        here); ``scale`` multiplies them, e.g. ``{"velocity": 0.8, "torque": 0.9}``.
        A robot limit missing on some joints but not on all raises ``ValueError``
        (give that limit explicitly). The tool limits (``tool_velocity=``, ...) are
        passed through.
        """
        unknown = sorted(set(tool) - set(TOOL_KINDS))
        if unknown:
            raise ValueError(f"from_robot: unknown limits {unknown}; expected {KINDS + TOOL_KINDS}")
        given = {"velocity": velocity, "acceleration": acceleration, "jerk": jerk, "torque": torque}
        for kind, attr in (("velocity", "qd_max"), ("torque", "tau_max")):
            if given[kind] is not None:
                continue
            own = np.asarray(getattr(robot, attr), dtype=float)
            missing = ~np.isfinite(own)
            if missing.all():
                continue
            if missing.any():
                names = [robot.joint_names[k] for k in np.flatnonzero(missing)]
                raise ValueError(
                    f"{kind}: the robot has no {kind} limit for joints {names}; give {kind}=..."
                )
            given[kind] = own
        lim = cls(**given, **tool)
        return lim.scaled(**(scale or {})) if scale else lim

    def scaled(self, **factors: float) -> Limits:
        """A copy with bounds multiplied, e.g. ``scaled(velocity=0.5, torque=0.9)``."""
        changes = {}
        for kind, k in factors.items():
            if kind not in KINDS + TOOL_KINDS:
                raise ValueError(
                    f"scaled: unknown limit {kind!r}; expected one of {KINDS + TOOL_KINDS}"
                )
            k = float(k)
            if not np.isfinite(k) or k <= 0:
                raise ValueError(f"scaled: {kind} factor must be positive, got {k}")
            b = getattr(self, kind)
            if b is not None:
                changes[kind] = b * k if kind in TOOL_KINDS else (b[0] * k, b[1] * k)
        return replace(self, **changes)

    def bounds(self, kind: str, n: int) -> tuple[np.ndarray, np.ndarray] | None:
        """(lower, upper), each ``(n,)``, for ``kind``; ``None`` where not given.

        Raises ``ValueError`` when the limits are for a different number of joints.
        """
        b = getattr(self, kind)
        if b is None:
            return None
        lo, hi = b
        if lo.shape[0] == 1:
            return np.full(n, lo[0]), np.full(n, hi[0])
        if lo.shape[0] != n:
            raise ValueError(f"{kind}: limits are for {lo.shape[0]} joints, expected {n}")
        return lo.copy(), hi.copy()

    def check_n(self, n: int) -> Limits:
        """Raise ``ValueError`` unless every given bound fits ``n`` joints."""
        for kind in KINDS:
            self.bounds(kind, n)
        return self

    def given(self) -> list[str]:
        """The joint limits given (of ``KINDS``)."""
        return [k for k in KINDS if getattr(self, k) is not None]

    def tool_given(self) -> list[str]:
        """The tool limits given (of ``TOOL_KINDS``)."""
        return [k for k in TOOL_KINDS if getattr(self, k) is not None]

    def without_tool(self) -> Limits:
        """The joint limits alone."""
        return replace(self, **dict.fromkeys(TOOL_KINDS))

    def to_dict(self) -> dict:
        out = {}
        for kind in self.given():
            lo, hi = getattr(self, kind)
            out[kind] = {"lower": lo.tolist(), "upper": hi.tolist()}
        for kind in self.tool_given():
            out[kind] = getattr(self, kind)
        return out

    def __repr__(self) -> str:
        parts = []
        for kind in self.given():
            lo, hi = getattr(self, kind)
            if np.array_equal(-lo, hi):
                parts.append(f"{kind}={hi.tolist()}")
            else:
                parts.append(f"{kind}=({lo.tolist()}, {hi.tolist()})")
        parts += [f"{kind}={getattr(self, kind)}" for kind in self.tool_given()]
        return f"Limits({', '.join(parts)})"


def unit(kind: str) -> str:
    return _UNITS.get(kind, "")


def joint_label(j: int, names: Any = None) -> str:
    """``"joint 2 (shoulder)"``: joint index ``j`` (from 0) counted from 1, with its name
    where ``names`` (all joints' names, or this joint's as a str) gives one."""
    name = None
    if isinstance(names, str):
        name = names
    elif names is not None and 0 <= j < len(names):
        name = str(names[j])
    return f"joint {j + 1} ({name})" if name else f"joint {j + 1}"


def has_friction(robot: Any) -> bool:
    """Whether any joint has viscous or Coulomb friction (read from the links)."""
    return any(lk.B != 0 or tuple(lk.Tc) != (0.0, 0.0) for lk in robot.links)
