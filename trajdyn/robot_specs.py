"""Robots named as a user names them: the built-in models by name, URDF files by path.

One reading of a robot spec for every front end (``trajdyn --robot``, a sweep
case's ``robot``):

- a built-in name (``BUILTIN``, case-insensitive, ``ALIASES`` accepted):
  ``puma560`` (the Puma 560 of Corke's Robotics Toolbox, no torque limits in
  the model), ``puma`` (the same arm with the torque limits the Toolbox
  quotes for its drives, ``PUMA_TAU_MAX``), ``ur5``, ``panda`` (``arm7`` is
  the same 7-joint arm), ``planar2r``, ``planar3r``;
- a path ending in ``.urdf``: ``Robot.from_urdf``;
- a mapping (the sweeps' cases): ``{"model": name, "args": {...},
  "fixed_joints": ...}`` or ``{"urdf": path, "fixed_joints": ..., ...}``.

``fixed_joints`` lock joints as ``Robot.from_urdf`` locks them; on a built-in
model through its Pinocchio model, the same reduction a URDF gets (an exact
round trip).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from trajdyn.robot import Robot

BUILTIN = ("puma560", "puma", "ur5", "panda", "planar2r", "planar3r", "arm7")
ALIASES = {"puma-560": "puma560", "franka": "panda"}
# the built-in model each name is (its default limits and rated payload are that model's)
MODEL_OF = {"puma": "puma560", "arm7": "panda"}
PUMA_TAU_MAX = (97.6, 186.4, 89.4, 24.2, 20.1, 21.3)  # N m, the Robotics Toolbox's drive limits


def with_limits(robot: Robot, tau_max: Any = None, qd_max: Any = None) -> Robot:
    """A copy of ``robot`` with torque (N m) and/or velocity (rad/s) limits set per
    joint (a scalar or (n,) each; None keeps the model's)."""
    links = []
    for k, link in enumerate(robot.links):
        kw = {}
        if tau_max is not None:
            kw["tau_max"] = float(np.broadcast_to(tau_max, (robot.n,))[k])
        if qd_max is not None:
            kw["qd_max"] = float(np.broadcast_to(qd_max, (robot.n,))[k])
        links.append(dataclasses.replace(link, **kw))
    return robot.with_links(links)


def puma() -> Robot:
    """The Puma 560 with the torque limits the Robotics Toolbox quotes for its drives."""
    from trajdyn.models import puma560

    return with_limits(puma560(), tau_max=PUMA_TAU_MAX)


def _factories() -> dict[str, Callable[..., Robot]]:
    from trajdyn import models

    return {
        "puma560": models.puma560,
        "puma": puma,
        "ur5": models.ur5,
        "panda": models.panda,
        "planar2r": models.planar2r,
        "planar3r": models.planar3r,
        "arm7": models.panda,
    }


def builtin_name(spec: str) -> str | None:
    """The built-in name ``spec`` means (aliases resolved, any case), or None."""
    name = ALIASES.get(spec.lower(), spec.lower())
    return name if name in BUILTIN else None


def builtin(name: str, args: Mapping | None = None, fixed_joints: Any = None) -> Robot:
    """The built-in robot ``name`` (see ``BUILTIN``), ``args`` to its factory (e.g.
    planar2r's link masses), ``fixed_joints`` locked (names, or name -> position).

    Raises ``ValueError`` naming the problem: an unknown name, bad ``args``, a
    joint to lock that the robot does not have.
    """
    key = builtin_name(name) if isinstance(name, str) else None
    if key is None:
        raise ValueError(f"robot: unknown model {name!r}; expected one of {BUILTIN}")
    args = args or {}
    if not isinstance(args, Mapping):
        raise ValueError("robot: args must be a mapping")
    try:
        robot = _factories()[key](**args)
    except TypeError as exc:
        raise ValueError(f"robot: bad args for {key}: {exc}") from None
    if fixed_joints:
        robot = Robot.from_pinocchio(
            robot.to_pinocchio(), name=robot.name, fixed_joints=fixed_joints
        )
    return robot


def robot_from_spec(spec: Any, base_dir: str = ".") -> Robot:
    """The ``trajdyn.Robot`` of ``spec`` (module docstring); relative URDF paths
    start at ``base_dir``. Raises ``ValueError`` for a spec it cannot read."""
    if isinstance(spec, str):
        if spec.lower().endswith(".urdf"):
            return Robot.from_urdf(os.path.join(base_dir, spec))
        return builtin(spec)
    if not isinstance(spec, Mapping):
        raise ValueError(
            f"robot: expected a model name {BUILTIN}, a .urdf path or a mapping, got {spec!r}"
        )
    if "urdf" in spec:
        kw = {k: v for k, v in spec.items() if k != "urdf"}
        return Robot.from_urdf(os.path.join(base_dir, str(spec["urdf"])), **kw)
    unknown = set(spec) - {"model", "args", "fixed_joints"}
    if unknown:
        raise ValueError(
            f"robot: unknown keys {sorted(unknown)}; expected model, args, fixed_joints or urdf"
        )
    return builtin(spec.get("model"), spec.get("args"), spec.get("fixed_joints"))
