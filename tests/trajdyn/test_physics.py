"""Physics properties of the batched dynamics on random robots.

Independent sources: the textbook's Lagrange formulation (trajdyn.lagrange), the
CasADi expressions evaluated by CasADi itself, finite differences, energy.
"""

import dataclasses

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from random_robots import random_robot, random_states

import trajdyn as td
from trajdyn import _kernel, lagrange, symbolic
from trajdyn.models import puma560
from trajdyn.newton_euler import rne_numpy

seeds = st.integers(0, 2**31 - 1)
few = settings(max_examples=12, deadline=None)


def close(a, b, rel):
    """|a - b| <= rel * max(1, max|b|): a relative tolerance on the array's scale."""
    scale = max(1.0, float(np.max(np.abs(b))))
    assert np.max(np.abs(np.asarray(a) - np.asarray(b))) <= rel * scale


@few
@given(seed=seeds)
def test_inertia_symmetric_positive_definite(seed):
    robot = random_robot(seed)
    q, _, _ = random_states(robot, 20, seed)
    M = td.inertia(robot, q)
    np.testing.assert_array_equal(M, M.transpose(0, 2, 1))
    assert np.all(np.linalg.eigvalsh(M) > 0)


@few
@given(seed=seeds)
def test_mdot_minus_2c_is_skew(seed):
    robot = random_robot(seed, n=int(np.random.default_rng(seed).integers(1, 5)))
    q, qd, _ = random_states(robot, 8, seed)
    eps = 1e-6
    Mdot = (td.inertia(robot, q + eps * qd) - td.inertia(robot, q - eps * qd)) / (2 * eps)
    S = Mdot - 2 * td.coriolis(robot, q, qd)
    close(S + S.transpose(0, 2, 1), np.zeros_like(S), 1e-6 * max(1, np.abs(Mdot).max()))


@pytest.mark.slow
@few
@given(seed=seeds)
def test_rne_inverts_accel(seed):
    robot = random_robot(seed)
    q, qd, tau = random_states(robot, 30, seed)
    qdd = td.accel(robot, q, qd, tau)
    close(td.rne(robot, q, qd, qdd), tau, 1e-9)


@pytest.mark.slow
@few
@given(seed=seeds)
def test_lagrange_form_matches_rne(seed):
    robot = random_robot(seed)
    q, qd, qdd = random_states(robot, 30, seed)
    M, C, G, F = (
        td.inertia(robot, q),
        td.coriolis(robot, q, qd),
        td.gravload(robot, q),
        td.friction(robot, qd),
    )
    tau = np.einsum("nij,nj->ni", M, qdd) + np.einsum("nij,nj->ni", C, qd) + G + F
    close(tau, td.rne(robot, q, qd, qdd), 1e-9)
    close(td.itorque(robot, q, qdd), np.einsum("nij,nj->ni", M, qdd), 1e-12)


@pytest.mark.slow
@few
@given(seed=seeds)
def test_path_torque_is_the_chain_rule_of_rne(seed):
    # along q = p(s): qd = p' sd, qdd = p' sdd + p'' sd^2, so
    # rne(q, qd, qdd) = a sdd + b sd^2 + G + friction(qd) with a = M p', b = M p'' + C(p') p'
    robot = random_robot(seed)
    rng = np.random.default_rng(seed)
    q, qs, qss = random_states(robot, 40, seed)
    sd, sdd = rng.uniform(0.1, 2.0, (40, 1)), rng.uniform(-3.0, 3.0, (40, 1))
    a, b, G = td.path_torque(robot, q, qs, qss)
    tau = td.rne(robot, q, qs * sd, qs * sdd + qss * sd**2)
    close(a * sdd + b * sd**2 + G + td.friction(robot, qs * sd), tau, 1e-9)
    M, C = td.inertia(robot, q), td.coriolis(robot, q, qs)
    close(a, np.einsum("nij,nj->ni", M, qs), 1e-9)
    close(b, np.einsum("nij,nj->ni", M, qss) + np.einsum("nij,nj->ni", C, qs), 1e-9)
    one = td.path_torque(robot, q[0], qs[0], qss[0])  # a single state: (n,) each
    for x, y in zip(one, (a, b, G), strict=True):
        close(x, y[0], 1e-12)


@settings(max_examples=8, deadline=None)
@given(seed=seeds)
def test_textbook_lagrange_formulation_agrees(seed):
    robot = random_robot(seed, n=int(np.random.default_rng(seed).integers(1, 5)))
    q, qd, _ = random_states(robot, 6, seed)
    M, V, G = lagrange.terms(robot, q, qd)
    close(td.inertia(robot, q), M, 1e-9)
    close(np.einsum("nij,nj->ni", td.coriolis(robot, q, qd), qd), V, 1e-9)
    close(td.gravload(robot, q), G, 1e-9)


def test_textbook_lagrange_on_puma560():
    robot = puma560()
    q, qd, _ = random_states(robot, 5, 3)
    M, V, G = lagrange.terms(robot, q, qd)
    close(td.inertia(robot, q), M, 1e-9)
    close(
        td.rne(robot.without_friction(), q, qd, np.zeros_like(q)) - td.gravload(robot, q), V, 1e-9
    )
    close(td.gravload(robot, q), G, 1e-9)


@pytest.mark.slow
@few
@given(seed=seeds)
def test_batch_equals_single_states(seed):
    robot = random_robot(seed)
    # above SMALL the NumPy kernels run, below CasADi's VM: both must agree with single calls
    N = _kernel.SMALL + 3
    q, qd, qdd = random_states(robot, N, seed)
    funcs = {
        "rne": lambda *a: td.rne(robot, a[0], a[1], a[2]),
        "inertia": lambda *a: td.inertia(robot, a[0]),
        "coriolis": lambda *a: td.coriolis(robot, a[0], a[1]),
        "gravload": lambda *a: td.gravload(robot, a[0]),
        "accel": lambda *a: td.accel(robot, a[0], a[1], a[2]),
        "fkine": lambda *a: td.fkine(robot, a[0]),
        "jacobian": lambda *a: td.jacobian(robot, a[0]),
        "jacobian_dot": lambda *a: td.jacobian_dot(robot, a[0], a[1]),
    }
    for name, f in funcs.items():
        batch = f(q, qd, qdd)
        small = f(q[:5], qd[:5], qdd[:5])
        # a single accel solves M qdd = tau - h symbolically (CasADi), a batch with LAPACK
        tol = 1e-9 if name == "accel" else 1e-12
        for k in (0, 4, N - 1):
            single = f(q[k], qd[k], qdd[k])
            assert single.shape == batch.shape[1:], name
            close(batch[k], single, tol)
            if k < 5:
                close(small[k], single, tol)


@few
@given(seed=seeds)
def test_symbolic_functions_equal_numeric(seed):
    robot = random_robot(seed, n=int(np.random.default_rng(seed).integers(1, 5)))
    q, qd, qdd = random_states(robot, _kernel.SMALL + 1, seed)
    g = np.array(robot.gravity)
    tau = np.array(
        symbolic.rne(robot).map(q.shape[0])(q.T, qd.T, qdd.T, np.tile(g[:, None], q.shape[0]))
    ).T
    close(td.rne(robot, q, qd, qdd), tau, 1e-10)
    for k in range(3):
        close(td.inertia(robot, q[k]), np.array(symbolic.inertia(robot)(q[k])), 1e-10)
        close(td.gravload(robot, q[k]), np.array(symbolic.gravload(robot)(q[k], g)).ravel(), 1e-10)
        close(
            td.coriolis(robot, q[k], qd[k]), np.array(symbolic.coriolis(robot)(q[k], qd[k])), 1e-10
        )
        acc = np.array(symbolic.accel(robot)(q[k], qd[k], tau[k], g)).ravel()
        close(acc, qdd[k], 1e-8)


@few
@given(seed=seeds)
def test_one_source_runs_directly_on_numpy(seed):
    robot = random_robot(seed)
    q, qd, qdd = random_states(robot, 50, seed)
    close(rne_numpy(robot, q, qd, qdd), td.rne(robot, q, qd, qdd), 1e-12)


def test_symbolic_rne_is_differentiable_casadi():
    robot = puma560()
    f = symbolic.rne(robot)
    q = ca.SX.sym("q", 6)
    J = ca.Function(
        "J", [q], [ca.jacobian(f(q, ca.DM.zeros(6), ca.DM.zeros(6), ca.DM(robot.gravity)), q)]
    )
    q0 = np.random.default_rng(0).uniform(-1, 1, 6)
    eps = 1e-6
    fd = np.stack(
        [
            (td.gravload(robot, q0 + eps * e) - td.gravload(robot, q0 - eps * e)) / (2 * eps)
            for e in np.eye(6)
        ],
        axis=1,
    )
    np.testing.assert_allclose(np.array(J(q0)), fd, atol=1e-6)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_unforced_frictionless_motion_conserves_energy(seed):
    robot = random_robot(seed, n=3, friction=False)
    rng = np.random.default_rng(seed)
    q0, qd0 = rng.uniform(-1, 1, (2, 3))
    t, q, qd = td.fdyn(robot, 5.0, q0, qd0, t_eval=np.linspace(0, 5, 51), rtol=1e-11, atol=1e-12)
    K, P = td.energy(robot, q, qd)
    E = K + P
    assert abs(t[-1] - 5.0) < 1e-12
    assert np.max(np.abs(E - E[0])) <= 1e-6 * max(abs(E[0]), K.max())


def test_fdyn_constant_torque_matches_accel_at_start():
    robot = puma560().without_friction()
    q0 = np.deg2rad([-60, 90, 30, 0, 0, 0])
    _, q, qd = td.fdyn(robot, 1e-3, q0, np.zeros(6), torque=np.ones(6), t_eval=[0, 1e-3])
    qdd0 = td.accel(robot, q0, np.zeros(6), np.ones(6))
    np.testing.assert_allclose(qd[-1] / 1e-3, qdd0, rtol=1e-2)
    _, q2, _ = td.fdyn(
        robot, 1e-3, q0, np.zeros(6), torque=lambda t, q, qd: np.ones(6), t_eval=[0, 1e-3]
    )
    np.testing.assert_allclose(q2, q, rtol=1e-12)


def test_jacobian_matches_finite_differences():
    robot = random_robot(11, n=6)
    rng = np.random.default_rng(0)
    q, dq = rng.uniform(-1, 1, (2, 6))
    eps = 1e-6
    T1, T0 = td.fkine(robot, q + eps * dq), td.fkine(robot, q - eps * dq)
    J = td.jacobian(robot, q)
    np.testing.assert_allclose((T1[:3, 3] - T0[:3, 3]) / (2 * eps), J[:3] @ dq, atol=1e-8)
    dR = (T1[:3, :3] - T0[:3, :3]) / (2 * eps) @ td.fkine(robot, q)[:3, :3].T  # skew(w)
    np.testing.assert_allclose([dR[2, 1], dR[0, 2], dR[1, 0]], J[3:] @ dq, atol=1e-8)
    Jd = (td.jacobian(robot, q + eps * dq) - td.jacobian(robot, q - eps * dq)) / (2 * eps) @ dq
    np.testing.assert_allclose(td.jacobian_dot(robot, q, dq), Jd, atol=1e-7)


def test_friction_toolbox_convention():
    robot = puma560()
    G = np.array([link.G for link in robot.links])
    B = np.array([link.B for link in robot.links])
    Tc = np.array([link.Tc for link in robot.links])
    qd = np.array([1.0, -1.0, 0.0, 2.0, -0.5, 0.0])
    expected = G**2 * B * qd + np.abs(G) * np.where(qd > 0, Tc[:, 0], np.where(qd < 0, Tc[:, 1], 0))
    np.testing.assert_allclose(td.friction(robot, qd), expected, rtol=1e-14)
    np.testing.assert_array_equal(td.friction(robot.without_friction(), qd), np.zeros(6))
    q = np.zeros(6)
    np.testing.assert_allclose(
        td.rne(robot, q, qd, q) - td.rne(robot.without_friction(), q, qd, q), expected, atol=1e-12
    )


def test_fdyn_stops_when_the_dynamics_are_stiff():
    # Damping 1e4 times the Puma's on every joint: time constants of ~1e-5 s that an
    # explicit method can only crawl through, with or without dry friction (Coulomb
    # friction at qd = 0 sticks: tests/trajdyn/test_stickslip.py).
    for robot in (puma560(), puma560().without_friction()):
        stiff = robot.with_links([dataclasses.replace(x, B=x.B * 1e4 + 1.0) for x in robot.links])
        with pytest.raises(RuntimeError, match=r"stiff for DOP853.*Radau"):
            td.fdyn(stiff, 0.1, np.zeros(6), np.ones(6), torque=np.ones(6), max_evaluations=3000)
