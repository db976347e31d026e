"""What several sub-commands share: their error type, the bearing arguments, the ramp."""

from __future__ import annotations

import argparse
import math

from ..model import load_yaml, resolve_bearing, TwinConfig
from ..model.params import BearingParams


class CommandError(Exception):
    """A user error: printed as one line, exit code 2."""


def parse_ramp(text: str) -> tuple[float, float]:
    """Parse ``A:B`` (two speeds) into floats; raise :class:`CommandError` with a reason."""
    parts = text.split(':')
    if len(parts) != 2:
        raise CommandError(f'--ramp wants START:END in rpm, e.g. 0:5000, got {text!r}')
    try:
        a, b = float(parts[0]), float(parts[1])
    except ValueError:
        raise CommandError(f'--ramp wants two numbers START:END in rpm, got {text!r}') from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise CommandError(f'--ramp speeds must be finite, got {text!r}')
    return a, b


def add_bearing_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--bearing', default='6304',
                   help='preset name (6304, harris1966) or a bearing YAML file (default 6304)')
    p.add_argument('--params', metavar='FILE.yaml',
                   help='YAML file overriding any model parameter of the bearing')
    p.add_argument('--dt', type=float, default=1e-5, help='RK4 time step, s (default 1e-5)')


def bearing_from(args: argparse.Namespace) -> BearingParams:
    params = resolve_bearing(args.bearing)
    if args.params:
        params = load_yaml(args.params, base=params)
    return params


def config_from(args: argparse.Namespace, output_rate: float = 1000.0) -> TwinConfig:
    return TwinConfig(dt=args.dt, output_rate=output_rate)
