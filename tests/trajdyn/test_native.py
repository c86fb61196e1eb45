"""The optional compiled path (``trajdyn.native``) against the ordinary one and Pinocchio.

Each robot's C module is built once into a temporary cache. Compiled and
ordinary path (CasADi's VM below ``SMALL`` states, the NumPy kernel from
there on) give the same bits, on single states and batches of every size;
both agree with Pinocchio to round-off; bad input still raises the ordinary
path's messages;
``TRAJDYN_NO_COMPILE=1`` and a missing compiler leave the ordinary path; a
robot is loaded from the cache at its first call, and built in the background
after ``THRESHOLD`` calls.
"""

import os
import shutil
import sysconfig
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from random_robots import random_robot

import trajdyn as td
from trajdyn import native
from trajdyn._kernel import SMALL
from trajdyn.models import planar2r, puma560

pytestmark = [
    pytest.mark.slow,  # compiles a C module per robot
    pytest.mark.skipif(
        shutil.which("gcc") is None
        or not Path(sysconfig.get_paths()["include"], "Python.h").exists(),
        reason="needs a C compiler and Python's headers (the ordinary path is tested everywhere)",
    ),
]

TOL = 1e-9  # vs Pinocchio, as tests/trajdyn/test_pinocchio.py
NAMES = ("rne", "inertia", "gravload", "coriolis", "accel", "fkine", "jacobian", "path_torque")


@pytest.fixture(scope="module", autouse=True)
def cache(tmp_path_factory):
    old = os.environ.get("TRAJDYN_CACHE")
    os.environ["TRAJDYN_CACHE"] = str(tmp_path_factory.mktemp("trajdyn-cache"))
    native.forget()
    yield
    native.forget()
    if old is None:
        del os.environ["TRAJDYN_CACHE"]
    else:
        os.environ["TRAJDYN_CACHE"] = old


@pytest.fixture(scope="module")
def robots():
    # the Puma with friction (sign terms); a robot with prismatic and URDF joints
    # and full inertias
    out = {"puma560": puma560(), "random": PRISMATIC}
    for r in out.values():
        assert native.build(r) is not None
    return out


def rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(1.0, np.max(np.abs(b))))


def calls(robot, q, qd, x):
    return {
        "rne": lambda: td.rne(robot, q, qd, x),
        "inertia": lambda: td.inertia(robot, q),
        "gravload": lambda: td.gravload(robot, q),
        "coriolis": lambda: td.coriolis(robot, q, qd),
        "accel": lambda: td.accel(robot, q, qd, x),
        "fkine": lambda: td.fkine(robot, q),
        "jacobian": lambda: td.jacobian(robot, q),
        "path_torque": lambda: np.concatenate(td.path_torque(robot, q, qd, x), axis=-1),
    }


def _prismatic() -> td.Robot:
    for seed in range(100):
        robot = random_robot(seed, n=4)
        if not all(link.revolute for link in robot.links) and any(
            link.convention == "urdf" for link in robot.links
        ):
            return robot
    raise AssertionError("no random robot with a prismatic and a URDF joint")


PRISMATIC = _prismatic()


@pytest.mark.parametrize("name", ["puma560", "random"])
@pytest.mark.parametrize("N", [None, 1, 5, SMALL - 1, SMALL, 1000])
def test_compiled_equals_ordinary_path_bit_for_bit(robots, name, N):
    robot = robots[name]
    rng = np.random.default_rng(3)
    shape = (robot.n,) if N is None else (N, robot.n)
    q, qd, x = (rng.uniform(-2, 2, shape) for _ in range(3))
    qd[..., 1] = 0.0  # Coulomb friction's sign at rest
    mod = native.FAST[id(robot)]
    assert mod.rne(q, qd, x, None) is not None  # the module takes batches of every size
    assert (mod.accel(q, qd, x, None) is not None) == (N is None)  # accel: single states
    fast = {k: f() for k, f in calls(robot, q, qd, x).items()}
    with native.suspended():
        assert id(robot) not in native.FAST
        slow = {k: f() for k, f in calls(robot, q, qd, x).items()}
    for k in NAMES:
        assert fast[k].shape == slow[k].shape, k
        assert fast[k].dtype == np.float64
        assert np.array_equal(fast[k], slow[k]), k


def test_compiled_matches_pinocchio(robots):
    robot = robots["puma560"]  # Pinocchio has no friction: subtracted
    model = robot.to_pinocchio()
    data = model.createData()
    fid = model.getFrameId("tool")
    rng = np.random.default_rng(4)
    for _ in range(5):
        q, qd, qdd = rng.uniform(-2, 2, (3, robot.n))
        F = td.friction(robot, qd)
        assert rel(td.rne(robot, q, qd, qdd) - F, pin.rnea(model, data, q, qd, qdd)) < TOL
        assert rel(td.inertia(robot, q), pin.crba(model, data, q)) < TOL
        assert rel(td.gravload(robot, q), pin.computeGeneralizedGravity(model, data, q)) < TOL
        assert rel(td.accel(robot, q, qd, qdd), pin.aba(model, data, q, qd, qdd - F)) < TOL
        C = pin.computeCoriolisMatrix(model, data, q, qd)
        assert rel(td.coriolis(robot, q, qd) @ qd, C @ qd) < TOL
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacement(model, data, fid)
        assert rel(td.fkine(robot, q), data.oMf[fid].homogeneous) < TOL
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        assert rel(td.jacobian(robot, q), J) < TOL


def test_declined_input_takes_the_ordinary_path_and_its_messages(robots):
    robot = robots["puma560"]
    n = robot.n
    q = np.zeros(n)
    mod = native.FAST[id(robot)]
    # the module declines everything but finite, C-contiguous, native float64 arrays
    assert mod.rne([0.0] * n, q, q, None) is None
    assert mod.rne(q.astype(np.float32), q, q, None) is None
    one = np.zeros((1, n))
    assert mod.rne(one, one, one, None).shape == (1, n)
    assert mod.rne(one, q, q, None) is None  # (1, n) beside (n,): the ordinary path raises
    assert mod.rne(np.zeros((n, 2))[:, 0], q, q, None) is None  # strided
    assert mod.rne(q, q, q, [0.0, 0.0, -9.81]) is None
    assert mod.rne(q.astype(">f8"), q, q, None) is None
    assert mod.rne(np.zeros((0, n)), np.zeros((0, n)), np.zeros((0, n)), None) is None
    # ... and the public functions convert or raise as they do without the module
    assert np.allclose(td.rne(robot, [0.0] * n, q, q), td.rne(robot, q, q, q))
    assert td.rne(robot, np.zeros((0, n)), np.zeros((0, n)), np.zeros((0, n))).shape == (0, n)
    bad = q.copy()
    bad[2] = np.nan
    with pytest.raises(ValueError, match="qd: contains NaN or infinite values"):
        td.rne(robot, q, bad, q)
    bad[2] = np.inf
    with pytest.raises(ValueError, match="tau: contains NaN or infinite values"):
        td.accel(robot, q, q, bad)
    with pytest.raises(ValueError, match="q: contains NaN or infinite values"):
        td.jacobian(robot, np.full((3, n), -np.inf))
    with pytest.raises(ValueError, match=r"q: expected shape \(6,\) or \(N, 6\)"):
        td.inertia(robot, np.zeros(5))
    with pytest.raises(ValueError, match=r"qd: shape \(2, 6\) does not match q \(3, 6\)"):
        td.coriolis(robot, np.zeros((3, n)), np.zeros((2, n)))
    with pytest.raises(ValueError, match=r"gravity: expected shape \(3,\)"):
        td.gravload(robot, q, np.zeros(2))
    with pytest.raises(ValueError, match="gravity: contains NaN"):
        td.rne(robot, q, q, q, np.array([0.0, np.nan, 0.0]))
    big = np.full(n, 1e308)  # finite values whose sum overflows are accepted
    assert mod.fkine(big) is not None


def test_gravity_argument(robots):
    robot = robots["puma560"]
    rng = np.random.default_rng(5)
    q, qd, qdd = rng.uniform(-1, 1, (3, 4, robot.n))
    g = np.array([1.0, -2.0, -9.0])

    def three():
        tau = td.rne(robot, q, qd, qdd, g)
        return tau, td.gravload(robot, q, g), td.accel(robot, q, qd, qdd, g)

    fast = three()
    with native.suspended():
        slow = three()
    for a, b in zip(fast, slow, strict=True):
        assert np.array_equal(a, b)


def test_no_compile_and_no_compiler_fall_back(monkeypatch):
    robot = planar2r()
    native.forget()
    monkeypatch.setenv("TRAJDYN_NO_COMPILE", "1")
    assert native.build(robot) is None
    threads = len(native._THREADS)  # earlier tests may have started some
    for _ in range(native.THRESHOLD + 1):
        td.rne(robot, np.zeros(2), np.zeros(2), np.zeros(2))
    assert id(robot) not in native.FAST and len(native._THREADS) == threads
    monkeypatch.delenv("TRAJDYN_NO_COMPILE")
    monkeypatch.setenv("CC", "no-such-compiler-trajdyn")
    assert native.build(robot) is None
    assert "no-such-compiler-trajdyn" in native._FAILED
    q = np.array([0.3, -0.2])
    assert np.allclose(td.gravload(robot, q), td.rne(robot, q, np.zeros(2), np.zeros(2)))


def test_loaded_from_cache_at_first_call_and_built_after_threshold(monkeypatch):
    native.forget()
    monkeypatch.setattr(native, "THRESHOLD", 3)
    robot = planar2r(m1=1.5)
    q = np.array([0.1, 0.2])
    for _ in range(3):
        td.gravload(robot, q)
    for t in native._THREADS:
        t.join(timeout=120)
    assert id(robot) in native.FAST
    native.forget()
    twin = planar2r(m1=1.5)  # equal parameters, another object: the cached module
    td.gravload(twin, q)
    assert id(twin) in native.FAST
    assert rel(native.FAST[id(twin)].gravload(q, None), td.gravload(robot, q)) == 0.0
