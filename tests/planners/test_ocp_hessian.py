"""The optimal-control NLP's exact Lagrangian Hessian and its obstacle-row windows.

Oracles the planner does not use: CasADi's own second derivatives of the whole
NLP's constraint vector (the MX graph, coloured forward-over-reverse), against
the Hessian ``planners.ocp.hessian`` assembles from stage blocks, at random
points, parameters and multipliers (order 2 and 3, Coulomb friction's rest
rows, several phases, obstacle rows); and the joint-wise
bang-bang lower bound on any motion's duration under box velocity and
acceleration limits, which no returned motion may beat.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import planners
from planners.ocp import obstacles, transcription
from planners.scene import Obstacle, Scene, pose
from trajdyn import geometry, models


def _layout(robot, order, intervals, rest_rows, seed, held=False):
    """A layout with obstacle rows (every ball-obstacle pair; ``held``: each at a random
    half of the samples)."""
    g = geometry.capsules(robot, radius=0.05)
    scene = Scene(
        (
            Obstacle.box("shelf", (0.3, 1.0, 0.04), pose((0.5, 0.0, 0.4))),
            Obstacle.sphere("ball", 0.1, pose((0.3, 0.4, 0.6))),
        )
    )
    rng = np.random.default_rng(seed)
    K = sum(intervals)
    q = rng.uniform(-np.pi, np.pi, (2 * K + 1, robot.n))
    balls = obstacles.cover(g)
    if held:
        R = obstacles.distances(robot, balls, scene.obstacles, q[:1]).shape[1]
        rows = obstacles.select_at(robot, balls, scene.obstacles, rng.random((2 * K + 1, R)) < 0.5)
    else:
        rows = obstacles.select(robot, balls, scene.obstacles, q, reach=10.0)
    return transcription.Layout(robot.n, order, intervals, "time", None, rest_rows, rows)


def _hessians(robot, layout, seed):
    rng = np.random.default_rng(seed)
    prob = transcription.build(robot, layout, {"ipopt.hessian_approximation": "exact"})
    ours = prob.solver.get_function("nlp_hess_l")
    jac = prob.solver.get_function("nlp_jac_g")
    x = rng.uniform(-1.0, 1.0, layout.nx)
    x[-layout.P :] = rng.uniform(0.5, 1.5, layout.P)
    p = np.concatenate([rng.uniform(0.3, 1.5, layout.P), rng.uniform(0.5, 3.0, 4 * robot.n)])
    lam = rng.normal(size=jac.size1_out(0))
    xs, ps = ca.MX.sym("x", layout.nx), ca.MX.sym("p", p.size)
    g = jac(xs, ps)[0]
    ref = ca.Function("ref", [xs, ps], [ca.triu(ca.hessian(ca.dot(ca.DM(lam), g), xs)[0])])
    return np.array(ca.DM(ours(x, p, 1.0, lam))), np.array(ca.DM(ref(x, p)))


@pytest.mark.parametrize(
    ("name", "order", "intervals", "rest_rows", "held"),
    [
        ("planar2r", 2, (3, 2), False, False),
        ("planar2r", 3, (4,), False, False),
        ("puma560", 2, (3,), True, False),
        ("planar2r", 2, (3, 2), False, True),
        ("planar2r", 3, (4,), False, True),
    ],
)
def test_exact_hessian_matches_casadi(name, order, intervals, rest_rows, held):
    robot = getattr(models, name)()
    layout = _layout(robot, order, intervals, rest_rows, seed=1, held=held)
    if held:  # rows held at some samples only
        S = 2 * layout.K + 1
        assert 0 < len(layout.clearance.entries(S)) < S * len(layout.clearance)
    ours, ref = _hessians(robot, layout, seed=2)
    assert np.max(np.abs(ref)) > 1.0  # a nontrivial Hessian
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9 * max(1.0, np.max(np.abs(ref))))


def _bang_bang(delta, v, a):
    """The shortest rest-to-rest time of one joint over ``delta`` under |qd| <= v,
    |qdd| <= a (closed form)."""
    delta = np.abs(delta)
    return np.where(delta >= v * v / a, delta / v + v / a, 2.0 * np.sqrt(delta / a))


def test_optimal_with_a_scene_is_not_shorter_than_the_joint_bound():
    robot = models.planar2r()
    g = geometry.capsules(robot, radius=0.05)
    scene = Scene((Obstacle.sphere("ball", 0.2, pose((1.2, 0.6, 0.0))),))
    lim = planners.Limits(velocity=[2.0, 2.0], acceleration=[5.0, 5.0], torque=[40.0, 20.0])
    w = np.array([[0.0, 0.0], [1.2, 0.0]])
    traj = planners.optimal(robot, w, lim, scene=scene, clearance=0.005, geometry=g, seed=3)
    v, a = lim.bounds("velocity", 2)[1], lim.bounds("acceleration", 2)[1]
    bound = float(np.max(_bang_bang(w[1] - w[0], v, a)))
    assert traj.duration >= bound * (1.0 - 1e-6)
    # exact Hessian and the quasi-Newton one reach the same optimum
    exact = planners.optimal(
        robot, w, lim, scene=scene, clearance=0.005, geometry=g, seed=3, hessian="exact"
    )
    assert exact.method == traj.method == "optimal"
    assert abs(exact.duration - traj.duration) <= 0.01 * traj.duration
