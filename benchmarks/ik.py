"""Inverse kinematics: trajdyn.ik against the Robotics Toolbox's C++ ik_LM, in the same run.

Run as ``python -m benchmarks.ik [--targets N] [--batch N] [--out FILE]``.
Robots: the Puma 560, the UR5, the Panda and ``benchmarks.rne.humanoid_arm()``,
a 7-joint arm in URDF form (joint origins with rpy, axes along x, y and z; no
joint limits: its targets are sampled in [-pi, pi]). Targets are the tool
poses of uniform joint positions inside the limits, so every one is reachable;
both solvers get the same targets, one call each, no start configuration.

Success: the returned joint positions are inside the limits and put the tool
within 1e-6 m and 1e-6 rad of the target, re-checked with Pinocchio
(``robot.to_pinocchio()``, its ``tool`` frame) whatever the solver says. The
mean time per solve counts the failures. The peer, ``roboticstoolbox``'s
``ETS.ik_LM`` (C++, Levenberg-Marquardt, Chan's damping, 30 iterations x 100
searches, joint limits on; Haviland & Corke 2022), runs on an ETS built from
the same joint placements, with ``tol = 5e-13`` on its ``E = e^T e / 2``, the
tolerance that ``|e| <= 1e-6`` means. The two loops alternate in chunks of
targets, so a change in the machine's load (it is shared) hits both alike.

Then the batch: ``trajdyn.ik`` on all ``--batch`` Panda targets in one call,
split over the CPUs this process may run on and with ``threads=1``, the two
interleaved (best of ``REPEATS`` each, wall and CPU time: on a shared machine
the wall time carries the other processes' load, said as the load average),
and the same call on the NumPy loop (``compiled=False``: what runs without a C
compiler) on the first ``NUMPY_TARGETS`` of them.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import trajdyn as td
from benchmarks.rne import humanoid_arm
from trajdyn import _ik_compiled
from trajdyn.chain import chain
from trajdyn.models import panda, puma560, ur5

TOL = 1e-6
CHUNK = 250
NUMPY_TARGETS = 2000  # the NumPy loop's batch (it takes ~10x the compiled one)
REPEATS = 5  # of the batch call, the best kept


def robots() -> dict[str, td.Robot]:
    return {
        "puma560": puma560(),
        "ur5": ur5(),
        "panda": panda(),
        "humanoid_arm": humanoid_arm(),
    }


def targets(robot: td.Robot, N: int, seed: int = 0) -> np.ndarray:
    """Tool poses (N, 4, 4) of uniform joint positions inside the limits ([-pi, pi] if none)."""
    qlim = robot.qlim
    lo = np.where(np.isfinite(qlim[:, 0]), qlim[:, 0], -np.pi)
    hi = np.where(np.isfinite(qlim[:, 1]), qlim[:, 1], np.pi)
    q = np.random.default_rng(seed).uniform(lo, hi, (N, robot.n))
    return td.fkine(robot, q)


def success(robot: td.Robot, model: Any, q: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(N,) bool: inside the limits and within TOL m and TOL rad, by Pinocchio."""
    import pinocchio as pin

    data = model.createData()
    fid = model.getFrameId("tool")
    qlim = robot.qlim
    out = np.zeros(len(q), bool)
    for k, (qk, Tk) in enumerate(zip(q, T, strict=True)):
        if not (np.all(np.isfinite(qk)) and np.all((qk >= qlim[:, 0]) & (qk <= qlim[:, 1]))):
            continue
        pin.framesForwardKinematics(model, data, qk)
        M = data.oMf[fid]
        dp = np.linalg.norm(M.translation - Tk[:3, 3])
        dr = np.linalg.norm(pin.log3(M.rotation.T @ Tk[:3, :3]))
        out[k] = dp <= TOL and dr <= TOL
    return out


def peer_ets(robot: td.Robot) -> Any:
    """The Robotics Toolbox ETS of ``robot``'s joint placements, or None without the toolbox."""
    try:
        import roboticstoolbox as rtb
    except ImportError:
        return None
    ch = chain(robot)
    ets = rtb.ETS()
    for i in range(robot.n):
        P = np.eye(4)
        P[:3, :3], P[:3, 3] = ch.R[i], ch.p[i]
        lim = robot.qlim[i]
        joint = rtb.ET.Rz(qlim=lim) if np.isfinite(lim).all() else rtb.ET.Rz()
        ets = ets * rtb.ET.SE3(P) * joint
    return ets * rtb.ET.SE3(np.asarray(ch.tool))


def _alternate(fs: list[Callable[[int, int], None]], N: int) -> list[float]:
    """Seconds each ``f(start, stop)`` took over all targets, the chunks interleaved."""
    spent = [0.0] * len(fs)
    for a in range(0, N, CHUNK):
        b = min(N, a + CHUNK)
        for i, f in enumerate(fs):
            t0 = time.perf_counter()
            f(a, b)
            spent[i] += time.perf_counter() - t0
    return spent


def _robot_row(robot: td.Robot, N: int, with_peer: bool) -> dict:
    T = targets(robot, N)
    model = robot.to_pinocchio()
    compiled = _ik_compiled.module(robot) is not None
    td.ik(robot, T[0])  # warm: the module loaded, the restarts drawn
    q_ours = np.empty((N, robot.n))
    iters = np.zeros(N)

    def ours(a: int, b: int) -> None:
        for k in range(a, b):
            r = td.ik(robot, T[k])
            q_ours[k] = r.q
            iters[k] = r.iterations

    fs: list[Callable[[int, int], None]] = [ours]
    ets = peer_ets(robot) if with_peer else None
    q_peer = np.full((N, robot.n), np.nan)
    if ets is not None:
        ets.ik_LM(T[0], tol=0.5 * TOL**2)

        def peer(a: int, b: int) -> None:
            for k in range(a, b):
                q_peer[k] = ets.ik_LM(T[k], tol=0.5 * TOL**2).q

        fs.append(peer)
    spent = _alternate(fs, N)
    row: dict = {
        "n": robot.n,
        "targets": N,
        "compiled": compiled,
        "trajdyn_us": spent[0] / N * 1e6,
        "trajdyn_success": float(success(robot, model, q_ours, T).mean()),
        "trajdyn_iterations": float(iters.mean()),
    }
    if ets is not None:
        row["peer_us"] = spent[1] / N * 1e6
        row["peer_success"] = float(success(robot, model, q_peer, T).mean())
        row["ratio"] = spent[0] / spent[1]
    return row


def _batch_row(robot: td.Robot, N: int) -> dict:
    T = targets(robot, N, seed=1)
    model = robot.to_pinocchio()
    threads = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1
    td.ik(robot, T[:2])
    wall = {1: float("inf"), threads: float("inf")}
    cpu = dict(wall)
    sols = {}
    for _ in range(REPEATS):  # one thread and all, interleaved: the same load on both
        for k in wall:
            t0, c0 = time.perf_counter(), time.process_time()
            sols[k] = td.ik(robot, T, threads=k)
            wall[k] = min(wall[k], time.perf_counter() - t0)
            cpu[k] = min(cpu[k], time.process_time() - c0)
    sol = sols[threads]
    m = min(N, NUMPY_TARGETS)
    t0 = time.perf_counter()
    slow = td.ik(robot, T[:m], compiled=False)
    t_numpy = time.perf_counter() - t0
    return {
        "targets": N,
        "threads": threads,
        "trajdyn_s": wall[threads],
        "trajdyn_cpu_s": cpu[threads],
        "one_thread_s": wall[1],
        "one_thread_cpu_s": cpu[1],
        "same_answers": bool(np.array_equal(sols[1].q, sol.q)),
        "trajdyn_success": float(success(robot, model, sol.q, T).mean()),
        "trajdyn_iterations": float(sol.iterations.mean()),
        "trajdyn_searches": float(sol.searches.mean()),
        "numpy_targets": m,
        "numpy_s": t_numpy,
        "numpy_success": float(success(robot, model, slow.q, T[:m]).mean()),
    }


def run(
    targets_per_robot: int = 10_000,
    batch: int = 10_000,
    peer: bool = True,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Measure every robot and the Panda batch; returns a JSON-serialisable dict."""
    out: dict = {"benchmark": "ik", "tol": TOL, "load_before": os.getloadavg()[0], "robots": {}}
    have_peer = peer and peer_ets(puma560()) is not None
    out["peer"] = "roboticstoolbox ETS.ik_LM" if have_peer else None
    if peer and not have_peer:
        out["note"] = "roboticstoolbox not installed: the peer columns are left out"
    for name, robot in robots().items():
        if progress:
            progress(f"ik {name}")
        out["robots"][name] = _robot_row(robot, targets_per_robot, have_peer)
    if progress:
        progress("ik panda batch")
    out["batch"] = _batch_row(panda(), batch)
    out["load_after"] = os.getloadavg()[0]
    return out


def table(result: dict) -> str:
    """The result as Markdown tables."""
    peer = result.get("peer") is not None
    head = "| robot | n | targets | trajdyn success | trajdyn us/solve | trajdyn iterations "
    rule = "|---|---:|---:|---:|---:|---:"
    if peer:
        head += "| ik_LM success | ik_LM us/solve | trajdyn / ik_LM "
        rule += "|---:|---:|---:"
    lines = [head + "|", rule + "|"]
    for name, r in result["robots"].items():
        line = (
            f"| {name} | {r['n']} | {r['targets']} | {100 * r['trajdyn_success']:.2f} % "
            f"| {r['trajdyn_us']:.1f} | {r['trajdyn_iterations']:.1f} "
        )
        if peer:
            line += f"| {100 * r['peer_success']:.2f} % | {r['peer_us']:.1f} | {r['ratio']:.2f} "
        lines.append(line + "|")
    b = result["batch"]
    lines += [
        "",
        "| Panda batch | targets | seconds (wall) | CPU seconds | success |",
        "|---|---:|---:|---:|---:|",
        f"| trajdyn.ik, one call, {b['threads']} threads | {b['targets']} | {b['trajdyn_s']:.3f} "
        f"| {b['trajdyn_cpu_s']:.3f} | {100 * b['trajdyn_success']:.2f} % |",
        f"| the same, threads=1 | {b['targets']} | {b['one_thread_s']:.3f} "
        f"| {b['one_thread_cpu_s']:.3f} | |",
        f"| the same, NumPy loop | {b['numpy_targets']} | {b['numpy_s']:.3f} | "
        f"| {100 * b['numpy_success']:.2f} % |",
        "",
        f"batch: {b['trajdyn_iterations']:.1f} steps and {b['trajdyn_searches']:.2f} searches "
        f"per target; threads=1 gave the same answers: {b['same_answers']}",
        "",
        f"load average (1 min) before / after: {result['load_before']:.1f} / "
        f"{result['load_after']:.1f} on {os.cpu_count()} cores",
    ]
    compiled = [name for name, r in result["robots"].items() if r.get("compiled")]
    lines += ["", f"compiled IK loop: {', '.join(compiled) or 'none'}"]
    if result.get("note"):
        lines.append(result["note"])
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.ik", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--targets", type=int, default=10_000, help="targets per robot")
    parser.add_argument("--batch", type=int, default=10_000, help="Panda batch size")
    parser.add_argument("--no-peer", action="store_true", help="leave out the Robotics Toolbox")
    parser.add_argument("--out", default="ik.json", help="JSON output file (default ik.json)")
    args = parser.parse_args(argv)
    result = run(
        args.targets,
        args.batch,
        peer=not args.no_peer,
        progress=lambda s: print(s, file=sys.stderr, flush=True),
    )
    print(table(result))
    with open(args.out, "w") as f:
        json.dump(result, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
