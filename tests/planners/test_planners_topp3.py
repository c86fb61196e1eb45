"""time_optimal with a jerk limit (planners.topp.third_order): against ruckig's closed form on a
straight line, and a property suite on random paths checked independently."""

import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from ruckig import InputParameter, Ruckig
from ruckig import Trajectory as RuckigTrajectory

import trajdyn
from planners import InfeasibleError, JointPath, Limits, check, time_optimal
from trajdyn import models

EXAMPLES = int(os.environ.get("TRAJDYN_PROPERTY_EXAMPLES", "6"))


def ruckig_duration(d, v, a, j):
    """ruckig's time-optimal rest-to-rest duration of one joint over distance d."""
    inp = InputParameter(1)
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
    inp.target_position, inp.target_velocity, inp.target_acceleration = [d], [0.0], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    tr = RuckigTrajectory(1)
    Ruckig(1).calculate(inp, tr)
    return tr.duration


@pytest.mark.parametrize(
    "d, v, a, j",
    [
        (1.0, 2.0, 10.0, 100.0),  # jerk, acceleration and velocity phases
        (1.0, 0.5, 10.0, 100.0),  # the velocity limit before the acceleration limit
        (2.0, 1.0, 3.0, 1000.0),  # short jerk ramps
        (0.05, 2.0, 10.0, 100.0),  # jerk only (acceleration and velocity never reached)
    ],
)
def test_single_joint_straight_line_matches_ruckig(d, v, a, j):
    # one joint on a straight line: the path-constrained problem is ruckig's
    lim = Limits(velocity=[v], acceleration=[a], jerk=[j])
    tr = time_optimal(None, JointPath(np.array([[0.0], [d]])), lim, gridpoints=400, order=3)
    T = ruckig_duration(d, v, a, j)
    # ruckig is the exact optimum: never beaten; the grid costs at most 1 % here
    # (measured 0.03-0.96 %, the most on the jerk-only move)
    assert T * (1 - 1e-9) <= tr.duration <= T * 1.01
    rep = check(None, tr, lim)
    assert rep.ok, rep
    end = tr.sample([0.0, tr.duration])
    np.testing.assert_allclose(end.q[:, 0], [0.0, d], atol=1e-12)
    np.testing.assert_allclose(end.qd, 0.0, atol=1e-12)
    np.testing.assert_allclose(end.qdd, 0.0, atol=1e-9)
    assert tr.info["order"] == 3


def _project(path, q, s_lo, s_hi):
    """The path position nearest each q (T, n) within [s_lo, s_hi] (T,): a local grid,
    then Newton on p'.(p - q); returns it and the largest distance |p(s) - q|."""
    frac = np.linspace(0.0, 1.0, 41)
    S = s_lo[:, None] + (s_hi - s_lo)[:, None] * frac
    P = path(S.reshape(-1)).reshape((*S.shape, q.shape[1]))
    s = S[np.arange(q.shape[0]), np.argmin(((P - q[:, None, :]) ** 2).sum(axis=2), axis=1)]
    for _ in range(8):
        r = path(s) - q
        d1, d2 = path(s, 1), path(s, 2)
        f = (d1 * r).sum(axis=1)
        df = (d2 * r).sum(axis=1) + (d1 * d1).sum(axis=1)
        s = np.clip(s - f / df, s_lo, s_hi)
    return s, np.abs(path(s) - q).max()


def _independent_check(robot, tr, lim):
    """Uniform time samples (not check's piece samples): velocity, acceleration, torque
    from the PPoly and rne, jerk as the finite difference of the acceleration; the
    acceleration continuous at every breakpoint. Peak utilisation per kind."""
    n = tr.n
    t = np.linspace(0.0, tr.duration, 6001)
    smp = tr.sample(t)
    out = {}
    for kind, v in (("velocity", smp.qd), ("acceleration", smp.qdd)):
        lo, hi = lim.bounds(kind, n)
        out[kind] = float(np.max(np.maximum(v / hi, v / lo)))
    dt = t[1] - t[0]
    jerk = np.diff(smp.qdd, axis=0) / dt  # a mean of the true jerk over each step
    lo, hi = lim.bounds("jerk", n)
    out["jerk"] = float(np.max(np.maximum(jerk / hi, jerk / lo)))
    if lim.torque is not None:
        tau = trajdyn.rne(robot, smp.q, smp.qd, smp.qdd)
        lo, hi = lim.bounds("torque", n)
        out["torque"] = float(np.max(np.maximum(tau / hi, tau / lo)))
    x = tr.breakpoints[1:-1]
    d2 = tr.derivatives()[1]
    eps = 1e-9 * tr.duration
    out["accel_jump"] = float(np.max(np.abs(d2(x + eps) - d2(x - eps)), initial=0.0))
    return out


ROBOTS = {
    "planar2r": (models.planar2r, [40.0, 20.0]),
    "planar3r": (models.planar3r, None),
    "puma560": (lambda: models.puma560().without_friction(), [97.6, 186.4, 89.4, 24.2, 20.1, 21.3]),
}


@settings(max_examples=EXAMPLES, deadline=None)
@given(
    name=st.sampled_from(sorted(ROBOTS)),
    seed=st.integers(0, 2**31 - 1),
    k=st.integers(2, 4),
    jerk_scale=st.floats(0.3, 3.0),
    torque=st.booleans(),
)
def test_random_paths_stay_on_the_path_within_limits(name, seed, k, jerk_scale, torque):
    make, tau = ROBOTS[name]
    robot = make()
    n = robot.n
    rng = np.random.default_rng(seed)
    ql = np.asarray(robot.qlim, dtype=float)
    ql = np.where(np.isfinite(ql), ql, np.array([-np.pi, np.pi]))
    mid, half = ql.mean(axis=1), np.minimum(np.ptp(ql, axis=1) / 2, 2.0)
    W = mid + rng.uniform(-0.4, 0.4, (k, n)) * half  # inside the joint limits with room
    path = JointPath(W)
    lim2 = Limits(
        velocity=np.full(n, 2.0),
        acceleration=np.full(n, 10.0),
        torque=np.array(tau) if (torque and tau is not None) else None,
    )
    lim = Limits(
        velocity=lim2.velocity,
        acceleration=lim2.acceleration,
        jerk=np.full(n, 100.0 * jerk_scale),
        torque=lim2.torque,
    )
    second = time_optimal(robot, path, lim2, gridpoints=80)
    tr = time_optimal(robot, path, lim, gridpoints=80, order=3)
    # the jerk limit can only cost time (grid effects aside, 0.2 %)
    assert tr.duration >= second.duration * (1 - 2e-3)
    assert check(robot, tr, lim).ok
    u = _independent_check(robot, tr, lim)
    for kind in ("velocity", "acceleration", "torque"):
        if kind in u:
            assert u[kind] <= 1 + 1e-6, (kind, u[kind])
    assert u["jerk"] <= 1 + 1e-6, u["jerk"]
    assert u["accel_jump"] <= 1e-6 * 10.0
    # on the path: every sample projects onto p(s) to round-off
    # (s is increasing in t: the sample between the times of gridpoints k and k + 1
    # lies between them on the path)
    t = np.linspace(0, tr.duration, 500)
    tg, sg = np.array(tr.info["t_gridpoints"]), np.array(tr.info["gridpoints"])
    k = np.clip(np.searchsorted(tg, t) - 1, 0, sg.size - 2)
    _, dist = _project(path, tr.sample(t).q, sg[k], sg[k + 1])
    assert dist < 1e-9
    ends = tr.sample([0.0, tr.duration])
    np.testing.assert_allclose(ends.q, W[[0, -1]], atol=1e-12)
    np.testing.assert_allclose(ends.qd, 0.0, atol=1e-12)
    np.testing.assert_allclose(ends.qdd, 0.0, atol=1e-9)


def test_kink_in_curvature_is_a_rest_point():
    # a pchip path's p'' jumps at its waypoints: a finite jerk needs sd = 0 there
    W = np.array([[0.0, 0.0], [0.6, 0.3], [1.0, -0.2]])
    lim = Limits(velocity=[2.0, 2.0], acceleration=[10.0, 10.0], jerk=[100.0, 100.0])
    path = JointPath(W, kind="pchip")
    tr = time_optimal(None, path, lim, gridpoints=90, order=3)
    assert check(None, tr, lim).ok
    assert np.isclose(tr.info["rest_points"][1], path.ss_waypoints[1])
    t_mid = tr.info["t_gridpoints"][tr.info["gridpoints"].index(tr.info["rest_points"][1])]
    np.testing.assert_allclose(tr.sample(t_mid).qd, 0.0, atol=1e-12)


def test_infeasible_and_bad_arguments_are_named():
    puma = models.puma560()
    W = np.array([[0.0, 0.3, -0.5, 0.0, 0.2, 0.0], [0.8, 0.9, -1.2, 0.5, -0.4, 1.0]])
    weak = Limits(velocity=np.full(6, 3.0), acceleration=np.full(6, 15.0), jerk=np.full(6, 100.0),
                  torque=np.full(6, 5.0))  # fmt: skip
    with pytest.raises(InfeasibleError, match="torque") as exc:
        time_optimal(puma, W, weak, order=3)
    assert exc.value.limit == "torque"
    ok = Limits(velocity=np.full(6, 3.0), jerk=np.full(6, 100.0))
    with pytest.raises(ValueError, match="sd_start"):
        time_optimal(puma, W, ok, sd_start=0.1, order=3)
    with pytest.raises(ValueError, match="limits: give at least one"):
        time_optimal(puma, W, Limits(jerk=np.full(6, 100.0)), order=3)
    # the order is chosen, never switched on by the limits: a jerk limit at order 2 is
    # an error, and order 3 without one too
    with pytest.raises(ValueError, match="order=2 does not enforce it"):
        time_optimal(puma, W, ok)
    with pytest.raises(ValueError, match="order=3 needs a jerk limit"):
        time_optimal(puma, W, Limits(velocity=np.full(6, 3.0)), order=3)
    with pytest.raises(ValueError, match="order: expected 2 or 3"):
        time_optimal(puma, W, Limits(velocity=np.full(6, 3.0)), order=4)


def test_without_jerk_the_second_order_result_is_unchanged():
    puma = models.puma560().without_friction()
    W = np.array([[0.0, 0.3, -0.5, 0.0, 0.2, 0.0], [0.8, 0.9, -1.2, 0.5, -0.4, 1.0]])
    lim = Limits(velocity=np.full(6, 4.0), acceleration=np.full(6, 60.0))
    a = time_optimal(puma, W, lim, gridpoints=60)
    b = time_optimal(puma, W, Limits(velocity=lim.velocity, acceleration=lim.acceleration,
                                     jerk=np.full(6, 600.0)), gridpoints=60, order=3)  # fmt: skip
    assert "order" not in a.info and b.info["order"] == 3
    assert b.info["second_order_duration"] == pytest.approx(a.info["topp_duration"], rel=1e-3)
    assert b.duration > a.duration


@pytest.mark.parametrize("name", ["puma", "ur5"])
def test_row_generation_lp_is_the_all_rows_lp(name):
    """The kept HiGHS model (seeded rows, crash basis, rows added when violated, warm
    restarts) has the optimum of the LP with every row, solved cold by scipy's linprog:
    at the first linearisation and at the second (after the in-place update)."""
    from scipy.optimize import linprog

    from planners.topp import third_order as topp3

    if name == "puma":
        robot = models.puma560()  # viscous friction: the torque rows change too
        W = np.array([[0.0, 0.3, -0.5, 0.0, 0.2, 0.0], [0.8, 0.9, -1.2, 0.5, -0.4, 1.0]])
        lim = Limits(
            velocity=np.full(6, 4.0),
            acceleration=np.full(6, 60.0),
            jerk=np.full(6, 600.0),
            torque=np.array([97.6, 186.4, 89.4, 24.2, 20.1, 21.3]),
        )
    else:
        robot = models.ur5()
        W = np.array([[0.0, -1.2, 1.0, -0.5, 0.3, 0.0], [1.2, -0.6, 0.3, 0.4, -0.5, 1.0]])
        lim = Limits.from_robot(
            robot, acceleration=np.full(6, 40.0), jerk=np.full(6, 800.0), scale={"torque": 0.5}
        )
    path = JointPath(W)
    prob, gp = topp3.build_problem(robot, path, lim, 80)
    second = time_optimal(
        robot,
        path,
        Limits(velocity=lim.velocity, acceleration=lim.acceleration, torque=lim.torque),
        gridpoints=gp,
        verify=False,
    )
    x_lin = np.where(prob.rest, 0.0, np.asarray(second.info["sd"]) ** 2)
    model = topp3._Model(prob)
    cap = np.full(prob.M, np.inf)
    for _ in range(2):
        A, b = prob.rows(x_lin)
        cost, bounds = prob.objective(x_lin, cap)
        z = model.solve(cost, bounds, A, b, x_lin)
        ref = linprog(
            cost, A_ub=A, b_ub=b, A_eq=prob.A_eq, b_eq=prob.b_eq, bounds=bounds, method="highs"
        )
        assert ref.status == 0
        assert cost @ z == pytest.approx(ref.fun, rel=1e-7, abs=1e-9)
        assert np.all(A @ z <= b + 1e-7 * (np.abs(b) + 1))  # every row, not only the model's
        assert model.prob.varying.any()
        x_lin = np.maximum(z[: prob.M], 0.0)
        cap = x_lin * 1.5 + 1e-9 * x_lin.max()
    assert model.stats["rows"] < 0.6 * b.size  # the point: most rows never enter


class _SmoothPath:
    """A path that exposes no polynomial pieces: a line plus a sine, in closed form."""

    dof = 6
    path_interval = np.array([0.0, 1.0])
    duration = 1.0
    W = np.array([[0, -1.2, 1.0, -1.4, -1.5, 0], [1.4, -1.3, 0.9, -1.1, -1.6, 1.2]])

    def __call__(self, s, order=0):
        s = np.atleast_1d(np.asarray(s, dtype=float))
        d = self.W[1] - self.W[0]
        wave = 0.05 * 3.0**order * np.sin(3 * s + order * np.pi / 2)
        base = self.W[0] + np.outer(s, d) if order == 0 else np.outer(s**0, d) * (order == 1)
        return base + wave[:, None]


def test_third_order_on_every_path_form():
    # toppra's polynomial paths of any degree and a path of our own with no exposed
    # polynomial: each plans within every limit (jerk included, checked exactly), and
    # the straight line takes the same time as the waypoints through its two ends
    # (a time-optimal duration does not depend on how the path is parametrised)
    import toppra as ta

    W = _SmoothPath.W
    lim = Limits(velocity=[2] * 6, acceleration=[8] * 6, jerk=[60] * 6,
                 torque=[120, 120, 120, 24, 24, 24])  # fmt: skip
    r = models.ur5()
    d = W[1] - W[0]
    paths = {
        "line": ta.PolynomialPath(np.stack([W[0], d], axis=1)),
        "quadratic": ta.PolynomialPath(np.stack([W[0], d, np.full(6, 0.1)], axis=1)),
        "cubic": ta.PolynomialPath(np.stack([W[0], d, np.full(6, 0.1), np.full(6, 0.05)], 1)),
        "smooth": _SmoothPath(),
    }
    ref = time_optimal(r, W, lim, order=3)
    for name, path in paths.items():
        tr = time_optimal(r, path, lim, order=3)
        rep = check(r, tr, lim)
        assert rep.ok, (name, rep)
        s = np.linspace(0, 1, 7)
        if name == "line":
            assert tr.duration == pytest.approx(ref.duration, rel=1e-6)
        # the motion stays on the given path: q(t) at the grid's times is p(s)
        gp = np.asarray(tr.info["gridpoints"])
        tg = np.asarray(tr.info["t_gridpoints"])
        k = np.searchsorted(gp, s).clip(0, gp.size - 1)
        assert np.allclose(tr.sample(tg[k]).q, path(gp[k]), atol=1e-9), name
