"""Compiled per-period arithmetic: one CasADi call per control period.

A controller needs, at each period, a handful of quantities of *one* state. The
public trajdyn functions are batched and check their arguments, which costs
~10-20 us per call for one state; here the quantities a controller needs are
traced once from trajdyn's own CasADi expressions (``trajdyn.symbolic``) into a
single ``casadi.Function`` with several outputs, and evaluated through CasADi's
zero-copy buffer interface into preallocated NumPy arrays (a few us in all).
``jit_compile`` turns such a function into machine code; ``LawController``
is the controller whose whole period is one of them.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from controllers.laws.base import Controller, clock
from trajdyn import symbolic
from trajdyn.robot import Robot


def tool_kinematics(robot: Robot, q: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """Tool position (3,), rotation (3, 3) and geometric Jacobian (6, n), world frame,
    from the core's expressions (``trajdyn.symbolic.fkine`` / ``jacobian``)."""
    T = symbolic.fkine(robot)(q)
    return T[:3, 3], T[:3, :3], symbolic.jacobian(robot)(q)


class Evaluator:
    """Evaluate a CasADi function of dense inputs into preallocated arrays.

    ``inputs``: the arrays the caller fills before ``__call__``; ``outputs``:
    the arrays the call fills (each output's column-major values, reshaped to
    the output's matrix shape; the outputs listed in ``symmetric`` as
    C-contiguous arrays, which is the same matrix).
    """

    def __init__(self, fn: ca.Function, symmetric: tuple[int, ...] = ()) -> None:
        self.fn = fn
        self.inputs = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self._raw = [np.zeros(fn.nnz_out(j)) for j in range(fn.n_out())]
        buf, self._trigger = fn.buffer()
        for i, a in enumerate(self.inputs):
            buf.set_arg(i, memoryview(a))
        for j, r in enumerate(self._raw):
            buf.set_res(j, memoryview(r))
        self._buf = buf  # keep alive
        self.outputs = []
        for j, r in enumerate(self._raw):
            rows, cols = fn.size_out(j)
            # column-major storage: the (cols, rows) C view transposed is the matrix;
            # a symmetric output is its own transpose, so it keeps the contiguous view
            if cols == 1:
                self.outputs.append(r)
            elif j in symmetric:
                self.outputs.append(r.reshape(rows, cols))
            else:
                self.outputs.append(r.reshape(cols, rows).T)

    def __call__(self) -> Sequence[np.ndarray]:
        self._trigger()
        return self.outputs


def _dense(x: ca.SX) -> ca.SX:
    return ca.densify(x)


@functools.lru_cache(maxsize=64)
def dynamics_fn(robot: Robot) -> ca.Function:
    """``(q, qd) -> (M, h, G)``: inertia, ``h = rne(q, qd, 0)`` (C qd + G + F), gravity."""
    n = robot.n
    q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
    g = ca.SX(np.asarray(robot.gravity))
    M = symbolic.inertia(robot)(q)
    h = symbolic.rne(robot)(q, qd, ca.SX.zeros(n), g)
    G = symbolic.gravload(robot)(q, g)
    return ca.Function(
        "ctrl_dyn", [q, qd], [ca.cse(_dense(M)), ca.cse(_dense(h)), ca.cse(_dense(G))]
    )


@functools.lru_cache(maxsize=64)
def task_fn(robot: Robot) -> ca.Function:
    """``(q, qd, q_ref, qd_ref, qdd_ref) -> (M, h, p, R, J, Jdot qd, p_r, R_r, v_r, a_r)``.

    Dynamics (``h = rne(q, qd, 0)`` of ``robot``) and the tool's kinematics at the
    measured state, and the reference's tool motion: pose ``p_r``, ``R_r``,
    twist ``v_r = J(q_ref) qd_ref`` and acceleration
    ``a_r = J(q_ref) qdd_ref + Jdot(q_ref, qd_ref) qd_ref`` (world frame, linear first).
    """
    n = robot.n
    q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
    qr, qdr, qddr = ca.SX.sym("q_ref", n), ca.SX.sym("qd_ref", n), ca.SX.sym("qdd_ref", n)
    g = ca.SX(np.asarray(robot.gravity))
    M = symbolic.inertia(robot)(q)
    h = symbolic.rne(robot)(q, qd, ca.SX.zeros(n), g)
    p, R, J = tool_kinematics(robot, q)
    # J depends on q only, so d/dt (J) qd = (d(J qd)/dq) qd
    jdqd = ca.jtimes(ca.mtimes(J, qd), q, qd)
    pr, Rr, Jr = tool_kinematics(robot, qr)
    vr = ca.mtimes(Jr, qdr)
    ar = ca.mtimes(Jr, qddr) + ca.jtimes(vr, qr, qdr)
    outs = [M, h, p, R, J, jdqd, pr, Rr, vr, ar]
    return ca.Function("ctrl_task", [q, qd, qr, qdr, qddr], [ca.cse(_dense(x)) for x in outs])


def jit_compile(fn: ca.Function) -> ca.Function:
    """``fn`` compiled to machine code by CasADi's JIT and the system C compiler.

    About 1 s per law to build; the law then runs ~10x faster than in CasADi's
    virtual machine (e.g. 1.6 us instead of 18 us for the 7-joint JointQP law).
    Raises whatever CasADi raises when no compiler works.
    """
    opts = {
        "jit": True,
        "compiler": "shell",
        "jit_options": {"flags": ["-O2"], "verbose": False},
        "jit_temp_suffix": True,
    }
    sx = fn.sx_in()
    return ca.Function(fn.name() + "_jit", sx, fn.call(sx), opts)


class LawController(Controller):
    """A controller whose whole per-period arithmetic is one compiled law.

    ``jit=True`` compiles the law to machine code (``jit_compile``); when that
    fails (no C compiler) it warns and keeps CasADi's virtual machine.
    ``self.jit`` says which runs.
    """

    jit = False

    def _set_law(self, fn: Any, symmetric: tuple[int, ...] = (), jit: bool = False) -> None:
        self.jit = False
        if jit:
            try:
                fn = jit_compile(fn)
                self.jit = True
            except Exception as exc:
                warnings.warn(
                    f"{type(self).__name__}: JIT compilation failed ({exc}); "
                    "using CasADi's virtual machine",
                    RuntimeWarning,
                    stacklevel=3,
                )
        self._ev = Evaluator(fn, symmetric)
        self._x = self._ev.inputs[0]
        self._out = self._ev.outputs

    def _eval(self, q, qd, q_ref, qd_ref, qdd_ref) -> list:
        if self.has_integral:
            np.concatenate((q, qd, q_ref, qd_ref, qdd_ref, self.integral), out=self._x)
        else:
            np.concatenate((q, qd, q_ref, qd_ref, qdd_ref), out=self._x)
        return self._ev()

    def _integ(self) -> dict | None:
        """The integral's constants for ``controllers.laws.expressions`` (None without one)."""
        return {"Ki": self.Ki, "dt": self.dt} if self.has_integral else None

    def _torque_law_step(self, q, qd, q_ref, qd_ref, qdd_ref) -> np.ndarray:
        """One period of a PD / computed-torque law: the command, then the integral's update."""
        t0 = clock()
        out = self._eval(q, qd, q_ref, qd_ref, qdd_ref)
        if self.has_integral:
            np.copyto(self.integral, out[1])
            np.greater(out[2], 0.5, out=self.integral_active)
        self.last_dyn_ns = clock() - t0
        return out[0].copy()
