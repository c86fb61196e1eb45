"""Batched inverse dynamics: ``trajdyn.rne`` against Pinocchio, measured in the same run.

Run as ``python -m benchmarks.rne [--quick] [--out FILE]``. For each robot
(Puma 560 without friction, UR5, Panda) and batch size N it reports the
per-state time of

- ``trajdyn.rne`` on the whole (N, n) batch,
- Pinocchio's C++ batch ``pin.rneaInParallel(1, pool, q, v, a, tau)`` (one thread),
- a Python loop over ``pin.rnea`` (at most 2000 states timed; per-state cost),

the ratio trajdyn / Pinocchio C++, and the max abs torque difference. It also
reports single-state latency (N = 1) for ``rne`` and for ``inertia`` + ``rne``
(the path of a 1 kHz computed-torque loop) beside ``pin.rnea`` and
``pin.crba`` + ``pin.rnea`` called from Python.

Where the time goes (profiled; see ``trajdyn._kernel``):

- The RNE is traced once per robot to CasADi SX, which folds the structural
  zeros (DH twists of +-pi/2, joints about z, massless links) and shares
  common subexpressions: 559 scalar instructions for the frictionless Puma 560,
  594 for the UR5, 929 for the Panda (full inertia tensors and COMs).
- Each computed value becomes one NumPy ufunc call over a chunk of states,
  ``out=`` a preallocated work row, ``out`` positional and the ufuncs and
  constants (as 0-d arrays) bound as locals: ~0.7 us of Python per call on
  this machine, 1.07 us with a Python-float operand. So at N = 4096 about a
  third of the time is call overhead; at 1e5 it is the memory traffic.
- Rows: CasADi's own allocation keeps 141 rows alive for the Panda (9 MB per
  8192-state chunk, streamed from L3). The values are re-scheduled so the
  forward pass's quantities are consumed early, rows are reused last-freed-
  first and written in place over an operand that dies: 82 rows (Puma 57).
  That took the Panda from 1.04 to 0.78 us/state (N = 65536). Chunks of 8192
  stay the best (interleaved at N = 65536, us/state for 2048 / 4096 / 8192 /
  16384 / 32768: Puma 0.61 / 0.56 / 0.58 / 0.56 / 0.66, Panda 0.90 / 0.78 /
  0.75 / 0.78 / 0.79 before the trigonometry change below).
- Trigonometry: NumPy's float64 ``sin`` and ``cos`` are scalar libm loops
  (205 us for both over 8192 values here) while ``tan`` is vectorised (24
  us); each joint's pair comes from t = tan(q / 2) instead (sin = 2t / (1 +
  t^2), cos = (1 - t^2) / (1 + t^2)), 55 us with the extra ufuncs, within a
  few ulp. That alone took the Puma from 0.64 to 0.41 us/state.
- Reading the (N, n) inputs through strided column views is cheaper than
  transposing them first (0.84 -> 0.76 us/state, Panda, N = 1e5).
- Below ``trajdyn._kernel.SMALL`` states the same expressions run in CasADi's
  virtual machine through its zero-copy buffer interface (about 1.6 us per
  state on an idle machine for the Puma, 3.8 for the Panda); the single-state
  latency is bounded by that plus the argument checks and copies on the
  Python side, a few microseconds.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import trajdyn as td
from trajdyn.models import panda, puma560, ur5

SIZES = (1, 10, 100, 1_000, 10_000, 100_000)
QUICK_SIZES = (1, 10, 100, 1_000)


def robots() -> dict[str, td.Robot]:
    return {"puma560": puma560().without_friction(), "ur5": ur5(), "panda": panda()}


def _per_call(*fs: Callable[[], Any], budget: float, repeats: int = 5) -> list[float]:
    """Best-of-``repeats`` seconds per call of each function, the repeats interleaved.

    Each repeat times every function in turn for about ``budget`` seconds, so a
    change in the machine's load (it is shared) hits all of them alike.
    """
    loops = []
    for f in fs:
        f()
        t0 = time.perf_counter()
        f()
        loops.append(max(1, int(budget / max(time.perf_counter() - t0, 1e-7))))
    best = [float("inf")] * len(fs)
    for _ in range(repeats):
        for k, (f, m) in enumerate(zip(fs, loops, strict=True)):
            t0 = time.perf_counter()
            for _ in range(m):
                f()
            best[k] = min(best[k], (time.perf_counter() - t0) / m)
    return best


def _batch_row(
    robot: td.Robot, model: Any, N: int, budget: float, rng: np.random.Generator
) -> dict:
    import pinocchio as pin

    n = robot.n
    q, qd, qdd = (rng.uniform(-np.pi, np.pi, (N, n)) for _ in range(3))
    qF, vF, aF = (np.asfortranarray(x.T) for x in (q, qd, qdd))  # Pinocchio's (n, N) layout
    tauF = np.asfortranarray(np.zeros((n, N)))
    pool = pin.ModelPool(model)
    data = model.createData()

    m = min(N, 2000)

    def loop() -> None:
        for k in range(m):
            pin.rnea(model, data, qF[:, k], vF[:, k], aF[:, k])

    t_ours, t_pin, t_loop = _per_call(
        lambda: td.rne(robot, q, qd, qdd),
        lambda: pin.rneaInParallel(1, pool, qF, vF, aF, tauF),
        loop,
        budget=budget,
    )
    t_ours, t_pin, t_loop = t_ours / N, t_pin / N, t_loop / m
    tau = td.rne(robot, q, qd, qdd)
    pin.rneaInParallel(1, pool, qF, vF, aF, tauF)
    return {
        "N": N,
        "trajdyn_us": t_ours * 1e6,
        "pin_cpp_us": t_pin * 1e6,
        "pin_loop_us": t_loop * 1e6,
        "ratio_vs_pin_cpp": t_ours / t_pin,
        "max_abs_diff": float(np.max(np.abs(tau - tauF.T))),
    }


def _latency(robot: td.Robot, model: Any, budget: float) -> dict:
    import pinocchio as pin

    data = model.createData()
    rng = np.random.default_rng(1)
    q, qd, qdd = rng.uniform(-1, 1, (3, robot.n))
    rne, both, p_rne, p_both = _per_call(
        lambda: td.rne(robot, q, qd, qdd),
        lambda: (td.inertia(robot, q), td.rne(robot, q, qd, qdd)),
        lambda: pin.rnea(model, data, q, qd, qdd),
        lambda: (pin.crba(model, data, q), pin.rnea(model, data, q, qd, qdd)),
        budget=budget,
    )
    return {
        "rne_us": rne * 1e6,
        "inertia_rne_us": both * 1e6,
        "pin_rnea_us": p_rne * 1e6,
        "pin_crba_rnea_us": p_both * 1e6,
    }


def run(
    quick: bool = False,
    sizes: tuple[int, ...] | None = None,
    progress: Callable[[str], None] | None = None,
    budget: float | None = None,
) -> dict:
    """Measure every robot and batch size; returns a JSON-serialisable dict.

    ``quick``: sizes up to 1000 and short timing budgets (a few seconds in all).
    ``budget``: seconds per timing repeat (default 0.2, quick 0.02).
    ``progress``: called with a label before each measurement.
    """
    sizes = sizes or (QUICK_SIZES if quick else SIZES)
    budget = budget if budget is not None else (0.02 if quick else 0.2)
    rng = np.random.default_rng(0)
    out: dict = {"benchmark": "rne", "quick": quick, "robots": {}}
    for name, robot in robots().items():
        model = robot.to_pinocchio()
        rows = []
        for N in sizes:
            if progress:
                progress(f"rne {name} N={N}")
            rows.append(_batch_row(robot, model, N, budget, rng))
        if progress:
            progress(f"rne {name} latency")
        out["robots"][name] = {
            "n": robot.n,
            "batch": rows,
            "latency": _latency(robot, model, budget),
        }
    return out


def table(result: dict) -> str:
    """The result as Markdown tables."""
    lines = [
        "| robot | N | trajdyn us/state | Pinocchio C++ us/state | pin.rnea loop us/state "
        "| trajdyn / Pinocchio C++ | max abs diff (N m) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, r in result["robots"].items():
        for row in r["batch"]:
            lines.append(
                f"| {name} | {row['N']} | {row['trajdyn_us']:.3f} | {row['pin_cpp_us']:.3f} "
                f"| {row['pin_loop_us']:.3f} | {row['ratio_vs_pin_cpp']:.2f} "
                f"| {row['max_abs_diff']:.1e} |"
            )
    lines += [
        "",
        "| robot | rne us | inertia + rne us | pin.rnea us | pin.crba + pin.rnea us |",
        "|---|---:|---:|---:|---:|",
    ]
    for name, r in result["robots"].items():
        lat = r["latency"]
        lines.append(
            f"| {name} | {lat['rne_us']:.2f} | {lat['inertia_rne_us']:.2f} "
            f"| {lat['pin_rnea_us']:.2f} | {lat['pin_crba_rnea_us']:.2f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.rne", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--quick", action="store_true", help="sizes up to 1000, short budgets")
    parser.add_argument("--out", default="rne.json", help="JSON output file (default rne.json)")
    parser.add_argument("--sizes", type=int, nargs="+", help="batch sizes (default: the table's)")
    parser.add_argument("--budget", type=float, help="seconds per timing repeat")
    args = parser.parse_args(argv)
    result = run(
        quick=args.quick,
        sizes=tuple(args.sizes) if args.sizes else None,
        budget=args.budget,
        progress=lambda s: print(s, file=sys.stderr, flush=True),
    )
    print(table(result))
    with open(args.out, "w") as f:
        json.dump(result, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
