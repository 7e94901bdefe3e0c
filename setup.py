"""Install rules of the ament_python package adaptive_rbf_control."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'adaptive_rbf_control'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(include=['adaptive_rbf_control*', 'plant_sims*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.json')),
        ('share/' + package_name + '/config/ros2_control', glob('config/ros2_control/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='adaptive_rbf_control developers',
    maintainer_email='adaptive-rbf-control@example.com',
    description='Direct adaptive RBF neural control (Kar and Behera 2009) as ROS 2 loops.',
    license='Apache-2.0',
    extras_require={'test': ['pytest'], 'dask': ['distributed']},
    entry_points={
        'console_scripts': [
            'controller = adaptive_rbf_control.nodes.controller:main',
            'reference = adaptive_rbf_control.nodes.reference:main',
            'recorder = adaptive_rbf_control.nodes.recorder:main',
            'scenario = adaptive_rbf_control.scenario:main',
            'replay = adaptive_rbf_control.replay.cli:main',
            'paper = adaptive_rbf_control.paper:main',
            'sweep = adaptive_rbf_control.sweep.cli:main',
            'siso_sim = plant_sims.sim_node:siso_main',
            'mems_sim = plant_sims.sim_node:mems_main',
            'two_link_sim = plant_sims.sim_node:two_link_main',
        ],
    },
)
