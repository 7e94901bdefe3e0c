"""
Launch the nodes of config/two_link_wide.yaml (lockstep unless ``realtime:=true``).

Example 3, Theorem 3, wider RBF and F = 200 I (reaches the paper).

::

    ros2 launch adaptive_rbf_control two_link_wide.launch.py [realtime:=true]

The same as ``scenario.launch.py config:=two_link_wide.yaml``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource

CONFIG = 'two_link_wide.yaml'


def generate_launch_description() -> LaunchDescription:
    """Include scenario.launch.py with this scenario's file."""
    share = get_package_share_directory('adaptive_rbf_control')
    return LaunchDescription([IncludeLaunchDescription(
        PythonLaunchDescriptionSource(os.path.join(share, 'launch', 'scenario.launch.py')),
        launch_arguments={'config': os.path.join(share, 'config', CONFIG)}.items())])
