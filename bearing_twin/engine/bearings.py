"""
Bearings by name or file, for the CLI and the node: every bearing YAML file is read here.

A bearing is a shipped preset (``6304``, ``harris1966``) or a YAML file of fields, which may
start from a preset (``preset:``) or override a base bearing (``--params``). Files are read
by :func:`bearing_twin.yaml_files.load_yaml_file` (size, alias and nesting limits); every
error is a :class:`~bearing_twin.model.ParameterError` of one line.
"""

from __future__ import annotations

from pathlib import Path

from ..model import BearingParams, ParameterError, preset, preset_names
from ..model.params import params_from_dict
from ..yaml_files import load_yaml_file, one_line, YamlFileError


def load_bearing(path: str | Path, base: BearingParams | None = None) -> BearingParams:
    """Load a bearing from a YAML file; a ``preset:`` key starts from that preset."""
    try:
        raw = load_yaml_file(path)
    except YamlFileError as exc:
        raise ParameterError(str(exc)) from None
    if raw is None:
        raise ParameterError(f'{path}: the file is empty')
    if not isinstance(raw, dict):
        raise ParameterError(f'{path}: expected a mapping of parameter names to values')
    raw = dict(raw)
    try:
        preset_name = raw.pop('preset', None)
        if preset_name is not None:
            base = preset(str(preset_name))
        return params_from_dict(raw, base=base, source=str(path))
    except (ParameterError, TypeError, ValueError) as exc:
        raise ParameterError(one_line(str(exc))) from None


def resolve_bearing(spec: str) -> BearingParams:
    """Return the bearing named by a preset name or the path of a YAML file."""
    if spec in preset_names():
        return preset(spec)
    if spec.endswith(('.yaml', '.yml')) or Path(spec).is_file():
        return load_bearing(spec)
    raise ParameterError(one_line(f'unknown bearing {spec!r}: give a preset '
                                  f'({", ".join(preset_names())}) or a YAML file'))
