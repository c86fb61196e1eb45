"""The README and docs/*.md, kept true: their examples run, their links and names resolve.

Convention for fenced code blocks in README.md and docs/*.md:

- ```` ```python ````: runs. All such blocks of one file are joined in order into one
  script, run with this interpreter in a temporary folder (so a later block may use
  what an earlier one defined; a block that writes files writes them there). A file's
  first ``python`` block imports what its blocks use.
- ```` ```py ````, ```` ```text ````, ```` ```sh ```` and bare ```` ``` ````: shown,
  never run (``py`` for Python that needs files of the repository or an optional
  extra, e.g. a URDF under tests/data).

Checked besides: every relative link (``[text](path)``, ``![alt](path)``, outside code
blocks) names an existing file, and its ``#anchor`` a heading of that file (GitHub's
slugs); every repository path in inline code (``planners/_reach.c``, globs allowed)
exists; every dotted name of our packages in inline code (``planners.time_optimal``,
``trajdyn.native.build``) imports or resolves as an attribute; the README stays a front
door (at most 220 lines), starts with the two setup commands and shows what
``trajdyn plan`` prints, byte for byte.
"""

from __future__ import annotations

import importlib
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
DOCS = sorted((REPO / "docs").glob("*.md"))
PAGES = [README, *DOCS]
_SCRIPT = Path(sys.executable).with_name("trajdyn")
CMD = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "trajdyn.cli"]

_FENCE = re.compile(r"^```[^\n]*\n.*?^```[ \t]*$", re.S | re.M)
_PACKAGES = ("trajdyn", "planners", "controllers", "sweeps", "benchmarks")
_DOTTED = re.compile(rf"\b((?:{'|'.join(_PACKAGES)})(?:\.[A-Za-z_]\w*)+)")
_REPO_PATH = re.compile(
    r"`((?:trajdyn|planners|controllers|sweeps|benchmarks|tests|examples|docs)/[\w./*-]*)`"
)


def _name(path: Path) -> str:
    return str(path.relative_to(REPO))


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```", text, re.S | re.M)


def _prose(text: str) -> str:
    """The text without its fenced code blocks."""
    return _FENCE.sub("", text)


def _slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to '-'."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    headings = re.findall(r"^#{1,6} (.+)$", _prose(path.read_text()), re.M)
    return {_slug(h) for h in headings}


def _run(code: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run(
        [sys.executable, "-c", code],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        check=False,
    )


# ---------------------------------------------------------------- README


def test_readme_starts_with_the_two_setup_commands():
    text = README.read_text()
    blocks = re.findall(r"```sh\n(.*?)```", text, re.S)
    install = "python3 -m venv .venv && . .venv/bin/activate && pip install . && trajdyn plan"
    tests = (
        'python3 -m venv .venv && . .venv/bin/activate && pip install ".[test]" '
        "&& python -m pytest -q"
    )
    assert blocks[0].strip() == install and blocks[1].strip() == tests
    assert text.index(install) < text.index("## ")  # before any section
    ci = (REPO / ".ci" / "run").read_text()
    assert "python -m pytest -q" in ci and "ruff check ." in ci


def test_readme_python_snippets_run(tmp_path):
    code = "\n".join(_python_blocks(README.read_text()))
    assert "JointQP" in code and "time_optimal" in code
    res = _run(code, tmp_path)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "trajectory.json").is_file()


def test_readme_shows_what_plan_prints(tmp_path):
    """The README's first command, `trajdyn plan`, prints what the README shows."""
    res = subprocess.run(
        [*CMD, "plan", "--out", str(tmp_path), "--no-plot"],  # the plot is not printed
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        env=dict(os.environ, MPLBACKEND="Agg"),
        check=False,
    )
    assert res.returncode == 0, f"exit {res.returncode}\n{res.stdout}\n{res.stderr}"
    text = README.read_text()
    shown = text.split("`trajdyn plan` on the built-in default prints:\n\n```\n", 1)[1]
    shown = shown.split("\nwrote ", 1)[0]
    printed = res.stdout.split("\nwrote ", 1)[0]
    assert printed == shown


def test_readme_is_a_front_door():
    lines = README.read_text().splitlines()
    assert len(lines) <= 220, f"README.md has {len(lines)} lines; move reference to docs/"


# ---------------------------------------------------------------- docs/*.md


_RUNNABLE = [p for p in DOCS if _python_blocks(p.read_text())]


def test_docs_have_runnable_examples():
    assert _RUNNABLE, "no ```python block in docs/*.md: the convention changed?"


@pytest.mark.parametrize("page", _RUNNABLE, ids=_name)
def test_docs_python_blocks_run(page, tmp_path):
    res = _run("\n".join(_python_blocks(page.read_text())), tmp_path)
    assert res.returncode == 0, f"{_name(page)}:\n{res.stderr}"


# ---------------------------------------------------------------- links and names


@pytest.mark.parametrize("page", PAGES, ids=_name)
def test_relative_links_resolve(page):
    bad = []
    for target in re.findall(r"!?\[[^\]]*\]\(([^)\s]+)\)", _prose(page.read_text())):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # https:, mailto: ...
            continue
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists():
            bad.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in _anchors(dest):
            bad.append(f"{target}: no heading #{anchor} in {_name(dest)}")
    assert not bad, f"{_name(page)}: " + "; ".join(bad)


@pytest.mark.parametrize("page", PAGES, ids=_name)
def test_repository_paths_exist(page):
    paths = _REPO_PATH.findall(_prose(page.read_text()))
    missing = [p for p in paths if not any(REPO.glob(p.rstrip("/")))]
    assert not missing, f"{_name(page)} names paths that do not exist: {missing}"


def _resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        module = ".".join(parts[:i])
        try:
            obj = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name is not None and module.startswith(exc.name):
                continue  # this prefix is no module: try a shorter one
            raise  # a module of ours imports a missing dependency
        for attr in parts[i:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


@pytest.mark.parametrize("page", PAGES, ids=_name)
def test_named_modules_and_functions_resolve(page):
    spans = re.findall(r"`([^`\n]+)`", _prose(page.read_text()))
    names = sorted({name for span in spans for name in _DOTTED.findall(span)})
    missing = [name for name in names if not _resolves(name)]
    assert not missing, f"{_name(page)} names what does not exist: {missing}"
