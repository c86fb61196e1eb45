"""Planning: torque-limited ``time_optimal`` against toppra run the standard way.

Run as ``python -m benchmarks.planning [--quick] [--out FILE]``. For each arm
(Puma 560 without friction and UR5, 6 joints; Panda, 7 joints) and each number
of gridpoints (100, 400, 1000) on the same path (a cubic ``JointPath`` through
fixed waypoints) and the same gridpoints and velocity, acceleration and torque
limits, it reports the best-of-``repeats`` wall time of

- ``planners.time_optimal``: torque coefficients from ``trajdyn.path_torque``
  (one batched kernel), TOPP-RA's two passes in ``planners.topp.passes``
  (interpolation discretization), the exact constant-acceleration output and
  its dense verification;
- toppra the standard way: ``JointTorqueConstraint`` with a per-gridpoint
  Python callback to Pinocchio's ``pin.rnea`` on ``robot.to_pinocchio()``
  (built once, outside the timing; toppra's default collocation discretization,
  seidel solver and spline parametrizer), and the same with a ``trajdyn.rne``
  callback,

the ratios, and both durations with their relative difference. The repeats
of the three are interleaved, so the shared machine's drifting speed (2x
within minutes) hits them alike; the times shown are the best of the
repeats, the ratio the median over repeats of the ratio within one repeat
(two runs seconds apart), which a change of speed between repeats does not
skew.

Where the time goes (best of 150 in one process, ms, Puma / UR5 / Panda;
``info["timings"]``; a shared 2-core machine at load 3-6): at ~400 gridpoints
2.0-2.2 in all: torque coefficients 0.15 / 0.15 / 0.18 (one ``path_torque`` kernel
call over 402 states); the pass 0.4 (the stage rows built, checked and solved in
one C call, ``planners/topp/_reach.c``: per stage Newton steps on the active pair of
bounds); the exact output 0.3 (s(t) composed with the path and the cruise test in
C, ``planners/topp/_timelaw.c``); the exact verification and repair 1.0-1.1, of
which the kinematic extremes ~0.2 (every piece's end values and Bernstein bounds
in C; roots only where a bound reaches a limit), the positions on the path's own
few pieces, and the torque the rest (3 samples per piece, 5 where those come
within 5 % of a limit, in one ``rne`` call on the compiled path, friction
one-sided at every velocity reversal, a second-difference error bound; states,
utilisations and bounds in C, ``planners/verification/_sampling.c``;
``planners.verification.exact.torque_check``). At ~1000 gridpoints (the cruise
pieces' quintic time law makes every piece degree 15): 5-6 in all, coefficients
0.3-0.4, pass 0.7-0.9, output 1.0-1.5, verification 2.5-3.0.
The verification is what the peer does not do: its output is not checked.
The verification's Bernstein products are cut below OpenBLAS's threading
threshold: a threaded call leaves workers spinning, which on a loaded 2-core
machine makes everything after it ~3x slower.
It also times ``jerk_limited`` (kinematic, and with torque limits and a
robot) and ``optimal`` (minimum time, 6 joints: ``optimal_rows``) on the same
arms, the latter rest to rest beside the rockit formulation a CasADi user
would write (``rockit_min_time``; ``--optimal-only`` runs just these rows) and
through the waypoints beside ``time_optimal`` and ``jerk_limited``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from benchmarks import _cli
from planners import (
    ConvergenceError,
    InfeasibleError,
    JointPath,
    Limits,
    jerk_limited,
    optimal,
    time_optimal,
)
from planners.limits import has_friction
from planners.topp.grid import make_gridpoints
from trajdyn import native
from trajdyn.models import panda, puma560, ur5

GRIDPOINTS = (100, 400, 1000)
QUICK_GRIDPOINTS = (100, 400)


def cases() -> dict[str, dict]:
    """Robot, waypoints and limits of each benchmark arm."""
    puma = puma560().without_friction()
    puma_lim = Limits(
        velocity=np.full(6, 4.0),
        acceleration=np.full(6, 60.0),
        torque=np.array([97.6, 186.4, 89.4, 24.2, 20.1, 21.3]),
    )
    puma_w = np.array(
        [
            [0.0, 0.3, -0.5, 0.0, 0.2, 0.0],
            [0.8, 0.9, -1.2, 0.5, -0.4, 1.0],
            [1.5, 0.2, -0.3, -0.6, 0.6, 2.0],
            [2.0, 0.6, -0.9, 0.3, 0.0, 1.0],
        ]
    )
    u = ur5()
    ur_w = np.array(
        [
            [0.0, -1.2, 1.0, -0.5, 0.3, 0.0],
            [0.6, -0.9, 0.6, 0.0, 0.0, 0.5],
            [1.2, -0.6, 0.3, 0.4, -0.5, 1.0],
            [0.5, -1.4, 1.4, -0.8, 0.2, 0.3],
        ]
    )
    p = panda()
    pa_w = np.array(
        [
            [0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.5],
            [0.6, 0.2, -0.4, -1.5, 0.5, 2.0, -0.5],
            [1.2, -0.3, 0.3, -2.4, -0.4, 1.2, 1.0],
            [0.4, 0.4, -0.2, -1.2, 0.3, 2.4, 0.0],
        ]
    )
    return {
        "puma560": {"robot": puma, "waypoints": puma_w, "limits": puma_lim, "jerk": 600.0},
        "ur5": {
            "robot": u,
            "waypoints": ur_w,
            "limits": Limits.from_robot(u, acceleration=np.full(6, 40.0), scale={"torque": 0.5}),
            "jerk": 800.0,
        },
        "panda": {
            "robot": p,
            "waypoints": pa_w,
            "limits": Limits.from_robot(p, acceleration=np.full(7, 40.0)),
            "jerk": 1000.0,
        },
    }


def toppra_standard(
    robot: Any,
    path: Any,
    gridpoints: np.ndarray,
    limits: Limits,
    backend: str = "pinocchio",
    model: Any = None,
    coulomb: np.ndarray | None = None,
) -> Any:
    """toppra the standard way, with a per-gridpoint inverse-dynamics callback:
    ``pin.rnea`` on ``model`` (default ``robot.to_pinocchio()``; pass it built
    once, as a user would, to keep its construction out of the timing;
    ``backend="pinocchio"``) or ``trajdyn.rne`` (``"trajdyn"``). ``coulomb``:
    toppra's own Coulomb friction coefficients (``fs_coef``, N m per joint,
    symmetric; toppra has no viscous friction), zero by default."""
    import toppra.algorithm as ta
    import toppra.constraint as tc

    if backend == "pinocchio":
        import pinocchio as pin

        model = robot.to_pinocchio() if model is None else model
        data = model.createData()

        def inv_dyn(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
            return pin.rnea(model, data, q, qd, qdd)
    else:
        import trajdyn

        def inv_dyn(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
            return trajdyn.rne(robot, q, qd, qdd)

    n = robot.n
    cons = [
        tc.JointVelocityConstraint(np.stack(limits.bounds("velocity", n), axis=1)),
        tc.JointAccelerationConstraint(np.stack(limits.bounds("acceleration", n), axis=1)),
        tc.JointTorqueConstraint(
            inv_dyn,
            np.stack(limits.bounds("torque", n), axis=1),
            np.zeros(n) if coulomb is None else np.asarray(coulomb, dtype=float),
        ),
    ]
    inst = ta.TOPPRA(cons, path, gridpoints=gridpoints, solver_wrapper="seidel")
    traj = inst.compute_trajectory(0, 0)
    if traj is None:
        raise RuntimeError("toppra (standard) failed")
    return traj


def _best(f: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = f()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _interleaved(
    fs: list[Callable[[], Any]], repeats: int
) -> tuple[list[float], list[Any], np.ndarray]:
    """Best time and last result of each function, and every repeat's times
    (``repeats``, len(fs)), after one untimed warm-up call each: the repeats are
    interleaved (each runs every function once, back to back), so a change in the
    shared machine's speed hits all of them alike and the ratio within one repeat
    is a fair comparison."""
    times = np.empty((repeats, len(fs)))
    outs: list[Any] = [f() for f in fs]  # warm-up, untimed: kernels compile on first use
    for r in range(repeats):
        for k, f in enumerate(fs):
            t0 = time.perf_counter()
            outs[k] = f()
            times[r, k] = time.perf_counter() - t0
    return times.min(axis=0).tolist(), outs, times


ROCKIT_MISSING = "rockit-meco is not installed (pip install '.[bench]'): the rockit peer is skipped"


def rockit_min_time(
    robot: Any, q0: np.ndarray, q1: np.ndarray, limits: Limits, N: int, guess: Any
) -> tuple[float, dict]:
    """The rest-to-rest minimum-time problem as a rockit user writes it: states (q, qd),
    the torque as the control, explicit forward dynamics ``trajdyn.symbolic.accel``,
    the velocity, acceleration and torque limits as path constraints,
    ``MultipleShooting(N, M=1, intg="rk")``, IPOPT with ``expand``; initial guess: the
    states of ``guess`` (a ``Trajectory``, its duration the initial T) at the nodes.
    Returns (T, IPOPT's stats). Raises ImportError without rockit-meco."""
    from rockit import FreeTime, MultipleShooting, Ocp

    import trajdyn.symbolic as tsym

    n = robot.n
    ocp = Ocp(T=FreeTime(guess.duration))
    q, qd, tau = ocp.state(n), ocp.state(n), ocp.control(n)
    qdd = tsym.accel(robot)(q, qd, tau, np.asarray(robot.gravity, dtype=float))
    ocp.set_der(q, qd)
    ocp.set_der(qd, qdd)
    lo, hi = limits.bounds("torque", n)
    ocp.subject_to(lo <= (tau <= hi))
    for kind, expr in (("velocity", qd), ("acceleration", qdd)):
        b = limits.bounds(kind, n)
        if b is not None:
            ocp.subject_to(b[0] <= (expr <= b[1]))
    ocp.subject_to(ocp.at_t0(q) == q0)
    ocp.subject_to(ocp.at_t0(qd) == 0)
    ocp.subject_to(ocp.at_tf(q) == q1)
    ocp.subject_to(ocp.at_tf(qd) == 0)
    ocp.add_objective(ocp.T)
    s = guess.sample(np.linspace(0.0, guess.duration, N + 1))
    ocp.set_initial(q, s.q.T)
    ocp.set_initial(qd, s.qd.T)
    opts = {"expand": True, "print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes"}
    ocp.solver("ipopt", opts)
    ocp.method(MultipleShooting(N=N, M=1, intg="rk"))
    sol = ocp.solve()
    return float(sol.value(ocp.T)), dict(sol.stats)


def _clocked(f: Callable[[], Any]) -> tuple[float, float, Any]:
    """(wall s, CPU s of this process, result) of one call."""
    w, c = time.perf_counter(), time.process_time()
    out = f()
    return time.perf_counter() - w, time.process_time() - c, out


def optimal_rows(
    quick: bool = False, rockit: bool | None = None, progress: Callable[[str], None] | None = None
) -> list[dict]:
    """``optimal`` on the 6-joint arms: rest to rest (first call, with every cache
    cleared, and a second, cached call), beside the rockit formulation in the same run
    (``rockit``: default on, off with ``quick``, skipped with a note when rockit-meco is
    absent); and through the waypoints, beside ``time_optimal`` along the spline and
    ``jerk_limited``, with and without the jerk limit. Wall and CPU seconds: the shared
    machine's wall time drifts with its load."""
    from planners.ocp import transcription as ocp_transcription

    N = 12 if quick else 50
    if rockit is None:
        rockit = not quick
    rows = []
    for name, case in cases().items():
        robot, W, lim = case["robot"], case["waypoints"], case["limits"]
        n = robot.n
        if n != 6:
            continue
        if progress:
            progress(f"optimal {name}")
        row: dict = {"robot": name, "intervals": N}
        ocp_transcription.clear_caches()
        try:
            ends = W[[0, -1]]
            w1, c1, oc = _clocked(lambda: optimal(robot, ends, lim, intervals=N))  # noqa: B023
            w2, c2, oc = _clocked(lambda: optimal(robot, ends, lim, intervals=N))  # noqa: B023
        except (InfeasibleError, ConvergenceError) as exc:
            row["optimal_error"] = str(exc)
        else:
            info = oc.info.get("optimal", oc.info)  # the NLP's own numbers on a fallback
            row.update(
                optimal_first_s=w1,
                optimal_first_cpu_s=c1,
                optimal_s=w2,
                optimal_cpu_s=c2,
                optimal_duration=oc.duration,
                optimal_method=oc.method,
                optimal_nlp_duration=info.get("duration", oc.duration),
                optimal_iterations=sum(r["iterations"] for r in info["solves"]),
            )
        straight = time_optimal(robot, np.stack([W[0], W[-1]]), lim)
        row["straight_time_optimal_duration"] = straight.duration
        if rockit:
            if progress:
                progress(f"rockit {name} (slow)")
            try:
                wr, cr, (T, stats) = _clocked(
                    lambda: rockit_min_time(robot, W[0], W[-1], lim, N, straight)  # noqa: B023
                )
            except ImportError:
                row["rockit_skipped"] = ROCKIT_MISSING
            else:
                row.update(
                    rockit_s=wr,
                    rockit_cpu_s=cr,
                    rockit_duration=T,
                    rockit_iterations=int(stats.get("iter_count", -1)),
                    rockit_status=stats.get("return_status", ""),
                )
                if "optimal_first_s" in row:
                    row["ratio_first"] = row["optimal_first_s"] / wr
                    row["ratio_cached"] = row["optimal_s"] / wr
        else:
            row["rockit_skipped"] = (
                f"skipped ({'--quick' if quick else 'rockit=False'}; the rockit formulation "
                "takes minutes here)"
            )
        # through the waypoints, each segment its own time
        jl = Limits(
            velocity=lim.velocity,
            acceleration=lim.acceleration,
            jerk=np.full(n, case["jerk"]),
            torque=lim.torque,
        )
        along = time_optimal(robot, W, lim)
        jerk = jerk_limited(robot, W, jl)
        row["waypoints_time_optimal_duration"] = along.duration
        row["waypoints_jerk_limited_duration"] = jerk.duration
        for key, L in (("waypoints_optimal", lim), ("waypoints_optimal_jerk", jl)):
            try:
                w, c, tr = _clocked(
                    lambda: optimal(robot, W, L, intervals=N)  # noqa: B023
                )
            except (InfeasibleError, ConvergenceError) as exc:
                row[key + "_error"] = str(exc)
            else:
                row.update(
                    {
                        f"{key}_s": w,
                        f"{key}_cpu_s": c,
                        f"{key}_duration": tr.duration,
                        f"{key}_method": tr.method,
                    }
                )
        if "waypoints_optimal_jerk_duration" in row:
            row["jerk_vs_jerk_limited"] = row["waypoints_optimal_jerk_duration"] / jerk.duration
        rows.append(row)
    return rows


def run(
    quick: bool = False,
    gridpoints: tuple[int, ...] | None = None,
    repeats: int | None = None,
    others: bool = True,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Measure every arm and gridpoint count; returns a JSON-serialisable dict.

    ``quick``: 100 and 400 gridpoints, 2 repeats, ``optimal`` on 12 intervals
    (else 50, its default).
    ``others``: also time ``jerk_limited`` and ``optimal``.
    """
    gridpoints = gridpoints or (QUICK_GRIDPOINTS if quick else GRIDPOINTS)
    repeats = repeats or (2 if quick else 9)  # 9: a stable median ratio on this machine
    out: dict = {"benchmark": "planning", "quick": quick, "time_optimal": [], "others": []}
    for name, case in cases().items():
        robot, W, lim = case["robot"], case["waypoints"], case["limits"]
        native.build(robot)  # the compiled module, as after a few hundred calls
        path = JointPath(W)
        model = robot.to_pinocchio()  # built once, outside the timing
        for N in gridpoints:
            if progress:
                progress(f"time_optimal {name} gridpoints={N}")
            gp = make_gridpoints(path, N)
            (t_ours, t_peer, t_rne), (tr, ref, _), times = _interleaved(
                [
                    lambda: time_optimal(robot, path, lim, gridpoints=gp),  # noqa: B023
                    lambda: toppra_standard(robot, path, gp, lim, model=model),  # noqa: B023
                    lambda: toppra_standard(robot, path, gp, lim, "trajdyn"),  # noqa: B023
                ],
                repeats,
            )
            out["time_optimal"].append(
                {
                    "robot": name,
                    "n": robot.n,
                    "gridpoints": int(gp.size),
                    "trajdyn_s": t_ours,
                    "toppra_pin_s": t_peer,
                    # the median over repeats of the ratio within a repeat: robust to
                    # the machine's speed changing between repeats
                    "ratio": float(np.median(times[:, 0] / times[:, 1])),
                    "toppra_rne_s": t_rne,
                    "ratio_vs_rne_callback": float(np.median(times[:, 0] / times[:, 2])),
                    "trajdyn_duration": tr.duration,
                    "toppra_duration": float(ref.duration),
                    "duration_rel_diff": tr.duration / float(ref.duration) - 1.0,
                    "trajdyn_breakdown_s": tr.info["timings"],
                }
            )
    # the other planners after every comparison: an IPOPT run leaves the process
    # ~10 % slower for our planner for a while (measured), which would skew the next
    # arm's ratio
    for name, case in cases().items() if others else ():
        robot, W, lim = case["robot"], case["waypoints"], case["limits"]
        if progress:
            progress(f"jerk_limited / optimal {name}")
        n = robot.n
        jl = Limits(
            velocity=lim.velocity,
            acceleration=lim.acceleration,
            jerk=np.full(n, case["jerk"]),
            torque=lim.torque,
        )
        kin = Limits(velocity=lim.velocity, acceleration=lim.acceleration, jerk=jl.jerk)
        t_kin, tk = _best(lambda: jerk_limited(None, W, kin), repeats)  # noqa: B023
        t_tq, tt = _best(lambda: jerk_limited(robot, W, jl), repeats)  # noqa: B023
        row = {
            "robot": name,
            "n": n,
            "jerk_limited_s": t_kin,
            "jerk_limited_duration": tk.duration,
            "jerk_limited_torque_s": t_tq,
            "jerk_limited_torque_duration": tt.duration,
            "jerk_limited_torque_vs_time_optimal": tt.info.get("vs_time_optimal"),
        }
        out["others"].append(row)
    if others:
        out["optimal"] = optimal_rows(quick, progress=progress)
    return out


def table(result: dict) -> str:
    """The result as Markdown tables."""
    lines = [
        "| robot | n | gridpoints | time_optimal | toppra + pin.rnea | ratio "
        "| toppra + trajdyn.rne | ratio | duration (s) | toppra duration (s) | rel diff |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in result["time_optimal"]:
        lines.append(
            f"| {r['robot']} | {r['n']} | {r['gridpoints']} | {r['trajdyn_s'] * 1e3:.1f} ms "
            f"| {r['toppra_pin_s'] * 1e3:.1f} ms | {r['ratio']:.2f} "
            f"| {r['toppra_rne_s'] * 1e3:.1f} ms | {r['ratio_vs_rne_callback']:.2f} "
            f"| {r['trajdyn_duration']:.4f} "
            f"| {r['toppra_duration']:.4f} | {r['duration_rel_diff']:+.2e} |"
        )
    if result["others"]:
        lines += [
            "",
            "| robot | jerk_limited ms (duration s) | + torque ms (duration s, vs time_optimal) |",
            "|---|---:|---:|",
        ]
        for r in result["others"]:
            vs = r["jerk_limited_torque_vs_time_optimal"]
            kin = f"{r['jerk_limited_s'] * 1e3:.1f} ({r['jerk_limited_duration']:.4f})"
            tq = f"{r['jerk_limited_torque_s'] * 1e3:.1f} ({r['jerk_limited_torque_duration']:.4f}"
            lines.append(f"| {r['robot']} | {kin} | {tq}, x{vs:.3f}) |")
    if result.get("optimal"):
        lines += ["", optimal_table(result["optimal"])]
    return "\n".join(lines)


def optimal_table(rows: list[dict]) -> str:
    """The ``optimal_rows`` as two Markdown tables (rest to rest; through the waypoints)."""

    def sec(r: dict, k: str) -> str:
        return f"{r[k + '_s']:.2f} / {r[k + '_cpu_s']:.2f}" if k + "_s" in r else "-"

    lines = [
        "| robot | intervals | optimal first call s (wall / CPU) | cached call s | duration s "
        "| rockit s (wall / CPU) | rockit duration s | ratio first / cached |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        dur = f"{r['optimal_duration']:.4f}" if "optimal_duration" in r else "failed"
        if r.get("optimal_method", "optimal") != "optimal":
            dur += f" ({r['optimal_method']}; NLP {r['optimal_nlp_duration']:.4f})"
        if "rockit_s" in r:
            rk = f"{r['rockit_s']:.2f} / {r['rockit_cpu_s']:.2f}"
            rd = f"{r['rockit_duration']:.4f}"
            nan = float("nan")
            ratio = f"{r.get('ratio_first', nan):.3f} / {r.get('ratio_cached', nan):.3f}"
        else:
            rk, rd, ratio = r.get("rockit_skipped", "-"), "-", "-"
        first = (
            f"{r['optimal_first_s']:.2f} / {r['optimal_first_cpu_s']:.2f}"
            if "optimal_first_s" in r
            else "-"
        )
        lines.append(
            f"| {r['robot']} | {r['intervals']} | {first} | {sec(r, 'optimal')} | {dur} | {rk} "
            f"| {rd} | {ratio} |"
        )
    lines += [
        "",
        "| robot | time_optimal along the spline s | jerk_limited s | optimal s (wall / CPU), "
        "duration | optimal with jerk s (wall / CPU), duration, vs jerk_limited |",
        "|---|---:|---:|---:|---:|",
    ]

    def cell(r: dict, k: str) -> str:
        if k + "_duration" not in r:
            return "failed: " + r.get(k + "_error", "?").split(";")[0]
        m = r.get(k + "_method", "optimal")
        return f"{sec(r, k)}, {r[k + '_duration']:.4f}" + ("" if m == "optimal" else f" ({m})")

    for r in rows:
        jr = r.get("jerk_vs_jerk_limited")
        lines.append(
            f"| {r['robot']} | {r['waypoints_time_optimal_duration']:.4f} "
            f"| {r['waypoints_jerk_limited_duration']:.4f} | {cell(r, 'waypoints_optimal')} "
            f"| {cell(r, 'waypoints_optimal_jerk')}" + (f", x{jr:.3f} |" if jr else " |")
        )
    return "\n".join(lines)


def third_order_reference(robot: Any, path: Any, limits: Limits, gridpoints: int) -> dict:
    """The jerk-limited path-constrained problem solved by IPOPT (CasADi) on ``gridpoints``:
    the same variables (x = sd^2, u = sdd at the gridpoints, the rest intervals as
    constant-jerk starts) with the jerk rows sqrt(x) g exact (not linearised), the
    viscous torque beta sqrt(x) exact and the duration itself as the objective; started
    from the second-order profile. Returns its duration, wall time and IPOPT's status."""
    import casadi as ca

    from planners.topp import third_order as topp3

    n = robot.n
    prob, gp = topp3.build_problem(robot, path, limits, gridpoints)
    second = time_optimal(
        robot,
        path,
        Limits(velocity=limits.velocity, acceleration=limits.acceleration, torque=limits.torque),
        gridpoints=gp,
    )
    M = gp.size
    x0 = np.where(prob.rest, 0.0, np.asarray(second.info["sd"]) ** 2)
    x = ca.MX.sym("x", M)
    u = ca.MX.sym("u", M)
    z = ca.vertcat(x, u)
    r = ca.sqrt(x + 1e-14)
    g = []
    lbg, ubg = [], []
    g.append(ca.mtimes(ca.DM(prob.A_eq), z))
    lbg.append(np.zeros(prob.N)), ubg.append(np.zeros(prob.N))
    jk = prob.jk.tolist()
    gj = (
        prob.jcx * x[jk]
        + prob.jc0 * u[(prob.ju0 - M).tolist()]
        + prob.jc1 * u[(prob.ju1 - M).tolist()]
    )
    g.append(r[jk] * gj)
    lbg.append(prob.jlo), ubg.append(prob.jhi)
    mv = prob.mv.tolist()
    for j in range(prob.g_a.shape[1]):
        g.append(prob.g_a[:, j] * u[mv] + prob.g_b[:, j] * x[mv])
        lbg.append(prob.g_lo[:, j]), ubg.append(prob.g_hi[:, j])
    if prob.tb is not None:
        c = prob.coef
        lo, hi = prob.tb
        for j in range(n):
            tau = (
                c["a"][prob.mv, j] * u[mv]
                + c["b"][prob.mv, j] * x[mv]
                + c["c"][prob.mv, j]
                + c["beta"][prob.mv, j] * r[mv]
            )
            g.append(tau)
            lbg.append(np.full(len(mv), lo[j])), ubg.append(np.full(len(mv), hi[j]))
    h = prob.h
    rl, rr = prob.rest[:-1], prob.rest[1:]
    ra, rb = r[: M - 1], r[1:]
    T = ca.sum1(ca.if_else(rl, 3 * h / rb, ca.if_else(rr, 3 * h / ra, 2 * h / (ra + rb))))
    ub_x = np.where(prob.rest, 0.0, np.minimum(prob.xmax, 1e6))
    lbz = np.concatenate([np.zeros(M), np.where(prob.rest, 0.0, -1e6)])
    ubz = np.concatenate([ub_x, np.where(prob.rest, 0.0, 1e6)])
    nlp = {"x": z, "f": T, "g": ca.vertcat(*g)}
    solver = ca.nlpsol(
        "topp3",
        "ipopt",
        nlp,
        {"ipopt": {"print_level": 0, "tol": 1e-9, "max_iter": 3000}, "print_time": False},
    )
    xi = 0.9 * x0
    ui = np.zeros(M)
    t0 = time.perf_counter()
    sol = solver(
        x0=np.concatenate([xi, ui]),
        lbx=lbz,
        ubx=ubz,
        lbg=np.concatenate(lbg),
        ubg=np.concatenate(ubg),
    )
    wall = time.perf_counter() - t0
    stats = solver.stats()
    return {
        "duration": float(sol["f"]),
        "wall_s": wall,
        "status": stats["return_status"],
        "gridpoints": int(M),
    }


def third_order(
    quick: bool = False,
    gridpoints: int = 400,
    repeats: int | None = None,
    reference_gridpoints: int | None = 1600,
    progress: Callable[[str], None] | None = None,
) -> list[dict]:
    """Jerk-limited ``time_optimal`` (third order, ``planners.topp.third_order``) on each arm with
    its jerk limit, beside the second-order ``time_optimal`` (same grid, interleaved
    repeats: the wall-time ratio is the median within a repeat) and ``jerk_limited``
    (ruckig between waypoints: not on the path); with ``reference_gridpoints``, the
    NLP reference (``third_order_reference``, IPOPT, slow) on that finer grid."""
    from planners import check

    repeats = repeats or (2 if quick else 5)
    rows = []
    for name, case in cases().items():
        robot, W, lim = case["robot"], case["waypoints"], case["limits"]
        n = robot.n
        jl = Limits(
            velocity=lim.velocity,
            acceleration=lim.acceleration,
            jerk=np.full(n, case["jerk"]),
            torque=lim.torque,
        )
        path = JointPath(W)
        gp = make_gridpoints(path, gridpoints)
        if progress:
            progress(f"third-order time_optimal {name} gridpoints={gridpoints}")
        (t2, t3), (tr2, tr3), times = _interleaved(
            [
                lambda: time_optimal(robot, path, lim, gridpoints=gp),  # noqa: B023
                lambda: time_optimal(robot, path, jl, order=3, gridpoints=gp),  # noqa: B023
            ],
            repeats,
        )
        t_jl, trj = _best(lambda: jerk_limited(robot, W, jl), repeats)  # noqa: B023
        row = {
            "robot": name,
            "n": n,
            "gridpoints": int(gp.size),
            "jerk": case["jerk"],
            "second_order_s": t2,
            "third_order_s": t3,
            "wall_ratio": float(np.median(times[:, 1] / times[:, 0])),
            "second_order_duration": tr2.duration,
            "third_order_duration": tr3.duration,
            "duration_ratio": tr3.duration / tr2.duration,
            "lp_count": tr3.info["lp_count"],
            "time_scale": tr3.info["time_scale"],
            "check_ok": bool(check(robot, tr3, jl).ok),
            "jerk_limited_s": t_jl,
            "jerk_limited_duration": trj.duration,
            "breakdown_s": tr3.info["timings"],
        }
        if reference_gridpoints:
            if progress:
                progress(f"third-order NLP reference {name} gridpoints={reference_gridpoints}")
            ref = third_order_reference(robot, path, jl, reference_gridpoints)
            row["reference"] = ref
            row["vs_reference"] = tr3.duration / ref["duration"] - 1.0
        rows.append(row)
    return rows


def third_order_table(rows: list[dict]) -> str:
    """The third-order rows as a Markdown table."""
    lines = [
        "| robot | gridpoints | second order ms (s) | third order ms (s) | wall ratio "
        "| duration ratio | NLP reference s (grid, wall s) | vs reference | jerk_limited ms (s) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        ref = r.get("reference")
        refs = f"{ref['duration']:.4f} ({ref['gridpoints']}, {ref['wall_s']:.1f})" if ref else "-"
        vs = f"{r['vs_reference']:+.2%}" if ref else "-"
        lines.append(
            f"| {r['robot']} | {r['gridpoints']} "
            f"| {r['second_order_s'] * 1e3:.1f} ({r['second_order_duration']:.4f}) "
            f"| {r['third_order_s'] * 1e3:.1f} ({r['third_order_duration']:.4f}) "
            f"| {r['wall_ratio']:.1f} | {r['duration_ratio']:.3f} | {refs} | {vs} "
            f"| {r['jerk_limited_s'] * 1e3:.1f} ({r['jerk_limited_duration']:.4f}) |"
        )
    return "\n".join(lines)


def default_grid_rows(
    repeats: int = 5, converged: int = 8001, friction: bool = True, compiled: bool = True
) -> list[dict]:
    """``time_optimal`` with its default grid (``"auto"``) against toppra's default
    (``TOPPRA`` without gridpoints: its ``propose_gridpoints``, collocation, spline
    output, a ``pin.rnea`` callback), on the benchmark arms and, with ``friction``,
    the Puma 560 with friction through the CLI's default waypoints: each duration's
    excess over ours at ``converged`` gridpoints (the limit of ever finer grids),
    the best wall times and the median of the per-repeat ratios (interleaved, one
    untimed call of each first). Both start from the waypoints: ours builds its
    ``JointPath`` (and checks its position limits), toppra its
    ``SplineInterpolator`` (the same cubic spline) inside the timing; the
    Pinocchio model is built once outside.
    trajdyn's compiled modules are built first (``trajdyn.native.build``; from
    the cache after the first run), as they are after a few hundred calls
    (``compiled=False``: as found, for the tests).
    In the friction row toppra has the Puma's Coulomb friction (its ``fs_coef``,
    the larger of the two directions) and no viscous friction (toppra has none):
    a different, easier problem. toppra's output is not verified (its spline
    parametrizer can break limits, toppra#41, #56, #150)."""
    from trajdyn import friction as td_friction

    cs = cases()
    if friction:
        tau = np.array([97.6, 186.4, 89.4, 24.2, 20.1, 21.3])
        cs["puma560_friction"] = {
            "robot": puma560(),
            "waypoints": np.deg2rad(
                [[0, 30, -120, 0, 45, 0], [60, 60, -90, 45, -30, 90], [0, 30, -120, 0, 45, 0]]
            ),
            "limits": Limits(
                velocity=[3, 3, 3, 5, 5, 5], acceleration=[15, 15, 15, 30, 30, 30], torque=tau
            ),
        }
    rows = []
    for name, c in cs.items():
        robot, W, lim = c["robot"], c["waypoints"], c["limits"]
        if compiled:
            native.build(robot)
        ref = time_optimal(robot, W, lim, gridpoints=converged).duration
        model = robot.to_pinocchio()
        fs = None
        if has_friction(robot):
            tiny = np.full(robot.n, 1e-300)
            fs = np.maximum(np.abs(td_friction(robot, tiny)), np.abs(td_friction(robot, -tiny)))
        (ours_s, peer_s), (ours, peer), times = _interleaved(
            [
                lambda r=robot, W=W, lim=lim: time_optimal(r, W, lim),
                lambda r=robot, W=W, lim=lim, m=model, fs=fs: toppra_standard(
                    r, _toppra_path(W), None, lim, model=m, coulomb=fs
                ),
            ],
            max(1, int(repeats)),
        )
        ours_t, peer_t = [ours_s], [peer_s]
        ratios = list(times[:, 0] / times[:, 1])
        rows.append(
            {
                "robot": name,
                "gridpoints": ours.info["grid"],
                "excess": ours.duration / ref - 1.0,
                "toppra_excess": float(peer.duration) / ref - 1.0,
                "trajdyn_s": min(ours_t),
                "toppra_s": min(peer_t),
                "ratio": float(np.median(ratios)),
            }
        )
    return rows


def _toppra_path(W: np.ndarray) -> Any:
    """toppra's own cubic spline through ``W`` (not-a-knot, the path parameter the
    cumulative joint-space distance, as ``JointPath``): the same path, built as a
    toppra user builds it."""
    import toppra

    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(W, axis=0), axis=1))])
    return toppra.SplineInterpolator(s, W)


def default_grid_table(rows: list[dict]) -> str:
    """The default-grid rows as a Markdown table."""
    lines = [
        "| robot | our grid | over converged | toppra default over converged "
        "| ours ms | toppra ms | ratio |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['robot']} | {r['gridpoints']} | {r['excess']:+.3%} | {r['toppra_excess']:+.3%} "
            f"| {r['trajdyn_s'] * 1e3:.1f} | {r['toppra_s'] * 1e3:.1f} | {r['ratio']:.2f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = _cli.parser("benchmarks.planning", __doc__)
    parser.add_argument("--quick", action="store_true", help="100 and 400 gridpoints, 2 repeats")
    parser.add_argument("--out", default=None, help="write the results as JSON to this file")
    parser.add_argument("--gridpoints", type=int, nargs="+", help="gridpoint counts")
    parser.add_argument("--repeats", type=int, help="timing repeats (best of)")
    parser.add_argument("--no-others", action="store_true", help="time_optimal only")
    parser.add_argument(
        "--third-order", action="store_true", help="only the jerk-limited rows (third_order)"
    )
    parser.add_argument(
        "--optimal-only", action="store_true", help="the optimal rows only (with the rockit peer)"
    )
    parser.add_argument(
        "--default-grid",
        action="store_true",
        help="only time_optimal's default grid against toppra's default",
    )
    args = parser.parse_args(argv)
    if args.third_order:  # its own table, the NLP reference included
        rows = third_order(quick=args.quick, repeats=args.repeats, progress=print)
        print(third_order_table(rows))
        return 0
    if args.default_grid:
        print(default_grid_table(default_grid_rows(repeats=args.repeats or 5)))
        return 0
    if args.optimal_only:
        rows = optimal_rows(
            quick=args.quick, rockit=True, progress=lambda s: print(s, file=sys.stderr, flush=True)
        )
        print(optimal_table(rows))
        _cli.write_json({"benchmark": "planning", "optimal": rows}, args.out)
        return 0
    result = run(
        quick=args.quick,
        gridpoints=tuple(args.gridpoints) if args.gridpoints else None,
        repeats=args.repeats,
        others=not args.no_others,
        progress=lambda s: print(s, file=sys.stderr, flush=True),
    )
    print(table(result))
    _cli.write_json(result, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

