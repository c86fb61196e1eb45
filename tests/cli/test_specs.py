"""Robot and limit specs: one reading for the command line and the sweeps."""

from __future__ import annotations

import json

import numpy as np
import pytest

import trajdyn
from planners.limit_specs import limits_from_spec, parse_limits
from sweeps import cases
from trajdyn import models, robot_specs
from trajdyn.cli import _common
from trajdyn.cli import tune as cli_tune

# the Robotics Toolbox's Puma 560 drive limits (puma560akb / Corke), N m
TOOLBOX_PUMA_TAU = [97.6, 186.4, 89.4, 24.2, 20.1, 21.3]


def _sweep_robot(spec):
    return cases.build_robot(cases.robot_key(spec))


@pytest.mark.parametrize("name", robot_specs.BUILTIN)
def test_every_name_means_the_same_robot_to_the_cli_and_the_sweeps(name):
    cli, sweep = _common.load_robot(name), _sweep_robot(name)
    assert cli.name == sweep.name and cli.n == sweep.n
    np.testing.assert_array_equal(cli.tau_max, sweep.tau_max)
    np.testing.assert_array_equal(cli.qlim, sweep.qlim)
    # the same dynamics: gravity torque at a pose inside the limits
    q = np.linspace(-0.3, 0.4, cli.n)
    np.testing.assert_array_equal(trajdyn.gravload(cli, q), trajdyn.gravload(sweep, q))


def test_puma_is_the_puma560_with_its_drives_torque_limits():
    puma, bare = _common.load_robot("PUMA"), models.puma560()
    np.testing.assert_array_equal(puma.tau_max, TOOLBOX_PUMA_TAU)
    assert not np.any(np.isfinite(bare.tau_max))
    assert [x.m for x in puma.links] == [x.m for x in bare.links]
    # its planning defaults are the Puma 560's (the same torque values)
    assert _common.robot_key(puma, "puma") == "puma560"
    lim, _ = _common.default_limits(puma, _common.robot_key(puma, "puma"))
    assert lim["torque"] == TOOLBOX_PUMA_TAU
    assert _common.robot_key(None, "arm7") == "panda"


def test_unknown_robot_is_a_value_error_naming_the_choices():
    with pytest.raises(ValueError, match=r"robot: unknown model 'nosuch'; expected one of"):
        robot_specs.robot_from_spec("nosuch")
    with pytest.raises(ValueError, match="robot: unknown keys"):
        robot_specs.robot_from_spec({"model": "ur5", "colour": "red"})


def test_locked_joint_on_a_built_in_robot_the_same_both_ways():
    cli = _common.load_robot("planar3r", fixed={"joint3": 0.5})
    sweep = _sweep_robot({"model": "planar3r", "fixed_joints": {"joint3": 0.5}})
    full = models.planar3r()
    assert cli.n == sweep.n == 2
    # the oracle: the full arm's torques with joint 3 held still at 0.5
    q, qd, qdd = np.array([0.3, -0.7]), np.array([0.2, -0.1]), np.array([1.0, 0.5])
    want = trajdyn.rne(full, np.r_[q, 0.5], np.r_[qd, 0.0], np.r_[qdd, 0.0])[:2]
    np.testing.assert_allclose(trajdyn.rne(cli, q, qd, qdd), want, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(trajdyn.rne(sweep, q, qd, qdd), want, rtol=1e-12, atol=1e-12)


def test_limit_kinds_read_the_same_from_a_file_and_a_case(tmp_path):
    doc = {"velocity": [1.0, 2.0], "torque": 5, "units": "SI", "jerk": None}
    path = tmp_path / "lim.json"
    path.write_text(json.dumps(doc))
    from_file = _common.read_limits_file(str(path), 2)
    assert from_file == {"velocity": [1.0, 2.0], "torque": [5.0, 5.0], "jerk": None}
    lim = limits_from_spec({k: v for k, v in doc.items() if k != "units"}, models.planar2r())
    for kind in ("velocity", "torque"):
        lo, hi = lim.bounds(kind, 2)
        np.testing.assert_array_equal(hi, from_file[kind])
        np.testing.assert_array_equal(lo, -np.asarray(from_file[kind]))
    assert lim.jerk is None


def test_limit_spec_errors_name_where_and_what(tmp_path):
    with pytest.raises(ValueError, match=r"limits.torque: limits must be positive"):
        parse_limits({"torque": [1.0, -2.0]}, 2)
    with pytest.raises(ValueError, match=r"limits: unknown limits \['speed'\]"):
        parse_limits({"speed": 1.0}, 2)
    with pytest.raises(ValueError, match=r"limits.velocity: expected lower < 0 < upper"):
        parse_limits({"velocity": {"lower": [1.0, -1.0], "upper": [2.0, 2.0]}}, 2)
    # asymmetric bounds: a case takes them, a --limits file (symmetric) does not
    pair = parse_limits({"velocity": [[-1.0, -2.0], [3.0, 4.0]]}, 2)["velocity"]
    np.testing.assert_array_equal(pair[0], [-1.0, -2.0])
    np.testing.assert_array_equal(pair[1], [3.0, 4.0])
    path = tmp_path / "lim.json"
    path.write_text(json.dumps({"velocity": [[-1.0, -2.0], [3.0, 4.0]]}))
    with pytest.raises(_common.UserError, match="expected a positive number or 2 numbers"):
        _common.read_limits_file(str(path), 2)


def test_the_sweeps_and_the_cli_tune_with_the_same_default_controller():
    assert cases.DEFAULT_CONTROLLER.replace("_", "-") == "joint-qp"
    from trajdyn.cli import build_parser

    args = build_parser().parse_args(["tune"])
    assert args.controller == cases.DEFAULT_CONTROLLER.replace("_", "-")
    assert cli_tune.CONTROLLERS[0] == "joint-qp"
