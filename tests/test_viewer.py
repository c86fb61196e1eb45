"""planners.viewer: the plan's 3-D page, checked in a real browser (headless Chromium
driven by Playwright) against trajdyn.fkine, and its Python side against the robot's
kinematics."""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import types

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planners
import trajdyn
from planners.viewer import browser, write_html
from planners.viewer.bodies import link_bodies
from trajdyn import models

sys.path.insert(0, os.path.dirname(__file__))
from random_robots import random_robot

PUMA_LIMITS = planners.Limits(
    velocity=[3.0, 3.0, 3.0, 5.0, 5.0, 5.0],
    acceleration=[15.0, 15.0, 15.0, 30.0, 30.0, 30.0],
    jerk=[100.0, 100.0, 100.0, 200.0, 200.0, 200.0],
    torque=[97.6, 186.4, 89.4, 24.2, 20.1, 21.3],
)
PUMA_WAYPOINTS = np.radians(
    [
        [0.0, 30.0, -120.0, 0.0, 45.0, 0.0],
        [60.0, 60.0, -90.0, 45.0, -30.0, 90.0],
        [-30.0, 100.0, -150.0, -45.0, 60.0, -60.0],
        [0.0, 30.0, -120.0, 0.0, 45.0, 0.0],
    ]
)
ARM_TOL = 1e-6  # m: the tool and the links on the page against trajdyn.fkine

needs_chromium = pytest.mark.skipif(
    browser.chromium_path() is None,
    reason="no Chromium on this machine (Debian: apt-get install chromium; .ci/run does)",
)


def _pose(p, rz=0.0):
    T = np.eye(4)
    c, s = math.cos(rz), math.sin(rz)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = p
    return T


def _obstacle(name, kind, dims, pose, vertices=None, faces=None):
    """Duck-typed as planners.Scene's obstacles are."""
    return types.SimpleNamespace(
        name=name, kind=kind, dimensions=dims, pose=pose, vertices=vertices, faces=faces
    )


def _scene():
    tet_v = np.array([[0, 0, 0], [0.2, 0, 0], [0, 0.2, 0], [0, 0, 0.2]], float)
    tet_f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    obstacles = (
        _obstacle("table", "box", (0.4, 0.3, 0.2), _pose([0.55, 0.35, -0.3], 0.3)),
        _obstacle("ball", "sphere", (0.08,), _pose([0.3, -0.5, 0.4])),
        _obstacle("post", "cylinder", (0.8, 0.05), _pose([-0.4, -0.4, 0.0])),
        _obstacle("rail", "capsule", (0.5, 0.04), _pose([0.0, 0.6, 0.5])),
        _obstacle("wedge", "mesh", (), _pose([-0.5, 0.3, -0.2]), tet_v, tet_f),
    )
    return types.SimpleNamespace(obstacles=obstacles)


@pytest.fixture(scope="module")
def puma(tmp_path_factory):
    robot = models.puma560()
    traj = planners.jerk_limited(PUMA_WAYPOINTS, PUMA_LIMITS, robot)
    path = tmp_path_factory.mktemp("viewer") / "motion.html"
    write_html(path, traj, robot, scene=_scene(), limits=PUMA_LIMITS, waypoints=PUMA_WAYPOINTS)
    return {"robot": robot, "traj": traj, "path": path}


@pytest.fixture(scope="module")
def session(puma):
    if browser.chromium_path() is None:
        pytest.skip("no Chromium on this machine (Debian: apt-get install chromium; .ci/run does)")
    with browser.open_page(puma["path"]) as s:
        # reported, not asserted (speed is measured, not tested): the goal is < 2 s
        print(
            f"\nmotion.html ({puma['path'].stat().st_size / 1e6:.2f} MB) ready in {s.load_s:.3f} s"
        )
        yield s


def _slide(page, k: int) -> None:
    """Move the time slider to position k as a user would (an input event)."""
    page.locator("#slider").fill(str(k))


# ---------------------------------------------------------------- in the browser


@needs_chromium
def test_page_loads_without_console_errors(session):
    assert session.page.evaluate("window.trajdyn.ready") is True
    assert session.errors == []
    assert session.page.evaluate("trajdyn.renders()") >= 1


@needs_chromium
def test_scene_holds_one_body_per_link_and_the_obstacles(session, puma):
    bodies = session.page.evaluate("trajdyn.bodies()")
    links = [b["name"] for b in bodies if b["kind"] == "link"]
    assert links == puma["robot"].joint_names
    shapes = {b["name"]: b["shape"] for b in bodies if b["kind"] == "obstacle"}
    assert shapes == {o.name: o.kind for o in _scene().obstacles}
    for b in bodies:
        if b["kind"] == "obstacle":  # the obstacles sit where the scene puts them
            ob = next(o for o in _scene().obstacles if o.name == b["name"])
            np.testing.assert_allclose(b["matrix"], ob.pose[:3].reshape(-1), atol=1e-12)


@needs_chromium
def test_slider_puts_the_tool_and_links_at_fkine(session, puma):
    robot, traj, page = puma["robot"], puma["traj"], session.page
    frames = page.evaluate("trajdyn.frames")
    times = np.linspace(0.0, traj.duration, frames)
    rng = np.random.default_rng(7)
    for k in [frames - 1, 1, *rng.integers(2, frames - 1, 6).tolist(), 0]:
        _slide(page, k)
        t = page.evaluate("trajdyn.time()")
        assert t == pytest.approx(times[k], abs=1e-12)
        q = traj.sample(t).q
        tool = np.array(page.evaluate("trajdyn.toolPosition()"))
        err = np.linalg.norm(tool - trajdyn.fkine(robot, q)[:3, 3])
        assert err < ARM_TOL, (k, t, err)
        F = trajdyn.fkine(robot, q, frames=True)
        links = [b for b in page.evaluate("trajdyn.bodies()") if b["kind"] == "link"]
        got = np.array([b["matrix"] for b in links]).reshape(robot.n, 3, 4)
        assert np.max(np.abs(got - F[:, :3, :])) < ARM_TOL
        assert page.evaluate("document.getElementById('clock').textContent").startswith(
            f"t = {t:.3f}"
        )


@needs_chromium
def test_between_frames_the_tool_is_within_the_linear_interpolation_bound(session, puma):
    """|p(t) - L(t)| <= h^2/8 max|p''| on a frame interval of length h (the chord of
    linear interpolation), p'' from trajdyn.fkine by central differences."""
    robot, traj, page = puma["robot"], puma["traj"], session.page
    frames = page.evaluate("trajdyn.frames")
    times = np.linspace(0.0, traj.duration, frames)
    h = times[1] - times[0]
    for k in (frames // 5, frames // 2, (4 * frames) // 5):
        t = times[k] + 0.37 * h
        assert page.evaluate(f"trajdyn.setTime({float(t)!r})") == pytest.approx(t, abs=1e-12)
        tool = np.array(page.evaluate("trajdyn.toolPosition()"))
        exact = trajdyn.fkine(robot, traj.sample(t).q)[:3, 3]
        s = np.linspace(times[k], times[k + 1], 41)
        e = 1e-4
        p = [trajdyn.fkine(robot, traj.sample(s + d).q)[:, :3, 3] for d in (-e, 0.0, e)]
        pdd = np.max(np.linalg.norm((p[0] - 2 * p[1] + p[2]) / e**2, axis=1))
        assert np.linalg.norm(tool - exact) <= 1.05 * h**2 / 8 * pdd + 1e-9


@needs_chromium
def test_chart_cursor_follows_the_slider(session, puma):
    page, duration = session.page, puma["traj"].duration
    frames = page.evaluate("trajdyn.frames")
    axis = page.evaluate("trajdyn.chartAxis()")

    def column(x):  # share of the plot column at CSS x drawn in the cursor's colour
        return page.evaluate(
            """([x, top, bottom]) => {
                const c = document.getElementById('chart'), d = window.devicePixelRatio || 1;
                const px = c.getContext('2d').getImageData(Math.floor(x * d), Math.ceil(top * d),
                    1, Math.floor((bottom - top) * d)).data;
                let hit = 0;
                for (let i = 0; i < px.length; i += 4)
                    if (px[i] === 20 && px[i + 1] === 20 && px[i + 2] === 20) hit++;
                return hit / (px.length / 4);
            }""",
            [x, axis["top"] + 1, axis["bottom"] - 1],
        )

    seen = []
    for k in (frames // 4, (3 * frames) // 4):
        _slide(page, k)
        t = page.evaluate("trajdyn.time()")
        x = page.evaluate("trajdyn.cursorX()")
        expect = axis["left"] + (axis["right"] - axis["left"]) * t / duration
        assert abs(x - expect) <= 1.0
        assert column(x) > 0.9
        seen.append(x)
    assert seen[1] - seen[0] > 0.4 * (axis["right"] - axis["left"])
    assert column(seen[0]) < 0.2  # the cursor left its old place


@needs_chromium
def test_screenshot_shows_the_arm_inside_the_frame(session, puma, tmp_path):
    import matplotlib.image

    t = 0.45 * puma["traj"].duration
    png = browser.capture(session, tmp_path / "motion.png", t=t)  # as docs/motion.png is
    img = matplotlib.image.imread(png)[..., :3]  # (H, W, 3) in [0, 1]
    page = session.page
    box = page.evaluate(
        "(() => { const r = document.getElementById('scene3d').getBoundingClientRect();"
        " return [r.left, r.top, r.width, r.height]; })()"
    )
    x0, y0, w, h = (round(v) for v in box)
    view = img[y0 : y0 + h, x0 : x0 + w]
    assert view.shape[0] > 200 and view.shape[1] > 200
    grey = view.mean(axis=2)
    assert grey.std() > 0.03  # not blank
    r, g, b = view[..., 0], view[..., 1], view[..., 2]
    arm = (r - b > 0.3) & (r > 0.6) & (g > 0.3) & (g < 0.65)  # the links' orange
    assert arm.mean() > 0.003, arm.mean()
    rows, cols = np.nonzero(arm)
    margin = 4
    assert rows.min() >= margin and rows.max() < h - margin
    assert cols.min() >= margin and cols.max() < w - margin
    # the links the page projects are where the orange is
    page.evaluate(f"trajdyn.setTime({float(t)!r})")
    q = puma["traj"].sample(t).q
    for origin in trajdyn.fkine(puma["robot"], q, frames=True)[1:3, :3, 3]:
        u, v, _ = page.evaluate(f"trajdyn.project({origin.tolist()})")
        near = arm[max(0, int(v) - 6) : int(v) + 7, max(0, int(u) - 6) : int(u) + 7]
        assert near.any(), (u, v)


# ---------------------------------------------------------------- the command line


def test_plan_writes_motion_html_and_show_rewrites_it(tmp_path, capsys):
    from trajdyn.cli import main

    out = tmp_path / "out"
    assert main(["plan", "-q", "--no-plot", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    page = out / "motion.html"
    assert page.is_file() and "motion.html: " in printed
    assert page.stat().st_size < 5e6  # the bound for a 6-joint plan of a few seconds
    again = tmp_path / "again.html"
    assert main(["show", str(out / "trajectory.json"), "--out", str(again)]) == 0
    assert "wrote" in capsys.readouterr().out
    # the same plan read back from trajectory.json: the same page, byte for byte
    assert again.read_bytes() == page.read_bytes()
    off = tmp_path / "off"
    assert main(["plan", "-q", "--no-plot", "--no-html", "--out", str(off)]) == 0
    assert not (off / "motion.html").exists()


def test_show_says_what_is_wrong(tmp_path, capsys):
    from trajdyn.cli import main

    assert main(["show", str(tmp_path / "nothing.json")]) == 2
    assert "no such file" in capsys.readouterr().err


# ---------------------------------------------------------------- the Python side


def test_write_html_refuses_bad_input(puma, tmp_path):
    robot, traj = puma["robot"], puma["traj"]
    with pytest.raises(ValueError, match=r"robot: .* 2 joints"):
        write_html(tmp_path / "a.html", traj, models.planar2r())
    with pytest.raises(ValueError, match="path: folder"):
        write_html(tmp_path / "missing" / "a.html", traj, robot)
    with pytest.raises(ValueError, match="fps"):
        write_html(tmp_path / "a.html", traj, robot, fps=0.0)
    with pytest.raises(ValueError, match="waypoints"):
        write_html(tmp_path / "a.html", traj, robot, waypoints=np.zeros((3, 5)))
    bad = [
        (_obstacle("x", "cone", (1.0, 1.0), np.eye(4)), "kind"),
        (_obstacle("x", "box", (1.0, 1.0), np.eye(4)), "3 positive dimensions"),
        (_obstacle("x", "sphere", (-1.0,), np.eye(4)), "positive dimensions"),
        (_obstacle("x", "sphere", (1.0,), np.full((4, 4), np.nan)), "pose"),
        (_obstacle("x", "mesh", (), np.eye(4), np.zeros((3, 3)), np.array([[0, 1, 3]])), "faces"),
    ]
    for ob, msg in bad:
        with pytest.raises(ValueError, match=rf"obstacle 'x'.*{msg}"):
            write_html(tmp_path / "a.html", traj, robot, scene=[ob])
    assert not (tmp_path / "a.html").exists()


def test_page_embeds_the_limits_and_the_utilisation_of_check(puma):
    """The chart's peaks are planners.check's peak utilisation (an independent,
    denser sampling), to within what the frame rate can miss."""
    from planners.viewer.page import page_data

    robot, traj = puma["robot"], puma["traj"]
    data = page_data(traj, robot, limits=PUMA_LIMITS)
    report = planners.check(robot, traj, PUMA_LIMITS)
    for kind in ("velocity", "torque"):
        import base64

        u = np.frombuffer(base64.b64decode(data["utilisation"][kind]), "<f4")
        u = u.reshape(data["frames"], robot.n)
        peak = report.utilisation[kind]
        assert np.all(u.max(axis=0) <= peak + 1e-6)
        # between two frames a peak can rise above them by about one frame's change
        step = np.abs(np.diff(u, axis=0)).max(axis=0)
        assert np.all(u.max(axis=0) >= peak - step - 1e-6)


@settings(
    max_examples=int(os.environ.get("TRAJDYN_PROPERTY_EXAMPLES", "0") or 0) or 6,
    deadline=None,
    derandomize=not os.environ.get("TRAJDYN_PROPERTY_EXAMPLES"),
)
@given(seed=st.integers(0, 2**31 - 1))
def test_link_capsules_follow_the_links_at_any_configuration(seed):
    """Drawn at one configuration and kept in the link frames, each revolute link's
    capsules still join its joint to the next one at another configuration (the
    ends checked against trajdyn.fkine's frames there), for chains of any mix of
    standard DH, modified DH and URDF links."""
    r = random_robot(seed)
    robot = r.with_links([dataclasses.replace(x, joint="revolute") for x in r.links])
    rng = np.random.default_rng(seed)
    q0, q1 = rng.uniform(-2, 2, (2, robot.n))
    bodies = link_bodies(robot, q0)
    F = trajdyn.fkine(robot, q1, frames=True)
    tool = trajdyn.fkine(robot, q1)[:3, 3]
    base = np.asarray(robot.base)
    origins = [base[:3, 3], *F[:, :3, 3]]

    def joint(k):  # joint k (1-based): on the axis z_{k-1} at origin k-1 for standard DH
        if k > robot.n:
            return tool
        return origins[k - 1] if robot.links[k - 1].convention == "sdh" else origins[k]

    for i, body in enumerate(bodies):
        pts = [np.asarray(p) for seg in body["segments"] for p in seg]
        if not pts:
            assert np.linalg.norm(joint(i + 2) - joint(i + 1)) < 1e-9
            continue
        world = [F[i, :3, :3] @ p + F[i, :3, 3] for p in pts]
        start, end = joint(i + 1), joint(i + 2)
        np.testing.assert_allclose(world[0], start, atol=1e-9)
        np.testing.assert_allclose(world[-1], end, atol=1e-9)
        # consecutive segments join
        for a, b in zip(world[1:-1:2], world[2:-1:2], strict=True):
            np.testing.assert_allclose(a, b, atol=1e-9)
