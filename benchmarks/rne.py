"""Inverse dynamics and the single-state calls: trajdyn against Pinocchio, in the same run.

Run as ``python -m benchmarks.rne [--quick] [--out FILE]``. Robots: the Puma
560 without friction, the UR5, the Panda and ``humanoid_arm()``, a 7-joint
humanoid arm in URDF form (joint origins with rpy, axes along x, y and z,
full inertia tensors, centres of mass off every axis). For each robot and
batch size N it reports the per-state time of

- ``trajdyn.rne`` on the whole (N, n) batch, as a user calls it (the compiled
  module of ``trajdyn.native`` when it could be built, as here by default);
- the same call on the ordinary path (NumPy kernel / CasADi VM: what runs with
  ``TRAJDYN_NO_COMPILE=1`` or no C compiler), timed inside
  ``trajdyn.native.suspended()``;
- Pinocchio's C++ batch ``pin.rneaInParallel(1, pool, q, v, a, tau)`` (one
  thread) and a Python loop over ``pin.rnea`` (at most 2000 states timed);

the ratios to Pinocchio's C++ batch and the max abs torque difference (both
paths). Then one state, called from Python, for each of ``rne``, ``inertia``,
``gravload``, ``coriolis``, ``accel``, ``fkine`` and ``jacobian`` beside the
matching Pinocchio call (``PEERS``): compiled, ordinary path, Pinocchio.

Where the time goes, per call size (measured on the shared 2-core Xeon; us
are per state, the machine's load moves them by up to 2x):

- One state, compiled (0.3-0.7 us for rne, 1.9-2.2 us for the 7-joint
  Coriolis matrix): ~0.1 us of Python (the call, ``native.FAST.get(id(robot))``,
  the method lookup); the extension's argument checks (exact ndarray,
  float64, aligned, C-contiguous, shape, every value finite: a branch-free
  ``sum(x * 0) == 0``), tens of ns (a call declined at its first argument
  returns in 36 ns); under 0.1 us to allocate the result; the
  rest is CasADi's straight-line C: ~0.1 us for the Puma's 559-instruction
  RNE, ~1.5 us for the Panda's 6152-instruction Christoffel-symbol Coriolis
  matrix (Pinocchio's ``computeCoriolisMatrix`` is ~2 us: the one call near
  1x). Pinocchio pays about the same Python and conversion costs (Boost.Python)
  on top of its C++, which is why one call of ours can be below one of its.
- One state, ordinary path (5-35 us): ``_checks.states`` (~1.5 us for three
  arrays), copies into and out of CasADi's buffers (~2 us), the VM
  (1.6 us for the Puma RNE, 3.8 for the Panda's, 20+ for Coriolis).
- 2 to ``trajdyn._kernel.SMALL - 1`` (191) states, compiled: a C loop over the
  states of CasADi's code, 0.12-0.3 us per state; ordinary: the VM's map,
  1.2-4 us per state.
- From ``SMALL`` states on, compiled: ``numpy.tan`` of the batch's half angles
  (vectorised, ~8 ns a state for 6-7 joints), then C of the NumPy kernel's own
  values per state, 0.08-0.36 us per state (0.10-0.17x Pinocchio's C++ batch
  at N = 1e4). The C gives the NumPy kernel's bits exactly (every value is a
  correctly rounded IEEE operation; the tan is NumPy's own), so whether a
  module is loaded never changes a result.
- From ``SMALL`` states on, ordinary path: the NumPy kernel below (0.25-0.35x
  Pinocchio at N = 1e4).

The NumPy kernel (profiled; see ``trajdyn._kernel``):

- The RNE is traced once per robot to CasADi SX, which folds the structural
  zeros (DH twists of +-pi/2, joints about z, massless links) and shares
  common subexpressions: 559 scalar instructions for the frictionless Puma 560,
  594 for the UR5, 929 for the Panda, 1039 for the humanoid arm (full inertia
  tensors and COMs, URDF placements).
- Each computed value becomes one NumPy ufunc call over a chunk of states,
  ``out=`` a preallocated work row, ``out`` positional and the ufuncs and
  constants (as 0-d arrays) bound as locals: ~0.7 us of Python per call on
  this machine, 1.07 us with a Python-float operand. So at N = 4096 about a
  third of the time is call overhead; at 1e5 it is the memory traffic.
- Rows: CasADi's own allocation keeps 141 rows alive for the Panda (9 MB per
  8192-state chunk, streamed from L3). The values are re-scheduled so the
  forward pass's quantities are consumed early, rows are reused last-freed-
  first and written in place over an operand that dies: 82 rows (Puma 57).
  The Panda runs at 0.78 us/state (N = 65536) on them, 1.04 on CasADi's
  allocation. Chunks of 8192
  stay the best (interleaved at N = 65536, us/state for 2048 / 4096 / 8192 /
  16384 / 32768: Puma 0.61 / 0.56 / 0.58 / 0.56 / 0.66, Panda 0.90 / 0.78 /
  0.75 / 0.78 / 0.79, with NumPy's sin and cos); a batch is cut
  into equal chunks of at most 8192 (N = 1e4: 2 x 5000, not 8192 + 1808).
- Trigonometry: NumPy's float64 ``sin`` and ``cos`` are scalar libm loops
  (205 us for both over 8192 values here) while ``tan`` is vectorised (24
  us); each joint's pair comes from t = tan(q / 2) instead (sin = 2t / (1 +
  t^2), cos = (1 - t^2) / (1 + t^2)), 55 us with the extra ufuncs, within a
  few ulp: the Puma runs at 0.41 us/state with it, 0.64 with sin and cos.
- Reading the (N, n) inputs through strided column views is cheaper than
  transposing them first (0.84 -> 0.76 us/state, Panda, N = 1e5).
- Weighed by operation count and not done: rotating each link's inertia to
  principal axes (Io w costs 15 operations full, 3 diagonal, but rotating w
  and wd into that frame and the moment back costs 45); turning the joint
  frames about their axes to zero a product of inertia (it fills the sparse
  DH placements that five vectors per joint cross). On the compiled batch the
  instruction count matters less: the 7-joint arms are at 0.11-0.17x.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import trajdyn as td
from trajdyn import native
from trajdyn.models import panda, puma560, ur5

SIZES = (1, 10, 100, 1_000, 10_000, 100_000)
QUICK_SIZES = (1, 10, 100, 1_000)
FUNCTIONS = ("rne", "inertia", "gravload", "coriolis", "accel", "fkine", "jacobian")
PEERS = {  # the Pinocchio call each single-state function is timed against
    "rne": "rnea",
    "inertia": "crba",
    "gravload": "computeGeneralizedGravity",
    "coriolis": "computeCoriolisMatrix",
    "accel": "aba",
    "fkine": "forwardKinematics + updateFramePlacement",
    "jacobian": "computeFrameJacobian",
}


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


# A 7-joint humanoid arm as a URDF gives it (joint origins with rpy, axes along
# x, y and z, full inertia tensors, centres of mass off every axis), in the
# proportions of a 1.6 m humanoid. Columns: origin xyz (m), origin rpy (rad),
# axis, mass (kg), centre of mass (m), principal moments (kg m^2) and the rpy
# of the principal axes in the link frame.
_ARM = (
    ((0, 0.157, 0.232), (0.26, 0, 0), (0, 1, 0), 2.71, (0.012, 0.068, -0.021),
     (0.0123, 0.0101, 0.0078), (0.3, -0.2, 0.5)),
    ((0, 0.062, 0), (0, 0, 0), (1, 0, 0), 1.81, (0.009, 0.004, -0.112),
     (0.0151, 0.0142, 0.0036), (-0.4, 0.1, 0.2)),
    ((0, 0, -0.2), (0, 0, 0), (0, 0, 1), 1.53, (-0.008, 0.017, -0.063),
     (0.0087, 0.0079, 0.0024), (0.2, 0.3, -0.6)),
    ((0.02, 0, -0.2), (0, -0.1, 0), (0, 1, 0), 1.12, (0.011, -0.006, -0.085),
     (0.0061, 0.0057, 0.0013), (0.1, -0.5, 0.3)),
    ((-0.02, 0, -0.13), (0, 0, 0), (0, 0, 1), 0.94, (0.003, 0.009, -0.047),
     (0.0031, 0.0028, 0.0009), (-0.3, 0.2, 0.4)),
    ((0, 0, -0.13), (0.05, 0, 0), (0, 1, 0), 0.52, (-0.004, 0.002, -0.021),
     (0.0009, 0.0008, 0.0004), (0.5, 0.1, -0.2)),
    ((0, 0, -0.05), (0, 0, 0), (1, 0, 0), 0.31, (0.006, -0.003, -0.034),
     (0.0006, 0.0005, 0.0002), (0.2, -0.3, 0.1)),
)  # fmt: skip


def humanoid_arm() -> td.Robot:
    """The 7-joint test arm of ``_ARM`` (URDF convention, full inertias)."""
    links = []
    for k, (xyz, rpy, axis, m, com, moments, axes) in enumerate(_ARM):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = _rpy(*rpy), xyz
        R = _rpy(*axes)
        I = R @ np.diag(moments) @ R.T
        links.append(
            td.Link(
                convention="urdf",
                origin=T,
                axis=axis,
                m=m,
                r=com,
                I=(I + I.T) / 2,
                name=f"arm_joint{k + 1}",
            )
        )
    return td.Robot(links=tuple(links), name="HumanoidArm")


def robots() -> dict[str, td.Robot]:
    return {
        "puma560": puma560().without_friction(),
        "ur5": ur5(),
        "panda": panda(),
        "humanoid_arm": humanoid_arm(),
    }


class _Ordinary:
    """A function to time on the ordinary (NumPy / CasADi VM) path: ``_per_call``
    sets the compiled modules aside (``trajdyn.native.suspended``) around its loop."""

    def __init__(self, f: Callable[[], Any]) -> None:
        self.f = f

    def __call__(self) -> Any:
        with native.suspended():
            return self.f()


def _per_call(*fs: Callable[[], Any], budget: float, repeats: int = 5) -> list[float]:
    """Best-of-``repeats`` seconds per call of each function, the repeats interleaved.

    Each repeat times every function in turn for about ``budget`` seconds, so a
    change in the machine's load (it is shared) hits all of them alike. An
    ``_Ordinary`` function runs its whole loop inside one ``suspended()``.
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
            ordinary = isinstance(f, _Ordinary)
            g = f.f if ordinary else f
            with native.suspended() if ordinary else contextlib.nullcontext():
                t0 = time.perf_counter()
                for _ in range(m):
                    g()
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

    ours = lambda: td.rne(robot, q, qd, qdd)  # noqa: E731
    t_ours, t_numpy, t_pin, t_loop = _per_call(
        ours,
        _Ordinary(ours),
        lambda: pin.rneaInParallel(1, pool, qF, vF, aF, tauF),
        loop,
        budget=budget,
    )
    t_ours, t_numpy, t_pin, t_loop = t_ours / N, t_numpy / N, t_pin / N, t_loop / m
    pin.rneaInParallel(1, pool, qF, vF, aF, tauF)
    diff = max(float(np.max(np.abs(f() - tauF.T))) for f in (ours, _Ordinary(ours)))
    return {
        "N": N,
        "trajdyn_us": t_ours * 1e6,
        "numpy_us": t_numpy * 1e6,
        "pin_cpp_us": t_pin * 1e6,
        "pin_loop_us": t_loop * 1e6,
        "ratio_vs_pin_cpp": t_ours / t_pin,
        "numpy_ratio_vs_pin_cpp": t_numpy / t_pin,
        "max_abs_diff": diff,
    }


def _single_calls(robot: td.Robot, model: Any) -> dict[str, tuple[Callable, Callable]]:
    """Each function on one state, ours and the matching Pinocchio call."""
    import pinocchio as pin

    data = model.createData()
    fid = model.getFrameId("tool")
    rng = np.random.default_rng(1)
    q, qd, x = rng.uniform(-1, 1, (3, robot.n))

    def p_fkine() -> Any:
        pin.forwardKinematics(model, data, q)
        return pin.updateFramePlacement(model, data, fid)

    return {
        "rne": (lambda: td.rne(robot, q, qd, x), lambda: pin.rnea(model, data, q, qd, x)),
        "inertia": (lambda: td.inertia(robot, q), lambda: pin.crba(model, data, q)),
        "gravload": (
            lambda: td.gravload(robot, q),
            lambda: pin.computeGeneralizedGravity(model, data, q),
        ),
        "coriolis": (
            lambda: td.coriolis(robot, q, qd),
            lambda: pin.computeCoriolisMatrix(model, data, q, qd),
        ),
        "accel": (lambda: td.accel(robot, q, qd, x), lambda: pin.aba(model, data, q, qd, x)),
        "fkine": (lambda: td.fkine(robot, q), p_fkine),
        "jacobian": (
            lambda: td.jacobian(robot, q),
            lambda: pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED),
        ),
    }


def _latency(robot: td.Robot, model: Any, budget: float) -> dict:
    """Single-state latency of every function: compiled, ordinary path, Pinocchio."""
    out: dict = {}
    for name, (ours, peer) in _single_calls(robot, model).items():
        t_ours, t_ordinary, t_pin = _per_call(ours, _Ordinary(ours), peer, budget=budget)
        out[name] = {
            "trajdyn_us": t_ours * 1e6,
            "ordinary_us": t_ordinary * 1e6,
            "pin_us": t_pin * 1e6,
            "ratio": t_ours / t_pin,
            "ordinary_ratio": t_ordinary / t_pin,
        }
    # the two calls of a computed-torque loop, at the top level of the results
    out["rne_us"] = out["rne"]["trajdyn_us"]
    out["pin_rnea_us"] = out["rne"]["pin_us"]
    out["inertia_rne_us"] = out["rne"]["trajdyn_us"] + out["inertia"]["trajdyn_us"]
    out["pin_crba_rnea_us"] = out["rne"]["pin_us"] + out["inertia"]["pin_us"]
    return out


def run(
    quick: bool = False,
    sizes: tuple[int, ...] | None = None,
    progress: Callable[[str], None] | None = None,
    budget: float | None = None,
) -> dict:
    """Measure every robot and batch size; returns a JSON-serialisable dict.

    ``quick``: sizes up to 1000 and short timing budgets (a few seconds in all).
    ``budget``: seconds per timing repeat (default 0.2, quick 0.02).
    ``progress``: called with a label before each measurement. Each robot's
    compiled module (``trajdyn.native``) is built first (from the cache after
    the first run); ``compiled`` says whether it could be, and ``trajdyn_us``
    is the ordinary path when not (``TRAJDYN_NO_COMPILE=1``, no compiler).
    """
    sizes = sizes or (QUICK_SIZES if quick else SIZES)
    budget = budget if budget is not None else (0.02 if quick else 0.2)
    rng = np.random.default_rng(0)
    out: dict = {"benchmark": "rne", "quick": quick, "robots": {}}
    for name, robot in robots().items():
        if progress:
            progress(f"rne {name} build")
        compiled = native.build(robot) is not None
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
            "compiled": compiled,
            "batch": rows,
            "latency": _latency(robot, model, budget),
        }
    return out


def table(result: dict) -> str:
    """The result as Markdown tables."""
    lines = [
        "| robot | N | trajdyn us/state | NumPy path us/state | Pinocchio C++ us/state "
        "| pin.rnea loop us/state | trajdyn / Pinocchio C++ | NumPy path / Pinocchio C++ "
        "| max abs diff (N m) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for name, r in result["robots"].items():
        for row in r["batch"]:
            lines.append(
                f"| {name} | {row['N']} | {row['trajdyn_us']:.3f} | {row['numpy_us']:.3f} "
                f"| {row['pin_cpp_us']:.3f} | {row['pin_loop_us']:.3f} "
                f"| {row['ratio_vs_pin_cpp']:.2f} | {row['numpy_ratio_vs_pin_cpp']:.2f} "
                f"| {row['max_abs_diff']:.1e} |"
            )
    lines += [
        "",
        "| robot | function | trajdyn us | ordinary path us | Pinocchio us "
        "| trajdyn / Pinocchio | ordinary / Pinocchio | Pinocchio call |",
        "|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for name, r in result["robots"].items():
        lat = r["latency"]
        for f in FUNCTIONS:
            x = lat[f]
            lines.append(
                f"| {name} | {f} | {x['trajdyn_us']:.2f} | {x['ordinary_us']:.2f} "
                f"| {x['pin_us']:.2f} | {x['ratio']:.2f} | {x['ordinary_ratio']:.2f} "
                f"| {PEERS[f]} |"
            )
    compiled = [name for name, r in result["robots"].items() if r.get("compiled")]
    lines += ["", f"compiled (trajdyn.native): {', '.join(compiled) or 'none'}"]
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
