"""Robust tuning: plant variants around a model and the pick of the gains with the
smallest worst-case tracking error inside the torque limits.

- ``with_payload``, ``scaled``, ``plant_variations(robot, ...)``: named plant
  variants (a payload at the tool, link masses and friction scaled, one at a
  time or every combination);
- ``candidates``, ``integral_twins``: candidate gain sets (``controllers.tune.gains``)
  and their PID twins;
- ``robust(model, trajectory, candidates, ...)``: simulate the trajectory on each
  variant under each candidate (``controllers.simulate``) and pick; a
  ``RobustResult`` with the table, the pick and why.

``controllers.tune`` re-exports all of these (``tune.robust`` as before).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from controllers.tune import Gains, gains
from trajdyn.robot import Robot


def with_payload(robot: Robot, mass: float, point: Any = None) -> Robot:
    """``robot`` carrying a point mass (kg) at ``point`` of the last link's frame.

    ``point`` defaults to the tool point. The last link's mass, centre of mass
    and inertia become those of the link and the payload together.
    """
    if mass < 0:
        raise ValueError(f"mass: expected a non-negative payload, got {mass!r}")
    if mass == 0:
        return robot
    link = robot.links[-1]
    p = np.asarray(robot.tool)[:3, 3] if point is None else np.asarray(point, dtype=float)
    m1, r1 = link.m, np.asarray(link.r)
    m = m1 + mass
    r = (m1 * r1 + mass * p) / m
    d1, d2 = r1 - r, p - r
    I = np.asarray(link.I) + m1 * (d1 @ d1 * np.eye(3) - np.outer(d1, d1))
    I = I + mass * (d2 @ d2 * np.eye(3) - np.outer(d2, d2))
    last = dataclasses.replace(link, m=m, r=tuple(r), I=I, physical=False)
    return robot.with_links([*robot.links[:-1], last])


def scaled(robot: Robot, mass: float = 1.0, friction: float = 1.0) -> Robot:
    """A copy with every link's mass and inertia times ``mass`` and friction times ``friction``."""
    links = [
        dataclasses.replace(
            x,
            m=x.m * mass,
            I=np.asarray(x.I) * mass,
            B=x.B * friction,
            Tc=(x.Tc[0] * friction, x.Tc[1] * friction),
        )
        for x in robot.links
    ]
    return robot.with_links(links)


PAYLOAD_FRACTION = 0.2  # default payload variant: this fraction of the moving links' mass


def default_payload(robot: Robot) -> float:
    """The payload (kg) of the default variant: ``PAYLOAD_FRACTION`` of the moving
    links' mass, so a 0.6 kg arm is tried with 0.12 kg, not with a fixed 1 kg (an
    arm's rated payload, where known, is the better choice: pass it)."""
    return PAYLOAD_FRACTION * float(sum(x.m for x in robot.links))


def plant_variations(
    robot: Robot,
    *,
    payload: float | None = None,
    mass: float = 0.2,
    friction: float = 0.5,
    combine: bool = False,
) -> dict[str, Robot]:
    """Named plant variants around ``robot``.

    ``payload`` (kg) defaults to ``default_payload(robot)``.
    One at a time (default): nominal, ``payload`` kg at the tool, every link
    mass -+``mass`` (a fraction), friction times 1 -+ ``friction``. With
    ``combine=True``, every combination of {0, payload} x {1 - mass, 1, 1 + mass}
    x {1 - friction, 1, 1 + friction}.
    """
    if payload is None:
        payload = default_payload(robot)
    if combine:
        out = {}
        for p, ms, fs in itertools.product(
            (0.0, payload), (1 - mass, 1.0, 1 + mass), (1 - friction, 1.0, 1 + friction)
        ):
            name = f"payload {p:g} kg, mass x{ms:g}, friction x{fs:g}"
            out[name] = with_payload(scaled(robot, ms, fs), p)
        return out
    out = {"nominal": robot}
    if payload > 0:
        out[f"payload {payload:g} kg"] = with_payload(robot, payload)
    if mass > 0:
        out[f"mass -{100 * mass:g}%"] = scaled(robot, mass=1 - mass)
        out[f"mass +{100 * mass:g}%"] = scaled(robot, mass=1 + mass)
    if friction > 0:
        out[f"friction x{1 - friction:g}"] = scaled(robot, friction=1 - friction)
        out[f"friction x{1 + friction:g}"] = scaled(robot, friction=1 + friction)
    return out


def candidates(n: int, wn: Sequence[float], zeta: Sequence[float] = (1.0,)) -> list[Gains]:
    """A grid of uniform candidate gains (every wn with every zeta), without reports."""
    return [gains(n, wn=w, zeta=z, report=False) for w in wn for z in zeta]


def integral_twins(cands: Sequence[Gains], ratio: float = 0.5) -> list[Gains]:
    """For each candidate without integral action, its PID twin: the same ``wn`` and
    ``zeta`` with a third pole at ``ratio * wn`` (``gains(..., integral=True)``);
    candidates that already have one are kept as they are."""
    if not (math.isfinite(ratio) and ratio > 0):
        raise ValueError(f"ratio: expected a positive number, got {ratio!r}")
    return [
        c
        if c.integral
        else gains(
            c.Kp.size,
            wn=c.wn,
            zeta=c.zeta,
            integral=True,
            integral_pole=ratio * c.wn,
            report=False,
            damping=c.damping,
        )
        for c in cands
    ]


@dataclass
class RobustResult:
    """The table of a robust tuning run and its pick.

    ``rows``: one dict per (candidate, variant): ``candidate``, ``wn``, ``zeta``
    (first joint's, for uniform candidates), ``variant``, ``max_error``,
    ``rms_error`` (rad, all joints), ``peak_torque_utilisation``,
    ``saturated_periods``, ``fallbacks``, ``diverged`` (a diverged run has
    infinite errors and never counts as a result), ``integral`` (the
    candidate has integral action), ``end_error`` (rad, all joints, at the
    last period). ``summary``: per
    candidate, the worst case over the variants, ``diverged`` (how many of its
    runs did) and ``feasible`` (no run diverged, none exceeded a torque limit
    and, with a bound, every max error within ``max_error``). ``best``: the
    index of the pick (smallest worst-case max error among the feasible; when
    none is, the least saturated, then smallest error, among the candidates
    with no diverged run), ``gains``: its ``Gains``; ``max_error``: the bound
    (rad, m for prismatic joints; None: none); ``reason``: why no candidate is
    feasible ("" when one is). ``integral``: whether the pick has integral
    action; ``integral_note``: with ``robust(..., integral="auto")``, which of
    PD and PID won and by how much, else "".
    """

    rows: list
    summary: list
    best: int
    gains: Gains
    feasible: bool
    max_error: float | None = None
    reason: str = ""
    integral: bool = False
    integral_note: str = ""

    def table(self) -> str:
        head = f"{'cand':>4} {'wn':>7} {'zeta':>5} {'I':>1}  {'variant':<28} {'max err':>9} "
        head += f"{'end err':>9} {'rms err':>9} {'util':>5} {'sat':>4}"
        lines = [head]
        for r in self.rows:
            lines.append(
                f"{r['candidate']:>4} {r['wn']:>7.3g} {r['zeta']:>5.2f} "
                f"{'I' if r.get('integral') else '-':>1}  {r['variant']:<28.28} "
                f"{r['max_error']:>9.2e} {r.get('end_error', math.nan):>9.2e} "
                f"{r['rms_error']:>9.2e} "
                f"{r['peak_torque_utilisation']:>5.2f} {r['saturated_periods']:>4}"
            )
        lines.append("")
        lines.append(
            f"{'cand':>4} {'wn':>7} {'zeta':>5} {'I':>1}  worst max err  worst end err  "
            "worst util  diverged  feasible"
        )
        for s in self.summary:
            mark = "  <- best" if s["candidate"] == self.best and self.usable else ""
            lines.append(
                f"{s['candidate']:>4} {s['wn']:>7.3g} {s['zeta']:>5.2f} "
                f"{'I' if s.get('integral') else '-':>1}  "
                f"{s['worst_max_error']:>13.2e}  {s.get('worst_end_error', math.nan):>13.2e}  "
                f"{s['worst_utilisation']:>10.2f}  "
                f"{s.get('diverged', 0):>8}  {s['feasible']!s:>8}{mark}"
            )
        bound = "" if self.max_error is None else f", max error <= {self.max_error:g}"
        lines.append(f"feasible: no run diverged, torque inside the limits{bound}")
        lines.append("(I: integral action)")
        if self.integral_note:
            lines.append(self.integral_note)
        return "\n".join(lines)

    @property
    def usable(self) -> bool:
        """Whether some candidate ran every plant without diverging."""
        return any(s.get("diverged", 0) == 0 for s in self.summary)


class TuningError(ValueError):
    """No candidate is usable: every one diverged on some plant. ``result``: the
    ``RobustResult`` with every run (its ``reason`` says which diverged where)."""

    def __init__(self, message: str, result: RobustResult) -> None:
        super().__init__(message)
        self.result = result


def _pick(summary: list, rows: list, max_error: float | None) -> tuple[int, str]:
    """(index of the pick, why no candidate is feasible, or "") over ``summary``.

    Candidates with a diverged run are never picked; -1 when every one has one.
    """
    feasible = [s for s in summary if s["feasible"]]
    if feasible:
        return min(feasible, key=lambda s: s["worst_max_error"])["candidate"], ""
    ran = [s for s in summary if s["diverged"] == 0]
    if not ran:
        div = [r for r in rows if r["diverged"]]
        where = "; ".join(f"cand {r['candidate']} on '{r['variant']}'" for r in div[:4])
        more = f" and {len(div) - 4} more" if len(div) > 4 else ""
        return -1, (
            f"every candidate's closed loop diverged on some plant ({len(div)} of "
            f"{len(rows)} runs: {where}{more}): the simulation left the finite numbers, so "
            "no run is a result; try lower gains (--wn, --scales), a shorter --dt, or check "
            "the model (stiff damping on a light link)"
        )
    why = []
    if any(s["saturated_periods"] for s in ran):
        why.append("the torque saturated")
    if max_error is not None and any(s["worst_max_error"] > max_error for s in ran):
        best_err = min(s["worst_max_error"] for s in ran)
        why.append(f"the worst-case error exceeds the bound {max_error:g} (best {best_err:.3g})")
    if any(s["diverged"] for s in summary):
        why.append("some candidates diverged")
    pick = min(ran, key=lambda s: (s["saturated_periods"], s["worst_max_error"]))["candidate"]
    return pick, "no candidate is feasible: " + "; ".join(why)


ControllerFactory = Callable[[Robot, np.ndarray, np.ndarray], Any]


def robust(
    model: Robot,
    trajectory: Any,
    candidates: Sequence[Any],
    *,
    variants: dict[str, Any] | None = None,
    controller: str | ControllerFactory = "computed_torque",
    dt: float = 1e-3,
    tau_max: Any = None,
    t_final: float | None = None,
    noise: Any = None,
    disturbance: Any = None,
    seed: int | None = 0,
    max_error: float | None = None,
    integral: bool | str = False,
    integral_ratio: float = 0.5,
) -> RobustResult:
    """Pick the gains with the smallest worst-case tracking error inside the torque limits.

    ``model``: the controller's model; ``trajectory``: the planned motion;
    ``candidates``: ``Gains`` or ``(Kp, Kd)`` pairs; ``variants``: named plants,
    ``trajdyn.Robot`` or ``controllers.plant.Plant`` (e.g.
    ``controllers.mujoco.variations``; default ``plant_variations(model)``);
    ``controller``: ``"computed_torque"``,
    ``"joint_qp"``, ``"pd_gravity"`` (gains times diag M at the start, the
    model's friction as a feedforward from the reference) or a
    factory ``f(model, Kp, Kd) -> Controller``; ``dt``: control period;
    ``tau_max``: the actuators' limits (default each plant's); ``noise``,
    ``disturbance``, ``seed``: as for ``simulate`` (the same noise sequence for
    every run); ``max_error``: a candidate is feasible only if every run's max
    tracking error is within it (rad, m for prismatic joints; None: no bound).
    Each candidate runs ``simulate`` on each variant. Raises ``TuningError``
    when every candidate diverged on some plant (nothing to pick).

    ``integral``: ``False`` (default) runs the candidates as given (a ``Gains``
    with ``Ki`` has integral action); ``True`` replaces each PD candidate by its
    PID twin (``integral_twins`` with ``integral_ratio``); ``"auto"`` runs both,
    so the pick says whether integral action wins on this plant set. A factory
    is called ``f(model, Kp, Kd, Ki)`` for a candidate with integral action.
    """
    from controllers.qp import JointQP
    from controllers.simulate import simulate
    from controllers.torque import ComputedTorque, PDGravity

    if not candidates:
        raise ValueError("candidates: expected at least one candidate")
    variants = plant_variations(model) if variants is None else dict(variants)
    if not variants:
        raise ValueError("variants: expected at least one plant")
    if max_error is not None and not (math.isfinite(max_error) and max_error > 0):
        raise ValueError(f"max_error: expected a positive bound, got {max_error!r}")
    if callable(controller):
        factory = controller
    elif controller == "computed_torque":
        factory = lambda m, kp, kd, ki=None: ComputedTorque(  # noqa: E731
            m, kp, kd, Ki=ki, dt=dt, tau_max=tau_max
        )
    elif controller == "joint_qp":
        factory = lambda m, kp, kd, ki=None: JointQP(m, kp, kd, dt, Ki=ki, tau_max=tau_max)  # noqa: E731
    elif controller == "pd_gravity":
        from trajdyn.dynamics import inertia

        Mdiag = np.diag(inertia(model, trajectory.sample(0.0)[0]))
        factory = lambda m, kp, kd, ki=None: PDGravity(  # noqa: E731
            m,
            Mdiag * kp,
            Mdiag * kd,
            Ki=None if ki is None else Mdiag * ki,
            dt=dt,
            friction="reference",
        )
    else:
        raise ValueError(f"controller: unknown {controller!r}")
    cands = []
    for c in candidates:
        if isinstance(c, Gains):
            cands.append(c)
        else:
            kp, kd = c
            kp = np.broadcast_to(np.asarray(kp, float), (model.n,)).copy()
            kd = np.broadcast_to(np.asarray(kd, float), (model.n,)).copy()
            cands.append(Gains(kp, kd, np.sqrt(np.abs(kp)), kd / (2 * np.sqrt(np.abs(kp)))))
    if integral not in (False, True, "auto"):
        raise ValueError(f"integral: expected False, True or 'auto', got {integral!r}")
    if integral is True:
        cands = integral_twins(cands, integral_ratio)
    elif integral == "auto":
        twins = integral_twins(cands, integral_ratio)
        cands = cands + [c for c in twins if not any(c is d for d in cands)]
    rows, summary = [], []
    for i, g in enumerate(cands):
        worst_err, worst_util, ok = 0.0, 0.0, True
        for name, plant in variants.items():
            res = simulate(
                plant,
                factory(model, g.Kp, g.Kd, g.Ki) if g.integral else factory(model, g.Kp, g.Kd),
                trajectory,
                dt,
                t_final=t_final,
                tau_max=tau_max,
                noise=noise,
                disturbance=disturbance,
                seed=seed,
            )
            s = res.stats
            util = s["max_torque_utilisation"]
            util = float("nan") if util is None else util
            rows.append(
                {
                    "candidate": i,
                    "wn": float(g.wn[0]),
                    "zeta": float(g.zeta[0]),
                    "variant": name,
                    "max_error": s["max_error_all"] if not s["diverged"] else math.inf,
                    "rms_error": s["rms_error_all"] if not s["diverged"] else math.inf,
                    "peak_torque_utilisation": util,
                    "saturated_periods": s["saturated_periods"],
                    "fallbacks": s["fallbacks"],
                    "diverged": s["diverged"],
                    "integral": g.integral,
                    "end_error": float(np.abs(res.error[-1]).max())
                    if not s["diverged"]
                    else math.inf,
                }
            )
            worst_err = max(worst_err, rows[-1]["max_error"])
            worst_util = max(worst_util, util) if math.isfinite(util) else worst_util
            ok = ok and not s["diverged"] and s["saturated_periods"] == 0
            ok = ok and (max_error is None or rows[-1]["max_error"] <= max_error)
        summary.append(
            {
                "candidate": i,
                "wn": float(g.wn[0]),
                "zeta": float(g.zeta[0]),
                "worst_max_error": worst_err,
                "worst_utilisation": worst_util,
                "saturated_periods": sum(
                    r["saturated_periods"] for r in rows if r["candidate"] == i
                ),
                "diverged": sum(1 for r in rows if r["candidate"] == i and r["diverged"]),
                "feasible": ok,
                "integral": g.integral,
                "worst_end_error": max(r["end_error"] for r in rows if r["candidate"] == i),
            }
        )
    best, reason = _pick(summary, rows, max_error)
    result = RobustResult(
        rows=rows,
        summary=summary,
        best=best,
        gains=cands[best],
        feasible=not reason,
        max_error=max_error,
        reason=reason,
        integral=cands[best].integral,
        integral_note=_integral_note(summary, best) if integral == "auto" and best >= 0 else "",
    )
    if best < 0:
        raise TuningError(reason, result)
    return result


def _integral_note(summary: list, best: int) -> str:
    """Which of PD and PID won a ``robust(..., integral="auto")`` run, in one line."""

    def top(flag: bool) -> dict | None:
        rows = [s for s in summary if s["integral"] == flag]
        ok = [s for s in rows if s["feasible"]] or rows
        return min(ok, key=lambda s: s["worst_max_error"]) if ok else None

    pid, pd = top(True), top(False)
    on = summary[best]["integral"]
    head = f"integral action: {'on' if on else 'off'}"
    if pid is None or pd is None:
        return head
    return (
        f"{head} ({'PID' if on else 'PD'} won on this plant set: best PID worst max error "
        f"{pid['worst_max_error']:.3e} rad, worst end error {pid['worst_end_error']:.3e}; "
        f"best PD {pd['worst_max_error']:.3e}, {pd['worst_end_error']:.3e})"
    )
