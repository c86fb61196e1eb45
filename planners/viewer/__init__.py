"""The plan as one self-contained 3-D page: the arm moving, the tool path, the
scene's obstacles and the joints' velocity and torque utilisation over time.

``write_html(path, trajectory, robot, scene=..., limits=...)`` samples the
motion in Python (every link's pose from ``trajdyn.fkine``, the tool pose, the
utilisation) and embeds the samples in an HTML page with its own small Canvas
renderer (``viewer.js``), so the page works offline and its script only
interpolates between the embedded frames and draws.
"""

from planners.viewer.page import write_html

__all__ = ["write_html"]
