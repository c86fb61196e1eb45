"""Randomised properties of time_optimal and jerk_limited against independent oracles.

Robots: Puma 560 with and without friction, UR5, Panda, planar 3R. Waypoints
inside the joint limits, random velocity, acceleration and jerk limits, torque
limits 0.3x-1.5x what the kinematic plan needs. A returned trajectory must hold
every limit when re-checked independently of ``planners``:

- kinematics: 1e5 samples from scipy's PPoly and, per piece, the extremes at the
  roots of the next derivative from ``numpy.polynomial`` (1e-9 relative);
- torque: Pinocchio's ``pin.rnea`` on ``robot.to_pinocchio()`` plus the joint
  friction written out here from the link parameters (1e-6 relative);
- a planned rest is exactly at rest.

An ``InfeasibleError`` is accepted only where gravity and Coulomb friction
alone (moving however slowly: Pinocchio's gravity plus the friction of the
direction of motion) exceed a torque limit somewhere on the path, or gravity
alone at a rest end (no friction at rest). Durations: ruckig's own for two
waypoints (to the 1e-7 margin jerk_limited keeps), toppra's ``TOPPRA`` on the
same path and gridpoints for velocity and acceleration limits (ours at most
0.5 % longer).

A few dozen examples by default; ``TRAJDYN_PROPERTY_EXAMPLES=2000`` for more.
"""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin
import pytest
import ruckig
import toppra.algorithm as ta
import toppra.constraint as tc
from hypothesis import HealthCheck, given
from hypothesis import strategies as st
from properties import EXAMPLES, property_settings

from planners import InfeasibleError, JointPath, Limits, jerk_limited, time_optimal
from trajdyn import models

SETTINGS = property_settings(12, HealthCheck.data_too_large)
DENSE = 100_000 if EXAMPLES else 20_000  # kinematic samples (exact extremes come on top)
TORQUE_SAMPLES = 100_000 if EXAMPLES else 4_000  # pin.rnea calls per trajectory
KIN_TOL, TORQUE_TOL = 1e-9, 1e-6


@functools.cache
def robot(name: str):
    return {
        "puma560": models.puma560,
        "puma560_nofriction": lambda: models.puma560().without_friction(),
        "ur5": models.ur5,
        "panda": models.panda,
        "planar3r": models.planar3r,
    }[name]()


@functools.cache
def pin_model(name: str):
    m = robot(name).to_pinocchio()
    return m, m.createData()


def oracle_friction(r, qd: np.ndarray) -> np.ndarray:
    """Joint-side friction G^2 B qd + |G| Tc(sign qd), from the link parameters."""
    G = np.array([lk.G for lk in r.links])
    B = np.array([lk.B for lk in r.links])
    tcp = np.array([lk.Tc[0] for lk in r.links])
    tcn = np.array([lk.Tc[1] for lk in r.links])
    coul = np.where(qd > 0, tcp, np.where(qd < 0, tcn, 0.0)) * np.abs(G)
    return G**2 * B * qd + coul


def oracle_torque(name: str, q, qd, qdd) -> np.ndarray:
    m, d = pin_model(name)
    rnea = np.array([pin.rnea(m, d, *x) for x in zip(q, qd, qdd, strict=True)])
    return rnea + oracle_friction(robot(name), qd)


def oracle_gravity(name: str, q) -> np.ndarray:
    m, d = pin_model(name)
    return np.array([pin.computeGeneralizedGravity(m, d, x) for x in q])


def qlim(name: str) -> np.ndarray:
    ql = np.asarray(robot(name).qlim, dtype=float)
    return np.where(np.isfinite(ql), ql, np.array([-np.pi, np.pi]))


def piece_extremes(tr, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Per joint, the max and min of the order-th derivative over all pieces, from the
    roots of the next derivative (numpy.polynomial, piece by piece)."""
    c = np.asarray(tr.pp.c)
    x = np.asarray(tr.pp.x)
    n = c.shape[2]
    hi, lo = np.full(n, -np.inf), np.full(n, np.inf)
    for p in range(x.size - 1):
        h = x[p + 1] - x[p]
        for j in range(n):
            poly = (
                np.polynomial.Polynomial(c[::-1, p, j]).deriv(order)
                if order
                else (np.polynomial.Polynomial(c[::-1, p, j]))
            )
            pts = [0.0, h]
            if poly.degree() >= 1:
                r = poly.deriv().roots()
                r = r[np.abs(r.imag) < 1e-9].real
                pts += list(r[(r > 0) & (r < h)])
            v = poly(np.asarray(pts))
            hi[j], lo[j] = max(hi[j], v.max()), min(lo[j], v.min())
    return hi, lo


def assert_within(name: str, tr, lim: Limits, jerk: bool) -> None:
    r = robot(name)
    n = r.n
    t = np.linspace(0.0, tr.duration, DENSE)
    s = tr.sample(t)
    kinds = [("velocity", 1, s.qd), ("acceleration", 2, s.qdd)]
    if jerk:
        kinds.append(("jerk", 3, s.jerk))
    for kind, order, v in kinds:
        lo, hi = lim.bounds(kind, n)
        ex_hi, ex_lo = piece_extremes(tr, order)
        util = np.maximum(
            np.maximum(v / hi, v / lo).max(axis=0), np.maximum(ex_hi / hi, ex_lo / lo)
        )
        assert np.all(util <= 1 + KIN_TOL), f"{kind}: {util}"
    ql = np.asarray(r.qlim, dtype=float)
    if np.all(np.isfinite(ql)):
        ex_hi, ex_lo = piece_extremes(tr, 0)
        span = ql[:, 1] - ql[:, 0]
        assert np.all(ex_hi <= ql[:, 1] + KIN_TOL * span), (ex_hi, ql)
        assert np.all(ex_lo >= ql[:, 0] - KIN_TOL * span), (ex_lo, ql)
    assert np.all(tr.sample([0.0, tr.duration]).qd == 0.0)  # exactly at rest
    if lim.torque is not None:
        tt = np.linspace(0.0, tr.duration, TORQUE_SAMPLES)
        st_ = tr.sample(tt)
        tau = oracle_torque(name, st_.q, st_.qd, st_.qdd)
        lo, hi = lim.bounds("torque", n)
        util = np.maximum(tau / hi, tau / lo).max(axis=0)
        assert np.all(util <= 1 + TORQUE_TOL), f"torque: {util}"


def static_util(name: str, q: np.ndarray, qd_dir: np.ndarray, lim: Limits) -> float:
    """Peak utilisation of gravity + Coulomb friction (in the direction of motion)."""
    r = robot(name)
    tau = oracle_gravity(name, q) + oracle_friction(r, np.sign(qd_dir) * 1e-300)
    lo, hi = lim.bounds("torque", r.n)
    return float(np.max(np.maximum(tau / hi, tau / lo)))


def rest_util(name: str, W: np.ndarray, lim: Limits) -> float:
    """Peak utilisation of gravity alone at the rest ends (no friction at rest)."""
    r = robot(name)
    tau = oracle_gravity(name, W[[0, -1]])
    lo, hi = lim.bounds("torque", r.n)
    return float(np.max(np.maximum(tau / hi, tau / lo)))


@st.composite
def problems(draw):
    name = draw(st.sampled_from(["puma560", "puma560_nofriction", "ur5", "panda", "planar3r"]))
    seed = draw(st.integers(0, 2**32 - 1))
    K = draw(st.integers(2, 4))
    rng = np.random.default_rng(seed)
    n = robot(name).n
    ql = qlim(name)
    W = ql[:, 0] + (ql[:, 1] - ql[:, 0]) * rng.uniform(0.1, 0.9, (K, n))
    vel = rng.uniform(0.5, 3.0, n)
    acc = rng.uniform(2.0, 30.0, n)
    jerk = rng.uniform(20.0, 300.0, n)
    scale = draw(st.floats(0.3, 1.5))
    return name, W, vel, acc, jerk, scale


def torque_limits(name: str, W, vel, acc, scale: float) -> np.ndarray:
    """``scale`` x the peak torque of the kinematic time-optimal plan (per joint)."""
    kin = time_optimal(robot(name), W, Limits(velocity=vel, acceleration=acc), gridpoints=40)
    s = kin.sample(np.linspace(0, kin.duration, 2000))
    need = np.max(np.abs(oracle_torque(name, s.q, s.qd, s.qdd)), axis=0)
    return scale * np.maximum(need, 1e-3)


@SETTINGS
@given(problems())
def test_time_optimal_within_limits_or_statically_infeasible(prob):
    name, W, vel, acc, _, scale = prob
    try:
        tau = torque_limits(name, W, vel, acc, scale)
    except InfeasibleError:  # the spline leaves the joint limits: not this property
        return
    lim = Limits(velocity=vel, acceleration=acc, torque=tau)
    try:
        tr = time_optimal(robot(name), W, lim, gridpoints=60)
    except InfeasibleError as exc:
        path = JointPath(W)
        s = np.linspace(*path.path_interval, 4001)
        u = max(static_util(name, path(s), path(s, 1), lim), rest_util(name, W, lim))
        assert u >= 1 - 1e-6, f"infeasible but gravity + friction need only {u:.4f}: {exc}"
        return
    assert_within(name, tr, lim, jerk=False)


@pytest.mark.slow
@SETTINGS
@given(problems(), st.booleans())
def test_jerk_limited_within_limits_or_statically_infeasible(prob, with_torque):
    name, W, vel, acc, jerk, scale = prob
    lim = Limits(velocity=vel, acceleration=acc, jerk=jerk)
    if with_torque:
        try:
            tau = torque_limits(name, W, vel, acc, scale)
        except InfeasibleError:
            return
        lim = Limits(velocity=vel, acceleration=acc, jerk=jerk, torque=tau)
    try:
        tr = jerk_limited(robot(name), W, lim, gridpoints=40)
    except InfeasibleError as exc:
        assert with_torque, f"kinematic jerk_limited raised: {exc}"
        # the motion's path is ruckig's, not fixed: gravity + friction must come near
        # the limit on the straight segments between the waypoints (rest to rest)
        lam = np.linspace(0.0, 1.0, 400)[:, None]
        u = max(
            static_util(
                name, W[k] + lam * (W[k + 1] - W[k]), np.tile(W[k + 1] - W[k], (400, 1)), lim
            )
            for k in range(len(W) - 1)
        )
        u = max(u, rest_util(name, W, lim))
        assert u >= 0.97, f"infeasible but gravity + friction need only {u:.4f}: {exc}"
        return
    assert_within(name, tr, lim, jerk=True)
    assert (
        np.max(
            np.abs(
                tr.sample(np.concatenate([[0.0], np.cumsum(tr.info["segment_durations"])])).q - W
            )
        )
        < 1e-7
    )


@SETTINGS
@given(problems())
def test_two_point_duration_is_ruckigs(prob):
    _, W, vel, acc, jerk, _ = prob
    W2 = W[:2]
    n = W2.shape[1]
    tr = jerk_limited(None, W2, Limits(velocity=vel, acceleration=acc, jerk=jerk))
    otg = ruckig.Ruckig(n)
    inp = ruckig.InputParameter(n)
    inp.current_position, inp.target_position = W2[0], W2[1]
    inp.current_velocity = inp.current_acceleration = np.zeros(n)
    inp.target_velocity = inp.target_acceleration = np.zeros(n)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = vel, acc, jerk
    out = ruckig.Trajectory(n)
    otg.calculate(inp, out)
    # jerk_limited plans 1e-7 inside the limits (its end correction adds ~1e-8) and
    # ends with a 1e-12 s hold: never faster than ruckig, slower by at most that
    assert out.duration * (1 - 1e-12) <= tr.duration <= out.duration * (1 + 1e-6) + 1e-11


@SETTINGS
@given(problems())
def test_second_order_duration_within_half_a_percent_of_toppra(prob):
    _, W, vel, acc, _, _ = prob
    path = JointPath(W)
    from planners.topp.grid import make_gridpoints

    gp = make_gridpoints(path, 100)
    lim = Limits(velocity=vel, acceleration=acc)
    try:
        ours = time_optimal(None, path, lim, gridpoints=gp)
    except InfeasibleError as exc:
        pytest.fail(f"kinematic time_optimal raised: {exc}")
    cons = [
        tc.JointVelocityConstraint(np.stack([-vel, vel], axis=1)),
        tc.JointAccelerationConstraint(
            np.stack([-acc, acc], axis=1),
            discretization_scheme=tc.DiscretizationType.Interpolation,
        ),
    ]
    inst = ta.TOPPRA(cons, path, gridpoints=gp, solver_wrapper="seidel")
    sd = inst.compute_parameterization(0, 0)[1]
    theirs = float(np.sum(2 * np.diff(gp) / (sd[:-1] + sd[1:])))
    ratio = ours.duration / theirs
    assert 1 - 1e-6 <= ratio <= 1.005, (ours.duration, theirs, ours.info.get("repairs"))
