"""
The rclpy part of ``bearing-twin bench-node``: run ``twin_node`` as a child process and feed it.

:func:`measure` starts the node on a private ROS domain, publishes a constant load and a
stepping shaft speed, and returns the raw figures (CPU time, step latencies, the node's own
health values); the command (:mod:`bearing_twin.commands.bench_node`) judges and prints them.
"""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64


class BenchError(ValueError):
    """The bench could not measure (the node exited, or sent nothing): one line."""


@dataclasses.dataclass
class Measurement:
    """Raw figures of one bench run (CPU seconds of the child, None without /proc)."""

    cpu0: float | None
    cpu1: float | None
    wall0: float
    wall1: float
    latencies: list
    health: list
    returncode: int


def _cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of a process, s (None where /proc is not available)."""
    try:
        with open(f'/proc/{pid}/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()
    except OSError:
        return None
    ticks = os.sysconf('SC_CLK_TCK')
    return (int(fields[11]) + int(fields[12])) / ticks


def measure(bearing: str, dt: float, chunk: float, load: float, speed_a: float,
            speed_b: float, steps: int, step_period: float, rate: float,
            domain: int) -> Measurement:
    """Run the bench on ROS domain ``domain``: speeds in rad/s (see the module docstring)."""
    ns = f'/bench{os.getpid()}'
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    cmd = [sys.executable, '-m', 'bearing_twin.ros.twin_node', '--ros-args', '-r',
           f'__ns:={ns}',
           '-p', f'bearing:={bearing}', '-p', f'dt:={dt!r}',
           '-p', f'chunk_period:={chunk!r}', '-p', 'diagnostics_period:=0.5',
           '--log-level', 'warn']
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
    state = {'speed': speed_a}

    def tick():
        speed_pub.publish(Float64(data=state['speed']))
        load_pub.publish(Float64(data=load))

    node.create_timer(1.0 / rate, tick)

    def spin_for(seconds, until=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if proc.poll() is not None:
                raise BenchError(f'twin_node exited with code {proc.returncode}')
            executor.spin_once(timeout_sec=0.002)
            if until is not None and until():
                return True
        return False

    try:
        if not spin_for(60.0, until=lambda: len(slips) > 50):
            raise BenchError('no output from twin_node within 60 s')
        spin_for(1.0)  # settle at the first speed
        latencies = []
        cpu0, wall0 = _cpu_seconds(proc.pid), time.monotonic()
        for k in range(steps):
            before = slips[-1][1]
            state['speed'] = (speed_b if k % 2 == 0 else speed_a)
            t_step = time.monotonic()
            tick()  # the first sample with the new speed leaves now
            n_seen = len(slips)

            def reflected():
                return any(math.isfinite(s) and abs(s - before) > 10.0
                           for _, s in slips[n_seen:])

            if spin_for(step_period, until=reflected):
                t_out = next(t for t, s in slips[n_seen:]
                             if math.isfinite(s) and abs(s - before) > 10.0)
                latencies.append(t_out - t_step)
                spin_for(step_period - (time.monotonic() - t_step))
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
    return Measurement(cpu0, cpu1, wall0, wall1, latencies, health, proc.returncode)
