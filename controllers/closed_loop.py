"""Closed-loop simulation: a controller driving a (possibly different) plant.

The plant (``controllers.plants``) is stepped between control periods with the
torque held constant over each period (zero-order hold): trajdyn's own model
(``RobotPlant``: fixed-step RK4 on ``trajdyn.accel``'s dynamics, dry friction
that sticks, sub-steps where the damping is stiff) or another engine
(``controllers.plants.MujocoPlant``). The controller sees the state at the
start of the period, optionally with measurement noise.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import trajdyn as td
from controllers.laws.base import Controller, check_reference, clock, positive
from controllers.laws.qp import tool_vector
from controllers.plants.robot import as_plant


@dataclass
class SimResult:
    """One closed-loop run.

    ``t`` (K + 1,): the period boundaries; ``q``, ``qd`` (K + 1, n): the plant's
    true state there; ``q_ref``, ``qd_ref`` (K + 1, n): the reference;
    ``error`` (K + 1, n) = ``q_ref - q``; ``tau_cmd`` (K, n): what the
    controller asked for in period k; ``tau_applied`` (K, n): what the actuators
    delivered (saturated at the plant's limits when ``saturate``; disturbances
    not included); ``ctrl_ns`` (K,): controller time per period, ``dyn_ns`` and
    ``qp_ns`` (K,) its split; ``stats``: the summary (see ``simulate``).
    ``tool_pose_ref`` (K + 1, 4, 4): the tool's reference pose; ``tool_position_error``
    (K + 1,, m) and ``tool_orientation_error`` (K + 1,, rad): the distance of the
    plant's tool from it and the angle of ``R_ref R^T`` (NaN after a divergence).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    error: np.ndarray
    tau_cmd: np.ndarray
    tau_applied: np.ndarray
    saturated: np.ndarray
    fallback: np.ndarray
    ctrl_ns: np.ndarray
    dyn_ns: np.ndarray
    qp_ns: np.ndarray
    stats: dict = field(default_factory=dict)
    tool_pose_ref: np.ndarray | None = None
    tool_position_error: np.ndarray | None = None
    tool_orientation_error: np.ndarray | None = None


Disturbance = None | np.ndarray | Callable[[float], Any]
DEFAULT_DT = 1e-3  # s: the period of a controller built without one


def simulate(
    plant: Any,
    controller: Controller,
    trajectory: Any,
    dt: float | None = None,
    *,
    t_final: float | None = None,
    q0: Any = None,
    qd0: Any = None,
    noise: Any = None,
    disturbance: Disturbance = None,
    saturate: bool = True,
    tau_max: Any = None,
    substeps: int = 1,
    seed: int | None = 0,
) -> SimResult:
    """Run ``controller`` on ``plant`` (a ``trajdyn.Robot`` or a ``controllers.plants.Plant``).

        ``trajectory``: anything with ``duration`` and ``sample(t) -> (q, qd, qdd, ...)``
    (a ``planners.Trajectory``); after its end the reference holds its final
    position at rest (velocity and acceleration zero), whatever ``sample``
    returns there. ``dt``: control period (s), default the controller's
    (``controller.dt``; 1 ms for a controller built without one); ``t_final``:
    simulated time (default the trajectory's duration). ``q0``, ``qd0``: initial
    plant state (default the reference at t = 0). ``noise``: standard deviation
    of the measurement noise, a scalar or (n,) on q, or a pair
    ``(sigma_q, sigma_qd)``. ``disturbance``: an external joint torque added to
    the applied torque, (n,) constant or a function of time. ``saturate``: clip
    the command at the actuator limits, ``tau_max`` (default the plant's, and where the
    plant has none the controller's ``tau_max``, the limits it was built for;
    inf where neither has one). An explicit
    ``tau_max`` may differ from the controller's: actuators stronger than the
    controller is told leave it a margin, weaker ones test it. ``substeps``: the
    fewest RK4 steps per period of a ``trajdyn.Robot`` plant (more where its
    damping is stiff; a ``Plant`` object sets its own). The controller is
    ``reset()`` first (integral, warm start, counters), so runs with the same
    controller do not carry state over.

    Tool-space motion: a ``trajectory`` with ``tool_sample(t)`` and ``robot`` (a
    ``controllers.ToolReference``) gives the tool's reference pose, twist and
    acceleration; a controller built with ``tool_reference=True`` (``TaskQP``)
    receives them each period (after the end: the end pose at rest). Its robot's
    tool frame must be the reference's.

    ``stats``: ``rms_error`` and ``max_error`` per joint (rad), ``max_error_all``,
        ``peak_torque_utilisation`` per joint (max |applied| / tau_max, NaN where no
        limit), ``saturated_periods`` (periods where any joint's command was
        clipped), ``fallbacks`` (QP periods that used the saturated computed-torque
        fallback), ``ctrl_us_median``, ``ctrl_us_p99`` (controller time per
        period), ``diverged`` (the plant state left the finite numbers; the run
        stops there), ``tool``: the tool's error, ``position_max``, ``position_rms``,
        ``position_end`` (m) and ``orientation_max``, ``orientation_rms``,
        ``orientation_end`` (rad), ``fkine`` of the plant's q against the
        reference pose (the trajectory's tool reference where it has one, else
        ``fkine`` of ``q_ref``; the frame of the trajectory's ``robot``, else the
        controller's model's); ``end`` is the last simulated period boundary.

        Raises ``ValueError`` for bad arguments, a ``dt`` other than the period the
    controller was built for, or a reference outside the plant's or the
    controller's joint limits (checked once, before the loop).
    """
    if int(substeps) != substeps or substeps < 1:
        raise ValueError(f"substeps: expected a positive integer, got {substeps!r}")
    stepper = as_plant(plant, int(substeps))
    plant = stepper.robot
    if not isinstance(controller, Controller):
        raise ValueError(f"controller: expected a Controller, got {type(controller).__name__}")
    n = plant.n
    if controller.n != n:
        raise ValueError(f"controller: has {controller.n} joints, the plant {n}")
    dt = _period(controller, dt)
    t, q_ref, qd_ref, qdd_ref = _reference(trajectory, dt, t_final, n)
    kin, pose_ref, tool_ref = _tool_reference(trajectory, controller, t, q_ref)
    check_reference(plant.qlim, q_ref, "trajectory (plant limits)")
    check_reference(controller.robot.qlim, q_ref, "trajectory (controller limits)")
    K = t.size - 1
    q = _vec(q0, n, "q0", q_ref[0])
    qd = _vec(qd0, n, "qd0", qd_ref[0])
    lim = _actuator_limits(plant, controller, tau_max)
    sig_q, sig_qd = _noise(noise, n)
    dist = _disturbance(disturbance, n)
    rng = np.random.default_rng(seed)

    stepper.reset()
    Q, QD = np.full((K + 1, n), np.nan), np.full((K + 1, n), np.nan)
    Q[0], QD[0] = q, qd
    tau_cmd, tau_app = np.full((K, n), np.nan), np.full((K, n), np.nan)
    sat = np.zeros(K, bool)
    fb = np.zeros(K, bool)
    ctrl_ns, dyn_ns, qp_ns = (np.zeros(K, np.int64) for _ in range(3))
    diverged = False
    done = K
    controller.reset()  # a run starts from the controller's initial state (integral zero)
    for k in range(K):
        qm, qdm = q, qd
        if sig_q is not None:
            qm = q + sig_q * rng.standard_normal(n)
        if sig_qd is not None:
            qdm = qd + sig_qd * rng.standard_normal(n)
        f0 = controller.fallbacks
        t0 = clock()
        if tool_ref is None:
            cmd = controller.compute(qm, qdm, q_ref[k], qd_ref[k], qdd_ref[k])
        else:
            cmd = controller.compute(qm, qdm, q_ref[k], qd_ref[k], qdd_ref[k], tool=tool_ref[k])
        ctrl_ns[k] = clock() - t0
        dyn_ns[k], qp_ns[k] = controller.last_dyn_ns, controller.last_qp_ns
        fb[k] = controller.fallbacks > f0
        cmd = np.asarray(cmd, dtype=float)
        if not np.all(np.isfinite(cmd)):
            diverged, done = True, k
            break
        tau_cmd[k] = cmd
        app = np.clip(cmd, -lim, lim) if saturate else cmd
        sat[k] = saturate and bool(np.any(app != cmd))
        tau_app[k] = app
        q, qd = stepper.step(q, qd, app if dist is None else app + dist(t[k]), dt)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))) or np.abs(q).max() > 1e6:
            diverged, done = True, k + 1
            break
        Q[k + 1], QD[k + 1] = q, qd
    err = q_ref - Q
    res = SimResult(
        t=t,
        q=Q,
        qd=QD,
        q_ref=q_ref,
        qd_ref=qd_ref,
        error=err,
        tau_cmd=tau_cmd,
        tau_applied=tau_app,
        saturated=sat,
        fallback=fb,
        ctrl_ns=ctrl_ns,
        dyn_ns=dyn_ns,
        qp_ns=qp_ns,
    )
    _tool_errors(res, kin, pose_ref, done)
    res.stats = _stats(res, lim, diverged, done)
    return res


def _tool_reference(
    trajectory: Any, controller: Controller, t: np.ndarray, q_ref: np.ndarray
) -> tuple[Any, np.ndarray, np.ndarray | None]:
    """(the robot whose tool frame is measured, the reference poses (K + 1, 4, 4), the
    controller's per-period tool reference (K + 1, 24) or None)."""
    wants = bool(getattr(controller, "tool_reference", False))
    sampler = getattr(trajectory, "tool_sample", None)
    if sampler is None:
        if wants:
            raise ValueError(
                "trajectory: the controller takes a tool reference (tool_reference=True); "
                "expected one with tool_sample(t), e.g. a controllers.ToolReference"
            )
        kin = controller.robot
        return kin, td.fkine(kin, q_ref).reshape(-1, 4, 4), None
    kin = getattr(trajectory, "robot", None)
    if kin is None:
        raise ValueError("trajectory: one with tool_sample(t) must also have robot")
    pose, twist, acc = (np.array(x, dtype=float) for x in sampler(t))
    K1 = t.size
    if pose.shape != (K1, 4, 4) or twist.shape != (K1, 6) or acc.shape != (K1, 6):
        raise ValueError(
            "trajectory: tool_sample(t) must give poses (N, 4, 4), twists and accelerations (N, 6)"
        )
    after = t > float(trajectory.duration)  # the end pose at rest, as the joint reference
    if after.any():
        pose[after] = np.asarray(sampler(float(trajectory.duration))[0], dtype=float)
        twist[after], acc[after] = 0.0, 0.0
    for name, arr in (("pose", pose), ("twist", twist), ("acceleration", acc)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"trajectory: the tool {name} contains NaN or infinite values")
    if not wants:
        return kin, pose, None
    tool_c = np.asarray(controller.robot.tool, dtype=float)
    if np.abs(tool_c - np.asarray(kin.tool, dtype=float)).max() > 1e-12:
        raise ValueError(
            "controller: its model's tool frame differs from the trajectory's "
            "(build the controller on the path's robot, path.robot)"
        )
    return kin, pose, tool_vector(pose, twist, acc)


def _tool_errors(res: SimResult, kin: Any, pose_ref: np.ndarray, done: int) -> None:
    """The plant's tool against ``pose_ref``: position (m) and orientation (rad) errors."""
    K1 = res.t.size
    dp, dr = np.full(K1, np.nan), np.full(K1, np.nan)
    ok = np.zeros(K1, bool)
    ok[: done + 1] = np.all(np.isfinite(res.q[: done + 1]), axis=1)  # not a diverged last state
    T = td.fkine(kin, res.q[ok]).reshape(-1, 4, 4)
    G = pose_ref[ok]
    dp[ok] = np.linalg.norm(G[:, :3, 3] - T[:, :3, 3], axis=1)
    R = G[:, :3, :3] @ np.swapaxes(T[:, :3, :3], 1, 2)
    # the angle of R_ref R^T from its skew part and trace: accurate near zero, unlike arccos
    w = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], 1)
    dr[ok] = np.arctan2(0.5 * np.linalg.norm(w, axis=1), 0.5 * (np.trace(R, 0, 1, 2) - 1))
    res.tool_pose_ref, res.tool_position_error, res.tool_orientation_error = pose_ref, dp, dr


def _period(controller: Controller, dt: float | None) -> float:
    """The control period: ``dt``, else the controller's; a mismatch is an error."""
    cdt = getattr(controller, "dt", None)
    dt = positive(DEFAULT_DT if cdt is None else cdt, "dt") if dt is None else positive(dt, "dt")
    if cdt is not None and abs(cdt - dt) > 1e-12 * dt:
        raise ValueError(
            f"dt: the controller was built for a period of {cdt} s, the simulation runs {dt} s"
        )
    return dt


def _reference(
    trajectory: Any, dt: float, t_final: float | None, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(t (K + 1,), q_ref, qd_ref, qdd_ref (K + 1, n))``: the reference at the period
    boundaries, held at rest after its end, checked finite."""
    if not hasattr(trajectory, "sample") or not hasattr(trajectory, "duration"):
        raise ValueError("trajectory: expected an object with duration and sample(t)")
    T = float(trajectory.duration) if t_final is None else positive(t_final, "t_final")
    K = max(1, round(T / dt))
    t = np.arange(K + 1) * dt
    ref = trajectory.sample(t)
    q_ref, qd_ref, qdd_ref = (np.array(ref[i], dtype=float) for i in range(3))
    if q_ref.shape != (K + 1, n):
        raise ValueError(f"trajectory: samples have shape {q_ref.shape[1:]}, the plant has {n}")
    _hold_after(trajectory, t, q_ref, qd_ref, qdd_ref)
    for name, arr in (("q_ref", q_ref), ("qd_ref", qd_ref), ("qdd_ref", qdd_ref)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"trajectory: {name} contains NaN or infinite values")
    return t, q_ref, qd_ref, qdd_ref


def _actuator_limits(plant: Any, controller: Controller, tau_max: Any) -> np.ndarray:
    """(n,) torque limits of the actuators: ``tau_max``, else the plant's, and where
    the plant has none the controller's."""
    n = plant.n
    if tau_max is None:
        known = getattr(controller, "tau_max", None)
        known = np.full(n, np.inf) if known is None else np.asarray(known, dtype=float)
        lim = np.where(np.isfinite(plant.tau_max), plant.tau_max, known)
    else:
        lim = np.broadcast_to(tau_max, (n,)).astype(float)
    if np.any(np.isnan(lim)) or np.any(lim <= 0):
        raise ValueError("tau_max: limits must be positive")
    return lim


def _stats(res: SimResult, lim: np.ndarray, diverged: bool, done: int) -> dict:
    err = res.error[: done + 1]
    ok = np.isfinite(res.tool_position_error[: done + 1])  # all but a diverged run's last
    dp, dr = res.tool_position_error[: done + 1][ok], res.tool_orientation_error[: done + 1][ok]
    tool = {
        "position_max": float(dp.max()),
        "position_rms": float(np.sqrt(np.mean(dp**2))),
        "position_end": float(dp[-1]),
        "orientation_max": float(dr.max()),
        "orientation_rms": float(np.sqrt(np.mean(dr**2))),
        "orientation_end": float(dr[-1]),
    }
    app = res.tau_applied[:done]
    finite_lim = np.where(np.isfinite(lim), lim, np.nan)
    util = np.nanmax(np.abs(app), axis=0) / finite_lim if done else np.full(lim.shape, np.nan)
    ns = res.ctrl_ns[:done] if done else np.zeros(1)
    return {
        "rms_error": np.sqrt(np.mean(err**2, axis=0)).tolist(),
        "max_error": np.abs(err).max(axis=0).tolist(),
        "max_error_all": float(np.abs(err).max()),
        "rms_error_all": float(np.sqrt(np.mean(err**2))),
        "peak_torque_utilisation": util.tolist(),
        "max_torque_utilisation": float(np.nanmax(util)) if np.any(np.isfinite(util)) else None,
        "saturated_periods": int(res.saturated[:done].sum()),
        "fallbacks": int(res.fallback[:done].sum()),
        "periods": int(done),
        "ctrl_us_median": float(np.median(ns) / 1e3),
        "ctrl_us_p99": float(np.percentile(ns, 99) / 1e3),
        "dyn_us_median": float(np.median(res.dyn_ns[:done]) / 1e3) if done else 0.0,
        "qp_us_median": float(np.median(res.qp_ns[:done]) / 1e3) if done else 0.0,
        "diverged": bool(diverged),
        "tool": tool,
    }


def _hold_after(trajectory: Any, t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray):
    """In place on (K + 1, n) reference samples: after the end, the end position at rest.

    ``planners.Trajectory.sample`` already holds; this makes any object with
    ``duration`` and ``sample`` behave the same (one that clips t would hand
    the controller its last acceleration, a phantom the plant cannot follow).
    """
    T = float(trajectory.duration)
    after = t > T
    if after.any():
        q[after] = np.asarray(trajectory.sample(T)[0], dtype=float)
        qd[after] = 0.0
        qdd[after] = 0.0


def _vec(value: Any, n: int, name: str, default: np.ndarray) -> np.ndarray:
    if value is None:
        return default.copy()
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected ({n},) finite numbers, got shape {arr.shape}")
    return arr.copy()


def _sigma(value: Any, n: int, name: str) -> np.ndarray | None:
    if value is None:
        return None
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{name}: noise must be non-negative and finite")
    return arr if np.any(arr > 0) else None


def _noise(noise: Any, n: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    if noise is None:
        return None, None
    if isinstance(noise, tuple | list) and len(noise) == 2 and n != 2:
        return _sigma(noise[0], n, "noise[0]"), _sigma(noise[1], n, "noise[1]")
    if isinstance(noise, tuple) and len(noise) == 2:
        return _sigma(noise[0], n, "noise[0]"), _sigma(noise[1], n, "noise[1]")
    try:
        return _sigma(noise, n, "noise"), None
    except ValueError:
        raise
    except Exception:
        raise ValueError("noise: expected a scalar, (n,) or (sigma_q, sigma_qd)") from None


def _disturbance(dist: Disturbance, n: int) -> Callable[[float], np.ndarray] | None:
    if dist is None:
        return None
    if callable(dist):

        def f(t: float) -> np.ndarray:
            d = np.asarray(dist(t), dtype=float)
            if d.shape != (n,) or not np.all(np.isfinite(d)):
                return np.zeros(n)  # never raise inside the loop
            return d

        return f
    const = np.asarray(dist, dtype=float)
    if const.shape != (n,) or not np.all(np.isfinite(const)):
        raise ValueError(f"disturbance: expected ({n},) finite numbers or a function of t")
    return lambda t: const
