"""URDF and Pinocchio interop: serial chains in, serial chains out.

A URDF is parsed by Pinocchio (``pin.buildModelFromUrdf``) and the resulting
``pin.Model`` converted; trajdyn does not read the XML itself, so whatever
Pinocchio makes of a file (fixed-joint merging, axes, limits) is what trajdyn
gets. The conversion is exact, not approximate:

- Frames. trajdyn's ``"urdf"`` link frame i is Pinocchio's joint frame i, which
  is the URDF child link frame of joint i. ``Link.origin`` is
  ``model.jointPlacements[i]`` (the joint frame in its parent joint frame; for
  joint 1, in the world), ``Link.axis`` the joint axis in that frame, any
  direction. The robot's ``base`` is the identity (Pinocchio's universe is the
  world).
- Fixed joints. Pinocchio merges the inertia of every link hung on a fixed joint
  into the moving body before it (``model.inertias``), and keeps the link as a
  frame; mass on links after a fixed joint is therefore counted. Mass on links
  fixed to the root (the universe) never moves and has no effect on the joint
  torques; it is dropped.
- Joints: revolute (``JointModelRX/RY/RZ``, ``RevoluteUnaligned``), continuous
  (the unbounded revolute joints, stored by Pinocchio as (cos q, sin q), nq = 2;
  trajdyn uses the angle q, see ``q_to_pinocchio``/``q_from_pinocchio``) and
  prismatic (``PX/PY/PZ``, ``PrismaticUnaligned``). Anything else (floating,
  planar, spherical, helical, composite, mimic ...) raises ``ValueError``.
- Chains only: a tree (two joints with the same parent), a floating base or
  a ``<mimic>`` joint raises ``ValueError``; ``fixed_joints`` locks joints (a gripper's fingers) the
  way ``pin.buildReducedModel`` does, which usually turns a tree into a chain.
  ``gripper_joints`` names the joints that look like a gripper's (a ``<mimic>``
  joint and the joint it mimics, or a joint or link named finger, gripper or
  jaw), for a caller to suggest locking them.
- Limits: position limits (``qlim``; none for a continuous joint), velocity
  (``qd_max``) and effort (``tau_max``) limits; a limit that is zero, infinite
  or Pinocchio's "no limit" value (the largest double) becomes ``None``.
- Drive terms: URDF ``<dynamics damping="b" friction="f"/>`` become viscous
  ``B = b`` and Coulomb ``Tc = (f, -f)`` with gear ratio ``G = 1``; Pinocchio's
  ``model.armature`` is the joint-side motor inertia ``G^2 Jm`` (``Jm`` with
  ``G = 1``). Pinocchio's ``rnea`` ignores damping and friction, so a model
  with friction agrees with Pinocchio only after ``Robot.without_friction()``
  (or after subtracting ``trajdyn.friction``).

``to_pinocchio`` goes the other way for any robot (DH or URDF links): one joint
per link, armature ``G^2 Jm``, joint-side viscous ``G^2 B`` as damping and
joint-side Coulomb ``|G| Tc`` as the dry friction bounds, gravity, limits, a
frame per link frame and one for the tool.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from trajdyn.chain import chain
from trajdyn.robot import Link, Robot, register_conversions

_REVOLUTE = {
    "JointModelRX",
    "JointModelRY",
    "JointModelRZ",
    "JointModelRevoluteUnaligned",
}
_CONTINUOUS = {
    "JointModelRUBX",
    "JointModelRUBY",
    "JointModelRUBZ",
    "JointModelRevoluteUnboundedUnaligned",
}
_PRISMATIC = {
    "JointModelPX",
    "JointModelPY",
    "JointModelPZ",
    "JointModelPrismaticUnaligned",
}
_NO_LIMIT = 1e300  # Pinocchio's default bounds are +-numeric_limits<double>::max()

# Names used by to_pinocchio for the frames it adds.
TOOL_FRAME = "tool"


def _pin() -> Any:
    try:
        import pinocchio
    except ImportError as exc:  # pragma: no cover - pin is a dependency
        raise ImportError("trajdyn.urdf needs Pinocchio: pip install pin") from exc
    return pinocchio


def urdf_model(path: str | os.PathLike) -> tuple[str, Any]:
    """The URDF file's path (str) and the Pinocchio model built from it.

    Raises ``ValueError`` for a missing or unparsable file.
    """
    pin = _pin()
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"path: no URDF file at {path!r}")
    try:
        model = pin.buildModelFromUrdf(path)
    except (RuntimeError, ValueError) as exc:
        raise ValueError(f"path: Pinocchio could not parse {path!r}: {exc}") from None
    return path, model


def from_urdf(
    path: str | os.PathLike,
    *,
    fixed_joints: Sequence[str] | Mapping[str, float] | None = None,
    tool: str | Any | None = None,
    name: str | None = None,
    gravity: Any = None,
) -> Robot:
    """Load the serial chain of a URDF file through Pinocchio.

    ``fixed_joints``: names of joints to lock, at their neutral position (a
    list) or at given positions (a mapping name -> q, rad or m), as
    ``pin.buildReducedModel`` does. ``tool``: the name of a URDF link (or any
    Pinocchio frame) rigidly attached to the last moving link, whose frame
    becomes the tool frame, or a 4x4 transform in the last link frame; default
    the last link frame. ``name``: the robot's name (default the URDF's).
    ``gravity``: (3,) world frame (default Pinocchio's, (0, 0, -9.81)).

    Raises ``ValueError`` for a missing or unparsable file, a tree, a floating
    base, an unlocked ``<mimic>`` joint or a joint type trajdyn does not model.
    """
    pin = _pin()
    path, model = urdf_model(path)
    _check_mimic(pin, path, fixed_joints)
    return from_pinocchio(model, fixed_joints=fixed_joints, tool=tool, name=name, gravity=gravity)


def _check_mimic(pin: Any, path: str, fixed: Any) -> None:
    """Refuse ``<mimic>`` joints that are not locked: read as independent joints they
    would silently add degrees of freedom the robot does not have."""
    try:
        coupled = pin.buildModelFromUrdf(path, True)
    except TypeError:  # pragma: no cover - a Pinocchio without mimic support
        return
    mimics = [
        coupled.names[j]
        for j in range(1, coupled.njoints)
        if coupled.joints[j].shortname() == "JointModelMimic"
    ]
    locked = {fixed} if isinstance(fixed, str) else set(fixed or ())
    free = [name for name in mimics if name not in locked]
    if free:
        raise ValueError(
            f"path: joints {free} mimic other joints (<mimic>); trajdyn has no coupled "
            "joints: lock them with fixed_joints=[...]"
        )


_GRIPPER_WORDS = re.compile(r"finger|gripper|jaw", re.IGNORECASE)


def gripper_joints(path: str | os.PathLike) -> dict[str, str]:
    """The moving joints of a URDF that look like a gripper's, each with why.

    A ``<mimic>`` joint ("mimics J") and the joint J it follows ("mimicked by
    M"), then any other moving joint whose name or child link's name contains
    finger, gripper or jaw ("named ..."), in the file's joint order. Read
    through Pinocchio (with mimic joints kept as such). Returns ``{name: reason}``;
    empty when nothing looks like a gripper. Raises ``ValueError`` as
    ``from_urdf`` does for a missing or unparsable file.
    """
    pin = _pin()
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"path: no URDF file at {path!r}")
    try:
        model = pin.buildModelFromUrdf(path, True)
    except TypeError:  # pragma: no cover - a Pinocchio without mimic support
        model = pin.buildModelFromUrdf(path)
    except (RuntimeError, ValueError) as exc:
        raise ValueError(f"path: Pinocchio could not parse {path!r}: {exc}") from None
    found: dict[str, str] = {}
    joints = range(1, model.njoints)
    mimic = {j for j in joints if model.joints[j].shortname() == "JointModelMimic"}
    for j in sorted(mimic):
        # a mimic joint shares its configuration index with the joint it follows
        lead = [
            i for i in joints if i not in mimic and model.joints[i].idx_q == model.joints[j].idx_q
        ]
        if lead:
            found.setdefault(model.names[lead[0]], f"mimicked by {model.names[j]}")
            found[model.names[j]] = f"mimics {model.names[lead[0]]}"
        else:  # pragma: no cover - a mimic of nothing Pinocchio kept
            found[model.names[j]] = "a mimic joint"
    children = {f.parentJoint: f.name for f in reversed(model.frames) if f.type == pin.BODY}
    for j in joints:
        name = model.names[j]
        if j in mimic or name in found or model.joints[j].nv == 0:
            continue
        for label in (name, children.get(j, "")):
            m = _GRIPPER_WORDS.search(label)
            if m:
                found[name] = f"named {label!r}"
                break
    order = {model.names[j]: j for j in joints}
    return dict(sorted(found.items(), key=lambda kv: order[kv[0]]))


def from_pinocchio(
    model: Any,
    *,
    fixed_joints: Sequence[str] | Mapping[str, float] | None = None,
    tool: str | Any | None = None,
    name: str | None = None,
    gravity: Any = None,
) -> Robot:
    """Convert a ``pinocchio.Model`` of a serial chain (see the module docstring).

    Keywords as for ``from_urdf``. The model is not modified.
    """
    pin = _pin()
    if not isinstance(model, pin.Model):
        raise ValueError(f"model: expected a pinocchio.Model, got {type(model).__name__}")
    if fixed_joints:
        model = _lock(pin, model, fixed_joints)
    _check_chain(model)
    links = [_link(pin, model, i) for i in range(1, model.njoints)]
    g = np.array(model.gravity.linear) if gravity is None else gravity
    return Robot(
        links=tuple(links),
        name=name or model.name or "robot",
        gravity=g,
        tool=_tool(pin, model, tool),
    )


def _lock(pin: Any, model: Any, fixed: Sequence[str] | Mapping[str, float]) -> Any:
    """``pin.buildReducedModel`` with the named joints locked."""
    if isinstance(fixed, str):
        fixed = [fixed]
    positions = dict(fixed) if isinstance(fixed, Mapping) else dict.fromkeys(fixed)
    q_ref = pin.neutral(model)
    ids = []
    for jname, value in positions.items():
        if not model.existJointName(jname):
            names = list(model.names)[1:]
            raise ValueError(f"fixed_joints: no joint named {jname!r}; the joints are {names}")
        jid = model.getJointId(jname)
        joint = model.joints[jid]
        if joint.nv != 1:
            raise ValueError(
                f"fixed_joints: {jname!r} ({joint.shortname()}) has {joint.nv} degrees "
                "of freedom; give no position for it or lock it in Pinocchio"
            )
        if value is not None:
            x = float(value)
            if not math.isfinite(x):
                raise ValueError(f"fixed_joints: position of {jname!r} is not finite")
            if joint.nq == 2:
                q_ref[joint.idx_q : joint.idx_q + 2] = (math.cos(x), math.sin(x))
            else:
                q_ref[joint.idx_q] = x
        if joint.nq == 1:  # a joint locked outside its range is a pose the robot cannot take
            x = float(q_ref[joint.idx_q])
            lo, hi = (
                float(b[joint.idx_q]) for b in (model.lowerPositionLimit, model.upperPositionLimit)
            )
            if (lo > -_NO_LIMIT and x < lo) or (hi < _NO_LIMIT and x > hi):
                raise ValueError(
                    f"fixed_joints: {jname!r} locked at {x:.6g} is outside its limits "
                    f"[{lo:.6g}, {hi:.6g}]; give a position inside them"
                )
        ids.append(jid)
    return pin.buildReducedModel(model, sorted(ids), q_ref)


def _check_chain(model: Any) -> None:
    if model.njoints < 2:
        raise ValueError("model: no moving joints (a robot needs at least one)")
    for i in range(1, model.njoints):
        jtype = model.joints[i].shortname()
        if "FreeFlyer" in jtype or (i == 1 and jtype in ("JointModelPlanar",)):
            raise ValueError(
                f"model: joint {model.names[i]!r} is a floating base ({jtype}); trajdyn "
                "models fixed-base serial chains only (build the model without a root joint)"
            )
        if jtype not in _REVOLUTE | _CONTINUOUS | _PRISMATIC:
            raise ValueError(
                f"model: joint {model.names[i]!r} is a {jtype}; trajdyn supports revolute, "
                "continuous and prismatic joints only"
            )
    for i in range(2, model.njoints):
        if model.parents[i] != i - 1:
            parent = model.parents[i]
            kids = [j for j in range(1, model.njoints) if model.parents[j] == parent]
            siblings = [model.names[j] for j in kids]
            raise ValueError(
                f"model: a tree, not a chain: joints {siblings} all hang on "
                f"{model.names[parent]!r}; trajdyn supports serial chains only (lock the extra "
                "branches with fixed_joints=[...])"
            )


def _motion_axis(pin: Any, model: Any, i: int) -> tuple[bool, np.ndarray]:
    """(revolute, axis) of joint i from its constant motion subspace S (6, 1)."""
    joint = model.joints[i]
    jdata = joint.createData()
    q = pin.neutral(model)[joint.idx_q : joint.idx_q + joint.nq]
    joint.calc(jdata, q)
    S = np.array(jdata.S).reshape(6)
    lin, ang = S[:3], S[3:]
    revolute = joint.shortname() not in _PRISMATIC
    axis = ang if revolute else lin
    return revolute, axis / np.linalg.norm(axis)


def _limit(x: float) -> float | None:
    x = float(x)
    return None if not math.isfinite(x) or x <= 0 or x >= _NO_LIMIT else x


def _link(pin: Any, model: Any, i: int) -> Link:
    joint = model.joints[i]
    jname = model.names[i]
    iq, iv = joint.idx_q, joint.idx_v
    revolute, axis = _motion_axis(pin, model, i)
    inertia = model.inertias[i]
    Ic = np.array(inertia.inertia)
    Ic = 0.5 * (Ic + Ic.T)
    qlim = None
    if joint.nq == 1:
        lo, hi = float(model.lowerPositionLimit[iq]), float(model.upperPositionLimit[iq])
        lo_set, hi_set = math.isfinite(lo) and lo > -_NO_LIMIT, math.isfinite(hi) and hi < _NO_LIMIT
        if lo_set and hi_set:
            qlim = (lo, hi)
        elif lo_set or hi_set:
            raise ValueError(
                f"joint {jname!r}: one-sided position limit ({lo}, {hi}) is not representable"
            )
    tc_hi, tc_lo = _dry_friction(model, iv)
    return Link(
        joint="revolute" if revolute else "prismatic",
        convention="urdf",
        origin=np.array(model.jointPlacements[i].homogeneous),
        axis=axis,
        m=float(inertia.mass),
        r=np.array(inertia.lever),
        I=Ic,
        Jm=float(model.armature[iv]),
        G=1.0,
        B=float(model.damping[iv]),
        Tc=(tc_hi, tc_lo),
        qlim=qlim,
        qd_max=_limit(model.velocityLimit[iv]),
        tau_max=_limit(model.effortLimit[iv]),
        name=jname,
        physical=_triangle(Ic),
    )


def _dry_friction(model: Any, iv: int) -> tuple[float, float]:
    """Coulomb friction (Tc+, Tc-) of dof iv; Pinocchio 3 has a symmetric ``friction``."""
    if hasattr(model, "upperDryFrictionLimit"):
        hi = float(model.upperDryFrictionLimit[iv])
        lo = float(model.lowerDryFrictionLimit[iv])
        return abs(hi), -abs(lo)
    f = abs(float(model.friction[iv]))
    return f, -f


def _triangle(Ic: np.ndarray) -> bool:
    """Whether the principal moments satisfy the triangle inequality (a physical body)."""
    eig = np.linalg.eigvalsh(Ic)
    scale = max(1.0, float(np.abs(Ic).max()))
    return bool(eig[2] <= eig[0] + eig[1] + 1e-12 * scale)


def _tool(pin: Any, model: Any, tool: Any) -> Any:
    if tool is None:
        return np.eye(4)
    if not isinstance(tool, str):
        return tool  # a 4x4, checked by Robot
    if not model.existFrame(tool):
        raise ValueError(f"tool: no frame named {tool!r} in the model")
    frame = model.frames[model.getFrameId(tool)]
    last = model.njoints - 1
    if frame.parentJoint != last:
        raise ValueError(
            f"tool: frame {tool!r} is attached to joint {model.names[frame.parentJoint]!r}, "
            f"not to the last joint {model.names[last]!r}"
        )
    return np.array(frame.placement.homogeneous)


def q_to_pinocchio(model: Any, q: Any) -> np.ndarray:
    """trajdyn joint positions (n,) or (N, n) -> Pinocchio configurations (nq,) or (N, nq).

    A continuous joint's angle becomes (cos q, sin q); other joints are copied.
    """
    q = np.asarray(q, dtype=float)
    out = np.empty((*q.shape[:-1], model.nq))
    for i in range(1, model.njoints):
        joint = model.joints[i]
        x = q[..., joint.idx_v]
        if joint.nq == 2:
            out[..., joint.idx_q] = np.cos(x)
            out[..., joint.idx_q + 1] = np.sin(x)
        else:
            out[..., joint.idx_q] = x
    return out


def q_from_pinocchio(model: Any, q: Any) -> np.ndarray:
    """Pinocchio configurations (nq,) or (N, nq) -> trajdyn joint positions (nv,) or (N, nv)."""
    q = np.asarray(q, dtype=float)
    out = np.empty((*q.shape[:-1], model.nv))
    for i in range(1, model.njoints):
        joint = model.joints[i]
        if joint.nq == 2:
            c, s = q[..., joint.idx_q], q[..., joint.idx_q + 1]
            out[..., joint.idx_v] = np.arctan2(s, c)
        else:
            out[..., joint.idx_v] = q[..., joint.idx_q]
    return out


def link_frame_names(robot: Robot) -> list[str]:
    """Names of the Pinocchio frames that ``to_pinocchio`` puts at the link frames."""
    return [f"{jname}_link" for jname in robot.joint_names]


def to_pinocchio(robot: Robot) -> Any:
    """``robot`` as a ``pinocchio.Model``: one joint per link, named as ``robot.joint_names``.

    Joint i's frame is trajdyn's link frame i for ``"urdf"`` links (the joint is
    then ``RevoluteUnaligned``/``PrismaticUnaligned`` about ``Link.axis``) and
    the joint frame (z = joint axis, ``RZ``/``PZ``) for DH links, whose link frame
    is elsewhere on the body. Inertias, armature (``G^2 Jm``), damping
    (``G^2 B``), dry friction (``|G| Tc``), limits and gravity are carried over;
    the robot's base is folded into joint 1's placement. Frames: one BODY frame
    per link frame (``link_frame_names``) and an OP_FRAME ``"tool"`` at the
    tool. Pinocchio's ``rnea``/``aba`` ignore damping and friction.
    """
    pin = _pin()
    names = robot.joint_names
    if len(set(names)) != len(names):
        raise ValueError(f"robot: joint names must be unique for Pinocchio, got {names}")
    ch = chain(robot)
    model = pin.Model()
    model.name = robot.name
    n = robot.n
    prev_F = np.eye(4)  # pin joint frame i-1 in trajdyn joint frame i-1 (world for 0)
    parent = 0
    F_all = []
    for i, link in enumerate(robot.links):
        # F: Pinocchio's joint frame in trajdyn's joint frame i (z = joint axis).
        F = ch.B[i] if link.convention == "urdf" else np.eye(4)
        F_all.append(F)
        P = np.eye(4)
        P[:3, :3], P[:3, 3] = ch.R[i], ch.p[i]
        placement = np.linalg.solve(prev_F, P @ F)
        axis = F[:3, :3].T @ np.array([0.0, 0.0, 1.0])
        if link.revolute:
            jm = pin.JointModelRevoluteUnaligned(axis)
        else:
            jm = pin.JointModelPrismaticUnaligned(axis)
        jname = names[i]
        jid = model.addJoint(parent, jm, _se3(pin, placement), jname)
        model.addJointFrame(jid, -1)
        # inertia: chain keeps it about the joint-frame origin; re-express in F
        m, h, Io = ch.m[i], ch.h[i], ch.Io[i]
        c = h / m if m > 0 else np.zeros(3)
        Ic = Io - m * (float(c @ c) * np.eye(3) - np.outer(c, c))
        RF, pF = F[:3, :3], F[:3, 3]
        cF = RF.T @ (c - pF)
        IcF = RF.T @ Ic @ RF
        body = pin.Inertia(float(m), cF, 0.5 * (IcF + IcF.T))
        model.appendBodyToJoint(jid, body, pin.SE3.Identity())
        frame = _se3(pin, np.linalg.solve(F, ch.B[i]))
        model.addBodyFrame(link_frame_names(robot)[i], jid, frame, -1)
        prev_F = F
        parent = jid
    model.addFrame(
        pin.Frame(
            TOOL_FRAME,
            n,
            model.getFrameId(link_frame_names(robot)[-1]),
            _se3(pin, np.linalg.solve(F_all[-1], ch.tool)),
            pin.FrameType.OP_FRAME,
        )
    )
    model.armature = np.array(ch.Jm, dtype=float)
    model.damping = np.array(ch.B_visc, dtype=float)
    if hasattr(model, "upperDryFrictionLimit"):
        model.upperDryFrictionLimit = np.array(ch.Tc[:, 0], dtype=float)
        model.lowerDryFrictionLimit = np.array(ch.Tc[:, 1], dtype=float)
    else:  # pragma: no cover - Pinocchio 3: symmetric friction only
        model.friction = np.array(np.maximum(ch.Tc[:, 0], -ch.Tc[:, 1]), dtype=float)
    big = np.finfo(float).max
    model.lowerPositionLimit = np.maximum(robot.qlim[:, 0], -big)
    model.upperPositionLimit = np.minimum(robot.qlim[:, 1], big)
    qd_max = np.where(np.isinf(robot.qd_max), big, robot.qd_max)
    tau_max = np.where(np.isinf(robot.tau_max), big, robot.tau_max)
    model.velocityLimit = qd_max
    model.effortLimit = tau_max
    if hasattr(model, "lowerEffortLimit"):  # Pinocchio 4: as its URDF parser sets them
        model.lowerVelocityLimit = qd_max.copy()
        model.lowerEffortLimit = -tau_max
    model.gravity = pin.Motion(np.array(robot.gravity, dtype=float), np.zeros(3))
    return model


def _se3(pin: Any, T: np.ndarray) -> Any:
    T = np.asarray(T, dtype=float)
    return pin.SE3(T[:3, :3].copy(), T[:3, 3].copy())


register_conversions(from_urdf=from_urdf, from_pinocchio=from_pinocchio, to_pinocchio=to_pinocchio)
