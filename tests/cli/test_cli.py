"""The ``trajdyn`` console script end to end, in temporary folders, through subprocesses.

Every run goes through the installed entry point (``trajdyn`` beside the
interpreter, else ``python -m trajdyn.cli``). Sizes are kept small: the whole
file runs in well under a minute and a half on a shared two-core machine.
"""

from __future__ import annotations

import csv
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
_SCRIPT = Path(sys.executable).with_name("trajdyn")
CMD = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "trajdyn.cli"]


def trajdyn(
    *args: str, cwd: Path | None = None, timeout: float = 120
) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run(
        [*CMD, *args],
        cwd=cwd or REPO,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        check=False,
    )


def ok(res: subprocess.CompletedProcess) -> str:
    assert res.returncode == 0, f"exit {res.returncode}\n{res.stdout}\n{res.stderr}"
    return res.stdout


# ---------------------------------------------------------------- plan


@pytest.fixture(scope="module")
def planned(tmp_path_factory) -> dict:
    """`trajdyn plan` with no arguments but --out: the README's first command."""
    out = tmp_path_factory.mktemp("plan")
    res = trajdyn("plan", "--out", str(out), cwd=out)
    return {"out": out, "stdout": ok(res), "stderr": res.stderr}


def _table(stdout: str) -> dict[str, list[float | None]]:
    """The utilisation table of `trajdyn plan`: joint -> 4 values (fractions, None for -)."""
    rows = {}
    for line in stdout.splitlines():
        m = re.match(r"^(\S+)((?:\s+(?:[\d.]+%|-)){4})\s*$", line)
        if m:
            cells = m.group(2).split()
            rows[m.group(1)] = [None if x == "-" else float(x[:-1]) / 100 for x in cells]
    return rows


def test_plan_default_files_and_table_agree_with_api(planned):
    import planners
    from trajdyn import models

    out = planned["out"]
    for name in ("trajectory.json", "trajectory.csv", "plan.png"):
        assert (out / name).is_file(), name
    assert (out / "plan.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "plan.png").stat().st_size < 200_000
    doc = json.loads((out / "trajectory.json").read_text())
    meta = doc["trajdyn"]
    assert meta["robot"] == "Puma560" and meta["method"] == "jerk_limited" and meta["check_ok"]
    assert meta["limits"]["torque"] == [97.6, 186.4, 89.4, 24.2, 20.1, 21.3]
    pts = doc["points"]
    assert len(doc["joint_names"]) == 6 and len(pts[0]["positions"]) == 6
    assert len(pts[0]["effort"]) == 6
    last = pts[-1]["time_from_start"]
    assert last["sec"] + 1e-9 * last["nanosec"] == pytest.approx(meta["duration"], abs=1e-9)

    # the table's duration and utilisation are the API's on the same inputs
    m = re.search(r"method jerk_limited, duration ([\d.]+) s", planned["stdout"])
    assert m, planned["stdout"]
    robot = models.puma560()
    lim = planners.Limits(**{k: meta["limits"][k] for k in meta["enforced"]})
    traj = planners.jerk_limited(robot, np.array(meta["waypoints"]), lim)
    assert float(m.group(1)) == pytest.approx(traj.duration, abs=5e-5)
    assert meta["duration"] == traj.duration  # deterministic: the same number, bit for bit
    rep = planners.check(robot, traj, lim)
    table = _table(planned["stdout"])
    kinds = ("velocity", "acceleration", "jerk", "torque")
    for j, name in enumerate(robot.joint_names):
        for k, kind in enumerate(kinds):
            assert table[name][k] == pytest.approx(rep.utilisation[kind][j], abs=6e-4)
    assert max(table["max"]) == pytest.approx(1.0, abs=1e-3)  # the limits bind
    assert all(max(v) <= 1.0 + 1e-6 for v in rep.utilisation.values())

    # CSV: the same points, ROS column layout
    with open(out / "trajectory.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][0] == "time_from_start" and rows[0][1] == "position_joint1"
    assert len(rows) - 1 == len(pts)
    assert float(rows[5][1]) == pytest.approx(pts[4]["positions"][0], abs=1e-12)


def test_plan_is_deterministic(planned, tmp_path):
    ok(trajdyn("plan", "--out", str(tmp_path), "--quiet"))
    for name in ("trajectory.json", "trajectory.csv", "plan.png"):
        assert (tmp_path / name).read_bytes() == (planned["out"] / name).read_bytes(), name


def test_plan_time_optimal_yaml_degrees(tmp_path):
    wp = tmp_path / "ur5.yaml"
    wp.write_text(
        "units: deg\nwaypoints:\n  - [0, -90, 90, -90, -90, 0]\n  - [45, -60, 60, -60, -90, 30]\n"
        "  - [-30, -100, 100, -80, -60, -30]\n"
    )
    res = trajdyn(
        "plan", "--robot", "ur5", "--waypoints", str(wp), "--method", "time-optimal",
        "--gridpoints", "40", "--torque-scale", "0.5", "--no-plot", "-q", "--out", str(tmp_path),
    )  # fmt: skip
    out = ok(res)
    assert "method time_optimal (jerk-limited, third order" in out and "all limits hold" in out
    table = _table(out)
    # the default limits have jerk: time-optimal then limits it along the path (third order)
    assert 0.5 < table["shoulder_pan_joint"][2] <= 1.0 + 1e-6
    doc = json.loads((tmp_path / "trajectory.json").read_text())
    q0 = doc["points"][0]["positions"]
    assert q0 == pytest.approx(np.deg2rad([0, -90, 90, -90, -90, 0]).tolist(), abs=1e-9)
    assert doc["trajdyn"]["limits"]["torque"] == [75.0, 75.0, 75.0, 14.0, 14.0, 14.0]


def test_plan_csv_waypoints_with_header_on_urdf(tmp_path):
    wp = tmp_path / "wp.csv"
    wp.write_text("j1,j2,j3,j4\n0.0, 0.0, 0.0, 0.0\n0.5, 1.0, 0.1, 0.5\n-0.5, 0.5, -0.1, 0.0\n")
    urdf = REPO / "tests" / "data" / "testbot.urdf"
    res = trajdyn(
        "plan", "--robot", str(urdf), "--waypoints", str(wp), "--units", "rad",
        "--gridpoints", "40", "--no-plot", "-q", "--out", str(tmp_path),
    )  # fmt: skip
    out = ok(res)
    assert "robot testbot (4 joints), 3 waypoints" in out
    assert "velocity / 0.25 s" in out  # the documented default acceleration limit


# ---------------------------------------------------------------- errors


def _write(tmp: Path, name: str, text: str) -> str:
    p = tmp / name
    p.write_text(text)
    return str(p)


ERRORS = [
    (["--robot", "nosuchbot"], "unknown robot 'nosuchbot'"),
    (["--robot", "missing.urdf"], "no such URDF file"),
    (["--waypoints", "nope.json"], "no such file: nope.json"),
    (["--waypoints", ("bad.csv", "# units: deg\n0,30,-120,0,45,0\n60,60,-90,45,-30\n")],
     "line 3: expected 6 numbers"),
    (["--waypoints", ("bad2.csv", "# units: deg\n0,30,-120,0,45,0\n60,6O,-90,45,-30,0\n")],
     "line 3: column 2: '6O' is not a number"),
    (["--waypoints", ("bad.json", '{"units": "deg",\n "waypoints": [[0,1,2,3,4,5],\n ]}')],
     "line 3 column 2: malformed JSON"),
    (["--waypoints", ("bad.yaml", "units: deg\nwaypoints: [[0, 30\n")], "malformed YAML"),
    (["--waypoints", ("nounits.json", '[[0,30,-120,0,45,0],[60,60,-90,45,-30,90]]')],
     "say the units"),
    (["--waypoints", ("far.yaml", "units: deg\nwaypoints:\n  - [0,30,-120,0,45,0]\n"
                                  "  - [0,250,-120,0,45,0]\n")],
     "waypoint 2 (line 4): joint 2 (joint2) at 250 deg is outside its limits [-45, 225] deg"),
    (["--waypoints", ("rep.csv", "# units: rad\n0,0,0,0,0,0\n0,0,0,0,0,0\n1,1,-1,0,0,0\n")],
     "waypoint 2 (line 3) repeats the waypoint before it"),
    (["--torque-scale", "0.1", "--method", "time-optimal"],
     "infeasible (time-optimal): torque: joint 2 (joint2) needs"),
    (["--limits", ("lim.json", '{"velocity": [1, 2]}')], "velocity: expected a positive number"),
]  # fmt: skip


@pytest.mark.parametrize(("args", "message"), ERRORS, ids=[e[1][:30] for e in ERRORS])
def test_plan_mistakes_exit_2_with_one_line(tmp_path, args, message):
    argv = [_write(tmp_path, *a) if isinstance(a, tuple) else a for a in args]
    res = trajdyn("plan", *argv, "--no-plot", "-q", "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "Traceback" not in res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("trajdyn plan: error: "), res.stderr
    assert message in lines[0]


# ---------------------------------------------------------------- tune


@pytest.mark.slow
def test_tune_reads_what_plan_wrote(planned, tmp_path):
    from controllers import tune

    res = trajdyn(
        "tune", "--trajectory", str(planned["out"] / "trajectory.json"), "--wn", "25",
        "--scales", "0.8,1.6", "--dt", "0.002", "--payload", "0.5", "--mass", "0",
        "--friction", "0", "--hold", "0.05", "--no-integral", "--out", str(tmp_path),
    )  # fmt: skip
    out = ok(res)
    doc = json.loads((tmp_path / "gains.json").read_text())
    assert (tmp_path / "tune.png").read_bytes()[:4] == b"\x89PNG"
    assert doc["robot"] == "Puma560" and doc["controller"] == "joint-qp"
    assert doc["tau_max"] == [97.6, 186.4, 89.4, 24.2, 20.1, 21.3]  # the plan's limits
    assert {r["variant"] for r in doc["runs"]} == {"nominal", "payload 0.5 kg"}
    assert len(doc["runs"]) == 2 * 2
    k = doc["scales"][doc["picked"]]
    # placed with each joint's own damping B/M at the start (the Puma's motor friction)
    from trajdyn import models
    from trajdyn.cli import trajfile

    traj, _ = trajfile.read_json(str(planned["out"] / "trajectory.json"))
    a = tune.joint_damping(models.puma560(), traj.sample(0.0).q)
    assert np.all(a > 0) and doc["damping_rates"] == pytest.approx(a.tolist())
    g = tune.gains(6, wn=25 * k, zeta=1.0, damping=a)
    assert doc["Kp"] == pytest.approx(g.Kp.tolist()) and doc["Kd"] == pytest.approx(g.Kd.tolist())
    assert f"picked candidate {doc['picked']}" in out
    worst = doc["worst_case"]
    assert f"max error {worst['max_error']:.3e} rad" in out
    # JointQP keeps every plant inside the torque limits
    assert all(r["peak_torque_utilisation"] <= 1.0 + 1e-9 for r in doc["runs"])
    assert all(r["saturated_periods"] == 0 for r in doc["runs"])


def test_tune_reads_a_plain_ros_joint_trajectory(planned, tmp_path):
    """Without trajdyn's exact PPoly, the points' quintic Hermite interpolant is tracked."""
    doc = json.loads((planned["out"] / "trajectory.json").read_text())
    plain = {"joint_names": doc["joint_names"], "points": doc["points"]}
    path = tmp_path / "plain.json"
    path.write_text(json.dumps(plain))
    res = trajdyn(
        "tune", "--trajectory", str(path), "--robot", "puma560", "--scales", "1",
        "--payload", "0", "--mass", "0", "--friction", "0", "--dt", "0.002", "--no-plot",
        "--no-integral", "-q", "--out", str(tmp_path),
    )  # fmt: skip
    ok(res)
    gains = json.loads((tmp_path / "gains.json").read_text())
    assert [r["variant"] for r in gains["runs"]] == ["nominal"]
    assert gains["runs"][0]["max_error"] < 1e-2  # the nominal plant tracks it closely


def test_tune_mistakes(tmp_path):
    res = trajdyn("tune", "--trajectory", "nope.json", "--out", str(tmp_path), cwd=tmp_path)
    assert res.returncode == 2 and "no such file: nope.json" in res.stderr
    assert "Traceback" not in res.stderr


# ---------------------------------------------------------------- bench, examples, robots


@pytest.mark.slow
def test_bench_tiny(tmp_path):
    res = trajdyn(  # compiles the benchmark arms on a cold cache: minutes on a loaded machine
        "bench", "--quick", "--sizes", "1,20", "--periods", "20", "--no-jit", "--gridpoints",
        "30", "--repeats", "1", "--no-others", "--out", str(tmp_path), timeout=900,
    )  # fmt: skip
    out = ok(res)
    results = json.loads((tmp_path / "results.json").read_text())
    report = (tmp_path / "report.md").read_text()
    assert set(results["benchmarks"]) == {"rne", "planning", "control"}
    for name, r in results["benchmarks"].items():
        if "skipped" in r:  # a benchmark module not there yet
            assert f"Skipped: benchmarks/{name}.py" in report
            continue
        assert f"## {name}" in report and r["quick"] is True
    rne = results["benchmarks"]["rne"]
    assert [row["N"] for row in rne["robots"]["puma560"]["batch"]] == [1, 20]
    assert "| puma560 | 20 |" in report and "trajdyn / Pinocchio C++" in report
    assert (tmp_path / "bench_rne.png").read_bytes()[:4] == b"\x89PNG"
    control = results["benchmarks"]["control"]
    assert control["arms"]["panda"]["controllers"]["JointQP"]["periods"] == 20
    planning = results["benchmarks"]["planning"]
    if "skipped" not in planning:
        assert {r["robot"] for r in planning["time_optimal"]} == {"puma560", "ur5", "panda"}
        assert planning["others"] == []
        assert (tmp_path / "bench_planning.png").is_file()
    assert "wrote" in out


@pytest.mark.slow
def test_examples_and_robots(tmp_path):
    out = ok(trajdyn("examples"))
    assert out.count(": ok") == 3 and "MISMATCH" not in out
    out = ok(trajdyn("robots"))
    for name in ("puma560", "ur5", "panda", "planar2r", "planar3r"):
        assert re.search(rf"^{name}\s", out, re.M), name
    out = ok(trajdyn("robots", str(REPO / "tests" / "data" / "testbot.urdf")))
    assert "testbot: 4 joints" in out and "prismatic" in out and "total mass 8.000 kg" in out
    out = ok(trajdyn("robots", "puma560"))
    assert "[97.6, 186.4, 89.4, 24.2, 20.1, 21.3]" in out
    res = trajdyn("robots", "nosuchbot")
    assert res.returncode == 2 and "unknown robot" in res.stderr


@pytest.mark.parametrize("command", ["plan", "tune", "bench", "examples", "robots"])
def test_help_with_an_example(command):
    out = ok(trajdyn(command, "--help"))
    assert "example" in out and f"trajdyn {command}" in out


def test_top_level_help_and_no_command():
    assert "start here" in ok(trajdyn("--help"))
    assert trajdyn().returncode == 2




# ---------------------------------------------------------------- sweep


@pytest.mark.slow
def test_sweep_plan_through_the_console_script(tmp_path):
    lines = (REPO / "examples" / "sweeps" / "plan_planar2r.jsonl").read_text().splitlines()[:3]
    cases = tmp_path / "cases.jsonl"
    cases.write_text("\n".join([*lines, '{"id": "bad", "robot": "nosuchrobot"}']) + "\n")
    res = trajdyn("sweep", "plan", str(cases), "--workers", "0", "--quiet", cwd=tmp_path)
    assert res.returncode == 1, res.stderr  # one case is an error, the others ran
    records = [json.loads(x) for x in (tmp_path / "cases.results.jsonl").read_text().splitlines()]
    assert [r["status"] for r in records].count("ok") == 3
    bad = [r for r in records if r["id"] == "bad"]
    assert len(bad) == 1 and bad[0]["status"] == "error" and "line 4" in bad[0]["error"]
    # a rerun skips what is done
    again = trajdyn("sweep", "plan", str(cases), "--workers", "0", cwd=tmp_path)
    assert again.returncode == 1
    assert len((tmp_path / "cases.results.jsonl").read_text().splitlines()) == 4


def test_sweep_user_mistake_is_one_line_exit_2(tmp_path):
    res = trajdyn("sweep", "plan", str(tmp_path / "missing.jsonl"), cwd=tmp_path)
    assert res.returncode == 2
    assert res.stderr.startswith("trajdyn sweep: error:") and "Traceback" not in res.stderr
    assert "sweep" in ok(trajdyn("--help"))


def test_optimal_that_does_not_converge_is_one_line_exit_2(tmp_path, monkeypatch, capsys):
    import planners
    from planners import ConvergenceError
    from trajdyn.cli import main

    def stuck(*args, **kwargs):
        raise ConvergenceError("IPOPT stopped: Maximum_Iterations_Exceeded", status="x")

    monkeypatch.setattr(planners, "optimal", stuck)
    code = main(["plan", "--method", "optimal", "--out", str(tmp_path), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert "optimal did not converge: IPOPT stopped" in err and "Traceback" not in err


def test_tune_integral_ratio_is_the_ratio_to_wn():
    """``--integral-ratio R`` puts the third pole at R wn, as the sweeps' ``integral_ratio``;
    ``tune.gains(integral_pole=)`` takes the pole itself in rad/s."""
    from controllers import tune
    from trajdyn.cli import build_parser

    args = build_parser().parse_args(["tune", "--integral-ratio", "0.25", "--wn", "8"])
    assert args.integral_ratio == 0.25
    twin = tune.integral_twins([tune.gains(1, wn=8.0, zeta=1.0, report=False)], args.integral_ratio)
    g = tune.gains(1, wn=8.0, zeta=1.0, integral=True, integral_pole=2.0, report=False)
    np.testing.assert_allclose(twin[0].Ki, g.Ki, rtol=1e-12)  # p = 0.25 * 8 = 2 rad/s
    np.testing.assert_allclose(g.Ki, [2.0 * 8.0**2], rtol=1e-12)  # Ki = p wn^2
    res = trajdyn("tune", "--integral-pole", "0.5", "--quiet")
    assert res.returncode == 2 and "--integral-pole" in res.stderr


def test_plan_says_why_optimal_returned_its_warm_start(tmp_path):
    """The planner's info["optimal"] (its warm start handed back) reaches the printed
    table and trajectory.json, with both durations."""
    import planners
    from trajdyn.cli import build_parser
    from trajdyn.cli import plan as cli_plan

    args = build_parser().parse_args(["plan", "--robot", "planar2r", "--method", "jerk"])
    plan = cli_plan.make_plan(args, None)
    warm = plan["traj"]
    reason = (
        f"the optimised motion took {warm.duration + 0.0037:.6g} s after verification, longer "
        f"than this warm start's {warm.duration:.6g} s: the warm start is returned"
    )
    info = {**warm.info, "optimal": {"reason": reason, "solves": [], "duration": warm.duration
                                     + 0.0037}}  # fmt: skip
    plan["traj"] = planners.Trajectory(warm.pp, warm.joint_names, warm.method, info)
    text = cli_plan.table(plan)
    line = next(x for x in text.splitlines() if "--method optimal" in x)
    assert f"{warm.method} {warm.duration:.4f} s" in line
    assert f"optimised motion {warm.duration + 0.0037:.4f} s" in line and reason in line
    paths = cli_plan.write(plan, str(tmp_path), 0.01)
    meta = json.loads(Path(paths["json"]).read_text())["trajdyn"]
    assert meta["optimal"] == {
        "returned": warm.method,
        "reason": reason,
        "optimised_duration": pytest.approx(warm.duration + 0.0037, rel=1e-12),
        "warm_start_duration": pytest.approx(warm.duration, rel=1e-12),
    }
    plan["traj"] = warm  # a plan made by the method asked for says nothing of it
    assert "--method optimal" not in cli_plan.table(plan)


def test_tune_says_which_joint_has_no_headroom_and_what_to_do(tmp_path):
    """A time-optimal plan that uses joint 2's whole torque leaves no room for a payload:
    tune says so in the robot's terms (the torques, checked here against trajdyn.rne
    on the plan read back) and names the flags that make room."""
    import trajdyn as td
    from controllers import tune
    from trajdyn import models
    from trajdyn.cli import trajfile

    (tmp_path / "lim.json").write_text(json.dumps({"torque": [12.0, 4.0]}))
    ok(trajdyn("plan", "--robot", "planar2r", "--method", "time-optimal", "--limits", "lim.json",
               "--no-plot", "-q", "--out", "p", cwd=tmp_path))  # fmt: skip
    res = trajdyn("tune", "--trajectory", "p/trajectory.json", "--limits", "lim.json",
                  "--scales", "1", "--no-integral", "--no-plot", "-q", "--out", "t",
                  cwd=tmp_path)  # fmt: skip
    assert res.returncode == 1, res.stderr
    line = next(x for x in res.stdout.splitlines() if x.startswith("headroom:"))
    m = re.search(r"joint 2 \(joint2\) needs ([\d.]+) N m of its 4 N m .* variant ([\d.]+) N m",
                  line)  # fmt: skip
    assert m, line
    traj, _ = trajfile.read_json(str(tmp_path / "p" / "trajectory.json"))
    robot = models.planar2r()
    q, qd, qdd = traj.sample(np.linspace(0.0, traj.duration, 4001))[:3]
    kg = 0.2 * sum(x.m for x in robot.links)  # the default payload variant
    need = np.abs(td.rne(robot, q, qd, qdd)[:, 1]).max()
    heavy = np.abs(td.rne(tune.with_payload(robot, kg), q, qd, qdd)[:, 1]).max()
    assert float(m.group(1)) == pytest.approx(need, rel=2e-3) and need > 0.98 * 4.0
    assert float(m.group(2)) == pytest.approx(heavy, rel=2e-3) and heavy > 4.0
    assert "past the limit" in line and "--torque-scale" in res.stdout


def _ball_scene(path, centre, radius):
    path.write_text(
        "world:\n  collision_objects:\n    - id: ball\n      primitives:\n"
        f"        - type: sphere\n          dimensions: [{radius}]\n      primitive_poses:\n"
        f"        - position: [{centre[0]:.6f}, {centre[1]:.6f}, {centre[2]:.6f}]\n"
        "          orientation: [0, 0, 0, 1]\n"
    )
    return path


@pytest.mark.slow
def test_plan_around_a_scene(tmp_path):
    # a ball beside the default motion: the clearance is proven and printed; a ball on
    # a waypoint: a one-line error that names the link and the obstacle, exit 2
    from trajdyn import fkine, models
    from trajdyn.cli import _common

    robot = models.puma560()
    W = _common.default_waypoints(robot, "puma560").q
    tool = fkine(robot, W[1])[:3, 3]
    far = _ball_scene(tmp_path / "far.yaml", tool + np.array([0.0, 0.0, 0.6]), 0.05)
    res = trajdyn(
        "plan", "--method", "time-optimal", "--scene", str(far), "--out", str(tmp_path),
        "--no-plot", "--no-html", "-q",
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "clearance proven" in res.stdout and "ball" in res.stdout
    hit = _ball_scene(tmp_path / "hit.yaml", tool, 0.05)
    res = trajdyn(
        "plan", "--method", "time-optimal", "--scene", str(hit), "--out", str(tmp_path),
        "--no-plot", "--no-html", "-q",
    )  # fmt: skip
    assert res.returncode == 2 and "in collision" in res.stderr and "ball" in res.stderr
    assert "Traceback" not in res.stderr
    jerk = trajdyn("plan", "--scene", str(far), "--out", str(tmp_path), "--no-plot", "-q")
    assert jerk.returncode == 0, jerk.stderr  # the default method takes the scene too
    assert "method jerk_limited" in jerk.stdout and "clearance proven" in jerk.stdout
