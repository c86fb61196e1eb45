"""The layers point one way, the import graph has no cycle, no module hides behind a name.

The graph is read from the source with ``ast``: every ``import x`` and
``from x import y`` at module level or inside a function (and
``importlib.import_module`` of a literal name), between the repo's own packages
(``PACKAGES``); ``if TYPE_CHECKING:`` imports count too (a type that needs
one is a dependency all the same). ``from p import y`` points at the
submodule ``p.y`` when there is one, else at ``p`` itself; importing ``p.q``
is not counted as importing ``p``'s ``__init__`` (that is how a package works,
not a cycle). The one-way layering, lowest first:

    trajdyn (core) < planners < controllers < sweeps, benchmarks < trajdyn.cli

A layer imports only layers below it, and nothing imports ``trajdyn.cli``.
"""

from __future__ import annotations

import ast
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
PACKAGES = ("trajdyn", "planners", "controllers", "sweeps", "benchmarks")

# what each layer must not import (by module-name prefix)
FORBIDDEN = {
    "trajdyn": ("planners", "controllers", "sweeps", "benchmarks", "trajdyn.cli"),
    "planners": ("controllers", "sweeps", "benchmarks", "trajdyn.cli"),
    "controllers": ("sweeps", "benchmarks", "trajdyn.cli"),
    "sweeps": ("trajdyn.cli",),
    "benchmarks": ("trajdyn.cli",),
    "trajdyn.cli": (),
}


def _modules() -> dict[str, pathlib.Path]:
    """Dotted module name -> file, for every module of ``PACKAGES``."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            if "__pycache__" in parts:
                continue
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _own(name: str) -> str | None:
    """The module of ``PACKAGES`` that importing ``name`` runs last, or None (not ours)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imports(module: str, path: pathlib.Path) -> dict[str, int]:
    """The modules of ``PACKAGES`` that ``module`` imports, each with a line that does."""
    is_pkg = path.name == "__init__.py"
    out: dict[str, int] = {}
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        targets = []
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the module's package, up level - 1
                pkg = module.split(".") if is_pkg else module.split(".")[:-1]
                pkg = pkg[: len(pkg) - (node.level - 1)]
                base = ".".join([*pkg, base] if base else pkg)
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                targets.append(sub if sub in MODULES else base)
        elif (
            isinstance(node, ast.Call)
            and getattr(node.func, "attr", getattr(node.func, "id", None))
            in ("import_module", "__import__")
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):  # importlib.import_module("p.m"), __import__("p.m"): an import all the same
            targets = [node.args[0].value]
        for target in targets:
            own = _own(target)
            if own is not None and own != module:
                out.setdefault(own, node.lineno)
    return out


GRAPH = {m: _imports(m, p) for m, p in MODULES.items()}


def _cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(graph)))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _layer(module: str) -> str:
    return "trajdyn.cli" if module.startswith("trajdyn.cli") else module.split(".")[0]


def _file(module: str) -> str:
    return str(MODULES[module].relative_to(ROOT))


def test_the_graph_sees_the_known_edges():
    # the reader itself: edges of every kind it must see, from this repo's code
    assert "trajdyn.newton_euler" in GRAPH["trajdyn.symbolic"]  # from p.m import f
    assert "trajdyn._kernel" in GRAPH["trajdyn.native"]  # from p import submodule
    assert "trajdyn.urdf" in GRAPH["trajdyn.cli"]  # inside a function
    assert _cycles({"a": {"b": 1}, "b": {"c": 1}, "c": {"a": 1}, "d": {"a": 1}}) == [
        ["a", "b", "c"]
    ]


def test_import_graph_is_acyclic():
    problems = []
    for comp in _cycles(GRAPH):
        ties = [
            f"    {_file(a)}:{GRAPH[a][b]} imports {b}"
            for a in comp
            for b in sorted(GRAPH[a])
            if b in comp
        ]
        problems.append(f"cycle of {len(comp)} modules:\n" + "\n".join(ties))
    assert not problems, "\n".join(problems)


def test_layers_point_one_way():
    bad = []
    for module, imported in sorted(GRAPH.items()):
        banned = FORBIDDEN[_layer(module)]
        for target, line in sorted(imported.items()):
            if any(target == b or target.startswith(b + ".") for b in banned):
                bad.append(f"{_file(module)}:{line}: {module} imports {target}")
    assert not bad, "\n".join(bad)


def test_no_module_is_named_like_a_name_its_package_binds():
    # ``import p.f as m`` must give the module p.f, not a function p/__init__ exports as f
    bad = []
    for pkg, path in sorted(MODULES.items()):
        if path.name != "__init__.py":
            continue
        tree = ast.parse(path.read_text(), str(path))
        for node in tree.body:
            names = []
            if isinstance(node, ast.ImportFrom):
                for alias in node.names:
                    base = node.module or ""
                    if node.level:
                        up = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                        base = ".".join([*up, base] if base else up)
                    if f"{base}.{alias.name}" not in MODULES:  # binds an attribute
                        names.append((alias.asname or alias.name, node.lineno))
            elif isinstance(node, ast.FunctionDef | ast.ClassDef):
                names.append((node.name, node.lineno))
            elif isinstance(node, ast.Assign):
                names += [(t.id, node.lineno) for t in node.targets if isinstance(t, ast.Name)]
            for name, line in names:
                if f"{pkg}.{name}" in MODULES:
                    bad.append(
                        f"{_file(pkg)}:{line}: {pkg}.{name} is bound to a function or "
                        f"value, hiding the module {_file(f'{pkg}.{name}')}"
                    )
    assert not bad, "\n".join(bad)


def test_core_modules_do_not_import_planners_or_controllers():
    # at run time too (an import_module or __import__ is not in the graph above)
    core = sorted(
        "trajdyn." + p.stem
        for p in (ROOT / "trajdyn").glob("*.py")
        if p.stem not in ("__init__", "__main__")
    )
    code = (
        "import sys, importlib\n"
        f"for m in {core!r}: importlib.import_module(m)\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
        "('planners', 'controllers', 'sweeps', 'trajdyn.cli', 'matplotlib'))\n"
        "print(bad)\n"
        "sys.exit(1 if bad else 0)\n"
    )
    run = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stdout + run.stderr


def test_nothing_imports_the_command_line():
    # any mention, an import by string included, outside trajdyn/cli
    for path in (p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")):
        rel = path.relative_to(ROOT)
        if rel.parts[:2] == ("trajdyn", "cli"):
            continue
        text = path.read_text()
        assert "trajdyn.cli" not in text.replace('"trajdyn.cli:main"', ""), rel
