"""Compile a CasADi SX function into straight-line NumPy code over a batch.

The batched dynamics are the RNE (and M, C, G derived from it) traced to SX
expressions by ``trajdyn.symbolic``. CasADi has already folded the structural
zeros and shared common subexpressions; here its instructions are renamed to
single-assignment values (``_values``), each joint's sin and cos come from one
vectorised tan(q/2) (``_half_angle``), the values are re-scheduled and given
work rows so that few rows stay live (``_schedule``, ``_generate``), and each
becomes one NumPy ufunc call with ``out`` a preallocated row. A batch of N
states costs one Python call per value, not per state, in chunks of ``CHUNK``
states whose rows stay in the CPU cache.

Below ``SMALL`` states the ufunc-call overhead (~0.7 us each, hundreds per
evaluation) dominates, and the same expressions run in CasADi's own virtual
machine instead, through its zero-copy buffer interface (``Function.map`` over
the batch): about 2 us per state for a 6-joint RNE, with no Python per state.

Where a C compiler is available, ``trajdyn.native`` compiles the same values
(and CasADi's own C for fewer than ``SMALL`` states) into an extension module
that gives these bits exactly, in a fraction of the time; this module stays the
path without one.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from trajdyn import symbolic
from trajdyn.robot import Robot

_MATRICES = ("M", "C", "T", "J", "F")  # outputs that stay matrices even when n = 1
CHUNK = 8192  # states per NumPy chunk; benchmarks/rne.py records the measurement behind it
SMALL = 192  # below this many states, evaluate in CasADi's VM

_BINARY = {
    ca.OP_ADD: "add",
    ca.OP_SUB: "subtract",
    ca.OP_MUL: "multiply",
    ca.OP_DIV: "divide",
    ca.OP_POW: "power",
    ca.OP_CONSTPOW: "power",
    ca.OP_ATAN2: "arctan2",
    ca.OP_FMIN: "fmin",
    ca.OP_FMAX: "fmax",
}
_UNARY = {
    ca.OP_NEG: "negative",
    ca.OP_SIN: "sin",
    ca.OP_COS: "cos",
    ca.OP_TAN: "tan",
    ca.OP_SQ: "square",
    ca.OP_SQRT: "sqrt",
    ca.OP_FABS: "absolute",
    ca.OP_SIGN: "sign",
    ca.OP_INV: "reciprocal",
    ca.OP_EXP: "exp",
    ca.OP_LOG: "log",
}


@dataclass
class Kernel:
    """A compiled function of per-state inputs (N, rows_i) and shared inputs (rows_k,).

    Inputs named ``g`` (gravity) are shared by every state of a batch; the others
    are per state. Outputs are (N, nnz_j), each state's matrix column-major.
    """

    fn: ca.Function
    n_work: int
    _batch: Any
    shared: tuple[bool, ...]
    out_shapes: tuple[tuple[int, int], ...]
    matrix: tuple[bool, ...]
    _vm: threading.local = field(default_factory=threading.local)

    def __call__(self, inputs: Sequence[np.ndarray], chunk: int = CHUNK) -> list[np.ndarray]:
        """Evaluate on C-contiguous float arrays, (N, rows) per state or (rows,) shared."""
        N = inputs[0].shape[0]  # the first input is per state (q)
        if N == 0:  # an empty batch: CasADi cannot map over zero states
            return [np.empty((0, self.fn.nnz_out(j))) for j in range(self.fn.n_out())]
        if N < SMALL:
            return self._call_vm(inputs, N)
        outs = [np.empty((self.fn.nnz_out(j), N)) for j in range(self.fn.n_out())]
        # one (strided) column view per input variable, read in place: cheaper than
        # transposing the inputs first (measured); shared inputs become scalars
        cols = [
            [np.array(v) for v in a.tolist()] if sh else [a[:, j] for j in range(a.shape[1])]
            for a, sh in zip(inputs, self.shared, strict=True)
        ]
        C = -(-N // -(-N // chunk))  # equal chunks of at most ``chunk`` (1e4: 2 x 5000)
        work = list(np.empty((self.n_work, C)))
        for lo in range(0, N, C):
            hi = min(lo + C, N)
            w = work if hi - lo == C else [b[: hi - lo] for b in work]
            args = [
                x if sh else x[lo:hi] for c, sh in zip(cols, self.shared, strict=True) for x in c
            ]
            self._batch(*args, *[row[lo:hi] for o in outs for row in o], *w)
        return [o.T for o in outs]

    def single(self, inputs: Sequence[np.ndarray]) -> list[np.ndarray]:
        """One state: per-state inputs (rows_i,), shared ones as usual; outputs (nnz_j,).

        The path of a control loop; it skips everything the batch path needs.
        """
        _, trigger, args, res, last = self._vm.__dict__.get(1) or self._vm_for(1)
        for i, x in enumerate(inputs):
            if x is not last[i]:
                args[i][...] = x
                last[i] = _cacheable(x, self.shared[i])
        trigger()
        return [r[0].copy() for r in res]

    def _call_vm(self, inputs: Sequence[np.ndarray], N: int) -> list[np.ndarray]:
        _, trigger, args, res, last = self._vm.__dict__.get(N) or self._vm_for(N)
        for i, (a, x) in enumerate(zip(args, inputs, strict=True)):
            if x is not last[i]:  # a shared input (the robot's gravity) is copied once
                np.copyto(a, x)
                last[i] = _cacheable(x, self.shared[i])
        trigger()
        return [r.copy() for r in res]

    def _vm_for(self, N: int) -> tuple:
        # CasADi stores a (rows, N) matrix column by column: exactly our (N, rows)
        # C-order arrays, so the mapped function reads and writes them in place.
        shared = [i for i, sh in enumerate(self.shared) if sh]
        fn = self.fn if N == 1 else self.fn.map(f"{self.fn.name()}_{N}", "serial", N, shared, [])
        buf, trigger = fn.buffer()
        args = [
            np.empty(self.fn.nnz_in(i) if sh else (N, self.fn.nnz_in(i)))
            for i, sh in enumerate(self.shared)
        ]
        res = [np.empty((N, self.fn.nnz_out(j))) for j in range(self.fn.n_out())]
        for i, a in enumerate(args):
            buf.set_arg(i, memoryview(a))
        for j, r in enumerate(res):
            buf.set_res(j, memoryview(r))
        vm = self._vm.__dict__[N] = (buf, trigger, args, res, [None] * len(args))
        return vm


def _cacheable(x: np.ndarray, shared: bool) -> np.ndarray | None:
    """Remember a shared input by identity only if nobody can change it in place."""
    return x if shared and not x.flags.writeable else None


@dataclass(frozen=True)
class _Value:
    """One computed value of an SX function: its operation and operands."""

    op: int
    args: tuple[int | str, ...]  # value ids, or source text of inputs and constants


def _values(
    fn: ca.Function,
) -> tuple[list[_Value], list[tuple[str, int | str]], list[float]]:
    """CasADi's instructions renamed to single-assignment values, the outputs, and the
    constants (named ``k0``, ``k1``, ... in the values)."""
    constants: dict[str, int] = {}
    values: list[_Value] = []
    outputs: list[tuple[str, int | str]] = []  # (output name, value id or source)
    slot: dict[int, int | str] = {}  # CasADi work slot -> what it holds now
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        ins, outs = fn.instruction_input(k), fn.instruction_output(k)
        if op == ca.OP_INPUT:
            slot[outs[0]] = f"i{ins[0]}_{ins[1]}"  # read in place, never written
        elif op == ca.OP_CONST:
            c = repr(float(fn.instruction_constant(k)))  # keyed by repr: -0.0 is not 0.0
            slot[outs[0]] = f"k{constants.setdefault(c, len(constants))}"
        elif op == ca.OP_OUTPUT:
            outputs.append((f"o{outs[0]}_{outs[1]}", slot[ins[0]]))
        elif op in _BINARY or op in _UNARY or op in (ca.OP_TWICE, ca.OP_ASSIGN):
            values.append(_Value(op, tuple(slot[i] for i in ins)))
            slot[outs[0]] = len(values) - 1
        else:
            raise NotImplementedError(f"{fn.name()}: CasADi operation {op} is not supported")
    return values, outputs, [float(c) for c in constants]


def _half_angle(
    values: list[_Value], outputs: list[tuple[str, int | str]], constants: list[float]
) -> tuple[list[_Value], list[tuple[str, int | str]]]:
    """sin x and cos x of the same x from t = tan(x / 2): sin = 2t / (1 + t^2),
    cos = (1 - t^2) / (1 + t^2).

    NumPy's float64 sin and cos are scalar libm loops (~11 ns a value here), its
    tan is vectorised (~3 ns): the pair costs 205 us per 8192 values, this 55.
    The error stays at round-off: a few ulp, absolute ~pi eps near x = +-pi,
    where the rounding of x itself already costs that much.
    """
    by_arg: dict[tuple[int, int | str], int] = {}
    for i, v in enumerate(values):
        if v.op in (ca.OP_SIN, ca.OP_COS):
            by_arg[(v.op, v.args[0])] = i
    pairs = {
        by_arg[(ca.OP_SIN, x)]: by_arg[(ca.OP_COS, x)]
        for (op, x) in by_arg
        if op == ca.OP_SIN and (ca.OP_COS, x) in by_arg
    }
    if not pairs:
        return values, outputs

    def const(c: float) -> str:
        if c not in constants:
            constants.append(c)
        return f"k{constants.index(c)}"

    half, one = const(0.5), const(1.0)
    new: list[_Value] = []
    where: dict[int, int] = {}  # old value id -> new value id
    lowered: dict[int, tuple[int, int]] = {}  # sin id -> (new sin id, new cos id)

    def arg(a: int | str) -> int | str:
        return where[a] if isinstance(a, int) else a

    def emit(op: int, *args: int | str) -> int:
        new.append(_Value(op, args))
        return len(new) - 1

    cos_of = {c: s for s, c in pairs.items()}
    for i, v in enumerate(values):
        if i in pairs or i in cos_of:
            s_id = i if i in pairs else cos_of[i]
            if s_id not in lowered:
                x = arg(values[s_id].args[0])
                t = emit(ca.OP_TAN, emit(ca.OP_MUL, x, half))
                t2 = emit(ca.OP_MUL, t, t)
                r = emit(ca.OP_DIV, one, emit(ca.OP_ADD, one, t2))
                sin = emit(ca.OP_MUL, emit(ca.OP_ADD, t, t), r)
                cos = emit(ca.OP_MUL, emit(ca.OP_SUB, one, t2), r)
                lowered[s_id] = (sin, cos)
            where[i] = lowered[s_id][0 if i in pairs else 1]
        else:
            where[i] = emit(v.op, *(arg(a) for a in v.args))
    return new, [(name, arg(src)) for name, src in outputs]


def _schedule(values: list[_Value], window: int = 48) -> list[int]:
    """An evaluation order that keeps few values alive (so few rows stay hot in cache).

    Greedy list scheduling: among the ready values (the ``window`` most recently
    readied), take the one whose operands die with it, then the one whose
    operands were computed last. CasADi's own order leaves the forward pass's
    quantities alive for the whole backward pass; this one consumes them early.
    """
    users: list[list[int]] = [[] for _ in values]
    pending = [0] * len(values)
    for i, v in enumerate(values):
        for a in set(v.args):
            if isinstance(a, int):
                users[a].append(i)
                pending[i] += 1
    remaining = [len(u) for u in users]
    done_at = [-1] * len(values)
    ready = [i for i, p in enumerate(pending) if p == 0]
    order: list[int] = []
    while ready:
        best_k, best = 0, (-1, -2)
        for k in range(max(0, len(ready) - window), len(ready)):
            ops = {a for a in values[ready[k]].args if isinstance(a, int)}
            score = (
                sum(remaining[a] == 1 for a in ops),
                max((done_at[a] for a in ops), default=-1),
            )
            if score > best:
                best_k, best = k, score
        i = ready.pop(best_k)
        done_at[i] = len(order)
        order.append(i)
        for a in {a for a in values[i].args if isinstance(a, int)}:
            remaining[a] -= 1
        for u in users[i]:
            pending[u] -= 1
            if pending[u] == 0:
                ready.append(u)
    return order


def compile_function(fn: ca.Function) -> Kernel:
    """Translate ``fn`` (an SX function with dense inputs and outputs) to NumPy.

    The values are re-scheduled (``_schedule``) and given work rows last-freed-
    first, writing in place over an operand that dies, so the rows a chunk
    touches next are the ones it touched last. For the Panda RNE this takes the
    work from CasADi's 141 rows to 81 and the batch time down by about a fifth.
    """
    if not fn.is_a("SXFunction"):
        raise TypeError(f"{fn.name()}: only SX functions can be compiled")
    for j in range(fn.n_out()):
        if fn.nnz_out(j) != fn.numel_out(j):
            raise TypeError(f"{fn.name()}: output {j} must be dense")
    values, outputs, constants = _values(fn)
    values, outputs = _half_angle(values, outputs, constants)
    # CasADi's order or the rescheduled one, whichever needs fewer work rows
    src, n_work = min(
        (_generate(values, outputs, order) for order in (range(len(values)), _schedule(values))),
        key=lambda generated: generated[1],
    )
    in_names = [f"i{i}_{k}" for i in range(fn.n_in()) for k in range(fn.nnz_in(i))]
    out_names = [f"o{j}_{k}" for j in range(fn.n_out()) for k in range(fn.nnz_out(j))]
    work_names = [f"w{i}" for i in range(n_work)]
    ufuncs = sorted({*_BINARY.values(), *_UNARY.values(), "multiply", "copyto"})
    # ufuncs bound as defaults (local lookups) and ``out`` passed by position: each
    # call is ~0.8 us of Python on this machine, paid once per value and chunk
    # constants as 0-d arrays, also defaults: a ufunc takes one ~0.35 us faster than a float
    params = [
        *in_names,
        *out_names,
        *work_names,
        *(f"{u}=_np.{u}" for u in ufuncs),
        *(f"k{i}=_K[{i}]" for i in range(len(constants))),
    ]
    src = f"def _batch({', '.join(params)}):\n{src}"
    namespace: dict[str, Any] = {"_np": np, "_K": [np.array(c) for c in constants]}
    exec(compile(src, f"<trajdyn kernel {fn.name()}>", "exec"), namespace)  # noqa: S102
    return Kernel(
        fn=fn,
        n_work=n_work,
        _batch=namespace["_batch"],
        shared=tuple(fn.name_in(i) == "g" for i in range(fn.n_in())),
        out_shapes=tuple(fn.size_out(j) for j in range(fn.n_out())),
        matrix=tuple(fn.name_out(j) in _MATRICES for j in range(fn.n_out())),
    )


def _generate(
    values: list[_Value], outputs: list[tuple[str, int | str]], order: Sequence[int]
) -> tuple[str, int]:
    """The body of the batch function for one evaluation order, and its work rows."""
    last_use: dict[int, int] = {}
    for pos, i in enumerate(order):
        for a in values[i].args:
            if isinstance(a, int):
                last_use[a] = pos
    # a value that is an output is computed straight into its output row
    home: dict[int | str, str] = {}  # value id -> where it lives
    copies: list[str] = []
    for name, src in outputs:
        if isinstance(src, int) and src not in home:
            home[src] = name
        else:  # an input, a constant, or a value already output elsewhere
            copies.append(f"    {name}[...] = {home.get(src, src)}")
    free: list[str] = []  # dead work rows, the most recently freed last
    n_work = 0
    lines: list[str] = []
    for pos, i in enumerate(order):
        v = values[i]
        args = ", ".join(home[a] if isinstance(a, int) else a for a in v.args)
        dying = [
            home[a]
            for a in dict.fromkeys(v.args)
            if isinstance(a, int) and last_use[a] == pos and home[a].startswith("w")
        ]
        if i in home:
            dst = home[i]
            free.extend(dying)
        elif dying:  # in place over an operand whose row is hot
            dst = dying.pop(0)
            free.extend(dying)
        elif free:
            dst = free.pop()
        else:
            dst, n_work = f"w{n_work}", n_work + 1
        home[i] = dst
        if v.op in _BINARY:
            lines.append(f"    {_BINARY[v.op]}({args}, {dst})")
        elif v.op in _UNARY:
            lines.append(f"    {_UNARY[v.op]}({args}, {dst})")
        elif v.op == ca.OP_TWICE:
            lines.append(f"    multiply({args}, 2.0, {dst})")
        else:  # OP_ASSIGN
            lines.append(f"    copyto({dst}, {args})")
    lines += copies
    return "\n".join(lines or ["    pass"]), n_work


@functools.lru_cache(maxsize=256)
def kernel(robot: Robot, name: str) -> Kernel:
    """The compiled kernel for ``trajdyn.symbolic.<name>(robot)`` (cached per robot)."""
    return compile_function(getattr(symbolic, name)(robot))


def evaluate(robot: Robot, name: str, inputs: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Evaluate a kernel on checked float inputs; outputs (N, rows) or (N, rows, cols).

    Per-state inputs are (N, rows); gravity is one (3,) vector for the batch.
    """
    k = kernel(robot, name)
    outs = k(inputs)
    if not any(k.matrix):
        return outs
    # column-major per state: (N, c, r) in C order, transposed to (N, r, c)
    return [
        o.reshape(-1, c, r).transpose(0, 2, 1) if m else o
        for o, (r, c), m in zip(outs, k.out_shapes, k.matrix, strict=True)
    ]


def evaluate_one(robot: Robot, name: str, inputs: Sequence[np.ndarray]) -> list[np.ndarray]:
    """``evaluate`` for one state: per-state inputs (rows,); outputs (rows,) or (rows, cols)."""
    k = kernel(robot, name)
    outs = k.single(inputs)
    if not any(k.matrix):
        return outs
    return [
        o.reshape(c, r).T if m else o
        for o, (r, c), m in zip(outs, k.out_shapes, k.matrix, strict=True)
    ]
