"""Limits, JointPath, Trajectory export and check."""

import csv
import dataclasses
import io
import json

import numpy as np
import pytest
import toppra
from scipy.interpolate import PPoly

from planners import InfeasibleError, JointPath, Limits, Trajectory, check
from trajdyn import models


def test_limits_symmetric_and_pairs():
    lim = Limits(velocity=[1.0, 2.0], torque=([-3.0, -4.0], [5.0, 6.0]))
    lo, hi = lim.bounds("velocity", 2)
    assert np.allclose(lo, [-1, -2]) and np.allclose(hi, [1, 2])
    lo, hi = lim.bounds("torque", 2)
    assert np.allclose(lo, [-3, -4]) and np.allclose(hi, [5, 6])
    assert lim.bounds("jerk", 2) is None
    assert lim.given() == ["velocity", "torque"]
    s = lim.scaled(velocity=0.5)
    assert np.allclose(s.bounds("velocity", 2)[1], [0.5, 1.0])
    assert np.allclose(Limits(velocity=2.0).bounds("velocity", 3)[1], [2, 2, 2])


@pytest.mark.parametrize(
    "kw",
    [
        {"velocity": [1.0, 0.0]},
        {"velocity": [1.0, -1.0]},
        {"acceleration": [1.0, np.inf]},
        {"torque": [1.0, np.nan]},
        {"torque": ([1.0, -1.0], [1.0, 1.0])},
        {"velocity": [1.0, 1.0], "torque": [1.0, 1.0, 1.0]},
        {"jerk": [[1.0, 2.0, 3.0]]},
    ],
)
def test_limits_reject(kw):
    with pytest.raises(ValueError):
        Limits(**kw)


def test_limits_wrong_length_for_robot():
    with pytest.raises(ValueError, match="joints"):
        Limits(velocity=[1.0, 1.0]).check_n(3)


def test_limits_from_robot():
    r = models.ur5()
    lim = Limits.from_robot(r, acceleration=np.full(6, 10.0), scale={"torque": 0.5})
    assert np.allclose(lim.bounds("velocity", 6)[1], np.pi)
    assert np.allclose(lim.bounds("torque", 6)[1], [75, 75, 75, 14, 14, 14])
    assert np.allclose(lim.bounds("acceleration", 6)[1], 10.0)
    lim2 = Limits.from_robot(r, velocity=np.ones(6))
    assert np.allclose(lim2.bounds("velocity", 6)[1], 1.0)
    # Puma: no limits of its own
    assert Limits.from_robot(models.puma560()).given() == []


def test_path_through_waypoints_and_toppra_like():
    W = np.array([[0.0, 0.0], [1.0, 0.5], [0.5, 1.5], [2.0, 1.0]])
    for kind in ("cubic", "pchip"):
        p = JointPath(W, kind=kind)
        assert np.allclose(p(p.ss_waypoints), W, atol=1e-12)
        s0, s1 = p.path_interval
        assert s0 == 0 and s1 == pytest.approx(np.sum(np.linalg.norm(np.diff(W, axis=0), axis=1)))
        ss = np.linspace(s0, s1, 7)
        assert p(ss).shape == (7, 2) and p(ss, 1).shape == (7, 2) and p(ss, 2).shape == (7, 2)
        assert p(0.3).shape == (2,)
        # derivatives agree with finite differences
        h = 1e-6
        assert np.allclose((p(0.7 + h) - p(0.7 - h)) / (2 * h), p(0.7, 1), atol=1e-6)
    # the same as toppra's spline on the same parametrisation
    cs = toppra.SplineInterpolator(JointPath(W).ss_waypoints, W)
    ss = np.linspace(*cs.path_interval, 11)
    assert np.allclose(cs(ss, 2), JointPath(W)(ss, 2))


def test_path_overshoot_raises_and_pchip_does_not():
    W = np.array([[0.0], [1.0], [1.0 - 1e-3], [0.0]])
    W = np.hstack([W, np.linspace(0, 1, 4)[:, None]])
    qlim = np.array([[-0.1, 1.0], [-1.0, 2.0]])
    with pytest.raises(InfeasibleError, match="overshoots") as e:
        JointPath(W, kind="cubic", qlim=qlim)
    assert e.value.joint == 0 and e.value.limit == "position"
    p = JointPath(W, kind="pchip", qlim=qlim)
    qmin, qmax, _, _ = p.extrema()
    assert qmax[0] <= 1.0 + 1e-12 and qmin[0] >= -1e-12
    with pytest.raises(ValueError, match="waypoint 2: joint 1 ") as e:  # counted from 1
        JointPath(W, qlim=np.array([[-0.1, 0.9], [-1.0, 2.0]]))
    assert not isinstance(e.value, InfeasibleError)  # bad input, not an infeasible timing


def test_path_rejects_bad_input():
    with pytest.raises(ValueError):
        JointPath(np.zeros((1, 3)))
    with pytest.raises(ValueError, match="repeats"):
        JointPath(np.array([[0.0, 0], [0, 0], [1, 1]]))
    with pytest.raises(ValueError):
        JointPath(np.array([[0.0, np.nan], [1, 1]]))
    with pytest.raises(ValueError):
        JointPath(np.array([[0.0, 0], [1, 1]]), kind="bezier")


def _quintic_traj():
    # q(t) = t^3 (1 - t) for two joints on [0, 1], as one polynomial piece
    c = np.zeros((5, 1, 2))
    c[0, 0] = [-1.0, -2.0]  # t^4
    c[1, 0] = [1.0, 2.0]  # t^3
    return Trajectory(PPoly(c, [0.0, 1.0]), ("a", "b"), "test")


def test_trajectory_export_ros_layout(tmp_path):
    tr = _quintic_traj()
    text = tr.to_json(tmp_path / "t.json", dt=0.25)
    doc = json.loads(text)
    assert doc["joint_names"] == ["a", "b"]
    assert len(doc["points"]) == 5
    p = doc["points"][2]
    assert set(p) == {"positions", "velocities", "accelerations", "effort", "time_from_start"}
    assert p["time_from_start"] == {"sec": 0, "nanosec": 500_000_000}
    assert p["positions"][0] == pytest.approx(0.5**3 * 0.5)
    assert json.loads((tmp_path / "t.json").read_text()) == doc
    rows = list(csv.reader(io.StringIO(tr.to_csv(times=[0.0, 0.5]))))
    assert rows[0][:3] == ["time_from_start", "position_a", "position_b"]
    assert float(rows[2][1]) == pytest.approx(0.0625)
    r = models.planar2r()
    doc = json.loads(tr.to_json(times=[0.5], robot=r))
    assert np.allclose(doc["points"][0]["effort"], tr.torques(r, 0.5))
    # times outside the motion or out of order are refused, not clipped into duplicates
    for bad, what in (([0.0, 1.5], "duration"), ([-0.1], "duration"), ([0.5, 0.2], "increasing")):
        with pytest.raises(ValueError, match=what):
            tr.to_csv(times=bad)


def test_trajectory_json_round_trip_exact_and_from_points(tmp_path):
    tr = _quintic_traj()
    back = Trajectory.from_json(tr.to_json(tmp_path / "t.json", dt=0.25))
    np.testing.assert_array_equal(back.pp.c, tr.pp.c)
    assert back.joint_names == ("a", "b") and back.method == "test"
    assert Trajectory.from_json(str(tmp_path / "t.json")).duration == tr.duration  # a path
    # without trajdyn's ppoly: quintic Hermite through positions, velocities,
    # accelerations; q is quartic, so 5 points reproduce it to round-off
    doc = json.loads(tr.to_json(dt=0.25))
    del doc["trajdyn"]
    pts = Trajectory.from_json(json.dumps(doc))
    t = np.linspace(0, 1, 41)
    assert pts.info["source"] == "from_points"
    np.testing.assert_allclose(pts.sample(t).q, tr.sample(t).q, atol=1e-12)
    for p in doc["points"]:  # positions only: a cubic spline through them
        p["velocities"] = p["accelerations"] = []
    spline = Trajectory.from_json(json.dumps(doc))
    np.testing.assert_allclose(spline.sample(t[::10]).q, tr.sample(t[::10]).q, atol=1e-12)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("{not json", "malformed JSON, line 1"),
        ('{"points": []}', "joint_names and points"),
        ('{"joint_names": ["a"], "points": [{"positions": [0.0]}]}', "at least 2 points"),
        (
            '{"joint_names": ["a"], "points": ['
            '{"positions": [0], "time_from_start": {"sec": 1, "nanosec": 0}},'
            '{"positions": [1], "time_from_start": {"sec": 1, "nanosec": 0}}]}',
            "point 2: time_from_start does not increase",
        ),
        (
            '{"joint_names": ["a", "b"], "points": ['
            '{"positions": [0], "time_from_start": {"sec": 0, "nanosec": 0}},'
            '{"positions": [1], "time_from_start": {"sec": 1, "nanosec": 0}}]}',
            "every point needs 2 positions",
        ),
    ],
)
def test_trajectory_from_json_bad_input(text, match):
    with pytest.raises(ValueError, match=match):
        Trajectory.from_json(text)
    with pytest.raises(ValueError, match="cannot read"):
        Trajectory.from_json("no/such/file.json")


def test_trajectory_scaled_and_piece_samples():
    tr = _quintic_traj()
    s = tr.scaled(2.0)
    assert s.duration == pytest.approx(2.0)
    a, b = tr.sample(0.3), s.sample(0.6)
    assert np.allclose(a.q, b.q) and np.allclose(a.qd, 2 * b.qd) and np.allclose(a.qdd, 4 * b.qdd)
    t, smp = tr.piece_samples(5)
    ref = tr.sample(t)
    for x, y in zip(smp, ref, strict=True):
        assert np.allclose(x, y)


def test_check_reports_utilisation_and_violations():
    tr = _quintic_traj()
    t = np.linspace(0, 1, 2001)
    s = tr.sample(t)
    vpk = np.max(np.abs(s.qd), axis=0)
    lim = Limits(velocity=vpk * np.array([1.25, 0.8]), acceleration=[100.0, 100.0])
    rep = check(None, tr, lim, samples=2000)
    assert rep.utilisation["velocity"] == pytest.approx([0.8, 1.25], rel=1e-3)
    assert not rep.ok
    (v,) = rep.violations
    assert v.kind == "velocity" and v.joint == 1 and v.utilisation == pytest.approx(1.25, rel=1e-3)
    assert "velocity of joint 2 (b)" in str(v)  # joints counted from 1, named
    with pytest.raises(ValueError, match="robot"):
        check(None, tr, Limits(torque=[1.0, 1.0]))
    # torque via trajdyn.rne on the robot
    r = models.planar2r()
    rep = check(r, tr, Limits(torque=[1e3, 1e3]))
    assert rep.ok and 0 < rep.peak < 1
    # jerk: the quartic has finite jerk; an acceleration jump would be infinite
    rep = check(None, tr, Limits(jerk=[100.0, 100.0]))
    assert rep.ok


def test_a_waypoint_outside_the_joint_range_is_bad_input_in_every_planner():
    # infeasible means no timing meets the limits; a waypoint outside the joint range is
    # wrong as written: a plain ValueError that names the waypoint and the joint
    import dataclasses

    import planners

    r = models.puma560()
    W = np.array([[0.0, 0.3, -0.5, 0.0, 0.2, 0.0], [0.4, 0.9, -1.2, 0.5, -0.4, 1.0],
                  [0.8, 0.3, -0.5, 0.0, 0.2, 0.0]])  # fmt: skip
    W[1, 1] = np.asarray(r.qlim)[1, 1] + 0.1
    lim = Limits(velocity=np.full(6, 2.0), acceleration=np.full(6, 20.0),
                 jerk=np.full(6, 200.0), torque=[97.6, 186.4, 89.4, 24.2, 20.1, 21.3])  # fmt: skip
    calls = {
        "time_optimal": lambda: planners.time_optimal(r, W, dataclasses.replace(lim, jerk=None)),
        "third order": lambda: planners.time_optimal(r, W, lim, order=3),
        "jerk_limited": lambda: planners.jerk_limited(r, W, lim),
        "optimal": lambda: planners.optimal(r, W, lim, intervals=8),
    }
    for name, call in calls.items():
        with pytest.raises(ValueError, match=r"^waypoint 2: joint 2 .*is outside its") as e:
            call()
        assert not isinstance(e.value, InfeasibleError), name


def test_a_planner_that_cannot_hold_a_tool_limit_refuses_it():
    import planners

    r = models.ur5()
    W = np.array([[0.0, -1.2, 1.0, -0.5, 0.3, 0.0], [1.2, -0.6, 0.3, 0.4, -0.5, 1.0]])
    lim = Limits.from_robot(r, acceleration=np.full(6, 40.0), jerk=np.full(6, 400.0))
    tool = dataclasses.replace(lim, tool_velocity=0.5)
    for plan in (planners.jerk_limited, planners.optimal):
        with pytest.raises(ValueError, match="does not enforce tool limits"):
            plan(r, W, tool)
