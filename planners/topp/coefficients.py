"""TOPP constraint coefficients: the torque rows along a path and their static check."""

from __future__ import annotations

from typing import Any

import numpy as np
import toppra.constraint as tc
from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate

import trajdyn
from planners.errors import InfeasibleError
from planners.limits import has_friction, joint_label
from planners.path import as_ppoly
from planners.topp import passes
from planners.topp.timelaw import sorted_union
from planners.verification.polynomials import reduce2

DISCRETIZATIONS = {
    "interpolation": tc.DiscretizationType.Interpolation,
    "collocation": tc.DiscretizationType.Collocation,
}


class TorqueCoefficients(tc.LinearConstraint):
    """A toppra constraint with precomputed coefficients at the gridpoints.

    ``a``, ``b``, ``c``: (N + 1, m); the constraint is ``F (a u + b x + c) <= g``
    with the constant ``F`` (k, m) and ``g`` (k,). ``c_in`` (N + 1, m): the
    constant terms of each gridpoint's rows as the end of the interval before it
    (interpolation; default ``c``): Coulomb friction arriving at a reversal has
    the sign of the motion before it, ``c`` that of the motion after. Built for
    one gridpoint array only: ``compute_constraint_params`` raises if asked for
    another.
    """

    def __init__(
        self,
        gridpoints: np.ndarray,
        a: np.ndarray,
        b: np.ndarray,
        c: np.ndarray,
        F: np.ndarray,
        g: np.ndarray,
        discretization: str = "interpolation",
        c_in: np.ndarray | None = None,
    ) -> None:
        super().__init__()
        self.gridpoints = np.asarray(gridpoints, dtype=float)
        self.a, self.b, self.c, self.F, self.g = a, b, c, F, g
        self.c_in = c if c_in is None else c_in
        self.dof = a.shape[1]
        self.identical = True
        self.set_discretization_type(DISCRETIZATIONS[discretization])

    def compute_constraint_params(self, path: Any, gridpoints: np.ndarray, *args, **kwargs):
        gp = np.asarray(gridpoints, dtype=float)
        if gp.shape != self.gridpoints.shape or not np.allclose(gp, self.gridpoints, 0, 1e-12):
            raise ValueError("TorqueCoefficients: built for other gridpoints")
        if self.discretization_type == tc.DiscretizationType.Collocation:
            return self.a, self.b, self.c, self.F, self.g, None, None
        out = canlinear_colloc_to_interpolate(
            self.a, self.b, self.c, self.F, self.g, None, None, gp, identical=True
        )
        out[2][:-1, self.dof :] = self.c_in[1:]  # stage k's rows at gridpoint k + 1
        return out


def torque_coefficients(robot: Any, path: Any, gridpoints: np.ndarray) -> dict:
    """a, b, c, beta (N + 1, n) of the torque along ``path`` at ``gridpoints`` (see module doc).

    Two batched trajdyn calls: ``path_torque`` (a, b and gravity from one
    kernel) and ``friction`` at p' and 2 p' (viscous and Coulomb apart). Each
    gridpoint's coefficients depend on it alone: a refined grid's are computed
    afresh, which with the compiled dynamics costs less than copying a coarser
    grid's into place.
    """
    raw, sides = _raw_coefficients(robot, path, np.asarray(gridpoints, dtype=float))
    return {**raw, **_coulomb_sides(robot, raw, sides)}


def _coulomb_sides(
    robot: Any, raw: dict, sides: tuple | None = None, compiled: bool = True
) -> dict:
    """The constant terms of each gridpoint's torque rows, gravity and Coulomb friction,
    as the one-sided limits of the motion leaving it and arriving at it.

    Coulomb friction jumps where a joint velocity p'_j sd changes sign. Grid
    interval k has one direction of motion per joint wherever p'_j keeps its
    sign on it: p'_j's sign at an end, or at the other end where p'_j vanishes
    there (a crossing gridpoint, ``with_crossings``); a sign change inside it
    (a grid without the crossings) or p'_j ~ 0 at both ends leaves both
    directions, and the rows take the worse one. Stage k of TOPP-RA holds
    gridpoint k's rows leaving it and gridpoint k + 1's arriving
    (interpolation), so each gets the friction of interval k's motion: at a
    reversal each side its own sign, the exact one-sided torques the verifier
    checks there. Returns ``c`` (N + 1, n) (the sign of p' at the gridpoint
    itself), ``c_hi``, ``c_lo`` (the rows leaving each gridpoint: upper and
    lower worst case; the last gridpoint's are its arriving ones) and
    ``c_hi_in``, ``c_lo_in`` (arriving; the first gridpoint's are its leaving
    ones). ``sides``: ``trajdyn.friction`` at +-1e-300 (n,) each, where at hand.
    ``compiled``: the selection in C where ``planners/topp/_reach.c`` builds (the
    same operations, bit for bit), else NumPy.
    """
    ps, G = raw["ps"], raw["G"]
    c = G + raw["coulomb"]
    if not has_friction(robot) or ps.shape[0] < 2:
        return {"c": c, "c_hi": c, "c_lo": c, "c_hi_in": c, "c_lo_in": c}
    if sides is None:
        tiny = np.full(ps.shape[1], 1e-300)
        sides = tuple(trajdyn.friction(robot, np.stack([tiny, -tiny])))
    c_pos, c_neg = sides
    reach = passes.compiled_passes() if compiled else None
    if reach is not None:
        f = np.ascontiguousarray
        c_hi, c_lo, c_hi_in, c_lo_in = (np.empty(c.shape) for _ in range(4))
        reach.sides(
            ps.shape[0], ps.shape[1], f(ps, float), f(G, float), f(c_pos, float),
            f(c_neg, float), c_hi, c_lo, c_hi_in, c_lo_in,
        )  # fmt: skip
        return {"c": c, "c_hi": c_hi, "c_lo": c_lo, "c_hi_in": c_hi_in, "c_lo_in": c_lo_in}
    scale = reduce2(np.maximum, np.abs(ps), 0) + 1e-300
    sg = np.where(np.abs(ps) <= 1e-9 * scale, 0.0, np.sign(ps))
    s0, s1 = sg[:-1], sg[1:]  # (N, n): interval k's ends
    both = (s0 * s1 < 0) | ((s0 == 0) & (s1 == 0))
    side = np.where(both, 0.0, np.where(s0 != 0, s0, s1))  # 0: either direction
    up = np.where(side > 0, c_pos, np.where(side < 0, c_neg, np.maximum(c_pos, c_neg)))
    dn = np.where(side > 0, c_pos, np.where(side < 0, c_neg, np.minimum(c_pos, c_neg)))
    c_hi, c_lo = np.empty_like(c), np.empty_like(c)
    c_hi[:-1], c_lo[:-1] = G[:-1] + up, G[:-1] + dn
    c_hi_in, c_lo_in = np.empty_like(c), np.empty_like(c)
    c_hi_in[1:], c_lo_in[1:] = G[1:] + up, G[1:] + dn
    c_hi[-1], c_lo[-1] = c_hi_in[-1], c_lo_in[-1]
    c_hi_in[0], c_lo_in[0] = c_hi[0], c_lo[0]
    return {"c": c, "c_hi": c_hi, "c_lo": c_lo, "c_hi_in": c_hi_in, "c_lo_in": c_lo_in}


def _raw_coefficients(robot: Any, path: Any, gp: np.ndarray) -> tuple[dict, tuple | None]:
    """The per-gridpoint coefficients (p, ps, pss, a, b, G, beta, coulomb) and, with
    friction, ``trajdyn.friction`` at +-1e-300 (the Coulomb sides, from the same call)."""
    p, ps, pss = path(gp, 0), path(gp, 1), path(gp, 2)
    a, b, G = trajdyn.path_torque(robot, p, ps, pss)
    sides = None
    if not has_friction(robot):
        beta = coulomb = np.zeros_like(a)
    else:
        N1 = p.shape[0]
        tiny = np.full((1, ps.shape[1]), 1e-300)
        F = trajdyn.friction(robot, np.concatenate([ps, 2.0 * ps, tiny, -tiny]))
        F1, F2 = F[:N1], F[N1 : 2 * N1]
        sides = (F[2 * N1], F[2 * N1 + 1])
        beta = F2 - F1  # B p'
        coulomb = F1 - beta
    raw = {"p": p, "ps": ps, "pss": pss, "a": a, "b": b, "G": G, "beta": beta, "coulomb": coulomb}
    return raw, sides


def with_crossings(path: Any, gp: np.ndarray) -> np.ndarray:
    """``gp`` with the path positions where some p'_j(s) changes sign added (there a joint
    velocity crosses zero and its Coulomb friction flips)."""
    from planners.verification.polynomials import velocity_roots

    pp = as_ppoly(path)
    if pp is None:
        return gp
    pi, th = velocity_roots(pp)
    if pi.size == 0:
        return gp
    x = np.asarray(pp.x, dtype=float)
    s = x[pi] + th * (x[1:] - x[:-1])[pi]
    s = s[(s > gp[0]) & (s < gp[-1])]
    if s.size == 0:
        return gp
    out = sorted_union(gp, s)
    keep = np.concatenate([[True], (out[1:] - out[:-1]) > 1e-9 * (gp[-1] - gp[0])])
    keep[-1] = True
    out = out[keep]
    out[0], out[-1] = gp[0], gp[-1]
    return out



def _static_check(
    path: Any,
    gp: np.ndarray,
    coef: dict,
    tb: tuple,
    names: Any = None,
    rest: tuple = (False, False),
) -> None:
    """Gravity and Coulomb friction alone must fit the torque limits everywhere on the
    path: moving however slowly, the drive needs them (leaving a rest waypoint
    included: the one-sided limit of the motion that follows). At a rest end
    (``rest``: start, end) the drive holds gravity alone: friction helps no
    joint at rest (one model everywhere, as ``rne`` at qd = 0)."""
    lo, hi = tb
    c_hi = np.maximum(coef.get("c_hi", coef["c"]), coef.get("c_hi_in", coef["c"]))
    c_lo = np.minimum(coef.get("c_lo", coef["c"]), coef.get("c_lo_in", coef["c"]))
    G = coef["G"]
    for end, at_rest in ((0, rest[0]), (-1, rest[1])):
        if not at_rest:
            continue
        over = np.maximum((G[end] - hi) / hi, (lo - G[end]) / -lo)
        if (over > 0).any():
            j = int(np.argmax(over))
            k = 1 if end == 0 else len(getattr(path, "waypoints", [])) or "the last"
            raise InfeasibleError(
                f"torque: {joint_label(j, names)} needs {G[end, j]:.6g} N m to hold still "
                f"against gravity at rest at waypoint {k}; its limit is "
                f"{hi[j] if G[end, j] > 0 else lo[j]:.6g} N m",
                limit="torque",
                joint=j,
                where=float(gp[end]),
            )
    if (c_hi <= hi).all() and (c_lo >= lo).all():  # over <= 0 below, without the divisions
        return
    over = np.maximum((c_hi - hi) / hi, (lo - c_lo) / -lo)
    i, j = np.unravel_index(int(np.argmax(over)), over.shape)
    s = float(gp[i])
    where = f"at path position s = {s:.6g} (gridpoint {i})"
    ss_w = getattr(path, "ss_waypoints", None)
    if ss_w is not None:
        k = int(np.argmin(np.abs(np.asarray(ss_w) - s)))
        if abs(ss_w[k] - s) < 1e-9:
            where = f"at waypoint {k + 1} (s = {s:.6g})"
    up = (c_hi[i, j] - hi[j]) / hi[j] >= (lo[j] - c_lo[i, j]) / -lo[j]
    need, lim = (c_hi[i, j], hi[j]) if up else (c_lo[i, j], lo[j])
    raise InfeasibleError(
        f"torque: {joint_label(int(j), names)} needs {need:.6g} N m against gravity "
        f"and Coulomb friction to move however slowly {where}; its limit is {lim:.6g} N m",
        limit="torque",
        joint=int(j),
        where=s,
    )

