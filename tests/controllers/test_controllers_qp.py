"""QP torque controllers with OSQP: JointQP and TaskQP."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

import trajdyn
from controllers import ComputedTorque, JointQP, TaskQP, simulate, testing

Q0 = np.zeros(6)
Q1 = np.array([0.8, 0.5, -0.6, 0.5, 0.6, 0.7])


@pytest.fixture(scope="module")
def fast(puma):
    # too fast for joint 1's torque limit, then held still
    return testing.quintic(puma, Q0, Q1, 0.35, hold=0.45)


def test_feasible_command_is_computed_torque(puma):
    q, qd = np.full(6, 0.2), np.full(6, 0.1)
    q_ref, qd_ref, qdd_ref = q + 0.01, qd - 0.02, np.full(6, 0.5)
    ct = ComputedTorque(puma, 400.0, 40.0)(q, qd, q_ref, qd_ref, qdd_ref)
    qp = JointQP(puma, 400.0, 40.0, 1e-3)
    tau = qp(q, qd, q_ref, qd_ref, qdd_ref)
    assert qp.last_status == "solved" and qp.fallbacks == 0
    np.testing.assert_allclose(tau, ct, rtol=1e-4, atol=1e-3)
    # the OSQP pattern keeps every entry of M, zeros included
    assert qp._A0.nnz == 6 * 7


def test_closest_feasible_acceleration(puma):
    q, qd = np.full(6, 0.2), np.full(6, 0.5)
    qdd_ref = np.array([60.0, -40.0, 30.0, 0.0, 10.0, 0.0])  # far beyond the limits
    qp = JointQP(puma, 400.0, 40.0, 1e-3, eps_abs=1e-8, eps_rel=1e-8, max_iter=4000)
    tau = qp(q, qd, q, qd, qdd_ref)
    assert qp.last_status == "solved"
    assert np.all(np.abs(tau) <= puma.tau_max + 1e-9)
    # reference: minimise ||M^-1 (tau - h) - qdd_ref|| over the torque box
    M = trajdyn.inertia(puma, q)
    h = ComputedTorque(puma, 400.0, 40.0)(q, qd, q, qd, np.zeros(6))
    Minv = np.linalg.inv(M)
    ref = lsq_linear(Minv, qdd_ref + Minv @ h, bounds=(-puma.tau_max, puma.tau_max), tol=1e-12)
    np.testing.assert_allclose(tau, ref.x, atol=2e-3 * puma.tau_max.max())
    np.testing.assert_allclose(qp.last_qdd, Minv @ (ref.x - h), rtol=1e-3, atol=1e-2)
    # clipping the computed torque instead gives a worse acceleration
    clipped = np.clip(M @ qdd_ref + h, -puma.tau_max, puma.tau_max)
    assert np.linalg.norm(Minv @ (clipped - h) - qdd_ref) > np.linalg.norm(qp.last_qdd - qdd_ref)


def test_too_fast_trajectory_stays_inside_torque_limits(puma, fast):
    ct = simulate(puma, ComputedTorque(puma, 400.0, 40.0), fast, 1e-3, saturate=False)
    assert np.any(np.abs(ct.tau_cmd) > puma.tau_max)  # unconstrained CT would exceed
    res = simulate(puma, JointQP(puma, 400.0, 40.0, 1e-3), fast, 1e-3)
    s = res.stats
    assert s["fallbacks"] == 0 and not s["diverged"]
    # every command inside the limits, so the actuators never had to clip it
    assert np.all(np.abs(res.tau_cmd) <= puma.tau_max * (1 + 1e-12))
    assert s["saturated_periods"] == 0
    assert s["max_torque_utilisation"] > 0.99  # the limit was used
    assert s["max_error_all"] > 0.05  # it could not track while limited ...
    assert np.abs(res.error[-1]).max() < 1e-3  # ... and recovered once the reference slowed


def test_velocity_and_position_limits(puma):
    traj = testing.quintic(puma, Q0, Q1, 0.5, hold=0.3)
    peak = np.abs(traj.sample(np.linspace(0, 0.5, 201)).qd).max(axis=0)
    qd_max = 0.7 * peak
    qp = JointQP(puma, 400.0, 40.0, 1e-3, qd_max=qd_max)
    res = simulate(puma, qp, traj, 1e-3)
    assert not res.stats["diverged"] and res.stats["fallbacks"] == 0
    assert np.all(np.abs(res.qd) <= qd_max * (1 + 1e-3) + 1e-6)
    assert np.abs(res.error[-1]).max() < 5e-3
    # a tighter position limit than the reference's on joint 1: the controller stops there
    qlim = puma.qlim.copy()
    qlim[0, 1] = 0.6
    plant = puma  # the plant's own limits are wider
    qp = JointQP(puma, 400.0, 40.0, 1e-3, qlim=qlim)
    res = simulate(plant, qp, testing.quintic(puma, Q0, Q1 * [0.7, 1, 1, 1, 1, 1], 0.5), 1e-3)
    assert res.q[:, 0].max() <= 0.6 + 1e-6


def test_fallback_never_raises(puma, fast):
    qp = JointQP(puma, 400.0, 40.0, 1e-3, max_iter=1)
    res = simulate(puma, qp, fast, 1e-3, t_final=0.2)
    assert res.stats["fallbacks"] > 0 and not res.stats["diverged"]
    assert "max" in qp.last_status or qp.last_status == "solved"
    assert np.all(np.abs(res.tau_cmd) <= puma.tau_max * (1 + 1e-12))
    # a state far outside the limits with contradictory bounds: still a finite command
    qp = JointQP(puma, 400.0, 40.0, 1e-3, qd_max=0.1)
    tau = qp.compute(Q0, np.full(6, 5.0), Q0, Q0, np.zeros(6))
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= puma.tau_max * (1 + 1e-12))


def test_mass_mismatch_all_stable(puma):
    # the benchmark's case (benchmarks.control.accuracy): links 20 % heavier than the model
    from benchmarks.control import mass_mismatch

    errs = {}
    for name, res in mass_mismatch(puma, Q0, Q1).items():
        assert not res.stats["diverged"], name
        assert np.abs(res.error[-1]).max() < 0.02, name
        errs[name] = res.stats["rms_error_all"]
    assert errs["PDGravity"] / errs["ComputedTorque"] > 3.0, errs
    assert errs["JointQP"] == pytest.approx(errs["ComputedTorque"], rel=0.1)


def test_task_qp_tracks_on_a_7_joint_arm():
    arm = testing.arm7()
    q0 = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    q1 = q0 + np.array([0.4, 0.3, -0.3, 0.3, 0.4, -0.3, 0.5])
    traj = testing.quintic(arm, q0, q1, 0.5, hold=0.1)
    tq = TaskQP(arm, 100.0, 20.0, 1e-3, Kp_task=900.0, Kd_task=60.0)
    res = simulate(arm, tq, traj, 1e-3)
    s = res.stats
    assert s["fallbacks"] == 0 and not s["diverged"] and s["saturated_periods"] == 0
    # tool pose error along the run
    T = trajdyn.fkine(arm, res.q)
    Tr = trajdyn.fkine(arm, res.q_ref)
    assert np.abs(T[:, :3, 3] - Tr[:, :3, 3]).max() < 1e-3
    assert np.abs(T[:, :3, :3] - Tr[:, :3, :3]).max() < 2e-3
    jq = simulate(arm, JointQP(arm, 900.0, 60.0, 1e-3), traj, 1e-3)
    assert jq.stats["max_error_all"] < 1e-3 and jq.stats["fallbacks"] == 0


def test_task_qp_position_only_and_null_space():
    arm = testing.arm7()
    q = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    tq = TaskQP(arm, 100.0, 20.0, 1e-3, task_weight=[1, 1, 1, 0, 0, 0])
    tau = tq(q, np.zeros(7), q, np.zeros(7), np.zeros(7))
    np.testing.assert_allclose(tau, trajdyn.gravload(arm, q), atol=1e-3)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"dt": 0.0},
        {"dt": -1e-3},
        {"tau_max": -1.0},
        {"qd_max": np.zeros(6)},
        {"qlim": np.zeros((5, 2))},
        {"max_iter": 0},
        {"reg": -1.0},
    ],
)
def test_bad_qp_arguments(puma, kwargs):
    args = {"dt": 1e-3, **kwargs}
    dt = args.pop("dt")
    with pytest.raises(ValueError):
        JointQP(puma, 100.0, 20.0, dt, **args)


def test_bad_task_arguments(puma):
    with pytest.raises(ValueError):
        TaskQP(puma, 100.0, 20.0, 1e-3, Kp_task=-1.0)
    with pytest.raises(ValueError):
        TaskQP(puma, 100.0, 20.0, 1e-3, task_weight=np.zeros(6))
    with pytest.raises(ValueError, match="outside"):
        JointQP(puma, 1.0, 1.0, 1e-3)(Q0, Q0, np.full(6, -4.0), Q0, Q0)


def test_task_qp_torque_limits_and_fallback(puma, fast):
    tq = TaskQP(puma, 400.0, 40.0, 1e-3, Kp_task=400.0, Kd_task=40.0)
    res = simulate(puma, tq, fast, 1e-3)
    assert not res.stats["diverged"] and res.stats["fallbacks"] == 0
    assert np.all(np.abs(res.tau_cmd) <= puma.tau_max * (1 + 1e-12))
    assert res.stats["max_torque_utilisation"] > 0.99
    assert np.abs(res.error[-1]).max() < 5e-3
    starved = TaskQP(puma, 400.0, 40.0, 1e-3, max_iter=1)
    res = simulate(puma, starved, fast, 1e-3, t_final=0.1)
    assert res.stats["fallbacks"] > 0 and not res.stats["diverged"]
    assert np.all(np.abs(res.tau_cmd) <= puma.tau_max * (1 + 1e-12))
