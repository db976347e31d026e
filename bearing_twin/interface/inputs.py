"""
Input adapters: one per input message type, used by the live node and the offline replay.

An adapter turns one input message into one sample ``(t_ns, value)`` of its input (``speed``
or ``load``), or into the reason the message is ignored. It works in two steps, so that the
node and the replay share everything but the decoding:

1. ``parts(msg)``: the message's relevant fields as a small tuple (:data:`PARTS`), from a
   decoded message, rclpy or rosbags alike. The bag layer gets the same tuple straight from
   the CDR bytes on its fast path (:func:`bearing_twin.bag.codec.input_parts`).
2. ``sample(parts, arrival_ns)``: the sample. The time is the header stamp when the
   message has one and it is > 0, else the time of arrival.

A new input message type is one adapter class here, one row in :data:`ADAPTERS` (and one
choice of ``speed_source`` / ``load_source`` in :mod:`bearing_twin.engine.settings`).
No rclpy and no rosbags here.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from . import topics as tp
from .stamps import header_ns

SPEED = 'speed'
LOAD = 'load'

REASON_MAX = 200
"""Longest reason an adapter gives (characters): a message's own strings are cut to fit."""

NAMES_CACHED = 64
"""Distinct joint-name lists whose shaft index is remembered (a stream of new ones resets)."""

HUGE = 1e150
"""Force components beyond this are summed by :func:`math.hypot` (their squares overflow)."""

PARTS = {
    tp.FLOAT64: 'value',
    tp.JOINT_STATE: '(stamp ns, joint names, velocities)',
    tp.WRENCH: '(stamp ns, (force x, y, z))',
}
"""The parts tuple of each input type."""


class InputAdapter:
    """Base of the adapters: kind ('speed' or 'load'), topic row, type, stamped or not."""

    kind: str = ''
    topic: tp.Topic
    stamped = False
    name: str = ''
    """Topic name in messages about it (the absolute name; default: the relative one)."""

    @property
    def where(self) -> str:
        return self.name or self.topic.name

    @property
    def msgtype(self) -> str:
        return self.topic.msgtype

    def parts(self, msg: Any) -> Any:
        raise NotImplementedError

    def sample(self, parts: Any, arrival_ns: int) -> tuple[int, float] | str:
        raise NotImplementedError

    def from_message(self, msg: Any, arrival_ns: int) -> tuple[int, float] | str:
        """Sample (or reason to ignore) of a decoded message."""
        return self.sample(self.parts(msg), arrival_ns)


def _cut(text: str, limit: int = REASON_MAX) -> str:
    """Return ``text`` on one line (control characters escaped), cut to ``limit`` characters."""
    if not text.isprintable():
        text = ''.join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    return text if len(text) <= limit else text[:limit - 3] + '...'


def _time(stamp_ns: int, arrival_ns: int) -> int:
    """Apply the stamp rule: a header stamp > 0 is the sample time, else the arrival."""
    return stamp_ns if stamp_ns > 0 else arrival_ns


class Float64Input(InputAdapter):
    """std_msgs/Float64: the value in SI units, at its arrival."""

    def __init__(self, kind: str, topic: tp.Topic) -> None:
        self.kind = kind
        self.topic = topic

    def parts(self, msg: Any) -> float:
        return float(msg.data)

    def sample(self, parts: float, arrival_ns: int) -> tuple[int, float]:
        return arrival_ns, float(parts)


class JointStateSpeed(InputAdapter):
    """sensor_msgs/JointState: the velocity of joint ``joint`` (empty: the first joint)."""

    kind = SPEED
    topic = tp.JOINT_STATES
    stamped = True

    def __init__(self, joint: str = '') -> None:
        self.joint = joint or ''
        self._index: dict[tuple, int | None] = {}

    def parts(self, msg: Any) -> tuple[int, list[str], list[float]]:
        return header_ns(msg), list(msg.name), [float(v) for v in msg.velocity]

    def index(self, names: Any) -> int | None:
        """Index of the shaft joint among ``names`` (None: it is not there)."""
        key = tuple(names)
        if key not in self._index:
            if len(self._index) >= NAMES_CACHED:
                self._index.clear()
            if not self.joint:
                self._index[key] = 0
            else:
                self._index[key] = key.index(self.joint) if self.joint in key else None
        return self._index[key]

    def sample(self, parts: tuple, arrival_ns: int) -> tuple[int, float] | str:
        stamp_ns, names, velocities = parts
        k = self.index(names)
        if k is None:
            return _cut(f'joint {self.joint!r} is not in {self.where} (joints: '
                        f'{", ".join(names[:20]) or "(none)"})')
        if len(velocities) <= k:
            return f'{self.where} message without velocity of the shaft joint'
        return _time(stamp_ns, arrival_ns), float(velocities[k])


class WrenchLoad(InputAdapter):
    """geometry_msgs/WrenchStamped: the Euclidean norm of the force along ``axes``."""

    kind = LOAD
    topic = tp.LOAD_WRENCH
    stamped = True

    def __init__(self, axes: str = 'xy') -> None:
        self.axes = axes
        self._k = ['xyz'.index(a) for a in axes]

    def parts(self, msg: Any) -> tuple[int, tuple[float, float, float]]:
        f = msg.wrench.force
        return header_ns(msg), (f.x, f.y, f.z)

    def sample(self, parts: tuple, arrival_ns: int) -> tuple[int, float]:
        stamp_ns, force = parts
        components = [force[k] for k in self._k]
        if all(abs(c) < HUGE for c in components):
            radial = math.sqrt(sum([c ** 2 for c in components]))
        elif all(math.isfinite(c) for c in components):
            radial = math.hypot(*components)  # 1e200: no OverflowError (an inf at worst)
        else:
            radial = math.nan
        return _time(stamp_ns, arrival_ns), radial


@dataclasses.dataclass(frozen=True)
class Source:
    """One way of feeding an input: parameter value, topic row, how to build its adapter."""

    kind: str
    source: str
    topic: tp.Topic

    def adapter(self, joint_name: str = '', load_axes: str = 'xy') -> InputAdapter:
        if self.topic.msgtype == tp.FLOAT64:
            return Float64Input(self.kind, self.topic)
        if self.topic.msgtype == tp.JOINT_STATE:
            return JointStateSpeed(joint_name)
        return WrenchLoad(load_axes)


ADAPTERS = (
    Source(SPEED, 'float64', tp.SHAFT_SPEED),
    Source(SPEED, 'joint_state', tp.JOINT_STATES),
    Source(LOAD, 'float64', tp.RADIAL_LOAD),
    Source(LOAD, 'wrench', tp.LOAD_WRENCH),
)
"""Every input source; the first of each kind is unstamped (Float64), the default."""

SOURCE_PARAMETER = {SPEED: 'speed_source', LOAD: 'load_source'}


def sources(kind: str) -> list[Source]:
    """Return the sources of one input kind."""
    return [s for s in ADAPTERS if s.kind == kind]


def adapter_for_type(kind: str, msgtype: str, joint_name: str = '',
                     load_axes: str = 'xy') -> InputAdapter:
    """Adapter of input ``kind`` for messages of ``msgtype`` (ValueError if there is none)."""
    for s in sources(kind):
        if s.topic.msgtype == msgtype:
            return s.adapter(joint_name, load_axes)
    raise ValueError(f'no {kind} input of type {msgtype}')


def adapters_for(parameters: dict[str, Any]) -> list[InputAdapter]:
    """Return the node's adapters (speed, then load) chosen by its parameters."""
    out = []
    for kind, name in SOURCE_PARAMETER.items():
        wanted = parameters.get(name, 'float64')
        source = next(s for s in sources(kind) if s.source == wanted)
        out.append(source.adapter(str(parameters.get('joint_name') or ''),
                                  str(parameters.get('load_axes') or 'xy')))
    return out


def source_parameters(speed_type: str, load_type: str | None) -> dict[str, str]:
    """Return the ``speed_source`` / ``load_source`` parameters of inputs of these types."""
    out = {}
    for kind, msgtype in ((SPEED, speed_type), (LOAD, load_type)):
        match = [s.source for s in sources(kind) if s.topic.msgtype == msgtype]
        out[SOURCE_PARAMETER[kind]] = match[0] if match else sources(kind)[0].source
    return out
