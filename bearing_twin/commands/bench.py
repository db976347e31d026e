"""
``bearing-twin bench``: speed of the physics kernel on the paper's 1 s run-up.

For the NTN 6304 (7 balls, dt = 1e-5 s, 1 N) and the Harris 1966 roller bearing (36 rollers,
dt = 5e-6 s, 1000 N), 0 -> 5000 rpm in 1 s from static equilibrium, it prints the real-time
factor (simulated seconds per wall second; median, min and max over the repeats) with the
kernel alone (no outputs) and with outputs at 1000 Hz, the wall time per RK4 step and per
right-hand-side evaluation, and, apart, the time to compile or load the compiled kernel.
The runs of the two modes are interleaved so that a change of machine load hits both.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

import numba as nb
import numpy as np

from ..model import kernel as K
from ..model import preset, Profile, RPM, Twin, TwinConfig

NAME = 'bench'
HELP = "real-time factor of the kernel on the paper's 1 s run-up (6304 and 36-roller bearing)"


@dataclasses.dataclass(frozen=True)
class Case:
    """One benchmark case: a preset at its time step and load."""

    label: str
    bearing: str
    dt: float
    load: float


CASES = (
    Case('NTN 6304, 7 balls', '6304', 1e-5, 1.0),
    Case('Harris 1966, 36 rollers', 'harris1966', 5e-6, 1000.0),
)
RAMP_RPM = 5000.0
RAMP_TIME = 1.0
OUTPUT_RATE = 1000.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--repeats', type=int, default=5,
                   help='timed runs per case and mode (default 5; median, min and max)')
    p.add_argument('--quick', action='store_true',
                   help='a few seconds in all: 0.1 s of the run-up, 3 repeats')


def _rhs_loop_impl(s, p, ds, forces, n):
    for _ in range(n):
        K.rhs(s, 100.0, 1.0, p, ds, forces, False, s[K.IPSIC], 1.0, 0.0)


_rhs_loop = nb.njit(cache=True)(_rhs_loop_impl)


def _warm_up() -> tuple[float, str]:
    """Compile or load from numba's cache everything the runs use; wall time, s."""
    misses = _cache_misses()
    t0 = time.perf_counter()
    speed = Profile.ramp(0.0, RAMP_RPM * RPM, RAMP_TIME)
    for case in CASES:
        twin = Twin(preset(case.bearing), TwinConfig(dt=case.dt, output_rate=OUTPUT_RATE),
                    0.0, case.load)
        twin.advance(2e-3, speed, Profile.constant(case.load), record=True)
        _rhs_ns(twin, 1)
    wall = time.perf_counter() - t0
    return wall, 'compiled' if _cache_misses() > misses else "loaded from numba's cache"


def _cache_misses() -> int:
    return sum(sum(f.stats.cache_misses.values()) for f in (K.rk4_run, K.evaluate, K.rhs))


def _timed_run(twin: Twin, speed: Profile, load: Profile, W: float, duration: float,
               record: bool) -> float:
    twin.reset(0.0, W)
    t0 = time.perf_counter()
    twin.advance(duration, speed, load, record=record)
    return time.perf_counter() - t0


def _rhs_ns(twin: Twin, calls: int) -> float:
    """Wall time of one rhs() call on the twin's state, called from compiled code, ns."""
    s = twin.state.copy()
    ds = np.zeros_like(s)
    forces = np.empty((9, twin.params.N_b))
    _rhs_loop(s, twin._p, ds, forces, 10)
    t0 = time.perf_counter()
    _rhs_loop(s, twin._p, ds, forces, calls)
    return (time.perf_counter() - t0) / calls * 1e9


def _stats(walls: list[float], duration: float) -> str:
    factors = [duration / w for w in walls]
    return (f'{statistics.median(factors):7.2f} x   (min {min(factors):6.2f} x, '
            f'max {max(factors):6.2f} x)')


def run(args: argparse.Namespace) -> int:
    if args.repeats < 1 and not args.quick:
        raise ValueError(f'--repeats must be >= 1, got {args.repeats}')
    repeats = 3 if args.quick else args.repeats
    duration = 0.1 if args.quick else RAMP_TIME
    speed = Profile.ramp(0.0, RAMP_RPM * RPM, RAMP_TIME)
    print(f'bearing-twin bench: run-up 0 -> {RAMP_RPM:g} rpm in {RAMP_TIME:g} s from static '
          f'equilibrium, {duration:g} s simulated per run, {repeats} runs per mode '
          f'(real-time factor = simulated s / wall s; one thread)')
    load_wall, how = _warm_up()
    print(f'kernel {how} in {load_wall:.2f} s (imports excluded; not in the figures below)')
    for case in CASES:
        params = preset(case.bearing)
        load = Profile.constant(case.load)
        twin = Twin(params, TwinConfig(dt=case.dt, output_rate=OUTPUT_RATE), 0.0, case.load)
        walls = {False: [], True: []}
        for _ in range(repeats):
            for record in (False, True):
                walls[record].append(_timed_run(twin, speed, load, case.load, duration, record))
        steps = int(round(duration / case.dt))
        step_ns = statistics.median(walls[False]) / steps * 1e9
        rhs_ns = _rhs_ns(twin, 20000 if args.quick else 200000)
        print()
        print(f'{case.label}: dt = {case.dt:g} s, W = {case.load:g} N, '
              f'{steps} RK4 steps per run')
        print(f'  real-time factor, kernel alone    {_stats(walls[False], duration)}')
        print(f'  real-time factor, outputs 1000 Hz {_stats(walls[True], duration)}')
        print(f'  per RK4 step (kernel alone)       {step_ns:8.0f} ns   '
              f'(per rhs evaluation, step / 4: {step_ns / 4:.0f} ns)')
        print(f'  one rhs() call from compiled code {rhs_ns:8.0f} ns')
    return 0
