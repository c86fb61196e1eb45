"""Time per control period of each controller, split into dynamics and QP solve.

For a 6-joint (Puma 560) and a 7-joint (Panda) arm, every controller is called
on the same sequence of states (a smooth reference with small tracking errors
added, in time order so that warm starts see what a real loop sees), and each
call is timed. Beside ``JointQP`` (OSQP set up once, values updated each
period, warm-started) runs the naive peer: the same QP handed to a fresh OSQP
set-up every period, as a generic QP wrapper (qpsolvers' ``solve_qp``) does.

    python -m benchmarks.control [--quick] [--periods N] [--no-jit] [--accuracy]
                                 [--payload-case] [--out FILE]

Targets: ``JointQP`` median <= 100 us per period on the 7-joint arm,
``ComputedTorque`` <= 30 us; the same with integral action, the
``+I`` rows (the PID gains of ``tune.gains(..., integral=True)``, anti-windup
included). The ``[jit]`` rows run the same laws compiled to machine code
(``jit=True``; needs a C compiler).

``--payload-case``: the held-reference, unknown-payload case (``payload_case``): the Panda,
a time-optimal reference at 70 % of its torque limits and 40 rad/s^2, held
1 s after its end; each law with PD (Kp = 400, Kd = 40) and with PID, on the
exact model and with an unknown 2 kg payload at the tool point.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp

import trajdyn
from benchmarks import _cli
from controllers import ComputedTorque, JointQP, PDGravity, TaskQP, testing, tune
from controllers.laws import compiled as _model
from controllers.laws import qp
from trajdyn import models

GOALS_US = {
    "JointQP": 100.0,
    "ComputedTorque": 30.0,
    "JointQP+I": 100.0,
    "ComputedTorque+I": 30.0,
}


class NaiveJointQP(JointQP):
    """``JointQP``'s problem, but a fresh OSQP set-up and a cold solve every period."""

    def compute(self, q, qd, q_ref, qd_ref, qdd_ref) -> np.ndarray:
        t0 = time.perf_counter_ns()
        _, c, l, u, M, h, qdd_des = self._eval(q, qd, q_ref, qd_ref, qdd_ref)
        t1 = time.perf_counter_ns()
        # what a generic wrapper does: build sparse matrices from dense, set up, solve
        n = self.n
        P = sp.csc_matrix((1.0 + self.reg) * np.eye(n))
        A = sp.csc_matrix(np.vstack([M, np.eye(n)]))
        solver = osqp.OSQP()
        solver.setup(P, c.copy(), A, l.copy(), u.copy(), **self._settings)
        res = solver.solve(raise_error=False)
        if res.info.status_val == qp._SOLVED:
            tau = M @ res.x + h
        else:
            self.fallbacks += 1
            tau = M @ qdd_des + h
        np.clip(tau, -self.tau_max, self.tau_max, out=tau)
        self.last_dyn_ns = t1 - t0
        self.last_qp_ns = time.perf_counter_ns() - t1
        return tau


def _arms() -> dict[str, Any]:
    arms = {"puma560": testing.puma()}
    arms["panda"] = models.panda() if hasattr(models, "panda") else testing.arm7()
    return arms


def _states(robot: Any, periods: int, seed: int) -> tuple[np.ndarray, ...]:
    """A smooth reference over ``periods`` 1 ms periods and measured states near it."""
    rng = np.random.default_rng(seed)
    lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
    mid = 0.5 * (lo + hi)
    span = np.minimum(hi - lo, 2.0)
    q0 = mid - 0.15 * span
    q1 = mid + 0.15 * span
    # 2 s out and 2 s back, repeated: inside the velocity and torque limits
    traj = testing.quintic(robot, q0, q1, 2.0)
    t = np.arange(periods) * 1e-3 % 4.0
    back = t > 2.0
    s = traj.sample(np.where(back, 4.0 - t, t))
    qr, qdr, qddr = s.q, np.where(back[:, None], -s.qd, s.qd), s.qdd
    q = qr + 1e-3 * rng.standard_normal(qr.shape)
    qd = qdr + 1e-2 * rng.standard_normal(qr.shape)
    return q, qd, qr, qdr, qddr


def _time(controller: Any, states: tuple[np.ndarray, ...], periods: int) -> dict:
    q, qd, qr, qdr, qddr = states
    tot = np.zeros(periods, np.int64)
    dyn = np.zeros(periods, np.int64)
    qpn = np.zeros(periods, np.int64)
    taus = np.zeros((periods, q.shape[1]))
    clock = time.perf_counter_ns
    for _ in range(min(200, periods)):  # warm-up: caches, first factorisations
        controller.compute(q[0], qd[0], qr[0], qdr[0], qddr[0])
    controller.reset()
    for k in range(periods):
        t0 = clock()
        taus[k] = controller.compute(q[k], qd[k], qr[k], qdr[k], qddr[k])
        tot[k] = clock() - t0
        dyn[k], qpn[k] = controller.last_dyn_ns, controller.last_qp_ns
    out = {
        "periods": periods,
        "median_us": float(np.median(tot) / 1e3),
        "p99_us": float(np.percentile(tot, 99) / 1e3),
        # "dyn": the one compiled evaluation of model + control law (+ the QP's data)
        "dyn_median_us": float(np.median(dyn) / 1e3),
        "dyn_p99_us": float(np.percentile(dyn, 99) / 1e3),
        "qp_median_us": float(np.median(qpn) / 1e3),
        "qp_p99_us": float(np.percentile(qpn, 99) / 1e3),
        "fallbacks": int(controller.fallbacks),
    }
    return out, taus


def _model_call_us(robot: Any, reps: int) -> dict:
    """Single-state latency of the model evaluations a controller uses."""
    q, qd = np.full(robot.n, 0.1), np.full(robot.n, 0.2)
    ev = _model.Evaluator(_model.dynamics_fn(robot.without_friction()))
    ev.inputs[0][:], ev.inputs[1][:] = q, qd

    def per(f: Any) -> float:
        ts = np.zeros(reps, np.int64)
        for k in range(reps):
            t0 = time.perf_counter_ns()
            f()
            ts[k] = time.perf_counter_ns() - t0
        return float(np.median(ts) / 1e3)

    z = np.zeros(robot.n)
    return {
        "controllers_M_h_G_one_call_us": per(ev),
        "trajdyn_rne_us": per(lambda: trajdyn.rne(robot, q, qd, z)),
        "trajdyn_inertia_us": per(lambda: trajdyn.inertia(robot, q)),
    }


def run(quick: bool = False, periods: int | None = None, seed: int = 0, jit: bool = True) -> dict:
    """Time every controller on both arms; returns a JSON-serialisable dict.

    ``quick``: 500 periods (naive peer 200) instead of 10^4; ``periods``
    overrides both. ``jit``: also time the laws compiled to machine code
    (``[jit]`` rows; needs a C compiler, ~1 s to build each).
    """
    n_per = periods or (500 if quick else 10_000)
    n_naive = periods or (200 if quick else 10_000)
    dt = 1e-3
    results: dict[str, Any] = {
        "benchmark": "control",
        "quick": bool(quick),
        "dt": dt,
        "python": platform.python_version(),
        "osqp": osqp.__version__,
        "machine": platform.machine(),
        "arms": {},
    }
    for name, robot in _arms().items():
        n = robot.n
        wn = 30.0
        states = _states(robot, max(n_per, n_naive), seed)
        Mdiag = np.diag(trajdyn.inertia(robot, states[2][0]))
        task = {"Kp_task": wn**2, "Kd_task": 2 * wn}
        # integral action: PID with the same wn, third pole at wn / 2 (tune.gains)
        pid = tune.gains(n, wn=wn, zeta=1.0, integral=True, report=False)
        Kp, Kd, Ki = pid.Kp, pid.Kd, pid.Ki
        task_i = {"Kp_task": Kp[0], "Kd_task": Kd[0], "Ki_task": Ki[0]}
        ctrls = {
            "PDGravity": PDGravity(robot, Mdiag * wn**2, Mdiag * 2 * wn),
            "ComputedTorque": ComputedTorque(robot, wn**2, 2 * wn),
            "JointQP": JointQP(robot, wn**2, 2 * wn, dt),
            "TaskQP": TaskQP(robot, wn**2, 2 * wn, dt, **task),
            "JointQP_naive_fresh_setup": NaiveJointQP(robot, wn**2, 2 * wn, dt),
            "PDGravity+I": PDGravity(robot, Mdiag * Kp, Mdiag * Kd, Ki=Mdiag * Ki, dt=dt),
            "ComputedTorque+I": ComputedTorque(robot, Kp, Kd, Ki=Ki, dt=dt),
            "JointQP+I": JointQP(robot, Kp, Kd, dt, Ki=Ki),
            "TaskQP+I": TaskQP(robot, Kp, Kd, dt, Ki=Ki, **task_i),
        }
        if jit:  # the same laws compiled to machine code (about 1 s each to build)
            ctrls["ComputedTorque[jit]"] = ComputedTorque(robot, wn**2, 2 * wn, jit=True)
            ctrls["JointQP[jit]"] = JointQP(robot, wn**2, 2 * wn, dt, jit=True)
            ctrls["TaskQP[jit]"] = TaskQP(robot, wn**2, 2 * wn, dt, jit=True, **task)
            ctrls["JointQP_naive_fresh_setup[jit]"] = NaiveJointQP(
                robot, wn**2, 2 * wn, dt, jit=True
            )
            ctrls["ComputedTorque+I[jit]"] = ComputedTorque(robot, Kp, Kd, Ki=Ki, dt=dt, jit=True)
            ctrls["JointQP+I[jit]"] = JointQP(robot, Kp, Kd, dt, Ki=Ki, jit=True)
        arm: dict[str, Any] = {"n": n, "controllers": {}}
        taus = {}
        for cname, c in ctrls.items():
            k = n_naive if "naive" in cname else n_per
            arm["controllers"][cname], taus[cname] = _time(c, states, k)
        jq, nv = arm["controllers"]["JointQP"], arm["controllers"]["JointQP_naive_fresh_setup"]
        m = min(n_per, n_naive)
        arm["naive_over_jointqp_median"] = nv["median_us"] / jq["median_us"]
        arm["naive_over_jointqp_qp_median"] = nv["qp_median_us"] / jq["qp_median_us"]
        arm["jointqp_vs_naive_max_torque_diff"] = float(
            np.abs(taus["JointQP"][:m] - taus["JointQP_naive_fresh_setup"][:m]).max()
        )
        if jit and ctrls["JointQP[jit]"].jit:
            jq = arm["controllers"]["JointQP[jit]"]
            nv = arm["controllers"]["JointQP_naive_fresh_setup[jit]"]
            arm["naive_over_jointqp_median_jit"] = nv["median_us"] / jq["median_us"]
        arm["jit_compiled"] = bool(jit and ctrls["JointQP[jit]"].jit)
        arm["model_calls"] = _model_call_us(robot, 2000 if quick else 10_000)
        if n == 7:
            arm["goals"] = {}
            for c, g in GOALS_US.items():
                for variant in (c, c + "[jit]"):
                    if variant in arm["controllers"]:
                        med = arm["controllers"][variant]["median_us"]
                        arm["goals"][variant] = {"goal_us": g, "median_us": med, "met": med <= g}
        results["arms"][name] = arm
    return results


def mass_mismatch(puma: Any, q0: np.ndarray, q1: np.ndarray) -> dict[str, Any]:
    """PDGravity, ComputedTorque and JointQP (wn = 30 rad/s, their model ``puma``)
    on a plant whose links are all 20 % heavier, along a 0.6 s quintic from ``q0``
    to ``q1`` (rad) held 0.1 s, at dt = 1 ms: the ``SimResult`` of each, by name."""
    import dataclasses

    from controllers import simulate

    heavy = puma.with_links([dataclasses.replace(x, m=1.2 * x.m) for x in puma.links])
    traj = testing.quintic(puma, q0, q1, 0.6, hold=0.1)
    m = np.diag(trajdyn.inertia(puma, q0))
    wn = 30.0
    return {
        name: simulate(heavy, c, traj, 1e-3)
        for name, c in (
            ("PDGravity", PDGravity(puma, m * wn**2, m * 2 * wn)),
            ("ComputedTorque", ComputedTorque(puma, wn**2, 2 * wn)),
            ("JointQP", JointQP(puma, wn**2, 2 * wn, 1e-3)),
        )
    }


def accuracy() -> dict:
    """Closed-loop accuracy on the Puma 560 (dt = 1 ms unless stated).

    ``ct_perfect_model``: computed torque, controller model = plant, the max
    tracking error at dt = 2, 1, 0.5, 0.25 ms and the observed orders;
    ``mass_mismatch``: plant links 20 % heavier, RMS/max error of each
    controller and the PD / CT RMS ratio; ``torque_limited``: a motion too fast
    for joint 1's limit, unconstrained CT's peak |tau| / tau_max, and JointQP's.
    """

    from controllers import simulate

    puma = testing.puma()
    q0, q1 = np.zeros(6), np.array([0.8, 0.5, -0.6, 0.5, 0.6, 0.7])
    out: dict[str, Any] = {}
    traj = testing.quintic(puma, q0, q1, 0.8)
    dts, errs = [2e-3, 1e-3, 5e-4, 2.5e-4], []
    for dt in dts:
        r = simulate(puma, ComputedTorque(puma, 900.0, 60.0), traj, dt, saturate=False)
        errs.append(r.stats["max_error_all"])
    out["ct_perfect_model"] = {
        "wn": 30.0,
        "dt": dts,
        "max_error_rad": errs,
        "order": np.log2(np.array(errs[:-1]) / errs[1:]).tolist(),
    }
    mm = {}
    for name, res in mass_mismatch(puma, q0, q1).items():
        mm[name] = {k: res.stats[k] for k in ("rms_error_all", "max_error_all", "diverged")}
    mm["pd_over_ct_rms"] = mm["PDGravity"]["rms_error_all"] / mm["ComputedTorque"]["rms_error_all"]
    out["mass_mismatch"] = mm
    fast = testing.quintic(puma, q0, q1, 0.35, hold=0.45)
    ct = simulate(puma, ComputedTorque(puma, 400.0, 40.0), fast, 1e-3, saturate=False)
    r = simulate(puma, JointQP(puma, 400.0, 40.0, 1e-3), fast, 1e-3)
    out["torque_limited"] = {
        "ct_peak_utilisation": (np.abs(ct.tau_cmd).max(0) / puma.tau_max).tolist(),
        "jointqp_max_utilisation": float(np.max(np.abs(r.tau_cmd) / puma.tau_max)),
        "jointqp_saturated_periods": r.stats["saturated_periods"],
        "jointqp_fallbacks": r.stats["fallbacks"],
        "jointqp_max_error_rad": r.stats["max_error_all"],
        "jointqp_final_error_rad": float(np.abs(r.error[-1]).max()),
    }
    return out


def _tour(robot: Any) -> np.ndarray:
    """``trajdyn plan``'s built-in waypoints for an arm with finite joint limits (4, n):
    mid-range -0.3, +0.3, +0.1, -0.3 of the half range, the sign alternating per joint
    (the command line's ``default_waypoints``; nothing outside the command line imports it)."""
    ql = np.asarray(robot.qlim, dtype=float)
    mid, half = ql.mean(axis=1), np.minimum((ql[:, 1] - ql[:, 0]) / 2, np.pi)
    alt = np.where(np.arange(robot.n) % 2 == 0, 1.0, -1.0)
    return np.array([mid + f * alt * half for f in (-0.3, 0.3, 0.1, -0.3)])


def payload_case(
    laws: tuple[str, ...] = ("PDGravity", "PDGravity diag", "ComputedTorque", "JointQP", "TaskQP"),
    hold: float = 1.0,
    payload: float = 2.0,
) -> dict:
    """Error after the held end with an unknown payload, PD and PID.

    The Panda (``trajdyn.models.panda``), ``trajdyn plan``'s built-in
    tour (``_tour``), ``planners.time_optimal`` at 70 % of the arm's torque limits and
    40 rad/s^2 (the actuators keep the full limits: the 30 % is the controller's
    margin), 1 kHz, the reference held ``hold`` s after its end. PD: Kp = 400,
    Kd = 40 (wn = 20, zeta = 1); PID: ``tune.gains(7, wn=20, zeta=1,
    integral=True)`` (third pole at 10 rad/s: Kp = 800, Kd = 50, Ki = 4000).
    ``PDGravity`` takes them times the model's inertia at the reference
    (``inertia="reference"``); ``PDGravity diag``, the same law with constant
    torque gains, those times diag M at the start. Per law, gains and
    plant (``exact``; ``payload``: ``payload`` kg at the tool point, unknown
    to the controller): ``end_error`` (max |e| over the joints at the last
    period, rad), ``max_error_motion`` (up to the reference's end),
    ``max_error`` (whole run), ``max_torque_utilisation`` (<= 1: inside the
    limits every period), ``fallbacks``, ``diverged``, ``ctrl_us_median``.
    """
    import planners
    from controllers import simulate

    robot = models.panda()
    tau = np.asarray(robot.tau_max, dtype=float)
    lim = planners.Limits(velocity=robot.qd_max, acceleration=np.full(7, 40.0), torque=0.7 * tau)
    traj = planners.time_optimal(robot, _tour(robot), lim)
    dt, T = 1e-3, traj.duration + hold
    k_end = round(traj.duration / dt)
    Md = np.diag(trajdyn.inertia(robot, traj.sample(0.0).q))
    pid = tune.gains(7, wn=20.0, zeta=1.0, integral=True, report=False)
    gains = {"PD": (np.full(7, 400.0), np.full(7, 40.0), None), "PID": (pid.Kp, pid.Kd, pid.Ki)}

    def make(law: str, kp: Any, kd: Any, ki: Any) -> Any:
        if law == "PDGravity":
            return PDGravity(
                robot, kp, kd, Ki=ki, dt=dt, tau_max=tau, saturate=True, inertia="reference"
            )
        if law == "PDGravity diag":
            kit = None if ki is None else Md * ki
            return PDGravity(robot, Md * kp, Md * kd, Ki=kit, dt=dt, tau_max=tau, saturate=True)
        if law == "ComputedTorque":
            return ComputedTorque(robot, kp, kd, Ki=ki, dt=dt, tau_max=tau, saturate=True)
        if law == "JointQP":
            return JointQP(robot, kp, kd, dt, Ki=ki, tau_max=tau)
        ki_task = None if ki is None else ki[0]
        return TaskQP(
            robot, kp, kd, dt, Kp_task=kp[0], Kd_task=kd[0], Ki=ki, Ki_task=ki_task, tau_max=tau
        )

    plants = {"exact": robot, f"payload {payload:g} kg": tune.with_payload(robot, payload)}
    out: dict[str, Any] = {
        "robot": robot.name,
        "duration_s": traj.duration,
        "hold_s": hold,
        "gains": {k: [None if x is None else float(x[0]) for x in v] for k, v in gains.items()},
        "runs": {},
    }
    for law in laws:
        for gname, (kp, kd, ki) in gains.items():
            for pname, plant in plants.items():
                r = simulate(plant, make(law, kp, kd, ki), traj, dt, t_final=T, tau_max=tau)
                s = r.stats
                out["runs"][f"{law} {gname} {pname}"] = {
                    "end_error": float(np.abs(r.error[-1]).max()),
                    "max_error_motion": float(np.abs(r.error[: k_end + 1]).max()),
                    "max_error": s["max_error_all"],
                    "max_torque_utilisation": s["max_torque_utilisation"],
                    "fallbacks": s["fallbacks"],
                    "diverged": s["diverged"],
                    "ctrl_us_median": s["ctrl_us_median"],
                }
    return out


def payload_table(res: dict) -> str:
    lines = [
        f"{res['robot']}: reference {res['duration_s']:.3f} s, held {res['hold_s']:g} s; "
        f"gains (Kp, Kd, Ki) PD {res['gains']['PD']}, PID {res['gains']['PID']}",
        f"{'law gains plant':<36} {'end err':>9} {'max motion':>10} {'max err':>9} "
        f"{'util':>5} {'fallb':>5} {'us med':>7}",
    ]
    for name, r in res["runs"].items():
        lines.append(
            f"{name:<36} {r['end_error']:>9.2e} {r['max_error_motion']:>10.4f} "
            f"{r['max_error']:>9.4f} {r['max_torque_utilisation']:>5.3f} {r['fallbacks']:>5} "
            f"{r['ctrl_us_median']:>7.1f}"
        )
    return "\n".join(lines)


def table(results: dict) -> str:
    lines = [
        f"{'arm':<8} {'n':>2} {'controller':<31} {'median':>8} {'p99':>8} "
        f"{'dyn med':>8} {'qp med':>8} {'fallb':>5}   (us per period)"
    ]
    for name, arm in results["arms"].items():
        for cname, r in arm["controllers"].items():
            lines.append(
                f"{name:<8} {arm['n']:>2} {cname:<31} {r['median_us']:>8.1f} {r['p99_us']:>8.1f} "
                f"{r['dyn_median_us']:>8.1f} {r['qp_median_us']:>8.1f} {r['fallbacks']:>5}"
            )
        lines.append(
            f"{name:<8}    naive / JointQP: {arm['naive_over_jointqp_median']:.2f}x per period, "
            f"{arm['naive_over_jointqp_qp_median']:.2f}x QP time; max |tau diff| "
            f"{arm['jointqp_vs_naive_max_torque_diff']:.2e} N m"
        )
        if "naive_over_jointqp_median_jit" in arm:
            lines.append(
                f"{name:<8}    naive / JointQP, both [jit]: "
                f"{arm['naive_over_jointqp_median_jit']:.2f}x per period"
            )
        mc = arm["model_calls"]
        lines.append(
            f"{name:<8}    model: M, h, G in one call {mc['controllers_M_h_G_one_call_us']:.1f} us;"
            f" trajdyn.rne {mc['trajdyn_rne_us']:.1f} us, trajdyn.inertia "
            f"{mc['trajdyn_inertia_us']:.1f} us (single state)"
        )
        pairs = [(c, c + "+I") for c in ("PDGravity", "ComputedTorque", "JointQP", "TaskQP")]
        for a, b in pairs + [(a + "[jit]", b + "[jit]") for a, b in pairs]:
            ctl = arm["controllers"]
            if a in ctl and b in ctl:
                lines.append(
                    f"{name:<8}    {b} / {a}: {ctl[b]['median_us'] / ctl[a]['median_us']:.2f}x "
                    "per period (integral action and its anti-windup)"
                )
        for c, g in arm.get("goals", {}).items():
            ok = "met" if g["met"] else "NOT met"
            lines.append(
                f"{name:<8}    goal {c} <= {g['goal_us']:.0f} us: {g['median_us']:.1f} us, {ok}"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.control", description=__doc__)
    p.add_argument("--quick", action="store_true", help="500 periods instead of 10^4")
    p.add_argument("--periods", type=int, default=None, help="periods per controller")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-jit", action="store_true", help="skip the [jit] (compiled) rows")
    p.add_argument(
        "--accuracy", action="store_true", help="also the closed-loop tracking figures (~5 s)"
    )
    p.add_argument(
        "--payload-case",
        action="store_true",
        help="also the held-reference / unknown-payload case, PD vs PID (~1 min)",
    )
    p.add_argument("--out", default=None, help="write the results as JSON to this file")
    args = p.parse_args(argv)
    if args.periods is not None and args.periods < 1:
        p.error("--periods must be positive")
    res = run(quick=args.quick, periods=args.periods, seed=args.seed, jit=not args.no_jit)
    print(table(res))
    if args.accuracy:
        res["accuracy"] = accuracy()
        print(json.dumps(res["accuracy"], indent=2))
    if args.payload_case:
        res["payload_case"] = payload_case()
        print(payload_table(res["payload_case"]))
    _cli.write_json(res, args.out, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
