"""Held references, integral action and anti-windup.

Oracles: closed forms (a held piecewise polynomial; the exact ZOH recursion of a
one-joint PID loop with a constant unknown load; its continuous slowest pole),
``trajdyn.inertia`` for the coupling test of the anti-windup, and python-control's
placement checked against the analytic PID coefficients.
"""

from __future__ import annotations

import functools
import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import PPoly

import trajdyn
from controllers import (
    ComputedTorque,
    Controller,
    JointQP,
    PDGravity,
    TaskQP,
    simulate,
    testing,
    tune,
)
from planners.trajectory import Trajectory
from trajdyn import models
from trajdyn.robot import Link, Robot

EXAMPLES = int(os.environ.get("TRAJDYN_PROPERTY_EXAMPLES", "8"))
DT = 1e-3


def one_joint(tau_max: float | None = None) -> Robot:
    """A point mass of 2 kg on a 1 m link turning about the vertical: M = 2, no gravity."""
    return Robot(
        links=(Link(a=1.0, m=2.0, name="j1", tau_max=tau_max),),
        name="one",
        gravity=(0.0, 0.0, -9.81),
    )


def still(n: int, q: np.ndarray, T: float) -> Trajectory:
    """Standing still at ``q`` for ``T`` s."""
    c = np.zeros((1, 1, n))
    c[0, 0] = q
    return Trajectory(PPoly(c, np.array([0.0, T])), tuple(f"j{k + 1}" for k in range(n)))


# ---------------------------------------------------------------- 1. held reference


def test_sample_holds_the_end_state_outside_and_is_one_sided_at_the_ends():
    # two quadratic pieces on [0, 1], [1, 3]: q = t^2 + 1, then 2 (t-1)^2 - (t-1) + 2
    c = np.zeros((3, 2, 1))
    c[:, 0, 0] = [1.0, 0.0, 1.0]
    c[:, 1, 0] = [2.0, -1.0, 2.0]
    tr = Trajectory(PPoly(c, np.array([0.0, 1.0, 3.0])), ("a",))
    # closed form at the ends: q(0) = 1, qd(0) = 0, qdd(0) = 2 (first piece);
    # q(3) = 2*4 - 2 + 2 = 8, qd(3) = 4*2 - 1 = 7, qdd(3) = 4 (last piece)
    s0, s3 = tr.sample(0.0), tr.sample(3.0)
    np.testing.assert_array_equal([s0.q[0], s0.qd[0], s0.qdd[0]], [1.0, 0.0, 2.0])
    np.testing.assert_allclose([s3.q[0], s3.qd[0], s3.qdd[0]], [8.0, 7.0, 4.0], rtol=1e-15)
    t = np.array([-5.0, -1e-12, 3.0 + 1e-12, 4.0, 100.0])
    s = tr.sample(t)
    np.testing.assert_allclose(s.q[:, 0], [1.0, 1.0, 8.0, 8.0, 8.0], rtol=1e-15)
    for x in (s.qd, s.qdd, s.jerk):
        assert np.all(x == 0.0)
    # scalar times behave the same
    late = tr.sample(7.5)
    assert late.q.shape == (1,) and late.qd[0] == 0.0 and late.qdd[0] == 0.0


class _Clipping:
    """A duck-typed reference whose sample clips t to [0, duration] (no held end of its own)."""

    def __init__(self, tr: Trajectory) -> None:
        self.tr, self.duration = tr, tr.duration

    def sample(self, t):
        tc = np.clip(t, 0.0, self.duration)
        s = self.tr.sample(tc)
        return s.q, s.qd, s.qdd


def test_held_reference_has_no_phantom_acceleration():
    # a reference that comes to rest still decelerating: q = t - t^2 on [0, 0.5]
    # (q = 0.25, qd = 0, qdd = -2 rad/s^2 at the end)
    robot = one_joint()
    c = np.zeros((3, 1, 1))
    c[:2, 0, 0] = [-1.0, 1.0]
    tr = Trajectory(PPoly(c, np.array([0.0, 0.5])), ("j1",))
    for ref in (tr, _Clipping(tr)):
        res = simulate(robot, ComputedTorque(robot, 400.0, 40.0), ref, DT, t_final=1.5)
        k = round(0.5 / DT)
        assert np.all(res.qd_ref[k + 1 :] == 0.0)
        np.testing.assert_allclose(res.q_ref[k + 1 :, 0], 0.25, rtol=1e-15)
        # exact model: 1 s after the end the error has gone (with the phantom -2 rad/s^2
        # tracked, it would stand at qdd / Kp = 5e-3 rad)
        assert abs(res.error[-1, 0]) < 1e-6 and np.abs(res.error).max() < 1e-3


def test_robust_reports_the_controllers_error_not_the_references():
    # the reference comes to rest still decelerating (q = t - t^2 on [0, 0.5]: qd = 0,
    # qdd = -2 at the end); tune.robust holds past the end: with the exact model the only
    # error left is the controller's (none), not qdd_end / Kp = 5e-3 rad
    robot = one_joint()
    c = np.zeros((3, 1, 1))
    c[:2, 0, 0] = [-1.0, 1.0]
    tr = Trajectory(PPoly(c, np.array([0.0, 0.5])), ("j1",))
    rr = tune.robust(
        robot, tr, [(400.0, 40.0)], variants={"nominal": robot}, t_final=1.5, integral=False
    )
    assert rr.rows[0]["end_error"] < 1e-6 and rr.rows[0]["max_error"] < 1e-3
    rr = tune.robust(
        robot, tr, [(400.0, 40.0)], variants={"nominal": robot}, t_final=1.5, integral="auto"
    )
    assert [r["integral"] for r in rr.rows] == [False, True]
    assert "integral action:" in rr.integral_note and "integral action:" in rr.table()
    with pytest.raises(ValueError, match="integral"):
        tune.robust(robot, tr, [(400.0, 40.0)], variants={"nominal": robot}, integral="yes")


def test_integral_action_is_tried_by_default_in_python_the_cli_and_the_sweeps():
    import sweeps
    from trajdyn.cli import build_parser

    robot = one_joint()
    c = np.zeros((3, 1, 1))
    c[:2, 0, 0] = [-1.0, 1.0]
    tr = Trajectory(PPoly(c, np.array([0.0, 0.5])), ("j1",))
    rr = tune.robust(robot, tr, [(400.0, 40.0)], variants={"nominal": robot}, t_final=0.6)
    assert [r["integral"] for r in rr.rows] == [False, True] and rr.integral_note
    assert build_parser().parse_args(["tune"]).integral is None  # the CLI's auto
    case = {
        "robot": "planar2r",
        "trajectory": {"quintic": {"q0": [0.0, 0.0], "q1": [0.2, -0.1], "T": 0.1}},
        "gains": {"wn": 20.0, "zeta": 1.0},
        "dt": 0.005,
    }
    (rec,) = sweeps.tune([case]).records
    assert [r["integral"] for r in rec["result"]["rows"]] == [False, True], rec


# ---------------------------------------------------------------- 2. gains


def test_pid_gains_are_the_third_pole_placement():
    g = tune.gains(3, wn=[10.0, 20.0, 30.0], zeta=[0.7, 1.0, 1.2], integral=True, dt=DT)
    wn, z, p = np.array([10.0, 20.0, 30.0]), np.array([0.7, 1.0, 1.2]), np.array([5, 10, 15.0])
    np.testing.assert_allclose(g.integral_pole, p)
    np.testing.assert_allclose(g.Kd, 2 * z * wn + p, rtol=1e-10)
    np.testing.assert_allclose(g.Kp, wn**2 + 2 * z * wn * p, rtol=1e-10)
    np.testing.assert_allclose(g.Ki, p * wn**2, rtol=1e-10)
    for j, r in enumerate(g.report):
        # python-control's simulated step figures against the matrix exponential's
        a = r["analytic"]
        assert r["overshoot"] == pytest.approx(a["overshoot"], abs=0.05)
        assert r["settling_time"] == pytest.approx(a["settling_time"], rel=2e-3)
        assert a["slowest_pole_rad_s"] == pytest.approx(min(p[j], z[j] * wn[j]), rel=1e-9)
        assert r["discrete"]["stable"][0]
        assert r["margins"]["phase_margin_deg"] > 30
    assert "Ki" in g.table()
    with pytest.raises(ValueError, match="integral_pole"):
        tune.gains(1, wn=10.0, zeta=1.0, integral=True, integral_pole=-1.0)
    with pytest.raises(ValueError, match="method"):
        tune.gains(1, wn=10.0, zeta=1.0, integral=True, method="lqr")


def test_max_stable_wn_with_integral_is_below_pd():
    pd, pid = tune.max_stable_wn(1.0, DT), tune.max_stable_wn(1.0, DT, integral_ratio=0.5)
    assert 0.5 * pd < pid < pd
    wn = 0.99 * pid
    g = tune.gains(1, wn=wn, zeta=1.0, integral=True)
    assert tune.discrete(g.Kp, g.Kd, DT, Ki=g.Ki)["stable"] == [True]
    g = tune.gains(1, wn=1.02 * pid, zeta=1.0, integral=True)
    assert tune.discrete(g.Kp, g.Kd, DT, Ki=g.Ki)["stable"] == [False]


# ---------------------------------------------------------------- 2. one joint, closed form


def _zoh_pid(Kp, Kd, Ki, load_acc, K):
    """Exact recursion of the 1-joint loop: reference 0, plant q'' = u + load, ZOH,
    u_k = Kp e_k + Kd ed_k + Ki z_k, z_{k+1} = z_k + dt e_k, e = -q."""
    q = qd = z = 0.0
    out = np.zeros(K + 1)
    for k in range(K):
        e, ed = -q, -qd
        a = Kp * e + Kd * ed + Ki * z + load_acc
        z += DT * e
        q, qd = q + DT * qd + 0.5 * DT * DT * a, qd + DT * a
        out[k + 1] = -q
    return out


@pytest.mark.parametrize("law", ["computed_torque", "joint_qp", "pd_gravity"])
def test_integral_removes_a_constant_load_at_the_third_poles_rate(law):
    robot = one_joint()
    m = 2.0  # the joint's inertia
    d = 3.0  # N m, unknown to the controller
    g = tune.gains(1, wn=20.0, zeta=1.0, integral=True)
    Kp, Kd, Ki = g.Kp[0], g.Kd[0], g.Ki[0]
    if law == "computed_torque":
        ctrl = ComputedTorque(robot, Kp, Kd, Ki=Ki, dt=DT)
    elif law == "joint_qp":
        ctrl = JointQP(robot, Kp, Kd, DT, Ki=Ki, eps_abs=1e-9, eps_rel=1e-9)
    else:
        ctrl = PDGravity(robot, m * Kp, m * Kd, Ki=m * Ki, dt=DT)
    T = 1.5
    res = simulate(robot, ctrl, still(1, np.zeros(1), T), DT, disturbance=np.array([d]))
    K = round(T / DT)
    exact = _zoh_pid(Kp, Kd, Ki, d / m, K)
    tol = 1e-7 if law == "joint_qp" else 1e-9  # OSQP's tolerance on qdd
    np.testing.assert_allclose(res.error[:, 0], exact, atol=tol)
    # PD alone would stand at -d / (m Kp); the integral's tail decays with the slowest
    # pole: p = 10 rad/s in continuous time; the sampled loop's (tune.discrete, the
    # integral one period behind, ZOH) is -10.28 rad/s at dt = 1 ms
    e = np.abs(res.error[:, 0])
    assert e[-1] < 1e-3 * d / (m * Kp)
    i1, i2 = round(0.8 / DT), round(1.2 / DT)
    rate = math.log(e[i2] / e[i1]) / 0.4
    rho = tune.discrete(Kp, Kd, DT, Ki=Ki)["spectral_radius"][0]
    assert rate == pytest.approx(math.log(rho) / DT, rel=5e-3)
    assert rate == pytest.approx(-g.integral_pole[0], rel=0.05)
    # the integral holds the load: Ki z = -(load acceleration) at the end
    assert ctrl.integral[0] * Ki == pytest.approx(-d / m, rel=1e-3)
    ctrl.reset()
    assert np.all(ctrl.integral == 0.0) and np.all(ctrl.integral_active)
    # simulate resets the controller: the same run again gives the same errors
    again = simulate(robot, ctrl, still(1, np.zeros(1), T), DT, disturbance=np.array([d]))
    np.testing.assert_allclose(again.error, res.error, rtol=0, atol=tol)  # OSQP's warm start


def test_pd_without_integral_keeps_the_load_error():
    robot = one_joint()
    res = simulate(
        robot,
        ComputedTorque(robot, 400.0, 40.0),
        still(1, np.zeros(1), 1.5),
        DT,
        disturbance=np.array([3.0]),
    )
    assert res.error[-1, 0] == pytest.approx(-3.0 / (2.0 * 400.0), rel=1e-6)


@pytest.mark.parametrize("law", ["computed_torque", "joint_qp", "joint_qp_fallback", "pd_gravity"])
def test_saturated_integral_does_not_grow(law):
    # a 1 rad step with 20 N m of torque: saturated for a long while; the integral may
    # not grow in the saturated direction (e > 0 and tau at +limit: z must not increase)
    robot = one_joint(tau_max=20.0)
    Kp, Kd, Ki = 800.0, 50.0, 4000.0
    if law == "computed_torque":
        ctrl = ComputedTorque(robot, Kp, Kd, Ki=Ki, dt=DT, saturate=True)
    elif law == "joint_qp":
        ctrl = JointQP(robot, Kp, Kd, DT, Ki=Ki)
    elif law == "joint_qp_fallback":  # one ADMM iteration: OSQP never solves, the
        # saturated computed-torque fallback runs every period, anti-windup with it
        ctrl = JointQP(robot, Kp, Kd, DT, Ki=Ki, max_iter=1)
    else:
        ctrl = PDGravity(robot, 2 * Kp, 2 * Kd, Ki=2 * Ki, dt=DT, saturate=True)
    rec = _Recorder(ctrl)
    res = simulate(robot, rec, still(1, np.ones(1), 3.0), DT, q0=np.zeros(1))
    tau, z = np.array(rec.tau)[:, 0], np.array(rec.z)[:, 0]
    # OSQP meets a bound to its tolerance (here ~6e-6 N m inside): within 1e-4 N m
    # counts as at the limit (the controller's own test: 1e-5 + 1e-5 |bound| = 2.1e-4)
    sat = np.abs(tau) >= 20.0 - (1e-4 if law == "joint_qp" else 1e-12)
    if law == "joint_qp_fallback":
        assert res.fallback[:50].all()  # the saturated start runs on the fallback
    assert sat[:50].all()  # saturated from the start
    dz = np.diff(z)
    assert np.all(np.sign(tau[:-1][sat[:-1]]) * dz[sat[:-1]] <= 0.0)
    assert np.all(dz[:50] == 0.0)
    # it settles, and overshoots (torque-limited braking) no more than PD does: without
    # anti-windup the integral of ~0.3 s at e ~ 1 rad would add ~1.2 rad s * Ki
    assert abs(res.error[-1, 0]) < 1e-6
    pd = {
        "computed_torque": lambda: ComputedTorque(robot, Kp, Kd, saturate=True),
        "joint_qp": lambda: JointQP(robot, Kp, Kd, DT),
        "joint_qp_fallback": lambda: JointQP(robot, Kp, Kd, DT, max_iter=1),
        "pd_gravity": lambda: PDGravity(robot, 2 * Kp, 2 * Kd, saturate=True),
    }[law]()
    ref = simulate(robot, pd, still(1, np.ones(1), 3.0), DT, q0=np.zeros(1))
    assert np.max(-res.error[:, 0]) < 1.05 * np.max(-ref.error[:, 0])


class _Recorder(Controller):
    """Wraps a controller: its command and its integral state before each period."""

    def __init__(self, inner: Controller) -> None:
        self.inner = inner
        self.robot, self.n, self.dt = inner.robot, inner.n, getattr(inner, "dt", None)
        self.tau, self.z, self.q = [], [], []
        self.fallbacks, self.last_dyn_ns, self.last_qp_ns = 0, 0, 0

    def reset(self) -> None:
        self.inner.reset()

    def compute(self, q, qd, q_ref, qd_ref, qdd_ref):
        self.z.append(self.inner.integral.copy())
        self.q.append(q.copy())
        tau = self.inner.compute(q, qd, q_ref, qd_ref, qdd_ref)
        self.fallbacks = self.inner.fallbacks
        self.tau.append(tau.copy())
        return tau


def test_integral_arguments_are_checked():
    robot = one_joint()
    with pytest.raises(ValueError, match="dt"):
        ComputedTorque(robot, 400.0, 40.0, Ki=100.0)
    with pytest.raises(ValueError, match="Ki"):
        JointQP(robot, 400.0, 40.0, DT, Ki=-1.0)
    with pytest.raises(ValueError, match="Ki_task"):
        TaskQP(testing.puma(), 400.0, 40.0, DT, Ki_task=[1.0, 2.0])
    c = ComputedTorque(robot, 400.0, 40.0)
    assert c.integral.size == 0 and not c.has_integral


# ---------------------------------------------------------------- 2. property suite, planar 2R

LAWS = ("pd_gravity", "pd_gravity_inertia", "computed_torque", "joint_qp")


@settings(max_examples=EXAMPLES, deadline=None)
@given(
    law=st.sampled_from(LAWS),
    wn=st.floats(10.0, 40.0),
    zeta=st.floats(0.7, 1.5),
    ratio=st.floats(0.3, 1.0),
    payload=st.floats(0.0, 1.5),
    margin=st.floats(1.3, 3.0),
    q_star=st.tuples(st.floats(-1.2, 1.2), st.floats(-1.2, 1.2)),
    kick=st.floats(-0.6, 0.6),
)
def test_property_limits_windup_and_steady_state(
    law, wn, zeta, ratio, payload, margin, q_star, kick
):
    model = models.planar2r()
    plant = tune.with_payload(model, payload)
    q_star = np.array(q_star)
    # torque limits: `margin` times what the loaded plant needs to hold still anywhere
    # between the start, `kick` rad away, and q_star (plus 1 N m): the load is within
    # them, and the limits bind on the way
    path = q_star + np.linspace(1.0, 0.0, 41)[:, None] * kick
    need = np.abs(trajdyn.gravload(plant, path)).max(axis=0)
    tau_max = margin * need + 1.0
    g = tune.gains(2, wn=wn, zeta=zeta, integral=True, integral_pole=ratio * wn, report=False)
    Mref = np.diag(trajdyn.inertia(model, q_star))
    if law == "pd_gravity":
        ctrl = PDGravity(
            model, Mref * g.Kp, Mref * g.Kd, Ki=Mref * g.Ki, dt=DT, tau_max=tau_max, saturate=True
        )
    elif law == "pd_gravity_inertia":
        ctrl = PDGravity(
            model, g.Kp, g.Kd, Ki=g.Ki, dt=DT, tau_max=tau_max, saturate=True, inertia="reference"
        )
    elif law == "computed_torque":
        ctrl = ComputedTorque(model, g.Kp, g.Kd, Ki=g.Ki, dt=DT, tau_max=tau_max, saturate=True)
    else:
        ctrl = JointQP(model, g.Kp, g.Kd, DT, Ki=g.Ki, tau_max=tau_max)
    # long enough for a saturated start (high gains swing the arm against its limits for
    # up to ~2 s) and then the slowest pole to take 0.6 rad below 1e-5
    slow = min(ratio * wn, zeta * wn) if law != "pd_gravity" else 1.5
    T = min(12.0, 5.0 + 14.0 / slow)
    rec = _Recorder(ctrl)
    res = simulate(plant, rec, still(2, q_star, T), DT, q0=q_star + kick, tau_max=tau_max)
    assert not res.stats["diverged"]
    tau, z, qs = np.array(rec.tau), np.array(rec.z), np.array(rec.q)
    # torque inside the limits in every period
    assert np.all(np.abs(tau) <= tau_max * (1 + 1e-12))
    # the integral never grows in a saturated direction: with s_i = sign of a torque at
    # its limit, the increment's torque effect s_i (A Ki dz)_i <= 0, A = I for PD + gravity,
    # M(q_ref) = M(q_star) for its inertia-scaled form and M(q) for the computed-torque
    # laws (trajdyn.inertia, the oracle)
    dz = np.diff(z, axis=0)
    tol = 1e-5 if law == "joint_qp" else 1e-12  # the controller's: >= 1e-5 + 1e-5 |bound|
    for k in range(len(dz)):
        s = np.where(np.abs(tau[k]) >= tau_max - tol, np.sign(tau[k]), 0.0)
        if not s.any():
            continue
        A = {"pd_gravity": np.eye(2), "pd_gravity_inertia": trajdyn.inertia(model, q_star)}.get(
            law, trajdyn.inertia(model, qs[k])
        )
        assert np.all(s * (A @ (ctrl.Ki * dz[k])) <= 1e-12), (k, s, dz[k])
    # the load is within the limits: the error goes to zero
    if law != "pd_gravity":
        assert np.abs(res.error[-1]).max() < 1e-4
    else:  # PD + gravity with diagonal gains at q_star: slower, coupled; still no offset
        assert np.abs(res.error[-1]).max() < 1e-3


def test_task_qp_integral_removes_the_tool_error_and_stops_at_a_limit():
    model = models.planar2r()
    plant = tune.with_payload(model, 1.0)
    q_star = np.array([0.7, -0.4])
    p_star = trajdyn.fkine(model, q_star)[:3, 3]
    need = np.abs(trajdyn.gravload(plant, q_star + np.linspace(0, 0.4, 21)[:, None])).max(0)
    tau_max = 1.5 * need + 1.0
    g = tune.gains(6, wn=20.0, zeta=1.0, integral=True, report=False)
    w = [1.0, 1.0, 0.0, 0.0, 0.0, 0.0]  # the plane's x, y

    def run(ki):
        c = TaskQP(
            model,
            400.0,
            40.0,
            DT,
            Kp_task=g.Kp,
            Kd_task=g.Kd,
            Ki_task=ki,
            task_weight=w,
            tau_max=tau_max,
        )
        rec = _Recorder(c)
        res = simulate(plant, rec, still(2, q_star, 3.0), DT, q0=q_star + 0.4, tau_max=tau_max)
        p_end = trajdyn.fkine(plant, res.q[-1])[:3, 3]
        return c, rec, np.linalg.norm((p_end - p_star)[:2])

    c, rec, err = run(g.Ki)
    _, _, err_pd = run(None)
    assert err < 1e-5 < 1e-3 < err_pd
    tau, z = np.array(rec.tau), np.array(rec.z)
    at_limit = np.any(np.abs(tau) >= tau_max - 1e-5, axis=1)[:-1]
    assert at_limit[:5].all()  # the 0.4 rad start saturates
    # TaskQP's rule: nothing integrates while any row is at its bound
    assert np.all(np.diff(z, axis=0)[at_limit] == 0.0)
    assert c.integral.shape == (8,)


def test_cli_tune_runs_pd_and_pid_and_says_which_won(tmp_path):
    import json
    import subprocess
    import sys

    args = [
        sys.executable, "-m", "trajdyn.cli", "tune", "--robot", "planar2r", "--scales", "1",
        "--payload", "1", "--mass", "0", "--friction", "0", "--hold", "1", "--no-plot", "-q",
    ]  # fmt: skip
    res = subprocess.run(
        [*args, "--out", str(tmp_path)], capture_output=True, text=True, timeout=300, check=False
    )
    assert res.returncode == 0, res.stderr
    doc = json.loads((tmp_path / "gains.json").read_text())
    assert doc["integral_choice"] == "auto" and len(doc["runs"]) == 2 * 2
    assert {r["integral"] for r in doc["runs"]} == {True, False}
    pd = max(r["end_error"] for r in doc["runs"] if r["variant"] != "nominal" and not r["integral"])
    pid = max(r["end_error"] for r in doc["runs"] if r["variant"] != "nominal" and r["integral"])
    # the unknown payload's standing error: PD keeps it (~g m l / Kp), PID removes it
    assert pid < 1e-4 < 1e-3 < pd
    assert doc["integral"] is True and doc["Ki"] == pytest.approx([4000.0, 4000.0])
    assert "integral action: on (PID won" in res.stdout
    res = subprocess.run(
        [*args, "--no-integral", "--out", str(tmp_path / "pd")],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert res.returncode == 0 and "integral action: off (--no-integral)" in res.stdout
    doc = json.loads((tmp_path / "pd" / "gains.json").read_text())
    assert doc["Ki"] is None and not any(r["integral"] for r in doc["runs"])


# ------------------------------------------- PD + gravity scaled by the inertia at the reference


def _zoh_pid_from(Kp, Kd, Ki, e0, K):
    """Exact ZOH recursion of ``e'' = -(Kp e + Kd e' + Ki z)`` from ``e(0) = e0`` at rest,
    ``z(0) = 0`` (the integral one period behind, as the controllers update it), (K + 1,)."""
    e, ed, z = float(e0), 0.0, 0.0
    out = np.zeros(K + 1)
    out[0] = e
    for k in range(K):
        a = -(Kp * e + Kd * ed + Ki * z)
        z += DT * e
        e, ed = e + DT * ed + 0.5 * DT * DT * a, ed + DT * a
        out[k + 1] = e
    return out


def test_inertia_scaled_pd_gravity_has_the_placed_poles_on_a_coupled_arm():
    # the Panda held at trajdyn plan's start, a 1e-4 rad offset on every joint, exact
    # model: linearised, M(q*) e''' + M(q*) (Kd e'' + Kp e' + Ki e) = 0, i.e. each joint
    # follows the one-joint ZOH recursion (the oracle) up to the O(e) change of M(q) and
    # the O(qd^2) Coriolis terms; diag M(q*) gains couple the joints and miss it
    from benchmarks.control import _tour

    robot = models.panda()
    q_star = _tour(robot)[0]
    delta = 1e-4 * np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0])
    g = tune.gains(7, wn=20.0, zeta=1.0, integral=True, report=False)
    T, K = 0.6, 600
    ref = still(7, q_star, T)
    exact = np.stack([_zoh_pid_from(g.Kp[j], g.Kd[j], g.Ki[j], -delta[j], K) for j in range(7)], 1)
    ctrl = PDGravity(robot, g.Kp, g.Kd, Ki=g.Ki, dt=DT, inertia="reference")
    res = simulate(robot, ctrl, ref, DT, q0=q_star + delta)
    assert np.abs(res.error - exact).max() < 2e-3 * np.abs(delta).max()
    Md = np.diag(trajdyn.inertia(robot, q_star))
    diag = PDGravity(robot, Md * g.Kp, Md * g.Kd, Ki=Md * g.Ki, dt=DT)
    off = simulate(robot, diag, ref, DT, q0=q_star + delta)
    assert np.abs(off.error - exact).max() > 0.2 * np.abs(delta).max()
    with pytest.raises(ValueError, match="inertia"):
        PDGravity(robot, g.Kp, g.Kd, inertia="measured")


def test_inertia_scaled_saturation_keeps_the_feedback_direction():
    # tau = G + alpha M(q_ref) v with the largest alpha in [0, 1] inside the limits
    # (oracle: trajdyn.inertia and trajdyn.gravload), not each row clipped
    robot = models.panda()
    rng = np.random.default_rng(3)
    tau_max = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
    ctrl = PDGravity(robot, 400.0, 40.0, tau_max=tau_max, saturate=True, inertia="reference")
    free = PDGravity(robot, 400.0, 40.0, tau_max=tau_max, inertia="reference")
    hit = 0
    for _ in range(20):
        mid, half = robot.qlim.mean(axis=1), 0.4 * np.ptp(robot.qlim, axis=1)
        q_ref = mid + rng.uniform(-1.0, 1.0, 7) * half
        q = q_ref + rng.uniform(-0.5, 0.5, 7)
        qd, qd_ref = rng.uniform(-1, 1, 7), rng.uniform(-1, 1, 7)
        v = 400.0 * (q_ref - q) + 40.0 * (qd_ref - qd)
        base = trajdyn.gravload(robot, q)
        fb = trajdyn.inertia(robot, q_ref) @ v
        tau = ctrl(q, qd, q_ref, qd_ref, np.zeros(7))
        np.testing.assert_allclose(free(q, qd, q_ref, qd_ref, np.zeros(7)), base + fb, atol=1e-9)
        assert np.all(np.abs(tau) <= tau_max * (1 + 1e-12))
        alpha = min(1.0, *((np.sign(f) * t - b) / f for f, t, b in zip(fb, tau_max, base)))
        np.testing.assert_allclose(tau, base + alpha * fb, atol=1e-9)
        hit += alpha < 1
    assert hit > 10  # the draws saturate


@functools.lru_cache(maxsize=1)
def _panda_case():
    """The benchmark's payload case reference (``benchmarks.control.payload_case``)."""
    import planners
    from benchmarks.control import _tour

    robot = models.panda()
    tau = np.asarray(robot.tau_max, dtype=float)
    lim = planners.Limits(velocity=robot.qd_max, acceleration=np.full(7, 40.0), torque=0.7 * tau)
    return robot, tau, planners.time_optimal(robot, _tour(robot), lim)


def test_pd_gravity_pid_meets_the_held_payload_goals():
    """The Panda's payload case for PD + gravity (``python -m benchmarks.control
    --payload-case``): PID 1 s after the end < 1e-4 rad on the exact model, < 5e-3 rad
    with an unknown 2 kg at the tool, inside the torque limits; with diag M(q0) torque
    gains the same law ends 2.4e-4 / 2.6e-3 rad off (its slowest pole at -6.6 / -2.3
    rad/s), and 6.2e-3 rad at 1.5 s."""
    from benchmarks import control

    run = control.payload_case(laws=("PDGravity",))["runs"]
    pid, pd = run["PDGravity PID payload 2 kg"], run["PDGravity PD payload 2 kg"]
    assert pid["end_error"] < 5e-3 < pd["end_error"]  # PID 1.5e-4, PD 6.5e-2
    assert pid["max_error_motion"] <= pd["max_error_motion"]  # 0.28 vs 0.38 rad
    assert run["PDGravity PID exact"]["end_error"] < 1e-4  # 8e-6
    assert run["PDGravity PD exact"]["end_error"] < 1e-4  # 5e-9
    for r in run.values():
        assert r["max_torque_utilisation"] <= 1 + 1e-12 and not r["diverged"]


@settings(max_examples=max(2, EXAMPLES // 2), deadline=None)
@given(mass=st.floats(0.0, 2.0), hold=st.floats(1.0, 1.5))
def test_property_pd_gravity_pid_end_error_with_any_payload(mass, hold):
    # any unknown payload up to 2 kg at the tool, any hold from 1 s: the PID's end error
    # stays under the goal (5e-3 rad), the torque inside the limits
    robot, tau, traj = _panda_case()
    g = tune.gains(7, wn=20.0, zeta=1.0, integral=True, report=False)
    ctrl = PDGravity(
        robot, g.Kp, g.Kd, Ki=g.Ki, dt=DT, tau_max=tau, saturate=True, inertia="reference"
    )
    plant = tune.with_payload(robot, mass)
    res = simulate(plant, ctrl, traj, DT, t_final=traj.duration + hold, tau_max=tau)
    assert not res.stats["diverged"] and res.stats["max_torque_utilisation"] <= 1 + 1e-12
    assert np.abs(res.error[-1]).max() < 5e-3


def test_default_tune_pick_on_the_dry_friction_plant_is_held_by_its_friction():
    """Why ``trajdyn tune``'s default pick (JointQP, PID wn = 40, p = 20, damping-aware)
    ends 5.1e-4 rad off after its 0.2 s hold: on the friction x1.5 plant every joint is
    stuck from the end of the motion on, the net torque inside the plant's stick band
    (oracle: ``trajdyn.gravload`` and the plant's 1.5 x Tc), while the integral unwinds
    the extra Coulomb torque it learned in the last motion's direction; the error then
    goes (1.5e-7 rad 2 s after the end). The placement with the damping does not cause it:
    the plain double-integrator gains end 5.8e-4 rad off the same way."""
    from trajdyn.chain import chain
    from trajdyn.cli import build_parser
    from trajdyn.cli.plan import make_plan

    args = build_parser().parse_args(["tune"])
    args.robot = args.robot_spec = "puma560"
    plan = make_plan(args, None)
    robot, traj = plan["robot"], plan["traj"]
    tau = np.asarray(plan["limits"]["torque"], dtype=float)
    plant = tune.scaled(robot, friction=1.5)
    q0 = traj.sample(0.0).q
    k_end = round(traj.duration / DT)
    hold = round(0.2 / DT)
    for damping in (tune.joint_damping(robot, q0), None):
        g = tune.gains(6, wn=40.0, zeta=1.0, integral=True, integral_pole=20.0, report=False,
                       damping=damping)  # fmt: skip
        ctrl = JointQP(robot, g.Kp, g.Kd, DT, Ki=g.Ki, tau_max=tau)
        res = simulate(plant, ctrl, traj, DT, t_final=traj.duration + 2.0, tau_max=tau)
        held = slice(k_end, k_end + hold + 1)
        assert np.all(res.qd[held] == 0.0)  # stuck: the error frozen over the hold
        assert np.all(res.error[held] == res.error[k_end])
        assert 1.5e-4 < np.abs(res.error[k_end + hold]).max() < 1e-3  # 5.1e-4, 5.8e-4
        Tc = 1.5 * np.asarray(chain(robot).Tc, dtype=float)  # (n, 2): + and - bounds
        net = res.tau_applied[held] - trajdyn.gravload(plant, res.q[held])
        assert np.all((net <= Tc[:, 0]) & (net >= Tc[:, 1]))
        assert np.abs(res.error[-1]).max() < 1e-6  # the integral breaks it free
