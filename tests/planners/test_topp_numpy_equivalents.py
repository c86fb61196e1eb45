"""The planner's own forms of NumPy and scipy operations against the originals, bit for
bit: ``make_gridpoints``' linspace, ``sorted_union`` (``np.union1d``) and
``exact_rest``'s hold piece (its value is ``pp(T)`` as scipy evaluates it)."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from properties import property_settings
from scipy.interpolate import PPoly

from planners.topp.grid import _linspace
from planners.topp.timelaw import sorted_union
from planners.trajectory import exact_rest


@property_settings(60)
@given(
    s0=st.floats(-1e3, 1e3),
    span=st.one_of(st.just(0.0), st.floats(1e-300, 1e4)),
    N=st.integers(2, 5000),
)
def test_linspace_equals_numpy(s0, span, N):
    s1 = s0 + span
    want = np.linspace(s0, s1, N)
    got = _linspace(s0, s1, N)
    assert got.dtype == want.dtype and np.array_equal(got, want)


@property_settings(60)
@given(seed=st.integers(0, 2**32 - 1), na=st.integers(1, 300), nb=st.integers(0, 20))
def test_sorted_union_equals_union1d(seed, na, nb):
    rng = np.random.default_rng(seed)
    a = np.sort(rng.uniform(-1.0, 1.0, na))
    b = np.concatenate([rng.uniform(-1.0, 1.0, nb), a[rng.integers(0, na, 3)]])
    want = np.union1d(a, b)
    got = sorted_union(a, b)
    assert got.dtype == want.dtype and np.array_equal(got, want)


@property_settings(60)
@given(
    seed=st.integers(0, 2**32 - 1),
    deg=st.integers(1, 15),
    P=st.integers(1, 5),
    n=st.integers(1, 7),
)
def test_exact_rest_hold_is_scipy_end_value(seed, deg, P, n):
    rng = np.random.default_rng(seed)
    c = rng.standard_normal((deg + 1, P, n)) * 10.0 ** rng.uniform(-3, 3, (deg + 1, 1, 1))
    x = np.concatenate([[0.0], np.cumsum(rng.uniform(1e-3, 2.0, P))])
    pp = PPoly(c, x)
    T = x[-1]
    for start in (True, False):
        out = exact_rest(pp, start=start, end=True)
        assert out.x.size == x.size + 1 and out.x[-1] > T
        if start:
            c[-2, 0] = 0.0  # the start velocity zeroed, as exact_rest does
        want = PPoly(c[:, -1:], x[-2:])(T)  # scipy's own evaluation at T
        assert np.array_equal(out.c[-1, -1], want)
        assert np.array_equal(out.c[:-1, -1], np.zeros((deg, n)))
        assert np.array_equal(out(T), want) and np.array_equal(out(T, 1), np.zeros(n))
        assert np.array_equal(out.c[:, :-1], c)
        c = np.asarray(pp.c).copy()
