"""
The rclpy part of ``bearing-twin soak``: run ``twin_node`` as a child process and wear it.

:func:`soak` starts the node (stamped inputs: JointState speed, WrenchStamped load; a
simulated ``/clock``; recording on) on a private ROS domain and feeds it for a given wall
time: inputs at 1 kHz each (``rate``), published in batches every 10 ms, that vary within the
envelope, with 1 % of them garbage (:data:`GARBAGE`), and now and then a ``~/reset`` call, a
backwards ``/clock`` jump and a load step. It samples the node's RSS and CPU time once a
minute (from /proc), keeps its last health status from ``/diagnostics``, counts what it
sent, and stops the node with SIGTERM. The command (:mod:`bearing_twin.commands.soak`)
prints the figures and replays the recording.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import time
from typing import Callable

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from .bench_node import stop_process
from ..interface.stamps import NS_PER_S

BATCH_PERIOD_S = 0.01
"""Wall time between two batches of samples (and two /clock messages), s."""

BATCH = 10
"""Samples per input and batch at 1 kHz (the default rate)."""

GARBAGE_SHARE = 0.01
"""Share of the samples replaced by garbage."""

T_START = 1000.0
"""Simulated time of the start, s."""

GARBAGE = ('nan', 'inf', '-inf', '1e308', '1e200', 'subnormal', 'over the limit',
           'stamp 1 h ahead', 'nanosec 4e9', 'stamp zero', 'stamp 1970', 'no velocity',
           'no shaft joint', '1000 joints', 'truncated bytes', 'negative load')
"""The kinds of garbage mixed in (each applies to the inputs it makes sense for)."""


@dataclasses.dataclass
class SoakFigures:
    """What one soak measured (raw; the command judges and prints)."""

    duration_s: float
    rate: float
    restarts: int
    tracebacks: int
    caught: int
    """Exceptions the node caught in a callback and logged ('... failed: ...' at ERROR)."""
    samples: list  # (wall s since start, RSS bytes, CPU s)
    sent: dict
    garbage: collections.Counter
    resets: int
    jumps: int
    load_steps: int
    health: dict
    recordings: list
    log: Path
    returncodes: list


def _proc(pid: int) -> tuple[int, float] | None:
    """(RSS bytes, user + system CPU s) of a process, None without /proc."""
    try:
        with open(f'/proc/{pid}/status') as f:
            rss = next(int(line.split()[1]) * 1024 for line in f if line.startswith('VmRSS:'))
        with open(f'/proc/{pid}/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()
    except (OSError, StopIteration):
        return None
    return rss, (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _time(ns: int) -> Time:
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return Time(sec=int(sec), nanosec=int(nanosec))


class _Feeder:
    """Inputs, clock and faults of a soak (one rclpy node)."""

    def __init__(self, node, ns: str, seed: int, rate: float) -> None:
        self.rng = random.Random(seed)
        self.spacing_ns = int(round(NS_PER_S / rate))
        self.joint_pub = node.create_publisher(JointState, f'{ns}/joint_states',
                                               qos_profile_sensor_data)
        self.wrench_pub = node.create_publisher(WrenchStamped, f'{ns}/radial_load_wrench',
                                                qos_profile_sensor_data)
        self.clock_pub = node.create_publisher(Clock, '/clock', 10)
        self.reset = node.create_client(Trigger, f'{ns}/twin_node/reset')
        self.sent = {'speed': 0, 'load': 0}
        self.garbage: collections.Counter = collections.Counter()
        self.offset_ns = 0  # simulated minus wall, ns (moves back at a clock jump)
        self.load = 500.0
        self.t_ns = 0
        self.last_ns: int | None = None  # stamp of the last sample sent, ns

    def clock(self, wall_s: float) -> int:
        self.t_ns = int(T_START * NS_PER_S) + int(wall_s * NS_PER_S) + self.offset_ns
        self.clock_pub.publish(Clock(clock=_time(self.t_ns)))
        return self.t_ns

    def batch(self, wall_s: float) -> None:
        """Send the samples due: one per input and sample period (simulated), up to the clock."""
        speed = 550.0 + 450.0 * math.sin(2.0 * math.pi * wall_s / 60.0)  # 100..1000 rad/s
        step = self.spacing_ns
        if self.last_ns is None or self.last_ns >= self.t_ns:  # start, or a jump back
            self.last_ns = self.t_ns - step
        n = min((self.t_ns - self.last_ns) // step, 5 * BATCH)  # a few batches late at most
        for k in range(n):
            stamp_ns = self.t_ns - (n - 1 - k) * step
            self._speed(stamp_ns, speed + self.rng.gauss(0.0, 1.0))
            self._load(stamp_ns, self.load + self.rng.gauss(0.0, 5.0))
        if n:
            self.last_ns = self.t_ns

    def _pick(self, allowed: tuple[str, ...]) -> str | None:
        if self.rng.random() >= GARBAGE_SHARE:
            return None
        kind = self.rng.choice(allowed)
        self.garbage[kind] += 1
        return kind

    def _stamp(self, msg, stamp_ns: int, kind: str | None) -> None:
        if kind == 'stamp 1 h ahead':
            stamp_ns += 3600 * NS_PER_S
        elif kind == 'stamp zero':
            stamp_ns = 0
        elif kind == 'stamp 1970':
            stamp_ns = NS_PER_S
        msg.header.stamp = _time(stamp_ns)
        if kind == 'nanosec 4e9':
            msg.header.stamp.nanosec = 4 * NS_PER_S

    def _value(self, value: float, kind: str | None, limit: float) -> float:
        return {'nan': math.nan, 'inf': math.inf, '-inf': -math.inf, '1e308': 1e308,
                '1e200': 1e200, 'subnormal': 5e-324, 'over the limit': 2.0 * limit,
                'negative load': -value}.get(kind, value)

    def _speed(self, stamp_ns: int, value: float) -> None:
        kind = self._pick(GARBAGE[:-1])
        msg = JointState(name=['motor', 'shaft'])
        msg.velocity = [3.0 * value, self._value(value, kind, 1570.8)]
        if kind == 'no velocity':
            msg.velocity = []
        elif kind == 'no shaft joint':
            msg.name = ['motor', 'spindle']
        elif kind == '1000 joints':
            msg.name = [f'j{i}' for i in range(1000)]
        self._stamp(msg, stamp_ns, kind)
        self.sent['speed'] += 1
        self.joint_pub.publish(serialize_message(msg)[:9] if kind == 'truncated bytes'
                               else msg)

    def _load(self, stamp_ns: int, value: float) -> None:
        kind = self._pick(('nan', 'inf', '1e308', '1e200', 'over the limit', 'stamp 1 h ahead',
                           'nanosec 4e9', 'stamp zero', 'stamp 1970', 'truncated bytes',
                           'negative load'))
        msg = WrenchStamped()
        v = self._value(value, kind, 7880.0)
        msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = 0.6 * v, -0.8 * v, 50.0
        self._stamp(msg, stamp_ns, kind)
        self.sent['load'] += 1
        self.wrench_pub.publish(serialize_message(msg)[:9] if kind == 'truncated bytes'
                                else msg)


def soak(duration_s: float, out_dir: Path, fault_period_s: float = 20.0, seed: int = 1,
         domain: int | None = None, sample_period_s: float = 60.0, rate: float = 1000.0,
         say: Callable[[str], None] = print) -> SoakFigures:
    """Run the soak for ``duration_s`` s of wall time, inputs at ``rate`` Hz each."""
    domain = domain if domain is not None else random.randint(50, 200)
    ns = f'/soak{os.getpid()}'
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    out_dir.mkdir(parents=True, exist_ok=True)
    log = out_dir / 'twin_node.log'
    recordings: list[Path] = []
    returncodes: list[int] = []

    def start():
        rec = out_dir / f'recording_{len(recordings)}'
        recordings.append(rec)
        cmd = [sys.executable, '-m', 'bearing_twin.ros.twin_node', '--ros-args', '-r',
               f'__ns:={ns}', '-p', 'use_sim_time:=true', '-p', 'speed_source:=joint_state',
               '-p', 'joint_name:=shaft', '-p', 'load_source:=wrench',
               '-p', f'record_dir:={rec}']
        return subprocess.Popen(cmd, env=env, stdout=logf, stderr=subprocess.STDOUT)

    logf = open(log, 'w')
    proc = start()
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    context = rclpy.Context()
    rclpy.init(context=context, args=[])
    node = rclpy.create_node('soak', namespace=ns, context=context)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(node)
    feed = _Feeder(node, ns, seed, rate)
    health: dict = {}
    name = f'{ns}/twin_node: twin health'

    def on_diag(msg):
        for s in msg.status:
            if s.name == name:
                health.clear()
                health.update({v.key: v.value for v in s.values})
                health['level'] = s.level[0] if isinstance(s.level, bytes) else int(s.level)
                health['message'] = s.message

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
    samples = []
    restarts = resets = jumps = steps = 0
    try:
        # wait for the node (numba compiles cold in ~30 s): clock and inputs until health
        t0 = time.monotonic()
        while not health:
            if proc.poll() is not None:
                raise RuntimeError(f'twin_node exited at start with code {proc.returncode} '
                                   f'(see {log})')
            if time.monotonic() - t0 > 300.0:
                raise RuntimeError(f'no diagnostics from twin_node within 300 s (see {log})')
            feed.clock(time.monotonic() - t0)
            feed.batch(time.monotonic() - t0)
            ex.spin_once(timeout_sec=BATCH_PERIOD_S)
        feed.sent = {'speed': 0, 'load': 0}
        feed.garbage.clear()
        start_wall = time.monotonic()
        wall_base = start_wall - t0
        next_batch = start_wall
        next_sample = start_wall
        next_fault = start_wall + fault_period_s
        fault = 0
        say(f'soak: twin_node pid {proc.pid} on ROS domain {domain}, {duration_s:g} s, '
            f'recording to {recordings[0]}')
        while True:
            now = time.monotonic()
            if now >= start_wall + duration_s:
                break
            if proc.poll() is not None:
                returncodes.append(proc.returncode)
                restarts += 1
                say(f'soak: twin_node exited with code {proc.returncode}; restarting')
                proc = start()
            if now >= next_sample:
                got = _proc(proc.pid)
                if got is not None:
                    samples.append((now - start_wall, got[0], got[1]))
                next_sample += sample_period_s
            if now >= next_fault:
                kind = ('reset', 'clock jump', 'load step')[fault % 3]
                fault += 1
                if kind == 'reset':
                    if feed.reset.service_is_ready():
                        feed.reset.call_async(Trigger.Request())
                        resets += 1
                elif kind == 'clock jump':
                    feed.offset_ns -= 2 * NS_PER_S
                    jumps += 1
                else:
                    feed.load = 3000.0 if feed.load < 1000.0 else 500.0
                    steps += 1
                next_fault += fault_period_s
            if now >= next_batch:
                feed.clock(now - start_wall + wall_base)
                feed.batch(now - start_wall)
                next_batch += BATCH_PERIOD_S
                if next_batch < now - 1.0:  # far behind (a loaded machine): skip, do not burst
                    next_batch = now
            ex.spin_once(timeout_sec=max(0.0, min(next_batch - time.monotonic(), 0.005)))
        got = _proc(proc.pid)
        if got is not None:
            samples.append((time.monotonic() - start_wall, got[0], got[1]))
        last_health = dict(health)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        # SIGTERM, as a service manager stops it
        stop_process(proc, signal.SIGTERM, 60.0)
        returncodes.append(proc.returncode)
        logf.close()
    text = log.read_text(errors='replace')
    caught = sum(1 for line in text.splitlines() if '[ERROR]' in line and (
        ' failed: ' in line or ' sample: ' in line or 'recording stopped' in line))
    return SoakFigures(duration_s=duration_s, rate=rate, restarts=restarts,
                       tracebacks=text.count('Traceback'), caught=caught, samples=samples,
                       sent=dict(feed.sent), garbage=feed.garbage, resets=resets, jumps=jumps,
                       load_steps=steps, health=last_health, recordings=recordings, log=log,
                       returncodes=returncodes)
