"""Tool-space paths: lines, arcs and joint moves as a joint path the planners take.

``CartesianPath(robot, q0, segments, tool=..., blend=0.0)`` (``tool_path``)
follows MoveIt Pilz's LIN / CIRC / PTP segments by IK continuation and is a
path as ``planners.JointPath`` and toppra's interpolators are:
``planners.time_optimal(robot, path, limits)`` plans along it. ``geometry``
holds the segments' poses by arc length.
"""

from planners.cartesian.tool_path import CartesianPath, CartesianPathError

__all__ = ["CartesianPath", "CartesianPathError"]
