"""
``bearing-twin fleet-bench``: the rate of ``bearing-twin fleet`` on W local workers.

Writes N rig bags of D s (a run-up on Float64 ``/rig/shaft_speed`` and ``/rig/radial_load``
at 1 kHz). The reference, "one replay", is a process of its own without Dask that replays a
bag as ``bearing-twin replay`` does. In each of R rounds, for each W, the fleet of the N bags
runs on a fresh local Dask cluster of W worker processes, warmed first (one short bag each:
the kernel loaded from numba's cache); three reference replays run before and after every
fleet run, and the run's ratio is its bags per second over the rate of those six (median).
The bags' shaft speeds differ (2000 rpm + 100 rpm per bag), and a faster bag takes longer:
the three reference bags are spread over the fleet (the 4th, 11th and 17th of 20).
The machine's speed drifts within a minute on a shared VM; measured around each run, the
drift cancels, unless the speed changed during the run: the column "drift" is the median of
the three replays after the run over that of the three before (1.00: no change), marked *
where a bag on its worker took less than one replay (the machine was faster during the run
than around it: the round overstates the ratio). Prints each
run (bags per second, the ratio, the target 0.8 W, a bag's wall and CPU time on its worker,
the workers' resident memory over the bags, the drift), then per W the
median ratio over the rounds against the target. The bags and tables are written in a
temporary folder, removed at the end.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import platform
import tempfile
import time
from typing import Any

NAME = 'fleet-bench'
HELP = 'benchmark bearing-twin fleet: bags per second on 1, 2, ... local workers'


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--bags', type=int, default=20, help='bags of the fleet (default 20)')
    p.add_argument('--duration', type=float, default=10.0,
                   help='model time of each bag, s (default 10)')
    p.add_argument('--workers', default='1,2', metavar='W,W',
                   help='worker counts to measure (default 1,2)')
    p.add_argument('--rounds', type=int, default=5,
                   help='fleet runs of each worker count, interleaved with the reference '
                   'replays (default 5)')
    p.add_argument('--no-pin', action='store_true',
                   help='leave the workers where the system puts them (as bearing-twin fleet '
                   '--no-pin)')


def write_rig_bag(path: Path, duration: float, rpm: float, load: float,
                  rate: int = 1000) -> Path:
    """Write a run-up bag: 0 -> rpm in duration / 4, then constant, at ``load`` N."""
    from ..bag import codec
    from ..bag.recorder import BagWriter
    from ..model import RPM
    writer = BagWriter(path, 'mcap')
    t0 = 1_700_000_000 * 10**9
    items = []
    for k in range(int(round(duration * rate)) + 1):
        t = k / rate
        w = min(t / (0.25 * duration), 1.0) * rpm * RPM
        ns = t0 + k * (10**9 // rate)
        items.append(('/rig/shaft_speed', 'std_msgs/msg/Float64', ns,
                      codec.encode('std_msgs/msg/Float64', {'data': w})))
        items.append(('/rig/radial_load', 'std_msgs/msg/Float64', ns,
                      codec.encode('std_msgs/msg/Float64', {'data': load})))
    writer.write_many(items)
    writer.close()
    return path


def timed_replay(path: str) -> float:
    """Replay a bag as ``bearing-twin replay`` does; return its wall time, s."""
    from ..bag.replay import replay
    t0 = time.perf_counter()
    replay(path)
    return time.perf_counter() - t0


def _median(xs: list[float]) -> float:
    s = sorted(xs)
    n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def _fleet_once(bags: list[Path], warm: Path, w: int, out: Path,
                pin: bool) -> tuple[float, Any, bool]:
    """Run the fleet of ``bags`` on a fresh local cluster of ``w`` warmed workers."""
    from ..bag.fleet import FleetJob, summarise_bag
    from ..bag.fleet_run import local_cluster, run_fleet
    client, lc, pinned = local_cluster(w, pin)
    try:
        job = FleetJob(out_dir=str(out))
        client.run(summarise_bag, str(warm), job, job.digest())
        t0 = time.perf_counter()
        res = run_fleet(bags, job, client=client)
        return time.perf_counter() - t0, res, pinned
    finally:
        client.close()
        lc.close()


def _bench(folder: Path, n_bags: int, duration: float, counts: list[int],
           rounds: int, pin: bool) -> int:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    bags = [write_rig_bag(folder / f'bag_{k:03d}', duration, 2000.0 + 100.0 * k, 5.0 + k)
            for k in range(n_bags)]
    warm = write_rig_bag(folder / 'warm', 0.2, 2000.0, 5.0)
    n_ref = min(3, n_bags)
    # spread over the fleet: a bag's replay costs more the faster its shaft turns (0.323 s at
    # 2000 rpm to 0.384 s at 3900 rpm here), so the median of these is that of the fleet
    ref_bags = [bags[(2 * i + 1) * n_bags // (2 * n_ref)] for i in range(n_ref)]
    print(f'machine: {platform.node()}, {platform.processor() or platform.machine()}, '
          f'{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}')
    print(f'{n_bags} bags of {duration:g} s, {rounds} round(s); "one replay": the replays of '
          f'bags {", ".join(str(bags.index(b)) for b in ref_bags)} in a process of their own '
          '(no Dask in it) before and after each fleet run')
    print(f'{"round":>5} {"W":>3} {"wall s":>8} {"bags/s":>8} {"one replay s":>13} '
          f'{"x one replay":>13} {"target":>7} {"worker s/bag":>13} {"CPU s/bag":>10} '
          f'{"worker RSS MB (first..last bag)":>32} {"pinned":>7} {"drift":>6}')
    ratios: dict[int, list[float]] = {w: [] for w in counts}
    refs: list[float] = []
    per_bag: dict[int, list[float]] = {w: [] for w in counts}
    flagged = 0
    # the reference process: spawned, as a `bearing-twin replay` process starts afresh
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context('spawn')) as ref:
        ref.submit(timed_replay, str(warm)).result()  # its kernels loaded

        def reference() -> list[float]:
            return [ref.submit(timed_replay, str(b)).result() for b in ref_bags]

        before = reference()
        refs.extend(before)
        for r in range(1, rounds + 1):
            for w in counts:
                wall, res, pinned = _fleet_once(bags, warm, w, folder / f'fleet_r{r}_w{w}',
                                                pin)
                if res.failed:
                    print(f'{w:>3} {res.failed} bag(s) failed: '
                          f'{next(x["error"] for x in res.rows if x["error"])}')
                    return 1
                after = reference()
                refs.extend(after)
                one = _median(before + after)
                drift = _median(after) / _median(before)
                before = after
                rate = n_bags / wall
                ratio = rate * one
                ratios[w].append(ratio)
                worker: dict[str, list[float]] = {}
                for row in res.rows:
                    worker.setdefault(row['worker'], []).append(row['worker_rss_MB'])
                rss = ', '.join(f'{v[0]:.0f}..{v[-1]:.0f}' for v in worker.values())
                bag_s = _median([row['wall_s'] for row in res.rows])
                per_bag[w].append(bag_s / one)
                cpu = _median([row['cpu_s'] for row in res.rows])
                print(f'{r:>5} {w:>3} {wall:>8.2f} {rate:>8.3f} {one:>13.3f} {ratio:>13.2f} '
                      f'{0.8 * w:>7.1f} {bag_s:>13.3f} {cpu:>10.3f} {rss:>32} '
                      f'{"yes" if pinned else "no":>7} {drift:>6.2f}'
                      f'{"*" if bag_s < one else ""}')
                flagged += bag_s < one
    if flagged:
        print(f'*: in {flagged} run(s) a bag on its worker took less than one replay: the '
              'machine ran faster during the fleet run than around it, and the ratio is '
              'overstated')
    one = _median(refs)
    print(f'one replay: median {one:.3f} s wall over {len(refs)} replays '
          f'({duration / one:.1f} x real time), {min(refs):.3f}..{max(refs):.3f} s')
    for w in counts:
        met = 'met' if _median(ratios[w]) >= 0.8 * w else 'NOT met'
        print(f'W = {w}: x one replay, median of {len(ratios[w])} round(s) '
              f'{_median(ratios[w]):.2f} (target {0.8 * w:.1f}: {met}); a bag on its worker '
              f'{_median(per_bag[w]):.2f} x one replay')
    return 0


def run(args: argparse.Namespace) -> int:
    from .common import CommandError
    try:
        counts = [int(x) for x in args.workers.split(',') if x.strip()]
    except ValueError:
        raise CommandError(f'--workers wants counts such as 1,2, got {args.workers!r}') from None
    if not counts or min(counts) < 1 or args.bags < 1 or args.rounds < 1:
        raise CommandError('--workers, --bags and --rounds must be >= 1')
    if not (math.isfinite(args.duration) and 0.1 <= args.duration <= 3600.0):
        raise CommandError(f'--duration must be within 0.1..3600 s, got {args.duration}')
    from ..bag.fleet_run import ClusterError
    with tempfile.TemporaryDirectory(prefix='fleet_bench_') as tmp:
        try:
            return _bench(Path(tmp), args.bags, args.duration, counts, args.rounds,
                          not args.no_pin)
        except ClusterError as exc:
            raise CommandError(str(exc)) from None
