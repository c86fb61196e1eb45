"""Real robot files end to end: grippers, damping and friction, honest tuning,
readable plots, clean sweep files.

The URDFs in tests/data have the shapes of the public arms' files: ``gripper_arm``
a short arm with a Panda-style two-finger gripper (one finger a ``<mimic>``) and the
xArm7's stiff wrist damping; ``light_arm`` an SO-100-like 0.6 kg arm whose last joint
is a jaw named ``gripper``. Parsed values are checked against Pinocchio reading the
same files. CLI runs go through subprocesses (as tests/cli/test_cli.py), kept small.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import sweeps
from controllers import testing, tune
from trajdyn import Robot, models, rne, urdf
from trajdyn.cli import _common
from trajdyn.cli import plan as cli_plan

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "tests" / "data"
GRIPPER = str(DATA / "gripper_arm.urdf")
LIGHT = str(DATA / "light_arm.urdf")
FINGERS = ["--fix-joint", "finger_joint1", "--fix-joint", "finger_joint2"]
_SCRIPT = Path(sys.executable).with_name("trajdyn")
CMD = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "trajdyn.cli"]


def trajdyn(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run(
        [*CMD, *args], cwd=cwd or REPO, capture_output=True, text=True, timeout=120, env=env
    )


def ok(res: subprocess.CompletedProcess) -> str:
    assert res.returncode == 0, f"exit {res.returncode}\n{res.stdout}\n{res.stderr}"
    return res.stdout


# ---------------------------------------------------------------- 1. grippers


def test_gripper_joints_by_mimic_partner_and_by_name():
    assert urdf.gripper_joints(GRIPPER) == {
        "finger_joint1": "mimicked by finger_joint2",
        "finger_joint2": "mimics finger_joint1",
    }
    assert urdf.gripper_joints(LIGHT) == {"gripper": "named 'gripper'"}
    assert urdf.gripper_joints(DATA / "testbot.urdf") == {}


def test_robots_names_the_gripper_and_the_flags(tmp_path):
    out = ok(trajdyn("robots", GRIPPER))
    assert "gripper_arm: 4 joints" in out  # shown with the mimic pair locked
    assert "finger_joint2  mimics finger_joint1; locked here" in out
    assert "plan the arm alone with: --fix-joint finger_joint1 --fix-joint finger_joint2" in out
    out = ok(trajdyn("robots", LIGHT))
    assert "light_arm: 6 joints" in out and "total mass 0.600 kg" in out
    assert "gripper        named 'gripper'; joint 6 here" in out
    assert "plan the arm alone with: --fix-joint gripper" in out
    out = ok(trajdyn("robots", LIGHT, "--fix-joint", "gripper=30deg"))
    assert "light_arm: 5 joints" in out and "locked (--fix-joint): gripper=0.523599" in out
    assert "total mass 0.600 kg" in out  # the jaw's mass rides on the hand


def test_mimic_error_names_the_flag(tmp_path):
    res = trajdyn("plan", "--robot", GRIPPER, "--out", str(tmp_path), "--no-plot", "-q")
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1
    assert "['finger_joint2'] mimic other joints" in res.stderr
    assert "--fix-joint finger_joint1 --fix-joint finger_joint2" in res.stderr
    assert "fixed_joints" not in res.stderr


def _pin_reduced(path: str, locks: dict) -> tuple:
    """Pinocchio's own reduction of the file: (model, data)."""
    model = pin.buildModelFromUrdf(path)
    q_ref = pin.neutral(model)
    for name, x in locks.items():
        q_ref[model.joints[model.getJointId(name)].idx_q] = x
    ids = sorted(model.getJointId(name) for name in locks)
    reduced = pin.buildReducedModel(model, ids, q_ref)
    return reduced, reduced.createData()


def test_plan_with_locked_fingers_efforts_match_pinocchio(tmp_path):
    """Efforts of a plan on the locked arm = Pinocchio's rnea of its own reduced model
    (fingers at 0.02 m) + the URDF's damping b qd + friction f sign(qd), to 1e-9."""
    out = ok(
        trajdyn(
            "plan", "--robot", GRIPPER, "--fix-joint", "finger_joint1=0.02",
            "--fix-joint", "finger_joint2=0.02", "--method", "time-optimal",
            "--gridpoints", "40", "--no-plot", "--out", str(tmp_path),
        )
    )  # fmt: skip
    assert "torque = rigid body + viscous damping + Coulomb friction" in out
    doc = json.loads((tmp_path / "trajectory.json").read_text())
    assert doc["joint_names"] == ["j1", "j2", "j3", "j4"]
    meta = doc["trajdyn"]
    assert meta["fixed_joints"] == {"finger_joint1": 0.02, "finger_joint2": 0.02}
    assert meta["effort_terms"] == {
        "rigid_body": True, "motor_inertia": False, "viscous": True, "coulomb": True,
    }  # fmt: skip
    model, data = _pin_reduced(GRIPPER, {"finger_joint1": 0.02, "finger_joint2": 0.02})
    b = np.array([1.0, 1.0, 0.5, 2.0])  # the file's <dynamics>
    f = np.array([0.8, 0.6, 0.3, 0.2])
    moving = 0
    for p in doc["points"][1:-1]:
        q, qd, qdd = (np.array(p[k]) for k in ("positions", "velocities", "accelerations"))
        if np.min(np.abs(qd)) < 1e-6:
            continue  # sign(qd) undecided at rest
        moving += 1
        ref = pin.rnea(model, data, q, qd, qdd) + b * qd + f * np.sign(qd)
        np.testing.assert_allclose(p["effort"], ref, rtol=1e-9, atol=1e-9)
    assert moving > 5


def test_no_friction_plans_and_reports_the_rigid_body_torque(tmp_path):
    out = ok(
        trajdyn(
            "plan", "--robot", GRIPPER, *FINGERS, "--no-friction", "--method", "time-optimal",
            "--gridpoints", "40", "--no-plot", "--out", str(tmp_path),
        )
    )  # fmt: skip
    assert "torque = rigid body (efforts and torque limits)" in out
    doc = json.loads((tmp_path / "trajectory.json").read_text())
    assert not doc["trajdyn"]["effort_terms"]["viscous"]
    assert not doc["trajdyn"]["effort_terms"]["coulomb"]
    model, data = _pin_reduced(GRIPPER, {"finger_joint1": 0.0, "finger_joint2": 0.0})
    for p in doc["points"][::5]:
        q, qd, qdd = (np.array(p[k]) for k in ("positions", "velocities", "accelerations"))
        np.testing.assert_allclose(p["effort"], pin.rnea(model, data, q, qd, qdd), atol=1e-9)


def test_fix_joint_parsing_and_mistakes():
    assert _common.parse_fix_joints(["a", "b=0.1", "c = 30deg"]) == {
        "a": None,
        "b": 0.1,
        "c": pytest.approx(math.pi / 6, rel=1e-15),
    }
    for bad, msg in (
        (["=1"], "expected NAME"),
        (["a=x"], "VALUE must be a number"),
        (["a=nan"], "finite"),
        (["a", "a=1"], "given twice"),
    ):
        with pytest.raises(_common.UserError, match=msg):
            _common.parse_fix_joints(bad)
    with pytest.raises(_common.UserError, match="--fix-joint: no joint named 'nope'"):
        _common.load_robot(LIGHT, fixed={"nope": None})
    with pytest.raises(_common.UserError, match=r"'gripper' locked at 2 is outside its limits"):
        _common.load_robot(LIGHT, fixed={"gripper": 2.0})


def test_fix_joint_on_a_built_in_robot_is_the_full_model_at_that_position():
    """planar3r with joint3 locked at 0.5: its torques are the full model's at
    q3 = 0.5, qd3 = qdd3 = 0 (first two joints), to 1e-12."""
    full = models.planar3r()
    locked = _common.load_robot("planar3r", fixed={"joint3": 0.5})
    assert locked.n == 2 and locked.joint_names == ["joint1", "joint2"]
    rng = np.random.default_rng(3)
    q, qd, qdd = rng.normal(size=(3, 8, 2))
    pad = np.zeros((8, 1))
    ref = rne(full, np.hstack([q, pad + 0.5]), np.hstack([qd, pad]), np.hstack([qdd, pad]))
    np.testing.assert_allclose(rne(locked, q, qd, qdd), ref[:, :2], rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------- 4. damping and friction


def _robots_table(out: str) -> dict[str, tuple[float, str]]:
    rows = {}
    for line in out.splitlines():
        cells = line.split()
        if cells and cells[0].isdigit() and len(cells) >= 10:
            rows[cells[1]] = (float(cells[-2]), cells[-1])
    return rows


def test_robots_shows_damping_and_friction_as_pinocchio_reads_them():
    out = ok(trajdyn("robots", str(DATA / "testbot.urdf")))
    model = pin.buildModelFromUrdf(str(DATA / "testbot.urdf"))
    rows = _robots_table(out)
    for j, name in enumerate(["j1", "j2", "j3", "j4"]):
        jm = model.joints[model.getJointId(name)]
        damping, friction = rows[name]
        assert damping == pytest.approx(model.damping[jm.idx_v], abs=1e-12)
        assert float(friction) == pytest.approx(model.friction[jm.idx_v], abs=1e-12)
    assert "`trajdyn plan --no-friction` leaves them out" in out
    # the Puma's drive terms at the joint: G^2 B and |G| Tc+ / |G| Tc-, as to_pinocchio has them
    out = ok(trajdyn("robots", "puma560"))
    p = models.puma560().to_pinocchio()
    rows = _robots_table(out)
    for j in range(6):
        damping, friction = rows[f"joint{j + 1}"]
        assert damping == pytest.approx(p.damping[j], rel=1e-3)
        assert float(friction.split("/")[0]) == pytest.approx(p.upperDryFrictionLimit[j], rel=1e-3)


# ---------------------------------------------------------------- 2(b), 3. honest tuning


@pytest.fixture(scope="module")
def rigid_arm() -> Robot:
    """The gripper arm, fingers locked, without its stiff damping (so the plant's own
    integration is not what diverges here: only the gains can make it)."""
    return Robot.from_urdf(
        GRIPPER, fixed_joints=["finger_joint1", "finger_joint2"]
    ).without_friction()


def _move(robot: Robot):
    q0 = np.array([0.0, 0.2, -0.3, 0.0])
    return testing.quintic(robot, q0, q0 + 0.3, 0.4, hold=0.05)


def test_a_diverged_run_is_never_ranked(rigid_arm):
    # wn = 5000 rad/s at dt = 1 ms is far past the sampled loop's stability (wn dt > 2)
    assert tune.max_stable_wn(1.0, 1e-3) < 5000
    cands = [tune.gains(4, wn=w, zeta=1.0, report=False) for w in (15.0, 5000.0)]
    free = np.full(4, np.inf)  # no torque limit: nothing bounds a diverging loop
    res = tune.robust(
        rigid_arm,
        _move(rigid_arm),
        cands,
        variants={"nominal": rigid_arm},
        tau_max=free,
        integral=False,
    )
    bad = [r for r in res.rows if r["candidate"] == 1]
    assert bad[0]["diverged"] and bad[0]["max_error"] == math.inf
    assert [s["diverged"] for s in res.summary] == [0, 1]
    assert res.best == 0 and res.feasible and res.usable
    assert "diverged" in res.table()


def test_every_candidate_diverged_raises_with_the_runs(rigid_arm):
    cands = [tune.gains(4, wn=w, zeta=1.0, report=False) for w in (4000.0, 8000.0)]
    with pytest.raises(tune.TuningError, match="every candidate's closed loop diverged") as ei:
        tune.robust(
            rigid_arm,
            _move(rigid_arm),
            cands,
            variants={"nominal": rigid_arm},
            tau_max=np.full(4, np.inf),
            integral=False,
        )
    assert len(ei.value.result.rows) == 2 and all(r["diverged"] for r in ei.value.result.rows)
    assert not ei.value.result.usable


def test_feasible_only_within_the_error_bound(rigid_arm):
    ref = _move(rigid_arm)
    heavy = tune.with_payload(rigid_arm, 2.0)
    cands = [tune.gains(4, wn=w, zeta=1.0, report=False) for w in (5.0, 30.0)]
    v = {"nominal": rigid_arm, "payload": heavy}
    free = tune.robust(rigid_arm, ref, cands, variants=v, integral=False)
    worst = [s["worst_max_error"] for s in free.summary]
    assert worst[0] > worst[1] > 0  # the stiffer loop tracks better
    bound = 0.5 * (worst[0] + worst[1])
    mid = tune.robust(rigid_arm, ref, cands, variants=v, max_error=bound, integral=False)
    assert [s["feasible"] for s in mid.summary] == [False, True] and mid.best == 1
    tight = tune.robust(
        rigid_arm, ref, cands, variants=v, max_error=0.5 * worst[1], integral=False
    )
    assert not tight.feasible and "exceeds the bound" in tight.reason
    with pytest.raises(ValueError, match="max_error"):
        tune.robust(rigid_arm, ref, cands, variants=v, max_error=-1.0)


def test_default_payload_scales_with_the_robot():
    light = Robot.from_urdf(LIGHT, fixed_joints=["gripper"])
    mass = sum(x.m for x in light.links)
    assert mass == pytest.approx(0.6, abs=1e-12)
    v = tune.plant_variations(light)
    assert "payload 0.12 kg" in v
    assert v["payload 0.12 kg"].links[-1].m == pytest.approx(light.links[-1].m + 0.12, rel=1e-12)
    assert tune.default_payload(models.puma560()) == pytest.approx(0.2 * 23.45, rel=1e-12)


def test_tune_says_the_payload_and_exits_1_when_everything_diverges(tmp_path):
    (tmp_path / "free.json").write_text('{"torque": null}')
    res = trajdyn(
        "tune", "--robot", GRIPPER, *FINGERS, "--controller", "computed-torque",
        "--limits", str(tmp_path / "free.json"), "--wn", "100", "--scales", "40,80",
        "--mass", "0", "--friction", "0", "--hold", "0", "--no-plot", "--out", str(tmp_path),
    )  # fmt: skip
    assert res.returncode == 1, res.stderr
    assert "payload variant 1.05 kg (20 % of its 5.23 kg moving mass" in res.stdout
    assert "NOTHING PICKED: every candidate's closed loop diverged" in res.stdout
    assert "picked candidate" not in res.stdout
    assert not (tmp_path / "gains.json").exists()


def test_tune_payload_rated_for_a_known_built_in_else_from_the_mass():
    from types import SimpleNamespace

    from trajdyn.cli import tune as cli_tune

    args = SimpleNamespace(payload=None, robot_spec="puma560")
    kg, why = cli_tune._payload(args, models.puma560(), tune)
    assert kg == 2.5 and why == "the Puma560's rated payload"
    args.payload = 0.7
    assert cli_tune._payload(args, models.puma560(), tune) == (0.7, "--payload")


def test_tune_payload_of_a_robot_without_a_rating(tmp_path):
    res = trajdyn(
        "tune", "--robot", "planar2r", "--wn", "10", "--scales", "1", "--dt", "0.004",
        "--mass", "0", "--friction", "0", "--hold", "0", "--no-plot", "--out", str(tmp_path),
    )  # fmt: skip
    assert "payload variant 0.4 kg (20 % of its 2 kg moving mass" in res.stdout, res.stdout
    assert res.returncode in (0, 1)
    doc = json.loads((tmp_path / "gains.json").read_text())
    assert doc["payload"]["kg"] == pytest.approx(0.4) and doc["max_error_bound"] == 0.05
    assert doc["feasible"] == (res.returncode == 0)


# ---------------------------------------------------------------- 5, 6. wording, plots


def test_time_optimal_waypoint_times_hit_the_waypoints():
    import planners

    robot = models.puma560()
    W = np.deg2rad(_common.PUMA_WAYPOINTS_DEG)
    lim = planners.Limits(**{k: _common.PUMA_LIMITS[k] for k in ("velocity", "torque")})
    traj = planners.time_optimal(robot, W, lim, gridpoints=30)
    t = cli_plan.waypoint_times(traj, W)
    assert t[0] == 0.0 and t[-1] == pytest.approx(traj.duration, rel=1e-9)
    assert np.all(np.diff(t) > 0)
    np.testing.assert_allclose(traj.sample(np.array(t)).q, W, atol=1e-9)


def test_position_panel_scaled_to_the_motion():
    from trajdyn.cli import plots

    plt = plots._pyplot()
    fig, (a, b) = plt.subplots(1, 2)
    data = np.linspace(10.0, 40.0, 50)  # a 30 deg motion in a +-360 deg range
    plots._limits(a, -360.0, 360.0, data, only_near=True, min_span=1.0)
    lo, hi = a.get_ylim()
    assert len(a.lines) == 0 and lo > 0 and hi < 50  # no limit line, the motion fills it
    assert "off scale" in a.texts[0].get_text()
    plots._limits(b, -360.0, 45.0, data, only_near=True, min_span=1.0)  # 5 deg from the top
    assert [ln.get_ydata()[0] for ln in b.lines] == [45.0]
    plt.close(fig)


def test_jerk_limited_table_says_what_it_compares():
    from types import SimpleNamespace

    import planners

    robot = models.planar2r()
    W = np.array([[0.0, 0.0], [0.8, -0.5], [1.2, 0.3]])
    lim = planners.Limits(velocity=[2, 2], acceleration=[8, 8], jerk=[80, 80])
    traj = planners.jerk_limited(robot, W, lim)
    wp = _common.Waypoints(W, "rad", "test")
    text = cli_plan.table(
        {
            "robot": robot,
            "traj": traj,
            "report": planners.check(robot, traj, lim),
            "waypoints": wp,
            "limits": {"velocity": [2, 2], "acceleration": [8, 8], "jerk": [80, 80]},
            "sources": dict.fromkeys(("velocity", "acceleration", "jerk"), "test"),
            "enforced": ("velocity", "acceleration", "jerk"),
            "args": SimpleNamespace(),
        }
    )
    assert "time-optimal without a jerk limit along a spline through the same waypoints" in text
    assert "does not follow that spline" in text
    assert "time-optimal along the same path" not in text


# ---------------------------------------------------------------- 7. sweeps


def _lines(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines() if x.strip()]


def test_sweep_waypoint_outside_the_limits_is_an_error_and_joints_count_from_1(tmp_path):
    cases = [
        {"id": "out", "robot": "puma560", "waypoints": [[0] * 6, [0, 0, 0, 0, 3.0, 0]],
         "limits": {"velocity": 1.0}},
        {"id": "held", "robot": "planar2r", "waypoints": [[0, 0], [1, 1]],
         "limits": {"velocity": 2, "acceleration": 5, "torque": [1000, 0.5]}},
    ]  # fmt: skip
    res = sweeps.plan(cases, out=tmp_path / "r.jsonl", workers=0, progress=False)
    out, held = res.records
    assert out["status"] == "error"
    assert "joint 5 (joint5) at 3 is outside its limits" in out["error"]
    assert held["status"] == "infeasible" and held["limit"] == "torque"
    # joint2 alone has a tiny torque limit: the record counts it from 1 and names it
    assert held["joint"] == 2 and held["joint_name"] == "joint2"


def test_sweep_file_has_one_line_per_case_even_when_interrupted(tmp_path):
    out = tmp_path / "r.jsonl"
    cases = [
        {"id": "bad", "robot": "planar2r", "waypoints": [[0, 0]]},
        *(
            {"id": f"c{k}", "robot": "planar2r", "waypoints": [[0, 0], [0.2 + 0.1 * k, 0.3]],
             "limits": {"velocity": 2, "acceleration": 5}, "options": {"gridpoints": 20}}
            for k in range(3)
        ),
    ]  # fmt: skip
    sweeps.plan(cases[:2], out=out, workers=0, progress=False)
    assert [r["id"] for r in _lines(out)] == ["bad", "c0"]

    def stop(rec: dict) -> None:
        if rec["id"] == "c1":
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweeps.plan(cases, out=out, workers=0, progress=False, on_record=stop)
    ids = [r["id"] for r in _lines(out)]
    assert sorted(ids) == ["bad", "c0", "c1"]  # the error once, c1 written, c2 not yet
    res = sweeps.plan(cases, out=out, workers=0, progress=False)
    assert res.skipped == ["c0", "c1"] and [r["id"] for r in _lines(out)] == [
        "bad", "c0", "c1", "c2",
    ]  # fmt: skip


def test_sweep_removes_a_temporary_left_by_a_killed_rewrite(tmp_path):
    out = tmp_path / "r.jsonl"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    stale = tmp_path / f"r.jsonl.tmp-{dead.stdout.strip()}"
    stale.write_text('{"id": "half')
    alive = tmp_path / f"r.jsonl.tmp-{os.getppid()}"  # a live process's: left alone
    alive.write_text("")
    case = {"robot": "planar2r", "waypoints": [[0, 0], [0.3, 0.3]], "limits": {"velocity": 2}}
    sweeps.plan([case], out=out, workers=0, progress=False)
    assert not stale.exists() and alive.exists()
    assert [p.name for p in tmp_path.iterdir() if ".tmp-" in p.name] == [alive.name]
    assert len(_lines(out)) == 1


def test_sweep_case_locks_gripper_joints(tmp_path):
    wp = [[0.0, 0.2, -0.3, 0.0], [0.3, 0.5, 0.0, 0.4]]
    cases = [
        {"id": "locked", "robot": {"urdf": GRIPPER, "fixed_joints": ["finger_joint1",
         "finger_joint2"]}, "waypoints": wp, "options": {"gridpoints": 20}},
        {"id": "mimic", "robot": GRIPPER, "waypoints": wp},
    ]  # fmt: skip
    cases.append(
        {"id": "builtin", "robot": {"model": "planar3r", "fixed_joints": {"joint3": 0.5}},
         "waypoints": [[0, 0], [0.4, -0.3]], "limits": {"velocity": 2, "acceleration": 5},
         "options": {"gridpoints": 20}}
    )  # fmt: skip
    res = sweeps.plan(cases, workers=0, progress=False)
    assert res.records[0]["status"] == "ok"
    assert res.records[1]["status"] == "error" and '"fixed_joints"' in res.records[1]["error"]
    assert res.records[2]["status"] == "ok", res.records[2]


def test_tune_on_a_plan_locks_what_the_plan_locked(tmp_path):
    ok(
        trajdyn(
            "plan", "--robot", LIGHT, "--fix-joint", "gripper=0.3", "--method", "time-optimal",
            "--gridpoints", "30", "--no-plot", "-q", "--out", str(tmp_path),
        )
    )  # fmt: skip
    res = trajdyn(
        "plan", "--robot", LIGHT, "--method", "time-optimal", "--gridpoints", "20",
        "--no-plot", "-q", "--out", str(tmp_path / "free"),
    )  # fmt: skip
    assert "note: gripper look(s) like a gripper's joint(s)" in res.stderr
    assert "--fix-joint gripper plans the arm alone" in res.stderr
    traj = tmp_path / "trajectory.json"
    assert json.loads(traj.read_text())["trajdyn"]["fixed_joints"] == {"gripper": 0.3}
    res = trajdyn(
        "tune", "--trajectory", str(traj), "--scales", "1", "--dt", "0.002", "--hold", "0",
        "--mass", "0", "--friction", "0", "--no-plot", "-q", "--out", str(tmp_path),
    )  # fmt: skip
    assert res.returncode in (0, 1), res.stderr  # 1: the stiff servo damping may diverge
    assert f"robot light_arm, reference {traj}" in res.stdout


def test_stiff_wrist_at_1ms_a_diverged_run_is_never_the_pick(tmp_path):
    """The xArm7-shaped wrist (2 N m s/rad on 1.4e-4 kg m^2) at the 1 ms control period:
    whether or not the plant integration holds there, no diverged run is picked: either
    the pick's runs are all finite, or nothing is picked, nothing written, exit 1."""
    res = trajdyn(
        "tune", "--robot", GRIPPER, *FINGERS, "--scales", "1,2", "--mass", "0",
        "--friction", "0", "--hold", "0", "--no-plot", "-q", "--out", str(tmp_path),
    )  # fmt: skip
    assert res.returncode in (0, 1), res.stderr
    gains = tmp_path / "gains.json"
    if "NOTHING PICKED" in res.stdout:
        assert res.returncode == 1 and not gains.exists()
        assert "every candidate's closed loop diverged" in res.stdout
        return
    doc = json.loads(gains.read_text())
    picked = [r for r in doc["runs"] if r["candidate"] == doc["picked"]]
    assert picked and not any(r["diverged"] for r in picked)
    assert all(r["max_error"] is not None for r in picked)  # inf is written as null
    assert (res.returncode == 0) == doc["feasible"]
