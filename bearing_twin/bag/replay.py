"""
Offline replay of a bag through the same runner as the node.

The runner is :class:`~bearing_twin.engine.runner.TwinRunner`.

Two sources of events (``docs/architecture.md``):

- a twin recording (its metadata names the runner format and it holds the event log on
  ``<node>/events``): the recorded events are applied in order to a fresh runner built from
  the recorded parameters and bearing, which reproduces the live outputs to rounding; the
  recorded outputs are then compared with the replayed ones;
- any other bag (``ros2 bag record`` on a rig): speed and load events are synthesised from
  the input messages by the input adapters of the node (:mod:`.rig`: header stamp if > 0,
  else the bag's receive time) and chunk events are added on a fixed period.

The output bag has the layout of a twin recording: the outputs on the topics and types the
live node publishes, ``/diagnostics``, the skid Bool and the event log (one JSON list of
events per chunk), with the runner's metadata, and optionally the input messages as read;
it can be replayed and reported in turn.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
import struct
import time
from typing import Any, Callable

import numpy as np

from . import codec
from . import rosbag2 as rb
from .errors import ReaderError
from .format import FORMAT, META_KEY
from .reader import open_bag, Recording
from .recorder import BagWriter
from .recording import (is_twin_metadata, recorded_bearing, recording_metadata,
                        runner_from_metadata, topic_map, TopicMap)
from .rig import InputOptions, rig_setup
from ..engine.runner import EVENT_KINDS, runner_from_parameters, TwinRunner
from ..interface import topics as tp
from ..interface.stamps import ns_of_seconds
from ..progress import Progress

__all__ = ['InputOptions', 'ReplayResult', 'TopicDiff', 'recorded_events', 'replay',
           'topic_map']

_EVENT_LOG = json.JSONEncoder(sort_keys=True)
"""JSON of the event log, as ``json.dumps(events, sort_keys=True)`` (built once)."""


# ----------------------------------------------------------------------------------------
# Twin recordings
# ----------------------------------------------------------------------------------------
def _string(data: bytes) -> str:
    """Text of a std_msgs/msg/String from its CDR bytes."""
    if len(data) < 8:
        raise ReaderError('corrupt std_msgs/msg/String in the event log')
    (n,) = struct.unpack_from('<I' if data[1] == 1 else '>I', data, 4)
    if 8 + n > len(data):
        raise ReaderError('corrupt std_msgs/msg/String in the event log (truncated)')
    return data[8:8 + n].rstrip(b'\x00').decode('utf-8', 'replace')


def is_twin_recording(rec: Recording) -> bool:
    """Tell whether the bag holds runner metadata (:func:`.recording.recording_metadata`)."""
    return is_twin_metadata(rec.metadata)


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
        raise ReaderError(f'twin recording without event log: {topic} is missing (available: '
                          f'{rec.topic_list()}); use --ignore-events to replay its inputs')
    rec.require(topic, (tp.STRING,))
    events: list[tuple[int, dict]] = []
    for name, msgtype, t_ns, data in rec.messages([topic, *others]):
        if name != topic:
            copy(name, msgtype, t_ns, data)
            continue
        text = _string(data)
        try:
            value = json.loads(text)
        except ValueError:
            raise ReaderError(f'corrupt event on {topic} at {t_ns * 1e-9:.6f} s (not JSON)') \
                from None
        for ev in (value if isinstance(value, list) else [value]):
            if not isinstance(ev, dict) or ev.get('kind') not in EVENT_KINDS:
                raise ReaderError(f'bad event on {topic} at {t_ns * 1e-9:.6f} s: {text[:80]}')
            events.append((t_ns, ev))
    if any('seq' in ev for _, ev in events):
        events.sort(key=lambda e: e[1].get('seq', 0))
    if not events:
        raise ReaderError(f'the event log {topic} is empty')
    return events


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
        runner = runner_from_metadata(rec.metadata)
        return runner, events, names, inputs, rec.metadata, 'events'
    if is_twin_recording(rec):
        params = dict((rec.metadata.get('parameters') or {}))
        if bearing is None:
            bearing = recorded_bearing(rec.metadata)
    else:
        params = {}
    rig_params, events, inputs = rig_setup(rec, opts, note, copy)
    params.update(rig_params)
    params.update(overrides)
    params['record_dir'] = ''
    runner = runner_from_parameters(params, bearing)
    metadata = recording_metadata(params, runner.params)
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
    own_qos: dict[str, list] = {}

    def offered(topic: str) -> list:
        """Return the QoS of a topic in the output bag (the live node's, or as recorded)."""
        if topic in own_qos:
            return own_qos[topic]
        return rec.qos(topic) if topic in rec.topics else [rb.qos_profile()]

    try:
        if out is not None:
            writer = BagWriter(out, storage, {'format': FORMAT}, qos=offered)
        runner, events, names, inputs, metadata, source = build_runner(
            rec, follow_events, opts or InputOptions(), bearing, overrides or {}, note,
            writer.write if writer is not None and copy_inputs else None)
        if writer is not None:
            writer.set_custom_data(META_KEY, json.dumps(metadata, sort_keys=True))
        outputs = names.outputs
        for topic in tp.PUBLISHED:
            own_qos[outputs[topic.name][0]] = [
                rb.qos_profile(depth=1, durability='transient_local') if topic.latched
                else rb.qos_profile()]
        replayed: dict[str, list[tuple[int, np.ndarray]]] = {rel: [] for rel in outputs}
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


def _run(runner: TwinRunner, events: list[tuple[int, dict]], names: TopicMap,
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
        writer.connection(names.events, tp.STRING)
        for name, msgtype in outputs.values():
            writer.connection(name, msgtype)
    # progress (stderr; bearing_twin.progress): model time replayed of the events' span
    t_start = events[0][1].get('t', 0.0) if events else 0.0
    bar = Progress('replay', max(events[-1][1].get('t', 0.0) - t_start, 0.0) if events else 0.0)
    for seq, (t_ns, event) in enumerate(events):
        c0 = clock()
        result = runner.apply(event)
        model_s += clock() - c0
        if result is not None:
            bar.update(min(max(result.t - t_start, 0.0), bar.total))
        if writer is not None:
            batch.append(dict(event, seq=seq))
            batch_ns = t_ns
        if result is None:
            continue
        if writer is not None:
            writer.write(names.events, tp.STRING, batch_ns,
                         _string_cdr(dumps(batch).encode()))
            batch = []
        if t_first is None:
            t_first = result.t
        t_last = result.t
        if keep:
            results.append(result)
        if writer is None and replayed is None:
            continue
        out_ns = ns_of_seconds(result.t)
        for row, fields in tp.result_messages(result):
            topic, msgtype = outputs[row.name]
            if replayed is not None:
                replayed[row.name].append((out_ns, row.numbers(fields)))
            if writer is not None:
                writer.write(topic, msgtype, out_ns, encode(msgtype, fields))
    if writer is not None and batch:
        writer.write(names.events, tp.STRING, batch_ns,
                     _string_cdr(dumps(batch).encode()))
    bar.close()
    span = (t_last - t_first) if t_first is not None else 0.0
    return results, model_s, span


def _string_cdr(text: bytes) -> bytes:
    return b'\x00\x01\x00\x00' + struct.pack('<I', len(text) + 1) + text + b'\x00'


def recorded_diffs(rec: Recording, outputs: dict[str, tuple[str, str]],
                   replayed: dict[str, list[tuple[int, np.ndarray]]]) -> list[TopicDiff]:
    """
    Compare the recorded outputs of a twin recording with the replayed ones.

    Both sides are stamped with the result's model time and paired in the order of
    (stamp, values). After a clock jump back the outputs of a topic overlap in time; a bag
    gives them in time order, not in the order they were made, so pairing by position alone
    reported a mismatch although every value was reproduced.
    """
    rows = {outputs[row.name][0]: row for row in tp.PUBLISHED}
    recorded: dict[str, list[tuple[int, np.ndarray]]] = {rel: [] for rel in outputs}
    present = [name for name in rows if name in rec.topics]
    for topic, _, t_ns, data in rec.messages(present):
        recorded[rows[topic].name].append((t_ns, codec.numbers(rows[topic], data, topic)))
    return [compare(_in_order(recorded[row.name]), _in_order(replayed[row.name]), name,
                    row.unit)
            for name, row in rows.items() if name in rec.topics or replayed[row.name]]


def _in_order(stamped: list[tuple[int, np.ndarray]]) -> list[np.ndarray]:
    """Return the numbers of stamped messages, ordered by stamp, then by value (NaN as 0)."""
    def key(item: tuple[int, np.ndarray]) -> tuple:
        t_ns, numbers = item
        return (t_ns, tuple(np.nan_to_num(np.asarray(numbers, dtype=float).ravel()).tolist()))
    return [numbers for _, numbers in sorted(stamped, key=key)]
