"""
LLVM's loop vectorizer, per compiled function: off for the implicit integrator's drivers.

numba optimises each compiled function in an LLVM module of its own, with the function's
callees linked in and inlined, and runs LLVM's loop vectorizer over all of it. The element
loops need the vectorizer (:mod:`.fastmath`: without it RK4 ran 3.2-3.5 x slower). The
implicit integrator's drivers (its steps, the error control, the re-takes, the linear solve's
driver) are large and hold few loops worth vectors, yet the vectorizer runs over each of them
with every callee inlined; their callees' element loops are vectorized already, in the
callees' own modules, and stay so when inlined.

A function marked with :func:`scalar_loops` is therefore optimised without the loop
vectorizer (both numba's function passes and its module passes). On the 2-vCPU VM
(docs/performance.md, "Start-up"), the four set-up jobs on an empty cache compiled in
59.4-63.6 s of CPU against 68.8-76.4 s (LLVM 23.6-25.9 s against 31.1-35.2 s), and the
implicit steps took 0.90-0.98 x the time (RK4: 0.95-1.02 x; paired, medians of 5 rounds).

numba names an LLVM library after the function's qualified name, without its module: the
marked names must be unique among the model's compiled functions (test_model_cache.py checks
this). :func:`install` patches numba's ``CPUCodeLibrary`` once per process; with a numba whose
``CPUCodeLibrary`` lacks the two methods, it leaves numba as it is (every function then
vectorized, as before). The choice changes the compiled code, so it is part of the model's
sources: :mod:`.fastmath` imports this module, and the cache's stamp covers it.
"""

from __future__ import annotations

from typing import Callable, TypeVar

F = TypeVar('F', bound=Callable)

SCALAR_LOOPS: set[str] = set()
"""Qualified names of the functions compiled without LLVM's loop vectorizer."""

_INSTALLED = [False]


def scalar_loops(py_func: F) -> F:
    """Mark a function (put below its ``@nb.njit``) to be compiled without the loop vectorizer."""
    SCALAR_LOOPS.add(py_func.__qualname__)
    return py_func


def install() -> bool:
    """Patch numba's code library to honour :data:`SCALAR_LOOPS`; return whether it is."""
    if _INSTALLED[0]:
        return True
    from numba.core import codegen, config
    lib = getattr(codegen, 'CPUCodeLibrary', None)
    names = ('_optimize_functions', '_optimize_final_module')
    if lib is None or not all(callable(getattr(lib, n, None)) for n in names):
        return False

    def without_vectorizer(method: Callable) -> Callable:
        def run(self, *args, **kwargs):  # noqa: ANN001, ANN202 - numba's own signature
            if self.name not in SCALAR_LOOPS:
                return method(self, *args, **kwargs)
            # numba compiles under its global compiler lock: one library at a time
            was = config.LOOP_VECTORIZE
            config.LOOP_VECTORIZE = 0
            try:
                return method(self, *args, **kwargs)
            finally:
                config.LOOP_VECTORIZE = was
        run.__wrapped__ = method
        return run

    for name in names:
        setattr(lib, name, without_vectorizer(getattr(lib, name)))
    _INSTALLED[0] = True
    return True
