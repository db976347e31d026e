"""
LLVM's loop vectorizer per compiled function (bearing_twin/model/vectorizer.py).

A function marked ``scalar_loops`` is compiled without the loop vectorizer and an unmarked
one with it (read from the optimised LLVM IR of two small functions compiled here); the
marked names are the model's own and unique, since numba names a library by the function's
qualified name alone.
"""

import collections
import importlib
import pkgutil

import bearing_twin.model as model
from bearing_twin.model import fastmath as fm
from bearing_twin.model import vectorizer
import numba as nb
import numpy as np


def _saxpy(y, x, a):
    for k in range(y.shape[0]):
        y[k] += a * x[k]


def _copy(name, module=__name__):
    """Return a copy of _saxpy named ``name``, of ``module``."""
    code = _saxpy.__code__.replace(co_name=name, co_qualname=name)
    py_func = type(_saxpy)(code, globals(), name)
    py_func.__qualname__ = name
    py_func.__module__ = module
    return py_func


def test_a_marked_function_is_compiled_without_the_loop_vectorizer():
    assert vectorizer.install()
    marked = nb.njit(vectorizer.scalar_loops(_copy('_scalar_saxpy_test')))
    plain = nb.njit(_copy('_vector_saxpy_test'))
    # the same name in another module is another function: vectorized
    namesake = nb.njit(_copy('_scalar_saxpy_test', module='elsewhere'))
    y, x = np.zeros(64), np.ones(64)
    for f in (marked, plain, namesake):
        f(y, x, 2.0)
    assert np.all(y == 6.0)  # all compute the same
    ir = {f: next(iter(f.inspect_llvm().values())) for f in (marked, plain, namesake)}
    assert 'vector.body' in ir[plain]  # LLVM's vectorised loop
    assert 'vector.body' in ir[namesake]
    assert 'vector.body' not in ir[marked]


def test_the_marked_names_are_the_models_and_unique():
    names = collections.Counter()
    for info in pkgutil.iter_modules(model.__path__):
        module = importlib.import_module(f'bearing_twin.model.{info.name}')
        for value in vars(module).values():
            if isinstance(value, nb.core.registry.CPUDispatcher) and \
                    value.__module__ == module.__name__:
                names[value.py_func.__qualname__] += 1
    ours = {n for n in vectorizer.SCALAR_LOOPS if not n.endswith('_saxpy_test')}
    assert ours >= {'_implicit_roller', '_implicit_ball_wide', 'doubled', 'relinearise',
                    'solve'}
    for name in ours:
        assert names[name] == 1, name
    # the element passes keep their SIMD loops
    assert not ours & {'element_pass', 'element_pass_wide', '_rk4_roller', '_rk4_ball_wide'}
    assert fm.scalar_loops is vectorizer.scalar_loops
