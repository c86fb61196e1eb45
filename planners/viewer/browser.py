"""The page in a real browser: headless Chromium driven by Playwright.

The tests and the README's screenshot go through ``open_page``, so what the
tests check is what the picture shows. The browser is the system's Chromium
(Debian's ``chromium`` package), not a build Playwright downloads; as root
Chromium refuses its sandbox, so it runs with ``--no-sandbox`` then (the page
is a local file this package wrote).

Command line (a screenshot of a written page)::

    python -m planners.viewer.browser motion.html docs/motion.png [--time T]
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

VIEWPORT = (1200, 700)


def chromium_path() -> str | None:
    """The Chromium executable: ``$TRAJDYN_CHROMIUM``, else ``chromium`` on the PATH."""
    given = os.environ.get("TRAJDYN_CHROMIUM")
    if given:
        return given if os.path.isfile(given) else None
    return shutil.which("chromium") or shutil.which("chromium-browser")


@dataclass
class PageSession:
    """An open page: the Playwright ``page``, the console errors and uncaught
    exceptions seen so far (``errors``), and ``load_s``, the seconds from the
    start of loading until the page's API answered (``window.trajdyn.ready``)."""

    page: Any
    errors: list[str] = field(default_factory=list)
    load_s: float = float("nan")


@contextmanager
def launch() -> Iterator[Any]:
    """A headless Chromium (a Playwright ``Browser``), closed on exit; one per thread
    at a time (Playwright's synchronous API). Raises ``RuntimeError`` when no
    Chromium is installed."""
    from playwright.sync_api import sync_playwright

    exe = chromium_path()
    if exe is None:
        raise RuntimeError("no Chromium found: install Debian's chromium or set TRAJDYN_CHROMIUM")
    args = ["--no-sandbox"] if hasattr(os, "geteuid") and os.geteuid() == 0 else []
    with sync_playwright() as pw:
        chromium = pw.chromium.launch(executable_path=exe, headless=True, args=args)
        try:
            yield chromium
        finally:
            chromium.close()


@contextmanager
def open_page(
    path: str | os.PathLike,
    *,
    viewport: tuple[int, int] = VIEWPORT,
    chromium: Any = None,
) -> Iterator[PageSession]:
    """Open the page at ``path`` (a file) in headless Chromium (``chromium``, a
    browser from ``launch``, or one of its own); yields a ``PageSession``.

    Raises ``ValueError`` when the file does not exist.
    """
    html = Path(path).resolve()
    if not html.is_file():
        raise ValueError(f"path: no page at {str(html)!r}")
    if chromium is None:
        with launch() as own, open_page(html, viewport=viewport, chromium=own) as session:
            yield session
        return
    page = chromium.new_page(viewport={"width": viewport[0], "height": viewport[1]})
    try:
        session = PageSession(page)
        page.on("console", lambda m: session.errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda exc: session.errors.append(str(exc)))
        start = time.perf_counter()
        page.goto(html.as_uri())
        page.wait_for_function("window.trajdyn && window.trajdyn.ready === true")
        session.load_s = time.perf_counter() - start
        yield session
    finally:
        page.close()


def capture(session: PageSession, png: str | os.PathLike, *, t: float | None = None) -> Path:
    """A PNG of an open page showing time ``t`` (s; default the middle of the
    motion); returns the PNG's path. Raises ``RuntimeError`` if the page logged
    an error."""
    out = Path(png)
    page = session.page
    duration = page.evaluate("trajdyn.duration")
    page.evaluate(f"trajdyn.setTime({float(duration / 2 if t is None else t)!r})")
    if session.errors:
        raise RuntimeError(f"the page logged errors: {session.errors}")
    page.screenshot(path=str(out))
    return out


def screenshot(
    html: str | os.PathLike,
    png: str | os.PathLike,
    *,
    t: float | None = None,
    viewport: tuple[int, int] = VIEWPORT,
) -> Path:
    """``capture`` of the page at ``html`` in a browser of its own."""
    with open_page(html, viewport=viewport) as session:
        return capture(session, png, t=t)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m planners.viewer.browser",
        description="A screenshot of a page written by planners.viewer.write_html.",
    )
    p.add_argument("html", help="the page (e.g. trajdyn-out/motion.html)")
    p.add_argument("png", help="the PNG to write")
    p.add_argument("--time", type=float, default=None, help="time shown (s; default mid-motion)")
    args = p.parse_args(argv)
    out = screenshot(args.html, args.png, t=args.time)
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} KB)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
