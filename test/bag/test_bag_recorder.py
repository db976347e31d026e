"""SegmentedRecorder: one bag of split files, metadata, durability under SIGKILL."""

import os
from pathlib import Path
import signal
import struct
import subprocess
import sys
import time

from bearing_twin.bag import codec, open_bag, SegmentedRecorder
from bearing_twin.bag.typestore import typestore
from bearing_twin.interface import cdr
from bearing_twin.interface.topics import output_messages, OUTPUT_TOPICS
from bearing_twin.model import preset, Twin
import pytest

ROOT = Path(__file__).resolve().parents[2]
F64 = 'std_msgs/msg/Float64'


def f64(value: float) -> bytes:
    return bytes(typestore().serialize_cdr(typestore().types[F64](data=value), F64))


class FakeClock:

    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_segments_rotate_and_read_back(tmp_path, storage):
    clock = FakeClock()
    meta = {'params': {'joint_name': 'shaft'}, 'bearing': {'name': '6304', 'N_b': 7}}
    rec = SegmentedRecorder(tmp_path / 'rec', storage=storage, segment_s=1.0, metadata=meta,
                            clock=clock, background=False)
    for k in range(50):
        clock.t = k * 0.1  # 5 s of wall time: 5 segments
        rec.write('/shaft_speed', F64, 1_000_000_000 + k * 1_000_000, f64(float(k)))
    rec.close()
    rec.close()  # idempotent
    assert len(rec.segments) == 5
    bag = open_bag(tmp_path / 'rec')
    assert bag.segments == rec.segments
    assert bag.metadata == meta
    assert bag.topics == {'/shaft_speed': F64}
    values = [decode(d) for _, _, _, d in bag.messages()]
    assert values == [float(k) for k in range(50)]
    # one rosbag2 bag: the split files at the root, listed in its metadata.yaml
    assert [p.parent for p in rec.segments] == [tmp_path / 'rec'] * 5
    assert (tmp_path / 'rec' / 'metadata.yaml').is_file()
    # each split file can be read on its own
    one = open_bag(rec.segments[2])
    assert one.metadata == meta
    assert one.message_count == 10


def decode(data: bytes) -> float:
    return struct.unpack_from('<d', data, 4)[0]


def test_refuses_non_empty_directory(tmp_path):
    (tmp_path / 'x').write_text('')
    with pytest.raises(ValueError, match='not empty'):
        SegmentedRecorder(tmp_path)


CHILD = ROOT / 'test' / 'fixtures' / 'recording_child.py'
"""Records until it is killed (its own process)."""


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_sigkill_keeps_closed_segments(tmp_path, storage):
    out = tmp_path / 'rec'
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    child = subprocess.Popen([sys.executable, str(CHILD), str(out), storage], env=env)
    try:
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            closed = list(out.glob('rec_*.*')) if out.exists() else []
            if len(closed) >= 3:
                break
            time.sleep(0.05)
        else:
            pytest.fail('the child closed no segments')
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(5)
    assert child.returncode == -signal.SIGKILL
    warnings = []
    bag = open_bag(out, warn=warnings.append)
    closed = sorted(out.glob('rec_*.*'), key=lambda p: int(p.stem.rsplit('_', 1)[1]))
    # every complete file is listed, but the one moved in as the kill came may not be yet
    assert bag.segments == closed[:len(bag.segments)] and len(bag.segments) >= len(closed) - 1
    assert bag.metadata == {'who': 'child'}
    values = [decode(d) for _, _, _, d in bag.messages()]
    # everything up to the last closed segment is there, in order, without gaps
    assert len(values) >= 3
    assert values == [float(k) for k in range(len(values))]
    if list((out / '.splits').iterdir()):
        assert any('never closed' in w for w in warnings)


def test_fast_encoders_equal_the_rosbags_serialiser():
    out = Twin(preset('6304'), omega_i=100.0, W=1.0).sample()
    for topic in OUTPUT_TOPICS:
        fields = output_messages(out)[topic.name]
        data = codec.encode(topic.msgtype, fields)
        assert data == codec.encode_generic(topic.msgtype, fields), topic.name
        assert typestore().deserialize_cdr(data, topic.msgtype) is not None
    for names, pos, eff in (([], [], []), (['x'], [1.0], [2.0]), (['ab', 'c'], [], [])):
        js = {'stamp': 1.25, 'frame_id': 'ab' * len(names), 'name': names, 'position': pos,
              'velocity': [3.0] * len(names), 'effort': eff}
        data = codec.encode('sensor_msgs/msg/JointState', js)
        assert data == codec.encode_generic('sensor_msgs/msg/JointState', js)
        stamp, got_names, vel = cdr.joint_state_parts(data)
        assert stamp == 1_250_000_000 and got_names == names and vel == js['velocity']
