"""
Offline replay of a bag through the same :class:`~bearing_twin.runner.TwinRunner` as the node.

Two sources of events (``docs/architecture.md``):

- a twin recording (its metadata names the runner format and it holds the event log on
  ``<node>/events``): the recorded events are applied in order to a fresh runner built from
  the recorded parameters and bearing, which reproduces the live outputs to rounding; the
  recorded outputs are then compared with the replayed ones;
- any other bag (``ros2 bag record`` on a rig): speed and load events are synthesised from
  the input messages at their stamps (header stamp if non-zero, else the bag's receive
  time) and chunk events are added on a fixed period.

The output bag has the layout of a twin recording: the outputs on the topics and types the
live node publishes, ``/diagnostics``, the skid Bool and the event log (one JSON list of
events per chunk), with the runner's metadata, and optionally the input messages as read;
it can be replayed and reported in turn.
"""

from __future__ import annotations

import dataclasses
import json
import math
from operator import itemgetter
from pathlib import Path
import struct
import time
from typing import Any, Callable, Iterator

import numpy as np

from . import codec
from .errors import BagError
from .reader import open_bag, Recording
from .recorder import BagWriter, META_KEY
from .. import runner as rn
from .. import topics as tp
from ..model.params import params_from_dict

STRING = 'std_msgs/msg/String'
FLOAT64 = 'std_msgs/msg/Float64'
JOINT_STATE = 'sensor_msgs/msg/JointState'
WRENCH = 'geometry_msgs/msg/WrenchStamped'
SPEED_TYPES = (FLOAT64, JOINT_STATE)
LOAD_TYPES = (FLOAT64, WRENCH)
DEFAULT_NODE = '/twin_node'
AXES = ('x', 'y', 'z', 'xy', 'xz', 'yz')

UNITS = {tp.CAGE_SPEED.name: 'rad/s', tp.CAGE_SLIP.name: '%', tp.ELEMENT_SPIN.name: 'rad/s',
         tp.ELEMENT_ORBIT.name: 'rad/s', tp.ELEMENT_SLIP.name: '%',
         tp.FRICTION_POWER.name: 'W', tp.SLIDING_ENERGY.name: 'J', tp.SKID.name: '-',
         'diagnostics': '(levels and key values, mixed units)'}

_EVENT_LOG = json.JSONEncoder(sort_keys=True)
"""JSON of the event log, as ``json.dumps(events, sort_keys=True)`` (built once)."""


# ----------------------------------------------------------------------------------------
# Topic names
# ----------------------------------------------------------------------------------------
def resolve(node_name: str, relative: str) -> str:
    """Absolute name of a topic of the node: 'x' in its namespace, '~/x' under the node."""
    node_name = '/' + node_name.strip('/') if node_name.strip('/') else DEFAULT_NODE
    if relative.startswith('/'):
        return relative
    if relative.startswith('~/'):
        return f'{node_name}/{relative[2:]}'
    namespace = node_name.rsplit('/', 1)[0]
    return f'{namespace}/{relative}'


@dataclasses.dataclass(frozen=True)
class TopicMap:
    """Absolute names of the node's topics (outputs, skid, diagnostics, events)."""

    node_name: str
    events_topic: str = ''

    def name(self, relative: str) -> str:
        return resolve(self.node_name, relative)

    @property
    def outputs(self) -> dict[str, tuple[str, str]]:
        """Relative output name -> (absolute name, type), incl. skid and diagnostics."""
        out = {t.name: (self.name(t.name), t.msgtype) for t in tp.OUTPUT_TOPICS}
        out[tp.SKID.name] = (self.name(tp.SKID.name), tp.SKID.msgtype)
        out['diagnostics'] = (tp.DIAGNOSTICS.name, tp.DIAGNOSTICS.msgtype)
        return out

    @property
    def events(self) -> str:
        if self.events_topic.startswith('/'):
            return self.events_topic
        return self.name(tp.EVENTS.name)


# ----------------------------------------------------------------------------------------
# Inputs of a rig bag
# ----------------------------------------------------------------------------------------
@dataclasses.dataclass
class InputOptions:
    """
    How to find the inputs in a bag that is not a twin recording.

    Fields:
        speed_topic: shaft speed topic (Float64 rad/s or JointState), None: look for
            ``*/shaft_speed`` or ``*/joint_states``.
        speed_joint: joint whose velocity is the shaft speed (JointState; None: the only one).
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


def _find(rec: Recording, given: str | None, suffixes: tuple[str, ...], types: tuple[str, ...],
          what: str, option: str) -> str:
    if given:
        topic = given if given.startswith('/') else '/' + given
        rec.require(topic, types)
        return topic
    found = [t for t in sorted(rec.topics) if rec.topics[t] in types
             and any(t == '/' + s or t.endswith('/' + s) for s in suffixes)]
    if len(found) == 1:
        return found[0]
    if len(found) > 1:
        raise BagError(f'several {what} topics ({", ".join(found)}): choose one with {option}')
    # no conventional name: a single topic of the stamped type is unambiguous
    stamped = [t for t in sorted(rec.topics) if rec.topics[t] in types[1:]]
    if len(stamped) == 1:
        return stamped[0]
    raise BagError(f'no {what} topic found: give {option} (available: {rec.topic_list()})')


def _joint_index(names: list[str], joint: str | None, topic: str) -> int | None:
    if joint:
        try:
            return names.index(joint)
        except ValueError:
            return None
    if len(names) == 1:
        return 0
    raise BagError(f'{topic} has joints {", ".join(names) or "(none)"}: choose one with '
                   '--speed-joint')


def _stamp_ns(msg: Any) -> int:
    """Header stamp of a decoded message, ns."""
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _joint_state(data: bytes, topic: str) -> tuple[int, list[str], list[float]]:
    """(stamp ns, joint names, velocities) of a JointState."""
    try:
        return codec.parse_joint_state(data)
    except (ValueError, struct.error, IndexError, UnicodeDecodeError):
        msg = codec.decode(data, JOINT_STATE, topic)  # BagError if it is really corrupt
        return _stamp_ns(msg), list(msg.name), [float(v) for v in msg.velocity]


def _wrench(data: bytes, topic: str) -> tuple[int, tuple[float, float, float]]:
    """(stamp ns, force x, y, z) of a WrenchStamped."""
    try:
        return codec.parse_wrench(data)
    except (ValueError, struct.error, IndexError):
        msg = codec.decode(data, WRENCH, topic)  # BagError if it is really corrupt
        f = msg.wrench.force
        return _stamp_ns(msg), (f.x, f.y, f.z)


def input_samples(rec: Recording, wanted: dict[str, str], opts: InputOptions,
                  note: Callable[[str], None], copy: Callable | None = None
                  ) -> dict[str, list[tuple[int, float]]]:
    """
    (t_ns, value) samples of the input topics ``{topic: kind}``, read in one pass.

    The time of a sample is its header stamp if it has a non-zero one, else the bag's
    receive time. Stamps must not go backwards (BagError). ``copy(topic, type, t_ns,
    data)`` receives every message as read.
    """
    samples: dict[str, list[tuple[int, float]]] = {topic: [] for topic in wanted}
    prev = dict.fromkeys(wanted, -1)
    skipped = dict.fromkeys(wanted, 0)
    joints: set[str] = set()
    decode_float64 = codec.decode_float64
    axes = ['xyz'.index(a) for a in opts.load_axes]
    index_of: dict[tuple, int | None] = {}
    for topic, msgtype, t_ns, data in rec.messages(list(wanted)):
        if copy is not None:
            copy(topic, msgtype, t_ns, data)
        if msgtype == FLOAT64:
            value = decode_float64(data)
        elif msgtype == WRENCH:
            stamp, force = _wrench(data, topic)
            if stamp:
                t_ns = stamp
            value = math.sqrt(sum([force[a] ** 2 for a in axes]))
        else:
            stamp, names, values = _joint_state(data, topic)
            if stamp:
                t_ns = stamp
            key = tuple(names)
            if key not in index_of:
                index_of[key] = _joint_index(names, opts.speed_joint, topic)
            idx = index_of[key]
            if idx is None or idx >= len(values):
                joints.update(names)
                skipped[topic] += 1
                continue
            value = float(values[idx])
        if t_ns < prev[topic]:
            raise BagError(f'stamps go backwards on {topic}: {t_ns * 1e-9:.9f} s after '
                           f'{prev[topic] * 1e-9:.9f} s (message '
                           f'{len(samples[topic]) + skipped[topic] + 1})')
        prev[topic] = t_ns
        samples[topic].append((t_ns, value))
    for topic, kind in wanted.items():
        if not samples[topic]:
            if joints and skipped[topic]:
                raise BagError(f'joint {opts.speed_joint!r} is not in {topic} (joints: '
                               f'{", ".join(sorted(joints))})')
            raise BagError(f'no {kind} samples on {topic}')
        if skipped[topic]:
            note(f'{topic}: {skipped[topic]} message(s) without joint {opts.speed_joint!r} '
                 'ignored')
    return samples


def rig_setup(rec: Recording, opts: InputOptions, note: Callable[[str], None],
              copy: Callable | None = None
              ) -> tuple[dict[str, Any], list[tuple[int, dict]], list[str]]:
    """Node parameters, synthesised (t_ns, event) timeline and input topics of a rig bag."""
    if not (math.isfinite(opts.chunk) and 0.001 <= opts.chunk <= 1.0):
        raise BagError(f'--chunk must be between 0.001 and 1 s, got {opts.chunk}')
    if opts.load_axes not in AXES:
        raise BagError(f'--load-axes must be one of {", ".join(AXES)}, got {opts.load_axes!r}')
    speed_topic = _find(rec, opts.speed_topic, (tp.SHAFT_SPEED.name, tp.JOINT_STATES.name),
                        SPEED_TYPES, 'shaft speed', '--speed-topic')
    wanted = {speed_topic: 'shaft speed'}
    load_topic = None
    if opts.load_value is not None:
        if not (math.isfinite(opts.load_value) and opts.load_value >= 0.0):
            raise BagError(f'--load-value must be a finite load >= 0 N, got {opts.load_value}')
    else:
        load_topic = _find(rec, opts.load_topic, (tp.RADIAL_LOAD.name, tp.LOAD_WRENCH.name),
                           LOAD_TYPES, 'radial load', '--load-topic or --load-value N')
        if load_topic == speed_topic:
            raise BagError(f'{speed_topic} cannot be both the speed and the load topic')
        wanted[load_topic] = 'radial load'
    samples = input_samples(rec, wanted, opts, note, copy)
    speed = samples[speed_topic]
    load = samples[load_topic] if load_topic else []
    used = list(wanted)
    params = {
        'chunk_period': float(opts.chunk), 'node_name': DEFAULT_NODE,
        'speed_source': 'joint_state' if rec.topics[speed_topic] == JOINT_STATE else 'float64',
        'joint_name': opts.speed_joint or '',
        'load_source': 'wrench' if load_topic and rec.topics[load_topic] == WRENCH
        else 'float64',
        'load_axes': opts.load_axes,
    }
    return params, synthesise(speed, load, opts), used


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
    streams = [[(t, {'kind': 'speed', 't': t * 1e-9, 'value': v}) for t, v in speed],
               [(t, {'kind': 'load', 't': t * 1e-9, 'value': v}) for t, v in load]]
    if opts.load_value is not None:
        value = float(opts.load_value)
        streams.append([(t, {'kind': 'load', 't': t * 1e-9, 'value': value})
                        for t in chunk_times])
    streams.append([(t, {'kind': 'chunk', 't': t * 1e-9}) for t in chunk_times])
    events = [event for stream in streams for event in stream]
    events.sort(key=itemgetter(0))
    return events


# ----------------------------------------------------------------------------------------
# Twin recordings
# ----------------------------------------------------------------------------------------
def _string(data: bytes) -> str:
    """Text of a std_msgs/msg/String from its CDR bytes."""
    if len(data) < 8:
        raise BagError('corrupt std_msgs/msg/String in the event log')
    (n,) = struct.unpack_from('<I' if data[1] == 1 else '>I', data, 4)
    if 8 + n > len(data):
        raise BagError('corrupt std_msgs/msg/String in the event log (truncated)')
    return data[8:8 + n].rstrip(b'\x00').decode('utf-8', 'replace')


def is_twin_recording(rec: Recording) -> bool:
    """Tell whether the bag holds runner metadata (:func:`.runner.recording_metadata`)."""
    return isinstance(rec.metadata, dict) and rec.metadata.get('format') == rn.FORMAT


def topic_map(metadata: dict) -> TopicMap:
    """Topic names of the node that made a twin recording, from its metadata."""
    params = metadata.get('parameters') or {}
    node = str(metadata.get('node') or params.get('node_name') or DEFAULT_NODE)
    return TopicMap(node, str(metadata.get('events_topic') or ''))


def output_metadata(params: dict[str, Any], bearing: Any) -> dict:
    """Metadata of a replay's output bag, as the node writes it for a recording."""
    metadata = rn.recording_metadata(params, bearing)
    names = TopicMap(str(params['node_name']))
    metadata['node'] = names.node_name
    metadata['events_topic'] = names.events
    return metadata


def recorded_events(rec: Recording, names: TopicMap, others: Any = (),
                    copy: Callable | None = None) -> list[tuple[int, dict]]:
    """
    Read the event log of a twin recording as (t_ns, event), in recorded order.

    Events carrying ``seq`` are put in its order (their log times need not increase in
    the order they were applied). Messages of the topics ``others``, read in the same pass,
    go to ``copy(topic, type, t_ns, data)``.
    """
    topic = names.events
    if topic not in rec.topics:
        raise BagError(f'twin recording without event log: {topic} is missing (available: '
                       f'{rec.topic_list()}); use --ignore-events to replay its inputs')
    rec.require(topic, (STRING,))
    events: list[tuple[int, dict]] = []
    for name, msgtype, t_ns, data in rec.messages([topic, *others]):
        if name != topic:
            copy(name, msgtype, t_ns, data)
            continue
        text = _string(data)
        try:
            value = json.loads(text)
        except ValueError:
            raise BagError(f'corrupt event on {topic} at {t_ns * 1e-9:.6f} s (not JSON)') \
                from None
        for ev in (value if isinstance(value, list) else [value]):
            if not isinstance(ev, dict) or ev.get('kind') not in rn.EVENT_KINDS:
                raise BagError(f'bad event on {topic} at {t_ns * 1e-9:.6f} s: {text[:80]}')
            events.append((t_ns, ev))
    if any('seq' in ev for _, ev in events):
        events.sort(key=lambda e: e[1].get('seq', 0))
    if not events:
        raise BagError(f'the event log {topic} is empty')
    return events


# ----------------------------------------------------------------------------------------
# Output messages
# ----------------------------------------------------------------------------------------
def result_messages(result: rn.StepResult) -> Iterator[tuple[str, dict]]:
    """(relative topic, field dict) of everything the node publishes for one result."""
    yield from rn.output_fields(result).items()
    if result.skid_changed:
        yield tp.SKID.name, rn.skid_fields(result)
    if result.publish_diagnostics:
        yield 'diagnostics', rn.diagnostics_fields(result)


def field_values(msgtype: str, fields: dict) -> np.ndarray:
    """Return the numbers of a field dict, as :func:`codec.values_of` finds them in the bytes."""
    if msgtype == FLOAT64:
        return np.array([float(fields['data'])])
    if msgtype == JOINT_STATE:
        return np.asarray(fields['velocity'], dtype=float)
    if msgtype == 'std_msgs/msg/Float64MultiArray':
        return np.asarray(fields['data'], dtype=float)
    if msgtype == 'std_msgs/msg/Bool':
        return np.array([1.0 if fields['data'] else 0.0])
    out = []
    for status in fields['status']:
        out.append(float(status['level']))
        for kv in status['values']:
            try:
                out.append(float(kv['value']))
            except ValueError:
                continue
    return np.array(out)


@dataclasses.dataclass
class TopicDiff:
    """Difference of one output topic between the recording and the replay."""

    topic: str
    unit: str
    recorded: int
    replayed: int
    max_abs: float
    rms: float
    worst: float
    nan_mismatch: int

    def ok(self, tolerance: float) -> bool:
        """Every value within ``tolerance`` x max(1, |recorded value|), same counts and NaNs."""
        return (self.recorded == self.replayed and self.nan_mismatch == 0
                and self.worst <= tolerance)


def compare(recorded: list[np.ndarray], replayed: list[np.ndarray], topic: str,
            unit: str) -> TopicDiff:
    """Largest and RMS difference of two message sequences, paired in order."""
    n = min(len(recorded), len(replayed))
    diffs: list[np.ndarray] = []
    worst = 0.0
    nan_mismatch = 0
    for a, b in zip(recorded[:n], replayed[:n]):
        if a.shape != b.shape:
            nan_mismatch += 1
            continue
        fa, fb = np.isfinite(a), np.isfinite(b)
        nan_mismatch += int(np.count_nonzero(fa != fb))
        both = fa & fb
        d = np.abs(a[both] - b[both])
        diffs.append(d)
        if d.size:
            worst = max(worst, float(np.max(d / np.maximum(1.0, np.abs(a[both])))))
    flat = np.concatenate(diffs) if diffs else np.zeros(0)
    max_abs = float(np.max(flat)) if flat.size else 0.0
    rms = float(np.sqrt(np.mean(flat ** 2))) if flat.size else 0.0
    return TopicDiff(topic, unit, len(recorded), len(replayed), max_abs, rms, worst,
                     nan_mismatch)


# ----------------------------------------------------------------------------------------
# The replay
# ----------------------------------------------------------------------------------------
@dataclasses.dataclass
class ReplayResult:
    """
    What a replay did.

    Fields:
        source: 'events' (followed a twin recording) or 'inputs' (synthesised timeline).
        results: StepResults in order (kept only if asked for).
        diffs: per output topic, for twin recordings.
        simulated_s: model time covered, s.
        wall_s: wall time of the whole replay incl. bag reading and writing, s.
        messages_out: messages written to the output bag.
        notes: one line per remark (skipped segments, ignored messages).
        metadata: metadata of the output bag.
        inputs: input topics of the replay (copied to the output bag if asked for).
        model_s: wall time spent in the runner (the model), s.

    """

    source: str
    results: list
    diffs: list[TopicDiff]
    simulated_s: float
    wall_s: float
    messages_out: int
    notes: list[str]
    metadata: dict
    inputs: list[str] = dataclasses.field(default_factory=list)
    model_s: float = 0.0

    @property
    def real_time_factor(self) -> float:
        """Return the simulated s per wall s."""
        return self.simulated_s / self.wall_s if self.wall_s > 0 else math.inf


def build_runner(rec: Recording, follow_events: bool, opts: InputOptions,
                 bearing: Any, overrides: dict[str, Any], note: Callable[[str], None],
                 copy: Callable | None = None):
    """
    Runner, (t_ns, event) timeline, topic map, input topics, metadata, source.

    ``copy(topic, type, t_ns, data)`` receives every input message as it is read.
    """
    if follow_events and is_twin_recording(rec):
        names = topic_map(rec.metadata)
        own = {names.events} | {n for n, _ in names.outputs.values()}
        inputs = [t for t in sorted(rec.topics) if t not in own]
        events = recorded_events(rec, names, inputs if copy else (), copy)
        runner = rn.runner_from_metadata(rec.metadata)
        return runner, events, names, inputs, rec.metadata, 'events'
    if is_twin_recording(rec):
        params = dict((rec.metadata.get('parameters') or {}))
        if bearing is None and rec.metadata.get('bearing'):
            bearing = params_from_dict(rec.metadata['bearing'], source='recorded bearing')
    else:
        params = {}
    rig_params, events, inputs = rig_setup(rec, opts, note, copy)
    params.update(rig_params)
    params.update(overrides)
    params['record_dir'] = ''
    runner = rn.runner_from_parameters(params, bearing)
    metadata = output_metadata(params, runner.params)
    return runner, events, topic_map(metadata), inputs, metadata, 'inputs'


def replay(path: str | Path, out: str | Path | None = None, *, follow_events: bool = True,
           opts: InputOptions | None = None, bearing: Any = None,
           overrides: dict[str, Any] | None = None, storage: str = 'mcap',
           keep_results: bool = False, copy_inputs: bool = False,
           warn: Callable[[str], None] | None = None) -> ReplayResult:
    """
    Replay a bag offline; see the module docstring.

    Options:
        path: input bag (bag directory, storage file, or directory of segments).
        out: output bag directory to create (None: no output bag).
        follow_events: follow the event log of a twin recording (else synthesise events).
        opts: how to find the inputs of a rig bag.
        bearing: BearingParams for a rig bag (None: the ``bearing`` parameter, 6304).
        overrides: node parameters for a rig bag (e.g. ``dt``, alarm thresholds).
        storage: storage of the output bag ('mcap' or 'sqlite3').
        keep_results: keep every StepResult in the result (for reports and tests).
        copy_inputs: copy the input messages into the output bag as well (for ``play``);
            the event log holds the input samples in any case.
        warn: called with remarks (skipped segments, ignored messages).

    """
    wall0 = time.perf_counter()
    notes: list[str] = []

    def note(line: str) -> None:
        notes.append(line)
        if warn is not None:
            warn(line)

    rec = open_bag(path, warn=note)
    writer = None
    try:
        if out is not None:
            writer = BagWriter(out, storage, {'format': 'bearing_twin.replay/1'})
        runner, events, names, inputs, metadata, source = build_runner(
            rec, follow_events, opts or InputOptions(), bearing, overrides or {}, note,
            writer.write if writer is not None and copy_inputs else None)
        if writer is not None:
            writer.set_custom_data(META_KEY, json.dumps(metadata, sort_keys=True))
        outputs = names.outputs
        replayed: dict[str, list[np.ndarray]] = {rel: [] for rel in outputs}
        results, model_s, span = _run(runner, events, names, writer, keep_results,
                                      replayed if source == 'events' else None)
    except BaseException:
        rec.close()
        if writer is not None:
            writer.abort()  # no half-written output bag
        raise
    if writer is not None:
        writer.close()
    diffs = []
    if source == 'events':
        diffs = recorded_diffs(rec, outputs, replayed)
    rec.close()
    return ReplayResult(source, results, diffs, span, time.perf_counter() - wall0,
                        writer.count if writer is not None else 0, notes, metadata, inputs,
                        model_s)


def _run(runner: rn.TwinRunner, events: list[tuple[int, dict]], names: TopicMap,
         writer: BagWriter | None, keep: bool, replayed: dict | None
         ) -> tuple[list, float, float]:
    """
    Apply the events; write outputs and the event log (one JSON list per chunk).

    Returns the results (if ``keep``), the wall time spent in the runner (s) and the model
    time covered (s). ``replayed`` collects the numbers of every output for comparisons.
    """
    outputs = names.outputs
    results = []
    t_first = t_last = None
    clock = time.perf_counter
    model_s = 0.0
    batch: list[dict] = []
    batch_ns = 0
    dumps = _EVENT_LOG.encode
    encode = codec.encode
    if writer is not None:
        writer.connection(names.events, STRING)
        for name, msgtype in outputs.values():
            writer.connection(name, msgtype)
    for seq, (t_ns, event) in enumerate(events):
        c0 = clock()
        result = runner.apply(event)
        model_s += clock() - c0
        if writer is not None:
            batch.append(dict(event, seq=seq))
            batch_ns = t_ns
        if result is None:
            continue
        if writer is not None:
            writer.write(names.events, STRING, batch_ns,
                         _string_cdr(dumps(batch).encode()))
            batch = []
        if t_first is None:
            t_first = result.t
        t_last = result.t
        if keep:
            results.append(result)
        if writer is None and replayed is None:
            continue
        out_ns = int(round(result.t * 1e9))
        for rel, fields in result_messages(result):
            topic, msgtype = outputs[rel]
            if replayed is not None:
                replayed[rel].append(field_values(msgtype, fields))
            if writer is not None:
                writer.write(topic, msgtype, out_ns, encode(msgtype, fields))
    if writer is not None and batch:
        writer.write(names.events, STRING, batch_ns,
                     _string_cdr(dumps(batch).encode()))
    span = (t_last - t_first) if t_first is not None else 0.0
    return results, model_s, span


def _string_cdr(text: bytes) -> bytes:
    return b'\x00\x01\x00\x00' + struct.pack('<I', len(text) + 1) + text + b'\x00'


def recorded_diffs(rec: Recording, outputs: dict[str, tuple[str, str]],
                   replayed: dict[str, list[np.ndarray]]) -> list[TopicDiff]:
    """Compare the recorded outputs of a twin recording with the replayed ones."""
    by_name = {name: rel for rel, (name, _) in outputs.items()}
    recorded: dict[str, list[np.ndarray]] = {rel: [] for rel in outputs}
    present = [name for name in by_name if name in rec.topics]
    for topic, msgtype, _, data in rec.messages(present):
        recorded[by_name[topic]].append(codec.values_of(msgtype, data, topic))
    return [compare(recorded[rel], replayed[rel], outputs[rel][0], UNITS[rel])
            for rel in outputs if outputs[rel][0] in rec.topics or replayed[rel]]
