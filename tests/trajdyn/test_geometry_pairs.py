"""``PairModel.pair_distances``: the listed (configuration, pair) entries of a query.

Oracles: the closed-form capsule-ball distance (``capsule_oracle.ball_min``, no
coal), and the all-pairs ``PairModel.distances`` for boxes and self pairs.
"""

from __future__ import annotations

import numpy as np
import pytest
from capsule_oracle import ball_min

from trajdyn import geometry, models, shapes


def _at(x, y, z):
    T = np.eye(4)
    T[:3, 3] = x, y, z
    return T


def _panda_scene():
    robot = models.panda()
    g = geometry.capsules(robot, radius=0.06)
    ball = shapes.sphere("ball", 0.1, _at(0.4, 0.2, 0.5))
    box = shapes.box("shelf", (0.3, 1.0, 0.04), _at(0.5, 0.0, 0.3))
    return robot, g, (ball, box)


def test_pair_distances_equal_the_closed_form_and_the_full_query():
    robot, g, obstacles = _panda_scene()
    pm = geometry.pair_model(robot, g, obstacles, True)
    rng = np.random.default_rng(5)
    q = rng.uniform(robot.qlim[:, 0], robot.qlim[:, 1], (40, robot.n))
    P = len(pm.labels)
    config = rng.integers(0, len(q), 600)
    pair = rng.integers(0, P, 600)
    got = pm.pair_distances(q, config, pair)
    full, _ = pm.distances(q, points=False)
    # coal's GJK stops at its own tolerance: both queries within DIST_TOL of each other
    assert np.max(np.abs(got - full[config, pair])) <= geometry.DIST_TOL
    # the ball's pairs against the closed form, per configuration and link capsule
    ball = obstacles[0]
    centre, radius = ball.pose[:3, 3], ball.dimensions[0]
    for k in range(5):
        cols = np.flatnonzero(pm.obstacle == 0)
        d = pm.pair_distances(q, np.full(len(cols), k), cols)
        want = ball_min(robot, g, q[k : k + 1], [(centre, radius)])
        assert d.min() == pytest.approx(want, abs=1e-6)


def test_pair_distances_bad_input():
    robot, g, obstacles = _panda_scene()
    pm = geometry.pair_model(robot, g, obstacles, True)
    q = np.zeros((2, robot.n))
    assert pm.pair_distances(q, np.zeros(0, int), np.zeros(0, int)).shape == (0,)
    with pytest.raises(ValueError, match="pair: indices"):
        pm.pair_distances(q, np.array([0]), np.array([len(pm.labels)]))
    with pytest.raises(ValueError, match="config, pair"):
        pm.pair_distances(q, np.array([0, 1]), np.array([0]))
