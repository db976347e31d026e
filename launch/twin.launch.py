"""
One bearing twin: ``ros2 launch bearing_twin twin.launch.py namespace:=/gearbox/input_bearing``.

Arguments (``ros2 launch bearing_twin twin.launch.py --show-args``): the node's namespace
and name; the params file (default: the installed config/twin_node.yaml); bearing and
record_dir, which override the params file when not empty; use_sim_time; and one remap per
input topic (shaft_speed, joint_states, radial_load, radial_load_wrench: the topic that input
is taken from; empty: the input's own name in the namespace).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

PACKAGE = 'bearing_twin'
EXECUTABLE = 'twin_node'
INPUTS = ('shaft_speed', 'joint_states', 'radial_load', 'radial_load_wrench')
TRUE = ('true', '1', 'yes', 'on')


def _twin_node(context):
    conf = context.launch_configurations
    overrides = {'use_sim_time': conf['use_sim_time'].strip().lower() in TRUE}
    for name in ('bearing', 'record_dir'):
        if conf[name]:
            # value_type=str: launch_ros would otherwise read '6304' as an integer
            overrides[name] = ParameterValue(conf[name], value_type=str)
    remappings = [(name, conf[name]) for name in INPUTS if conf[name]]
    return [Node(package=PACKAGE, executable=EXECUTABLE, name=conf['node_name'],
                 namespace=conf['namespace'], parameters=[conf['params_file'], overrides],
                 remappings=remappings, output='screen', emulate_tty=True)]


def generate_launch_description():
    params_file = os.path.join(get_package_share_directory(PACKAGE), 'config', 'twin_node.yaml')
    args = [
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the twin, e.g. /gearbox/input_bearing'),
        DeclareLaunchArgument('node_name', default_value=EXECUTABLE,
                              description='name of the node'),
        DeclareLaunchArgument('params_file', default_value=params_file,
                              description='parameter file (keyed /** to match any namespace)'),
        DeclareLaunchArgument('bearing', default_value='',
                              description='bearing preset (6304, harris1966) or a bearing '
                                          'YAML file; empty: the params file value'),
        DeclareLaunchArgument('record_dir', default_value='',
                              description='record to this directory; empty: the params file '
                                          'value (no recording by default)'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              choices=['true', 'false', 'True', 'False'],
                              description='follow /clock (replayed bags)'),
    ]
    args += [DeclareLaunchArgument(name, default_value='',
                                   description=f'topic of the {name} input; empty: {name}')
             for name in INPUTS]
    return LaunchDescription(args + [OpaqueFunction(function=_twin_node)])
