"""Agreement with Pinocchio on random states: every quantity to round-off.

Robots: Pinocchio's sample manipulator (through ``from_pinocchio``), the test
URDF with fixed, prismatic and continuous joints (``from_urdf``), ``ur5()``,
``panda()`` and ``puma560().without_friction()``. The built-in DH robots are
compared twice: with a Pinocchio model built here from their DH tables
independently of trajdyn's ``chain`` (so the DH conventions are checked too),
and with ``robot.to_pinocchio()``.

Pinocchio's ``rnea``/``aba`` have no joint friction, so friction is removed
(``without_friction``) or subtracted (``trajdyn.friction``); motor inertia is
Pinocchio's armature (``G^2 Jm``), which ``rnea``, ``crba`` and ``aba`` include.
Fkine is compared with Pinocchio's frame placements of the same link frames,
the tool Jacobian with ``computeFrameJacobian(..., LOCAL_WORLD_ALIGNED)`` on a
frame at the tool.

The error of an array is ``max|a - b| / max(1, max|b|)`` over the batch:
relative to the quantity's scale, absolute where it is small. Run this file as
a script to print the measured errors.
"""

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import trajdyn as td
from trajdyn import urdf
from trajdyn.models import panda, puma560, ur5

TESTBOT = Path(__file__).parents[1] / "data" / "testbot.urdf"
TOL = 1e-9
N = 24


def rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(1.0, np.max(np.abs(b))))


def _se3(T):
    return pin.SE3(np.array(T[:3, :3]), np.array(T[:3, 3]))


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _t(x=0.0, z=0.0):
    T = np.eye(4)
    T[0, 3], T[2, 3] = x, z
    return T


def dh_model(robot):
    """A Pinocchio model of a revolute DH robot, straight from its DH table.

    Standard DH: link i = link i-1 . Rz(theta + q) Tz(d) Tx(a) Rx(alpha), so joint
    i turns about z of the joint frame link_{i-1} Rz(theta) and the link frame
    sits at Tz(d) Tx(a) Rx(alpha) in it. Modified DH: link i = link i-1 .
    Rx(alpha) Tx(a) Rz(theta + q) Tz(d), the joint frame is the link frame.
    Frames ``link{i}`` at the link frames and ``tool``. Independent of trajdyn.chain.
    """
    model = pin.Model()
    prev = np.array(robot.base)  # pin joint frame i-1 -> link frame i-1
    parent = 0
    for i, x in enumerate(robot.links, start=1):
        assert x.revolute and x.convention in ("sdh", "mdh")
        theta = x.theta + x.offset
        if x.convention == "sdh":
            place, body = prev @ _rz(theta), _t(z=x.d) @ _t(x=x.a) @ _rx(x.alpha)
        else:
            place, body = prev @ _rx(x.alpha) @ _t(x=x.a) @ _rz(theta) @ _t(z=x.d), np.eye(4)
        jid = model.addJoint(parent, pin.JointModelRZ(), _se3(place), f"j{i}")
        inertia = pin.Inertia(x.m, np.array(x.r), np.array(x.I))
        model.appendBodyToJoint(jid, _se3(body).act(inertia), pin.SE3.Identity())
        model.addFrame(pin.Frame(f"link{i}", jid, 0, _se3(body), pin.FrameType.OP_FRAME))
        prev, parent = body, jid
    model.addFrame(
        pin.Frame("tool", parent, 0, _se3(prev @ np.array(robot.tool)), pin.FrameType.OP_FRAME)
    )
    model.armature = np.array([x.G**2 * x.Jm for x in robot.links])
    model.gravity = pin.Motion(np.array(robot.gravity), np.zeros(3))
    return model


def _sample():
    model = pin.buildSampleModelManipulator()
    # a tool frame off the last joint's origin, so the tool Jacobian has a lever
    T = _se3(_rx(0.4) @ _rz(-0.3) @ _t(x=0.05, z=0.12))
    model.addFrame(pin.Frame("tcp", model.njoints - 1, 0, T, pin.FrameType.OP_FRAME))
    robot = td.Robot.from_pinocchio(model, tool="tcp")
    return robot, model, list(model.names)[1:], "tcp"


def _testbot():
    robot = td.Robot.from_urdf(TESTBOT, tool="tool0").without_friction()
    model = pin.buildModelFromUrdf(str(TESTBOT))
    return robot, model, ["link1", "link2", "link3", "link4"], "tool0"


def _dh(make):
    def case():
        robot = make()
        return robot, dh_model(robot), [f"link{i}" for i in range(1, robot.n + 1)], "tool"

    return case


def _converted(make):
    def case():
        robot = make()
        return robot, robot.to_pinocchio(), urdf.link_frame_names(robot), urdf.TOOL_FRAME

    return case


def mixed_robot():
    """Every link kind at once: DH and URDF links, prismatic joints, offsets, gears
    (motor inertia through G^2, negative G), a base and a tool."""
    T = np.eye(4)
    T[:3, :3] = pin.rpy.rpyToMatrix(0.3, -0.5, 1.1)
    T[:3, 3] = (0.1, -0.2, 0.3)
    inertia = np.array([[0.03, 0.001, -0.002], [0.001, 0.02, 0.0005], [-0.002, 0.0005, 0.025]])
    links = (
        td.Link(
            a=0.2,
            d=0.3,
            alpha=0.7,
            offset=0.4,
            m=2.0,
            r=(0.1, 0, 0.05),
            I=inertia,
            Jm=2e-4,
            G=-40.0,
            name="sdh_rev",
        ),
        td.Link(
            joint="prismatic",
            a=0.1,
            alpha=-np.pi / 2,
            theta=0.3,
            offset=0.2,
            m=1.5,
            r=(0, 0.05, -0.1),
            I=inertia,
            Jm=1e-4,
            G=20.0,
            name="sdh_pri",
        ),
        td.Link(
            convention="mdh",
            a=0.15,
            alpha=np.pi / 2,
            d=0.05,
            offset=-0.6,
            m=1.2,
            r=(0.02, 0.03, 0.04),
            I=inertia,
            name="mdh_rev",
        ),
        td.Link(
            convention="urdf",
            joint="prismatic",
            origin=T,
            axis=(0.0, 0.6, -0.8),
            offset=0.1,
            m=0.8,
            r=(0.0, 0.1, 0.02),
            I=inertia,
            Jm=5e-5,
            G=10.0,
            name="urdf_pri",
        ),
        td.Link(
            convention="urdf",
            origin=T,
            axis=(1.0, 0.0, 0.0),
            m=0.5,
            r=(0.05, 0, 0),
            I=0.5 * inertia,
            name="urdf_rev",
        ),
    )
    base = np.eye(4)
    base[:3, :3] = pin.rpy.rpyToMatrix(0.1, 0.2, -0.3)
    base[:3, 3] = (0.5, 0.0, 0.2)
    tool = np.eye(4)
    tool[:3, 3] = (0.0, 0.05, 0.1)
    return td.Robot(links=links, name="mixed", gravity=(0.5, -1.0, -9.7), base=base, tool=tool)


def _puma():
    return puma560().without_friction()


def _testbot_robot():
    return _testbot()[0]


CASES = {
    "sample": _sample,
    "testbot": _testbot,
    "ur5": _dh(ur5),
    "panda": _dh(panda),
    "puma560": _dh(_puma),
    "ur5/to_pinocchio": _converted(ur5),
    "panda/to_pinocchio": _converted(panda),
    "puma560/to_pinocchio": _converted(_puma),
    "testbot/to_pinocchio": _converted(_testbot_robot),
    "mixed/to_pinocchio": _converted(mixed_robot),
}


def errors(case, n_states=N, seed=0):
    """Max relative error of each quantity over ``n_states`` random states."""
    robot, model, frames, tool = CASES[case]()
    data = model.createData()
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (n_states, robot.n))
    qd = rng.uniform(-2, 2, (n_states, robot.n))
    qdd = rng.uniform(-5, 5, (n_states, robot.n))
    qp = urdf.q_to_pinocchio(model, q)
    ours = {
        "rne": td.rne(robot, q, qd, qdd),
        "inertia": td.inertia(robot, q),
        "gravload": td.gravload(robot, q),
        "coriolis": td.coriolis(robot, q, qd),
        "fkine": td.fkine(robot, q, frames=True),
        "fkine tool": td.fkine(robot, q),
        "jacobian": td.jacobian(robot, q),
    }
    tau = ours["rne"]
    ours["accel"] = td.accel(robot, q, qd, tau)
    ids = [model.getFrameId(f) for f in frames]
    tid = model.getFrameId(tool)
    theirs = {k: np.empty_like(v) for k, v in ours.items()}
    for k in range(n_states):
        theirs["rne"][k] = pin.rnea(model, data, qp[k], qd[k], qdd[k])
        M = pin.crba(model, data, qp[k])
        theirs["inertia"][k] = np.triu(M) + np.triu(M, 1).T
        theirs["gravload"][k] = pin.computeGeneralizedGravity(model, data, qp[k])
        theirs["coriolis"][k] = pin.computeCoriolisMatrix(model, data, qp[k], qd[k])
        theirs["accel"][k] = pin.aba(model, data, qp[k], qd[k], tau[k])
        pin.framesForwardKinematics(model, data, qp[k])
        theirs["fkine"][k] = [data.oMf[i].homogeneous for i in ids]
        theirs["fkine tool"][k] = data.oMf[tid].homogeneous
        theirs["jacobian"][k] = pin.computeFrameJacobian(
            model, data, qp[k], tid, pin.LOCAL_WORLD_ALIGNED
        )
    return {k: rel(ours[k], theirs[k]) for k in ours}


@pytest.mark.parametrize("case", list(CASES))
def test_agrees_with_pinocchio(case):
    err = errors(case)
    bad = {k: v for k, v in err.items() if not v <= TOL}
    assert not bad, f"{case}: relative errors above {TOL}: {bad}"


def test_friction_is_the_only_difference():
    """Puma 560 with its friction: rne - friction is Pinocchio's rnea (armature included)."""
    robot = puma560()
    model = dh_model(robot)
    data = model.createData()
    rng = np.random.default_rng(5)
    q, qd, qdd = rng.uniform(-2, 2, (3, N, 6))
    tau = td.rne(robot, q, qd, qdd) - td.friction(robot, qd)
    ref = np.array([pin.rnea(model, data, *x) for x in zip(q, qd, qdd, strict=True)])
    assert rel(tau, ref) <= TOL
    assert np.max(np.abs(model.armature)) > 0.1  # the motor inertia matters here


def test_coriolis_factorisation():
    """C qd is the velocity term, and dM/dt - 2C is skew-symmetric.

    dM/dt from Pinocchio's crba by central differences along qd (step 1e-5:
    truncation and round-off both near 1e-10, hence the looser tolerance).
    """
    robot, model, _, _ = _testbot()
    data = model.createData()
    rng = np.random.default_rng(6)
    q, qd = rng.uniform(-2, 2, (2, N, robot.n))
    C = td.coriolis(robot, q, qd)
    V = td.rne(robot, q, qd, np.zeros_like(q), gravity=np.zeros(3))
    assert rel(np.einsum("nij,nj->ni", C, qd), V) <= TOL
    h = 1e-5

    def M(x):
        Mu = pin.crba(model, data, urdf.q_to_pinocchio(model, x))
        return np.triu(Mu) + np.triu(Mu, 1).T

    for k in range(N):
        Mdot = (M(q[k] + h * qd[k]) - M(q[k] - h * qd[k])) / (2 * h)
        S = Mdot - 2 * C[k]
        assert np.max(np.abs(S + S.T)) <= 1e-7 * max(1.0, np.max(np.abs(Mdot)))


if __name__ == "__main__":  # print the measured errors: python tests/trajdyn/test_pinocchio.py
    rows = {case: errors(case, n_states=200, seed=1) for case in CASES}
    keys = list(next(iter(rows.values())))
    print(f"{'robot':22s}" + "".join(f"{k:>12s}" for k in keys))
    for case, err in rows.items():
        print(f"{case:22s}" + "".join(f"{err[k]:12.1e}" for k in keys))
