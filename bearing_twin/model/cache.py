"""
numba's on-disk cache of the model, made to see every file the compiled code is built from.

numba stamps a cached function with a hash of its own source file only. The integrators inline
functions of laws.py, fastmath.py and kernel.py, so an edit of laws.py alone left
implicit.py's cached integrator running the old law (seen: a test of the Jacobian passed on a
broken Hertz derivative until the cache was cleared). Here every compiled function of this
folder gets, beside numba's own stamp, a hash of all of the folder's ``*.py``: an edit of any
of them compiles the model afresh.

The cache stays where numba keeps it (``__pycache__`` beside the source, or NUMBA_CACHE_DIR),
but under a path with the symbolic links resolved: colcon's ``--symlink-install`` build
imports the package through a link in build/, and numba names a NUMBA_CACHE_DIR or user-wide
cache folder after the path it was imported by, so the nodes and the tests would compile
twice.

:func:`install` must run before the first compiled function of the model is declared
(numba picks a function's cache locator at its decoration); :mod:`.fastmath`, which every
compiled module imports first, calls it.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from numba.core import caching

MODEL_DIR = Path(__file__).resolve().parent
"""The folder of the model's compiled sources (links resolved)."""


def source_digest(folder: Path = MODEL_DIR) -> str:
    """Return the SHA-256 (hex) of the names and bytes of every ``*.py`` in ``folder``."""
    digest = hashlib.sha256()
    for path in sorted(folder.glob('*.py')):
        digest.update(path.name.encode())
        digest.update(b'\0')
        digest.update(path.read_bytes())
        digest.update(b'\0')
    return digest.hexdigest()


_DIGEST = source_digest()


class _ModelSources:
    """Locator mixin: the stamp covers the whole model folder; paths with links resolved."""

    @classmethod
    def from_function(cls, py_func, py_file):
        """Locate the cache of functions defined in the model folder only."""
        if Path(py_file).resolve().parent != MODEL_DIR:
            return None
        return super().from_function(py_func, os.path.realpath(py_file))

    @classmethod
    def get_suitable_cache_subpath(cls, py_file):
        """Name a cache sub-folder after the resolved path (not the path of the import)."""
        return super().get_suitable_cache_subpath(os.path.realpath(py_file))

    def get_source_stamp(self):
        """Return numba's stamp of the function's file with the model folder's digest."""
        return (super().get_source_stamp(), _DIGEST)


class ModelUserProvidedLocator(_ModelSources, caching.UserProvidedCacheLocator):
    """NUMBA_CACHE_DIR, for the model's functions."""


class ModelInTreeLocator(_ModelSources, caching.InTreeCacheLocator):
    """``__pycache__`` beside the source, for the model's functions."""


class ModelUserWideLocator(_ModelSources, caching.UserWideCacheLocator):
    """The user-wide cache folder (source folder not writable), for the model's functions."""


LOCATORS = (ModelUserProvidedLocator, ModelInTreeLocator, ModelUserWideLocator)
"""Tried in this order before numba's own locators (which keep serving other code)."""


def install() -> None:
    """Put :data:`LOCATORS` in front of numba's locators (once per process)."""
    classes = caching.CacheImpl._locator_classes
    if classes[:len(LOCATORS)] != list(LOCATORS):
        classes[:0] = LOCATORS
