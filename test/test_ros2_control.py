"""
The controller on a ros2_control robot's topics, with the two-link simulator standing in.

The robot's side is the simulator's ``published_joints`` (a joint_state_broadcaster's
JointState: the arm's joints shuffled, among one the law does not control) and
``command_interface: float64_multi_array`` (a JointGroupEffortController's command); the
controller's is ``joints`` and ``effort_output``. In wall time the arm so driven tracks as the
stamped loop does; over the remapped topics, messages a robot could send wrong (a state without
a joint, without velocities, a command of the wrong length) are counted and leave the loop
unharmed.
"""

from pathlib import Path
import time

import pytest
from scenario_runs import figures, run, unjudgeable

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ROOT / 'config' / 'ros2_control' / 'two_link.yaml'
STAMPED = ROOT / 'config' / 'two_link.yaml'
CONTROLLER = ('-m', 'adaptive_rbf_control.nodes.controller')
REFERENCE = ('-m', 'adaptive_rbf_control.nodes.reference')
SIMULATOR = ('-m', 'plant_sims.sim_node', 'two_link_sim')
#: The robot's topics, as a ros2_control robot names them.
JOINT_STATES = '/joint_states'
COMMANDS = '/effort_controller/commands'
STARTUP_S = 45.0

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_the_arm_through_ros2_control_topics_tracks_as_the_stamped_loop(
        node_processes, tmp_path):
    """Wall time: RMS after adaptation within 2x of the stamped loop's, each joint."""
    options = ('--realtime', '--duration', '4.0')
    robot = run(node_processes, tmp_path, ROBOT, *options, name='robot')
    stamped = run(node_processes, tmp_path, STAMPED, *options, name='stamped')
    for summary, config in ((robot, ROBOT), (stamped, STAMPED)):
        reason = unjudgeable(summary, config)
        if reason:
            pytest.skip('%s: %s' % (config.name, reason))
    for got, bound in zip(robot['rms_after'], stamped['rms_after']):
        assert got <= 2.0 * bound, (figures(robot), figures(stamped))


def test_the_scenario_refuses_lockstep_for_a_robot_interface(node_processes):
    """A Float64MultiArray has no stamp: the runner says to add --realtime, exit 1."""
    runner = node_processes('scenario', '-m', 'adaptive_rbf_control.scenario', str(ROBOT))
    assert runner.wait(60.0) == 1
    assert 'runs in wall time only' in runner.stderr() and '--realtime' in runner.stderr()


def test_refused_robot_messages_leave_the_loop_unharmed(node_processes, rclpy_context):
    """
    Over the robot's topic names: bad states and a bad command are counted, tracking goes on.

    A state without one of the joints, one without velocities (a joint_state_broadcaster on
    hardware without a velocity interface), and a command of three efforts for two joints.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from waiting import spin_until
    files = ('--ros-args', '--params-file', str(ROBOT), '-p', 'thread_priority:=0')
    remaps = ('-r', 'state:=%s' % JOINT_STATES, '-r', 'effort:=%s' % COMMANDS)
    node_processes('controller', *CONTROLLER, *files, *remaps)
    node_processes('two_link_sim', *SIMULATOR, *files, '-p', 'lockstep:=false', *remaps)
    node_processes('reference', *REFERENCE, *files)
    node = Node('robot_probe', context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    internals, statuses = [], {}
    node.create_subscription(JointState, 'controller/internals', internals.append, qos)

    def keep_statuses(msg) -> None:
        for status in msg.status:
            statuses[status.name.split(':')[0]] = {kv.key: kv.value for kv in status.values}

    node.create_subscription(DiagnosticArray, '/diagnostics', keep_statuses, qos)
    states = node.create_publisher(JointState, JOINT_STATES, 10)
    commands = node.create_publisher(Float64MultiArray, COMMANDS, 10)

    def tracking(after: int = 0) -> bool:
        rows = internals[after:][-200:]
        return len(rows) == 200 and all(
            abs(m.position[list(m.name).index(name)]) < 0.05
            for m in rows for name in ('e_1', 'e_2'))

    try:
        spin_until(executor, tracking, 'the arm to track (|e| < 0.05 for 200 ticks)', STARTUP_S)
        spin_until(executor, lambda: states.get_subscription_count() >= 1
                   and commands.get_subscription_count() >= 1, 'the loop to hear the probe',
                   10.0)
        # Apart in time: each subscription keeps the latest message only (a robot's next
        # state replaces a bad one within a period), so some may be overwritten unread.
        bad = (lambda: states.publish(JointState(name=['gripper', 'joint2'],
                                                 position=[0.0, 0.1], velocity=[0.0, 0.0])),
               lambda: states.publish(JointState(name=['joint1', 'joint2'],
                                                 position=[0.0, 0.1])),
               lambda: commands.publish(Float64MultiArray(data=[1.0, 2.0, 3.0])))
        for _ in range(5):
            for publish in bad:
                publish()
                deadline = time.monotonic() + 0.05
                while time.monotonic() < deadline:
                    executor.spin_once(timeout_sec=0.01)
        sent = len(internals)

        def counted() -> bool:
            controller = statuses.get('controller', {})
            simulator = statuses.get('two_link_sim', {})
            return (int(controller.get('rejected_states', 0)) >= 1
                    and int(simulator.get('rejected_efforts', 0)) >= 1)

        spin_until(executor, counted, 'the refusals on /diagnostics (%s)' % statuses, 10.0)
        assert "no joint 'joint1'" in statuses['controller']['last_rejection'] or \
            'velocity' in statuses['controller']['last_rejection']
        assert 'effort must have 2 values' in statuses['two_link_sim']['last_rejection']
        spin_until(executor, lambda: tracking(sent), 'tracking after the refusals', 10.0)
        assert int(statuses['controller']['rejected_ticks']) == 0
    finally:
        node.destroy_node()


#: Waypoints of the arm (rad), a second apart, at rest at each: a teach-and-repeat script's.
WAYPOINTS = ((0.3, 0.8), (-0.2, 0.4), (0.1, 0.6))
#: |e| at a waypoint's instant (rad). Measured: 0.0021, 0.022 and 0.0040 at the three, the same
#: to 1e-4 in three runs: the law's transient on the steps of y_d'' at the waypoints, which its
#: network, from zero weights, has not learnt 1-2 s into the run. The bound is the claim, not
#: the measurement: within 3 degrees of every waypoint, at its instant.
WAYPOINT_BOUND = 0.05


def test_a_waypoint_trajectory_is_followed_through_its_points(node_processes, rclpy_context):
    """
    No reference node: one JointTrajectory of three waypoints, joints in the robot's order.

    It starts 0.5 s after it is sent (its stamp), from where the arm is, and the arm is at
    each waypoint at its instant, then holds the last.
    """
    from builtin_interfaces.msg import Duration, Time
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from waiting import spin_until, stamp_ns
    files = ('--ros-args', '--params-file', str(ROBOT), '-p', 'thread_priority:=0')
    remaps = ('-r', 'state:=%s' % JOINT_STATES, '-r', 'effort:=%s' % COMMANDS)
    node_processes('controller', *CONTROLLER, *files, *remaps)
    node_processes('two_link_sim', *SIMULATOR, *files, '-p', 'lockstep:=false', *remaps)
    node = Node('waypoint_probe', context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    internals = []
    node.create_subscription(JointState, 'controller/internals', internals.append,
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    states = []
    node.create_subscription(JointState, JOINT_STATES, states.append, 10)
    trajectories = node.create_publisher(JointTrajectory, 'reference', 10)
    try:
        spin_until(executor, lambda: states and trajectories.get_subscription_count() >= 1,
                   'the arm and the controller', STARTUP_S)
        start_ns = time.time_ns() + 500_000_000
        message = JointTrajectory(joint_names=['joint2', 'joint1'])  # not the plant's order
        message.header.stamp = Time(sec=start_ns // 10 ** 9, nanosec=start_ns % 10 ** 9)
        for k, (q1, q2) in enumerate(WAYPOINTS):
            message.points.append(JointTrajectoryPoint(
                positions=[q2, q1], velocities=[0.0, 0.0],
                time_from_start=Duration(sec=k + 1)))
        trajectories.publish(message)
        end_ns = start_ns + len(WAYPOINTS) * 10 ** 9
        spin_until(executor, lambda: internals and stamp_ns(internals[-1]) > end_ns + 10 ** 8,
                   'ticks past the last waypoint', 15.0)
        for k in range(len(WAYPOINTS)):
            at_ns = start_ns + (k + 1) * 10 ** 9
            tick = min(internals, key=lambda m: abs(stamp_ns(m) - at_ns))
            assert abs(stamp_ns(tick) - at_ns) < 5_000_000, 'no tick near waypoint %d' % k
            errors = [tick.position[list(tick.name).index(name)] for name in ('e_1', 'e_2')]
            assert max(map(abs, errors)) < WAYPOINT_BOUND, (k, errors)
    finally:
        node.destroy_node()
