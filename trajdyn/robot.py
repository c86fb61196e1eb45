"""Robot descriptions: immutable links and robots, checked once at construction.

Conventions (SI units throughout: m, kg, rad, s, N, N m):

- A link's kinematics is one of
  - ``"sdh"``: standard DH, ``T = Rz(theta) Tz(d) Tx(a) Rx(alpha)``;
  - ``"mdh"``: modified DH (Craig), ``T = Rx(alpha) Tx(a) Rz(theta) Tz(d)`` with
    ``a``, ``alpha`` those of the previous link (Craig's a_{i-1}, alpha_{i-1});
  - ``"urdf"``: a fixed ``origin`` (4x4) followed by the joint about/along ``axis``.

  For a revolute joint ``theta = theta_const + offset + q``; for a prismatic one
  ``d = d_const + offset + q``.
- Inertial parameters are given in the link frame: mass ``m``, centre of mass
  ``r`` (3,), inertia ``I`` (3x3) about the centre of mass.
- Drive parameters are motor side, as the Robotics Toolbox has them: motor
  inertia ``Jm``, gear ratio ``G``, viscous ``B`` and Coulomb ``Tc = (Tc+, Tc-)``
  friction. On the joint side they add ``G^2 Jm qdd + G^2 B qd + |G| Tc(sign qd)``
  to the joint torque (``Tc+`` when ``qd > 0``, ``Tc-`` when ``qd < 0``, nothing at
  rest).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

_CONVENTIONS = ("sdh", "mdh", "urdf")
_JOINTS = ("revolute", "prismatic")
_EYE4 = tuple(tuple(float(i == j) for j in range(4)) for i in range(4))

# Robot's conversions to and from other formats, registered by the module that
# holds them (``trajdyn.urdf``, which importing ``trajdyn`` imports): every
# module builds on this one, so this one imports none of them.
_CONVERSIONS: dict[str, Callable[..., Any]] = {}


def register_conversions(**functions: Callable[..., Any]) -> None:
    """Give ``Robot.from_urdf``, ``Robot.from_pinocchio`` and ``Robot.to_pinocchio``
    their implementations (keywords ``from_urdf``, ``from_pinocchio``, ``to_pinocchio``)."""
    _CONVERSIONS.update(functions)


def _floats(value: Any, shape: tuple[int, ...], where: str) -> Any:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: expected numbers of shape {shape}, got {value!r}") from None
    if arr.shape != shape:
        raise ValueError(f"{where}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{where}: contains NaN or infinite values")
    return arr.tolist() if arr.ndim == 0 else _tuplify(arr)


def _tuplify(arr: np.ndarray) -> Any:
    if arr.ndim == 1:
        return tuple(float(x) for x in arr)
    return tuple(_tuplify(row) for row in arr)


def _inertia(value: Any, where: str) -> tuple:
    """Accept (3,) principal moments, (6,) [Ixx Iyy Izz Ixy Iyz Ixz] or (3, 3)."""
    arr = np.asarray(value, dtype=float) if not isinstance(value, str) else None
    if arr is None or arr.shape not in ((3,), (6,), (3, 3)):
        shape = None if arr is None else arr.shape
        raise ValueError(f"{where}: expected shape (3,), (6,) or (3, 3), got {shape}")
    if arr.shape == (3,):
        arr = np.diag(arr)
    elif arr.shape == (6,):
        xx, yy, zz, xy, yz, xz = arr
        arr = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    return _floats(arr, (3, 3), where)


def _check_transform(value: Any, where: str) -> tuple:
    T = np.array(_floats(value, (4, 4), where))
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise ValueError(f"{where}: rotation part is not a proper rotation matrix")
    if not np.allclose(T[3], [0, 0, 0, 1]):
        raise ValueError(f"{where}: last row must be [0, 0, 0, 1]")
    return _tuplify(T)


@dataclass(frozen=True)
class Link:
    """One joint and the rigid body it moves. Immutable; see the module docstring.

    ``qlim`` (lower, upper), ``qd_max`` and ``tau_max`` are the joint's position,
    velocity and torque (force) limits, ``None`` where unknown. ``physical=False``
    accepts an identified inertia tensor that violates the triangle inequality
    (the published Puma 560 set does); symmetry and positive semi-definiteness
    are always checked.
    """

    joint: str = "revolute"
    convention: str = "sdh"
    a: float = 0.0
    alpha: float = 0.0
    d: float = 0.0
    theta: float = 0.0
    offset: float = 0.0
    origin: tuple = _EYE4
    axis: tuple = (0.0, 0.0, 1.0)
    m: float = 0.0
    r: tuple = (0.0, 0.0, 0.0)
    I: tuple = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    Jm: float = 0.0
    G: float = 1.0
    B: float = 0.0
    Tc: tuple = (0.0, 0.0)
    qlim: tuple | None = None
    qd_max: float | None = None
    tau_max: float | None = None
    name: str = ""
    physical: bool = True

    def __post_init__(self) -> None:
        where = f"link {self.name!r}" if self.name else "link"
        if self.joint not in _JOINTS:
            raise ValueError(f"{where}: joint must be one of {_JOINTS}, got {self.joint!r}")
        if self.convention not in _CONVENTIONS:
            raise ValueError(
                f"{where}: convention must be one of {_CONVENTIONS}, got {self.convention!r}"
            )
        put = object.__setattr__
        for key in ("a", "alpha", "d", "theta", "offset", "m", "Jm", "G", "B"):
            put(self, key, _floats(getattr(self, key), (), f"{where}: {key}"))
        put(self, "origin", _check_transform(self.origin, f"{where}: origin"))
        axis = np.array(_floats(self.axis, (3,), f"{where}: axis"))
        if not math.isclose(float(np.linalg.norm(axis)), 1.0, abs_tol=1e-9):
            raise ValueError(f"{where}: axis must be a unit vector, got {axis.tolist()}")
        put(self, "axis", _tuplify(axis))
        put(self, "r", _floats(self.r, (3,), f"{where}: r"))
        put(self, "I", _inertia(self.I, f"{where}: I"))
        tc = self.Tc
        if np.ndim(tc) == 0:
            tc = (abs(float(tc)), -abs(float(tc)))
        put(self, "Tc", _floats(tc, (2,), f"{where}: Tc"))
        if self.m < 0:
            raise ValueError(f"{where}: m: mass must be non-negative, got {self.m}")
        if self.Jm < 0 or self.B < 0:
            raise ValueError(f"{where}: Jm and B must be non-negative")
        if self.Tc[0] < 0 or self.Tc[1] > 0:
            raise ValueError(f"{where}: Tc: expected (Tc+ >= 0, Tc- <= 0), got {self.Tc}")
        if self.G == 0:
            raise ValueError(f"{where}: G: gear ratio must be non-zero")
        _check_inertia(np.array(self.I), where, self.physical)
        if self.qlim is not None:
            lo, hi = _floats(self.qlim, (2,), f"{where}: qlim")
            if lo > hi:
                raise ValueError(f"{where}: qlim: lower {lo} > upper {hi}")
            put(self, "qlim", (lo, hi))
        for key in ("qd_max", "tau_max"):
            value = getattr(self, key)
            if value is not None:
                value = _floats(value, (), f"{where}: {key}")
                if value <= 0:
                    raise ValueError(f"{where}: {key} must be positive, got {value}")
                put(self, key, value)

    @property
    def revolute(self) -> bool:
        return self.joint == "revolute"


def _check_inertia(inertia: np.ndarray, where: str, physical: bool) -> None:
    scale = max(1.0, float(np.abs(inertia).max()))
    if not np.allclose(inertia, inertia.T, atol=1e-12 * scale):
        raise ValueError(f"{where}: I: inertia tensor is not symmetric")
    eig = np.linalg.eigvalsh(inertia)
    tol = 1e-12 * scale
    if eig[0] < -tol:
        raise ValueError(f"{where}: I: inertia tensor is not positive semi-definite ({eig})")
    if physical and eig[2] > eig[0] + eig[1] + tol:
        raise ValueError(
            f"{where}: I: principal moments {eig.tolist()} violate the triangle inequality"
        )


@dataclass(frozen=True)
class Robot:
    """A serial manipulator: links from base to tip, gravity, base and tool frames.

    ``gravity`` is the gravitational acceleration in the world frame (m/s^2),
    ``base`` the pose of the robot's base in the world, ``tool`` the tool frame in
    the last link's frame (both 4x4). Immutable: variants are new robots
    (``dataclasses.replace``).
    """

    links: tuple[Link, ...]
    name: str = "robot"
    gravity: tuple = (0.0, 0.0, -9.81)
    base: tuple = _EYE4
    tool: tuple = _EYE4
    _hash: int = field(default=0, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        links = tuple(self.links)
        if not links:
            raise ValueError("links: a robot needs at least one link")
        for k, link in enumerate(links):
            if not isinstance(link, Link):
                raise ValueError(f"links[{k}]: expected a Link, got {type(link).__name__}")
        put = object.__setattr__
        put(self, "links", links)
        put(self, "gravity", _floats(self.gravity, (3,), "gravity"))
        put(self, "base", _check_transform(self.base, "base"))
        put(self, "tool", _check_transform(self.tool, "tool"))
        put(self, "_hash", hash((self.links, self.name, self.gravity, self.base, self.tool)))

    def __hash__(self) -> int:  # cached: robots key the per-robot kernel caches
        return self._hash

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.links)

    @property
    def qlim(self) -> np.ndarray:
        """Joint position limits, shape (n, 2); +-inf where a link has none."""
        return np.array([link.qlim or (-np.inf, np.inf) for link in self.links])

    @property
    def qd_max(self) -> np.ndarray:
        """Joint velocity limits, shape (n,); inf where a link has none."""
        return np.array([np.inf if x.qd_max is None else x.qd_max for x in self.links])

    @property
    def tau_max(self) -> np.ndarray:
        """Joint torque (force) limits, shape (n,); inf where a link has none."""
        return np.array([np.inf if x.tau_max is None else x.tau_max for x in self.links])

    @property
    def joint_names(self) -> list[str]:
        return [link.name or f"joint{k + 1}" for k, link in enumerate(self.links)]

    def without_friction(self) -> Robot:
        """A copy with viscous and Coulomb friction set to zero (motor inertia kept);
        the robot itself when it has none.

        Cached by value for a robot with friction: planners ask for it on every
        call, and building a robot re-checks every link (about 2 ms for six). A
        frictionless robot is returned itself, never an equal one from the cache, so
        ``robot.without_friction() is robot`` says that it has no friction.
        """
        if not any(x.B != 0 or tuple(x.Tc) != (0.0, 0.0) for x in self.links):
            return self
        return _without_friction(self)

    def with_links(self, links: Sequence[Link]) -> Robot:
        """A copy with other links (same name, gravity, base and tool)."""
        return dataclasses.replace(self, links=tuple(links))

    @classmethod
    def from_urdf(cls, path: str, **kwargs: Any) -> Robot:
        """Load a serial chain from a URDF file (through Pinocchio); see ``trajdyn.urdf``."""
        return _CONVERSIONS["from_urdf"](path, **kwargs)

    @classmethod
    def from_pinocchio(cls, model: Any, **kwargs: Any) -> Robot:
        """Convert a ``pinocchio.Model`` of a serial chain; see ``trajdyn.urdf``."""
        return _CONVERSIONS["from_pinocchio"](model, **kwargs)

    def to_pinocchio(self) -> Any:
        """This robot as a ``pinocchio.Model`` (motor inertia as armature)."""
        return _CONVERSIONS["to_pinocchio"](self)


@functools.lru_cache(maxsize=256)
def _without_friction(robot: Robot) -> Robot:
    links = tuple(dataclasses.replace(x, B=0.0, Tc=(0.0, 0.0)) for x in robot.links)
    return dataclasses.replace(robot, links=links)
