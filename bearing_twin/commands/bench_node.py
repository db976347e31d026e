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
import signal
import statistics
import subprocess
import sys
import time

from ..model.inputs import RPM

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


def _cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of a process, s (None where /proc is not available)."""
    try:
        with open(f'/proc/{pid}/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()
    except OSError:
        return None
    ticks = os.sysconf('SC_CLK_TCK')
    return (int(fields[11]) + int(fields[12])) / ticks


def run(args: argparse.Namespace) -> int:
    from ..cli import CommandError
    from ..model.inputs import parse_ramp
    try:
        rpm_a, rpm_b = parse_ramp(args.rpm)
    except ValueError as exc:
        raise CommandError(str(exc).replace('--ramp', '--rpm')) from None
    if not (0.0 < args.chunk <= 1.0 and 0.0 < args.dt <= 1e-3 and args.steps >= 1
            and args.step_period > 2 * args.chunk and 1.0 <= args.rate <= 2000.0
            and args.load >= 0.0):
        raise CommandError('bad arguments: need 0 < chunk <= 1 s, 0 < dt <= 1e-3 s, steps >= 1, '
                           'step period > 2 chunks, 1 <= rate <= 2000 Hz, load >= 0 N')
    try:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import Float64
    except ImportError as exc:
        raise CommandError(f'bench-node needs rclpy ({exc})') from None

    domain = int(os.environ.get('BENCH_ROS_DOMAIN_ID', random.randint(50, 200)))
    ns = f'/bench{os.getpid()}'
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    cmd = [sys.executable, '-m', 'bearing_twin.node', '--ros-args', '-r', f'__ns:={ns}',
           '-p', f'bearing:={args.bearing}', '-p', f'dt:={args.dt!r}',
           '-p', f'chunk_period:={args.chunk!r}', '-p', 'diagnostics_period:=0.5',
           '--log-level', 'warn']
    print(f'bench-node: twin_node on {args.bearing}, dt = {args.dt:g} s, chunk '
          f'{args.chunk * 1e3:g} ms, {args.load:g} N, {args.steps} steps {rpm_a:g} <-> '
          f'{rpm_b:g} rpm (ROS domain {domain})', flush=True)
    proc = subprocess.Popen(cmd, env=env)
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    context = rclpy.Context()
    rclpy.init(context=context, args=[])
    node = rclpy.create_node('bench', namespace=ns, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    speed_pub = node.create_publisher(Float64, 'shaft_speed', 10)
    load_pub = node.create_publisher(Float64, 'radial_load', 10)
    slips: list[tuple[float, float]] = []
    health: list[dict[str, str]] = []
    node.create_subscription(Float64, 'cage_slip',
                             lambda m: slips.append((time.monotonic(), m.data)), 100)

    def on_diag(msg):
        for s in msg.status:
            if s.name == f'{ns}/twin_node: twin health':
                health.append({v.key: v.value for v in s.values})

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
    state = {'speed': rpm_a * RPM}

    def tick():
        speed_pub.publish(Float64(data=state['speed']))
        load_pub.publish(Float64(data=args.load))

    node.create_timer(1.0 / args.rate, tick)

    def spin_for(seconds, until=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if proc.poll() is not None:
                raise CommandError(f'twin_node exited with code {proc.returncode}')
            executor.spin_once(timeout_sec=0.002)
            if until is not None and until():
                return True
        return False

    code = 0
    try:
        if not spin_for(60.0, until=lambda: len(slips) > 50):
            raise CommandError('no output from twin_node within 60 s')
        spin_for(1.0)  # settle at the first speed
        latencies = []
        cpu0, wall0 = _cpu_seconds(proc.pid), time.monotonic()
        for k in range(args.steps):
            before = slips[-1][1]
            state['speed'] = (rpm_b if k % 2 == 0 else rpm_a) * RPM
            t_step = time.monotonic()
            tick()  # the first sample with the new speed leaves now
            n_seen = len(slips)

            def reflected():
                return any(math.isfinite(s) and abs(s - before) > 10.0
                           for _, s in slips[n_seen:])

            if spin_for(args.step_period, until=reflected):
                t_out = next(t for t, s in slips[n_seen:]
                             if math.isfinite(s) and abs(s - before) > 10.0)
                latencies.append(t_out - t_step)
                spin_for(args.step_period - (time.monotonic() - t_step))
        cpu1, wall1 = _cpu_seconds(proc.pid), time.monotonic()
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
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
    print(f'twin_node exit code on SIGINT: {proc.returncode}')
    return code if proc.returncode == 0 else 1
