"""One rosbag2 bag per recording, read back by independent readers; bags of other writers."""

import copy
import os
from pathlib import Path
import signal
import struct
import subprocess
import sys
import textwrap
import time

from bearing_twin.bag import codec, open_bag, ReaderError, SegmentedRecorder, WriterError
from bearing_twin.bag import recorder as recorder_module
from bearing_twin.bag import rosbag2 as rb
from bearing_twin.bag.typestore import typestore
from bearing_twin.cli import main
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2McapWriter
import pytest
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'fixtures'))
from full_disk import FullDisk  # noqa: E402, I100

ROOT = Path(__file__).resolve().parents[2]
F64 = 'std_msgs/msg/Float64'
BOOL = 'std_msgs/msg/Bool'
JS = 'sensor_msgs/msg/JointState'
LATCHED = [rb.qos_profile(depth=1, durability='transient_local')]
RELIABLE = [rb.qos_profile()]


def f64(value):
    return bytes(typestore().serialize_cdr(typestore().types[F64](data=value), F64))


def boolean(value):
    return bytes(typestore().serialize_cdr(typestore().types[BOOL](data=value), BOOL))


class FakeClock:

    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def qos_of(topic):
    return LATCHED if topic == '/skid' else RELIABLE


def record(directory, n=60, segment_s=1.0, **kw):
    """Write n speed samples, a skid flag every 25, a file every segment_s (fake clock)."""
    clock = FakeClock()
    rec = SegmentedRecorder(directory, segment_s=segment_s, metadata={'who': 'test'},
                            clock=clock, background=False, qos=qos_of, **kw)
    skids = 0
    for k in range(n):
        clock.t = k * 0.1
        t_ns = 1_000_000_000 + k * 1_000_000
        if k % 25 == 0:
            rec.write('/skid', BOOL, t_ns, boolean(k % 50 == 0))
            skids += 1
        rec.write('/shaft_speed', F64, t_ns, f64(float(k)))
    return rec, skids


def test_recording_is_one_bag_that_independent_readers_decode(tmp_path):
    out = tmp_path / 'run'
    rec, skids = record(out)
    rec.close()
    info = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['ros_distro'] == 'jazzy'
    assert info['storage_identifier'] == 'mcap'
    names = [f'run_{k}.mcap' for k in range(6)]
    assert info['relative_file_paths'] == names == [f['path'] for f in info['files']]
    assert sorted(p.name for p in out.glob('*.mcap')) == sorted(names)
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert topics['/skid']['topic_metadata']['offered_qos_profiles'][0]['durability'] == \
        'transient_local'
    assert topics['/shaft_speed']['topic_metadata']['offered_qos_profiles'][0]['reliability'] \
        == 'reliable'
    # decode every message of every file with mcap + mcap-ros2-support; compare with the YAML
    totals = {}
    for entry in info['files']:
        per_topic = {}
        with open(out / entry['path'], 'rb') as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            for channel in summary.channels.values():
                qos = yaml.safe_load(channel.metadata['offered_qos_profiles'])
                assert qos == qos_of(channel.topic)
                msgtype = summary.schemas[channel.schema_id].name
                assert channel.metadata['topic_type_hash'] == typestore().hash_rihs01(msgtype)
            times = []
            for _, channel, message, decoded in reader.iter_decoded_messages():
                per_topic[channel.topic] = per_topic.get(channel.topic, 0) + 1
                times.append(message.log_time)
                if channel.topic == '/shaft_speed':
                    assert decoded.data == (message.log_time - 1_000_000_000) / 1e6
        assert sum(per_topic.values()) == entry['message_count']
        # each file its own start and duration (as rosbag2's reindexer computes them)
        assert entry['starting_time']['nanoseconds_since_epoch'] == min(times)
        assert entry['duration']['nanoseconds'] == max(times) - min(times)
        for topic, n in per_topic.items():
            totals[topic] = totals.get(topic, 0) + n
    assert totals == {name: t['message_count'] for name, t in topics.items()}
    assert sum(totals.values()) == info['message_count']
    # the latched /skid is written once per publication, as rosbag2 Jazzy records it
    assert totals['/skid'] == skids == 3
    starts = [f['starting_time']['nanoseconds_since_epoch'] for f in info['files']]
    assert starts == sorted(set(starts)) and starts[0] == 1_000_000_000
    assert info['starting_time']['nanoseconds_since_epoch'] == starts[0]
    last = info['files'][-1]
    assert info['duration']['nanoseconds'] == (last['starting_time']['nanoseconds_since_epoch']
                                               + last['duration']['nanoseconds'] - starts[0])
    # the reindexer, from the files alone, writes the same files and counts
    doc = rb.reindex(out)['rosbag2_bagfile_information']
    assert doc['files'] == info['files']
    assert ({t['topic_metadata']['name']: t['message_count']
             for t in doc['topics_with_message_count']}
            == {name: t['message_count'] for name, t in topics.items()})
    # rosbags opens the root as one bag
    with Reader(out) as reader:
        assert reader.message_count == info['message_count']
        assert sum(1 for _ in reader.messages()) == info['message_count']
    # the twin reads every latched message once, and every sample in order
    bag = open_bag(out)
    assert sum(1 for _ in bag.messages(['/skid'])) == skids
    assert bag.counts == {'/skid': skids, '/shaft_speed': 60}
    values = [struct.unpack_from('<d', d, 4)[0] for _, _, _, d in bag.messages(['/shaft_speed'])]
    assert values == [float(k) for k in range(60)]
    assert bag.metadata == {'who': 'test'}
    assert not (out / '.splits').exists()


CHILD = ROOT / 'test' / 'fixtures' / 'recording_child.py'
"""Records until it is killed (its own process)."""


def test_reindex_rebuilds_the_metadata_after_sigkill(tmp_path, capsys):
    out = tmp_path / 'killed'
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    child = subprocess.Popen([sys.executable, str(CHILD), str(out)], env=env)
    try:
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and len(list(out.glob('killed_*.mcap'))) < 3:
            time.sleep(0.05)
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(5)
    complete = rb.split_files(out)
    assert len(complete) >= 3
    (out / 'metadata.yaml').unlink()
    warnings = []
    bag = open_bag(out, warn=warnings.append)
    assert any('no metadata.yaml' in w and 'reindex' in w for w in warnings), warnings
    n = bag.message_count
    bag.close()
    assert main(['reindex', str(out)]) == 0
    assert 'wrote' in capsys.readouterr().out
    info = rb.read_metadata(out)
    assert info['relative_file_paths'] == [p.name for p in complete]
    assert info['message_count'] == n == sum(f['message_count'] for f in info['files'])
    with Reader(out) as reader:
        values = [struct.unpack_from('<d', d, 4)[0] for _, _, d in reader.messages()]
    assert values == [float(k) for k in range(len(values))] and len(values) == n
    assert open_bag(out).metadata == {'who': 'child'}


def write_foreign_mcap(path, n=2001):
    """Write a JointState MCAP with mcap-ros2-support (its channels carry no QoS metadata)."""
    msgdef, _ = typestore().generate_msgdef(JS, ros_version=2)
    with open(path, 'wb') as f:
        writer = Ros2McapWriter(f)
        schema = writer.register_msgdef(JS, msgdef)
        for k in range(n):
            t = 1_000_000_000 + k * 1_000_000
            writer.write_message('/gearbox/joint_states', schema, {
                'header': {'stamp': {'sec': t // 10**9, 'nanosec': t % 10**9}, 'frame_id': ''},
                'name': ['shaft'], 'position': [0.0], 'velocity': [k * 0.1], 'effort': [0.0]},
                log_time=t, publish_time=t)
        writer.finish()


def hand_written_metadata(directory, files, topics):
    """Write a v9 metadata.yaml as a person would, with QoS that the channels lack."""
    doc = {'rosbag2_bagfile_information': {
        'version': 9, 'storage_identifier': 'mcap',
        'duration': {'nanoseconds': 2_000_000_000},
        'starting_time': {'nanoseconds_since_epoch': 1_000_000_000},
        'message_count': sum(t[2] for t in topics),
        'topics_with_message_count': [
            {'topic_metadata': {'name': name, 'type': msgtype, 'serialization_format': 'cdr',
                                'offered_qos_profiles': copy.deepcopy(RELIABLE)},
             'message_count': count} for name, msgtype, count in topics],
        'compression_format': '', 'compression_mode': '',
        'relative_file_paths': list(files), 'files': [], 'custom_data': None,
        'ros_distro': 'jazzy'}}
    (directory / 'metadata.yaml').write_text(yaml.safe_dump(doc, sort_keys=False))


def test_bag_of_another_writer_with_and_without_metadata(tmp_path, capsys):
    bag_dir = tmp_path / 'rig'
    bag_dir.mkdir()
    write_foreign_mcap(bag_dir / 'rig_0.mcap')
    hand_written_metadata(bag_dir, ['rig_0.mcap'], [('/gearbox/joint_states', JS, 2001)])
    # rosbags alone finds the topic but yields nothing: its QoS does not match the channel's
    with Reader(bag_dir) as reader:
        assert reader.message_count == 2001 and sum(1 for _ in reader.messages()) == 0
    bag = open_bag(bag_dir)
    assert bag.counts == {'/gearbox/joint_states': 2001}
    assert sum(1 for _ in bag.messages()) == 2001
    bag.close()
    args = ['--load-value', '5', '--speed-joint', 'shaft', '--quiet']
    assert main(['replay', str(bag_dir), *args]) == 0
    assert main(['report', str(bag_dir), '--out', str(tmp_path / 'rep'), '--load-value', '5',
                 '--speed-joint', 'shaft']) == 0
    # without metadata.yaml: read all the same, and told how to write one
    (bag_dir / 'metadata.yaml').unlink()
    warnings = []
    bag = open_bag(bag_dir, warn=warnings.append)
    assert bag.counts == {'/gearbox/joint_states': 2001}
    assert warnings and 'reindex' in warnings[0] and 'not closed' not in warnings[0]
    assert main(['replay', str(bag_dir), *args]) == 0
    capsys.readouterr()


def test_a_listed_topic_that_yields_nothing_says_why(tmp_path):
    bag_dir = tmp_path / 'rig'
    bag_dir.mkdir()
    write_foreign_mcap(bag_dir / 'rig_0.mcap', n=10)
    hand_written_metadata(bag_dir, ['rig_0.mcap'], [
        ('/gearbox/joint_states', JS, 10), ('/gearbox/load', F64, 10)])
    bag = open_bag(bag_dir)
    with pytest.raises(ReaderError, match='listed in .*metadata.yaml with 10 messages but none'):
        bag.require('/gearbox/load')
    assert main(['replay', str(bag_dir), '--load-topic', '/gearbox/load', '--quiet']) == 2


def test_sqlite3_bag_of_rosbags(tmp_path):
    path = tmp_path / 'sq'
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conn = writer.add_connection('/shaft_speed', F64, typestore=typestore())
        for k in range(100):
            writer.write(conn, 1_000_000_000 + k * 10_000_000, f64(float(k)))
    bag = open_bag(path)
    assert bag.counts == {'/shaft_speed': 100}
    assert main(['replay', str(path), '--load-value', '2', '--quiet']) == 0


def test_write_error_stops_the_recording_cleanly(tmp_path, monkeypatch):
    """Issue 10 case 4: a full disk keeps the complete files; they replay without a flag."""
    monkeypatch.setitem(recorder_module.TwinWriter.STORAGE_PLUGINS, StoragePlugin.MCAP,
                        FullDisk)
    monkeypatch.setattr(FullDisk, 'full', False)
    out = tmp_path / 'full'
    clock = FakeClock()
    rec = SegmentedRecorder(out, segment_s=1.0, clock=clock, background=False, qos=qos_of)
    k = 0
    for k in range(25):  # files 0 and 1 complete, file 2 open
        clock.t = k * 0.1
        rec.write('/shaft_speed', F64, 1_000_000_000 + k * 1_000_000, f64(float(k)))
    FullDisk.full = True
    with pytest.raises(WriterError, match='No space left on device'):
        for k in range(25, 40):  # closing file 2 fails
            clock.t = k * 0.1
            rec.write('/shaft_speed', F64, 1_000_000_000 + k * 1_000_000, f64(float(k)))
    assert 'No space left on device' in rec.error and '2 complete file' in rec.error
    with pytest.raises(WriterError):
        rec.write('/shaft_speed', F64, 2_000_000_000, f64(0.0))
    rec.close()  # quiet: the error was reported by write
    assert [p.name for p in rec.segments] == ['full_0.mcap', 'full_1.mcap']
    warnings = []
    bag = open_bag(out, warn=warnings.append)
    assert not warnings
    values = [struct.unpack_from('<d', d, 4)[0] for _, _, _, d in bag.messages()]
    assert values == [float(k) for k in range(20)]


TYPE_BAG = textwrap.dedent("""
    import sys
    from rosbags.rosbag2 import StoragePlugin, Writer
    with Writer(sys.argv[1], version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection('/zen', 'this/msg/Zen', msgdef='string data',
                             rihs01='RIHS01_' + '0' * 64)
        w.write(c, 10**9, b'\\x00\\x01\\x00\\x00\\x02\\x00\\x00\\x00a\\x00')
""")


def run_cli(*args):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, '-m', 'bearing_twin', *args], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.ros
def test_play_never_imports_a_type_named_by_a_bag(tmp_path):
    """Issue 10 case 10: ``this/msg/Zen`` imported Python's ``this`` before it was refused."""
    bag = tmp_path / 'zen'
    subprocess.run([sys.executable, '-c', TYPE_BAG, str(bag)], check=True,
                   env=dict(os.environ, PYTHONPATH=str(ROOT)))
    res = run_cli('play', str(bag), '--all', '--wait', '0', '--delay', '0')
    assert res.returncode == 2, res
    assert 'Beautiful is better than ugly' not in res.stdout + res.stderr
    assert 'this/msg/Zen' in res.stderr and len(res.stderr.strip().splitlines()) == 1


@pytest.mark.ros
def test_play_refuses_stamps_that_go_backwards(tmp_path):
    """Issue 10 case 11: play published a bag whose stamps go backwards and exited 0."""
    path = tmp_path / 'back'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/joint_states', JS, typestore=typestore())
        for k in range(20):
            stamp = 5.0 + (k if k != 10 else 2)  # the 11th message is stamped 8 s back
            writer.write(conn, 1_000_000_000 + k * 1_000_000, codec.encode(JS, {
                'stamp': stamp, 'frame_id': '', 'name': ['shaft'], 'position': [],
                'velocity': [1.0], 'effort': []}))
    res = run_cli('play', str(path), '--wait', '0', '--delay', '0')
    assert res.returncode == 2, res
    assert 'stamps go backwards on /joint_states' in res.stderr
    assert 'published' not in res.stdout


def test_files_end_only_at_marks(tmp_path):
    """A file that ended inside a chunk left the complete files a chunk's outputs short."""
    clock = FakeClock()
    rec = SegmentedRecorder(tmp_path / 'm', segment_s=1.0, clock=clock, background=False,
                            on_marks=True)
    for chunk in range(10):
        rec.mark()  # the node marks the start of each callback
        for k in range(5):  # one chunk: five messages, 0.1 s of wall time each
            clock.t = chunk * 0.5 + k * 0.1
            rec.write('/shaft_speed', F64, 1_000_000_000 + (chunk * 5 + k) * 1_000_000,
                      f64(float(chunk * 5 + k)))
    rec.close()
    counts = [f['message_count'] for f in rb.read_metadata(tmp_path / 'm')['files']]
    assert len(counts) >= 3 and all(n % 5 == 0 for n in counts), counts
    assert sum(counts) == 50
