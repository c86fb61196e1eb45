"""optimal: the exact polynomial transcription on CasADi/IPOPT, against closed forms and peers."""

import dataclasses
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import trajdyn
from planners import (
    ConvergenceError,
    InfeasibleError,
    Limits,
    check,
    jerk_limited,
    optimal,
    time_optimal,
)
from trajdyn import models
from trajdyn.robot import Link, Robot

TAU_2R = np.array([40.0, 15.0])
LIM_2R = Limits(torque=TAU_2R, velocity=[20.0, 20.0])
Q0, Q1 = np.zeros(2), np.array([1.5, -1.0])

# one joint turning about the vertical (gravity along its axis: no gravity torque), a
# point mass of 2 kg at 1 m: tau = I qdd with I = m a^2 = 2 kg m^2, a double integrator
ARM1 = Robot(links=(Link(a=1.0, m=2.0, name="joint1"),), name="arm1", gravity=(0.0, 0.0, -9.81))
I1 = 2.0


def test_one_joint_is_a_double_integrator():
    assert trajdyn.rne(ARM1, np.zeros(1), np.zeros(1), np.ones(1)) == pytest.approx([I1])


def test_double_integrator_minimum_time_is_the_closed_form_bang_bang():
    D, tau = 1.2, 4.0
    # torque only: accelerate at tau / I for half the time, T = 2 sqrt(D I / tau);
    # an even number of intervals puts the switch on a node, so the NLP is exact
    tr = optimal(ARM1, np.vstack([[0.0], [D]]), Limits(torque=[tau]), intervals=20, fallback=False)
    assert tr.method == "optimal"
    assert tr.duration == pytest.approx(2 * np.sqrt(D * I1 / tau), rel=2e-5)
    # with a velocity limit v: T = D / v + v I / tau (cruise); 19 intervals of 0.1 s
    # put both switches (0.4 s, 1.5 s) on nodes
    v = 0.8
    lim = Limits(torque=[tau], velocity=[v])
    tr = optimal(ARM1, np.vstack([[0.0], [D]]), lim, intervals=19, fallback=False)
    assert tr.duration == pytest.approx(D / v + v * I1 / tau, rel=2e-5)
    assert check(ARM1, tr, lim).ok


def test_double_integrator_jerk_limited_minimum_time_is_the_closed_form():
    # jerk only binding: +J, -J, -J, +J for t each, D = 2 J t^3, T = 4 t
    D, J = 1.2, 5.0
    lim = Limits(torque=[100.0], velocity=[10.0], acceleration=[50.0], jerk=[J])
    tr = optimal(ARM1, np.vstack([[0.0], [D]]), lim, intervals=20, fallback=False)
    assert tr.info["order"] == 3 and tr.pp.c.shape[0] == 4  # piecewise cubic
    assert tr.duration == pytest.approx(4 * (D / (2 * J)) ** (1 / 3), rel=2e-5)
    rep = check(ARM1, tr, lim)
    assert rep.ok, str(rep)
    # ruckig (through jerk_limited) agrees
    ref = jerk_limited(None, np.array([[0.0], [D]]), lim)
    assert tr.duration == pytest.approx(ref.duration, rel=2e-5)


@pytest.fixture(scope="module")
def min_time_2r():
    return optimal(models.planar2r(), np.vstack([Q0, Q1]), LIM_2R, intervals=30)


def test_planar_2r_minimum_time_is_bang_bang(min_time_2r):
    tr = min_time_2r
    r = models.planar2r()
    assert tr.method == "optimal"
    assert tr.info["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    t = np.linspace(0, tr.duration, 601)[1:-1]
    U = tr.torques(r, t)
    # bang-bang: some joint at its torque limit most of the time, the other near it
    peak = np.max(np.abs(U) / TAU_2R, axis=1)
    assert np.mean(peak > 0.97) > 0.7 and np.mean(np.abs(U) / TAU_2R) > 0.85
    assert np.allclose(tr.sample(0.0).q, Q0) and np.allclose(tr.sample(tr.duration).q, Q1)
    assert np.allclose(tr.sample([0.0, tr.duration]).qd, 0.0, atol=1e-9)
    rep = check(r, tr, LIM_2R)
    assert rep.ok, str(rep)
    # faster than the time-optimal parametrization of the straight joint path (its
    # warm start), by more than the discretization could explain
    straight = time_optimal(r, np.stack([Q0, Q1]), LIM_2R, gridpoints=200)
    assert tr.info["warm_start_duration"] == pytest.approx(straight.duration, rel=1e-2)
    assert tr.duration < 0.995 * straight.duration


def test_six_joint_through_waypoints_beats_time_optimal_and_jerk_limited():
    # the benchmark's Puma 560 case (no friction), coarse: each segment its own time
    r = models.puma560().without_friction()
    lim = Limits(
        velocity=np.full(6, 4.0),
        acceleration=np.full(6, 60.0),
        torque=[97.6, 186.4, 89.4, 24.2, 20.1, 21.3],
    )
    W = np.array(
        [
            [0.0, 0.3, -0.5, 0.0, 0.2, 0.0],
            [0.8, 0.9, -1.2, 0.5, -0.4, 1.0],
            [1.5, 0.2, -0.3, -0.6, 0.6, 2.0],
        ]
    )
    tr = optimal(r, W, lim, intervals=24)
    assert tr.method == "optimal"
    along = time_optimal(r, W, lim)
    assert tr.duration < 0.95 * along.duration
    rep = check(r, tr, lim)
    assert rep.ok, str(rep)
    tw = tr.info["waypoint_times"]
    assert tw[-1] == pytest.approx(tr.duration) and len(tw) == 3
    assert np.allclose(tr.sample(tw).q, W, atol=1e-9)
    assert len(tr.info["segment_durations"]) == 2
    # jerk limited as well: piecewise cubic, continuous acceleration
    jl = Limits(
        velocity=lim.velocity,
        acceleration=lim.acceleration,
        jerk=np.full(6, 600.0),
        torque=lim.torque,
    )
    tj = optimal(r, W, jl, intervals=24)
    ref = jerk_limited(r, W, jl)
    assert tj.method == "optimal" and tj.duration < 0.9 * ref.duration
    rep = check(r, tj, jl)  # jerk included (an acceleration jump would count as infinite)
    assert rep.ok, str(rep)
    assert np.allclose(tj.sample(tj.info["waypoint_times"]).q, W, atol=1e-9)


def test_effort_fixed_time_and_waypoint(min_time_2r):
    r = models.planar2r()
    T = 1.6 * min_time_2r.duration
    tr = optimal(r, np.vstack([Q0, Q1]), LIM_2R, objective="effort", duration=T, intervals=20)
    assert tr.duration == pytest.approx(T)
    rep = check(r, tr, LIM_2R)
    assert rep.ok and np.max(rep.utilisation["torque"]) < 1.0
    # less effort than the time-optimal profile slowed to the same duration
    slow = time_optimal(r, np.stack([Q0, Q1]), LIM_2R, gridpoints=100)
    slow = slow.scaled(T / slow.duration)
    t = np.linspace(0, T, 2001)
    effort_slow = np.trapezoid(np.sum(slow.torques(r, t) ** 2, axis=1), t)
    assert tr.info["objective_value"] < effort_slow
    # an intermediate waypoint: passed exactly, the total time still T
    w = np.array([[0.8, -0.3]])
    tr = optimal(r, np.vstack([Q0, w, Q1]), LIM_2R, objective="effort", duration=T, intervals=20)
    assert tr.duration == pytest.approx(T)
    assert np.allclose(tr.sample(tr.info["waypoint_times"][1]).q, w[0], atol=1e-8)
    assert check(r, tr, LIM_2R).ok
    # and jerk limited: piecewise cubic, the check counts acceleration jumps
    jl = Limits(
        torque=TAU_2R, velocity=[20.0, 20.0], acceleration=[100.0, 100.0], jerk=[2000.0, 2000.0]
    )
    tj = optimal(r, np.vstack([Q0, w, Q1]), jl, objective="effort", duration=T, intervals=20)
    assert tj.info["order"] == 3 and tj.duration == pytest.approx(T)
    assert check(r, tj, jl).ok


def test_bad_arguments_and_infeasible():
    r = models.planar2r()
    with pytest.raises(ValueError, match="objective"):
        optimal(r, np.vstack([Q0, Q1]), LIM_2R, objective="fast")
    with pytest.raises(ValueError, match="duration"):
        optimal(r, np.vstack([Q0, Q1]), LIM_2R, objective="effort")
    with pytest.raises(ValueError, match="torque"):
        optimal(r, np.vstack([Q0, Q1]), Limits(velocity=[1.0, 1.0]))
    with pytest.raises(ValueError, match=r"waypoints: expected shape \(K, 2\)"):
        optimal(r, np.array([[0.1], [0.2]]), LIM_2R)
    with pytest.raises(ValueError, match="K >= 2"):
        optimal(r, np.vstack([Q0]), LIM_2R)
    with pytest.raises(ValueError, match="intervals"):
        optimal(r, np.vstack([Q0, Q1]), LIM_2R, intervals=1)
    with pytest.raises(ValueError, match="waypoints"):
        optimal(r, np.vstack([Q0, [[np.nan, 0.0]], Q1]), LIM_2R)
    with pytest.raises(ValueError, match="waypoints"):
        optimal(r, np.vstack([Q0, [Q0], Q1]), LIM_2R)
    with pytest.raises(InfeasibleError, match="gravity") as err:
        optimal(r, np.vstack([Q0, np.array([1.5, 0.0])]), Limits(torque=[5.0, 5.0]))
    assert err.value.limit == "torque"
    p = models.puma560()
    q = np.zeros(6)
    q[1] = 10.0
    goal = r"waypoint 2 \(goal\): joint 2 \(\w+\) at 10 is outside"
    with pytest.raises(ValueError, match=goal) as err:
        optimal(p, np.vstack([np.zeros(6), q]), Limits(torque=np.full(6, 100.0)))
    assert not isinstance(err.value, InfeasibleError)
    # IPOPT proves it infeasible
    with pytest.raises(InfeasibleError):
        optimal(r, np.vstack([Q0, Q1]), LIM_2R, objective="effort", duration=0.05, intervals=10)
    # stopped by the iteration limit: not "infeasible", a RuntimeError that says so
    with pytest.raises(ConvergenceError, match="did not converge") as cerr:
        optimal(r, np.vstack([Q0, Q1]), LIM_2R, intervals=10, max_iter=2)
    assert isinstance(cerr.value, RuntimeError) and not isinstance(cerr.value, InfeasibleError)
    assert cerr.value.status == "Maximum_Iterations_Exceeded"
    with pytest.raises(ValueError, match="friction_eps"):
        ends = np.vstack([np.zeros(6), np.full(6, 0.1)])
        optimal(p, ends, Limits(torque=np.full(6, 200.0)), friction_eps=-1)


def test_coulomb_friction_is_smoothed_in_the_nlp_and_checked_exactly():
    r = models.puma560()
    lim = Limits(velocity=np.full(6, 4.0), torque=[97.6, 186.4, 89.4, 24.2, 20.1, 21.3])
    q0 = np.array([0.0, 0.3, -0.5, 0.0, 0.2, 0.0])
    q1 = np.array([0.8, 0.6, -0.9, 0.3, 0.0, 0.5])
    tr = optimal(r, np.vstack([q0, q1]), lim, intervals=16, fallback=False)
    assert tr.info["friction_eps"] == 0.05
    rep = check(r, tr, lim)  # the exact sign(qd) friction
    assert rep.ok, str(rep)
    straight = time_optimal(r, np.stack([q0, q1]), lim)
    assert tr.duration < straight.duration


def test_moving_ends_start_from_a_straight_guess():
    r = models.planar2r()
    v0 = np.array([0.5, -0.2])
    tr = optimal(r, np.vstack([Q0, Q1]), LIM_2R, intervals=16, start_velocity=v0)
    assert np.allclose(tr.sample(0.0).qd, v0, atol=1e-8)
    assert tr.info["warm_start_method"] == "straight line"
    assert check(r, tr, LIM_2R).ok


# -- property suite: random planar arms, limits and waypoints --------------------------

EXAMPLES = int(os.environ.get("TRAJDYN_PROPERTY_EXAMPLES", "4"))
PLANNED: list = []


def _dense_ok(robot, traj, limits, samples=4001, rtol=1e-5):
    """An independent dense check: uniform times, trajdyn.rne, the limits by hand."""
    t = np.linspace(0.0, traj.duration, samples)
    s = traj.sample(t)
    tau = trajdyn.rne(robot, s.q, s.qd, s.qdd)
    n = robot.n
    for kind, v in (("velocity", s.qd), ("acceleration", s.qdd), ("torque", tau)):
        b = limits.bounds(kind, n)
        if b is not None and (np.any(v > b[1] * (1 + rtol)) or np.any(v < b[0] * (1 + rtol))):
            return False
    return True


@settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
)
@given(
    three=st.booleans(),
    tau=st.floats(20.0, 60.0),
    vel=st.floats(2.0, 8.0),
    w=st.lists(st.floats(-1.2, 1.2), min_size=6, max_size=6),
)
def test_property_random_planar_arms(three, tau, vel, w):
    r = models.planar3r() if three else models.planar2r()
    n = r.n
    lim = Limits(torque=np.full(n, tau), velocity=np.full(n, vel))
    pts = np.array(w[: 2 * n]).reshape(2, n) if three else np.array(w[:4]).reshape(2, n)
    q0 = np.zeros(n)
    mid, goal = pts[0], pts[1]
    assume(np.linalg.norm(mid - q0) > 0.2 and np.linalg.norm(goal - mid) > 0.2)
    # gravity alone near the limit at a rest end or at the waypoint: not this suite's
    # question (within 200 examples a waypoint can need 21.3 N m of a 20 N m limit
    # against gravity; only a dynamic swing can pass it, and IPOPT reports local
    # infeasibility, as the planner then says)
    assume(np.all(np.abs(trajdyn.gravload(r, np.stack([q0, mid, goal]))) < 0.8 * tau))
    tr = optimal(r, np.vstack([q0, mid[None], goal]), lim, intervals=16)
    PLANNED.append(tr.method)
    assert _dense_ok(r, tr, lim)
    assert check(r, tr, lim).ok
    ws = tr.info.get("warm_start_duration") or tr.duration
    assert tr.duration <= ws + 1e-9
    assert np.allclose(tr.sample(0.0).q, q0) and np.allclose(tr.sample(tr.duration).q, goal)


def test_property_suite_planned_something():
    # the suite above must have planned (not only been filtered out)
    assert len(PLANNED) >= min(EXAMPLES, 3)


def test_rockit_formulation_agrees_on_the_double_integrator():
    # the benchmark's peer (multiple shooting on the forward dynamics, piecewise
    # constant torque) on a problem both transcriptions solve exactly
    pytest.importorskip("rockit")
    from benchmarks.planning import rockit_min_time

    D, tau = 1.2, 4.0
    lim = Limits(torque=[tau], velocity=[10.0])
    guess = time_optimal(ARM1, np.array([[0.0], [D]]), lim)
    T_rockit, _ = rockit_min_time(ARM1, np.zeros(1), np.array([D]), lim, 10, guess)
    ours = optimal(ARM1, np.vstack([[0.0], [D]]), lim, intervals=10, fallback=False)
    assert T_rockit == pytest.approx(2 * np.sqrt(D * I1 / tau), rel=1e-5)
    assert ours.duration == pytest.approx(T_rockit, rel=2e-5)


def test_a_position_limit_crossed_between_nodes_is_repaired_not_reported():
    # joint 1 reverses at a waypoint 0.01 rad inside its limit: the coarse first solve
    # overshoots the limit between nodes (and the torque between samples); the planner
    # tightens there and re-solves until the dense check passes
    r = models.planar2r()
    links = list(r.links)
    links[0] = dataclasses.replace(links[0], qlim=(-0.5, 1.01))
    links[1] = dataclasses.replace(links[1], qlim=(-3.0, 3.0))
    arm = r.with_links(links)
    W = np.vstack([Q0, [[1.0, -0.5]], [0.2, -1.0]])
    tr = optimal(arm, W, LIM_2R, intervals=8, fallback=False)
    assert max(s["repair"] for s in tr.info["solves"]) >= 1
    assert tr.info["time_scale"] == 1.0
    rep = check(arm, tr, LIM_2R)
    assert rep.ok, str(rep)
    t = np.linspace(0.0, tr.duration, 20001)
    assert np.max(tr.sample(t).q[:, 0]) <= 1.01


@pytest.mark.parametrize(
    "order, intervals, objective", [(2, (3,), "time"), (3, (2, 3), "time"), (3, (2, 2), "effort")]
)
def test_assembled_constraint_jacobian_is_casadis(order, intervals, objective):
    # the per-stage Jacobians placed into the NLP's against CasADi's own AD of g
    import casadi as ca

    from planners.ocp import transcription as T

    r = models.puma560()
    L = T.Layout(6, order, intervals, objective, 0.05)
    x, p, Z, U, S, Tref, sc, H = T._symbols(L)
    defect, tau, kin = T.stage_function(r, order, 0.05).map(L.K)(Z[:, :-1], Z[:, 1:], U, H, sc)
    rest = [T._end_torque(r, 0.05)(Z[:, -1], U[:, -1], H[-1], sc)] if order == 3 else []
    extra = [ca.sum1(S * Tref)] if objective == "effort" and L.P > 1 else []
    g = ca.vertcat(ca.vec(defect), ca.vec(tau), *rest, ca.vec(kin), *extra)
    J = T._stage_jacobian(r, L, x, Z, U, H, sc, Tref, ca.vertcat(*rest, *extra))
    f = ca.Function("f", [x, p], [J, ca.jacobian(g, x)])
    rng = np.random.default_rng(1)
    mine, ref = (np.array(ca.densify(v)) for v in f(rng.random(L.nx), rng.random(L.n_params) + 0.5))
    assert np.allclose(mine, ref, rtol=0, atol=1e-12 * max(1.0, np.abs(ref).max()))


def test_a_planned_rest_is_exact():
    # at a rest end the velocity is exactly zero (a round-off velocity of 1e-10 would
    # switch on the full Coulomb friction in rne at the goal)
    r = models.puma560()
    W = np.array([[0.0, 0.3, -0.5, 0.0, 0.2, 0.0], [0.8, 0.9, -1.2, 0.5, -0.4, 1.0]])
    lim = Limits(velocity=np.full(6, 3.0), torque=[97.6, 186.4, 89.4, 24.2, 20.1, 21.3])
    tr = optimal(r, W, lim, intervals=16, fallback=False)
    assert tr.method == "optimal"
    for t in (0.0, tr.duration):
        s = tr.sample(t)
        assert np.all(s.qd == 0.0), (t, s.qd)
    assert np.allclose(tr.sample(tr.duration).q, W[-1], atol=1e-9)
