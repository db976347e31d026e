"""
The inputs of a bag that is not a twin recording (``ros2 bag record`` on a rig).

Speed and load samples are read with the same input adapters as the live node
(:mod:`bearing_twin.interface.inputs`): same joint choice (empty: the first joint), same
wrench norm, same stamp rule (header stamp if > 0, else the bag's receive time), same
rejections. Chunk events are added on a fixed period (:func:`synthesise`).
"""

from __future__ import annotations

import dataclasses
import math
from operator import itemgetter
from typing import Any, Callable

from . import codec
from .errors import ReaderError
from .reader import Recording
from .recording import DEFAULT_NODE
from ..engine.settings import PARAMETER_SPECS
from ..interface import inputs as ip
from ..interface.stamps import seconds_of_ns


@dataclasses.dataclass
class InputOptions:
    """
    How to find the inputs in a bag that is not a twin recording.

    Fields:
        speed_topic: shaft speed topic (Float64 rad/s or JointState), None: look for
            ``*/shaft_speed`` or ``*/joint_states``.
        speed_joint: joint whose velocity is the shaft speed (JointState; None: the first
            joint, as the node with an empty ``joint_name``).
        load_topic: load topic (Float64 N or WrenchStamped), None: look for
            ``*/radial_load`` or ``*/radial_load_wrench``.
        load_axes: force components of the wrench whose norm is the radial load.
        load_value: constant radial load, N, used instead of a load topic.
        chunk: chunk period of the synthesised timeline, s.

    """

    speed_topic: str | None = None
    speed_joint: str | None = None
    load_topic: str | None = None
    load_axes: str = 'xy'
    load_value: float | None = None
    chunk: float = 0.01


def find_input(rec: Recording, given: str | None, kind: str, what: str, option: str) -> str:
    """Return the topic of input ``kind``: given, else by its conventional names, else by type."""
    sources = ip.sources(kind)
    types = tuple(s.topic.msgtype for s in sources)
    if given:
        topic = given if given.startswith('/') else '/' + given
        rec.require(topic, types)
        return topic
    suffixes = [s.topic.name for s in sources]
    found = [t for t in sorted(rec.topics) if rec.topics[t] in types
             and any(t == '/' + s or t.endswith('/' + s) for s in suffixes)]
    if len(found) == 1:
        return found[0]
    if len(found) > 1:
        raise ReaderError(f'several {what} topics ({", ".join(found)}): choose one with '
                          f'{option}')
    # no conventional name: a single topic of a stamped type is unambiguous
    stamped_types = [s.topic.msgtype for s in sources if s.adapter().stamped]
    stamped = [t for t in sorted(rec.topics) if rec.topics[t] in stamped_types]
    if len(stamped) == 1:
        return stamped[0]
    raise ReaderError(f'no {what} topic found: give {option} (available: {rec.topic_list()})')


def input_samples(rec: Recording, wanted: dict[str, ip.InputAdapter],
                  note: Callable[[str], None], copy: Callable | None = None
                  ) -> dict[str, list[tuple[int, float]]]:
    """
    (t_ns, value) samples of the input topics ``{topic: adapter}``, read in one pass.

    Stamps must not go backwards (ReaderError). ``copy(topic, type, t_ns, data)`` receives
    every message as read. A message its adapter ignores is counted and noted.
    """
    samples: dict[str, list[tuple[int, float]]] = {topic: [] for topic in wanted}
    prev = dict.fromkeys(wanted, -1)
    skipped = dict.fromkeys(wanted, 0)
    reason = dict.fromkeys(wanted, '')
    parts_of = codec.input_parts
    for topic, msgtype, t_ns, data in rec.messages(list(wanted)):
        if copy is not None:
            copy(topic, msgtype, t_ns, data)
        adapter = wanted[topic]
        got = adapter.sample(parts_of(adapter, data, topic), t_ns)
        if isinstance(got, str):
            skipped[topic] += 1
            reason[topic] = got
            continue
        t_ns, value = got
        if t_ns < prev[topic]:
            raise ReaderError(f'stamps go backwards on {topic}: {t_ns * 1e-9:.9f} s after '
                              f'{prev[topic] * 1e-9:.9f} s (message '
                              f'{len(samples[topic]) + skipped[topic] + 1})')
        prev[topic] = t_ns
        samples[topic].append((t_ns, value))
    for topic, adapter in wanted.items():
        what = 'shaft speed' if adapter.kind == ip.SPEED else 'radial load'
        if not samples[topic]:
            raise ReaderError(reason[topic] or f'no {what} samples on {topic}')
        if skipped[topic]:
            note(f'{topic}: {skipped[topic]} message(s) ignored ({reason[topic]})')
    return samples


def rig_setup(rec: Recording, opts: InputOptions, note: Callable[[str], None],
              copy: Callable | None = None
              ) -> tuple[dict[str, Any], list[tuple[int, dict]], list[str]]:
    """Node parameters, synthesised (t_ns, event) timeline and input topics of a rig bag."""
    if not (math.isfinite(opts.chunk) and 0.001 <= opts.chunk <= 1.0):
        raise ReaderError(f'--chunk must be between 0.001 and 1 s, got {opts.chunk}')
    axes = PARAMETER_SPECS['load_axes'].choices
    if opts.load_axes not in axes:
        raise ReaderError(f'--load-axes must be one of {", ".join(axes)}, got '
                          f'{opts.load_axes!r}')
    joint = opts.speed_joint or ''
    speed_topic = find_input(rec, opts.speed_topic, ip.SPEED, 'shaft speed', '--speed-topic')
    wanted = {speed_topic: ip.adapter_for_type(ip.SPEED, rec.topics[speed_topic], joint)}
    load_topic = None
    if opts.load_value is not None:
        if not (math.isfinite(opts.load_value) and opts.load_value >= 0.0):
            raise ReaderError(f'--load-value must be a finite load >= 0 N, got '
                              f'{opts.load_value}')
    else:
        load_topic = find_input(rec, opts.load_topic, ip.LOAD, 'radial load',
                                '--load-topic or --load-value N')
        if load_topic == speed_topic:
            raise ReaderError(f'{speed_topic} cannot be both the speed and the load topic')
        wanted[load_topic] = ip.adapter_for_type(ip.LOAD, rec.topics[load_topic],
                                                 load_axes=opts.load_axes)
    for topic, adapter in wanted.items():
        adapter.name = topic
    samples = input_samples(rec, wanted, note, copy)
    speed = samples[speed_topic]
    load = samples[load_topic] if load_topic else []
    params = {'chunk_period': float(opts.chunk), 'node_name': DEFAULT_NODE,
              'joint_name': joint, 'load_axes': opts.load_axes}
    params.update(ip.source_parameters(rec.topics[speed_topic],
                                       rec.topics[load_topic] if load_topic else None))
    return params, synthesise(speed, load, opts), list(wanted)


def synthesise(speed: list[tuple[int, float]], load: list[tuple[int, float]],
               opts: InputOptions) -> list[tuple[int, dict]]:
    """
    Merge samples into one event timeline with chunks every ``opts.chunk`` seconds.

    Chunks start once both inputs have a sample and end with one at the last sample; a
    chunk at t comes after every sample stamped at or before t. With a constant load, a load event
    precedes every chunk.
    """
    start = speed[0][0] if not load else max(speed[0][0], load[0][0])
    end = speed[-1][0] if not load else max(speed[-1][0], load[-1][0])
    period = int(round(opts.chunk * 1e9))
    n_chunks = (end - start) // period + 1
    chunk_times = [start + k * period for k in range(n_chunks)]
    if chunk_times[-1] < end:
        chunk_times.append(end)
    # Each stream is in time order already; a stable sort by time keeps the streams in this
    # order at equal times: samples, then the constant load, then the chunk.
    streams = [[(t, {'kind': 'speed', 't': seconds_of_ns(t), 'value': v}) for t, v in speed],
               [(t, {'kind': 'load', 't': seconds_of_ns(t), 'value': v}) for t, v in load]]
    if opts.load_value is not None:
        value = float(opts.load_value)
        streams.append([(t, {'kind': 'load', 't': seconds_of_ns(t), 'value': value})
                        for t in chunk_times])
    streams.append([(t, {'kind': 'chunk', 't': seconds_of_ns(t)}) for t in chunk_times])
    events = [event for stream in streams for event in stream]
    events.sort(key=itemgetter(0))
    return events
