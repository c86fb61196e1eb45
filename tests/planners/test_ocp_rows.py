"""The optimal-control NLP's obstacle rows held per sample, and its deadline.

Oracles the planner does not use: brute-force window minima in numpy; the
held entries of the NLP's constraint vector against every row's distance
(``planners.ocp.obstacles.distances``) at the node and midpoint positions
computed in numpy from the decision vector (the Taylor step written out);
IPOPT's own return status for the stopwatch.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from properties import property_settings

from planners.ocp import obstacles, transcription
from planners.ocp.planner import _Stopwatch
from planners.scene import Obstacle, Scene, pose
from trajdyn import geometry, models


@property_settings(25)
@given(seed=st.integers(0, 10_000), width=st.floats(0.0, 0.5))
def test_property_window_min_is_the_brute_force_minimum(seed, width):
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.0, 2.0, 40))
    D = rng.normal(size=(40, 3))
    ts = rng.choice(t, 7)
    ref = np.array([D[np.abs(t - s) <= width].min(axis=0) for s in ts])
    np.testing.assert_array_equal(obstacles.window_min(t, D, ts, width), ref)


def _held_layout(robot, seed):
    g = geometry.capsules(robot, radius=0.05)
    scene = Scene(
        (
            Obstacle.sphere("ball", 0.2, pose((1.2, 0.6, 0.0))),
            Obstacle.box("wall", (0.1, 1.0, 0.4), pose((-1.0, 0.0, 0.0))),
        )
    )
    balls = obstacles.cover(g)
    intervals = (3, 2)
    S = 2 * sum(intervals) + 1
    R = obstacles.distances(robot, balls, scene.obstacles, np.zeros((1, robot.n))).shape[1]
    near = np.random.default_rng(seed).random((S, R)) < 0.3
    rows = obstacles.select_at(robot, balls, scene.obstacles, near)
    layout = transcription.Layout(robot.n, 2, intervals, "time", None, False, rows)
    return layout, balls, scene, near


def test_held_rows_are_the_distances_at_their_samples():
    robot = models.planar2r()
    layout, balls, scene, near = _held_layout(robot, seed=4)
    n, K, P = robot.n, layout.K, layout.P
    prob = transcription.build(robot, layout, {"ipopt.print_level": 0, "print_time": False})
    g_fn = prob.solver.get_function("nlp_g")
    rng = np.random.default_rng(5)
    x = rng.uniform(-1.0, 1.0, layout.nx)
    x[-P:] = rng.uniform(0.5, 1.5, P)
    tref = rng.uniform(0.3, 1.5, P)
    vsc, asc, csc, tsc = (rng.uniform(0.5, 3.0, n) for _ in range(4))
    p = np.concatenate([tref, vsc, asc, csc, tsc])
    g = np.asarray(g_fn(x, p)).reshape(-1)
    assert g.size == transcription.constraint_count(layout)
    # the samples in numpy: nodes, then midpoints q + h/2 qd + h^2/8 a
    Z, U, Sc = transcription.unpack(layout, x)
    h = np.repeat(Sc * tref / np.asarray(layout.intervals), layout.intervals)
    q, qd, a = Z[:n].T, (Z[n:] * vsc[:, None]).T, (U * csc[:, None]).T
    mid = q[:-1] + h[:, None] / 2 * qd[:-1] + h[:, None] ** 2 / 8 * a
    every = obstacles.distances(robot, balls, scene.obstacles, np.vstack([q, mid]))  # (S, R)
    held = every[near]  # row-major: sample by sample, each sample's rows in order
    assert 0 < held.size < every.size
    np.testing.assert_allclose(g[-held.size :], held, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="held: expected shape"):
        layout.clearance.entries(2 * K)


def _rosenbrock(callback):
    x = ca.MX.sym("x", 2)
    nlp = {"x": x, "f": (1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2, "g": x[0] + x[1]}
    opts = {"iteration_callback": callback, "ipopt.print_level": 0, "print_time": False}
    opts["ipopt.sb"] = "yes"
    return ca.nlpsol("rosenbrock", "ipopt", nlp, opts)


def test_stopwatch_stops_ipopt_before_an_iteration_past_its_deadline():
    watch = _Stopwatch(2, 1)
    solver = _rosenbrock(watch)
    watch.arm(None)
    solver(x0=[-1.5, 2.0], lbg=-10, ubg=10)
    assert solver.stats()["return_status"] == "Solve_Succeeded" and not watch.stopped
    watch.arm(time.perf_counter() + 3600.0)
    solver(x0=[-1.5, 2.0], lbg=-10, ubg=10)
    assert solver.stats()["return_status"] == "Solve_Succeeded"
    watch.arm(time.perf_counter())  # no time for one more iteration
    solver(x0=[-1.5, 2.0], lbg=-10, ubg=10)
    st_ = solver.stats()
    assert st_["return_status"] == "User_Requested_Stop" and watch.stopped
    assert st_["iter_count"] == 0
