"""PNG figures of the CLI (matplotlib's Agg backend: no display needed).

Every panel draws its limits as red dashed lines with the region beyond them
shaded, so a reader sees at a glance that the curves stay inside. Position
panels are scaled to the motion, not to the joint range (a +-360 deg range
would flatten every move): their limits are drawn only when near the motion
and otherwise named as "off scale".
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

_LIMIT = {"color": "tab:red", "linestyle": "--", "linewidth": 1.0}
_SHADE = {"color": "tab:red", "alpha": 0.08, "linewidth": 0}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


NEAR = 0.25  # a position limit is drawn when within this fraction of the motion's span


def _limits(
    ax: Any,
    lo: float | None,
    hi: float | None,
    data: np.ndarray,
    *,
    only_near: bool = False,
    min_span: float = 1e-9,
) -> None:
    """Draw lower/upper limits (None: none) and frame the data and the limits.

    ``only_near``: the axis is scaled to the data (a span of at least
    ``min_span``) and a limit is drawn only when it lies within ``NEAR`` of that
    span from the data; the others are named in a corner note ("off scale").
    """
    finite = data[np.isfinite(data)]
    dmin = float(finite.min()) if finite.size else 0.0
    dmax = float(finite.max()) if finite.size else 0.0
    if dmax - dmin < min_span:
        mid = 0.5 * (dmin + dmax)
        dmin, dmax = mid - min_span / 2, mid + min_span / 2
    ymin, ymax = dmin, dmax
    drawn, off = [], []
    for v in (lo, hi):
        if v is None or not math.isfinite(v):
            continue
        gap = max(dmin - v, v - dmax, 0.0)
        if only_near and gap > NEAR * (dmax - dmin):
            off.append(v)
            continue
        drawn.append(v)
        ax.axhline(v, **_LIMIT)
        ymin, ymax = min(ymin, v), max(ymax, v)
    span = max(ymax - ymin, 1e-9)
    bottom, top = ymin - 0.12 * span, ymax + 0.12 * span
    if hi is not None and hi in drawn:
        ax.axhspan(hi, top, **_SHADE)
    if lo is not None and lo in drawn:
        ax.axhspan(bottom, lo, **_SHADE)
    ax.set_ylim(bottom, top)
    if off:
        ax.text(
            0.02,
            0.97,
            "limit " + ", ".join(f"{v:.4g}" for v in off) + " off scale",
            transform=ax.transAxes,
            fontsize=6,
            color="tab:red",
            va="top",
        )


def _save(fig: Any, path: str) -> None:
    fig.savefig(path, dpi=72, metadata={"Software": None})
    _pyplot().close(fig)


def plan_figure(
    robot: Any,
    traj: Any,
    limits: dict,
    path: str,
    *,
    title: str,
    waypoint_times: list[float] | None = None,
    jerk_limited: bool = True,
    samples: int = 1500,
    tool: dict | None = None,
) -> None:
    """Position, velocity, acceleration, jerk and torque of every joint against time.

    ``limits``: per kind an (n,) list of symmetric bounds (SI); position limits
    come from ``robot.qlim``. ``waypoint_times``: black dots on the position
    panels. Each polynomial piece is sampled at both its ends,
    so jumps (of a time-optimal acceleration) show as vertical steps.
    Revolute joints are drawn in degrees. ``tool`` (``trajdyn.cli.poses.figure_data``):
    a bottom row with the tool speed against time and its limit, and the tool path
    in 3-D with the rows' poses.
    """
    import trajdyn

    plt = _pyplot()
    pieces = len(traj.pp.x) - 1
    t, smp = traj.piece_samples(max(2, math.ceil(samples / pieces) + 1))
    tau = trajdyn.rne(robot, smp.q, smp.qd, smp.qdd)
    n = robot.n
    rev = np.array([link.revolute for link in robot.links])
    k = np.where(rev, 180.0 / math.pi, 1.0)  # rad -> deg for display
    ql = np.asarray(robot.qlim, dtype=float)
    rows = [
        ("position", smp.q * k, "deg", (ql[:, 0] * k, ql[:, 1] * k)),
        ("velocity", smp.qd * k, "deg/s", "velocity"),
        ("acceleration", smp.qdd * k, "deg/s²", "acceleration"),
        ("jerk", smp.jerk * k, "deg/s³", "jerk" if jerk_limited else None),
        ("torque", tau, "N m", "torque"),
    ]
    extra = 0 if tool is None else 1
    fig, axes = plt.subplots(
        len(rows) + extra,
        n,
        figsize=(2.3 * n + 0.6, 8.2 + 2.6 * extra),
        sharex=False,
        squeeze=False,
        gridspec_kw={"height_ratios": [1] * len(rows) + [1.6] * extra},
    )
    if tool is not None:
        _tool_row(fig, axes[-1], tool)
        axes = axes[:-1]
    for ax in axes[:-1].ravel():
        ax.sharex(axes[-1, 0])
        ax.tick_params(labelbottom=False)
    for r, (label, data, unit, lim) in enumerate(rows):
        for j in range(n):
            ax = axes[r, j]
            ax.plot(t, data[:, j], color="tab:blue", linewidth=1.1)
            if isinstance(lim, tuple):
                lo, hi = float(lim[0][j]), float(lim[1][j])
            elif lim is not None and lim in limits:
                scale = 1.0 if label == "torque" else k[j]
                hi = float(limits[lim][j]) * scale
                lo = -hi
            else:
                lo = hi = None
            if label == "position":  # scaled to the motion: limits only when near
                _limits(ax, lo, hi, data[:, j], only_near=True, min_span=1.0 if rev[j] else 0.01)
            else:
                _limits(ax, lo, hi, data[:, j])
            if waypoint_times and label == "position":
                wt = np.asarray(waypoint_times)
                ax.plot(wt, traj.sample(wt).q[:, j] * k[j], "o", color="black", markersize=3)
            if r == 0:
                ax.set_title(robot.joint_names[j], fontsize=9)
            if j == 0:
                unit_l = unit if rev[j] or label == "torque" else unit.replace("deg", "m")
                if lim is None:
                    ax.set_ylabel(f"{label} [{unit_l}]\n(not limited)", fontsize=8)
                else:
                    ax.set_ylabel(f"{label}\n[{unit_l}]", fontsize=8)
            if r == len(rows) - 1:
                ax.set_xlabel("t [s]", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(True, linewidth=0.3)
    fig.suptitle(title + "   (red dashed: limits)", fontsize=10)
    fig.subplots_adjust(left=0.065, right=0.99, bottom=0.06, top=0.93, wspace=0.38, hspace=0.18)
    _save(fig, path)


def _tool_row(fig: Any, row: Any, tool: dict) -> None:
    """The tool's row: its speed against time (left half) and its path in 3-D."""
    gs = row[0].get_gridspec()
    for ax in row:
        ax.remove()
    n = len(row)
    half = max(1, n // 2)
    ax = fig.add_subplot(gs[-1, :half])
    ax.plot(tool["t"], tool["speed"], color="tab:blue", linewidth=1.1)
    lim = tool.get("limit")
    _limits(ax, None, lim, tool["speed"])
    ax.set_ylabel("tool speed\n[m/s]", fontsize=8)
    ax.set_xlabel("t [s]", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, linewidth=0.3)
    ax3 = fig.add_subplot(gs[-1, half:], projection="3d")
    P, W = tool["points"], tool["poses"]
    ax3.plot(P[:, 0], P[:, 1], P[:, 2], color="tab:blue", linewidth=1.1)
    ax3.plot(W[:, 0], W[:, 1], W[:, 2], "o", color="black", markersize=3)
    span = max(float(np.ptp(np.vstack([P, W]), axis=0).max()), 1e-3)
    mid = 0.5 * (np.vstack([P, W]).max(axis=0) + np.vstack([P, W]).min(axis=0))
    for setter, m in zip((ax3.set_xlim, ax3.set_ylim, ax3.set_zlim), mid, strict=True):
        setter(m - 0.55 * span, m + 0.55 * span)
    ax3.set_title("tool path (black: poses) [m]", fontsize=8)
    ax3.tick_params(labelsize=6)


def tune_figure(robot: Any, res: Any, tau_max: np.ndarray, path: str, *, title: str) -> None:
    """Reference against actual, the tracking error, and the applied torque against
    its limits, per joint, for one closed-loop run (``controllers.SimResult``)."""
    plt = _pyplot()
    n = robot.n
    rev = np.array([link.revolute for link in robot.links])
    k = np.where(rev, 180.0 / math.pi, 1.0)
    ok = np.all(np.isfinite(res.q), axis=1)
    t = res.t[ok]
    fig, axes = plt.subplots(3, n, figsize=(2.3 * n + 0.6, 6.0), sharex=True, squeeze=False)
    tt = res.t[:-1]
    for j in range(n):
        ax = axes[0, j]
        ax.plot(t, res.q[ok, j] * k[j], color="tab:orange", linewidth=3.0, alpha=0.6)
        ax.plot(res.t, res.q_ref[:, j] * k[j], color="black", linewidth=0.9)
        ax.set_title(robot.joint_names[j], fontsize=9)
        ax = axes[1, j]
        ax.plot(t, res.error[ok, j] * k[j], color="tab:purple", linewidth=1.0)
        ax = axes[2, j]
        app = res.tau_applied[:, j]
        ax.plot(tt, app, color="tab:blue", linewidth=1.0)
        lim = float(tau_max[j])
        _limits(ax, -lim if math.isfinite(lim) else None, lim if math.isfinite(lim) else None, app)
        for r in range(3):
            axes[r, j].tick_params(labelsize=7)
            axes[r, j].grid(True, linewidth=0.3)
        axes[2, j].set_xlabel("t [s]", fontsize=8)
    axes[0, 0].set_ylabel("position [deg]\nblack: reference\norange: actual", fontsize=8)
    axes[1, 0].set_ylabel("error\nref - actual [deg]", fontsize=8)
    axes[2, 0].set_ylabel("torque [N m]", fontsize=8)
    fig.suptitle(title + "   (red dashed: torque limits)", fontsize=10)
    fig.subplots_adjust(left=0.07, right=0.99, bottom=0.08, top=0.91, wspace=0.38, hspace=0.12)
    _save(fig, path)


def bench_figure(
    series: dict,
    path: str,
    *,
    title: str,
    xlabel: str = "batch size N [states]",
    ylabel: str = "time per state [us]",
) -> None:
    """One log-log panel per robot, one line per peer: ``series[robot][peer] = (x, y)``."""
    plt = _pyplot()
    names = list(series)
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.6), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        for peer, (N, us) in series[name].items():
            ax.loglog(N, us, "o-", markersize=3, linewidth=1.2, label=peer)
        ax.set_title(name, fontsize=10)
        ax.set_xlabel(xlabel, fontsize=8)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(True, which="both", linewidth=0.3)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    _save(fig, path)
