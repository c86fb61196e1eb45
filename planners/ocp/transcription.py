"""The optimal-control planner's NLP: an exact polynomial transcription with inverse dynamics.

The motion is a piecewise polynomial in time on K intervals (grouped into
phases, ``planners.ocp_phases``), each phase p with its own duration T_p and
N_p equal intervals of length h = T_p / N_p. The highest derivative is the
control, constant on each interval; the lower ones are node states:

- ``order=2`` (no jerk limit): states z_k = (q_k, qd_k), control a_k (the
  joint acceleration): q is piecewise quadratic;
- ``order=3`` (jerk limited): states z_k = (q_k, qd_k, qdd_k), control j_k (the
  joint jerk): q is piecewise cubic with continuous acceleration.

The transition is the exact Taylor step (q_{k+1} = q_k + h qd_k + h^2/2 a_k
[+ h^3/6 j_k], ...): the NLP's defects vanish on exactly the polynomial that
is returned; nothing is integrated numerically and nothing is interpolated
afterwards. The torque is never a decision variable: it is the inverse
dynamics ``rne(q, qd, qdd)`` of ``trajdyn.symbolic`` (friction and motor
inertia included) at sample points of every interval, bounded by the torque
limits as a path constraint. Inverse dynamics is a few hundred operations;
the forward dynamics a shooting method integrates (a mass matrix solved per
Runge-Kutta stage) is several times that, and so are its derivatives.

Samples per interval (theta: fraction of the interval): ``order=2`` takes the
torque at theta = 0 and 1 (the acceleration jumps at the nodes: both sides
are bounded); ``order=3`` at 0 and 1/2, and once more at the final node. Both
bound the position at 1/4, 1/2 and 3/4 and ``order=3`` the velocity there
(it is quadratic in t). Node states carry the position, velocity and
acceleration bounds directly (``lbx``/``ubx``), and the control the
acceleration (order 2) or jerk (order 3) bound, exactly. What the samples
miss between them (a torque, position or velocity peak inside an interval)
is found by the dense verification and repaired by tightening that
interval's bounds (``planners.ocp_verify``).

Coulomb friction's sign(qd) is replaced inside the NLP by tanh(qd / eps) of
the velocity a hair (2 % of the interval) inside the interval, so that a
sample at a node where a joint starts from rest sees the friction of the
motion that follows (the one-sided limit). The returned trajectory is
verified on the exact model.

One per-interval stage function (SX: defects, torque and kinematic samples)
is built once per robot and configuration and ``map``-ped over the K
intervals; IPOPT's exact Hessian is that of the stage (dense 3n x 3n blocks
on the diagonal band). The NLP takes every number that changes between
calls as bounds or parameters (the scales: velocity, acceleration, jerk and
torque, the phases' reference durations), so one solver object serves every
start, goal, waypoint set and limit set of the same robot and layout and is
cached (``solver``).

Scaling (IPOPT sees O(1) unknowns and constraints): each phase duration is
T_p = Tref_p S_p with S_p ~ 1, velocities over their scale vsc, accelerations
over asc, the control over its scale, torques over their limits; position
defects are in rad (m), the others in their scales.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

import trajdyn.symbolic as tsym
from planners.ocp import hessian
from trajdyn.chain import chain

# the friction sign is read this fraction of the interval inside it
_SIGN_SHIFT = 0.02
# where inside an interval positions (and, for order 3, velocities) are bounded too
KIN_THETAS = (0.25, 0.5, 0.75)


@dataclass(frozen=True)
class Layout:
    """The NLP's structure: ``n`` joints, ``order`` (2 or 3), ``intervals`` per phase,
    ``objective`` (``"time"`` or ``"effort"``), ``friction_eps`` (``None``: the robot
    has no Coulomb friction or the exact sign is asked for)."""

    n: int
    order: int
    intervals: tuple[int, ...]
    objective: str
    friction_eps: float | None
    # the torque at the first and last node with the joints at rest and no friction
    # (order 2 with Coulomb friction: see ``rest_torque``), two more rows of n
    rest_rows: bool = False
    # obstacle rows (``planners.ocp.obstacles.Rows``) at the nodes and interval
    # midpoints where each is held, the last rows of g (sample-major)
    clearance: Any = None

    @property
    def K(self) -> int:
        return int(sum(self.intervals))

    @property
    def P(self) -> int:
        return len(self.intervals)

    @property
    def ns(self) -> int:
        return self.order * self.n

    @property
    def torque_thetas(self) -> tuple[float, ...]:
        return (0.0, 1.0) if self.order == 2 else (0.0, 0.5)

    @property
    def nx(self) -> int:
        return self.ns * (self.K + 1) + self.n * self.K + self.P

    @property
    def n_params(self) -> int:
        return self.P + 4 * self.n

    def phase_of_interval(self) -> np.ndarray:
        return np.repeat(np.arange(self.P), self.intervals)

    def node_offsets(self) -> np.ndarray:
        """The first node of each phase and the last node, (P + 1,)."""
        return np.concatenate([[0], np.cumsum(self.intervals)])


def _rne_smooth(robot: Any, eps: float | None) -> ca.Function:
    """(q, qd, a, qd_sign) -> tau: rne with Coulomb sign(qd) taken as tanh(qd_sign / eps)."""
    n = robot.n
    ch = chain(robot)
    q, qd, a, vs = (ca.SX.sym(s, n) for s in ("q", "qd", "a", "vs"))
    g = ca.DM(np.asarray(robot.gravity, dtype=float))
    if eps is None or not np.any(ch.Tc):
        if np.any(ch.Tc):
            # exact sign (IPOPT sees it as piecewise constant)
            tau = tsym.rne(robot.without_friction())(q, qd, a, g) + tsym.friction(
                robot, qd, ca.sign(vs)
            )
        else:
            tau = tsym.rne(robot)(q, qd, a, g)
    else:
        tau = tsym.rne(robot.without_friction())(q, qd, a, g) + tsym.friction(
            robot, qd, ca.tanh(vs / eps)
        )
    return ca.Function("rne_nlp", [q, qd, a, vs], [tau])


def _taylor(z: list, u: ca.SX, t: Any, order: int) -> list:
    """Derivatives 0 .. order - 1 at time t into the interval from node state z (n-vectors)."""
    if order == 2:
        q, v = z
        return [q + t * v + t**2 / 2 * u, v + t * u]
    q, v, a = z
    return [q + t * v + t**2 / 2 * a + t**3 / 6 * u, v + t * a + t**2 / 2 * u, a + t * u]


@functools.lru_cache(maxsize=32)
def stage_function(robot: Any, order: int, eps: float | None) -> ca.Function:
    """(z0, z1, u, h, scales) -> (defect, torque samples, kinematic samples), all scaled.

    ``z0``, ``z1``: scaled node states (order n,); ``u``: scaled control (n,);
    ``h``: the interval (s); ``scales``: (vsc, asc, csc, tsc), (4n,). Outputs:
    the defect z1 - step(z0) (order n,), the torques over tsc at the torque
    thetas (n * 2,), the position at theta 1/2 (n,) and, for order 3, the
    velocity over vsc there (n,).
    """
    n = robot.n
    rne = _rne_smooth(robot, eps)
    z0, z1 = ca.SX.sym("z0", order * n), ca.SX.sym("z1", order * n)
    u, h, sc = ca.SX.sym("u", n), ca.SX.sym("h"), ca.SX.sym("sc", 4 * n)
    vsc, asc, csc, tsc = (sc[i * n : (i + 1) * n] for i in range(4))
    unscale = [1.0, vsc, asc][:order]
    x0 = [z0[i * n : (i + 1) * n] * unscale[i] for i in range(order)]
    x1 = [z1[i * n : (i + 1) * n] * unscale[i] for i in range(order)]
    U = u * csc
    end = _taylor(x0, U, h, order)
    defect = ca.vertcat(*[(x1[i] - end[i]) / unscale[i] for i in range(order)])
    thetas = (0.0, 1.0) if order == 2 else (0.0, 0.5)
    taus = []
    for th in thetas:
        at = _taylor(x0, U, th * h, order)
        acc = U if order == 2 else at[2]
        shifted = min(max(th, _SIGN_SHIFT), 1.0 - _SIGN_SHIFT)
        vs = _taylor(x0, U, shifted * h, order)[1]
        taus.append(rne(at[0], at[1], acc, vs) / tsc)
    inner = [_taylor(x0, U, th * h, order) for th in KIN_THETAS]
    kin = [m[0] for m in inner] + ([m[1] / vsc for m in inner] if order == 3 else [])
    return ca.Function(
        "stage",
        [z0, z1, u, h, sc],
        [defect, ca.vertcat(*taus), ca.vertcat(*kin)],
        ["z0", "z1", "u", "h", "sc"],
        ["defect", "tau", "kin"],
    )


@functools.lru_cache(maxsize=32)
def _end_torque(robot: Any, eps: float | None) -> ca.Function:
    """(z_K, u_{K-1}, h, scales) -> torque over tsc at the final node (order 3)."""
    n = robot.n
    rne = _rne_smooth(robot, eps)
    z, u, h, sc = ca.SX.sym("z", 3 * n), ca.SX.sym("u", n), ca.SX.sym("h"), ca.SX.sym("sc", 4 * n)
    vsc, asc, csc, tsc = (sc[i * n : (i + 1) * n] for i in range(4))
    q, v, a = z[:n], z[n : 2 * n] * vsc, z[2 * n :] * asc
    # the velocity a hair before the end, for the friction sign
    vs = v - _SIGN_SHIFT * h * a + (_SIGN_SHIFT * h) ** 2 / 2 * u * csc
    return ca.Function("end_torque", [z, u, h, sc], [rne(q, v, a, vs) / tsc])


@functools.lru_cache(maxsize=32)
def rest_torque(robot: Any) -> ca.Function:
    """(q, a, tsc) -> the torque over tsc with zero velocity and no friction: at an end of
    the motion at rest, the instant itself (order 2: with the acceleration of the
    interval next to it), which the exact verifier (``planners.verification``) counts
    beside the one-sided limit with the motion's friction; the stage samples hold
    only the latter (their friction sign is read inside the interval)."""
    n = robot.n
    q, a, tsc = ca.SX.sym("q", n), ca.SX.sym("a", n), ca.SX.sym("tsc", n)
    g = ca.DM(np.asarray(robot.gravity, dtype=float))
    tau = tsym.rne(robot.without_friction())(q, ca.DM.zeros(n), a, g)
    return ca.Function("rest_torque", [q, a, tsc], [tau / tsc])


@dataclass(frozen=True)
class Problem:
    """A built NLP: the IPOPT ``solver`` and the index maps into x and g."""

    layout: Layout
    solver: ca.Function
    n_defect: int
    n_tau: int
    n_kin: int
    n_extra: int
    outputs: ca.Function  # (x, p) -> (torque samples (n, m K [+1]), effort)


def unpack(layout: Layout, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Z (ns, K + 1), U (n, K), S (P,) from a (scaled) decision vector."""
    K, ns, n = layout.K, layout.ns, layout.n
    x = np.asarray(x, dtype=float).reshape(-1)
    Z = x[: ns * (K + 1)].reshape(K + 1, ns).T
    U = x[ns * (K + 1) : ns * (K + 1) + n * K].reshape(K, n).T
    S = x[ns * (K + 1) + n * K :]
    return Z, U, S


def pack(Z: np.ndarray, U: np.ndarray, S: np.ndarray) -> np.ndarray:
    return np.concatenate([Z.T.reshape(-1), U.T.reshape(-1), np.asarray(S, dtype=float)])


def _symbols(layout: Layout) -> tuple:
    K, ns, n, P = layout.K, layout.ns, layout.n, layout.P
    x = ca.MX.sym("x", layout.nx)
    p = ca.MX.sym("p", layout.n_params)
    Z = ca.reshape(x[: ns * (K + 1)], ns, K + 1)
    U = ca.reshape(x[ns * (K + 1) : ns * (K + 1) + n * K], n, K)
    S = x[ns * (K + 1) + n * K :]
    Tref, sc = p[:P], p[P:]
    H = ca.horzcat(
        *[ca.repmat(S[i] * Tref[i] / layout.intervals[i], 1, layout.intervals[i]) for i in range(P)]
    )
    return x, p, Z, U, S, Tref, sc, H


def build(robot: Any, layout: Layout, ipopt: dict) -> Problem:
    """The NLP of ``layout`` on ``robot`` with IPOPT options ``ipopt`` (see ``solver``)."""
    K, n, order = layout.K, layout.n, layout.order
    x, p, Z, U, S, Tref, sc, H = _symbols(layout)
    F = stage_function(robot, order, layout.friction_eps).map(K, "serial")
    defect, tau, kin = F(Z[:, :-1], Z[:, 1:], U, H, sc)
    if order == 3:
        tau_end = _end_torque(robot, layout.friction_eps)(Z[:, -1], U[:, -1], H[-1], sc)
        tau_all = ca.vertcat(ca.vec(tau), tau_end)
    else:
        tau_all = ca.vec(tau)
    Ttot = ca.sum1(S * Tref)
    m = len(layout.torque_thetas)
    # effort: h times the mean of the interval's squared scaled torque samples
    effort = ca.sum2(H * ca.sum1(tau**2)) / m
    if layout.objective == "time":
        f = ca.sum1(S * Tref) / ca.sum1(Tref)
    else:
        f = effort / (ca.sum1(Tref) * n)
    extra = [Ttot] if layout.objective == "effort" and layout.P > 1 else []
    rest_rows = []
    if layout.rest_rows:  # (ocp_phases.bounds frees them where an end moves)
        tsc, csc = sc[3 * n :], sc[2 * n : 3 * n]
        rt = rest_torque(robot)
        rest_rows = [rt(Z[:n, 0], U[:, 0] * csc, tsc), rt(Z[:n, -1], U[:, -1] * csc, tsc)]
        extra += rest_rows
    if layout.clearance is not None and len(layout.clearance):
        Q = clearance_samples(layout, Z, U, H, sc)
        every = ca.vec(layout.clearance.function.map(Q.shape[1], "serial")(Q))
        held = layout.clearance.entries(Q.shape[1])
        extra.append(every if len(held) == every.numel() else every[held.tolist()])
    g = ca.vertcat(ca.vec(defect), tau_all, ca.vec(kin), *extra)
    if g.numel() != constraint_count(layout):
        raise AssertionError(f"constraint_count: {constraint_count(layout)}, g has {g.numel()}")
    nlp = {"x": x, "p": p, "f": f, "g": g}
    opts = dict(ipopt)
    if not opts.get("expand", False):
        rest = ca.vertcat(*([tau_end] if order == 3 else []), *extra)
        J = _stage_jacobian(robot, layout, x, Z, U, H, sc, Tref, rest)
        opts["jac_g"] = ca.Function("jac_g", [x, p], [g, J], ["x", "p"], ["g", "jac_g_x"])
        if layout.objective == "time" and opts.get("ipopt.hessian_approximation") == "exact":
            other = ca.vertcat(*([tau_end] if order == 3 else []), *rest_rows)
            counts = {
                "ng": int(g.numel()),
                "n_tau_end": n if order == 3 else 0,
                "n_rest": int(sum(r.numel() for r in rest_rows)),
                "n_kin_s": int(kin.size1()),
            }
            Hs = stage_hessian(robot, order, layout.friction_eps)
            opts["hess_lag"] = hessian.lagrangian(
                Hs, layout, x, p, Z, U, H, sc, Tref, other, counts
            )
    solver = ca.nlpsol("ocp", "ipopt", nlp, opts)
    outputs = ca.Function("outputs", [x, p], [tau_all, effort])
    return Problem(
        layout,
        solver,
        n_defect=int(defect.numel()),
        n_tau=int(tau_all.numel()),
        n_kin=int(kin.numel()),
        n_extra=int(sum(e.numel() for e in extra)),
        outputs=outputs,
    )


def constraint_count(layout: Layout) -> int:
    """The NLP's number of constraint rows (g's length, ``build``'s order)."""
    K, n, order = layout.K, layout.n, layout.order
    count = layout.ns * K + n * len(layout.torque_thetas) * K + (n if order == 3 else 0)
    count += n * len(KIN_THETAS) * (2 if order == 3 else 1) * K
    count += int(layout.objective == "effort" and layout.P > 1) + (2 * n if layout.rest_rows else 0)
    if layout.clearance is not None and len(layout.clearance):
        count += len(layout.clearance.entries(2 * K + 1))
    return count


def clearance_samples(layout: Layout, Z: Any, U: Any, H: Any, sc: Any) -> Any:
    """The positions (n, 2K + 1) where the obstacle rows are held: the K + 1 nodes,
    then the K interval midpoints (the Taylor polynomial at h / 2)."""
    n, order = layout.n, layout.order
    vsc, asc, csc = sc[:n], sc[n : 2 * n], sc[2 * n : 3 * n]
    t = ca.repmat(H / 2, n, 1)
    q, v = Z[:n, :-1], Z[n : 2 * n, :-1] * ca.repmat(vsc, 1, layout.K)
    u = U * ca.repmat(csc, 1, layout.K)
    if order == 2:
        mid = q + t * v + t**2 / 2 * u
    else:
        a = Z[2 * n :, :-1] * ca.repmat(asc, 1, layout.K)
        mid = q + t * v + t**2 / 2 * a + t**3 / 6 * u
    return ca.horzcat(Z[:n, :], mid)


@functools.lru_cache(maxsize=32)
def stage_hessian(robot: Any, order: int, eps: float | None) -> ca.Function:
    """(z0, z1, u, h, scales, mu) -> the dense Hessian of mu . (defect, tau, kin) in
    (z0, z1, u, h), symbolic (SX): one block of ``planners.ocp.hessian``."""
    f = stage_function(robot, order, eps)
    args = f.sx_in()
    out = ca.vertcat(*f(*args))
    mu = ca.SX.sym("mu", out.numel())
    v = ca.vertcat(*args[:4])
    H = ca.densify(ca.hessian(ca.dot(mu, out), v)[0])
    return ca.Function("stage_hess", [*args, mu], [H])


@functools.lru_cache(maxsize=32)
def stage_jacobian(robot: Any, order: int, eps: float | None) -> ca.Function:
    """(z0, z1, u, h, scales) -> d(defect, tau, kin) / d(z0, z1, u, h), symbolic (SX)."""
    f = stage_function(robot, order, eps)
    args = f.sx_in()
    out = ca.vertcat(*f(*args))
    v = ca.vertcat(*args[:4])
    return ca.Function("stage_jac", args, [ca.jacobian(out, v)])


def _stage_jacobian(
    robot: Any,
    layout: Layout,
    x: ca.MX,
    Z: ca.MX,
    U: ca.MX,
    H: ca.MX,
    sc: ca.MX,
    Tref: ca.MX,
    rest: ca.MX,
) -> ca.MX:
    """The constraint Jacobian assembled from the mapped per-stage Jacobians (an SX
    function each: cheaper than CasADi's directional derivatives of the map), plus
    CasADi's Jacobian of the few rows outside the stages (``rest``, the last rows of g).

    Each g row belongs to one stage, so the global nonzeros are a permutation of the
    stages' ones; the h column goes to the phase's duration S_p times Tref_p / N_p.
    """
    K, n, ns, order = layout.K, layout.n, layout.ns, layout.order
    Js = stage_jacobian(robot, order, layout.friction_eps)
    sp = Js.sparsity_out(0)
    rb, cb = (np.asarray(a) for a in sp.get_triplet())
    n_def = ns
    n_tau_s = n * len(layout.torque_thetas)
    n_kin_s = n * len(KIN_THETAS) * (2 if order == 3 else 1)
    n_tau = n_tau_s * K + (n if order == 3 else 0)
    nv = 2 * ns + n + 1
    k = np.arange(K)[:, None]
    # stage rows -> g rows
    grow = np.where(
        rb < n_def,
        k * n_def + rb,
        np.where(
            rb < n_def + n_tau_s,
            K * n_def + k * n_tau_s + (rb - n_def),
            K * n_def + n_tau + k * n_kin_s + (rb - n_def - n_tau_s),
        ),
    )
    # stage columns -> x columns
    phase = layout.phase_of_interval()[:, None]
    gcol = np.where(
        cb < ns,
        k * ns + cb,
        np.where(
            cb < 2 * ns,
            (k + 1) * ns + (cb - ns),
            np.where(
                cb < 2 * ns + n,
                ns * (K + 1) + k * n + (cb - 2 * ns),
                ns * (K + 1) + n * K + phase,
            ),
        ),
    )
    ng = K * n_def + n_tau + K * n_kin_s + (rest.numel() - (n if order == 3 else 0))
    nx = x.numel()
    vals = Js.map(K, "serial")(Z[:, :-1], Z[:, 1:], U, H, sc)
    v = vals.nz[:]  # block k's nonzeros contiguous, in the stage sparsity's order
    # the h column: times dh/dS_p = Tref_p / N_p
    weight = ca.vertcat(1.0, Tref / ca.DM(list(layout.intervals)))
    widx = np.where(cb[None, :] == nv - 1, 1 + phase, 0).reshape(-1)
    v = v * weight[widx.tolist()]
    # the nonzeros in the global sparsity's order: mapping[j] = the triplet of nonzero j
    SP, order_nz = ca.Sparsity.triplet(
        ng, nx, grow.reshape(-1).tolist(), gcol.reshape(-1).tolist(), False
    )
    J = ca.MX(SP, v[list(order_nz)])
    if rest.numel():
        # the end torque sits between the stages' torque rows and the kinematic rows
        Jr = ca.jacobian(rest, x)
        rows_end = [K * n_def + n_tau_s * K + i for i in range(n if order == 3 else 0)]
        rows_extra = [
            ng - (rest.numel() - len(rows_end)) + i for i in range(rest.numel() - len(rows_end))
        ]
        P = ca.DM(
            ca.Sparsity.triplet(ng, rest.numel(), rows_end + rows_extra, list(range(rest.numel()))),
            1.0,
        )
        J = J + ca.mtimes(P, Jr)
    return J


_CACHE: dict = {}


def solver(robot: Any, layout: Layout, ipopt: dict) -> Problem:
    """``build``'s problem, cached per robot, layout and IPOPT options (a few entries)."""
    key = (robot, layout, tuple(sorted((k, repr(v)) for k, v in ipopt.items())))
    prob = _CACHE.get(key)
    if prob is None:
        if len(_CACHE) >= 16:
            _CACHE.pop(next(iter(_CACHE)))
        prob = _CACHE[key] = build(robot, layout, ipopt)
    return prob


def clear_solvers() -> None:
    """Forget every built solver."""
    _CACHE.clear()


def clear_caches() -> None:
    """Forget every built stage function and solver (a benchmark's first call)."""
    _CACHE.clear()
    stage_function.cache_clear()
    stage_jacobian.cache_clear()
    stage_hessian.cache_clear()
    _end_torque.cache_clear()
    rest_torque.cache_clear()
