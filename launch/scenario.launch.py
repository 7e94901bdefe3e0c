"""
Launch one scenario's nodes on its YAML file: the launch form of the ``scenario`` command.

::

    ros2 launch adaptive_rbf_control scenario.launch.py config:=example1_f_unknown.yaml
    ros2 launch adaptive_rbf_control scenario.launch.py config:=/path/to/file.yaml realtime:=true

``config`` is a file name under the package's ``share/adaptive_rbf_control/config`` or a path.
By default the loop runs in lockstep simulated time (every node with ``use_sim_time``, the
simulator with ``lockstep: true``, the controller with ``trigger: state``); ``realtime:=true``
runs it in wall time (``lockstep: false``, ``trigger: timer``). The simulator executable is the
one of the scenario's plant (``siso_sim``, ``mems_sim`` or ``two_link_sim``).
"""

import os

from adaptive_rbf_control.parameters import SIMULATORS
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
import yaml

PACKAGE = 'adaptive_rbf_control'


def scenario_file(name: str) -> str:
    """Return ``name`` as a path: itself if it exists, else under the package's config/."""
    if os.path.exists(name):
        return os.path.abspath(name)
    return os.path.join(get_package_share_directory(PACKAGE), 'config', name)


def loop_nodes(context):
    """Return the controller, reference and simulator nodes of the chosen scenario."""
    config = scenario_file(LaunchConfiguration('config').perform(context))
    realtime = LaunchConfiguration('realtime').perform(context).lower() in ('true', '1')
    with open(config) as stream:
        plant = yaml.safe_load(stream)['scenario']['ros__parameters']['plant']
    return [
        Node(package=PACKAGE, executable='controller', name='controller', output='screen',
             parameters=[config, {'use_sim_time': not realtime,
                                  'trigger': 'timer' if realtime else 'state'}]),
        Node(package=PACKAGE, executable='reference', name='reference', output='screen',
             parameters=[config, {'use_sim_time': not realtime}]),
        Node(package=PACKAGE, executable=SIMULATORS[plant], name=SIMULATORS[plant],
             output='screen', parameters=[config, {'lockstep': not realtime}]),
    ]


def generate_launch_description() -> LaunchDescription:
    """Declare ``config`` and ``realtime`` and start the scenario's three nodes."""
    return LaunchDescription([
        DeclareLaunchArgument('config', default_value='example1_f_g_unknown.yaml',
                              description='scenario file (name under config/ or a path)'),
        DeclareLaunchArgument('realtime', default_value='false',
                              description='true: wall time; false: lockstep simulated time'),
        OpaqueFunction(function=loop_nodes),
    ])
