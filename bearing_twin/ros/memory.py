"""
Give the memory the node has freed back to the system (glibc ``malloc_trim``).

glibc keeps freed heap memory for reuse and returns it to the system only from the top of
a heap. A long-running node frees small blocks everywhere in its heaps (message buffers of
rclpy and DDS, the recorder's MCAP chunks, Python objects), so its RSS creeps up to the
high-water mark of that fragmentation although what it uses stays the same. In 2.5-minute
soaks after the warm-up the Python heap stayed flat (tracemalloc) while RSS crept up by 2 to
3 MB; with ``malloc_trim`` every 5 s it stayed within 0.3 MB for 75 s. (Over 10 minutes on
a loaded machine RSS still grew by 5.5 MB with the trim: docs/reliability.md.)
``malloc_trim(0)`` releases the free pages of every arena: 0.2 ms when there is little to
give back, 22 ms for 74 MB.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import time

TRIM_PERIOD_S = 5.0
"""Steady-clock period of :func:`trim_heap` in the live node, s."""


@functools.lru_cache(maxsize=None)
def _malloc_trim():
    """Return libc's ``malloc_trim``, or None without glibc (musl, macOS: nothing to do)."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6')
        trim = libc.malloc_trim
    except (OSError, AttributeError):
        return None
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int
    return trim


def trim_heap() -> float | None:
    """Release the free heap pages to the system; return the time it took (s), None if n/a."""
    trim = _malloc_trim()
    if trim is None:
        return None
    start = time.perf_counter()
    trim(0)
    return time.perf_counter() - start
