"""MuJoCo as the plant: validate a controller on an engine it was not designed with.

``MujocoPlant.from_urdf(path)`` builds a MuJoCo model from the same URDF as
``trajdyn.Robot.from_urdf(path)`` with MuJoCo's own URDF import, and steps it
with the commanded torque applied per joint (``qfrc_applied``), held over the
control period (zero-order hold) and integrated in ``round(dt / timestep)``
MuJoCo steps. The physics is MuJoCo's: joint limits as its (soft) limit
constraints, URDF ``damping`` as its joint damping (integrated implicitly by
its Euler integrator, so stiff URDF damping is stable), URDF ``friction`` as
its ``frictionloss``; contacts are off unless asked for (an arm's own collision
geometry often overlaps at the joints).

The URDF is adapted only where trajdyn's import differs: ``<visual>`` elements
are dropped and ``<collision>`` meshes whose files cannot be found are
stripped (public robot files refer to ``package://`` meshes that are rarely
installed); ``fixed_joints`` are locked exactly as ``Robot.from_urdf`` locks
them (the joint becomes fixed, its position folded into its origin).

``mujoco`` is an optional dependency: ``pip install ".[mujoco]"``.
"""

from __future__ import annotations

import copy
import itertools
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from controllers.plants.base import Plant
from trajdyn.robot import Robot

EXTRA = 'pip install ".[mujoco]"'


class MujocoUnavailable(ImportError):
    """The ``mujoco`` package is not installed (the ``mujoco`` extra)."""


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError as exc:
        raise MujocoUnavailable(
            f"the MuJoCo plant needs the `mujoco` package: install the extra with {EXTRA}"
        ) from exc
    return mujoco


def _floats(text: str | None, k: int) -> np.ndarray:
    if not text:
        return np.zeros(k)
    return np.array([float(x) for x in text.split()], dtype=float)


def _lock(joint: ET.Element, value: float) -> None:
    """Make ``joint`` fixed at ``value``: origin * motion(value) becomes its origin."""
    kind = joint.get("type")
    origin = joint.find("origin")
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    xyz, rpy = _floats(origin.get("xyz"), 3), _floats(origin.get("rpy"), 3)
    axis_el = joint.find("axis")
    axis = _floats(axis_el.get("xyz") if axis_el is not None else "1 0 0", 3)
    axis = axis / np.linalg.norm(axis)
    R = Rotation.from_euler("xyz", rpy)  # URDF rpy: fixed axes x, y, z
    if kind in ("revolute", "continuous"):
        R = R * Rotation.from_rotvec(axis * value)
    elif kind == "prismatic":
        xyz = xyz + R.apply(axis * value)
    origin.set("xyz", " ".join(repr(float(x)) for x in xyz))
    origin.set("rpy", " ".join(repr(float(x)) for x in R.as_euler("xyz")))
    joint.set("type", "fixed")
    for tag in ("mimic", "limit", "dynamics", "axis"):
        for el in joint.findall(tag):
            joint.remove(el)


def urdf_for_mujoco(
    path: str, fixed_joints: Sequence[str] | Mapping[str, float] | None = None
) -> str:
    """The URDF text MuJoCo loads: visuals dropped, missing collision meshes stripped,
    ``fixed_joints`` locked (names at 0, or a mapping name -> position)."""
    tree = ET.parse(path)  # noqa: S314 (the user's own robot file, as Robot.from_urdf reads it)
    root = tree.getroot()
    base = os.path.dirname(os.path.abspath(path))
    for link in root.findall("link"):
        for el in link.findall("visual"):
            link.remove(el)
        for el in link.findall("collision"):
            mesh = el.find("geometry/mesh")
            if mesh is not None:
                name = mesh.get("filename", "")
                if name.startswith("package://") or not os.path.exists(os.path.join(base, name)):
                    link.remove(el)
    locks: dict[str, float] = {}
    if isinstance(fixed_joints, Mapping):
        locks = {k: float(v) for k, v in fixed_joints.items()}
    elif fixed_joints:
        locks = dict.fromkeys(fixed_joints, 0.0)
    joints = {j.get("name"): j for j in root.findall("joint")}
    for name, value in locks.items():
        if name not in joints:
            raise ValueError(f"fixed_joints: no joint named {name!r} in {path}")
        _lock(joints[name], value)
    ext = ET.SubElement(root, "mujoco")
    ET.SubElement(ext, "compiler", {"meshdir": base, "strippath": "false"})
    return ET.tostring(root, encoding="unicode")


class MujocoPlant(Plant):
    """A MuJoCo model stepped with joint torques; see the module docstring.

    ``model``: a ``mujoco.MjModel``; ``robot``: the ``trajdyn.Robot`` of the same
    arm (its joint names pick MuJoCo's joints; limits and torque limits for
    ``simulate``); ``timestep``: the longest MuJoCo step (s), each period is
    split into ``round(dt / timestep)`` equal steps (at least one).
    ``model`` and ``data`` stay reachable for changes (``model.opt``, masses).
    """

    def __init__(self, model: Any, robot: Robot, timestep: float = 2e-4) -> None:
        mj = _mujoco()
        if not isinstance(robot, Robot):
            raise ValueError(f"robot: expected a trajdyn.Robot, got {type(robot).__name__}")
        if not (np.isfinite(timestep) and timestep > 0):
            raise ValueError(f"timestep: expected a positive number of seconds, got {timestep}")
        self._mj = mj
        self.model, self.robot, self.timestep = model, robot, float(timestep)
        self.data = mj.MjData(model)
        names = robot.joint_names
        mj_names = [model.joint(i).name for i in range(model.njnt)]
        missing = [x for x in names if x not in mj_names]
        extra = [x for x in mj_names if x not in names]
        if missing or extra:
            raise ValueError(
                f"model: MuJoCo's joints {mj_names} do not match the robot's {names}"
                + (f" (lock {extra} with fixed_joints)" if extra else "")
            )
        ids = [mj_names.index(x) for x in names]
        self.qadr = np.array([model.jnt_qposadr[i] for i in ids])
        self.dadr = np.array([model.jnt_dofadr[i] for i in ids])
        model.opt.gravity[:] = np.asarray(robot.gravity, dtype=float)

    @classmethod
    def from_urdf(
        cls,
        path: str,
        *,
        fixed_joints: Sequence[str] | Mapping[str, float] | None = None,
        tool: str | None = None,
        timestep: float = 2e-4,
        contacts: bool = False,
    ) -> MujocoPlant:
        """MuJoCo's import of the URDF at ``path`` and ``Robot.from_urdf(path, ...)`` beside it.

        ``fixed_joints``, ``tool``: as for ``Robot.from_urdf``; ``contacts``:
        keep MuJoCo's contacts (off by default).
        """
        mj = _mujoco()
        if not os.path.exists(path):
            raise ValueError(f"path: no such URDF file: {path}")
        robot = Robot.from_urdf(path, fixed_joints=fixed_joints, tool=tool)
        model = mj.MjModel.from_xml_string(urdf_for_mujoco(path, fixed_joints))
        if not contacts:
            model.opt.disableflags |= int(mj.mjtDisableBit.mjDSBL_CONTACT)
        return cls(model, robot, timestep)

    def variant(
        self, mass: float = 1.0, friction: float = 1.0, payload: float = 0.0, point: Any = None
    ) -> MujocoPlant:
        """A copy with every body's mass and inertia times ``mass``, damping and
        frictionloss times ``friction``, and a point mass of ``payload`` kg at
        ``point`` (3,) of the last joint's body frame, default the robot's tool
        point: where ``controllers.tune.with_payload`` puts it on trajdyn's model
        (that body's frame is trajdyn's last link frame)."""
        mj = self._mj
        m = copy.copy(self.model)
        m.body_mass[1:] *= mass
        m.body_inertia[1:] *= mass
        m.dof_damping[:] *= friction
        m.dof_frictionloss[:] *= friction
        if payload < 0 or not np.isfinite(payload):
            raise ValueError(f"payload: expected a non-negative mass in kg, got {payload!r}")
        p = np.asarray(self.robot.tool, dtype=float)[:3, 3] if point is None else point
        p = np.asarray(p, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"point: expected 3 finite coordinates (m), got {point!r}")
        if payload > 0:
            b = int(m.dof_bodyid[self.dadr[-1]])
            m1, c1 = float(m.body_mass[b]), m.body_ipos[b].copy()
            R = np.zeros(9)
            mj.mju_quat2Mat(R, m.body_iquat[b])
            R = R.reshape(3, 3)
            I1 = R @ np.diag(m.body_inertia[b]) @ R.T
            mt = m1 + payload
            c = (m1 * c1 + payload * p) / mt
            d1, d2 = c1 - c, p - c
            eye = np.eye(3)
            I = I1 + m1 * (d1 @ d1 * eye - np.outer(d1, d1))
            I = I + payload * (d2 @ d2 * eye - np.outer(d2, d2))
            w, V = np.linalg.eigh(I)
            if np.linalg.det(V) < 0:
                V[:, 0] = -V[:, 0]
            quat = np.zeros(4)
            mj.mju_mat2Quat(quat, V.flatten())
            m.body_mass[b], m.body_ipos[b], m.body_inertia[b], m.body_iquat[b] = mt, c, w, quat
        out = MujocoPlant(m, self.robot, self.timestep)
        mj.mj_setConst(m, out.data)
        return out

    def reset(self) -> None:
        self._mj.mj_resetData(self.model, self.data)

    def step(self, q: Any, qd: Any, tau: Any, dt: float) -> tuple[np.ndarray, np.ndarray]:
        m, d = self.model, self.data
        k = max(1, round(dt / self.timestep))
        m.opt.timestep = dt / k
        d.qpos[self.qadr] = q
        d.qvel[self.dadr] = qd
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[self.dadr] = tau
        bad = int(self._mj.mjtWarning.mjWARN_BADQACC)
        before = int(d.warning[bad].number)
        for _ in range(k):
            self._mj.mj_step(m, d)
        if int(d.warning[bad].number) > before:
            # MuJoCo resets the state after an unstable step: report it as diverged (NaN)
            nan = np.full(len(self.qadr), np.nan)
            return nan, nan.copy()
        return d.qpos[self.qadr].copy(), d.qvel[self.dadr].copy()

    def inverse(self, q: Any, qd: Any, qdd: Any) -> np.ndarray:
        """MuJoCo's inverse dynamics ``mj_inverse`` (n,): the joint forces for ``qdd``,
        passive forces (damping) included, constraint forces (limits, frictionloss) too."""
        m, d = self.model, self.data
        d.qpos[self.qadr], d.qvel[self.dadr], d.qacc[self.dadr] = q, qd, qdd
        self._mj.mj_inverse(m, d)
        return d.qfrc_inverse[self.dadr].copy()


def variations(
    plant: MujocoPlant,
    *,
    payload: float = 1.0,
    mass: float = 0.2,
    friction: float = 0.5,
    combine: bool = False,
) -> dict[str, MujocoPlant]:
    """Named MuJoCo plant variants, as ``controllers.tune.plant_variations`` makes
    and names them for trajdyn's model (the payload at the tool point): one change
    at a time, or with ``combine=True`` every combination of {0, payload} x
    {1 - mass, 1, 1 + mass} x {1 - friction, 1, 1 + friction}."""
    if combine:
        out = {}
        for p, ms, fs in itertools.product(
            (0.0, payload), (1 - mass, 1.0, 1 + mass), (1 - friction, 1.0, 1 + friction)
        ):
            name = f"payload {p:g} kg, mass x{ms:g}, friction x{fs:g}"
            out[name] = plant.variant(mass=ms, friction=fs, payload=p)
        return out
    out = {"nominal": plant}
    if payload > 0:
        out[f"payload {payload:g} kg"] = plant.variant(payload=payload)
    if mass > 0:
        out[f"mass -{100 * mass:g}%"] = plant.variant(mass=1 - mass)
        out[f"mass +{100 * mass:g}%"] = plant.variant(mass=1 + mass)
    if friction > 0:
        out[f"friction x{1 - friction:g}"] = plant.variant(friction=1 - friction)
        out[f"friction x{1 + friction:g}"] = plant.variant(friction=1 + friction)
    return out
