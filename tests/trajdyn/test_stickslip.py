"""Stick-slip forward dynamics against independent references.

References written here, sharing nothing with ``trajdyn.stickslip`` but the
rigid-body terms (``trajdyn.inertia``, ``trajdyn.rne``):

- a fixed-step time-stepping scheme (Moreau's velocity-level scheme: implicit
  velocity, the dry friction an impulse inside its box, each step's velocity
  the exact minimiser of a strictly convex function found by coordinate
  descent), first order in the step, run with small steps;
- closed forms for one prismatic joint on a slope (a block with Coulomb and
  viscous friction);
- energy: the mechanical energy lost equals the friction work plus the input
  work, with the friction power ``trajdyn.friction(qd) . qd`` from the output;
- finite differences of the output: stuck joints' holding torque inside the
  static bounds, slipping joints' friction equal to the Coulomb + viscous law.
"""

from __future__ import annotations

import dataclasses
import itertools
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from random_robots import random_robot
from scipy.integrate import simpson, solve_ivp
from scipy.optimize import brentq

import trajdyn as td
from trajdyn import event_driven, stickslip
from trajdyn.models import puma560
from trajdyn.robot import Link, Robot

EXAMPLES = int(os.environ.get("TRAJDYN_PROPERTY_EXAMPLES", "8"))


def moreau(robot: Robot, T: float, q0, qd0, tau, h: float):
    """Time-stepping reference: (M + h B) v+ = M v + h (tau - C v - G) - h f, f in the
    friction box where v+_i = 0, else Tc(sign v+_i); q+ = q + h v+."""
    n = robot.n
    B = np.array([x.G**2 * x.B for x in robot.links])
    hi = np.array([abs(x.G) * x.Tc[0] for x in robot.links])
    lo = np.array([abs(x.G) * x.Tc[1] for x in robot.links])
    bare = robot.without_friction()
    q, v = np.array(q0, float), np.array(qd0, float)
    for _ in range(round(T / h)):
        M = td.inertia(robot, q)
        A = M + h * np.diag(B)
        r = M @ v + h * (tau - td.rne(bare, q, v, np.zeros(n)))
        # minimise v'Av/2 - r'v + h sum(hi max(v, 0) - lo min(v, 0)): exact per coordinate
        w = v.copy()
        for _ in range(200):
            w_old = w.copy()
            for i in range(n):
                c = r[i] - A[i] @ w + A[i, i] * w[i]
                w[i] = (c - h * hi[i]) / A[i, i] if c > h * hi[i] else 0.0
                if c < h * lo[i]:
                    w[i] = (c - h * lo[i]) / A[i, i]
            if np.max(np.abs(w - w_old)) < 1e-15:
                break
        v = w
        q = q + h * v
    return q, v


def test_puma_falls_under_gravity_as_the_reference():
    robot = puma560()
    t, q, _qd = td.fdyn(robot, 0.5, np.zeros(6), np.zeros(6))
    assert t[-1] == pytest.approx(0.5)
    # joints 1, 4, 5, 6: friction holds them (exactly)
    assert np.max(np.abs(q[:, [0, 3, 4, 5]])) <= 1e-6
    assert abs(q[-1, 2]) < 1e-3  # joint 3 slips a little, dragged by joint 2
    # the reference, first order in its step: two steps and their Richardson extrapolation
    q1, _ = moreau(robot, 0.5, np.zeros(6), np.zeros(6), np.zeros(6), 1e-3)
    q2, _ = moreau(robot, 0.5, np.zeros(6), np.zeros(6), np.zeros(6), 5e-4)
    ref = 2 * q2 - q1
    assert abs(q2[1] - q1[1]) < 5e-3  # the reference converges
    assert q[-1, 1] == pytest.approx(ref[1], abs=5e-4)
    assert q[-1, 1] == pytest.approx(-0.6164, abs=5e-4)
    np.testing.assert_array_equal(q2[[0, 3, 4, 5]], 0.0)
    assert abs(ref[2]) < 1e-3


def _friction_work(robot: Robot, t, qd) -> float:
    return float(simpson(np.sum(td.friction(robot, qd) * qd, axis=1), x=t))


def test_puma_energy_lost_equals_friction_work():
    robot = puma560()
    t, q, qd = td.fdyn(robot, 0.5, np.zeros(6), np.zeros(6), t_eval=np.linspace(0, 0.5, 20001))
    K, P = td.energy(robot, q, qd)
    lost = (K[0] + P[0]) - (K[-1] + P[-1])
    work = _friction_work(robot, t, qd)
    assert lost > 1.0
    assert abs(lost - work) <= 1e-4 * lost, (lost, work)


def block(m=2.0, slope=0.3, B=0.0, Tc=(3.0, -3.0)) -> Robot:
    """One prismatic joint along z, gravity g (0, 0, -9.81 sin(slope)): a block on a slope."""
    link = Link(joint="prismatic", m=m, B=B, Tc=Tc, qlim=(-100.0, 100.0))
    return Robot(links=(link,), gravity=(0.0, 0.0, -9.81 * np.sin(slope)))


def test_block_pushed_by_a_ramp_breaks_away_at_the_static_bound():
    m, B, c, k = 2.0, 1.5, 8.0, 20.0  # m g sin(0.3) = 5.8 N < c: held at first
    robot = block(m=m, B=B, Tc=(c, -c))
    g0 = 9.81 * np.sin(0.3)
    t_star = (m * g0 + c) / k  # F = k t overcomes gravity and friction here
    ts = np.linspace(0, 2.0, 41)
    t, q, qd = td.fdyn(robot, 2.0, [0.0], [0.0], torque=lambda t, q, qd: [k * t], t_eval=ts)
    u = np.maximum(t - t_star, 0.0)
    # m v' + B v = k u from rest
    tau_ = m / B
    v = k / B * (u - tau_ * (1 - np.exp(-u / tau_)))
    x = k / B * (u**2 / 2 - tau_ * u + tau_**2 * (1 - np.exp(-u / tau_)))
    np.testing.assert_allclose(qd[:, 0], v, atol=1e-8)
    np.testing.assert_allclose(q[:, 0], x, atol=1e-8)
    assert np.all(q[t <= t_star, 0] == 0.0)


@pytest.mark.parametrize("holds", [True, False])
def test_block_thrown_up_the_slope_stops_then_sticks_or_slides_back(holds):
    m, v0, slope = 1.0, 2.0, 0.3
    g0 = 9.81 * np.sin(slope)
    c = 2.5 * m * g0 if holds else 0.4 * m * g0  # the hold needs m g0 <= c / 2
    robot = block(m=m, slope=slope, Tc=(c, -0.5 * c))  # asymmetric: Tc- = -c / 2
    up = g0 + c / m
    t1 = v0 / up
    ts = np.linspace(0, 1.5, 31)
    t, q, qd = td.fdyn(robot, 1.5, [0.0], [v0], t_eval=ts)
    x1 = v0 * t1 - up * t1**2 / 2
    down = 0.0 if 0.5 * c >= m * g0 else g0 - 0.5 * c / m
    u = np.maximum(t - t1, 0.0)
    x = np.where(t <= t1, v0 * t - up * t**2 / 2, x1 - down * u**2 / 2)
    v = np.where(t <= t1, v0 - up * t, -down * u)
    np.testing.assert_allclose(q[:, 0], x, atol=1e-9)
    np.testing.assert_allclose(qd[:, 0], v, atol=1e-9)
    if holds:
        assert np.all(qd[t > t1, 0] == 0.0)


def test_frictionless_and_viscous_only_paths_match_plain_dop853():
    # no dry friction: fdyn integrates ``accel`` in one smooth phase (no events), bit for bit
    robot = puma560().without_friction()
    q0 = np.deg2rad([10, 20, -30, 40, 10, 5])
    _t, q, _qd = td.fdyn(robot, 0.2, q0, np.zeros(6), t_eval=[0.2])
    def rhs(t, x):
        return np.concatenate([x[6:], td.accel(robot, x[:6], x[6:], np.zeros(6))])

    sol = solve_ivp(rhs, (0, 0.2), np.concatenate([q0, np.zeros(6)]), method="DOP853",
                    t_eval=[0.2], rtol=1e-9, atol=1e-11)
    np.testing.assert_array_equal(q[-1], sol.y[:6, -1])


def _fd_check(robot: Robot, tau: np.ndarray, T: float, q0, qd0, delta=1e-5):
    """Energy balance and the friction law along an fdyn run, from finite differences."""
    n = robot.n
    # the powers have kinks where a joint sticks or breaks away: Simpson's rule on each
    # smooth piece, cut at the output points on either side of a change of sign(qd)
    te, _, qde = td.fdyn(robot, T, q0, qd0, torque=tau, rtol=1e-11, atol=1e-13)
    change = np.flatnonzero(np.any(np.sign(qde[1:]) != np.sign(qde[:-1]), axis=1))
    cuts = np.unique(np.concatenate([[0.0, T], te[change], te[change + 1]]))
    grid = np.unique(np.concatenate([np.linspace(0, T, 2001), cuts]))
    t, q, qd = td.fdyn(robot, T, q0, qd0, torque=tau, t_eval=grid, rtol=1e-11, atol=1e-13)
    K, P = td.energy(robot, q, qd)
    lost = (K[0] + P[0]) - (K[-1] + P[-1])
    inp = work = 0.0
    for a, b in itertools.pairwise(cuts):
        piece = (t >= a) & (t <= b)
        inp += float(simpson(qd[piece] @ tau, x=t[piece]))
        work += _friction_work(robot, t[piece], qd[piece])
    scale = max(abs(inp), work, abs(K).max(), 1e-6)
    assert abs(lost + inp - work) <= 1e-5 * scale + 1e-9, (lost, inp, work)
    # the friction torque at a few instants, from rne with finite-difference accelerations
    hi = np.array([abs(x.G) * x.Tc[0] for x in robot.links])
    lo = np.array([abs(x.G) * x.Tc[1] for x in robot.links])
    Bv = np.array([x.G**2 * x.B for x in robot.links])
    bare = robot.without_friction()
    for tk in np.linspace(0.1 * T, 0.9 * T, 5):
        tt = np.array([tk - delta, tk, tk + delta])
        _, qs, qds = td.fdyn(robot, T, q0, qd0, torque=tau, t_eval=tt, rtol=1e-12, atol=1e-14)
        if np.any(np.diff(np.sign(qds), axis=0) != 0):
            continue  # a stick-slip switch inside the difference stencil
        qdd = (qds[2] - qds[0]) / (2 * delta)
        f = tau - td.rne(bare, qs[1], qds[1], qdd) - Bv * qds[1]  # the dry friction torque
        tol = 1e-4 * (1 + np.abs(tau).max() + hi.max())
        for i in range(n):
            if qds[1, i] == 0.0:  # stuck: held within the static bounds
                assert lo[i] - tol <= f[i] <= hi[i] + tol, (i, f[i], lo[i], hi[i])
            else:  # slipping: the Coulomb law in the direction of motion
                expected = hi[i] if qds[1, i] > 0 else lo[i]
                assert f[i] == pytest.approx(expected, abs=tol), (i, f[i], expected)


def dry_robot(seed: int, n: int, dry: float) -> tuple[Robot, np.ndarray, np.ndarray]:
    """The property suite's robot and initial state: ``random_robot(seed)`` with
    joint-side dry friction up to ``dry`` N m, damping up to 0.5 N m s/rad, and
    each joint at rest or moving at random."""
    base = random_robot(seed, n=n, friction=True)
    rng = np.random.default_rng(seed)
    links = [
        dataclasses.replace(
            x,
            Tc=(dry * rng.uniform(0.2, 1.0) / abs(x.G), -dry * rng.uniform(0.2, 1.0) / abs(x.G)),
            B=rng.uniform(0, 0.5) / x.G**2,
        )
        for x in base.links
    ]
    q0 = rng.uniform(-1, 1, n)
    qd0 = np.where(rng.uniform(size=n) < 0.5, 0.0, rng.uniform(-1, 1, n))
    return base.with_links(links), q0, qd0


def _split(robot: Robot):
    """``(q, qd, tau) -> (M, b)`` with ``M qdd = b - f``, ``f`` the dry friction, from
    ``trajdyn.inertia`` and ``trajdyn.rne``; and the bounds ``hi``, ``lo`` (n,)."""
    bare = robot.without_friction()
    Bv = np.array([x.G**2 * x.B for x in robot.links])
    hi = np.array([abs(x.G) * x.Tc[0] for x in robot.links])
    lo = np.array([abs(x.G) * x.Tc[1] for x in robot.links])

    def terms(q, qd, tau):
        return td.inertia(robot, q), tau - td.rne(bare, q, qd, np.zeros(robot.n)) - Bv * qd

    return terms, hi, lo


@pytest.mark.parametrize("guess", [None, [1.0], [-1.0]])
def test_a_joint_at_rest_sticks_when_its_holding_torque_is_inside_whatever_the_guess(guess):
    # one joint, m qdd = b - f: held (qdd = 0, f = b) for lo <= b <= hi, else released the
    # way the excess pushes it with m qdd = b - hi (or b - lo)
    m, hi, lo = 2.0, 2.0, -1.0
    fr = stickslip.Bounds(hi=np.array([hi]), lo=np.array([lo]), dry=np.array([True]), tol=3e-9)
    g = None if guess is None else np.array(guess)
    for b in (hi - 1e-9, hi, lo + 1e-9, lo, 0.5):
        mode, qdd, f = stickslip.modes(np.array([[m]]), np.array([b]), np.zeros(1), fr, g)
        assert (mode[0], qdd[0], f[0]) == (0.0, 0.0, b), b
    for b, side in ((hi + 1e-7, hi), (lo - 1e-7, lo)):
        mode, qdd, f = stickslip.modes(np.array([[m]]), np.array([b]), np.zeros(1), fr, g)
        assert mode[0] == np.sign(b - side) and f[0] == side
        assert qdd[0] == pytest.approx((b - side) / m, rel=1e-6)


def test_a_joint_released_from_rest_sticks_again_when_its_velocity_returns_to_zero():
    # property-suite case (seed 390, n 2, dry 1.0): joint 2 starts at rest with its holding
    # torque just past Tc+, slips forward for 0.43 ms, comes back to rest and sticks
    robot, q0, qd0 = dry_robot(390, 2, 1.0)
    tau = np.array([-3.75, 0.1875])
    terms, hi, lo = _split(robot)
    assert qd0[0] < 0 and qd0[1] == 0

    def slipping(t, x):  # joint 1 slipping backwards, joint 2 forwards
        M, b = terms(x[:2], x[2:], tau)
        return np.concatenate([x[2:], np.linalg.solve(M, b - [lo[0], hi[1]])])

    ref = solve_ivp(slipping, (0, 2e-3), np.concatenate([q0, qd0]), method="DOP853",
                    rtol=1e-12, atol=1e-14, dense_output=True)
    t_stick = brentq(lambda t: ref.sol(t)[3], 1e-6, 2e-3, xtol=1e-15)
    assert 4e-4 < t_stick < 5e-4
    t, q, qd = td.fdyn(robot, 0.4, q0, qd0, torque=tau, rtol=1e-11, atol=1e-13)
    assert t[-1] == pytest.approx(0.4)
    # the first phase ends where the velocity returns to zero, there as the reference
    assert qd[1, 1] == 0.0 and t[1] == pytest.approx(t_stick, abs=1e-9)
    np.testing.assert_allclose(q[1], ref.sol(t[1])[:2], atol=1e-12)
    # slipping forwards on the way, then held (until its holding torque reaches Tc- at 71 ms)
    ts = np.concatenate([t_stick * np.array([0.25, 0.5, 0.75]), np.linspace(5e-4, 0.06, 60)])
    _, _, qds = td.fdyn(robot, 0.4, q0, qd0, torque=tau, t_eval=ts, rtol=1e-11, atol=1e-13)
    assert np.all(qds[:3, 1] > 0)
    np.testing.assert_allclose(qds[:3], ref.sol(ts[:3])[2:].T, atol=1e-10)
    assert np.all(qds[3:, 1] == 0.0)
    _fd_check(robot, tau, 0.4, q0, qd0)


def test_a_holding_torque_that_passes_its_bound_inside_a_step_breaks_away():
    # property-suite case (seed 391, n 2, dry 1.0): joint 1 is held while joint 2 slows
    # down; its holding torque rises past Tc+ at t = 0.0228 s (a bump above the bound for
    # 55 ms, inside one 71 ms step of the integrator) and the joint breaks away there
    robot, q0, qd0 = dry_robot(391, 2, 1.0)
    tau = np.array([-3.78125, -0.8125])
    terms, hi, _ = _split(robot)
    assert qd0[0] == 0 and qd0[1] > 0

    def hold(x):  # joint 1 stuck, joint 2 slipping forwards: the holding torque of joint 1
        M, b = terms(x[:2], x[2:], tau)
        a = (b[1] - hi[1]) / M[1, 1]
        return a, b[0] - M[0, 1] * a

    def held(t, x):
        return np.array([0.0, x[3], 0.0, hold(x)[0]])

    ref = solve_ivp(held, (0, 0.06), np.concatenate([q0, qd0]), method="DOP853",
                    rtol=1e-12, atol=1e-14, dense_output=True)
    t_break = brentq(lambda t: hold(ref.sol(t))[1] - hi[0], 0.0, 0.04, xtol=1e-15)
    assert 0.02 < t_break < 0.025
    t, _, qd = td.fdyn(robot, 0.4, q0, qd0, torque=tau, rtol=1e-11, atol=1e-13)
    k = np.flatnonzero(qd[:, 0] != 0)[0] - 1  # the last state with joint 1 at rest
    assert t[k] == pytest.approx(t_break, abs=1e-8)
    # held within Tc+ up to the break-away, to the hold's tolerance (1e-9 of the largest
    # bound or 1e-10 of the rigid-body terms: below 1e-8 N m here)
    ts = np.linspace(0, t[k], 201)
    _, qs, qds = td.fdyn(robot, t[k], q0, qd0, torque=tau, t_eval=ts, rtol=1e-11, atol=1e-13)
    assert np.all(qds[:, 0] == 0)
    f = np.array([hold(x)[1] for x in np.hstack([qs, qds])])
    assert f.max() <= hi[0] + 1e-8
    _fd_check(robot, tau, 0.4, q0, qd0)


@settings(max_examples=EXAMPLES, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(1, 3),
    dry=st.floats(0.0, 3.0),
    data=st.data(),
)
def test_random_robots_energy_and_friction_law(seed, n, dry, data):
    robot, q0, qd0 = dry_robot(seed, n, dry)
    tau = np.array(data.draw(st.lists(st.floats(-4.0, 4.0), min_size=n, max_size=n)))
    _fd_check(robot, tau, 0.4, q0, qd0)


def test_puma_holding_torques_within_bounds():
    robot = puma560()
    _fd_check(robot, np.array([10.0, 20.0, -3.0, 0.5, -0.2, 1.0]), 0.3, np.zeros(6), np.zeros(6))


def test_a_torque_exactly_at_the_friction_level_holds_without_crawling():
    # slope 0: nothing but the push and friction along the joint
    robot = block(m=1.0, slope=0.0, Tc=(2.0, -1.0))
    for push in (2.0, -1.0):
        _, q, qd = td.fdyn(robot, 1.0, [0.0], [0.0], torque=[push], max_evaluations=5000)
        assert np.all(q == 0.0) and np.all(qd == 0.0)
    _, q, _ = td.fdyn(robot, 1.0, [0.0], [0.0], torque=[2.5], t_eval=[1.0])
    assert q[-1, 0] == pytest.approx(0.5 * 0.5, rel=1e-9)  # (2.5 - 2) / m t^2 / 2
    # the plant too: a push at the bound, stepped at 1 ms, stays put
    from controllers.plants import RobotPlant

    plant = RobotPlant(robot)
    x, v = np.zeros(1), np.zeros(1)
    for _ in range(100):
        x, v = plant.step(x, v, np.array([2.0]), 1e-3)
    assert x[0] == 0.0 and v[0] == 0.0


def test_fdyn_refuses_to_integrate_an_inconsistent_stick_slip_set(monkeypatch):
    # a block that friction cannot hold on its slope (m g sin = 5.8 N > Tc = 2 N), forced
    # stuck: its holding torque starts past the bound, and no phase may start that way
    robot = block(m=2.0, slope=0.3, Tc=(2.0, -2.0))
    _, q, _ = td.fdyn(robot, 0.1, [0.0], [0.0], t_eval=[0.1])
    assert q[-1, 0] == pytest.approx(-0.5 * (9.81 * np.sin(0.3) - 1.0) * 0.1**2, rel=1e-9)
    monkeypatch.setattr(event_driven, "modes", lambda M, b, qd, fr, guess=None: (
        np.zeros(1), np.zeros(1), b.copy()))
    with pytest.raises(RuntimeError, match="inconsistent at joint 1"):
        td.fdyn(robot, 0.1, [0.0], [0.0])
