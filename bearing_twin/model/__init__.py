"""The physics of bearing_twin: plain Python + numpy with a compiled RK4 kernel, no ROS."""

from .inputs import InputError, Profile, RPM, SampleBuffer
from .params import BearingParams, load_yaml, ParameterError, preset, preset_names, Traction
from .params import resolve as resolve_bearing
from .twin import ModelDivergedError, Outputs, simulate, Twin, TwinConfig

__all__ = [
    'BearingParams', 'InputError', 'ModelDivergedError', 'Outputs', 'ParameterError', 'Profile',
    'RPM', 'SampleBuffer', 'Traction', 'Twin', 'TwinConfig', 'load_yaml', 'preset',
    'preset_names', 'resolve_bearing', 'simulate',
]
