"""
A ROS domain ID for a private run: the tests, ``bearing-twin soak`` and ``bench-node``.

Each such run talks to its own twin_node processes over DDS; a domain of its own keeps the
runs on one host (two test workers, a soak beside a bench) from hearing each other. The ID is
drawn at random from ``BEARING_TWIN_DOMAIN_RANGE`` (``LO-HI``, inclusive), or from
:data:`DEFAULT_RANGE`. The test suite's conftest gives each pytest-xdist worker a range of its
own, so that two workers never share a domain.
"""

from __future__ import annotations

import os
import random

DEFAULT_RANGE = (50, 230)
"""Domain IDs a private run draws from (ROS 2 allows 0-232 on Linux; 0 is the default)."""

ENV = 'BEARING_TWIN_DOMAIN_RANGE'


def domain_range() -> tuple[int, int]:
    """Return the inclusive range of domain IDs from the environment, or the default."""
    text = os.environ.get(ENV, '')
    if not text:
        return DEFAULT_RANGE
    try:
        lo, hi = (int(part) for part in text.split('-'))
    except ValueError:
        raise ValueError(f'{ENV} must be LO-HI (two integers), got {text!r}') from None
    if not 0 <= lo <= hi <= 232:
        raise ValueError(f'{ENV} must lie within 0-232 with LO <= HI, got {text!r}')
    return lo, hi


def private_domain_id(rng: random.Random | None = None) -> int:
    """Return a domain ID drawn at random from :func:`domain_range`."""
    lo, hi = domain_range()
    return (rng or random).randint(lo, hi)
