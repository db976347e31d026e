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
(docs/performance.md, "Start-up"), the four set-up jobs on an empty cache, one process,
compiled in 53.8 s of CPU against 58.7 s (side by side; LLVM 21.6 against 25.0 s), and the
implicit steps took 0.87 (6304) and 0.96 (Harris) x the time, RK4's 0.98-0.99 x (paired,
medians of 7 rounds).

numba names an LLVM library after the function's qualified name alone; a library is taken as
a marked function's own when its name is the function's and its module defines the
function's symbol (module and name, mangled), so a function of the same name elsewhere keeps
the vectorizer. :func:`install` patches numba's ``CPUCodeLibrary`` once per process; with a
numba whose ``CPUCodeLibrary`` lacks the two methods, it leaves numba as it is (every function
then vectorized). The choice changes the compiled code, so it is part of the model's
sources: :mod:`.fastmath` imports this module, and the cache's stamp covers it.
"""

from __future__ import annotations

from typing import Callable, TypeVar

F = TypeVar('F', bound=Callable)

SCALAR_LOOPS: dict[str, set[str]] = {}
"""The functions compiled without LLVM's loop vectorizer: qualified name (numba's name of
the function's library) -> the starts of their LLVM symbols (module and name mangled)."""

_INSTALLED = [False]


def symbol_start(module: str, qualname: str) -> str:
    """Return how numba's LLVM symbols of ``module.qualname`` start (Itanium mangling)."""
    return '_ZN' + ''.join(f'{len(part)}{part}' for part in f'{module}.{qualname}'.split('.'))


def scalar_loops(py_func: F) -> F:
    """Mark a function (put below its ``@nb.njit``) to be compiled without the loop vectorizer."""
    SCALAR_LOOPS.setdefault(py_func.__qualname__, set()).add(
        symbol_start(py_func.__module__, py_func.__qualname__))
    return py_func


def _marked(name: str, module) -> bool:  # noqa: ANN001 - an llvmlite ModuleRef
    """Say whether a library (its name, its LLVM module) is a marked function's own."""
    starts = SCALAR_LOOPS.get(name)
    if not starts:
        return False
    for fn in module.functions:
        for start in starts:
            # a name continues with its ABI tags (B) or ends (E): solve is not solver
            if fn.name.startswith(start) and fn.name[len(start):len(start) + 1] in ('B', 'E'):
                return True
    return False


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
            module = args[0] if args else getattr(self, '_final_module', None)
            if module is None or not _marked(self.name, module):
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
