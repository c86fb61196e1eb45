"""Bad input: a ValueError that names the parameter, at construction and in every algorithm."""

import dataclasses

import numpy as np
import pytest

import trajdyn as td
from trajdyn import lagrange
from trajdyn.models import planar2r, planar3r, puma560


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(m=-1.0), "m: mass must be non-negative"),
        (dict(I=[[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]), "not symmetric"),
        (dict(I=[-1.0, 1.0, 1.0]), "not positive semi-definite"),
        (dict(I=[0.1, 0.1, 1.0]), "triangle inequality"),
        (dict(I=[[1, 0], [0, 1]]), "I: expected shape"),
        (dict(a=float("nan")), "a: contains NaN"),
        (dict(d=float("inf")), "d: contains NaN"),
        (dict(r=[0, 0]), r"r: expected shape \(3,\)"),
        (dict(qlim=(1.0, -1.0)), "qlim: lower 1.0 > upper -1.0"),
        (dict(qlim=(0.0, 1.0, 2.0)), r"qlim: expected shape \(2,\)"),
        (dict(joint="helical"), "joint must be one of"),
        (dict(convention="xyz"), "convention must be one of"),
        (dict(G=0.0), "G: gear ratio must be non-zero"),
        (dict(B=-1.0), "Jm and B must be non-negative"),
        (dict(Tc=(-0.1, 0.1)), "Tc: expected"),
        (dict(qd_max=0.0), "qd_max must be positive"),
        (dict(tau_max=-5.0), "tau_max must be positive"),
        (dict(axis=(1.0, 1.0, 0.0)), "axis must be a unit vector"),
        (dict(origin=np.eye(3)), r"origin: expected shape \(4, 4\)"),
        (dict(origin=np.diag([1, 1, -1, 1.0])), "not a proper rotation"),
        (dict(a="abc"), "a: expected numbers"),
    ],
)
def test_link_validation_names_link_and_parameter(kwargs, match):
    with pytest.raises(ValueError, match=match) as err:
        td.Link(name="elbow", **kwargs)
    assert "link 'elbow'" in str(err.value)


def test_identified_inertia_accepted_when_marked():
    td.Link(I=[0.1, 0.1, 1.0], physical=False)  # no triangle check
    with pytest.raises(ValueError, match="positive semi-definite"):
        td.Link(I=[-1.0, 1.0, 1.0], physical=False)


def test_robot_validation():
    link = td.Link(a=1.0, m=1.0)
    with pytest.raises(ValueError, match="links: a robot needs at least one link"):
        td.Robot(links=())
    with pytest.raises(ValueError, match=r"links\[1\]: expected a Link"):
        td.Robot(links=(link, "not a link"))
    with pytest.raises(ValueError, match=r"gravity: expected shape \(3,\)"):
        td.Robot(links=(link,), gravity=(0, 0))
    with pytest.raises(ValueError, match="base: contains NaN"):
        td.Robot(links=(link,), base=np.full((4, 4), np.nan))
    with pytest.raises(ValueError, match="tool: rotation part"):
        td.Robot(links=(link,), tool=np.diag([2.0, 1, 1, 1]))


def test_robots_are_immutable_and_hashable():
    robot = puma560()
    with pytest.raises(dataclasses.FrozenInstanceError):
        robot.name = "x"
    with pytest.raises(dataclasses.FrozenInstanceError):
        robot.links[0].m = 3.0
    assert puma560() == robot and hash(puma560()) == hash(robot)
    heavier = robot.with_links([dataclasses.replace(robot.links[1], m=20.0), *robot.links[1:]])
    assert heavier != robot
    nf = robot.without_friction()
    assert all(x.B == 0 and x.Tc == (0.0, 0.0) for x in nf.links)
    assert [x.Jm for x in nf.links] == [x.Jm for x in robot.links]
    assert robot.n == 6 and planar3r().n == 3


ROBOT = planar2r()
GOOD = np.zeros(2)
CALLS = {
    "rne": lambda q=GOOD, qd=GOOD, qdd=GOOD: td.rne(ROBOT, q, qd, qdd),
    "inertia": lambda q=GOOD: td.inertia(ROBOT, q),
    "coriolis": lambda q=GOOD, qd=GOOD: td.coriolis(ROBOT, q, qd),
    "gravload": lambda q=GOOD: td.gravload(ROBOT, q),
    "path_torque": lambda q=GOOD, qs=GOOD, qss=GOOD: td.path_torque(ROBOT, q, qs, qss),
    "friction": lambda qd=GOOD: td.friction(ROBOT, qd),
    "itorque": lambda q=GOOD, qdd=GOOD: td.itorque(ROBOT, q, qdd),
    "accel": lambda q=GOOD, qd=GOOD, tau=GOOD: td.accel(ROBOT, q, qd, tau),
    "energy": lambda q=GOOD, qd=GOOD: td.energy(ROBOT, q, qd),
    "fkine": lambda q=GOOD: td.fkine(ROBOT, q),
    "jacobian": lambda q=GOOD: td.jacobian(ROBOT, q),
    "jacobian_dot": lambda q=GOOD, qd=GOOD: td.jacobian_dot(ROBOT, q, qd),
    "resolution": lambda q=GOOD: td.resolution(ROBOT, q),
    "fdyn": lambda q0=GOOD, qd0=GOOD: td.fdyn(ROBOT, 0.01, q0, qd0),
    "lagrange": lambda q=GOOD, qd=GOOD: lagrange.terms(ROBOT, q, qd),
}
BAD = [
    (np.zeros(3), r"expected shape \(2,\) or \(N, 2\)"),
    (np.zeros((4, 3)), r"expected shape \(2,\) or \(N, 2\)"),
    (np.zeros((2, 2, 2)), r"expected shape \(2,\) or \(N, 2\)"),
    (np.array([0.0, np.nan]), "contains NaN or infinite"),
    (np.array([np.inf, 0.0]), "contains NaN or infinite"),
    ("abc", "expected numbers"),
    ([None, 1.0], "expected numbers|contains NaN"),  # None converts to NaN
]


@pytest.mark.parametrize("name", list(CALLS))
@pytest.mark.parametrize(("value", "match"), BAD)
def test_every_algorithm_rejects_bad_states_naming_the_argument(name, value, match):
    f = CALLS[name]
    for arg in f.__code__.co_varnames[: f.__code__.co_argcount]:
        with pytest.raises(ValueError, match=match) as err:
            f(**{arg: value})
        assert str(err.value).startswith(arg + ":"), (name, arg, str(err.value))


@pytest.mark.parametrize("name", [k for k, f in CALLS.items() if f.__code__.co_argcount > 1])
def test_mismatched_batch_shapes(name):
    f = CALLS[name]
    args = f.__code__.co_varnames[: f.__code__.co_argcount]
    kwargs = {args[0]: np.zeros((3, 2)), args[1]: np.zeros((4, 2))}
    with pytest.raises(ValueError, match=f"{args[1]}: shape \\(4, 2\\) does not match {args[0]}"):
        if name == "fdyn":
            td.fdyn(ROBOT, 0.01, **kwargs)
        else:
            f(**kwargs)


def test_other_arguments():
    with pytest.raises(ValueError, match=r"gravity: expected shape \(3,\)"):
        td.rne(ROBOT, GOOD, GOOD, GOOD, gravity=[0, 9.81])
    with pytest.raises(ValueError, match="gravity: contains NaN"):
        td.gravload(ROBOT, GOOD, gravity=[0, np.nan, 0])
    with pytest.raises(ValueError, match="T: expected a positive"):
        td.fdyn(ROBOT, -1.0, GOOD, GOOD)
    with pytest.raises(ValueError, match=r"torque: expected shape \(2,\)"):
        td.fdyn(ROBOT, 0.1, GOOD, GOOD, torque=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="torque\\(t, q, qd\\): contains NaN"):
        td.fdyn(ROBOT, 0.1, GOOD, GOOD, torque=lambda t, q, qd: np.full(2, np.nan))
    with pytest.raises(ValueError, match="q0: fdyn integrates one initial state"):
        td.fdyn(ROBOT, 0.1, np.zeros((2, 2)), np.zeros((2, 2)))
