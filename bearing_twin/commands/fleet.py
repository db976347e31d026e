"""
``bearing-twin fleet``: replay and summarise many bags on a Dask cluster, one row per bag.

The bags are replayed exactly as ``bearing-twin replay`` replays them; the table (Parquet
and CSV) is kept in the output folder and a second run replays only the bags it lacks
(docs/fleet.md). The exit code is the number of the named bags whose row has an error,
failed in this run or in an earlier one (at most 100).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from .common import check_at_least, CommandError
from .replay import add_input_arguments, bearing_and_overrides, input_options

NAME = 'fleet'
HELP = 'replay and summarise many bags on a Dask cluster into one table (Parquet and CSV)'

RIG_KEYS = ('speed_topic', 'speed_joint', 'load_topic', 'load_axes', 'load_value', 'chunk',
            'bearing', 'params', 'dt', 'integrator')
"""Keys of a rig YAML file (``--rig``): the input options of ``replay``."""

_DEFAULTS = {'load_axes': 'xy', 'chunk': 0.01}
"""Defaults of the input options that are not None (a rig file's value replaces them)."""

MAX_EXIT = 100
"""Largest exit code (the number of failed bags is capped to it)."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('bags', nargs='+', metavar='BAGS',
                   help='bag directories or .mcap/.db3 files, globs (quoted: "runs/**/*.mcap"), '
                   'or folders searched for bags')
    p.add_argument('--out', required=True, metavar='DIR',
                   help='folder of the table (fleet.parquet, fleet.csv) and kept outputs')
    p.add_argument('--cluster', metavar='WHERE',
                   help='local (default: worker processes on this machine), local-dask (the '
                   'same, with the scheduler address printed), or a Dask scheduler address '
                   'tcp://HOST:8786')
    p.add_argument('--workers', type=int, metavar='N',
                   help='worker processes of a local cluster (default: all cores)')
    p.add_argument('--no-pin', action='store_true',
                   help="leave a local cluster's workers where the system puts them (default: "
                   'each worker on a core of its own, when they fit)')
    p.add_argument('--keep-outputs', action='store_true',
                   help='write the replayed outputs of each bag as a bag in DIR/outputs')
    p.add_argument('--retry-failed', action='store_true',
                   help='replay again the bags whose row has an error')
    p.add_argument('--rig', metavar='FILE.yaml',
                   help='YAML mapping of the input options (speed_topic, speed_joint, '
                   'load_topic, load_axes, load_value, chunk, bearing, params, dt, '
                   'integrator); options given on the command line win')
    p.add_argument('--quiet', action='store_true', help='print only problems and the verdict')
    add_input_arguments(p)


def apply_rig_file(args: argparse.Namespace) -> None:
    """Fill the input options not given on the command line from ``--rig``."""
    from ..yaml_files import load_yaml_file
    path = Path(args.rig)
    data = load_yaml_file(path)
    if not isinstance(data, dict):
        raise CommandError(f'--rig {path}: expected a mapping of {", ".join(RIG_KEYS)}')
    data = {str(k).replace('-', '_'): v for k, v in data.items()}
    unknown = sorted(set(data) - set(RIG_KEYS))
    if unknown:
        raise CommandError(f'--rig {path}: unknown key(s) {", ".join(unknown)} (known: '
                           f'{", ".join(RIG_KEYS)})')
    for key, value in data.items():
        if getattr(args, key) != _DEFAULTS.get(key):
            continue  # given on the command line
        if key in ('load_value', 'chunk', 'dt') and value is not None:
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise CommandError(f'--rig {path}: {key} must be a number, got {value!r}') \
                    from None
        elif value is not None:
            value = str(value)
        if key == 'params' and value is not None and not Path(value).is_absolute():
            value = str(path.parent / value)  # relative to the rig file
        setattr(args, key, value)


def _warn(line: str) -> None:
    sys.stderr.write(f'bearing-twin fleet: warning: {line}\n')


def run(args: argparse.Namespace) -> int:
    from ..bag.fleet import find_bags, FleetJob
    from ..bag.fleet_run import ClusterError, run_fleet
    check_at_least(args, 'workers')
    if args.rig:
        apply_rig_file(args)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CommandError(f'--out {out} is a file, not a folder')
    bags, missing = find_bags(args.bags, exclude=out)
    for spec in missing:
        _warn(f'{spec}: no bag found')
    if not bags:
        raise CommandError('no bags to replay')
    bearing, overrides = bearing_and_overrides(args)
    job = FleetJob(opts=input_options(args), bearing=bearing, overrides=overrides,
                   out_dir=str(out.resolve()), keep_outputs=args.keep_outputs)
    say = (lambda *a: None) if args.quiet else print
    try:
        res = run_fleet(bags, job, cluster=args.cluster, workers=args.workers,
                        retry_failed=args.retry_failed, say=say, pin=not args.no_pin)
    except ClusterError as exc:
        raise CommandError(str(exc)) from None
    for row in res.rows:
        if row['error']:
            sys.stderr.write(f'bearing-twin fleet: FAILED {row["path"]}: {row["error"]}\n')
    rate = f' ({res.model_s / res.wall_s:.3g} x real time)' if res.model_s > 0 else ''
    say(f'{len(bags)} bag(s): {len(res.rows) - res.failed} replayed, {res.failed} failed, '
        f'{res.skipped} already summarised (skipped); {res.model_s:.4g} s model time in '
        f'{res.wall_s:.1f} s wall on {res.workers} worker(s){rate}')
    earlier = res.failed_total - res.failed
    if earlier:
        _warn(f'{earlier} bag(s) failed in an earlier run and were skipped (their rows hold '
              'the error; --retry-failed replays them)')
    say(f'wrote {res.table} and {res.csv}')
    return min(res.failed_total, MAX_EXIT)
