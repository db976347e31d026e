"""
The twin's ROS interface as plain data: topic names, message types, units, field values.

No rclpy and no rosbags here. The live node turns :func:`output_messages` into rclpy
messages; the bag tooling turns the same dicts into rosbags messages, so a replayed bag has
exactly the topics and types the live node publishes.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .model.twin import Outputs


@dataclasses.dataclass(frozen=True)
class Topic:
    """One topic of the twin: relative name, ROS type (``pkg/msg/Name``), unit, meaning."""

    name: str
    msgtype: str
    unit: str
    doc: str
    latched: bool = False


# Inputs (subscribed with sensor-data QoS, relative names: remap as usual).
SHAFT_SPEED = Topic('shaft_speed', 'std_msgs/msg/Float64', 'rad/s',
                    'inner race (shaft) speed, when speed_source = float64')
JOINT_STATES = Topic('joint_states', 'sensor_msgs/msg/JointState', 'rad/s',
                     'velocity of the joint named by the joint_name parameter, when '
                     'speed_source = joint_state')
RADIAL_LOAD = Topic('radial_load', 'std_msgs/msg/Float64', 'N',
                    'radial load W on the bearing, when load_source = float64')
LOAD_WRENCH = Topic('radial_load_wrench', 'geometry_msgs/msg/WrenchStamped', 'N',
                    'load cell; the radial part of its force (see load_axes), when '
                    'load_source = wrench')
INPUT_TOPICS = (SHAFT_SPEED, JOINT_STATES, RADIAL_LOAD, LOAD_WRENCH)

# Outputs (published once per chunk, reliable QoS, depth 10).
CAGE_SPEED = Topic('cage_speed', 'std_msgs/msg/Float64', 'rad/s', 'cage speed omega_c')
CAGE_SLIP = Topic('cage_slip', 'std_msgs/msg/Float64', '%',
                  'cage slip ratio S_c of Eq. 27 (NaN below the minimum shaft speed)')
ELEMENT_SPIN = Topic('element_spin', 'sensor_msgs/msg/JointState', 'rad/s',
                     'velocity[j]: spin omega_r of element j (Eq. 17, relative to its orbit)')
ELEMENT_ORBIT = Topic('element_orbit', 'sensor_msgs/msg/JointState', 'rad/s',
                      'velocity[j]: orbital speed psi_dot of element j')
ELEMENT_SLIP = Topic('element_slip', 'std_msgs/msg/Float64MultiArray', '%',
                     'data[j]: slip ratio S_r of element j, Eq. 26')
FRICTION_POWER = Topic('friction_power', 'std_msgs/msg/Float64MultiArray', 'W',
                       'data[j]: friction power of element j (inner + outer + pocket)')
SLIDING_ENERGY = Topic('sliding_energy', 'std_msgs/msg/Float64', 'J',
                       'sliding energy of the bearing since the last reset (wear indicator)')
SKID = Topic('skid', 'std_msgs/msg/Bool', '-', 'true while the skid alarm is raised',
             latched=True)
DIAGNOSTICS = Topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', '-',
                    "skid alarm level and key values, and the twin's own health")
OUTPUT_TOPICS = (CAGE_SPEED, CAGE_SLIP, ELEMENT_SPIN, ELEMENT_ORBIT, ELEMENT_SLIP,
                 FRICTION_POWER, SLIDING_ENERGY)
"""Topics whose values come straight from the model outputs (skid and diagnostics do not)."""

EVENTS = Topic('~/events', 'std_msgs/msg/String', '-',
               "recorded only: the twin's input/chunk event log, JSON per message")


def element_names(n_b: int) -> list[str]:
    return [f'element_{j + 1}' for j in range(n_b)]


def _finite_or_nan(value: float) -> float:
    return float(value) if math.isfinite(value) else float('nan')


def output_messages(out: Outputs, k: int = -1) -> dict[str, dict]:
    """
    Field values of every output topic for sample k of ``out``, by relative topic name.

    JointState and header fields use ``stamp`` (seconds, float) for the header stamp; the
    caller converts it into its own Time type. Float64MultiArray values carry a layout with
    one dimension labelled ``element``.
    """
    n_b = out.n_b
    t = float(out.t[k])
    names = element_names(n_b)

    def array(values: np.ndarray) -> dict:
        return {'layout': {'dim': [{'label': 'element', 'size': n_b, 'stride': n_b}],
                           'data_offset': 0},
                'data': values.tolist()}  # Python floats

    return {
        CAGE_SPEED.name: {'data': float(out.omega_c[k])},
        CAGE_SLIP.name: {'data': _finite_or_nan(out.S_c[k])},
        ELEMENT_SPIN.name: {'stamp': t, 'frame_id': '', 'name': names, 'position': [],
                            'velocity': out.omega_r[k].tolist(), 'effort': []},
        ELEMENT_ORBIT.name: {'stamp': t, 'frame_id': '', 'name': names, 'position': [],
                             'velocity': out.psi_dot[k].tolist(), 'effort': []},
        ELEMENT_SLIP.name: array(out.S_r[k]),
        FRICTION_POWER.name: array(out.power[k]),
        SLIDING_ENERGY.name: {'data': float(out.energy_total[k])},
    }
