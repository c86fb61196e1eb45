"""The UR5's and the Panda's tool placements by Pinocchio's own kinematics: the
independent oracle the Cartesian planner and controller tests check against."""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin

from trajdyn import models


@functools.cache
def arm(name: str):
    """(robot, Pinocchio model, its data, the tool frame's id) of "ur5" or "panda"."""
    robot = {"ur5": models.ur5, "panda": models.panda}[name]()
    model = robot.to_pinocchio()
    return robot, model, model.createData(), model.getFrameId("tool")


def placements(name: str, q: np.ndarray) -> np.ndarray:
    """(N, 4, 4) tool placements of arm ``name`` at (N, n) configurations ``q``."""
    _, model, data, fid = arm(name)
    out = np.empty((len(q), 4, 4))
    for k, qk in enumerate(q):
        pin.framesForwardKinematics(model, data, qk)
        out[k] = data.oMf[fid].homogeneous
    return out
