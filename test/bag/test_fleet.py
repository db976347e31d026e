"""
bearing-twin fleet on a LocalCluster of worker processes: rows equal to single replays.

Twenty small rig bags (1 s each, written with plain rosbags by test/fixtures/bag_data.py),
two of them broken. Each row is checked against ``bearing-twin replay`` of the same bag run
alone in this process: its figures equal, and the kept output bag equal message by message
(topic, time, bytes, read back with rosbags) to the single replay's output bag. A worker
killed in the middle leaves every bag done once; a second run skips every bag; a bag whose
content changes is replayed again.
"""

import csv
import math
import os
from pathlib import Path
import shutil
import signal
import sys
import time

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'fixtures'))
import bag_data  # noqa: E402, I100

pytest.importorskip('dask.distributed')
pytest.importorskip('pyarrow')

from bearing_twin import cli  # noqa: E402
from bearing_twin.bag import worker_pinning  # noqa: E402
from bearing_twin.bag.fleet import content_hash, figures, find_bags, FleetJob  # noqa: E402
from bearing_twin.bag.fleet_run import local_cluster, read_table, run_fleet  # noqa: E402
from bearing_twin.bag.replay import replay  # noqa: E402
from bearing_twin.bag.rig import InputOptions  # noqa: E402
from bearing_twin.bag.worker_pinning import spread_cores  # noqa: E402
from bearing_twin.model import preset  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402

N_GOOD = 18
DAY_NS = 86_400 * 10**9
FIGURES = ('source', 'speed_min_rpm', 'speed_max_rpm', 'load_min_N', 'load_max_N',
           'samples_used', 'samples_rejected', 'chunks', 'cage_slip_peak_pct',
           'time_in_warn_s', 'time_in_error_s', 'alarm_count', 'sliding_energy_J',
           'agreement_rms_rad_s', 'p0_peak_Pa', 'q_peak_W_m2', 'energy_density_peak_J_m2',
           'time_below_min_load_s', 'lowest_load_over_min_load', 'model_s')


def rig_bag(path, k, duration=1.0, rate=500, load=None):
    """Write a run-up of the fixture rig: 0 -> 1000 + 250 k rpm in 0.5 s, 1 + 3 k N, day k."""
    rpm = 1000.0 + 250.0 * k
    load = 1.0 + 3.0 * k if load is None else load
    t0 = bag_data.T0_NS + k * DAY_NS
    msgs = []
    for i in range(int(round(duration * rate)) + 1):
        ns = t0 + i * (10**9 // rate)
        w = min(i / rate / 0.5, 1.0) * rpm * bag_data.RPM
        msgs.append(('/gearbox/joint_states', 'sensor_msgs/msg/JointState', ns + 300_000,
                     bag_data.joint_state(ns, [3.0 * w, w, w / 3.0])))
        msgs.append(('/gearbox/load_cell', 'geometry_msgs/msg/WrenchStamped', ns + 300_000,
                     bag_data.wrench(ns, 0.6 * load, -0.8 * load)))
    return bag_data.write_bag(path, msgs)


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp('fleet_bags')
    good = [rig_bag(root / f'site{k % 3}' / f'run_{k:02d}', k) for k in range(N_GOOD)]
    corrupt = root / 'site0' / 'corrupt.mcap'
    corrupt.write_bytes(b'not an mcap file at all' * 10)
    no_speed = bag_data.write_bag(root / 'site1' / 'no_speed', [
        ('/gearbox/oil_temperature', 'std_msgs/msg/Float64', bag_data.T0_NS + k * 10**8,
         bag_data.float64(40.0)) for k in range(10)])
    return root, [p.resolve() for p in good], [corrupt.resolve(), no_speed.resolve()]


@pytest.fixture(scope='module')
def cluster():
    # the command's own local cluster: two workers, each pinned to a core
    client, lc, pinned = local_cluster(2)
    assert pinned == (expected_cores() is not None)
    try:
        yield lc, client
    finally:
        client.close()
        lc.close()


def thread_cores(client):
    """{worker name: [the cores each of its threads may run on]}, read in /proc."""
    def cores():
        return [sorted(os.sched_getaffinity(int(tid))) for tid in os.listdir('/proc/self/task')]
    info = client.scheduler_info()['workers']
    return {info[addr]['name']: got for addr, got in client.run(cores).items()}


def expected_cores():
    """{worker name: [core]} if two workers fit on this machine's cores, else None."""
    mine = spread_cores()
    return {0: [mine[0]], 1: [mine[1]]} if len(mine) >= 2 else None


def wait_pinned(client, want, timeout=30.0):
    """Return thread_cores once every worker's threads are on its core (or at the timeout)."""
    end = time.monotonic() + timeout
    while True:
        got = thread_cores(client)
        if all(c == want.get(name) for name, per in got.items() for c in per) or \
                time.monotonic() > end:
            return got
        time.sleep(0.2)


OPTS = InputOptions(speed_joint='shaft')


@pytest.fixture(scope='module')
def singles(bags, tmp_path_factory):
    """For each good bag: the output bag of ``bearing-twin replay`` and its row figures."""
    out = tmp_path_factory.mktemp('fleet_singles')
    ref = {}
    for bag in bags[1]:
        single = out / bag.name
        rc = cli.main(['replay', str(bag), '--out', str(single), '--speed-joint', 'shaft',
                       '--quiet'])
        assert rc == 0
        ref[str(bag)] = (single, figures(replay(bag, opts=OPTS, keep_results=True)))
    return ref


def messages(bag):
    """(topic, time ns, raw CDR bytes) of every message of a bag, read with rosbags."""
    with AnyReader([Path(bag)]) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


def values(bag, suffix):
    with AnyReader([Path(bag)]) as reader:
        conns = [c for c in reader.connections if c.topic.endswith(suffix)]
        return [reader.deserialize(raw, c.msgtype).data for c, _, raw in reader.messages(conns)]


def diagnostics(bag):
    with AnyReader([Path(bag)]) as reader:
        conns = [c for c in reader.connections if c.topic == '/diagnostics']
        return [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]


def same(a, b):
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return a == b


def same_rows(a, b):
    return len(a) == len(b) and all(r.keys() == q.keys() and all(same(r[k], q[k]) for k in r)
                                    for r, q in zip(a, b))


def check_rows(rows, bags, singles):
    root, good, broken = bags
    by_path = {r['path']: r for r in rows}
    assert sorted(by_path) == sorted(str(p) for p in good + broken)
    assert len(rows) == len(by_path)  # each bag once
    for bag in good:
        row = by_path[str(bag)]
        assert row['error'] == '', row['error']
        _, want = singles[str(bag)]
        diff = {k: (row[k], want[k]) for k in FIGURES if not same(row[k], want[k])}
        assert not diff, f'{bag.name}: {diff}'
        assert row['content_hash'] == content_hash(bag)
    for bag in broken:
        row = by_path[str(bag)]
        assert row['error'] and 'KilledWorker' not in row['error']
        assert math.isnan(row['cage_slip_peak_pct'])


def test_fleet_rows_equal_single_replays_and_bad_bags_are_rows(bags, cluster, singles,
                                                               tmp_path):
    root, good, broken = bags
    lc, client = cluster
    out = tmp_path / 'fleet'
    rig = tmp_path / 'rig.yaml'
    rig.write_text('speed_topic: /gearbox/joint_states\nspeed_joint: shaft\n'
                   'load_topic: /gearbox/load_cell\n')
    rc = cli.main(['fleet', str(root), '--out', str(out), '--rig', str(rig), '--keep-outputs',
                   '--cluster', lc.scheduler_address, '--quiet'])
    assert rc == len(broken)  # the exit code counts the failed bags
    rows = read_table(out)
    check_rows(rows, bags, singles)
    by_path = {r['path']: r for r in rows}
    assert {str(p) for p in broken} == {r['path'] for r in rows if r['error']}
    assert 'corrupt' in by_path[str(broken[0])]['error']
    assert '/gearbox/joint_states is not in' in by_path[str(broken[1])]['error']
    # the figures of the single replay's output bag, read independently
    for bag in good[:6]:
        single, _ = singles[str(bag)]
        row = by_path[str(bag)]
        slip = values(single, '/cage_slip')
        assert row['chunks'] == len(slip)
        assert row['cage_slip_peak_pct'] == max(abs(s) for s in slip if math.isfinite(s))
        assert row['sliding_energy_J'] == values(single, '/sliding_energy')[-1]
        for figure, topic in (('p0_peak_Pa', '/contact_pressure'),
                              ('q_peak_W_m2', '/friction_power_intensity')):
            peak = max(x for msg in values(single, topic) for x in msg if math.isfinite(x))
            assert row[figure] == peak > 0.0
        # the minimum load: the twin's own statuses on /diagnostics agree with the row
        loads = [(st.level, {kv.key: kv.value for kv in st.values})
                 for msg in diagnostics(single) for st in msg.status
                 if st.name.endswith('minimum load')]
        assert loads
        below = [float(v['radial_load_N']) < float(v['minimum_load_N']) for _, v in loads]
        assert [lv == 1 for lv, _ in loads] == below
        if any(below):
            assert row['time_below_min_load_s'] > 0.0 and row['lowest_load_over_min_load'] < 1.0
        if row['lowest_load_over_min_load'] >= 1.0:
            assert not any(below) and row['time_below_min_load_s'] == 0.0
        # and against SKF's rule on the rig's run-up: below Frm once the shaft passes n_star
        k = int(bag.name[-2:])
        rpm, load = 1000.0 + 250.0 * k, 1.0 + 3.0 * k
        kr, nu = (float(loads[0][1][key]) for key in ('kr', 'viscosity_mm2_s'))
        dm_mm = 2e3 * preset('6304').R_m
        n_star = 1000.0 / nu * (load / (1e3 * kr * (dm_mm / 100.0) ** 2)) ** 1.5  # rpm
        expected = 0.0 if n_star >= rpm else row['duration_s'] - 0.5 * n_star / rpm
        assert row['time_below_min_load_s'] == pytest.approx(expected, abs=0.03), (k, n_star)
        assert row['speed_max_rpm'] == pytest.approx(1000.0 + 250.0 * int(bag.name[-2:]),
                                                     rel=1e-9)
    assert any(by_path[str(b)]['time_below_min_load_s'] > 0.0 for b in good)
    # the kept outputs equal the single replay's output bag, message by message
    for bag in good:
        row = by_path[str(bag)]
        kept = Path(row['outputs'])
        assert kept.parent == out / 'outputs'
        assert messages(kept) == messages(singles[str(bag)][0]), bag.name
    # the CSV holds the same rows, floats exactly
    with open(out / 'fleet.csv', newline='') as fh:
        text = list(csv.DictReader(fh))
    assert len(text) == len(rows)
    for line in text:
        row = by_path[line['path']]
        assert float(line['cage_slip_peak_pct (%)']) == row['cage_slip_peak_pct'] or \
            math.isnan(row['cage_slip_peak_pct'])
        assert line['error'] == row['error']
    # report --fleet plots the table
    rc = cli.main(['report', '--fleet', str(out)])
    assert rc == 0
    pngs = sorted((out / 'report').glob('*.png'))
    assert [p.name for p in pngs] == ['fleet_energy_date.png', 'fleet_q_date.png',
                                      'fleet_slip_date.png', 'fleet_slip_load.png']
    assert all(p.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and p.stat().st_size > 5000
               for p in pngs)


def test_a_worker_killed_in_the_middle_leaves_every_bag_done_once(bags, cluster, singles,
                                                                  tmp_path):
    root, good, broken = bags
    lc, client = cluster
    killed = []

    def kill_one(row, client):
        seen.append(row['path'])
        if killed or len(seen) < 3:
            return
        busy = [addr for addr, keys in client.processing().items() if keys]
        pids = client.run(os.getpid)
        target = busy[0] if busy else sorted(pids)[0]
        os.kill(pids[target], signal.SIGKILL)
        killed.append(pids[target])

    seen = []
    job = FleetJob(opts=OPTS, out_dir=str(tmp_path / 'fleet'))
    found, missing = find_bags([str(root)])
    assert sorted(found) == sorted(good + broken) and not missing
    res = run_fleet(found, job, on_row=kill_one, client=client)
    assert killed, 'no worker was killed'
    assert len(seen) == len(found) == len(set(seen))  # each row once
    assert res.failed == len(broken) and res.skipped == 0
    check_rows(read_table(tmp_path / 'fleet'), bags, singles)
    # the nanny started a new worker process in place of the killed one
    client.wait_for_workers(2, timeout=60)
    assert killed[0] not in client.run(os.getpid).values()
    # and pinned it to the core of the worker it replaces
    # (a new worker runs the plugin's setup after it registers: wait for it)
    want = expected_cores()
    if want is not None:
        for name, per_thread in wait_pinned(client, want).items():
            assert all(c == want[name] for c in per_thread), (name, per_thread)


def test_each_local_worker_keeps_all_its_threads_on_a_core_of_its_own(cluster):
    lc, client = cluster
    got = thread_cores(client)
    assert sorted(got) == [0, 1]
    want = expected_cores()
    mine = sorted(os.sched_getaffinity(0))
    for name, per_thread in got.items():
        assert len(per_thread) >= 2  # the event loop's thread and others, not only one
        if want is None:  # one core: nothing to pin
            assert all(c == mine for c in per_thread)
        else:
            assert all(c == want[name] for c in per_thread), (name, per_thread)
    # an unpinned local cluster leaves its workers on every core, and so does one of more
    # workers than cores
    for n, pin in ((1, False), (len(mine) + 1, True)):
        client2, lc2, pinned = local_cluster(n, pin=pin)
        try:
            assert not pinned
            assert all(c == mine for per in thread_cores(client2).values() for c in per)
        finally:
            client2.close()
            lc2.close()


def test_a_second_run_skips_every_bag_and_a_changed_bag_runs_again(bags, cluster, singles,
                                                                   tmp_path):
    root, good, broken = bags
    lc, client = cluster
    mine = tmp_path / 'mine'
    shutil.copytree(good[3], mine)
    found = [mine] + good[:4] + broken
    job = FleetJob(opts=OPTS, out_dir=str(tmp_path / 'fleet'))
    first = run_fleet(found, job, client=client)
    assert len(first.rows) == len(found) and first.skipped == 0 and first.failed == 2
    table = read_table(tmp_path / 'fleet')
    again = run_fleet(found, job, client=client)
    assert again.rows == [] and again.skipped == len(found)  # failed bags too
    assert again.failed == 0 and again.failed_total == len(broken)
    assert same_rows(read_table(tmp_path / 'fleet'), table)
    # other parameters: another model and parameters hash
    other = FleetJob(opts=InputOptions(speed_joint='shaft', chunk=0.02),
                     out_dir=str(tmp_path / 'fleet'))
    assert other.digest() != job.digest()
    # a bag whose content changes is replayed again, the others are skipped
    old_hash = content_hash(mine)
    shutil.rmtree(mine)
    rig_bag(mine, 3, load=50.0)
    changed = run_fleet(found, job, client=client)
    assert [r['path'] for r in changed.rows] == [str(mine)]
    assert changed.skipped == len(found) - 1
    assert changed.rows[0]['load_max_N'] == pytest.approx(50.0, rel=1e-12)
    assert changed.rows[0]['cage_slip_peak_pct'] != \
        singles[str(good[3])][1]['cage_slip_peak_pct']
    assert {r['path']: r for r in read_table(tmp_path / 'fleet')}[str(mine)]['content_hash'] \
        == content_hash(mine) != old_hash
    retry = run_fleet(found, job, client=client, retry_failed=True)
    assert sorted(r['path'] for r in retry.rows) == sorted(str(p) for p in broken)


def test_worker_memory_does_not_grow_with_the_bags(bags, cluster, tmp_path):
    lc, client = cluster
    root, good, broken = bags
    rows = run_fleet(good, FleetJob(opts=OPTS, out_dir=str(tmp_path / 'fleet')),
                     client=client).rows
    per_worker = {}
    for r in rows:
        per_worker.setdefault(r['worker'], []).append(r['worker_rss_MB'])
    for rss in per_worker.values():
        if len(rss) >= 6:
            # a leak of one bag's outputs (100 results of ~10 kB) per bag would add > 1 MB
            # per bag; allow allocator noise
            assert np.max(rss[3:]) - rss[2] < 8.0, rss


@pytest.mark.parametrize('siblings, order', [
    ({0: (0, 0), 1: (0, 1), 2: (0, 0), 3: (0, 1)}, [0, 1, 2, 3]),  # 0|2 and 1|3 share a core
    ({0: (0, 0), 1: (0, 0), 2: (0, 1), 3: (0, 1)}, [0, 2, 1, 3]),  # 0|1 and 2|3 share a core
    ({1: (0, 1), 5: (1, 0), 7: (1, 1)}, [1, 5, 7]),                # no hyperthreads, a cpuset
])
def test_workers_get_one_thread_per_physical_core_first(monkeypatch, siblings, order):
    monkeypatch.setattr(worker_pinning.os, 'sched_getaffinity', lambda pid: set(siblings))
    monkeypatch.setattr(worker_pinning, '_physical_core', siblings.__getitem__)
    assert worker_pinning.spread_cores() == order


def test_bags_are_found_by_folder_glob_and_path_and_bad_arguments_are_one_line(
        bags, tmp_path, capsys):
    root, good, broken = bags
    found, missing = find_bags([str(root / 'site0'), str(root / 'site1' / '*'),
                                str(good[0]), str(tmp_path / 'nothing*')])
    want = [p for p in good + broken if p.parent.name == 'site0'] + \
        [p for p in good + broken if p.parent.name == 'site1']
    assert sorted(found) == sorted(want) and len(found) == len(set(found))
    assert missing == [str(tmp_path / 'nothing*')]
    # the output folder is never taken for bags
    inside, _ = find_bags([str(root)], exclude=root / 'site2')
    assert sorted(inside) == sorted(want)
    capsys.readouterr()
    assert cli.main(['fleet', str(good[0]), '--out', str(tmp_path / 'o'), '--cluster',
                     'bogus', '--quiet']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown cluster 'bogus'" in err[0]
    rig = tmp_path / 'rig.yaml'
    rig.write_text('speed_joint: shaft\nspeed_jiont: x\n')
    assert cli.main(['fleet', str(good[0]), '--out', str(tmp_path / 'o'), '--rig', str(rig),
                     '--quiet']) == 2
    assert 'unknown key(s) speed_jiont' in capsys.readouterr().err
    assert cli.main(['report']) == 2
    assert 'give a BAG, or --fleet DIR' in capsys.readouterr().err
