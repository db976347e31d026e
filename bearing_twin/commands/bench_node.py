"""
``bearing-twin bench-node``: CPU use and step latency of the live twin node.

Runs ``twin_node`` as a child process (NTN 6304 by default, dt = 1e-5 s, 10 ms chunks) on a
private ROS domain and feeds it over topics: a constant 5 N load and a shaft speed stepping
between two speeds. It measures

- the node's CPU use per second of real time: the child's process CPU time (user +
  system, from /proc/<pid>/stat) over the wall time of the measuring window, in cores;
- the latency from a shaft-speed step (the first sample with the new speed leaving the
  bench) to the first published ``cage_slip`` that reflects it (the kinematic cage speed
  changes at once with the shaft speed while the cage itself cannot follow within a chunk,
  so the slip ratio jumps), median over the steps, in ms and chunk periods.

Goals (issue 3): at most 0.5 core, latency within two chunk periods.
"""

from __future__ import annotations

import argparse
import math
import os
import random
import statistics

from ..model import RPM

NAME = 'bench-node'
HELP = 'measure the live node: CPU per second of real time and shaft-speed step latency'

GOAL_CORES = 0.5
GOAL_CHUNKS = 2.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--bearing', default='6304', help='bearing preset or YAML file (6304)')
    p.add_argument('--dt', type=float, default=1e-5, help='RK4 time step, s (default 1e-5)')
    p.add_argument('--chunk', type=float, default=0.01, help='chunk period, s (default 0.01)')
    p.add_argument('--load', type=float, default=5.0, help='radial load, N (default 5)')
    p.add_argument('--rpm', default='1500:2500',
                   help='the shaft speed steps between these two speeds, rpm (1500:2500)')
    p.add_argument('--steps', type=int, default=8, help='number of speed steps (default 8)')
    p.add_argument('--step-period', type=float, default=0.5,
                   help='time between steps, s (default 0.5)')
    p.add_argument('--rate', type=float, default=200.0,
                   help='publishing rate of the speed and load samples, Hz (default 200)')


def run(args: argparse.Namespace) -> int:
    from .common import CommandError, parse_ramp
    try:
        rpm_a, rpm_b = parse_ramp(args.rpm)
    except CommandError as exc:
        raise CommandError(str(exc).replace('--ramp', '--rpm')) from None
    if not (0.0 < args.chunk <= 1.0 and 0.0 < args.dt <= 1e-3 and args.steps >= 1
            and args.step_period > 2 * args.chunk and 1.0 <= args.rate <= 2000.0
            and args.load >= 0.0):
        raise CommandError('bad arguments: need 0 < chunk <= 1 s, 0 < dt <= 1e-3 s, steps >= 1, '
                           'step period > 2 chunks, 1 <= rate <= 2000 Hz, load >= 0 N')
    try:
        from ..ros.bench_node import measure
    except ImportError as exc:
        raise CommandError(f'bench-node needs rclpy ({exc})') from None
    domain = int(os.environ.get('BENCH_ROS_DOMAIN_ID', random.randint(50, 200)))
    print(f'bench-node: twin_node on {args.bearing}, dt = {args.dt:g} s, chunk '
          f'{args.chunk * 1e3:g} ms, {args.load:g} N, {args.steps} steps {rpm_a:g} <-> '
          f'{rpm_b:g} rpm (ROS domain {domain})', flush=True)
    m = measure(args.bearing, args.dt, args.chunk, args.load, rpm_a * RPM, rpm_b * RPM,
                args.steps, args.step_period, args.rate, domain)
    cpu0, cpu1, wall0, wall1 = m.cpu0, m.cpu1, m.wall0, m.wall1
    latencies, health, returncode = m.latencies, m.health, m.returncode
    code = 0
    period_ms = args.chunk * 1e3
    if cpu0 is not None and cpu1 is not None:
        cores = (cpu1 - cpu0) / (wall1 - wall0)
        verdict = 'meets' if cores <= GOAL_CORES else 'MISSES'
        print(f'CPU: {cores:.3f} core ({cores * 1e3:.0f} ms of CPU per s of real time, over '
              f'{wall1 - wall0:.1f} s; {verdict} the goal of <= {GOAL_CORES} core)')
    else:
        print('CPU: not measured (no /proc on this system)')
    if latencies:
        median = statistics.median(latencies) * 1e3
        verdict = 'meets' if median <= GOAL_CHUNKS * period_ms else 'MISSES'
        print(f'latency shaft-speed step -> first cage_slip reflecting it: median {median:.1f} '
              f'ms = {median / period_ms:.2f} chunk periods (min {min(latencies) * 1e3:.1f} ms, '
              f'max {max(latencies) * 1e3:.1f} ms, {len(latencies)} of {args.steps} steps; '
              f'{verdict} the goal of <= {GOAL_CHUNKS:g} periods = '
              f'{GOAL_CHUNKS * period_ms:g} ms)')
    else:
        print('latency: no step was seen in the outputs')
        code = 1
    if health:
        rtf = [float(h['real_time_factor']) for h in health
               if math.isfinite(float(h['real_time_factor']))]
        compute = [float(h['compute_ms']) for h in health if math.isfinite(float(h['compute_ms']))]
        if rtf and compute:
            print(f'twin_node own figures: compute per chunk median '
                  f'{statistics.median(compute):.2f} ms, real-time factor median '
                  f'{statistics.median(rtf):.1f}, dropped time '
                  f'{health[-1]["dropped_total_s"]} s')
    print(f'twin_node exit code on SIGINT: {returncode}')
    return code if returncode == 0 else 1
