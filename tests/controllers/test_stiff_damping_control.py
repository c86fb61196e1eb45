"""Controllers on a joint whose damping dominates its inertia (B dt / M = 14, as on
the xArm7's wrist at 1 ms).

The independent reference is the exact zero-order-hold discretisation of the
linear one-joint loop: plant ``J q'' + B q' = tau`` with ``tau`` held over each
period, so ``x_{k+1} = Phi x_k + Gamma tau_k / J`` with ``Phi = expm(A dt)``,
``Gamma = int_0^dt expm(A s) ds [0, 1]^T``, ``A = [[0, 1], [0, -B/J]]`` (scipy's
``expm`` of the augmented matrix; the controllers and the plant use neither).
The plant in the simulations is RK4 with many sub-steps, which converges to it.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import PPoly
from scipy.linalg import expm

from controllers import ComputedTorque, JointQP, PDGravity, simulate
from planners.trajectory import Trajectory
from trajdyn.robot import Link, Robot

DT = 1e-3
J, B = 1.4e-4, 2.0  # the xArm7's wrist: B dt / J = 14.3
KP, KD = 400.0, 40.0
SUB = 64  # plant RK4 sub-steps: h B / J = 0.22, so the plant is the exact flow to ~1e-7


def one_joint(b: float = B, qd_max: float | None = None) -> Robot:
    """A point mass J on a 1 m link about the vertical axis (no gravity torque), damping b."""
    link = Link(a=1.0, m=J, B=b, name="j1", qd_max=qd_max)
    return Robot(links=(link,), name="stiff1", gravity=(0.0, 0.0, -9.81))


def still(T: float) -> Trajectory:
    c = np.zeros((1, 1, 1))
    return Trajectory(PPoly(c, np.array([0.0, T])), ("j1",))


def zoh(b: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi (2, 2), Gamma (2,)) of ``J q'' + b q' = J u``, u held over DT."""
    A = np.array([[0.0, 1.0], [0.0, -b / J]])
    aug = np.zeros((3, 3))
    aug[:2, :2], aug[1, 2] = A, 1.0
    E = expm(aug * DT)
    return E[:2, :2], E[:2, 2]


def closed_loop(b_plant: float, b_model: float, measured: bool) -> np.ndarray:
    """The error recursion's matrix (reference at rest at 0, so e = -q): the law
    ``u = -Kp q - Kd qd (+ (b_model / J) qd with measured-velocity compensation)``."""
    Phi, Gam = zoh(b_plant)
    K = np.array([-KP, -KD + (b_model / J if measured else 0.0)])
    return Phi + np.outer(Gam, K)


def recursion(Acl: np.ndarray, x0: np.ndarray, steps: int) -> np.ndarray:
    out = [x0]
    for _ in range(steps):
        out.append(Acl @ out[-1])
    return np.array(out)


def law(kind: str, model: Robot, friction: str):
    if kind == "computed_torque":
        return ComputedTorque(model, KP, KD, friction=friction)
    if kind == "joint_qp":
        return JointQP(model, KP, KD, DT, friction=friction, tau_max=np.inf)
    return PDGravity(model, J * KP, J * KD, friction=friction)


def rho(A: np.ndarray) -> float:
    return float(np.abs(np.linalg.eigvals(A)).max())


def test_the_closed_forms_say_reference_is_stable_and_measured_is_not_robust():
    # exact model, measured-velocity compensation: stable, but the held B qd_k leaves
    # ~1/14 of the loop's authority (slowest mode 1.4 /s, a lightly damped pair, where
    # the design has a double pole at 20 /s); with the model's B 5 % above the plant's
    # it is an unstable loop (B_m - B > J Kd, and 1.05 per period)
    exact_measured = np.linalg.eigvals(closed_loop(B, B, measured=True))
    assert 0.998 < rho(closed_loop(B, B, measured=True)) < 0.9987
    assert np.all(np.abs(exact_measured.imag) > 5e-3)
    assert rho(closed_loop(B, 1.05 * B, measured=True)) > 1.04
    # reference feedforward: no measurement fed back, so the model's B does not enter the
    # loop at all (the same matrix with 5 % error), and it is stable: the plant's B adds to
    # the error's damping, M e'' + (M Kd + B) e' + M Kp e = 0, whose slow pole is
    # J Kp / (J Kd + B) = 0.028 /s (e^{-0.028 dt} per period, to 1e-6)
    r = rho(closed_loop(B, B, measured=False))
    assert r == rho(closed_loop(B, 1.05 * B, measured=False))
    slow = (-(J * KD + B) + np.sqrt((J * KD + B) ** 2 - 4 * J * J * KP)) / (2 * J)
    assert r == pytest.approx(np.exp(slow * DT), abs=1e-6)
    assert r < 1.0


CASES = [
    (kind, friction, b)
    for kind in ("computed_torque", "joint_qp", "pd_gravity")
    for friction in ("reference", "measured")
    for b in (B, 1.05 * B)
    if not (kind == "pd_gravity" and friction == "measured")  # PD has no measured mode here
]


@pytest.mark.parametrize(("kind", "friction", "b_model"), CASES)
def test_simulated_loop_is_the_exact_zoh_recursion(kind, friction, b_model):
    plant, model = one_joint(B), one_joint(b_model)
    steps = 300
    res = simulate(
        plant, law(kind, model, friction), still(steps * DT), DT, q0=[0.1], qd0=[0.0],
        substeps=SUB, saturate=False,
    )  # fmt: skip
    Acl = closed_loop(B, b_model, measured=friction == "measured")
    ref = recursion(Acl, np.array([0.1, 0.0]), steps)
    k = min(len(res.t), steps + 1)
    scale = max(np.abs(ref[:k, 0]).max(), 1e-3)
    tol = 2e-3 if kind == "joint_qp" else 1e-5  # OSQP meets qdd to its tolerance only
    np.testing.assert_allclose(res.q[:k, 0], ref[:k, 0], rtol=0, atol=tol * scale)
    if friction == "measured" and b_model > B:
        assert abs(ref[-1, 0]) > 0.1  # unstable: it grew
    if friction == "reference":
        assert np.abs(res.q[:k, 0]).max() <= 0.1 + 1e-9  # never grows, model error or not


def test_velocity_limit_holds_with_the_reference_feedforward():
    # a reference at 2 rad/s, the QP's limit 1 rad/s: the feedforward B qd_ref moves the
    # QP's target, not its rows, so the rows bound the model's prediction of the motion
    # and the stiff joint stays at its limit (with B qd_ref in h, the row would let
    # M^-1 B (qd_ref - qd) = 1.4e4 rad/s^2 through)
    c = np.zeros((2, 1, 1))
    c[0, 0, 0] = 2.0
    ramp = Trajectory(PPoly(c, np.array([0.0, 0.5])), ("j1",))
    plant = one_joint(B, qd_max=1.0)
    res = simulate(plant, JointQP(plant, KP, KD, DT), ramp, DT, q0=[0.0], qd0=[0.0], substeps=SUB)
    assert res.stats["fallbacks"] == 0 and not res.stats["diverged"]
    assert np.abs(res.qd[:, 0]).max() <= 1.0 * (1 + 1e-3) + 1e-6
    assert res.qd[-1, 0] > 0.99  # it did run at the limit


# ---------------------------------------------------------------- gains for a damped joint


def test_discrete_with_damping_is_the_exact_zoh_loop():
    from controllers import tune

    a = B / J
    for kp, kd in [(KP, KD), (KP + 20 * a, KD)]:
        d = tune.discrete(kp, kd, DT, damping=a)
        Phi, Gam = zoh(B)
        ref = rho(Phi + np.outer(Gam, [-kp, -kd]))
        assert d["spectral_radius"][0] == pytest.approx(ref, abs=1e-9)
    # the undamped check calls the same gains stable at the designed rate (rho 0.98)
    # while the damped loop they give decays at 0.028 /s: the check needs the damping
    assert tune.discrete(KP, KD, DT)["spectral_radius"][0] < 0.99
    assert tune.discrete(KP, KD, DT, damping=a)["spectral_radius"][0] > 0.9999


def test_damping_aware_gains_keep_the_slow_pole_at_wn():
    from controllers import tune

    a = B / J
    g = tune.gains(2, wn=20.0, zeta=1.0, damping=[0.0, a], dt=DT)
    # a = 0: the double integrator's gains, wn^2 and 2 zeta wn
    assert g.Kp[0] == pytest.approx(400.0) and g.Kd[0] == pytest.approx(40.0)
    roots = np.sort(np.roots([1.0, g.Kd[1] + a, g.Kp[1]]).real)
    np.testing.assert_allclose(roots, [-(20.0 + a), -20.0], rtol=1e-9)
    assert g.report[1]["discrete"]["stable"][0]
    # sampled at 1 ms the damped loop's slow mode is e^{-20 dt} per period, to 2 %
    Phi, Gam = zoh(B)
    slow = np.sort(np.abs(np.linalg.eigvals(Phi + np.outer(Gam, [-g.Kp[1], -g.Kd[1]]))))[-1]
    assert -np.log(slow) / DT == pytest.approx(20.0, rel=2e-2)
    # PID: the third pole multiplies the damped quadratic
    gi = tune.gains(1, wn=20.0, zeta=1.0, damping=a, integral=True, integral_pole=10.0)
    poly = np.polymul([1.0, 10.0], [1.0, 40.0 + a, 20.0 * (20.0 + a)])
    np.testing.assert_allclose([gi.Kd[0] + a, gi.Kp[0], gi.Ki[0]], poly[1:], rtol=1e-9)


def test_damping_aware_loop_decays_at_wn_in_closed_loop():
    from controllers import tune

    a = B / J
    g = tune.gains(1, wn=20.0, zeta=1.0, damping=a)
    plant = one_joint(B)
    res = simulate(
        plant, ComputedTorque(plant, g.Kp, g.Kd), still(0.3), DT, q0=[0.1], qd0=[0.0],
        substeps=SUB,
    )  # fmt: skip
    Phi, Gam = zoh(B)
    ref = recursion(Phi + np.outer(Gam, [-g.Kp[0], -g.Kd[0]]), np.array([0.1, 0.0]), 300)
    np.testing.assert_allclose(res.q[:, 0], ref[: len(res.t), 0], rtol=0, atol=1e-6)
    assert abs(res.q[-1, 0]) < 0.1 * np.exp(-20.0 * 0.3) * 1.5  # at wn, not 0.028 /s


def test_qp_velocity_row_predicts_the_damped_joint():
    # the reference asks for 2 rad/s, the limit is 1: the stiff joint reaches the limit
    # (Euler's row qd + dt qdd would hold the torque 14x below what reaches it) and stays
    c = np.zeros((2, 1, 1))
    c[0, 0, 0] = 2.0
    ramp = Trajectory(PPoly(c, np.array([0.0, 0.2])), ("j1",))
    plant = one_joint(B, qd_max=1.0)
    res = simulate(
        plant, JointQP(plant, KP, KD, DT), ramp, DT, q0=[0.0], qd0=[0.0], substeps=SUB
    )
    assert res.qd[:, 0].max() <= 1.0 * (1 + 1e-3) + 1e-6
    assert res.qd[20, 0] > 0.999  # at the limit within 20 periods


def test_qp_velocity_row_reaches_the_limit_on_a_plant_damped_more_than_the_model():
    # plant B = 3, model B = 2: the model's torque for the limit moves the plant at 2/3 of
    # it; the row's prediction, corrected by the last period's prediction error
    # (JointQP.velocity_bias), brings the plant to the limit and keeps it there
    c = np.zeros((2, 1, 1))
    c[0, 0, 0] = 2.0
    ramp = Trajectory(PPoly(c, np.array([0.0, 0.3])), ("j1",))
    plant, model = one_joint(1.5 * B, qd_max=1.0), one_joint(B, qd_max=1.0)
    qp = JointQP(model, KP, KD, DT)
    assert qp.observe
    res = simulate(plant, qp, ramp, DT, q0=[0.0], qd0=[0.0], substeps=SUB)
    assert res.qd[:, 0].max() <= 1.0 * (1 + 1e-3) + 1e-6
    assert res.qd[-50:, 0].min() > 0.999
    # at the limit the plant needs tau = 3 N m, under which the model goes from 1 rad/s
    # towards 1.5: the bias is the model's step, -(0.5)(1 - e^{-B dt / J}), to 1 %
    assert qp.velocity_bias[0] == pytest.approx(-0.5 * (1 - np.exp(-B * DT / J)), rel=1e-2)
