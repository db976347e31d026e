"""
``bearing-twin fleet-bench`` on a small fleet: it runs, its figures add up, bad options exit 2.

Its ratios are not asserted against the goal (a benchmark, not a timed test); what is checked
is that each run's ratio is its bags per second times the reference replay's seconds, and
that the verdict is the median of the rounds.
"""

import re

from bearing_twin.cli import main
import pytest

pytest.importorskip('dask.distributed')  # an optional dependency (requirements.txt)

ROW = re.compile(r'^\s+(\d+)\s+(\d+)\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)\s')


def test_a_small_bench_prints_each_round_and_the_median_verdict(capsys):
    rc = main(['fleet-bench', '--bags', '2', '--duration', '0.2', '--workers', '1',
               '--rounds', '2'])
    out = capsys.readouterr().out
    assert rc == 0, out
    rows = [ROW.match(line) for line in out.splitlines()]
    rows = [[float(x) for x in m.groups()] for m in rows if m]
    pinned = [line.split()[-2] for line in out.splitlines() if ROW.match(line)]
    assert pinned == ['yes', 'yes']  # one worker fits on any machine's cores
    # the drift: the reference replays after a run over those before it
    drift = [float(line.split()[-1].rstrip('*')) for line in out.splitlines() if ROW.match(line)]
    assert all(0.1 < d < 10.0 for d in drift), drift
    assert [(int(r[0]), int(r[1])) for r in rows] == [(1, 1), (2, 1)]
    ratios = []
    for _, w, wall, rate, one, ratio, target in rows:
        # the printed figures are rounded: wall to 0.01 s, rate and one to 0.001, ratio 0.01
        assert 2 / (wall + 0.005) - 0.0005 <= rate <= 2 / max(wall - 0.005, 1e-9) + 0.0005
        assert (rate - 0.0005) * (one - 0.0005) - 0.005 <= ratio <= \
            (rate + 0.0005) * (one + 0.0005) + 0.005
        assert target == pytest.approx(0.8 * w)
        ratios.append(ratio)
    verdict = re.search(r'W = 1: x one replay, median of 2 round\(s\) ([\d.]+) \(target 0.8: '
                        r'(met|NOT met)\)', out)
    assert verdict, out
    assert float(verdict.group(1)) == pytest.approx(sum(ratios) / 2, abs=0.011)
    assert (verdict.group(2) == 'met') == (float(verdict.group(1)) >= 0.8)


@pytest.mark.parametrize('args', [['--rounds', '0'], ['--workers', '0'], ['--workers', 'x'],
                                  ['--duration', '0.01']])
def test_bad_options_are_one_line_and_exit_2(args, capsys):
    assert main(['fleet-bench', *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('bearing-twin fleet-bench: '), err
