"""Forward dynamics with dry friction, and the cost of a plant step.

``fdyn``: the default Puma 560 released from rest for 0.5 s,
event-driven stick-slip (``trajdyn.stickslip``) against two peers run here:

- DOP853 on ``accel`` with the toolbox's
  sign(qd) Coulomb law (no sticking), given the same evaluation budget: it
  crawls at qd = 0 (how far it got is reported);
- a fixed-step Moreau time-stepping scheme (the test suite's reference) at
  ``h`` = 0.25 ms.

``plant``: microseconds per 1 ms control period of ``RobotPlant`` (Puma with
friction: stick-slip RK4; without: one CasADi RK4 call), of the stiff-damping
arm of ``tests/data`` (sub-steps from its stiffest mode), and of
``MujocoPlant`` on that arm when MuJoCo is installed.

    python -m benchmarks.plant [--quick] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

import trajdyn
from controllers.plants import RobotPlant
from trajdyn import models

STIFF_URDF = Path(__file__).resolve().parent.parent / "tests" / "data" / "stiff_damping_arm.urdf"


def _sign_model(robot, T: float, budget: int) -> dict:
    """DOP853 on accel with sign(qd) Coulomb friction, the toolbox's law, which never sticks."""
    n, count = robot.n, 0
    reached = [0.0]

    class Stop(Exception):
        pass

    def rhs(t, x):
        nonlocal count
        count += 1
        reached[0] = t
        if count > budget:
            raise Stop
        return np.concatenate([x[n:], trajdyn.accel(robot, x[:n], x[n:], np.zeros(n))])

    t0 = time.perf_counter()
    try:
        sol = solve_ivp(rhs, (0, T), np.zeros(2 * n), method="DOP853", rtol=1e-9, atol=1e-11)
        q2 = float(sol.y[1, -1])
    except Stop:
        q2 = None
    return {"s": time.perf_counter() - t0, "evaluations": count, "t_reached": reached[0], "q2": q2}


def _moreau(robot, T: float, h: float) -> tuple[np.ndarray | None, float]:
    """The test suite's reference scheme (``tests/trajdyn/test_stickslip.py``), run from
    the repository (with its helpers in ``tests/``)."""
    tests = STIFF_URDF.parent.parent
    for folder in (tests, tests / "trajdyn"):
        if str(folder) not in sys.path:
            sys.path.insert(0, str(folder))
    try:
        from test_stickslip import moreau
    except ImportError:
        return None, float("nan")
    n = robot.n
    t0 = time.perf_counter()
    q, _ = moreau(robot, T, np.zeros(n), np.zeros(n), np.zeros(n), h)
    return q, time.perf_counter() - t0


def fdyn_rows(quick: bool = False) -> dict:
    puma = models.puma560()
    T = 0.05 if quick else 0.5
    t0 = time.perf_counter()
    _, q, _ = trajdyn.fdyn(puma, T, np.zeros(6), np.zeros(6))
    first = time.perf_counter() - t0
    times = []
    for _ in range(1 if quick else 5):
        t0 = time.perf_counter()
        trajdyn.fdyn(puma, T, np.zeros(6), np.zeros(6))
        times.append(time.perf_counter() - t0)
    ours = float(np.median(times))
    sign = _sign_model(puma, T, 2000 if quick else 100_000)
    qm, moreau_s = _moreau(puma, T, 1e-3 if quick else 2.5e-4)
    return {
        "T": T,
        "stickslip_first_call_s": first,
        "stickslip_s": ours,
        "q_end": q[-1].tolist(),
        "sign_model": sign,
        "sign_model_over_stickslip": sign["s"] / ours,
        "moreau_h": 1e-3 if quick else 2.5e-4,
        "moreau_s": moreau_s,
        "moreau_q2": None if qm is None else float(qm[1]),
        "moreau_over_stickslip": moreau_s / ours,
    }


def _per_period(plant: Any, q: np.ndarray, tau: np.ndarray, periods: int) -> float:
    qd = np.zeros_like(q)
    plant.reset()
    plant.step(q, qd, tau, 1e-3)
    t0 = time.perf_counter()
    for _ in range(periods):
        q, qd = plant.step(q, qd, tau, 1e-3)
    return (time.perf_counter() - t0) / periods * 1e6


def plant_rows(quick: bool = False) -> dict:
    periods = 50 if quick else 2000
    puma = models.puma560()
    q = np.array([0.3, -0.4, 0.5, 0.2, -0.3, 0.1])
    tau = trajdyn.gravload(puma, q) + np.array([40.0, 30.0, 10.0, 2.0, 2.0, 1.0])
    rows = {
        "puma_stickslip_us": _per_period(RobotPlant(puma), q, tau, periods),
        "puma_frictionless_us": _per_period(RobotPlant(puma.without_friction()), q, tau, periods),
    }
    stiff = trajdyn.Robot.from_urdf(str(STIFF_URDF))
    qs, taus = np.zeros(3), np.array([1.0, 3.0, 0.2])
    plant = RobotPlant(stiff)
    rows["stiff_arm_us"] = _per_period(plant, qs, taus, periods)
    rows["stiff_arm_substeps"] = plant.last_substeps
    try:
        from controllers.plants import MujocoPlant

        rows["stiff_arm_mujoco_us"] = _per_period(
            MujocoPlant.from_urdf(str(STIFF_URDF)), qs, taus, periods
        )
    except ImportError:
        rows["stiff_arm_mujoco_us"] = None
    rows["stickslip_over_frictionless"] = rows["puma_stickslip_us"] / rows["puma_frictionless_us"]
    return rows


def run(quick: bool = False) -> dict:
    return {
        "benchmark": "plant",
        "python": platform.python_version(),
        "fdyn": fdyn_rows(quick),
        "plant": plant_rows(quick),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.plant", description=__doc__)
    ap.add_argument("--quick", action="store_true", help="tiny sizes (for the tests)")
    ap.add_argument("--out", default=None, help="write the results as JSON here")
    args = ap.parse_args(argv)
    res = run(args.quick)
    f, p = res["fdyn"], res["plant"]
    s = f["sign_model"]
    print(f"fdyn Puma 560 from rest, {f['T']:g} s, dry friction:")
    print(f"  stick-slip (event-driven)  {f['stickslip_s'] * 1e3:9.1f} ms  "
          f"(first call {f['stickslip_first_call_s'] * 1e3:.0f} ms), q2 = {f['q_end'][1]:.6f}")
    got = "finished" if s["q2"] is not None else f"stopped at t = {s['t_reached']:.3g} s"
    print(f"  sign(qd), no sticking      {s['s'] * 1e3:9.1f} ms  {s['evaluations']} evaluations, "
          f"{got}; x{f['sign_model_over_stickslip']:.0f}")
    if f["moreau_q2"] is not None:
        print(f"  Moreau h = {f['moreau_h'] * 1e3:g} ms       {f['moreau_s'] * 1e3:9.1f} ms  "
              f"q2 = {f['moreau_q2']:.6f}; x{f['moreau_over_stickslip']:.0f}")
    print("plant step per 1 ms period:")
    print(f"  Puma stick-slip            {p['puma_stickslip_us']:9.1f} us")
    print(f"  Puma frictionless          {p['puma_frictionless_us']:9.1f} us  "
          f"(stick-slip / frictionless x{p['stickslip_over_frictionless']:.2f})")
    print(f"  stiff arm ({p['stiff_arm_substeps']} sub-steps)     {p['stiff_arm_us']:9.1f} us")
    if p["stiff_arm_mujoco_us"] is not None:
        print(f"  stiff arm on MuJoCo        {p['stiff_arm_mujoco_us']:9.1f} us")
    if args.out:
        Path(args.out).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
