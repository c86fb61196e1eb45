"""Plants for the closed loop: what ``controllers.simulate`` steps between periods.

- ``base``: the ``Plant`` interface (``step``, ``reset``, ``robot``);
- ``robot``: ``RobotPlant``, trajdyn's own model (RK4, stick-slip, stiff damping);
- ``mujoco``: ``MujocoPlant``, MuJoCo's import of the same URDF (optional extra).
"""

from controllers.plants.base import Plant
from controllers.plants.mujoco import MujocoPlant, MujocoUnavailable
from controllers.plants.robot import MAX_SUBSTEPS, STIFF_HL, RobotPlant, as_plant, stiff_substeps

__all__ = [
    "MAX_SUBSTEPS",
    "STIFF_HL",
    "MujocoPlant",
    "MujocoUnavailable",
    "Plant",
    "RobotPlant",
    "as_plant",
    "stiff_substeps",
]
