"""Session set-up shared by every test.

Compiled modules (``trajdyn.native``: a robot's dynamics after ``THRESHOLD``
calls, built in a background thread, and the TOPP-RA passes of ``planners.topp.passes``)
go to ``$TRAJDYN_CACHE``. The suite points it at a temporary folder of its own
before any test runs, so it never writes to the user's ``~/.cache/trajdyn``
nor compiles there in the background; subprocesses (the CLI tests) inherit it.
At the end, builds not yet started are called off (``TRAJDYN_NO_COMPILE``, which
a queued build checks first), the one under way is joined and the folder removed.

``TRAJDYN_TEST_CACHE=DIR`` uses ``DIR`` instead and keeps it, so that repeated
runs load the modules compiled by the last one.

Hypothesis keeps no example database and its other files (its constants cache) go
to the session's temporary folder too, not ``.hypothesis/`` in the checkout: the
default run's suites are derandomised, and a failure prints its example.
"""

from __future__ import annotations

import os
import shutil
import tempfile

import pytest
from hypothesis import settings
from hypothesis.configuration import set_hypothesis_home_dir

settings.register_profile("trajdyn", database=None)
settings.load_profile("trajdyn")

_OWN: list[str] = []  # the temporary folder this session made (removed at the end)


def pytest_configure(config: pytest.Config) -> None:
    scratch = tempfile.mkdtemp(prefix="trajdyn-test-")
    _OWN.append(scratch)
    set_hypothesis_home_dir(os.path.join(scratch, "hypothesis"))
    keep = os.environ.get("TRAJDYN_TEST_CACHE")
    if keep:
        os.environ["TRAJDYN_CACHE"] = keep
        return
    folder = os.path.join(scratch, "cache")
    os.makedirs(folder)
    os.environ["TRAJDYN_CACHE"] = folder


def pytest_unconfigure(config: pytest.Config) -> None:
    from trajdyn import native

    os.environ["TRAJDYN_NO_COMPILE"] = "1"  # the queued builds return at once
    for thread in list(native._THREADS):  # the one still writing into the folder
        thread.join(timeout=120)
    for folder in _OWN:
        shutil.rmtree(folder, ignore_errors=True)
