"""
The rclpy part of ``bearing-twin demo``: the twin node and a rig node in one process.

The rig publishes the run-up of :data:`bearing_twin.commands.demo.RUN_UP` (given as
``rig_inputs``) on ``shaft_speed`` and ``radial_load``; the skid status of ``/diagnostics``
is printed four times a second and the skid alarm changes as they come. Returns the twin's
results; the command prints the summary.
"""

from __future__ import annotations

import os
import time
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_msgs.msg import Bool, Float64

from .messages import LATCHED_QOS
from .twin_node import TwinNode
from ..interface.stamps import header_ns, seconds_of_ns


def _status_values(status: Any) -> dict[str, str]:
    return {v.key: v.value for v in status.values}


def run_live(namespace: str, scale: float, overrides: dict[str, Any], run_up: dict,
             rig_inputs: Callable[[float], tuple[float, float]]) -> list:
    """Run the live demo for ``run_up['end_s'] * scale`` s; return the twin's StepResults."""
    context = rclpy.Context()
    rclpy.init(context=context, args=[])
    twin = rig = executor = None
    results = []
    lines: list[str] = []
    skid_changes: list[tuple[float, bool]] = []
    try:
        twin = TwinNode(namespace=namespace, context=context, parameter_overrides=[
            Parameter(k, value=v) for k, v in overrides.items()])
        status_name = twin.get_fully_qualified_name() + ': '
        twin.result_listeners.append(results.append)
        rig = rclpy.create_node('demo_rig', namespace=namespace, context=context)
        speed_pub = rig.create_publisher(Float64, 'shaft_speed', 10)
        load_pub = rig.create_publisher(Float64, 'radial_load', 10)
        start = [None]

        def rig_tick():
            if start[0] is None:
                start[0] = time.monotonic()
            t = (time.monotonic() - start[0]) / scale
            speed, load = rig_inputs(t)
            speed_pub.publish(Float64(data=speed))
            load_pub.publish(Float64(data=load))

        rig.create_timer(0.005, rig_tick)
        header = (f'{"t [s]":>6} {"shaft [rpm]":>11} {"load [N]":>8} {"cage [rad/s]":>12} '
                  f'{"kinem. [rad/s]":>14} {"S_c [%]":>8} {"alarm":>6} {"RTF":>6}')
        t0 = [None]

        def on_diagnostics(msg):
            statuses = {s.name[len(status_name):]: s for s in msg.status
                        if s.name.startswith(status_name)}
            if 'skid' not in statuses or start[0] is None:
                return
            skid = _status_values(statuses['skid'])
            health = _status_values(statuses.get('twin health', statuses['skid']))
            if t0[0] is None:
                t0[0] = results[0].t if results else 0.0
                print(header, flush=True)
            stamp = seconds_of_ns(header_ns(msg))
            line = (f'{stamp - t0[0]:6.2f} '
                    f'{float(skid["shaft_speed_rpm"]):11.0f} {float(skid["radial_load_N"]):8.2f} '
                    f'{float(skid["cage_speed_rad_s"]):12.2f} '
                    f'{float(skid["cage_kinematic_rad_s"]):14.2f} '
                    f'{float(skid["cage_slip_pct"]):8.2f} {skid["alarm_level"]:>6} '
                    f'{float(health.get("real_time_factor", "nan")):6.1f}')
            lines.append(line)
            print(line, flush=True)

        def on_skid(msg):
            if not results:
                return
            t = results[-1].t - results[0].t
            if skid_changes and skid_changes[-1][1] == msg.data:
                return
            skid_changes.append((t, msg.data))
            if len(skid_changes) > 1 or msg.data:
                print(f'{t:6.2f}   skid alarm {"RAISED" if msg.data else "cleared"}', flush=True)

        rig.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
        rig.create_subscription(Bool, 'skid', on_skid, LATCHED_QOS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(twin)
        executor.add_node(rig)
        print(f'bearing-twin demo: {twin.runner.params.name} twinned live by '
              f'{twin.get_fully_qualified_name()} (ROS domain '
              f'{os.environ.get("ROS_DOMAIN_ID", "0")}); rig: 0 -> {run_up["top_rpm"]:g} rpm '
              f'in {run_up["ramp_s"]:g} s at {run_up["light_load_N"]:g} N, load step to '
              f'{run_up["heavy_load_N"]:g} N at {run_up["load_step_s"]:g} s', flush=True)
        end = run_up['end_s'] * scale
        while start[0] is None or time.monotonic() - start[0] < end:
            executor.spin_once(timeout_sec=0.05)
    finally:
        if executor is not None:
            executor.shutdown()
        for node in (twin, rig):
            if node is not None:
                if node is twin:
                    node.close()
                node.destroy_node()
        rclpy.try_shutdown(context=context)
    return results
