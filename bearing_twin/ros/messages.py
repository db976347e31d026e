"""
rclpy messages and QoS of the twin's topics, from the plain data of ``bearing_twin.interface``.

:func:`fill_message` builds (or refills) an rclpy message from a field dict of the topic
table; :data:`QOS` maps the table's QoS names to rclpy profiles; :func:`descriptor` turns a
parameter declaration into a ParameterDescriptor.
"""

from __future__ import annotations

import array
import functools
import importlib
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from std_msgs.msg import MultiArrayDimension

from ..engine.settings import ParamSpec
from ..interface import topics as tp
from ..interface.stamps import stamp_of_seconds

OUTPUT_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST)
"""QoS of the model outputs and /diagnostics: reliable, volatile, depth 10."""

LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""QoS of the skid Bool: latched (transient local), depth 1."""

QOS = {'reliable': OUTPUT_QOS, 'latched': LATCHED_QOS}
"""rclpy profile of each QoS name of the topic table (inputs: :func:`input_qos`)."""


def input_qos(depth: int) -> QoSProfile:
    """Return the inputs' QoS: rclpy's sensor-data profile with a queue of ``depth``."""
    return QoSProfile(depth=depth, reliability=qos_profile_sensor_data.reliability,
                      history=HistoryPolicy.KEEP_LAST,
                      durability=qos_profile_sensor_data.durability)


@functools.lru_cache(maxsize=None)
def message_class(msgtype: str) -> type:
    """Return the rclpy class of a ``pkg/msg/Name`` type string (ImportError, AttributeError)."""
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def _set_header(msg: Any, fields: dict) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_of_seconds(fields['stamp'])
    msg.header.frame_id = fields['frame_id']


def _data(msg: Any, fields: dict) -> None:
    msg.data = fields['data']


def _joint_state(msg: Any, fields: dict) -> None:
    _set_header(msg, fields)
    if list(msg.name) != fields['name']:
        msg.name = list(fields['name'])
    msg.position = array.array('d', fields['position'])
    msg.velocity = array.array('d', fields['velocity'])
    msg.effort = array.array('d', fields['effort'])


def _float64_array(msg: Any, fields: dict) -> None:
    layout = fields['layout']
    dims = [(d['label'], d['size'], d['stride']) for d in layout['dim']]
    if [(d.label, d.size, d.stride) for d in msg.layout.dim] != dims:
        msg.layout.dim = [MultiArrayDimension(label=label, size=size, stride=stride)
                          for label, size, stride in dims]
    msg.layout.data_offset = layout['data_offset']
    msg.data = array.array('d', fields['data'])


def _diagnostic_array(msg: Any, fields: dict) -> None:
    _set_header(msg, fields)
    msg.status = [DiagnosticStatus(
        level=bytes([s['level']]), name=s['name'], message=s['message'],
        hardware_id=s['hardware_id'],
        values=[KeyValue(key=v['key'], value=v['value']) for v in s['values']])
        for s in fields['status']]


FILLERS: dict[str, Callable[[Any, dict], None]] = {
    tp.FLOAT64: _data, tp.BOOL: _data, tp.STRING: _data, tp.JOINT_STATE: _joint_state,
    tp.FLOAT64_ARRAY: _float64_array, tp.DIAGNOSTIC_ARRAY: _diagnostic_array,
}
"""How a field dict fills an rclpy message, by type."""


def fill_message(msgtype: str, fields: dict, msg: Any = None) -> Any:
    """
    Build an rclpy message of one of the twin's output types from its field dict.

    With ``msg`` given (one of the same type, already published: rclpy serialises at publish
    time), fill that one instead of a new one. Float64 sequences go in as array('d'), which
    the generated setters take without checking every element.
    """
    filler = FILLERS.get(msgtype)
    if filler is None:
        raise ValueError(f'no field filler for {msgtype}')
    if msg is None:
        msg = message_class(msgtype)()
    filler(msg, fields)
    return msg


NUMERIC_LOOKING = ('bearing', 'joint_name', 'hardware_id')
"""Text parameters whose values may look like numbers on the command line."""


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """Return the ParameterDescriptor of a parameter declaration (range, read-only, choices)."""
    unit = f' [{spec.unit}]' if spec.unit else ''
    extra = ' (read-only)' if spec.read_only else ' (changeable at run time)'
    desc = ParameterDescriptor(description=spec.description + unit + extra,
                               read_only=spec.read_only)
    if spec.name in NUMERIC_LOOKING:
        # `-p bearing:=6304` arrives as an integer: accept it and read it as text
        desc.dynamic_typing = True
    if isinstance(spec.default, float) and spec.low is not None:
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(spec.low), to_value=float(spec.high), step=0.0)]
    elif isinstance(spec.default, int) and not isinstance(spec.default, bool) \
            and spec.low is not None:
        desc.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                           step=1)]
    if spec.choices:
        desc.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    return desc
