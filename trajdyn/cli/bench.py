"""``trajdyn bench``: the benchmark suite (``benchmarks/``), results.json, a Markdown
report and log-log plots of per-state time against batch size."""

from __future__ import annotations

import importlib
import inspect
import json
import os
import platform
import time
from typing import Any

from trajdyn.cli import _common as c

SUITE = ("rne", "planning", "control")
PEER_LABELS = {
    "trajdyn": "trajdyn.rne (batched)",
    "pin_cpp": "Pinocchio C++ batch",
    "pin_loop": "pin.rnea, Python loop",
}
PLANNING_PEERS = {
    "trajdyn_s": "planners.time_optimal",
    "toppra_pin_s": "toppra + pin.rnea callback",
    "toppra_rne_s": "toppra + trajdyn.rne callback",
}
EXAMPLE = """examples:
  trajdyn bench --quick                 # a minute or two
  trajdyn bench --only rne --out bench-out
"""


BENCH_TEXT = """\
run the benchmarks (rne, planning, control); results.json, report.md, plots

Run the benchmark suite: batched inverse dynamics against Pinocchio (rne), the
planners (planning) and the controllers per control period (control), each beside
its peers in the same run. Writes results.json, report.md (the tables, ratios
included) and bench_<name>.png (time per state against batch size, log-log) into
--out. A benchmark module that is not there is skipped with a note.
"""


def add_parser(sub: Any) -> None:
    p = c.add_command(sub, "bench", BENCH_TEXT, EXAMPLE)
    p.add_argument(
        "--quick", action="store_true", help="small sizes and short budgets (a minute or two)"
    )
    p.add_argument(
        "--only",
        action="append",
        choices=SUITE,
        metavar="NAME",
        help=f"run only this benchmark ({', '.join(SUITE)}); repeatable",
    )
    p.add_argument("--no-jit", action="store_true", help="control: skip the compiled [jit] rows")
    p.add_argument(
        "--sizes",
        default=None,
        metavar="N,N,...",
        help="batch sizes, for the benchmarks that take them (rne)",
    )
    p.add_argument(
        "--gridpoints",
        default=None,
        metavar="N,N,...",
        help="path gridpoints, for the benchmarks that take them (planning)",
    )
    p.add_argument(
        "--repeats",
        type=int,
        default=None,
        metavar="N",
        help="best of N, for the benchmarks that take it (planning)",
    )
    p.add_argument(
        "--no-others",
        action="store_true",
        help="planning: time time_optimal only (skip the jerk_limited and optimal timings)",
    )
    p.add_argument(
        "--periods",
        type=int,
        default=None,
        metavar="N",
        help="control periods per controller, for the benchmarks that take them (control)",
    )
    p.add_argument(
        "--out",
        default="trajdyn-out/bench",
        metavar="DIR",
        help="output folder (default %(default)s)",
    )
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _load(name: str) -> tuple[Any, str | None]:
    """The benchmark module, or None and why it is skipped."""
    full = f"benchmarks.{name}"
    try:
        return importlib.import_module(full), None
    except ModuleNotFoundError as exc:
        if exc.name in (full, "benchmarks"):
            return None, f"benchmarks/{name}.py is not there (yet)"
        raise


def _kwargs(fn: Any, args: Any, bar: Any, label: str) -> dict:
    params = inspect.signature(fn).parameters
    kw: dict = {"quick": bool(args.quick)}
    if "progress" in params:
        kw["progress"] = lambda s: bar.set_postfix_str(str(s)[:60])
    if "jit" in params and args.no_jit:
        kw["jit"] = False
    if "sizes" in params and args.sizes:
        kw["sizes"] = _sizes(args.sizes, "--sizes")
    if "gridpoints" in params and args.gridpoints:
        kw["gridpoints"] = _sizes(args.gridpoints, "--gridpoints")
    if "repeats" in params and args.repeats is not None:
        if args.repeats < 1:
            raise c.UserError(f"--repeats: expected a positive number, got {args.repeats}")
        kw["repeats"] = args.repeats
    if "others" in params and args.no_others:
        kw["others"] = False
    if "periods" in params and args.periods is not None:
        if args.periods < 1:
            raise c.UserError(f"--periods: expected a positive number, got {args.periods}")
        kw["periods"] = args.periods
    del label
    return kw


def _sizes(text: str, flag: str) -> tuple[int, ...]:
    try:
        vals = tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise c.UserError(
            f"{flag}: expected whole numbers separated by commas, got {text!r}"
        ) from None
    if not vals or min(vals) < 1:
        raise c.UserError(f"{flag}: expected positive numbers, got {text!r}")
    return vals


def series(name: str, result: dict) -> tuple[dict, str, str]:
    """Log-log plot data of a benchmark result: ``{robot: {peer: (x list, y list)}}``
    with the axis labels; empty where the result has none.

    rne: ``robots[name]["batch"]`` rows (``N``, ``*_us``) -> time per state against
    batch size. planning: ``time_optimal`` rows (``gridpoints``, ``*_s``) -> time per
    plan against gridpoints.
    """
    out: dict = {}
    if name == "planning":
        for row in result.get("time_optimal") or []:
            peers = out.setdefault(row["robot"], {})
            for key, label in PLANNING_PEERS.items():
                if key in row:
                    xs, ys = peers.setdefault(label, ([], []))
                    xs.append(row["gridpoints"])
                    ys.append(row[key] * 1e3)
        return out, "gridpoints", "time per plan [ms]"
    for robot, r in (result.get("robots") or {}).items():
        rows = r.get("batch") if isinstance(r, dict) else None
        if not rows or not all(isinstance(x, dict) and "N" in x for x in rows):
            continue
        peers = [k for k in rows[0] if k.endswith("_us")]
        out[robot] = {
            PEER_LABELS.get(p.removesuffix("_us"), p.removesuffix("_us")): (
                [x["N"] for x in rows],
                [x[p] for x in rows],
            )
            for p in peers
        }
    return out, "batch size N [states]", "time per state [us]"


def run(args: Any) -> int:
    names = list(dict.fromkeys(args.only or SUITE))
    for flag in ("sizes", "gridpoints"):
        if getattr(args, flag):
            _sizes(getattr(args, flag), f"--{flag}")
    out = c.out_dir(args.out)
    results: dict = {
        "quick": bool(args.quick),
        "python": platform.python_version(),
        "machine": platform.machine(),
        "benchmarks": {},
    }
    md = [
        "# trajdyn benchmarks",
        "",
        f"`trajdyn bench{' --quick' if args.quick else ''}` on {platform.machine()}, "
        f"Python {platform.python_version()}.",
        "",
    ]
    pngs = []
    t_all = time.perf_counter()
    with c.progress(len(names), "trajdyn bench", args.quiet) as bar:
        for name in names:
            bar.set_postfix_str(name)
            mod, why = _load(name)
            md += [f"## {name}", ""]
            if mod is None:
                c.note(f"trajdyn bench: skipping {name}: {why}", args.quiet)
                results["benchmarks"][name] = {"skipped": why}
                md += [f"Skipped: {why}.", ""]
                bar.update()
                continue
            t0 = time.perf_counter()
            res = mod.run(**_kwargs(mod.run, args, bar, name))
            wall = time.perf_counter() - t0
            res = dict(res)
            res.setdefault("wall_s", wall)
            results["benchmarks"][name] = res
            doc = (mod.__doc__ or "").strip().split("\n\n")[0]
            if doc:
                md += [doc, ""]
            text = mod.table(res) if hasattr(mod, "table") else json.dumps(res, indent=1)
            if text.lstrip().startswith("|"):
                md += [text, ""]
            else:
                md += ["```", text, "```", ""]
            md += [f"({wall:.1f} s)", ""]
            data, xlabel, ylabel = series(name, res)
            if data:
                from trajdyn.cli import plots

                png = os.path.join(out, f"bench_{name}.png")
                title = f"{name}: {ylabel.split(' [')[0]} against {xlabel.split(' [')[0]}"
                plots.bench_figure(data, png, title=title, xlabel=xlabel, ylabel=ylabel)
                pngs.append(png)
                md += [f"![{name}](bench_{name}.png)", ""]
            bar.update()
    results["wall_s"] = time.perf_counter() - t_all
    c.write_json(os.path.join(out, "results.json"), results)
    with open(os.path.join(out, "report.md"), "w", encoding="utf-8") as fh:
        fh.write("\n".join(md).rstrip() + "\n")
    print("\n".join(md))
    files = [os.path.join(out, "results.json"), os.path.join(out, "report.md"), *pngs]
    print(f"total {results['wall_s']:.1f} s; wrote " + ", ".join(files))
    return 0
