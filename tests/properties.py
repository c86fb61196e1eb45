"""How large the randomised property suites run: ``TRAJDYN_PROPERTY_EXAMPLES`` examples
each (random), or by default a few derandomised ones, so the default run stays fast and
repeatable while a larger run explores."""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

EXAMPLES = int(os.environ.get("TRAJDYN_PROPERTY_EXAMPLES", "0") or 0)


def property_settings(default: int, *checks: HealthCheck) -> settings:
    """``EXAMPLES`` examples (or ``default``, derandomised), no deadline, and the slow
    check (and ``checks``) suppressed: each example plans or simulates."""
    return settings(
        max_examples=EXAMPLES or default,
        deadline=None,
        derandomize=not EXAMPLES,
        suppress_health_check=[HealthCheck.too_slow, *checks],
    )
