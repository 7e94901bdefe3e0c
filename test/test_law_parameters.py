"""
A controller node declares the parameters of its own law only, and checks the table's rules.

Over DDS: each law's controller is started in a namespace of its own and its parameters are
listed with its ``list_parameters`` service (what ``ros2 param list`` calls); the refusals at
start are the offline validation's messages.
"""

import time

from adaptive_rbf_control import choices, parameters
from adaptive_rbf_control.config import ConfigError, load_scenario, scenario_dir
import pytest

pytestmark = pytest.mark.ros

CONTROLLER = ('-m', 'adaptive_rbf_control.nodes.controller')
#: A plant each law fits.
PLANTS = {'theorem3': 'two_link', 'model_free': 'two_link', 'lqr': 'mems'}
#: What rclpy declares on every node.
RCLPY = {'use_sim_time', 'start_type_description_service'}
BASELINES = {'kp', 'ki', 'kd', 'anti_windup', 'lqr_q', 'lqr_r', 'lqr_set_point', 'lqr_discrete'}


def _list_parameters(context, service: str, timeout_s: float = 60.0) -> set:
    """Return the names ``service`` (a node's list_parameters) lists, once it answers."""
    from rcl_interfaces.srv import ListParameters
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    node = Node('lister', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        client = node.create_client(ListParameters, service)
        deadline = time.monotonic() + timeout_s
        while not client.service_is_ready():
            assert time.monotonic() < deadline, 'no service %s' % service
            executor.spin_once(timeout_sec=0.05)
        future = client.call_async(ListParameters.Request())
        while not future.done():
            assert time.monotonic() < deadline, 'no answer from %s' % service
            executor.spin_once(timeout_sec=0.05)
        return set(future.result().result.names)
    finally:
        node.destroy_node()


def test_each_laws_controller_lists_its_own_parameters_only(node_processes, rclpy_context):
    processes = {law: node_processes(law, *CONTROLLER, '--ros-args', '-r', '__ns:=/%s' % law,
                                     '-p', 'law:=%s' % law,
                                     '-p', 'plant:=%s' % PLANTS.get(law, 'benchmark'))
                 for law in choices.LAWS}
    for law, process in processes.items():
        listed = _list_parameters(rclpy_context, '/%s/controller/list_parameters' % law)
        own = {spec.name for spec in parameters.law_table(law)}
        assert listed - RCLPY == own, (law, process.stderr())
        if law == 'theorem2':
            assert not listed & BASELINES
            # Its 30, the robot interface's 2 (joints, effort_output), the real-time options.
            assert (len(listed - RCLPY) == 30 + 2 + len(parameters.REALTIME)
                    < len(parameters.CONTROLLER))
    for process in processes.values():
        assert process.stop() == 0, process.stderr()


def test_refusals_at_start_are_the_offline_messages(node_processes, tmp_path):
    """Another law's key and a broken cross-field rule stop the node with validate's reason."""
    mixed = tmp_path / 'mixed.yaml'
    mixed.write_text((scenario_dir() / 'example1_f_g_unknown.yaml').read_text().replace(
        '    kv: 20.0', '    kv: 20.0\n    kp: [1.0]'))
    short = tmp_path / 'short.yaml'
    short.write_text((scenario_dir() / 'example1_f_unknown.yaml').read_text().replace(
        '    kv: 20.0', '    kv: 20.0\n    state_timeout_s: 0.0015'))
    cases = {}
    for name, path in (('mixed', mixed), ('short', short)):
        with pytest.raises(ConfigError) as offline:
            load_scenario(path)
        # The offline message: '<file> [controller]: <reason>'; the node's '<file>: <reason>'.
        reason = str(offline.value).split(' [controller]: ', 1)[1]
        cases[name] = (node_processes(name, *CONTROLLER, '--ros-args', '--params-file',
                                      str(path)), 'controller: %s: %s' % (path, reason))
    assert 'kp: a parameter of law pid, not of law theorem2' in cases['mixed'][1]
    assert 'state_timeout_s: must be at least 2 periods of rate_hz' in cases['short'][1]
    for process, expected in cases.values():
        assert process.wait() == 1, process.stderr()
        lines = process.stderr().strip().splitlines()
        assert lines == [expected], lines
