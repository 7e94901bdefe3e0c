"""
Launch one scenario's nodes on its YAML file: the launch form of the ``scenario`` command.

::

    ros2 launch adaptive_rbf_control scenario.launch.py config:=example1_f_unknown.yaml
    ros2 launch adaptive_rbf_control scenario.launch.py config:=/path/to/file.yaml realtime:=true
    ros2 launch adaptive_rbf_control scenario.launch.py realtime:=true thread_priority:=80 \
        cpu_affinity:=[1] lock_memory:=true

``config`` is a file name under the package's ``share/adaptive_rbf_control/config`` or a path.
By default the loop runs in lockstep simulated time (every node with ``use_sim_time``, the
simulator with ``lockstep: true``, the controller with ``trigger: state``); ``realtime:=true``
runs it in wall time (``lockstep: false``, ``trigger: timer``). The simulator executable is the
one of the scenario's plant (``siso_sim``, ``mems_sim`` or ``two_link_sim``). The real-time
options ``thread_priority``, ``cpu_affinity`` and ``lock_memory``, when given, go to the three
nodes (over the file's values; unset: the file's, else the nodes' defaults).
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
#: The real-time parameters the launch arguments of the same names pass to the nodes.
REALTIME_OPTIONS = ('thread_priority', 'cpu_affinity', 'lock_memory')


def scenario_file(name: str) -> str:
    """Return ``name`` as a path: itself if it exists, else under the package's config/."""
    if os.path.exists(name):
        return os.path.abspath(name)
    return os.path.join(get_package_share_directory(PACKAGE), 'config', name)


def realtime_options(context) -> dict:
    """Return the real-time options given as launch arguments, as YAML reads them."""
    options = {}
    for name in REALTIME_OPTIONS:
        text = LaunchConfiguration(name).perform(context)
        if text != '':
            value = yaml.safe_load(text)
            options[name] = [value] if name == 'cpu_affinity' and isinstance(value, int) \
                else value
    return options


def loop_nodes(context):
    """Return the controller, reference and simulator nodes of the chosen scenario."""
    config = scenario_file(LaunchConfiguration('config').perform(context))
    realtime = LaunchConfiguration('realtime').perform(context).lower() in ('true', '1')
    options = realtime_options(context)
    if not realtime:
        # Simulated time needs no real-time scheduling, and loop nodes at SCHED_FIFO running
        # flat out starve a recorder (ros2 bag record) at normal priority.
        options.setdefault('thread_priority', 0)
    with open(config) as stream:
        plant = yaml.safe_load(stream)['scenario']['ros__parameters']['plant']
    return [
        Node(package=PACKAGE, executable='controller', name='controller', output='screen',
             parameters=[config, {'use_sim_time': not realtime,
                                  'trigger': 'timer' if realtime else 'state', **options}]),
        Node(package=PACKAGE, executable='reference', name='reference', output='screen',
             parameters=[config, {'use_sim_time': not realtime, **options}]),
        Node(package=PACKAGE, executable=SIMULATORS[plant], name=SIMULATORS[plant],
             output='screen', parameters=[config, {'lockstep': not realtime, **options}]),
    ]


def generate_launch_description() -> LaunchDescription:
    """Declare ``config``, ``realtime`` and the real-time options; start the three nodes."""
    return LaunchDescription([
        DeclareLaunchArgument('config', default_value='example1_f_g_unknown.yaml',
                              description='scenario file (name under config/ or a path)'),
        DeclareLaunchArgument('realtime', default_value='false',
                              description='true: wall time; false: lockstep simulated time'),
        DeclareLaunchArgument('thread_priority', default_value='',
                              description="the nodes' SCHED_FIFO priority, 1-99; 0: normal "
                              "scheduling (empty: in wall time the file's, else 50; in "
                              'lockstep 0)'),
        DeclareLaunchArgument('cpu_affinity', default_value='',
                              description="CPUs the nodes run on, e.g. [1] (empty: the file's, "
                              'else any)'),
        DeclareLaunchArgument('lock_memory', default_value='',
                              description="true: lock the nodes' memory (empty: the file's, "
                              'else false)'),
        OpaqueFunction(function=loop_nodes),
    ])
