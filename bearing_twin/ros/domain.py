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

DEFAULT_RANGE = (1, 101)
"""Domain IDs a private run draws from. On Linux the ports of domains 102-214 fall in the
kernel's ephemeral range (32768-60999), where another program's connection can hold a port
DDS wants; the ROS 2 documentation ("The ROS_DOMAIN_ID") recommends 0-101. 0 is the default
of every ROS program, left to the user's own nodes."""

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
