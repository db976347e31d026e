"""
Several bearing twins: ``ros2 launch bearing_twin gearbox.launch.py config:=my_gearbox.yaml``.

One twin_node per entry of the ``twins`` list of a YAML file (default: the installed
config/gearbox.yaml, which describes its format): its namespace, its params file (relative
to the YAML file's directory, or absolute), parameters overriding that file, and remaps of
its input topics. ``use_sim_time:=true`` applies to every twin.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
import yaml

PACKAGE = 'bearing_twin'
EXECUTABLE = 'twin_node'
TRUE = ('true', '1', 'yes', 'on')


def load_twins(config_path):
    """Return the ``twins`` list of a gearbox YAML file, each with an absolute params file."""
    with open(config_path) as f:
        data = yaml.safe_load(f) or {}
    twins = data.get('twins')
    if not isinstance(twins, list) or not twins:
        raise ValueError(f'{config_path}: needs a non-empty list "twins"')
    # what only gearbox_twin (all twins in one process) does: refused, not silently ignored
    one_process = [key for key in data if key != 'twins']
    one_process += [f'twins[{i}].constant_load' for i, twin in enumerate(twins)
                    if isinstance(twin, dict) and 'constant_load' in twin]
    if one_process:
        raise ValueError(f'{config_path}: {one_process[0]} is for gearbox_twin (ros2 run '
                         'bearing_twin gearbox_twin --gearbox FILE, docs/gearbox.md); this '
                         'launch file reads only namespace, name, params_file, parameters '
                         'and remappings of each twin')
    base = os.path.dirname(os.path.abspath(config_path))
    for i, twin in enumerate(twins):
        if not isinstance(twin, dict) or not twin.get('namespace'):
            raise ValueError(f'{config_path}: twins[{i}] needs a namespace')
        params_file = twin.get('params_file', 'twin_node.yaml')
        twin['params_file'] = os.path.join(base, params_file)
        twin.setdefault('parameters', {})
        twin.setdefault('remappings', {})
    return twins


def _twin_nodes(context):
    conf = context.launch_configurations
    use_sim_time = conf['use_sim_time'].strip().lower() in TRUE
    nodes = []
    for twin in load_twins(conf['config']):
        # value_type=str: launch_ros would otherwise read a string such as '6304' as a number
        overrides = {name: ParameterValue(value, value_type=str) if isinstance(value, str)
                     else value for name, value in twin['parameters'].items()}
        overrides['use_sim_time'] = use_sim_time
        nodes.append(Node(package=PACKAGE, executable=EXECUTABLE,
                          name=twin.get('name', EXECUTABLE), namespace=twin['namespace'],
                          parameters=[twin['params_file'], overrides],
                          remappings=list(twin['remappings'].items()),
                          output='screen', emulate_tty=True))
    return nodes


def generate_launch_description():
    config = os.path.join(get_package_share_directory(PACKAGE), 'config', 'gearbox.yaml')
    return LaunchDescription([
        DeclareLaunchArgument('config', default_value=config,
                              description='YAML file with the list of twins'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              choices=['true', 'false', 'True', 'False'],
                              description='follow /clock (replayed bags)'),
        OpaqueFunction(function=_twin_nodes),
    ])
