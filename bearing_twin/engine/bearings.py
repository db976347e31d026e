"""
Bearings by name or file, for the CLI and the node: every bearing YAML file is read here.

A bearing is a shipped preset (``6304``, ``harris1966``) or a YAML file of fields, which may
start from a preset (``preset:``) or override a base bearing (``--params``). Files are read
by :func:`bearing_twin.yaml_files.load_yaml_file` (size, alias and nesting limits); every
error is a :class:`~bearing_twin.model.ParameterError` of one line.
"""

from __future__ import annotations

from pathlib import Path

from ..model import BearingParams, load_yaml, ParameterError, preset, preset_names
from ..yaml_files import one_line


def load_bearing(path: str | Path, base: BearingParams | None = None) -> BearingParams:
    """Load a bearing from a YAML file (:func:`~bearing_twin.model.load_yaml`), in one line."""
    try:
        return load_yaml(path, base)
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
