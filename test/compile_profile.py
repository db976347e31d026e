"""
Where a cold compile of the model goes: the CPU of each job and the exclusive time per function.

Run as ``NUMBA_CACHE_DIR=$(mktemp -d) python test/compile_profile.py [PRESET INTEGRATOR ...]``
with the environment of ``./dev.sh shell`` (default: the set-up's four jobs, one after the
other in this process, as ``bearing-twin compile`` runs them). It prints the CPU seconds of
each job, the total, the seconds inside LLVM (numba's ``numba:llvm_lock`` events) and the
functions by their exclusive compile time (numba's ``numba:compile`` events, each function's
callees' compiles taken out), with the number of versions compiled. To compare two checkouts,
run one in each at the same time on empty caches of their own: a shared machine's drift then
hits both alike.
"""

from __future__ import annotations

import collections
import sys
import time

from numba.core import event


def main(argv: list[str]) -> int:
    """Compile the jobs of (preset, integrator) pairs and print the profile."""
    pairs = list(zip(argv[0::2], argv[1::2])) or [
        ('6304', 'implicit'), ('harris1966', 'implicit'), ('6304', 'rk4'), ('harris1966', 'rk4')]
    compiles, llvm = event.RecordingListener(), event.RecordingListener()
    event.register('numba:compile', compiles)
    event.register('numba:llvm_lock', llvm)
    from bearing_twin.model import params, twin
    c0 = time.process_time()
    for preset, integrator in pairs:
        c1 = time.process_time()
        twin.prepare(params.preset(preset), twin.TwinConfig(integrator=integrator), say=False)
        print(f'{integrator}/{preset}: {time.process_time() - c1:.1f} s CPU', flush=True)
    total = time.process_time() - c0
    exclusive: dict[str, float] = collections.defaultdict(float)
    versions: collections.Counter = collections.Counter()
    stack: list[list] = []
    for ts, ev in compiles.buffer:
        if ev.is_start:
            stack.append([ev, ts, 0.0])
            continue
        start_ev, start, inner = stack.pop()
        func = getattr(start_ev.data.get('dispatcher'), 'py_func', None)
        name = (f'{func.__module__.rsplit(".", 1)[-1]}.{func.__qualname__}' if func is not None
                else str(start_ev.data.get('dispatcher')))
        exclusive[name] += ts - start - inner
        versions[name] += 1
        if stack:
            stack[-1][2] += ts - start
    in_llvm = 0.0
    for ts, ev in llvm.buffer:
        if ev.is_start:
            began = ts
        else:
            in_llvm += ts - began
    print(f'total {total:.1f} s CPU; in LLVM {in_llvm:.1f} s (wall)')
    for name, s in sorted(exclusive.items(), key=lambda kv: -kv[1])[:25]:
        print(f'{s:8.2f} s  x{versions[name]:<3d} {name}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
