"""The motion sampled for the page: times, joint positions, every link's pose, the
tool pose and the joints' velocity and torque utilisation, at a fixed frame rate.

The page draws these frames as they are and interpolates between neighbours
only while playing or when asked for a time between two frames; at a frame's
own time every pose shown is the ``trajdyn.fkine`` value, bit for bit.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

import trajdyn

MAX_FRAMES = 20_000  # about 20 MB of poses for 6 joints: beyond that lower the rate


class Motion(NamedTuple):
    """Frames of a trajectory on a robot.

    ``times`` (T,) s, equally spaced from 0 to the duration; ``q`` (T, n);
    ``frames`` (T, n, 4, 4) link frames in the world; ``tool`` (T, 4, 4);
    ``utilisation``: per limit kind (``"velocity"``, ``"torque"``) a (T, n)
    array of |value| / limit on the value's side (the kind absent where no
    joint has that limit, NaN in the column of a joint that has none: the
    chart draws no line there); ``bounds``: the (lower, upper) limits used,
    per kind.
    """

    times: np.ndarray
    q: np.ndarray
    frames: np.ndarray
    tool: np.ndarray
    utilisation: dict[str, np.ndarray]
    bounds: dict[str, tuple[np.ndarray, np.ndarray]]


def frame_times(duration: float, fps: float) -> np.ndarray:
    """Equally spaced times (s), 0 and ``duration`` included, at least ``fps`` per second."""
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps: expected a positive frame rate, got {fps}")
    count = max(2, math.ceil(duration * fps) + 1)
    if count > MAX_FRAMES:
        raise ValueError(
            f"fps: {fps:g} frames/s over {duration:g} s makes {count} frames, more than "
            f"{MAX_FRAMES}; give a lower fps"
        )
    return np.linspace(0.0, duration, count)


def sample_motion(trajectory: Any, robot: Any, limits: Any = None, *, fps: float = 60.0) -> Motion:
    """The frames of ``trajectory`` (a ``planners.Trajectory``) on ``robot``.

    ``limits``: a ``planners.Limits`` whose velocity and torque bounds give the
    utilisation; where it has none (or is None) the robot's own ``qd_max`` and
    ``tau_max`` serve, joint by joint where finite. Torques are ``trajdyn.rne``
    with the robot's drive terms (``Trajectory.torques``).
    """
    if robot.n != trajectory.n:
        raise ValueError(f"robot: {robot.name} has {robot.n} joints, the trajectory {trajectory.n}")
    t = frame_times(trajectory.duration, float(fps))
    s = trajectory.sample(t)
    frames = trajdyn.fkine(robot, s.q, frames=True)
    tool = trajdyn.fkine(robot, s.q)
    values = {"velocity": s.qd, "torque": None}
    own = {"velocity": robot.qd_max, "torque": robot.tau_max}
    util: dict[str, np.ndarray] = {}
    bounds: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for kind in ("velocity", "torque"):
        b = getattr(limits, kind, None) if limits is not None else None
        if b is not None:
            lo = np.broadcast_to(np.asarray(b[0], float), (robot.n,))
            hi = np.broadcast_to(np.asarray(b[1], float), (robot.n,))
        else:
            hi = np.asarray(own[kind], float)
            lo = -hi
        if not np.any(np.isfinite(hi)):
            continue
        v = values[kind] if values[kind] is not None else trajectory.torques(robot, t)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(v >= 0, v / hi, v / lo)
        u[:, ~np.isfinite(hi)] = np.nan  # no limit on that joint: no line
        util[kind] = u
        bounds[kind] = (lo.copy(), hi.copy())
    return Motion(t, s.q, frames, tool, util, bounds)
