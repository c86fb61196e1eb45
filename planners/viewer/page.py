"""``write_html``: one offline HTML file of a trajectory (see the package docstring).

The page is ``viewer.html`` with ``viewer.css``, ``viewer.js`` and the data
inlined. The data is one JSON object; its bulk arrays (frame times, joint
positions, poses, tool poses, utilisation, mesh vertices) are base64 strings
of little-endian float64 (poses, so the page reproduces ``trajdyn.fkine`` to
the last bit at each frame), float32 (utilisation, meshes) or uint32 (faces).
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import re
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

import trajdyn
from planners.viewer import bodies as _bodies
from planners.viewer.frames import sample_motion
from planners.viewer.visuals import urdf_visuals


def _b64(a: Any, dtype: str) -> str:
    arr = np.ascontiguousarray(np.asarray(a, dtype=np.dtype(dtype).newbyteorder("<")))
    return base64.b64encode(arr.tobytes()).decode("ascii")


def _template(name: str) -> str:
    return resources.files("planners.viewer").joinpath(name).read_text(encoding="utf-8")


def _rows(T: np.ndarray) -> np.ndarray:
    """(..., 4, 4) -> (..., 12): the top three rows of each transform, row-major."""
    return np.asarray(T)[..., :3, :].reshape(*np.shape(T)[:-2], 12)


def _encoded(g: dict) -> dict:
    if g["type"] != "mesh":
        return g
    return {**g, "vertices": _b64(g["vertices"], "f4"), "faces": _b64(g["faces"], "u4")}


def _hull(body: dict) -> list[list[float]]:
    """Points (m, body frame) whose images bound the body, for the page's framing:
    the capsules' ends and the corners of each visual's bounding box."""
    pts = [p for seg in body["segments"] for p in seg]
    for g in body.get("visuals", []):
        if g["type"] == "mesh":
            V = g["vertices"]
            lo, hi = V.min(axis=0), V.max(axis=0)
            pts += [
                [(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]]
                for i in (0, 1)
                for j in (0, 1)
                for k in (0, 1)
            ]
        else:
            L = np.asarray(g["local"]).reshape(3, 4)
            pts.append(L[:, 3])
    return [np.asarray(p, float).tolist() for p in pts]


def page_data(
    trajectory: Any,
    robot: Any,
    *,
    scene: Any = None,
    limits: Any = None,
    title: str | None = None,
    waypoints: Any = None,
    poses: Any = None,
    fps: float = 60.0,
    urdf: str | os.PathLike | None = None,
    package_dirs: Any = (),
) -> dict:
    """The JSON object the page reads (see the module docstring for its encoding)."""
    motion = sample_motion(trajectory, robot, limits, fps=fps)
    links = _bodies.link_bodies(robot, motion.q[0])
    radius = links[0]["radius"]
    base = _bodies.base_body(robot, radius)
    missing: list[str] = []
    if urdf is not None:
        vis = urdf_visuals(robot, urdf, package_dirs)
        missing = vis.missing
        for i, body in enumerate(links):
            if i in vis.links:  # drawn as the URDF has it
                body["segments"], body["joint"] = [], None
                body["visuals"] = vis.links[i]
            elif vis.links and i not in vis.has:  # a link the URDF shows nothing of
                body["segments"], body["joint"] = [], None
        if -1 in vis.links:
            base["segments"], base["pedestal"] = [], None
            base["visuals"] = vis.links[-1]
    for body in [*links, base]:
        body["hull"] = _hull(body)
        if "visuals" in body:
            body["visuals"] = [_encoded(g) for g in body["visuals"]]
    data: dict[str, Any] = {
        "title": title
        or f"{robot.name}: {trajectory.method or 'trajectory'}, {trajectory.duration:.3f} s",
        "robot": robot.name,
        "joint_names": list(robot.joint_names),
        "n": robot.n,
        "frames": len(motion.times),
        "duration": float(trajectory.duration),
        "times": _b64(motion.times, "f8"),
        "q": _b64(motion.q, "f8"),
        "poses": _b64(_rows(motion.frames), "f8"),
        "tool": _b64(_rows(motion.tool), "f8"),
        "bodies": links,
        "base": base,
        "missing": missing,
        "obstacles": [],
        "waypoints": [],
        "commanded": [],
        "utilisation": {},
        "limits": {},
    }
    for ob in _bodies.obstacles(scene, robot.base):
        if ob["kind"] == "mesh":
            ob["vertices"] = _b64(ob["vertices"], "f4")
            ob["faces"] = _b64(ob["faces"], "u4")
        data["obstacles"].append(ob)
    if waypoints is not None:
        W = np.atleast_2d(np.asarray(waypoints, float))
        if W.ndim != 2 or W.shape[1] != robot.n or not np.all(np.isfinite(W)):
            raise ValueError(
                f"waypoints: expected finite (K, {robot.n}) joint positions, got {W.shape}"
            )
        data["waypoints"] = np.atleast_2d(trajdyn.fkine(robot, W))[:, :3, 3].tolist()
    if poses is not None:
        P = np.asarray(poses, float)
        if P.ndim == 2:
            P = P[None]
        if P.ndim != 3 or P.shape[1:] != (4, 4) or not np.all(np.isfinite(P)):
            raise ValueError(f"poses: expected finite (K, 4, 4) tool poses, got {P.shape}")
        data["commanded"] = P.reshape(len(P), 16).tolist()
    for kind, u in motion.utilisation.items():
        data["utilisation"][kind] = _b64(u, "f4")
        lo, hi = motion.bounds[kind]
        data["limits"][kind] = [[float(a), float(b)] for a, b in zip(lo, hi, strict=True)]
    return data


def write_html(
    path: str | os.PathLike,
    trajectory: Any,
    robot: Any,
    *,
    fps: float = 60.0,
    **options: Any,
) -> Path:
    """Write the page of ``trajectory`` (a ``planners.Trajectory``) on ``robot`` to
    ``path``; returns the path. ``options`` are ``page_data``'s keywords:

    ``scene``: obstacles to draw (a ``planners.Scene`` or a sequence of
    obstacles; see ``bodies.obstacles``). ``limits``: the ``planners.Limits``
    the chart's utilisation is measured against (default the robot's own
    velocity and torque limits). ``waypoints``: (K, n) joint positions whose
    tool points are marked on the tool path; ``poses``: (K, 4, 4) commanded
    tool poses of a Cartesian plan, drawn as small axes. ``fps``: frames per
    second embedded (the page is exact at each frame and interpolates between
    them). ``urdf``: the URDF file ``robot`` was loaded from, whose visual
    meshes and shapes are drawn where their files are there (capsules for a
    link whose files are not; ``package://`` meshes are looked up under
    ``package_dirs`` and the URDF's folders; see ``planners.viewer.visuals``).

    Raises ``ValueError`` for a robot and trajectory of different joint counts,
    malformed waypoints, poses or obstacles, or a folder that does not exist.
    """
    out = Path(path)
    if not out.parent.is_dir():
        raise ValueError(f"path: folder {str(out.parent)!r} does not exist")
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps: expected a positive frame rate, got {fps}")
    data = page_data(trajectory, robot, fps=fps, **options)
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    parts = {
        "CSS": _template("viewer.css"),
        "TITLE": html.escape(data["title"]),
        "JS": _template("viewer.js"),
        "DATA": payload,
    }
    # one pass over the template's markers: nothing inserted is searched again
    page = re.sub(r"/\*TRAJDYN_(\w+)\*/", lambda m: parts[m.group(1)], _template("viewer.html"))
    out.write_text(page, encoding="utf-8")
    return out
