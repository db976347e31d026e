"""``bearing-twin compile``: compile the model's kernels into numba's cache, ahead of any run."""

from __future__ import annotations

import argparse
import sys

from .common import check_at_least, CommandError

NAME = 'compile'
HELP = ("compile the model's kernels into numba's cache (run by ./dev.sh setup): "
        'no later run compiles')


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--processes', type=int, default=None,
                   help='interpreters compiling at once (default 1: the jobs share most of their '
                   'compiled functions, and one interpreter compiles each of them once)')
    p.add_argument('--check', action='store_true',
                   help='compile nothing: list the jobs, exit 1 if one is not ready')


def run(args: argparse.Namespace) -> int:
    from ..model import compiled, params, twin
    check_at_least(args, 'processes')
    pairs = compiled.setup_jobs()
    folder = compiled.cache_folder() or '(no writable cache folder)'
    if args.check:
        missing = 0
        for bearing, integrator in pairs:
            job = compiled.job_of(params.preset(bearing), integrator)
            state = 'ready' if compiled.ready(job) else 'not ready'
            missing += state != 'ready'
            print(f'{job.name:<18} ({bearing}): {state}')
        print(f'cache: {folder}')
        return 1 if missing else 0
    twin.TwinConfig()  # (the settings import cleanly before any child starts)
    processes = args.processes or 1
    print(f'bearing-twin compile: {len(pairs)} jobs in {processes} interpreter(s) into {folder}',
          file=sys.stderr)

    def done(result: dict) -> None:
        if result['error']:
            print(f"  {result['job']} ({result['bearing']}): FAILED: {result['error']}",
                  file=sys.stderr)
            return
        n = result['compiled']
        what = f'{n} functions compiled' if n else 'loaded from the cache'
        print(f"  {result['job']:<18} ({result['bearing']}): {what}, "
              f"{result['wall_s']:.1f} s wall, {result['cpu_s']:.1f} s CPU", file=sys.stderr)

    results = compiled.prepare_in_processes(pairs, processes, done)
    failed = [r for r in results if r['error']]
    cpu = sum(r['cpu_s'] for r in results if not r['error'])
    print(f'bearing-twin compile: {len(results) - len(failed)} of {len(results)} jobs ready, '
          f'{cpu:.1f} s CPU in the jobs (the start and exit of the interpreters not counted)',
          file=sys.stderr)
    return 1 if failed else 0


def main(argv: list[str] | None = None) -> int:
    """Run the command alone (the package's build calls it: no other command imported)."""
    parser = argparse.ArgumentParser(prog=f'bearing-twin {NAME}', description=HELP)
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except CommandError as exc:
        sys.stderr.write(f'bearing-twin {NAME}: error: {exc}\n')
        return 2
