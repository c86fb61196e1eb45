"""trajdyn.ik and the closed forms against an independent forward kinematics.

The oracle: each link's transform written out from the ``Link`` fields as
``trajdyn.robot`` documents them (sdh ``Rz Tz Tx Rx``, mdh ``Rx Tx Rz Tz``,
urdf ``origin`` then the joint about ``axis``), multiplied here, without
``trajdyn.chain``/``trajdyn.symbolic``; for the Panda-like URDF also
Pinocchio's own parse of the file. Arms: Puma 560, UR5, Panda, the Panda-like
URDF (tests/data) and the 7-joint humanoid arm of ``benchmarks.rne`` (axes
along x, y and z, no limits). Targets are ``fkine`` of uniform joint positions
inside the limits, so every one is reachable.

A few dozen examples by default; ``TRAJDYN_PROPERTY_EXAMPLES=500`` for more.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given
from hypothesis import strategies as st
from properties import property_settings

import trajdyn as td
from benchmarks.rne import humanoid_arm
from trajdyn import _ik_compiled, models, native
from trajdyn import ik_closed_forms as cf
from trajdyn import inverse_kinematics as ikm
from trajdyn.urdf import from_urdf

DATA = Path(__file__).parents[1] / "data"
SETTINGS = property_settings(10)
TOL = 1e-6
ARMS = ("puma560", "ur5", "panda", "panda_urdf", "humanoid")


@functools.cache
def arm(name: str) -> td.Robot:
    return {
        "puma560": models.puma560,
        "ur5": models.ur5,
        "panda": models.panda,
        "panda_urdf": lambda: from_urdf(DATA / "panda_like.urdf"),
        "humanoid": humanoid_arm,
    }[name]()


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _tr(x, y, z):
    T = np.eye(4)
    T[:3, 3] = x, y, z
    return T


def _rot(axis, a):
    """Rodrigues: rotation by ``a`` about the unit ``axis``."""
    k = np.asarray(axis, float)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    T = np.eye(4)
    T[:3, :3] = np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K
    return T


def oracle(robot: td.Robot, q: np.ndarray) -> np.ndarray:
    """Tool pose(s) from the link fields, (4, 4) or (N, 4, 4) (the urdf joint about or
    along ``axis`` after ``origin``)."""
    qs = np.atleast_2d(q)
    out = []
    for row in qs:
        T = np.array(robot.base)
        for link, qi in zip(robot.links, row, strict=True):
            # revolute: theta = theta + offset + q; prismatic: d = d + offset + q
            th = link.theta + (link.offset + qi if link.revolute else 0.0)
            d = link.d + (0.0 if link.revolute else link.offset + qi)
            if link.convention == "sdh":
                T = T @ _rz(th) @ _tr(0, 0, d) @ _tr(link.a, 0, 0) @ _rx(link.alpha)
            elif link.convention == "mdh":
                T = T @ _rx(link.alpha) @ _tr(link.a, 0, 0) @ _rz(th) @ _tr(0, 0, d)
            else:
                T = (
                    T
                    @ np.array(link.origin)
                    @ _rot(link.axis, th)
                    @ _tr(*(d * np.array(link.axis)))
                )
        out.append(T @ np.array(robot.tool))
    out = np.array(out)
    return out[0] if np.ndim(q) == 1 else out


def errors(T: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position (m) and rotation-angle (rad) differences, by the oracle's own arithmetic."""
    dp = np.linalg.norm(T[..., :3, 3] - target[..., :3, 3], axis=-1)
    Rd = np.swapaxes(T[..., :3, :3], -1, -2) @ target[..., :3, :3]
    tr = np.clip((np.trace(Rd, axis1=-2, axis2=-1) - 1) / 2, -1, 1)
    # arccos loses digits near 0: the skew part gives sin(angle) there
    skew = np.stack(
        (
            Rd[..., 2, 1] - Rd[..., 1, 2],
            Rd[..., 0, 2] - Rd[..., 2, 0],
            Rd[..., 1, 0] - Rd[..., 0, 1],
        ),
        -1,
    )
    angle = np.arctan2(np.linalg.norm(skew, axis=-1) / 2, tr)
    return dp, angle


def samples(robot: td.Robot, seed: int, N: int) -> np.ndarray:
    qlim = robot.qlim
    lo = np.where(np.isfinite(qlim[:, 0]), qlim[:, 0], -np.pi)
    hi = np.where(np.isfinite(qlim[:, 1]), qlim[:, 1], np.pi)
    return np.random.default_rng(seed).uniform(lo, hi, (N, robot.n))


def inside(robot: td.Robot, q: np.ndarray) -> np.ndarray:
    qlim = robot.qlim
    return ((q >= qlim[:, 0]) & (q <= qlim[:, 1])).all(axis=-1)


def wrapped(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def joint_bound(robot: td.Robot, q: np.ndarray) -> np.ndarray:
    """How far (rad, 2-norm) two solutions of one target may lie apart on one branch.

    Both are within TOL (m and rad) of the target, so their tool poses differ by
    at most 2 sqrt(2) TOL; to first order the joints by that over the smallest
    singular value of the Jacobian. Ten times that, and never under 1e-6.
    """
    smin = np.linalg.svd(td.jacobian(robot, q), compute_uv=False)[..., -1]
    return np.maximum(10 * 2 * np.sqrt(2) * TOL / smin, 1e-6)


seeds = st.integers(0, 2**31 - 1)


# --- the numerical solver ------------------------------------------------------


@SETTINGS
@given(name=st.sampled_from(ARMS), seed=seeds)
def test_ik_reaches_sampled_targets_inside_limits(name, seed):
    robot = arm(name)
    q = samples(robot, seed, 12)
    target = oracle(robot, q)
    sol = td.ik(robot, target, seed=seed % 1000)
    assert sol.q.shape == (12, robot.n) and sol.ok.shape == (12,)
    assert sol.ok.all()
    assert inside(robot, sol.q).all()
    dp, dr = errors(oracle(robot, sol.q), target)
    assert dp.max() <= TOL and dr.max() <= TOL
    # the reported residuals are the oracle's (to round-off)
    assert np.allclose(sol.position_error, dp, atol=1e-12)
    assert np.allclose(sol.orientation_error, dr, atol=1e-9)
    assert (sol.iterations >= 0).all() and (sol.searches >= 1).all()


def test_ik_panda_urdf_against_pinocchio():
    """The URDF arm's solutions placed by Pinocchio's own parse of the file."""
    robot = arm("panda_urdf")
    model = pin.buildModelFromUrdf(str(DATA / "panda_like.urdf"))
    data = model.createData()
    frame = model.getFrameId("panda_link7")
    q = samples(robot, 3, 20)
    target = oracle(robot, q)
    sol = td.ik(robot, target)
    assert sol.ok.all()
    for qi, Ti in zip(sol.q, target, strict=True):
        pin.framesForwardKinematics(model, data, qi)
        M = data.oMf[frame]
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = M.rotation, M.translation
        dp, dr = errors(T, Ti)
        assert dp <= TOL and dr <= TOL


@SETTINGS
@given(name=st.sampled_from(("puma560", "ur5", "panda", "humanoid")), seed=seeds)
def test_compiled_and_numpy_loops_agree(name, seed):
    robot = arm(name)
    # the compiled loop is there wherever compiling is allowed (gcc is a test requirement)
    assert (_ik_compiled.module(robot) is None) == native.disabled()
    target = oracle(robot, samples(robot, seed, 6))
    a = td.ik(robot, target, seed=seed % 100)
    b = td.ik(robot, target, seed=seed % 100, compiled=False)
    assert a.ok.all() and b.ok.all()
    # the same steps from the same restarts: one solution to round-off
    assert np.abs(a.q - b.q).max() < 1e-6
    assert (a.searches == b.searches).all()


@SETTINGS
@given(name=st.sampled_from(("puma560", "ur5")), seed=seeds)
def test_ik_from_q0_nearby_returns_its_configuration(name, seed):
    """A 6-joint arm's solutions are isolated: from q0 near q the solver stays on q's."""
    robot = arm(name)
    q = samples(robot, seed, 8)
    lo, hi = robot.qlim[:, 0], robot.qlim[:, 1]
    q = np.clip(q, lo + 0.05, hi - 0.05)
    # isolated solutions: away from singular configurations (near one, q0's basin of
    # attraction can hold another solution within 0.03 rad)
    smin = np.linalg.svd(td.jacobian(robot, q), compute_uv=False)[:, -1]
    q = q[smin > 0.02]
    q0 = q + np.random.default_rng(seed).uniform(-0.03, 0.03, q.shape)
    if not len(q):
        return
    sol = td.ik(robot, oracle(robot, q), q0=q0)
    assert sol.ok.all() and (sol.searches == 1).all()
    # q's configuration, not another branch
    assert (np.linalg.norm(sol.q - q, axis=1) <= joint_bound(robot, q)).all()


def test_ik_whole_turns_nearest_q0():
    robot = arm("ur5")  # +-2 pi: every angle has two representatives inside the limits
    q = np.array([0.3, -1.2, 1.1, -0.4, 1.3, 0.2])
    for turns in ((-1, 0, 0, 1, 0, -1), (0, 0, 0, 1, 0, 0)):
        q0 = q + 2 * np.pi * np.array(turns)
        sol = td.ik(robot, oracle(robot, q), q0=q0)
        assert sol.ok
        assert np.abs(sol.q - q0).max() < 1e-5


def test_ik_redundant_from_q0_stays_near():
    robot = arm("panda")
    q = np.clip(samples(robot, 5, 20), robot.qlim[:, 0] + 0.1, robot.qlim[:, 1] - 0.1)
    q0 = q + np.random.default_rng(6).uniform(-0.02, 0.02, q.shape)
    sol = td.ik(robot, oracle(robot, q), q0=q0)
    assert sol.ok.all()
    # on the self-motion manifold: no farther from q0 than the sampled solution, nearly
    assert (np.linalg.norm(sol.q - q0, axis=1) <= np.linalg.norm(q - q0, axis=1) + 1e-3).all()


def test_ik_shapes_single_and_batch():
    robot = arm("panda")
    q = samples(robot, 1, 3)
    T = oracle(robot, q)
    one = td.ik(robot, T[1])
    assert one.q.shape == (7,) and isinstance(one.ok, bool)
    assert isinstance(one.position_error, float) and isinstance(one.iterations, int)
    batch = td.ik(robot, T)
    # one set of restarts per seed: a target's answer does not depend on its batch
    assert np.array_equal(batch.q[1], one.q)
    assert td.ik(robot, T, q0=q[0]).q.shape == (3, 7)
    assert td.ik(robot, T, q0=q).q.shape == (3, 7)
    with pytest.raises(ValueError, match="q0"):
        td.ik(robot, T, q0=q[:2])
    assert td.ik(robot, T[None, 0]).q.shape == (1, 7)


def test_ik_tool_offset_and_position_only():
    robot = arm("ur5")
    tool = np.eye(4)
    tool[:3, :3] = _rot((0, 1, 0), 0.4)[:3, :3]
    tool[:3, 3] = (0.05, -0.02, 0.15)
    q = samples(robot, 2, 10)
    target = oracle(robot, q) @ tool
    sol = td.ik(robot, target, tool=tool)
    assert sol.ok.all()
    dp, dr = errors(oracle(robot, sol.q) @ tool, target)
    assert dp.max() <= TOL and dr.max() <= TOL
    for compiled in (True, False):
        pos = td.ik(robot, target, tool=tool, position_only=True, compiled=compiled)
        assert pos.ok.all()
        dp, _ = errors(oracle(robot, pos.q) @ tool, target)
        assert dp.max() <= TOL


def test_unreachable_in_a_batch_and_strict():
    robot = arm("puma560")
    target = oracle(robot, samples(robot, 4, 3))
    target[1, :3, 3] = (3.0, 0.0, 0.5)  # ~2.2 m beyond reach
    sol = td.ik(robot, target)
    assert sol.ok.tolist() == [True, False, True]
    assert sol.position_error[1] > 1.5
    assert inside(robot, sol.q).all()
    dp, dr = errors(oracle(robot, sol.q[1]), target[1])
    assert np.isclose(sol.position_error[1], dp) and np.isclose(sol.orientation_error[1], dr)
    with pytest.raises(td.IKError, match=r"target: .*position residual 2\.\d+ m") as info:
        td.ik(robot, target[1], searches=5, strict=True)
    assert isinstance(info.value, ValueError)
    with pytest.raises(td.IKError, match=r"target\[1\]"):
        td.ik(robot, target, strict=True)


def _scaled(T):
    out = T.copy()
    out[:3, :3] *= 1.01
    return out


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda T: T[:3], r"target: expected shape \(4, 4\) or \(N, 4, 4\)"),
        (lambda T: _scaled(T), "target: .*orthonormal"),
        (lambda T: np.diag([1.0, 1, -1, 1]) @ T, "target: .*determinant -1"),
        (lambda T: np.where(np.eye(4, dtype=bool), np.nan, T), "target: contains NaN"),
        (lambda T: T + np.array([[0, 0, 0, 0]] * 3 + [[0, 0, 0.1, 0]]), r"target: last row"),
        (lambda T: np.stack((T, _scaled(T))), r"target\[1\]: .*orthonormal"),
        (lambda T: "pose", "target: expected numbers"),
    ],
)
def test_bad_target(make, match):
    robot = arm("ur5")
    T = oracle(robot, np.zeros(6))
    with pytest.raises(ValueError, match=match):
        td.ik(robot, make(T))


def test_bad_options():
    robot = arm("ur5")
    T = oracle(robot, np.zeros(6))
    for kwargs, match in (
        ({"tol": 0}, "tol"),
        ({"tol_orientation": -1}, "tol_orientation"),
        ({"iterations": 0}, "iterations"),
        ({"searches": 1.5}, "searches"),
        ({"tool": np.eye(3)}, "tool"),
        ({"tool": 2 * np.eye(4)}, "tool"),
        ({"q0": np.zeros(5)}, "q0"),
        ({"q0": [np.nan] * 6}, "q0"),
        ({"library": -1}, "library"),
        ({"threads": 0}, "threads"),
        ({"threads": 1.5}, "threads"),
    ):
        with pytest.raises(ValueError, match=match):
            td.ik(robot, T, **kwargs)


# --- the closed forms ----------------------------------------------------------


def _branch_labels(robot: td.Robot, q: np.ndarray) -> tuple[str, str, str]:
    """The branch of q from the geometry, by the oracle: shoulder by the wrist's
    side of the shoulder axis, elbow by the elbow against the shoulder-wrist line,
    wrist by the sign of sin q5."""
    kind = cf.geometry(robot)
    F = [np.array(robot.base)]
    for link, qi in zip(robot.links, q, strict=True):
        F.append(F[-1] @ _rz(qi) @ _tr(0, 0, link.d) @ _tr(link.a, 0, 0) @ _rx(link.alpha))
    q1 = q[0]
    along = np.array([np.cos(q1), np.sin(q1), 0.0])  # frame 1's x axis
    shoulder_pt, elbow_pt = F[1][:3, 3], F[2][:3, 3]
    wrist_pt = F[4][:3, 3]  # Puma: the wrist centre; UR: frame 4's origin, in the arm plane
    h_e, z_e = (elbow_pt - shoulder_pt) @ along, elbow_pt[2] - shoulder_pt[2]
    h_w, z_w = (wrist_pt - shoulder_pt) @ along, wrist_pt[2] - shoulder_pt[2]
    above = (z_e * h_w - h_e * z_w) * np.sign(h_w) > 0
    if kind == "puma":
        right = h_w >= 0
    else:  # UR: the wrist's lateral side of the shoulder, as q1 - psi
        p5 = F[5][:3, 3]
        psi = np.arctan2(p5[1], p5[0])
        right = np.cos(q1 - psi) >= 0
    return (
        "right" if right else "left",
        "up" if above else "down",
        "noflip" if np.sin(q[4]) >= 0 else "flip",
    )


@SETTINGS
@given(name=st.sampled_from(("puma560", "ur5")), seed=seeds)
def test_closed_form_every_branch_against_oracle(name, seed):
    robot = arm(name)
    q = samples(robot, seed, 6)
    target = oracle(robot, q)
    sol = cf.ik_branches(robot, target)
    assert sol.q.shape == (6, 8, 6) and sol.ok.shape == (6, 8)
    for k in range(6):
        T8 = oracle(robot, sol.q[k])
        dp, dr = errors(T8, np.broadcast_to(target[k], (8, 4, 4)))
        reach = (dp <= 1e-9) & (dr <= 1e-9)
        assert np.array_equal(sol.ok[k], reach & inside(robot, sol.q[k]))
        # the sampled configuration is one of the branches, with its own label
        d = np.abs(wrapped(sol.q[k] - q[k])).max(axis=1)
        j = int(np.argmin(d))
        assert d[j] < 1e-8
        assert sol.branches[j] == _branch_labels(robot, q[k])
        # and every reaching branch carries the label of its geometry
        for b in np.flatnonzero(reach):
            assert sol.branches[b] == _branch_labels(robot, sol.q[k, b])


@SETTINGS
@given(name=st.sampled_from(("puma560", "ur5")), seed=seeds)
def test_closed_form_matches_numerical_solver(name, seed):
    robot = arm(name)
    target = oracle(robot, samples(robot, seed, 8))
    num = td.ik(robot, target, seed=seed % 100)
    sol = cf.ik_branches(robot, target)
    assert num.ok.all()
    for k in range(8):
        # the numerical answer is one of the closed-form branches
        d = np.linalg.norm(wrapped(sol.q[k] - num.q[k]), axis=1)
        assert d.min() <= joint_bound(robot, num.q[k])
        assert sol.ok[k, np.argmin(d)]
    # and the closed form picked by the numerical answer's branch and q0 is it
    for k in range(8):
        one = cf.ik_closed_form(robot, target[k], q0=num.q[k])
        assert one.ok
        assert np.linalg.norm(one.q - num.q[k]) <= joint_bound(robot, num.q[k])


def test_closed_form_branch_selection_and_errors():
    robot = arm("puma560")
    q = np.array([0.4, 0.6, -0.9, 0.5, 0.8, -0.3])
    T = oracle(robot, q)
    allb = cf.ik_branches(robot, T)
    for j, (s, e, w) in enumerate(cf.BRANCHES):
        one = cf.ik_closed_form(robot, T, shoulder=s, elbow=e, wrist=w)
        assert one.ok == bool(allb.ok[j])
        if one.ok:
            assert np.allclose(one.q, allb.q[j])
            assert _branch_labels(robot, one.q) == (s, e, w)
    ups = cf.ik_closed_form(robot, np.stack((T, T)), elbow="up")
    assert ups.q.shape == (2, 6) and ups.ok.all()
    near = cf.ik_closed_form(robot, T, q0=q + 0.01)
    assert np.abs(near.q - q).max() < 1e-9
    far = T.copy()
    far[:3, 3] = (2.0, 0.0, 0.6)
    res = cf.ik_closed_form(robot, far)
    assert not res.ok and res.position_error > 0.5
    with pytest.raises(td.IKError, match="position residual"):
        cf.ik_closed_form(robot, far, strict=True)
    with pytest.raises(ValueError, match="elbow"):
        cf.ik_closed_form(robot, T, elbow="sideways")
    with pytest.raises(ValueError, match="robot: 'Panda'"):
        cf.ik_branches(arm("panda"), T)
    with pytest.raises(ValueError, match="target"):
        cf.ik_branches(robot, T[:3])


def test_closed_form_with_base_tool_and_offsets():
    """The forms hold for the parameters, not only the built-in numbers."""
    import dataclasses

    base = _tr(0.1, -0.2, 0.3) @ _rz(0.7)
    flange = _tr(0.0, 0.01, 0.12) @ _rx(0.3)
    for name in ("puma560", "ur5"):
        r0 = arm(name)
        links = tuple(
            dataclasses.replace(link, offset=off)
            for link, off in zip(r0.links, (0.1, -0.2, 0.3, 0.0, 0.25, -0.5), strict=True)
        )
        robot = dataclasses.replace(r0, links=links, base=base, tool=flange)
        q = samples(robot, 9, 10)
        target = oracle(robot, q)
        # an extra tool: the targets are fkine(q) @ tool
        sol = cf.ik_branches(robot, target @ _tr(0, 0, 0.05), tool=_tr(0, 0, 0.05))
        for k in range(10):
            d = np.abs(wrapped(sol.q[k] - q[k])).max(axis=1)
            assert d.min() < 1e-8 and sol.ok[k, np.argmin(d)]


def test_closed_form_wrist_singularity():
    for name in ("puma560", "ur5"):
        robot = arm(name)
        q = np.array([0.3, 0.5, -0.7, 0.4, 0.0, 0.6])
        T = oracle(robot, q)
        sol = cf.ik_branches(robot, T, q0=q)
        dp, dr = errors(oracle(robot, sol.q), np.broadcast_to(T, (8, 4, 4)))
        reach = (dp <= 1e-9) & (dr <= 1e-9)
        assert reach.any()
        assert np.all(np.isfinite(sol.q))


def test_threads_share_nothing():
    """The compiled loop releases the GIL: two threads at once give the serial answers."""
    from concurrent.futures import ThreadPoolExecutor

    robot = arm("panda")
    targets = [oracle(robot, samples(robot, k, 40)) for k in (11, 12)]
    serial = [td.ik(robot, T).q for T in targets]
    with ThreadPoolExecutor(2) as pool:
        threaded = list(pool.map(lambda T: td.ik(robot, T).q, targets))
    for a, b in zip(serial, threaded, strict=True):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("compiled", [True, False])
def test_threads_option_gives_the_serial_answers(compiled):
    """A batch split over threads (chunks of 32 targets, taken as the threads finish)
    returns what one thread returns, target for target, bit for bit."""
    robot = arm("panda")
    q = samples(robot, 21, 150)
    target = oracle(robot, q)
    q0 = np.clip(q + 0.3, robot.qlim[:, 0], robot.qlim[:, 1])
    plain = td.ik(robot, target, threads=1, compiled=compiled)
    for kwargs in ({}, {"q0": q0}, {"position_only": True}):
        one = td.ik(robot, target, threads=1, compiled=compiled, **kwargs)
        assert one.ok.all()
        for threads in (2, 3, None):
            many = td.ik(robot, target, threads=threads, compiled=compiled, **kwargs)
            for field in ("q", "ok", "position_error", "orientation_error", "iterations"):
                assert np.array_equal(getattr(many, field), getattr(one, field)), field
            assert np.array_equal(many.searches, one.searches)
    # and a target's answer does not depend on its neighbours in the batch
    part = td.ik(robot, target[37:91], threads=2, compiled=compiled)
    assert np.array_equal(part.searches, plain.searches[37:91])
    assert np.abs(part.q - plain.q[37:91]).max() <= (0.0 if compiled else 1e-12)


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_library_nearest_against_brute_force(name):
    """The library entries tried first are the nearest in |dp|^2 + w^2 |R* - R|_F^2,
    recomputed here from the oracle's poses of the library configurations."""
    robot = arm(name)
    lib_q, lib_F, wr = ikm._library(robot, 0, 256, None, False)
    target = oracle(robot, samples(robot, 31, 40))
    got = ikm._nearest(lib_F, 8, wr, target)
    P = oracle(robot, lib_q)
    p = P[:, :3, 3]
    assert np.isclose(wr, 0.3 * np.sqrt(((p - p.mean(0)) ** 2).sum(1).mean()))
    for k in range(len(target)):
        d = ((P[:, :3, 3] - target[k, :3, 3]) ** 2).sum(1)
        d += wr**2 * ((P[:, :3, :3] - target[k, :3, :3]) ** 2).sum(axis=(1, 2))
        assert got[k].tolist() == np.argsort(d, kind="stable")[:8].tolist()


@pytest.mark.parametrize("compiled", [True, False])
def test_search_starts_at_the_nearest_library_entry(compiled):
    """A target that is the tool pose of a library configuration is solved there at once:
    no step, one search, that configuration (the compiled loop's own nearest search)."""
    robot = arm("panda")
    lib_q = ikm._library_q(robot, 0, 256)
    pick = [3, 100, 255]
    sol = td.ik(robot, oracle(robot, lib_q[pick]), compiled=compiled)
    assert sol.ok.all() and (sol.iterations == 0).all() and (sol.searches == 1).all()
    assert np.array_equal(sol.q, lib_q[pick])
    one = td.ik(robot, oracle(robot, lib_q[100]), compiled=compiled)  # solve1 when compiled
    assert one.iterations == 0 and np.array_equal(one.q, lib_q[100])
    # another seed draws another library; library=0 starts at random configurations only
    for kwargs in ({"seed": 5}, {"library": 0}):
        other = td.ik(robot, oracle(robot, lib_q[pick]), compiled=compiled, **kwargs)
        assert other.ok.all() and (other.iterations > 0).all()


@SETTINGS
@given(seed=seeds)
def test_library_and_leave_rule_cut_the_steps_on_the_panda(seed):
    """On FK-sampled Panda targets the library's starts take fewer steps than random
    starts alone, and every answer still reaches its target inside the limits."""
    robot = arm("panda")
    target = oracle(robot, samples(robot, seed, 60))
    lib = td.ik(robot, target)
    bare = td.ik(robot, target, library=0)
    assert lib.ok.all() and bare.ok.all() and inside(robot, lib.q).all()
    dp, dr = errors(oracle(robot, lib.q), target)
    assert dp.max() <= TOL and dr.max() <= TOL
    assert lib.iterations.sum() < bare.iterations.sum()


def test_position_only_with_prismatic_and_continuous_joints():
    """A 4-joint URDF arm (a prismatic and a continuous joint) reaches sampled tool points."""
    robot = from_urdf(DATA / "testbot.urdf", tool="tool0")
    assert [x.joint for x in robot.links].count("prismatic") == 1
    assert not np.isfinite(robot.qlim[1]).any()  # the continuous joint
    q = samples(robot, 8, 30)
    target = oracle(robot, q)
    for compiled in (True, False):
        sol = td.ik(robot, target, position_only=True, compiled=compiled)
        assert sol.ok.all() and inside(robot, sol.q).all()
        dp, _ = errors(oracle(robot, sol.q), target)
        assert dp.max() <= TOL
        assert (np.abs(sol.q[:, 1]) <= np.pi).all()  # the continuous joint wrapped
