"""
Launch the nodes of config/example1_f_unknown.yaml (lockstep unless ``realtime:=true``).

Example 1, Theorem 1 (f unknown, g known), paper settings.

::

    ros2 launch adaptive_rbf_control example1_f_unknown.launch.py [realtime:=true]

The same as ``scenario.launch.py config:=example1_f_unknown.yaml``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource

CONFIG = 'example1_f_unknown.yaml'


def generate_launch_description() -> LaunchDescription:
    """Include scenario.launch.py with this scenario's file."""
    share = get_package_share_directory('adaptive_rbf_control')
    return LaunchDescription([IncludeLaunchDescription(
        PythonLaunchDescriptionSource(os.path.join(share, 'launch', 'scenario.launch.py')),
        launch_arguments={'config': os.path.join(share, 'config', CONFIG)}.items())])
