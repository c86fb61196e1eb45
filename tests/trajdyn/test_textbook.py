"""The textbook's worked examples and closed forms (shared/reference/textbook.md)."""

import numpy as np
import pytest

import trajdyn as td
from trajdyn import examples
from trajdyn.models import planar2r, planar3r, puma560


def test_example1_puma560_forward_dynamics():
    q = np.deg2rad([-60, 90, 30, 0, 0, 0])
    qdd = td.accel(puma560(), q, np.zeros(6), np.ones(6))
    book = [0.6697, 2.1099, 8.8318, 5.1985, 5.8652, 5.1509]
    np.testing.assert_allclose(qdd, book, atol=1e-4, rtol=0)


def test_example2_planar3r_rne():
    q = np.deg2rad([10, 20, 30])
    tau = td.rne(planar3r(), q, [1, 2, 3], [0.5, 1, 1.5])
    np.testing.assert_allclose(tau, [851.7198, 636.6980, 296.7687], atol=1e-4, rtol=0)


def test_example2_planar3r_fkine_frame3():
    T = td.fkine(planar3r(), np.deg2rad([10, 20, 30]), frames=True)[2]
    book = [[0.5, -0.8660, 0, 6.537], [0.8660, 0.5, 0, 2.195], [0, 0, 1, 0], [0, 0, 0, 1]]
    np.testing.assert_allclose(T, book, atol=1e-3, rtol=0)
    # the tool point lies a further 2 m along frame 3's x axis
    tool = td.fkine(planar3r(), np.deg2rad([10, 20, 30]))
    np.testing.assert_allclose(tool[:3, 3], T[:3, 3] + 2 * T[:3, 0], atol=1e-12)


def test_example2_gravload_is_rne_at_rest():
    q = np.deg2rad([10, 20, 30])
    r = planar3r()
    np.testing.assert_allclose(
        td.gravload(r, q), td.rne(r, q, np.zeros(3), np.zeros(3)), rtol=1e-12
    )
    # closed form for the 3R arm: G_i = g sum_{p>=i} m_p x-lever of COM p about joint i
    L, m, g = np.array([4, 3, 2.0]), np.array([20, 15, 10.0]), 9.8
    c = np.cumsum(q)
    joints_x = np.concatenate([[0], np.cumsum(L * np.cos(c))])[:3]
    com_x = joints_x + L / 2 * np.cos(c)
    G = [g * sum(m[p] * (com_x[p] - joints_x[i]) for p in range(i, 3)) for i in range(3)]
    np.testing.assert_allclose(td.gravload(r, q), G, rtol=1e-12)


def test_examples_module_reports_all_ok():
    assert all(ex.ok for ex in examples.examples())
    assert examples.main() == 0
    assert "MISMATCH" not in examples.report()


@pytest.mark.parametrize("seed", range(5))
def test_planar2r_matches_eq_5_16_5_17(seed):
    rng = np.random.default_rng(seed)
    d1, d2, m1, m2 = rng.uniform(0.3, 2.0, 4)
    c1, c2 = rng.uniform(0, 0.5, 2)
    g = 9.81
    robot = planar2r(d1, d2, m1, m2, c1, c2, g)
    q, qd, qdd = rng.uniform(-3, 3, (3, 2))
    t1, t2 = q
    t1d, t2d = qd
    s2 = np.sin(t2)
    D11 = (m1 + m2) * d1**2 + m2 * d2**2 + 2 * m2 * d1 * d2 * np.cos(t2)
    D12 = m2 * d2**2 + m2 * d1 * d2 * np.cos(t2)
    D22 = m2 * d2**2
    D1 = (m1 + m2) * g * d1 * np.sin(t1) + m2 * g * d2 * np.sin(t1 + t2)
    D2 = m2 * g * d2 * np.sin(t1 + t2)
    T1 = (
        D11 * qdd[0]
        + D12 * qdd[1]
        + c1 * t1d
        - 2 * m2 * d1 * d2 * s2 * t1d * t2d
        - m2 * d1 * d2 * s2 * t2d**2
        + D1
    )
    T2 = D12 * qdd[0] + D22 * qdd[1] + m2 * d1 * d2 * s2 * t1d**2 + c2 * t2d + D2
    np.testing.assert_allclose(td.rne(robot, q, qd, qdd), [T1, T2], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(td.inertia(robot, q), [[D11, D12], [D12, D22]], rtol=1e-12)
    np.testing.assert_allclose(td.gravload(robot, q), [D1, D2], rtol=1e-12, atol=1e-12)


def test_uniform_rods_with_actuator_inertia():
    """The chapter's second two-link example: uniform rods, angles from the horizontal."""
    m1, m2, l, Ia, g = 2.0, 1.5, 0.8, 0.05, 9.81
    links = tuple(
        td.Link(a=l, m=m, r=(-l / 2, 0, 0), I=(0, m * l**2 / 12, m * l**2 / 12), Jm=Ia)
        for m in (m1, m2)
    )
    robot = td.Robot(links=links, gravity=(0, -g, 0))
    for t1, t2 in [(0.3, -0.7), (1.2, 2.0), (-2.5, 0.1)]:
        c2 = np.cos(t2)
        M = [
            [
                m1 * l**2 / 3 + 4 * m2 * l**2 / 3 + m2 * l**2 * c2 + Ia,
                m2 * l**2 / 3 + m2 * l**2 * c2 / 2,
            ],
            [m2 * l**2 / 3 + m2 * l**2 * c2 / 2, m2 * l**2 / 3 + Ia],
        ]
        G = [
            m1 * g * l * np.cos(t1) / 2
            + m2 * g * l * np.cos(t1 + t2) / 2
            + m2 * g * l * np.cos(t1),
            m2 * g * l * np.cos(t1 + t2) / 2,
        ]
        np.testing.assert_allclose(td.inertia(robot, [t1, t2]), M, rtol=1e-12)
        np.testing.assert_allclose(td.gravload(robot, [t1, t2]), G, rtol=1e-12)


def test_resolution_planar2r_closed_form():
    robot = planar2r(d1=1.0, d2=0.5)
    q = np.array([0.3, 0.9])
    res = td.resolution(robot, q, counts_per_rev=4096)
    dq = 2 * np.pi / 4096  # G = 1
    # joint 1 swings the tool point at radius |p|, joint 2 at radius d2
    p = td.fkine(robot, q)[:2, 3]
    np.testing.assert_allclose(res.joint, [dq, dq])
    np.testing.assert_allclose(res.translation, [np.linalg.norm(p) * dq, 0.5 * dq], rtol=1e-12)
    np.testing.assert_allclose(res.rotation, [dq, dq], rtol=1e-12)


def test_resolution_gear_ratio_and_batch():
    robot = puma560()
    q = np.zeros((3, 6))
    res = td.resolution(robot, q, counts_per_rev=[4096] * 6)
    G = np.abs([link.G for link in robot.links])
    np.testing.assert_allclose(res.joint[0], 2 * np.pi / (4096 * G))
    assert res.translation.shape == (3, 6)
    with pytest.raises(ValueError, match="counts_per_rev"):
        td.resolution(robot, q[0], counts_per_rev=0)
