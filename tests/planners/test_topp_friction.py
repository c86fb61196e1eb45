"""time_optimal on the Puma 560 with its viscous and Coulomb friction against toppra's own
solver on the same rows, and the torque rows at a velocity reversal against trajdyn.rne.

The reference for the durations is ``solver="seidel"``: toppra's ``TOPPRA`` (an LP per
stage) on the same gridpoints and constraint rows, unverified. Ours may differ only
where it is more conservative than the rows need: where its viscous tangents are
taken (at most +0.05 %) and, verified, the margin it keeps inside the limits and
its local repairs (at most +0.1 %).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from properties import property_settings

import planners
import trajdyn
from planners import InfeasibleError, JointPath, Limits, time_optimal
from planners.topp import second_order
from planners.topp.coefficients import torque_coefficients, with_crossings
from planners.topp.grid import make_gridpoints
from trajdyn import models

PUMA = models.puma560()
RATIO = 1.0005  # ours / toppra's solver on the same rows
# verified: also the margin kept inside the torque limits (a share of each row's
# headroom) and the local repairs of what still overshoots between gridpoints
RATIO_VERIFIED = 1.001

# cases of a 240-case sweep (benchmarks-style random Puma problems); the comments give
# ours / seidel as measured before the viscous tangent passes and margins changed
CASES = {
    # 4 waypoints: the tangent pass took x0 from the auto grid's coarse first pass,
    # linear between its points; near the end it was 12 % below the fine one (+0.099 %)
    "coarse_tangent": (
        [
            [0.1177, -0.0337, -3.2927, -0.9946, -0.5168, 2.267],
            [-1.2216, 0.6312, -2.2315, 1.3574, 0.7665, 3.1905],
            [1.6574, 3.2221, -1.1065, -0.4854, 1.0611, -2.3735],
            [1.3498, 0.9539, -2.3681, 0.7397, 0.8694, -2.8843],
        ],
        [0.6156, 1.1397, 1.3785, 1.9139, 1.1112, 0.7705],
        [20.8376, 14.0496, 4.4738, 13.1876, 23.6959, 12.9474],
        [28.1843, 74.6586, 18.3247, 1.3857, 1.1433, 1.3341],
    ),
    # joint 5 at rest needs 99.8 % of its limit: a margin of 1e-4 of the limit took 4 %
    # of what is left for motion (verified: +0.94 %)
    "near_static": (
        [
            [-0.5365, 2.1391, -1.0573, -0.6615, -1.119, -0.0457],
            [-0.5131, 1.082, -1.4491, 1.5084, -1.1403, -3.1045],
        ],
        [1.025, 2.0361, 1.6086, 2.3234, 2.2034, 2.0171],
        [28.0523, 5.621, 21.9171, 5.3349, 2.5668, 7.4706],
        [26.5892, 52.3348, 16.0821, 2.3908, 1.042, 2.6144],
    ),
}


def _case(name: str) -> tuple[np.ndarray, Limits]:
    W, v, a, t = CASES[name]
    return np.array(W), Limits(velocity=v, acceleration=a, torque=t)


def _seidel(W, lim, gridpoints, **kw):
    return time_optimal(PUMA, W, lim, verify=False, solver="seidel", gridpoints=gridpoints, **kw)


@pytest.mark.parametrize("name", sorted(CASES))
def test_duration_within_five_hundredths_of_a_percent_of_toppras_solver(name):
    W, lim = _case(name)
    for verify in (False, True):
        ours = time_optimal(PUMA, W, lim, verify=verify)
        ref = _seidel(W, lim, np.array(ours.info["gridpoints"]))
        bound = RATIO_VERIFIED if verify else RATIO
        assert ours.duration / ref.duration <= bound, (verify, ours.duration, ref.duration)
        if verify:
            rep = planners.check(PUMA, ours, lim)
            assert rep.ok, str(rep)
            assert np.max(rep.utilisation["torque"]) <= 1.0  # the limit itself, not its tolerance


def test_viscous_tangent_passes_reach_their_fixed_point(monkeypatch):
    # heavy viscous friction (torque limits near what the kinematic plan needs): one
    # tangent pass at the frictionless profile was 40 % slower than the tangents'
    # fixed point; the reference iterates toppra's solver to it (no early stop)
    W = np.array(
        [
            [-0.6456, 1.0676, -2.8486, -0.7498, 1.2984, 0.2561],
            [-2.0924, 0.0716, -3.1915, -0.8339, 1.0177, -3.713],
            [1.5901, 2.1698, -0.5871, 0.3023, 1.2701, -1.2042],
        ]
    )
    lim = Limits(
        velocity=[1.655, 2.2087, 2.6749, 1.4507, 1.4082, 1.4455],
        acceleration=[28.0175, 22.8015, 13.3758, 8.655, 2.8026, 14.7176],
        torque=[94.9041, 97.6625, 28.2752, 2.0324, 1.0434, 1.7616],
    )
    ours = time_optimal(PUMA, W, lim, verify=False)
    gp = np.array(ours.info["gridpoints"])
    monkeypatch.setattr(second_order, "VISCOUS_GAP", 0.0, raising=False)
    ref = _seidel(W, lim, gp, viscous_passes=30)
    assert ours.duration / ref.duration <= RATIO, (ours.duration, ref.duration)
    one = time_optimal(PUMA, W, lim, verify=False, gridpoints=gp, viscous_passes=1)
    assert one.duration > ours.duration  # the case needs more than one pass


def test_torque_rows_at_a_reversal_are_the_one_sided_torques():
    # joint 2 goes 0.3 -> 0.9 -> 0.2: its velocity changes sign inside the path; each
    # gridpoint's rows leaving it carry the friction of the motion on the interval after
    # it, the rows arriving the friction of the interval before (trajdyn.rne at a
    # vanishing velocity of that direction: gravity and Coulomb friction only)
    W = np.array([[0.0, 0.3, -0.5, 0.0, 0.2, 0.0], [0.8, 0.9, -1.2, 0.5, -0.4, 1.0],
                  [1.5, 0.2, -0.3, -0.6, 0.6, 2.0]])  # fmt: skip
    path = JointPath(W)
    gp = with_crossings(path, make_gridpoints(path, 60))
    coef = torque_coefficients(PUMA, path, gp)
    ps = path(gp, 1)
    k = np.flatnonzero(np.abs(ps[:, 1]) < 1e-9)
    assert k.size == 1 and 0 < k[0] < gp.size - 1  # the crossing is a gridpoint
    mid = path((gp[:-1] + gp[1:]) / 2, 1)  # the direction of motion on each interval
    q = path(gp, 0)
    zero = np.zeros_like(q[:-1])
    leaving = trajdyn.rne(PUMA, q[:-1], 1e-12 * mid, zero)
    arriving = trajdyn.rne(PUMA, q[1:], 1e-12 * mid, zero)
    for key in ("c_hi", "c_lo"):
        np.testing.assert_allclose(coef[key][:-1], leaving, rtol=0, atol=1e-9)
        np.testing.assert_allclose(coef[key + "_in"][1:], arriving, rtol=0, atol=1e-9)
    # at the reversal the two sides differ by joint 2's two Coulomb torques
    i = int(k[0])
    tiny = np.full(6, 1e-300)
    jump = trajdyn.friction(PUMA, tiny)[1] - trajdyn.friction(PUMA, -tiny)[1]
    assert abs(coef["c_hi"][i, 1] - coef["c_hi_in"][i, 1]) == pytest.approx(jump, rel=1e-9)
    # and the plan through it holds the limits exactly verified
    lim = Limits(velocity=np.full(6, 4.0), acceleration=np.full(6, 60.0),
                 torque=[97.6, 186.4, 89.4, 24.2, 20.1, 21.3])  # fmt: skip
    tr = time_optimal(PUMA, path, lim)
    assert planners.check(PUMA, tr, lim).ok


@property_settings(6, HealthCheck.filter_too_much)
@given(seed=st.integers(0, 2**32 - 1), scale=st.floats(0.3, 1.5))
def test_random_puma_cases_within_five_hundredths_of_a_percent(seed, scale):
    """Random waypoints inside the joint limits, random velocity and acceleration limits,
    torque limits ``scale`` x the peak of the kinematic plan (Pinocchio-free: trajdyn.rne
    with friction); ours unverified and verified against toppra's solver on the same
    rows; the verified plan passes ``planners.check``."""
    rng = np.random.default_rng(seed)
    ql = np.asarray(PUMA.qlim, dtype=float)
    W = ql[:, 0] + (ql[:, 1] - ql[:, 0]) * rng.uniform(0.1, 0.9, (int(rng.integers(2, 5)), 6))
    vel, acc = rng.uniform(0.5, 3.0, 6), rng.uniform(2.0, 30.0, 6)
    try:
        kin = time_optimal(PUMA, W, Limits(velocity=vel, acceleration=acc), gridpoints=40)
        s = kin.sample(np.linspace(0.0, kin.duration, 2000))
        need = np.max(np.abs(trajdyn.rne(PUMA, s.q, s.qd, s.qdd)), axis=0)
        lim = Limits(velocity=vel, acceleration=acc, torque=scale * np.maximum(need, 1e-3))
        ours = time_optimal(PUMA, W, lim, verify=False)
        verified = time_optimal(PUMA, W, lim)
    except InfeasibleError:  # the spline leaves the joint range, or gravity and
        assume(False)  # Coulomb friction alone exceed a torque limit
    ref = _seidel(W, lim, np.array(ours.info["gridpoints"]))
    assert ours.duration / ref.duration <= RATIO
    ref_v = _seidel(W, lim, np.array(verified.info["gridpoints"]))
    assert verified.duration / ref_v.duration <= RATIO_VERIFIED
    assert planners.check(PUMA, verified, lim).ok


@given(seed=st.integers(0, 2**32 - 1), N=st.integers(1, 60), n=st.integers(1, 7))
@settings(max_examples=60, deadline=None)
def test_compiled_between_equals_numpy(seed, N, n):
    """The velocity bounds inside intervals (``second_order._between``): C and NumPy
    agree to round-off, infinite bounds (p' = 0) and tightened limits included."""
    from planners.topp import passes

    if passes.compiled_passes() is None:
        pytest.skip("no compiled passes (no C compiler, or TRAJDYN_NO_COMPILE set)")
    rng = np.random.default_rng(seed)
    xm = rng.uniform(0.1, 5.0, N + 1)
    xm[rng.random(N + 1) < 0.15] = np.inf
    ps_in = rng.normal(size=(N, 3, n))
    ps_in[rng.random((N, 3, n)) < 0.1] = 0.0
    vb = (-rng.uniform(0.5, 3.0, n), rng.uniform(0.5, 3.0, n))
    fv = rng.uniform(0.9, 1.0, (N + 1, n)) if seed % 2 else None
    outs = [second_order._between(xm, ps_in, vb, fv, 1 - 1e-4, compiled=c) for c in (True, False)]
    np.testing.assert_allclose(outs[0], outs[1], rtol=1e-12, atol=0)


@given(seed=st.integers(0, 2**32 - 1), N1=st.integers(1, 60), n=st.integers(1, 7))
@settings(max_examples=60, deadline=None)
def test_compiled_xmax_equals_numpy(seed, N1, n):
    """The velocity limit on x = sd^2 at the gridpoints (``second_order._xmax``): C and
    NumPy bit for bit, with p' = 0 (no bound), NaN, infinite limits and per-gridpoint
    (tightened) bounds."""
    from planners.topp import passes

    if passes.compiled_passes() is None:
        pytest.skip("no compiled passes (no C compiler, or TRAJDYN_NO_COMPILE set)")
    rng = np.random.default_rng(seed)
    ps = rng.normal(size=(N1, n))
    ps[rng.random((N1, n)) < 0.3] = 0.0
    if seed % 5 == 0:
        ps[rng.integers(N1), rng.integers(n)] = np.nan
    lo, hi = -rng.uniform(0.1, 3.0, n), rng.uniform(0.1, 3.0, n)
    if seed % 2:
        lo, hi = lo * rng.uniform(0.5, 1.0, (N1, n)), hi * rng.uniform(0.5, 1.0, (N1, n))
    if seed % 3 == 0:
        hi = np.where(rng.random(hi.shape) < 0.3, np.inf, hi)
    a = second_order._xmax(ps, (lo, hi), compiled=True)
    b = second_order._xmax(ps, (lo, hi), compiled=False)
    np.testing.assert_array_equal(a, b)


@given(seed=st.integers(0, 2**32 - 1), N1=st.integers(2, 60), n=st.integers(1, 7))
@settings(max_examples=60, deadline=None)
def test_compiled_coulomb_sides_equal_numpy(seed, N1, n):
    """The one-sided constant terms at the gridpoints (``coefficients._coulomb_sides``):
    C and NumPy bit for bit, with p' exactly zero, at round-off (1e-12) and NaN, and
    asymmetric or NaN Coulomb sides."""
    from planners.topp import passes
    from planners.topp.coefficients import _coulomb_sides

    if passes.compiled_passes() is None:
        pytest.skip("no compiled passes (no C compiler, or TRAJDYN_NO_COMPILE set)")
    rng = np.random.default_rng(seed)
    ps = rng.normal(size=(N1, n))
    ps[rng.random((N1, n)) < 0.2] = 0.0
    ps[rng.random((N1, n)) < 0.1] *= 1e-12
    if seed % 5 == 0:
        ps[rng.integers(N1), rng.integers(n)] = np.nan
    raw = {"ps": ps, "G": rng.normal(size=(N1, n)), "coulomb": rng.normal(size=(N1, n))}
    sides = (rng.normal(size=n), -np.abs(rng.normal(size=n)))
    if seed % 7 == 0:
        sides[0][0] = np.nan
    a = _coulomb_sides(PUMA, raw, sides, compiled=True)
    b = _coulomb_sides(PUMA, raw, sides, compiled=False)
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


@given(seed=st.integers(0, 2**32 - 1), N1=st.integers(2, 60), n=st.integers(1, 7))
@settings(max_examples=60, deadline=None)
def test_compiled_torque_rows_equal_numpy(seed, N1, n):
    """The torque rows of a pass (``second_order._torque_rows``, one C call) against the
    NumPy they stand for (``_torque_margin``, ``_viscous_rows``, less the constant
    terms) bit for bit: first pass and viscous tangents, with and without a margin and
    a chord, limits the same everywhere or tightened per gridpoint, NaN included."""
    from planners.topp import passes

    if passes.compiled_passes() is None:
        pytest.skip("no compiled passes (no C compiler, or TRAJDYN_NO_COMPILE set)")
    rng = np.random.default_rng(seed)
    g = lambda: rng.normal(size=(N1, n))  # noqa: E731
    coef = {"a": g(), "b": g(), "c_hi": g(), "c_lo": g(), "beta": g()}
    coef["beta"][rng.random((N1, n)) < 0.2] = 0.0
    coef["c_hi_in"] = coef["c_hi"] + rng.uniform(0, 0.5, (N1, n)) * (seed % 2)
    coef["c_lo_in"] = coef["c_lo"] - rng.uniform(0, 0.5, (N1, n)) * (seed % 2)
    if seed % 5 == 0:
        coef["c_hi"][rng.integers(N1), rng.integers(n)] = np.nan
    lo, hi = -rng.uniform(1.0, 3.0, n), rng.uniform(1.0, 3.0, n)
    if seed % 3 == 0:  # tightened at some gridpoints
        f = rng.uniform(0.5, 1.0, (N1, n))
        lo, hi = lo * f, hi * f
    margin = 0.0 if seed % 7 == 0 else 1e-4
    x0 = None if seed % 4 == 0 else rng.uniform(1e-6, 4.0, N1)
    xmax = rng.uniform(4.0, 9.0, N1)
    if seed % 6 == 1:
        xmax[rng.integers(N1)] = np.inf  # no chord
    got = second_order._torque_rows(coef, lo, hi, margin, x0, xmax)
    tlo, thi = second_order._torque_margin(lo, hi, coef, margin)
    b_up, b_lo, c_up, c_lo, c_up_in, c_lo_in = second_order._viscous_rows(coef, x0, xmax)
    want = (tlo - c_lo, thi - c_up, tlo - c_lo_in, thi - c_up_in)
    for a, b in zip(got[2:], want, strict=True):
        np.testing.assert_array_equal(a, b)
    if x0 is None:
        assert got[:2] == (None, None)
    else:
        np.testing.assert_array_equal(got[0], b_up)
        np.testing.assert_array_equal(got[1], b_lo)


@given(
    ss=st.lists(st.integers(-20, 20), max_size=30, unique=True),
    v=st.lists(st.integers(-25, 25), max_size=30),
)
@settings(max_examples=60, deadline=None)
def test_in_sorted_is_numpys_isin(ss, v):
    from planners.topp.timelaw import in_sorted

    ss_a, v_a = np.sort(np.array(ss, dtype=float)), np.array(v, dtype=float)
    assert np.array_equal(in_sorted(v_a, ss_a), np.isin(v_a, ss_a))
