"""Trajectory planning on trajdyn's dynamics: time-optimal, jerk-limited and optimal control.

Every planner returns a ``planners.Trajectory``; ``planners.check`` re-samples
any trajectory densely against ``planners.Limits``; a planner that finds no
feasible motion raises ``planners.InfeasibleError`` (never returns None).
"""

from planners.cartesian import CartesianPath, CartesianPathError
from planners.errors import ConvergenceError, InfeasibleError
from planners.interpolation import jerk_limited
from planners.limits import Limits
from planners.ocp.planner import optimal
from planners.path import JointPath
from planners.topp.planner import time_optimal
from planners.trajectory import Sample, Trajectory
from planners.verification.report import CheckReport, Violation, check

__all__ = [
    "CartesianPath",
    "CartesianPathError",
    "CheckReport",
    "ConvergenceError",
    "InfeasibleError",
    "JointPath",
    "Limits",
    "Sample",
    "Trajectory",
    "Violation",
    "check",
    "jerk_limited",
    "optimal",
    "time_optimal",
]
