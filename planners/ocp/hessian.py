"""The exact Hessian of the optimal-control NLP's Lagrangian, assembled from per-stage blocks.

IPOPT's Newton step needs H = d^2/dx^2 (sigma f + sum_i lambda_i g_i). For
minimum time, f = sum_p S_p Tref_p / sum_p Tref_p is linear in x, so H is the
constraints' part only, and every row of g belongs to one stage or one
sample (``planners.ocp.transcription``): the defects, torque and kinematic
samples of interval k depend on (z_k, z_{k+1}, u_k, h_k); an obstacle row at
node k on q_k; one at the midpoint of interval k on (z_k, u_k, h_k). So

    H = sum_k P_k^T H_k P_k,

H_k the (dense) Hessian of stage k's multiplier-weighted rows in its own
variables, an SX function ``map``-ped over the stages, and P_k the selection
of those variables in x. The interval h_k = S_p Tref_p / N_p is linear in the
phase's scale S_p, so the chain rule only weighs the h row and column by
Tref_p / N_p (hh by its square). The blocks overlap (z_{k+1} is shared with
the next stage, S_p with every stage of its phase): the global nonzeros are
sums of block nonzeros, one sparse constant matrix times their vector.

CasADi's own Hessian of the MX graph colours the columns and sweeps the
whole NLP per colour (tens of sweeps, ~0.1 s per Hessian for a 7-joint arm at
50 intervals with obstacle rows); this is one pass over the stages (a few
ms). Rows outside the stages (the order-3 final torque, the rest torques)
take CasADi's Hessian, which is cheap for them (they touch a few variables).
Only for ``objective="time"``; effort's objective is quadratic in the torques
and keeps CasADi's Hessian.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np


def _h_weight(v: Any, wk: Any, b: np.ndarray, i: np.ndarray, j: np.ndarray, nv: int) -> Any:
    """Block nonzeros ``v`` times w_k per index on the h row or column (the last, nv - 1)
    of their block ``b``: dh / dS_p = Tref_p / N_p."""
    power = (i == nv - 1).astype(int) + (j == nv - 1).astype(int)
    if not np.any(power):
        return v
    return v * ca.vec(wk[b.tolist()]) ** ca.DM(power)


def _triu_scatter(
    local_rows: np.ndarray, local_cols: np.ndarray, glob: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For blocks whose local variable j sits at global ``glob[k, j]`` (B, nv): the kept
    local nonzeros (those on or above the global diagonal) as (block, nz) index pairs,
    and their global (row, col)."""
    gi = glob[:, local_rows]
    gj = glob[:, local_cols]
    keep = gi <= gj
    blk, nz = np.nonzero(keep)
    return blk * len(local_rows) + nz, gi[keep], gj[keep]


def _node_hess(rows: ca.Function) -> ca.Function:
    """(q, mu) -> the dense Hessian of mu . rows(q) in q."""
    q = ca.SX.sym("q", rows.size1_in(0))
    mu = ca.SX.sym("mu", rows.size1_out(0))
    H = ca.densify(ca.hessian(ca.dot(mu, rows(q)), q)[0])
    return ca.Function("node_hess", [q, mu], [H])


def _mid_hess(layout: Any, rows: ca.Function) -> ca.Function:
    """(z0, u, h, sc, mu) -> the dense Hessian in (z0, u, h) of mu . rows at the
    interval's midpoint (``transcription.clearance_samples``' polynomial)."""
    n, order = layout.n, layout.order
    z0, u, h = ca.SX.sym("z0", order * n), ca.SX.sym("u", n), ca.SX.sym("h")
    sc = ca.SX.sym("sc", 4 * n)
    vsc, asc, csc = sc[:n], sc[n : 2 * n], sc[2 * n : 3 * n]
    t = h / 2
    q, v, a = z0[:n], z0[n : 2 * n] * vsc, u * csc
    if order == 2:
        mid = q + t * v + t**2 / 2 * a
    else:
        mid = q + t * v + t**2 / 2 * z0[2 * n :] * asc + t**3 / 6 * a
    mu = ca.SX.sym("mu", rows.size1_out(0))
    var = ca.vertcat(z0, u, h)
    H = ca.densify(ca.hessian(ca.dot(mu, rows(mid)), var)[0])
    return ca.Function("mid_hess", [z0, u, h, sc, mu], [H])


def lagrangian(
    stage_hess: ca.Function,
    layout: Any,
    x: ca.MX,
    p: ca.MX,
    Z: ca.MX,
    U: ca.MX,
    H: ca.MX,
    sc: ca.MX,
    Tref: ca.MX,
    rest: ca.MX,
    counts: dict,
) -> ca.Function:
    """IPOPT's ``hess_lag``: (x, p, lam_f, lam_g) -> the upper triangle of H (module
    docstring), for ``objective="time"``. ``stage_hess``: (z0, z1, u, h, sc, mu) -> the
    dense Hessian of mu . the stage's rows in (z0, z1, u, h)
    (``transcription.stage_hessian``); ``layout``: the NLP's ``transcription.Layout``.
    ``rest``: the rows outside the stages other than the obstacle rows, in g's order
    (``counts``: ``n_tau_end`` final torques, ``n_rest`` rest torques just before the
    obstacle rows; ``n_kin_s`` kinematic rows per stage; ``ng`` rows in all)."""
    K, n, ns = layout.K, layout.n, layout.ns
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", counts["ng"])
    nx = layout.nx
    n_def = ns
    n_tau_s = n * len(layout.torque_thetas)
    n_kin_s = counts["n_kin_s"]
    n_tau = n_tau_s * K + counts["n_tau_end"]
    k = np.arange(K)[:, None]
    # the g rows of each stage, in the stage function's output order
    r_def = k * n_def + np.arange(n_def)
    r_tau = K * n_def + k * n_tau_s + np.arange(n_tau_s)
    r_kin = K * n_def + n_tau + k * n_kin_s + np.arange(n_kin_s)
    rows = np.hstack([r_def, r_tau, r_kin])  # (K, r)
    mu = ca.reshape(lam_g[rows.reshape(-1).tolist()], rows.shape[1], K)
    phase = layout.phase_of_interval()
    s_col = ns * (K + 1) + n * K + phase  # (K,)
    # global index of each stage variable (z0, z1, u, h)
    glob = np.hstack(
        [
            k * ns + np.arange(ns),
            (k + 1) * ns + np.arange(ns),
            ns * (K + 1) + k * n + np.arange(n),
            s_col[:, None],
        ]
    )
    nv = glob.shape[1]
    # the h weight Tref_p / N_p per stage, on the h row and column
    w = Tref / ca.DM(list(layout.intervals))
    wk = w[phase.tolist()]  # (K,)
    stages = stage_hess.map(K, "serial")
    ii, jj = np.meshgrid(np.arange(nv), np.arange(nv), indexing="ij")
    li, lj = ii.reshape(-1), jj.reshape(-1)
    Hs = stages(Z[:, :-1], Z[:, 1:], U, H, sc, mu)  # (nv, nv K)
    # column-major per block: block k's (i, j) nonzero at k nv^2 + j nv + i
    sel, r0, c0 = _triu_scatter(li, lj, glob)
    b, loc = sel // len(li), sel % len(li)
    v = ca.vec(Hs)[(b * nv * nv + lj[loc] * nv + li[loc]).tolist()]
    vals, gr, gc = [_h_weight(v, wk, b, li[loc], lj[loc], nv)], [r0], [c0]
    rows_fn = layout.clearance
    n_pre = K * n_def + n_tau + K * n_kin_s + counts["n_rest"]
    if rows_fn is not None and len(rows_fn):
        m = len(rows_fn)
        held = rows_fn.entries(2 * K + 1)
        lam_c = lam_g[n_pre : n_pre + len(held)]
        if len(held) < (2 * K + 1) * m:  # zero where a row is not held
            scatter = ca.Sparsity.triplet(
                (2 * K + 1) * m, len(held), held.tolist(), list(range(len(held)))
            )
            lam_c = ca.mtimes(ca.DM(scatter, 1.0), lam_c)
        # the multipliers of every (sample, row): column s holds sample s's
        full = ca.reshape(lam_c, m, 2 * K + 1)
        Hn = _node_hess(rows_fn.function).map(K + 1, "serial")(Z[:n, :], full[:, : K + 1])
        gq = np.arange(K + 1)[:, None] * ns + np.arange(n)
        qi, qj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        qi, qj = qi.reshape(-1), qj.reshape(-1)
        sel, r0, c0 = _triu_scatter(qi, qj, gq)
        b, loc = sel // len(qi), sel % len(qi)
        idx = b * n * n + qj[loc] * n + qi[loc]
        vals.append(ca.vec(Hn)[idx.tolist()])
        gr.append(r0)
        gc.append(c0)
        nm = ns + n + 1
        Hm = _mid_hess(layout, rows_fn.function).map(K, "serial")(
            Z[:, :-1], U, H, sc, full[:, K + 1 :]
        )
        gm = np.hstack(
            [k * ns + np.arange(ns), ns * (K + 1) + k * n + np.arange(n), s_col[:, None]]
        )
        mi, mj = np.meshgrid(np.arange(nm), np.arange(nm), indexing="ij")
        mi, mj = mi.reshape(-1), mj.reshape(-1)
        sel, r0, c0 = _triu_scatter(mi, mj, gm)
        b, loc = sel // len(mi), sel % len(mi)
        v = ca.vec(Hm)[(b * nm * nm + mj[loc] * nm + mi[loc]).tolist()]
        vals.append(_h_weight(v, wk, b, mi[loc], mj[loc], nm))
        gr.append(r0)
        gc.append(c0)
    r_all, c_all = np.concatenate(gr), np.concatenate(gc)
    v_all = ca.vertcat(*vals)
    # sum the duplicates: the unique (row, col) pairs, one sparse 0/1 matrix
    key = c_all.astype(np.int64) * nx + r_all
    uniq, inv = np.unique(key, return_inverse=True)
    A = ca.DM(ca.Sparsity.triplet(len(uniq), len(key), inv.tolist(), list(range(len(key)))), 1.0)
    SP = ca.Sparsity.triplet(nx, nx, (uniq % nx).tolist(), (uniq // nx).tolist())
    Hx = ca.MX(SP, ca.mtimes(A, v_all))
    if rest.numel():
        # the final torque (order 3) and the rest torques: CasADi's Hessian
        lam_r = ca.vertcat(
            lam_g[K * n_def + n_tau_s * K : K * n_def + n_tau],
            lam_g[n_pre - counts["n_rest"] : n_pre],
        )
        Hr = ca.hessian(ca.dot(lam_r, rest), x)[0]
        Hx = Hx + ca.triu(Hr)
    return ca.Function(
        "hess_lag", [x, p, lam_f, lam_g], [ca.triu(Hx)], ["x", "p", "lam_f", "lam_g"],
        ["hess_gamma_x_x"],
    )  # fmt: skip
