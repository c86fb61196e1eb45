"""Fixtures shared by the controller tests."""

from __future__ import annotations

import pytest

from controllers import testing


@pytest.fixture(scope="module")
def puma():
    """The Puma 560 the controller tests run on (``controllers.testing.puma``)."""
    return testing.puma()
