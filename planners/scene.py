"""Obstacles around the robot: ``planners.Scene``, built in Python or read from MoveIt's YAML.

A scene is a tuple of ``Obstacle`` s, each a ``trajdyn.shapes.Shape`` with a
name, posed in the robot's base frame (the frame ``robot.base`` maps into the
world; for a URDF robot, its root link). ``Scene.from_yaml`` reads a MoveIt
planning scene (``moveit_msgs/PlanningScene`` as YAML, the format MoveIt's
``PlanningSceneMonitor`` and MotionBenchMaker's scene files use):

    world:
      collision_objects:
        - header: {frame_id: base_link}
          id: shelf
          pose: {position: [1, 0, 0], orientation: [0, 0, 0, 1]}    # optional
          primitives:
            - {type: box, dimensions: [1.2, 1.0, 0.04]}
          primitive_poses:
            - {position: [0, 0, 1], orientation: [0, 0, 0, 1]}
          meshes:                                                    # optional
            - {resource: shelf.stl, scale: [1, 1, 1]}                # or vertices + triangles
          mesh_poses: [...]
      fixed_frame_transforms: [...]                                   # optional, see below

Positions are ``[x, y, z]`` or ``{x:, y:, z:}``, orientations quaternions
``[x, y, z, w]`` or ``{x:, y:, z:, w:}`` (ROS order). Primitive types are
MoveIt's (``box`` = 1, ``sphere`` = 2, ``cylinder`` = 3) and ``capsule``;
dimensions in ``SolidPrimitive`` order (cylinder: height, radius). Each
primitive of an object becomes one obstacle, named the object's ``id`` (with
``/k`` when it has several). A pose is ``frame @ object pose @ primitive pose``.

Frames: an object whose ``frame_id`` is empty or ``base_frame`` is in the base
frame; any other frame must be given in ``frames`` (its pose in the base frame)
or by the file's ``fixed_frame_transforms`` (``geometry_msgs/TransformStamped``
from a known frame); else ``ValueError``. A malformed file raises ``ValueError``
naming the file and line.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from trajdyn import shapes as _shapes


@dataclass(frozen=True, eq=False)
class Obstacle(_shapes.Shape):
    """An obstacle: ``name``, ``kind`` in ``trajdyn.shapes.KINDS``, ``dimensions``,
    ``pose`` (4, 4) in the robot's base frame, and for a mesh ``vertices`` (V, 3)
    and ``faces`` (F, 3) (see ``trajdyn.shapes``)."""

    @classmethod
    def box(cls, name: str, size: Any, pose: Any = None) -> Obstacle:
        """A box of full side lengths ``size`` (3,) (m) at ``pose`` (default identity)."""
        return cls(name, "box", tuple(np.atleast_1d(size)), _pose_or_eye(pose))

    @classmethod
    def sphere(cls, name: str, radius: float, pose: Any = None) -> Obstacle:
        return cls(name, "sphere", (radius,), _pose_or_eye(pose))

    @classmethod
    def cylinder(cls, name: str, height: float, radius: float, pose: Any = None) -> Obstacle:
        """A cylinder along its local z axis, centred on the pose's origin."""
        return cls(name, "cylinder", (height, radius), _pose_or_eye(pose))

    @classmethod
    def capsule(cls, name: str, height: float, radius: float, pose: Any = None) -> Obstacle:
        """A capsule: a cylinder of ``height`` with hemispherical caps of ``radius``."""
        return cls(name, "capsule", (height, radius), _pose_or_eye(pose))

    @classmethod
    def mesh(
        cls, name: str, path: str | os.PathLike, pose: Any = None, scale: Any = 1.0
    ) -> Obstacle:
        """A mesh read from an STL, OBJ or any file coal's loader reads."""
        v, f = _shapes.load_mesh(path, scale)
        return cls(name, "mesh", (), _pose_or_eye(pose), v, f)


def pose(position: Any = (0.0, 0.0, 0.0), orientation: Any = (0.0, 0.0, 0.0, 1.0)) -> np.ndarray:
    """A (4, 4) pose from a position (3,) (m) and a unit quaternion (x, y, z, w)."""
    p = np.asarray(position, dtype=float)
    q = np.asarray(orientation, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"position: expected 3 finite numbers, got {position!r}")
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise ValueError(f"orientation: expected a quaternion (x, y, z, w), got {orientation!r}")
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > 1e-3:
        raise ValueError(f"orientation: quaternion {q.tolist()} is not of unit length ({norm:.6g})")
    x, y, z, w = q / norm
    T = np.eye(4)
    T[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    T[:3, 3] = p
    return T


def _pose_or_eye(value: Any) -> np.ndarray:
    return np.eye(4) if value is None else np.asarray(value, dtype=float)


@dataclass(frozen=True)
class Scene:
    """The obstacles around a robot, each posed in the robot's base frame.

    ``obstacles``: a tuple of ``Obstacle`` with distinct names. Immutable;
    ``with_obstacles`` makes a scene with more.
    """

    obstacles: tuple[Obstacle, ...] = ()

    def __post_init__(self) -> None:
        obs = tuple(self.obstacles)
        seen: set[str] = set()
        for k, o in enumerate(obs):
            if not isinstance(o, Obstacle):
                raise ValueError(f"obstacles[{k}]: expected an Obstacle, got {type(o).__name__}")
            if o.name in seen:
                raise ValueError(f"obstacles[{k}]: a second obstacle named {o.name!r}")
            seen.add(o.name)
        object.__setattr__(self, "obstacles", obs)

    def __len__(self) -> int:
        return len(self.obstacles)

    def __iter__(self) -> Iterator[Obstacle]:
        return iter(self.obstacles)

    def __getitem__(self, name: str) -> Obstacle:
        for o in self.obstacles:
            if o.name == name:
                return o
        raise KeyError(name)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.obstacles)

    def with_obstacles(self, obstacles: Iterable[Obstacle]) -> Scene:
        """This scene with ``obstacles`` added."""
        return Scene((*self.obstacles, *obstacles))

    @classmethod
    def from_yaml(
        cls,
        path: str | os.PathLike,
        *,
        base_frame: str | None = None,
        frames: Mapping[str, Any] | None = None,
        package_dirs: Sequence[str] = (),
    ) -> Scene:
        """Read a MoveIt planning-scene YAML file (see the module docstring).

        ``base_frame``: the name the file gives the robot's base frame.
        ``frames``: other frame names -> (4, 4) poses in the base frame.
        ``package_dirs``: where ``package://name/...`` mesh resources are looked
        up (as ``name/...`` under each). Raises ``ValueError`` naming the file
        and line for a malformed file, an unknown frame or a mesh that does
        not load.
        """
        path = os.fspath(path)
        if not os.path.isfile(path):
            raise ValueError(f"path: no scene file at {path!r}")
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
        reader = _Reader(path, base_frame, frames or {}, package_dirs)
        return cls(tuple(reader.read(text)))


# --- MoveIt YAML -----------------------------------------------------------------------

_PRIMITIVES = {1: "box", 2: "sphere", 3: "cylinder", 4: "cone", 5: "prism"}
_SUPPORTED = ("box", "sphere", "cylinder", "capsule")


class _Map(dict):
    """A YAML mapping that remembers its line and each key's line (1-based)."""

    line: int = 0
    lines: dict


class _Seq(list):
    line: int = 0


def _loader() -> Any:
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    def mapping(loader: Any, node: Any) -> _Map:
        out = _Map()
        out.line = node.start_mark.line + 1
        out.lines = {}
        for knode, vnode in node.value:
            key = loader.construct_object(knode, deep=True)
            out[key] = loader.construct_object(vnode, deep=True)
            out.lines[key] = vnode.start_mark.line + 1
        return out

    def sequence(loader: Any, node: Any) -> _Seq:
        out = _Seq(loader.construct_object(v, deep=True) for v in node.value)
        out.line = node.start_mark.line + 1
        return out

    Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
    Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, sequence)
    return Loader


class _Reader:
    def __init__(
        self, path: str, base: str | None, frames: Mapping[str, Any], dirs: Sequence[str]
    ) -> None:
        self.path = path
        self.base = base
        self.frames = {}
        for name, T in frames.items():
            try:
                self.frames[str(name)] = _shapes._pose(T, f"frames[{name!r}]")
            except ValueError as exc:
                raise ValueError(str(exc)) from None
        self.dirs = tuple(dirs)

    def fail(self, line: int, message: str) -> ValueError:
        return ValueError(f"{self.path}:{line}: {message}")

    def read(self, text: str) -> list[Obstacle]:
        import yaml

        try:
            doc = yaml.load(text, Loader=_loader())  # noqa: S506 - a SafeLoader subclass
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
            line = mark.line + 1 if mark is not None else 1
            problem = getattr(exc, "problem", None) or str(exc)
            raise self.fail(line, f"not valid YAML: {problem}") from None
        if not isinstance(doc, _Map):
            raise self.fail(1, "expected a mapping with 'world: collision_objects: [...]'")
        world = doc.get("world")
        if not isinstance(world, _Map):
            line = doc.lines.get("world", doc.line)
            raise self.fail(line, "expected 'world:' holding 'collision_objects:'")
        self._frame_transforms(doc.get("fixed_frame_transforms"), doc)
        objects = world.get("collision_objects", _Seq())
        if not isinstance(objects, list):
            raise self.fail(
                world.lines.get("collision_objects", world.line),
                "collision_objects: expected a list",
            )
        out: list[Obstacle] = []
        for obj in objects:
            out.extend(self._object(obj, objects.line))
        names = [o.name for o in out]
        for k, name in enumerate(names):
            if name in names[:k]:
                raise self.fail(objects.line, f"two collision objects named {name!r}")
        return out

    def _frame_transforms(self, transforms: Any, doc: _Map) -> None:
        if transforms is None:
            return
        if not isinstance(transforms, list):
            raise self.fail(
                doc.lines["fixed_frame_transforms"], "fixed_frame_transforms: expected a list"
            )
        pending = list(transforms)
        while pending:
            progress = False
            for tf in list(pending):
                if not isinstance(tf, _Map):
                    raise self.fail(transforms.line, "fixed_frame_transforms: expected mappings")
                child = tf.get("child_frame_id")
                if not isinstance(child, str) or not child:
                    raise self.fail(tf.line, "child_frame_id: expected a frame name")
                parent = self._frame_name(tf)
                if parent is not None and parent != self.base and parent not in self.frames:
                    continue
                T = self._transform(tf.get("transform"), tf)
                self.frames[child] = T if parent in (None, self.base) else self.frames[parent] @ T
                pending.remove(tf)
                progress = True
            if not progress:
                tf = pending[0]
                raise self.fail(tf.line, f"frame {self._frame_name(tf)!r} is not known")

    def _transform(self, tf: Any, parent: _Map) -> np.ndarray:
        if not isinstance(tf, _Map):
            raise self.fail(
                parent.lines.get("transform", parent.line),
                "transform: expected translation and rotation",
            )
        return self._pose_from(tf, "translation", "rotation")

    def _frame_name(self, obj: _Map) -> str | None:
        header = obj.get("header")
        if header is None:
            return None
        if not isinstance(header, _Map):
            raise self.fail(obj.lines["header"], "header: expected a mapping with frame_id")
        frame = header.get("frame_id", "")
        if not isinstance(frame, str):
            raise self.fail(header.lines.get("frame_id", header.line), "frame_id: expected a name")
        frame = frame.lstrip("/")
        return frame or None

    def _frame(self, obj: _Map) -> np.ndarray:
        name = self._frame_name(obj)
        if name is None or name == self.base:
            return np.eye(4)
        if name in self.frames:
            return self.frames[name]
        line = obj["header"].lines.get("frame_id", obj.line)
        known = [self.base, *self.frames] if self.base else list(self.frames)
        raise self.fail(
            line,
            f"frame {name!r} is not the robot's base frame"
            + (f" ({self.base!r})" if self.base else "")
            + f" nor a known frame {known}: give base_frame={name!r} if it is the base, "
            f"or frames={{{name!r}: pose in the base frame}}",
        )

    def _object(self, obj: Any, line: int) -> list[Obstacle]:
        if not isinstance(obj, _Map):
            raise self.fail(line, "collision_objects: each entry must be a mapping")
        oid = obj.get("id")
        if not isinstance(oid, str) or not oid:
            raise self.fail(obj.line, "collision object: 'id' must be a non-empty name")
        op = obj.get("operation", 0)
        if op not in (0, 2, "add", "ADD", "append", "APPEND", b"\x00", b"\x02"):
            raise self.fail(
                obj.lines.get("operation", obj.line),
                f"object {oid!r}: operation {op!r}: a scene file adds objects (add or append)",
            )
        for key in ("planes", "plane_poses"):
            if obj.get(key):
                raise self.fail(obj.lines[key], f"object {oid!r}: planes are not supported")
        T = self._frame(obj)
        if "pose" in obj:
            T = T @ self._pose_from(obj["pose"], "position", "orientation", obj.lines["pose"])
        shapes: list[tuple[str, tuple, Any, Any, int]] = []  # kind, dims, vertices, faces, line
        prims = self._list(obj, "primitives")
        prim_poses = self._list(obj, "primitive_poses")
        for prim in prims:
            shapes.append(self._primitive(prim, oid, prims.line))
        meshes = self._list(obj, "meshes")
        mesh_poses = self._list(obj, "mesh_poses")
        for mesh in meshes:
            shapes.append(self._mesh(mesh, oid, meshes.line))
        for items, poses, key in (
            (prims, prim_poses, "primitive_poses"),
            (meshes, mesh_poses, "mesh_poses"),
        ):
            if len(poses) != len(items):
                raise self.fail(
                    obj.lines.get(key, obj.line),
                    f"object {oid!r}: {len(items)} {key.split('_')[0]}s but {len(poses)} {key}",
                )
        poses = [*prim_poses, *mesh_poses]
        if not shapes:
            raise self.fail(obj.line, f"object {oid!r}: no primitives or meshes")
        out = []
        for k, ((kind, dims, v, f, sline), p) in enumerate(zip(shapes, poses, strict=True)):
            P = self._pose_from(p, "position", "orientation", sline)
            name = oid if len(shapes) == 1 else f"{oid}/{k}"
            try:
                out.append(Obstacle(name, kind, dims, T @ P, v, f))
            except ValueError as exc:
                raise self.fail(sline, str(exc)) from None
        return out

    def _list(self, obj: _Map, key: str) -> _Seq:
        value = obj.get(key)
        if value is None:
            return _Seq()
        if not isinstance(value, list):
            raise self.fail(obj.lines[key], f"{key}: expected a list")
        return value

    def _primitive(self, prim: Any, oid: str, line: int) -> tuple:
        if not isinstance(prim, _Map):
            raise self.fail(line, f"object {oid!r}: each primitive must be a mapping")
        kind = prim.get("type")
        where = prim.lines.get("type", prim.line)
        if isinstance(kind, int) and not isinstance(kind, bool):
            kind = _PRIMITIVES.get(kind, kind)
        if isinstance(kind, str):
            kind = kind.lower()
        if kind not in _SUPPORTED:
            raise self.fail(
                where, f"object {oid!r}: primitive type {kind!r} is not one of {_SUPPORTED}"
            )
        dims = prim.get("dimensions")
        dline = prim.lines.get("dimensions", prim.line)
        if not isinstance(dims, list) or not all(_number(x) for x in dims):
            raise self.fail(dline, f"object {oid!r}: dimensions: expected a list of numbers")
        return kind, tuple(float(x) for x in dims), None, None, dline

    def _mesh(self, mesh: Any, oid: str, line: int) -> tuple:
        if not isinstance(mesh, _Map):
            raise self.fail(line, f"object {oid!r}: each mesh must be a mapping")
        if "resource" in mesh:
            res = mesh["resource"]
            rline = mesh.lines["resource"]
            if not isinstance(res, str):
                raise self.fail(rline, f"object {oid!r}: resource: expected a file name")
            scale = mesh.get("scale", mesh.get("dimensions", 1.0))
            if isinstance(scale, list):
                ok = len(scale) in (1, 3) and all(_number(x) for x in scale)
            else:
                ok = _number(scale)
            if not ok:
                raise self.fail(rline, f"object {oid!r}: scale: expected a number or 3 numbers")
            try:
                v, f = _shapes.load_mesh(self._resolve(res, rline), scale)
            except ValueError as exc:
                raise self.fail(rline, f"object {oid!r}: {exc}") from None
            return "mesh", (), v, f, rline
        verts, tris = mesh.get("vertices"), mesh.get("triangles")
        if not isinstance(verts, list) or not isinstance(tris, list):
            raise self.fail(
                mesh.line, f"object {oid!r}: a mesh needs 'resource' or 'vertices' and 'triangles'"
            )
        v = [self._point(p, verts.line, ("x", "y", "z")) for p in verts]
        f = []
        for t in tris:
            idx = t.get("vertex_indices") if isinstance(t, _Map) else t
            if (
                not isinstance(idx, list)
                or len(idx) != 3
                or not all(isinstance(i, int) and not isinstance(i, bool) for i in idx)
            ):
                raise self.fail(tris.line, f"object {oid!r}: a triangle needs 3 vertex indices")
            f.append(idx)
        return "mesh", (), np.array(v, dtype=float), np.array(f, dtype=np.int64), mesh.line

    def _resolve(self, res: str, line: int) -> str:
        if res.startswith("file://"):
            return res[len("file://") :]
        if res.startswith("package://"):
            rest = res[len("package://") :]
            for d in self.dirs:
                cand = os.path.join(d, rest)
                if os.path.isfile(cand):
                    return cand
            raise self.fail(line, f"mesh {res!r} is in no package_dirs {list(self.dirs)}")
        if os.path.isabs(res):
            return res
        return os.path.join(os.path.dirname(os.path.abspath(self.path)), res)

    def _point(self, p: Any, line: int, keys: tuple[str, ...]) -> list[float]:
        if isinstance(p, _Map):
            line = p.line
            if set(p) != set(keys) or not all(_number(p[k]) for k in keys):
                raise self.fail(line, f"expected numbers {{{', '.join(keys)}}}, got {dict(p)}")
            return [float(p[k]) for k in keys]
        if isinstance(p, list):
            line = getattr(p, "line", line)
            if len(p) == len(keys) and all(_number(x) for x in p):
                return [float(x) for x in p]
        raise self.fail(line, f"expected {len(keys)} numbers [{', '.join(keys)}], got {p!r}")

    def _pose_from(self, p: Any, pos: str, rot: str, line: int | None = None) -> np.ndarray:
        if not isinstance(p, _Map):
            raise self.fail(line or 1, f"a pose: expected a mapping with {pos} and {rot}")
        unknown = set(p) - {pos, rot}
        if unknown:
            raise self.fail(
                p.line, f"a pose: unknown keys {sorted(unknown)} (expected {pos}, {rot})"
            )
        xyz = self._point(p.get(pos, [0.0, 0.0, 0.0]), p.lines.get(pos, p.line), ("x", "y", "z"))
        quat = self._point(
            p.get(rot, [0.0, 0.0, 0.0, 1.0]), p.lines.get(rot, p.line), ("x", "y", "z", "w")
        )
        try:
            return pose(xyz, quat)
        except ValueError as exc:
            raise self.fail(p.lines.get(rot, p.line), str(exc)) from None


def _number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
