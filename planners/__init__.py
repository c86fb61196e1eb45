"""Trajectory planning on trajdyn's dynamics: time-optimal, jerk-limited and optimal control.

Every planner returns a ``planners.Trajectory``; ``planners.check`` re-samples
any trajectory densely against ``planners.Limits``; a planner that finds no
feasible motion raises ``planners.InfeasibleError`` (never returns None).
"""

from planners.cartesian import CartesianPath, CartesianPathError
from planners.clearance import ClearanceReport, clearance_check
from planners.errors import ConvergenceError, InfeasibleError
from planners.interpolation import jerk_limited
from planners.limits import Limits
from planners.ocp.planner import optimal
from planners.path import JointPath
from planners.pathfinding import PlannedPath, collision_free_path
from planners.scene import Obstacle, Scene
from planners.topp.planner import time_optimal
from planners.trajectory import Sample, Trajectory
from planners.verification.report import CheckReport, Violation, check

__all__ = [
    "CartesianPath",
    "CartesianPathError",
    "CheckReport",
    "ClearanceReport",
    "ConvergenceError",
    "InfeasibleError",
    "JointPath",
    "Limits",
    "Obstacle",
    "PlannedPath",
    "Sample",
    "Scene",
    "Trajectory",
    "Violation",
    "check",
    "clearance_check",
    "collision_free_path",
    "jerk_limited",
    "optimal",
    "time_optimal",
]
