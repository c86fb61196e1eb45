"""Controllers: interface, PD + gravity, computed torque, closed-loop simulation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import trajdyn
from controllers import ComputedTorque, PDGravity, SimResult, simulate, testing
from controllers.laws.compiled import Evaluator, task_fn
from controllers.plants.robot import rk4_fn

Q0 = np.zeros(6)
Q1 = np.array([0.8, 0.5, -0.6, 0.5, 0.6, 0.7])


@pytest.fixture(scope="module")
def traj(puma):
    return testing.quintic(puma, Q0, Q1, 0.8)


def test_model_evaluator_matches_trajdyn(puma):
    rng = np.random.default_rng(1)
    q, qd = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)
    ev = Evaluator(task_fn(puma))
    ev.inputs[0][:], ev.inputs[1][:] = q, qd
    ev.inputs[2][:], ev.inputs[3][:], ev.inputs[4][:] = q, qd, np.zeros(6)
    M, h, p, R, J, jdqd, pr, Rr, vr, ar = ev()
    np.testing.assert_allclose(pr, p, atol=1e-12)
    np.testing.assert_allclose(Rr, R, atol=1e-12)
    np.testing.assert_allclose(vr, J @ qd, atol=1e-12)
    np.testing.assert_allclose(ar, jdqd, atol=1e-12)
    np.testing.assert_allclose(M, trajdyn.inertia(puma, q), atol=1e-12)
    np.testing.assert_allclose(h, trajdyn.rne(puma, q, qd, np.zeros(6)), atol=1e-12)
    T = trajdyn.fkine(puma, q)
    np.testing.assert_allclose(p, T[:3, 3], atol=1e-12)
    np.testing.assert_allclose(R, T[:3, :3], atol=1e-12)
    np.testing.assert_allclose(J, trajdyn.jacobian(puma, q), atol=1e-12)
    np.testing.assert_allclose(jdqd, trajdyn.jacobian_dot(puma, q, qd), atol=1e-12)
    step = Evaluator(rk4_fn(puma, 1e-3))
    step.inputs[0][:], step.inputs[1][:], step.inputs[2][:] = q, qd, np.zeros(6)
    qa, va = (x.copy() for x in step())
    _, qs, qds = trajdyn.fdyn(puma, 1e-3, q, qd, t_eval=[1e-3])
    np.testing.assert_allclose(qa, qs[-1], atol=1e-10)
    np.testing.assert_allclose(va, qds[-1], atol=1e-8)


def test_computed_torque_matches_inverse_dynamics(puma):
    q = np.array([0.1, 0.2, -0.3, 0.4, 0.5, 0.6])
    qd = np.array([0.3, -0.2, 0.1, 0.5, -0.4, 0.2])
    qdd = np.array([1.0, -2.0, 0.5, 0.0, 1.0, -1.0])
    ct = ComputedTorque(puma, 100.0, 20.0, friction="measured")
    # on the reference: the command is exactly the inverse dynamics
    np.testing.assert_allclose(ct(q, qd, q, qd, qdd), trajdyn.rne(puma, q, qd, qdd), atol=1e-10)
    pd = PDGravity(puma, 50.0, 5.0)
    np.testing.assert_allclose(pd(q, qd, q, qd, qdd), trajdyn.gravload(puma, q), atol=1e-10)
    e = np.full(6, 0.01)
    np.testing.assert_allclose(
        pd(q, qd, q + e, qd, qdd) - pd(q, qd, q, qd, qdd), 50.0 * e, atol=1e-12
    )


def test_perfect_model_error_is_zoh_only_and_first_order(puma, traj):
    # Same model in the controller and the plant: the error comes from the zero-order
    # hold (the ideal torque changes within a period), O(dt), and from RK4, O(dt^4).
    errs = []
    for dt in (2e-3, 1e-3, 5e-4):
        res = simulate(puma, ComputedTorque(puma, 900.0, 60.0), traj, dt, saturate=False)
        assert not res.stats["diverged"]
        errs.append(res.stats["max_error_all"])
    assert errs[1] < 1e-4
    order = np.log2(errs[0] / errs[1]), np.log2(errs[1] / errs[2])
    assert all(0.7 < p < 1.4 for p in order), (errs, order)


def test_simulate_result_and_stats(puma, traj):
    res = simulate(puma, ComputedTorque(puma, 400.0, 40.0), traj, 2e-3, t_final=0.3)
    assert isinstance(res, SimResult)
    K = round(0.3 / 2e-3)
    assert res.t.shape == (K + 1,) and res.q.shape == (K + 1, 6)
    assert res.tau_cmd.shape == (K, 6) and res.tau_applied.shape == (K, 6)
    s = res.stats
    for key in (
        "rms_error",
        "max_error",
        "peak_torque_utilisation",
        "saturated_periods",
        "fallbacks",
        "ctrl_us_median",
        "ctrl_us_p99",
    ):
        assert key in s
    assert len(s["rms_error"]) == 6 and s["fallbacks"] == 0
    assert 0 < s["ctrl_us_median"] <= s["ctrl_us_p99"]
    np.testing.assert_allclose(res.error, res.q_ref - res.q)


def test_noise_disturbance_and_saturation(puma, traj):
    ct = ComputedTorque(puma, 400.0, 40.0)
    res = simulate(
        puma, ct, traj, 2e-3, t_final=0.3, noise=(1e-4, 1e-3), disturbance=np.full(6, 0.5)
    )
    assert not res.stats["diverged"] and res.stats["max_error_all"] < 0.05
    # a plant with low limits saturates, and the applied torque respects them
    weak = testing.with_limits(puma, tau_max=10.0)
    res = simulate(weak, ct, traj, 2e-3, t_final=0.3)
    assert res.stats["saturated_periods"] > 0
    assert np.all(np.abs(res.tau_applied) <= 10.0 + 1e-12)


def test_mass_mismatch_ct_beats_pd(puma):
    # The plant's links are 20 % heavier than the controllers' model.
    heavy = puma.with_links([dataclasses.replace(x, m=1.2 * x.m) for x in puma.links])
    traj = testing.quintic(puma, Q0, Q1, 0.6, hold=0.1)
    wn, zeta = 30.0, 1.0
    ct = ComputedTorque(puma, wn**2, 2 * zeta * wn)
    # PD gains with the same nominal bandwidth: scaled by the diagonal of M at the start
    m = np.diag(trajdyn.inertia(puma, Q0))
    pd = PDGravity(puma, m * wn**2, m * 2 * zeta * wn)
    rct = simulate(heavy, ct, traj, 1e-3, saturate=False)
    rpd = simulate(heavy, pd, traj, 1e-3, saturate=False)
    for r in (rct, rpd):
        assert not r.stats["diverged"]
        assert r.stats["max_error_all"] < 0.2
        assert np.abs(r.error[-1]).max() < 0.05  # settled near the goal
    ratio = rpd.stats["rms_error_all"] / rct.stats["rms_error_all"]
    assert ratio > 3.0, ratio


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((np.zeros(5), np.zeros(6), Q0, Q0, Q0), "q: expected shape"),
        ((Q0, Q0, Q0, Q0, np.full(6, np.nan)), "qdd_ref"),
        ((Q0, Q0, np.full(6, 10.0), Q0, Q0), "outside its limits"),
    ],
)
def test_bad_call_arguments(puma, args, match):
    with pytest.raises(ValueError, match=match):
        ComputedTorque(puma, 100.0, 20.0)(*args)


@pytest.mark.parametrize(
    ("Kp", "Kd"), [(0.0, 1.0), (-1.0, 1.0), (1.0, 0.0), (np.ones(5), 1.0), (np.nan, 1.0)]
)
def test_bad_gains(puma, Kp, Kd):
    with pytest.raises(ValueError):
        ComputedTorque(puma, Kp, Kd)
    with pytest.raises(ValueError):
        PDGravity(puma, Kp, Kd)


def test_bad_simulate_arguments(puma, traj):
    ct = ComputedTorque(puma, 100.0, 20.0)
    for dt in (0.0, -1e-3, np.nan):
        with pytest.raises(ValueError, match="dt"):
            simulate(puma, ct, traj, dt)
    outside = testing.quintic(puma, Q0, np.array([3.5, 0, 0, 0, 0, 0]), 0.5)
    with pytest.raises(ValueError, match="outside its limits"):
        simulate(puma, ct, outside, 1e-3)
    with pytest.raises(ValueError, match="joints"):
        simulate(trajdyn.models.planar2r(), ct, traj, 1e-3)
    from controllers import JointQP

    with pytest.raises(ValueError, match="period"):
        simulate(puma, JointQP(puma, 100.0, 20.0, 1e-3), traj, 2e-3)
    with pytest.raises(ValueError, match="friction"):
        ComputedTorque(puma, 1.0, 1.0, friction="sometimes")


def test_jit_compiled_law_matches_the_virtual_machine(puma):
    import warnings

    q = np.array([0.1, 0.2, -0.3, 0.4, 0.5, 0.6])
    qd = np.array([0.3, -0.2, 0.1, 0.5, -0.4, 0.2])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # no compiler: VM, still correct
        a = ComputedTorque(puma, 100.0, 20.0, jit=True)
    b = ComputedTorque(puma, 100.0, 20.0)
    args = (q, qd, q + 0.01, qd, np.ones(6))
    np.testing.assert_allclose(a(*args), b(*args), rtol=1e-12, atol=1e-12)


def test_simulate_takes_the_period_and_limits_from_the_controller(traj):
    bare = trajdyn.models.puma560()  # the model has no torque limits
    assert not np.any(np.isfinite(bare.tau_max))
    ct = ComputedTorque(bare, 400.0, 40.0, Ki=50.0, dt=2e-3, tau_max=10.0)
    res = simulate(bare, ct, traj, t_final=0.3)
    # the controller's period: 0.3 s in 2 ms periods
    assert res.t.size == 151 and res.t[1] == pytest.approx(2e-3, rel=1e-12)
    # the controller's limits are the actuators' where the plant has none
    assert res.stats["saturated_periods"] > 0
    assert np.all(np.abs(res.tau_applied) <= 10.0 + 1e-12)
    explicit = simulate(bare, ct, traj, 2e-3, t_final=0.3, tau_max=10.0)
    np.testing.assert_array_equal(res.q, explicit.q)
    # an explicit period other than the controller's is refused, naming dt
    with pytest.raises(ValueError, match=r"dt: the controller was built for a period of 0\.002"):
        simulate(bare, ct, traj, 1e-3, t_final=0.3)
    # an explicit tau_max may differ from the controller's (a margin): stronger actuators
    strong = simulate(bare, ct, traj, t_final=0.3, tau_max=1e9)
    assert strong.stats["saturated_periods"] == 0
