"""Arguments shared by several sub-commands: bearing, parameter overrides, time step."""

from __future__ import annotations

import argparse

from ..model import load_yaml, resolve_bearing, TwinConfig
from ..model.params import BearingParams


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
