"""Plant variants around a model: a payload at the tool, masses and friction scaled."""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any

import numpy as np

from trajdyn.robot import Robot


def with_payload(robot: Robot, mass: float, point: Any = None) -> Robot:
    """``robot`` carrying a point mass (kg) at ``point`` of the last link's frame.

    ``point`` defaults to the tool point. The last link's mass, centre of mass
    and inertia become those of the link and the payload together.
    """
    if mass < 0:
        raise ValueError(f"mass: expected a non-negative payload, got {mass!r}")
    if mass == 0:
        return robot
    link = robot.links[-1]
    p = np.asarray(robot.tool)[:3, 3] if point is None else np.asarray(point, dtype=float)
    m1, r1 = link.m, np.asarray(link.r)
    m = m1 + mass
    r = (m1 * r1 + mass * p) / m
    d1, d2 = r1 - r, p - r
    I = np.asarray(link.I) + m1 * (d1 @ d1 * np.eye(3) - np.outer(d1, d1))
    I = I + mass * (d2 @ d2 * np.eye(3) - np.outer(d2, d2))
    last = dataclasses.replace(link, m=m, r=tuple(r), I=I, physical=False)
    return robot.with_links([*robot.links[:-1], last])


def scaled(robot: Robot, mass: float = 1.0, friction: float = 1.0) -> Robot:
    """A copy with every link's mass and inertia times ``mass`` and friction times ``friction``."""
    links = [
        dataclasses.replace(
            x,
            m=x.m * mass,
            I=np.asarray(x.I) * mass,
            B=x.B * friction,
            Tc=(x.Tc[0] * friction, x.Tc[1] * friction),
        )
        for x in robot.links
    ]
    return robot.with_links(links)


PAYLOAD_FRACTION = 0.2  # default payload variant: this fraction of the moving links' mass


def default_payload(robot: Robot) -> float:
    """The payload (kg) of the default variant: ``PAYLOAD_FRACTION`` of the moving
    links' mass, so a 0.6 kg arm is tried with 0.12 kg, not with a fixed 1 kg (an
    arm's rated payload, where known, is the better choice: pass it)."""
    return PAYLOAD_FRACTION * float(sum(x.m for x in robot.links))


def plant_variations(
    robot: Robot,
    *,
    payload: float | None = None,
    mass: float = 0.2,
    friction: float = 0.5,
    combine: bool = False,
) -> dict[str, Robot]:
    """Named plant variants around ``robot``.

    ``payload`` (kg) defaults to ``default_payload(robot)``.
    One at a time (default): nominal, ``payload`` kg at the tool, every link
    mass -+``mass`` (a fraction), friction times 1 -+ ``friction``. With
    ``combine=True``, every combination of {0, payload} x {1 - mass, 1, 1 + mass}
    x {1 - friction, 1, 1 + friction}.
    """
    if payload is None:
        payload = default_payload(robot)
    if combine:
        out = {}
        for p, ms, fs in itertools.product(
            (0.0, payload), (1 - mass, 1.0, 1 + mass), (1 - friction, 1.0, 1 + friction)
        ):
            name = f"payload {p:g} kg, mass x{ms:g}, friction x{fs:g}"
            out[name] = with_payload(scaled(robot, ms, fs), p)
        return out
    out = {"nominal": robot}
    if payload > 0:
        out[f"payload {payload:g} kg"] = with_payload(robot, payload)
    if mass > 0:
        out[f"mass -{100 * mass:g}%"] = scaled(robot, mass=1 - mass)
        out[f"mass +{100 * mass:g}%"] = scaled(robot, mass=1 + mass)
    if friction > 0:
        out[f"friction x{1 - friction:g}"] = scaled(robot, friction=1 - friction)
        out[f"friction x{1 + friction:g}"] = scaled(robot, friction=1 + friction)
    return out
