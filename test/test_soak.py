"""
A short soak of the live twin (``bearing-twin soak`` for 20 s): no exception, all counted.

The twin runs as a child process (stamped inputs at 1 kHz, 1 % garbage, a reset, a clock
jump back and a load step every few seconds, recording on); afterwards its recording must
replay exactly. The 10-minute run and its figures are in docs/reliability.md.
"""

from bearing_twin.commands.soak import _replays
import pytest

pytestmark = pytest.mark.ros


def test_short_soak(tmp_path):
    from bearing_twin.ros.soak import soak
    f = soak(20.0, tmp_path, fault_period_s=4.0, seed=3, sample_period_s=5.0,
             say=lambda line: None)
    assert f.restarts == 0 and f.returncodes == [0]
    assert f.tracebacks == 0 and f.caught == 0, f.log.read_text()[-3000:]
    assert f.resets >= 1 and f.jumps >= 1 and f.load_steps >= 1
    assert sum(f.garbage.values()) > 100 and len(f.garbage) >= 10
    h = f.health
    assert h, 'no /diagnostics from the node'
    reasons = {k[9:-1]: int(v) for k, v in h.items() if k.startswith('rejected[')}
    for key in ('speed: undecodable', 'speed: not usable', 'speed: not finite',
                'load: not finite', 'load: above limit', 'speed: stamp too old'):
        assert reasons.get(key, 0) > 0, (key, reasons)
    rejected = int(h['speed_samples_rejected']) + int(h['load_samples_rejected'])
    assert sum(reasons.values()) == rejected
    used = int(h['speed_samples_accepted']) + int(h['load_samples_accepted'])
    assert used > 0.5 * (f.sent['speed'] + f.sent['load'])
    assert len(f.samples) >= 4 and all(rss > 0 for _, rss, _ in f.samples)
    exact, line = _replays(f.recordings[0], tmp_path)
    assert exact, line
