"""The planners' errors: a plan over its limits, and a solver that stopped without a verdict.

Both are raised, never returned: ``InfeasibleError`` (a ``ValueError``) when no
timing meets the limits, ``ConvergenceError`` (a ``RuntimeError``) when an
optimisation stopped without a solution and without proving there is none. Bad
input (a waypoint outside the joint range, a malformed limit) is a plain
``ValueError``.
"""

from __future__ import annotations

from typing import Any


class InfeasibleError(ValueError):
    """No trajectory satisfies the limits; the message says which limit failed where.

    Attributes (``None`` where they do not apply): ``limit`` (``"torque"``,
    ``"velocity"``, ...), ``joint`` (index from 0; the message counts joints
    from 1 and names them, ``"joint 2 (shoulder)"``, as the command line
    does), ``where`` (a path position, a waypoint index from 0 or a time, as
    the message says; waypoints in messages count from 1).
    """

    def __init__(
        self, message: str, *, limit: str | None = None, joint: int | None = None, where: Any = None
    ) -> None:
        super().__init__(message)
        self.limit = limit
        self.joint = joint
        self.where = where


class ConvergenceError(RuntimeError):
    """IPOPT stopped without a solution and without proving the problem infeasible
    (iteration limit, failed restoration, ...): the motion may well exist.

    Attributes: ``status`` (IPOPT's return status), ``solves`` (one dict per
    NLP solved: status, iterations).
    """

    def __init__(self, message: str, *, status: str = "", solves: list | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.solves = solves or []
