"""planners.path.not_a_knot (JointPath's cubic spline) against scipy's CubicSpline."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import CubicSpline

from planners import JointPath
from planners.path import not_a_knot


@given(seed=st.integers(0, 2**32 - 1), K=st.integers(3, 80), n=st.integers(1, 7))
@settings(max_examples=40, deadline=None)
def test_not_a_knot_is_scipys_cubic_spline(seed, K, n):
    # dense solve up to 64 waypoints, banded beyond: both against scipy, 1e-11 relative
    rng = np.random.default_rng(seed)
    s = np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 3.0, K - 1))])
    w = rng.normal(size=(K, n))
    ref = CubicSpline(s, w, bc_type="not-a-knot").c
    got = not_a_knot(s, w)
    assert got.shape == ref.shape
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-11 * np.max(np.abs(ref)))


def test_joint_path_passes_through_its_waypoints_with_continuous_curvature():
    rng = np.random.default_rng(1)
    for K in (3, 4, 9):
        W = rng.uniform(-1, 1, (K, 6))
        path = JointPath(W)
        np.testing.assert_allclose(path(path.ss_waypoints), W, atol=1e-12)
        inner = path.ss_waypoints[1:-1]
        for order in (1, 2):
            left = path(inner - 1e-9, order)
            right = path(inner + 1e-9, order)
            np.testing.assert_allclose(left, right, atol=1e-6)
