"""Limits written as data: the mappings of a ``--limits`` file and of a sweep case.

``{"velocity": [...], "acceleration": 8, "jerk": null, "torque": {...}}``, SI
units (rad/s, rad/s^2, rad/s^3, N m; m for prismatic joints). Each kind is a
positive number (every joint), ``n`` positive numbers (symmetric), or, where
asymmetric bounds are allowed, a ``[lower, upper]`` pair of ``n`` numbers each
or ``{"lower": [...], "upper": [...]}``; ``null`` drops that kind.

``parse_limits`` reads such a mapping into arrays; ``limits_from_spec`` builds
the ``planners.Limits`` of a sweep case (``from_robot``, ``scale``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

KINDS = ("velocity", "acceleration", "jerk", "torque")


def _bounds(kind: str, value: Any, n: int, where: str) -> tuple[np.ndarray, np.ndarray]:
    """``[lower, upper]`` or ``{"lower", "upper"}`` as two (n,) arrays, lower < 0 < upper."""
    if isinstance(value, Mapping):
        if set(value) != {"lower", "upper"}:
            raise ValueError(f"{where}.{kind}: a mapping needs exactly 'lower' and 'upper'")
        value = (value["lower"], value["upper"])
    try:
        lo, hi = (np.broadcast_to(np.asarray(v, dtype=float), (n,)).copy() for v in value)
    except (TypeError, ValueError):
        raise ValueError(
            f"{where}.{kind}: expected [lower, upper] with {n} numbers each, got {value!r}"
        ) from None
    if (
        not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)))
        or np.any(lo >= 0)
        or np.any(hi <= 0)
    ):
        raise ValueError(
            f"{where}.{kind}: expected lower < 0 < upper, got {lo.tolist()}, {hi.tolist()}"
        )
    return lo, hi


def parse_limit(kind: str, value: Any, n: int, *, where: str = "limits", bounds: bool = True):
    """One kind's limit for ``n`` joints: (n,) positive floats, or with ``bounds``
    a ``(lower (n,), upper (n,))`` pair for an asymmetric one. ``ValueError``
    names ``where.kind`` and the problem."""
    is_pair = isinstance(value, Mapping) or (
        isinstance(value, list | tuple)
        and len(value) == 2
        and all(isinstance(v, list | tuple | np.ndarray) for v in value)
    )
    if is_pair:
        if not bounds:
            raise ValueError(f"{where}.{kind}: expected a positive number or {n} numbers")
        return _bounds(kind, value, n, where)
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).astype(float)
    except (TypeError, ValueError):
        raise ValueError(
            f"{where}.{kind}: expected a positive number or {n} numbers, got {value!r}"
        ) from None
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{where}.{kind}: limits must be positive, got {arr.tolist()}")
    return arr


def parse_limits(
    doc: Mapping,
    n: int,
    *,
    where: str = "limits",
    bounds: bool = True,
    ignore: tuple[str, ...] = (),
) -> dict[str, Any]:
    """``{kind: parse_limit(...) or None}`` for the kinds ``doc`` gives (``None``: the
    kind is dropped); keys in ``ignore`` are skipped, any other key is an error."""
    if not isinstance(doc, Mapping):
        raise ValueError(f"{where}: expected a mapping of limit kinds, got {type(doc).__name__}")
    unknown = sorted(set(doc) - set(KINDS) - set(ignore))
    if unknown:
        raise ValueError(f"{where}: unknown limits {unknown}; expected some of {KINDS}")
    return {
        k: None if doc[k] is None else parse_limit(k, doc[k], n, where=where, bounds=bounds)
        for k in doc
        if k in KINDS
    }


def limits_from_spec(spec: Mapping | None, robot: Any, *, where: str = "limits") -> Any:
    """``planners.Limits`` from a sweep case's ``limits`` mapping on ``robot``.

    The kinds as ``parse_limits`` reads them; ``from_robot: true`` starts from
    the robot's own velocity and torque limits (the default when ``spec`` is
    None); ``scale``: factors per kind, e.g. ``{"torque": 0.9}``. Raises
    ``ValueError`` for a malformed spec or one that leaves no limit at all.
    """
    from planners import Limits

    if spec is None:
        spec = {"from_robot": True}
    if not isinstance(spec, Mapping):
        raise ValueError(f"{where}: expected a mapping, got {type(spec).__name__}")
    parsed = parse_limits(spec, robot.n, where=where, ignore=("from_robot", "scale"))
    given = {k: v for k, v in parsed.items() if v is not None}
    scale = spec.get("scale")
    if scale is not None and not isinstance(scale, Mapping):
        raise ValueError(f"{where}.scale: expected a mapping such as {{'torque': 0.9}}")
    lim = Limits.from_robot(robot, **given) if spec.get("from_robot") else Limits(**given)
    if scale:
        lim = lim.scaled(**scale)
    if not lim.given():
        raise ValueError(
            f"{where}: none given and robot {robot.name!r} has none; give velocity/torque/..."
        )
    return lim.check_n(robot.n)
