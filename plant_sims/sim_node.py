"""
The simulator nodes ``siso_sim``, ``mems_sim`` and ``two_link_sim``: one plant each.

Run one on a scenario file, or with no arguments (the plant's default start)::

    ros2 run adaptive_rbf_control siso_sim --ros-args --params-file config/<scenario>.yaml

Publishes ``state`` (sensor_msgs/JointState: the plant's joints, or ``published_joints`` as a
robot's joint_state_broadcaster would, effort = the effort applied, stamped with the simulation
time of the sample), in lockstep ``/clock`` (every few steps: ``clock_rate_hz``) and
``/diagnostics`` at 1 Hz and on watchdog events; subscribes ``effort`` (sensor_msgs/JointState,
effort = u; or with ``command_interface:=float64_multi_array`` std_msgs/Float64MultiArray, as a
ros2_control JointGroupEffortController takes). What it decides is
:mod:`plant_sims.simulation`.
"""

import sys
import time
from typing import List, Optional

from adaptive_rbf_control import cdr, parameters, realtime, ros_common, timebase
from adaptive_rbf_control.config import ConfigError
from diagnostic_msgs.msg import DiagnosticArray
from plant_sims.simulation import SimulationLoop
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

#: Simulator executables and their plants.
SIMULATORS = {'siso_sim': 'benchmark', 'mems_sim': 'mems', 'two_link_sim': 'two_link'}
DIAGNOSTICS_PERIOD_S = 1.0
_WATCH_PERIOD_S = 0.05


class SimulatorNode(Node):
    """
    Run a :class:`plant_sims.simulation.SimulationLoop` for the loop, in lockstep or wall time.

    Parameters
    ----------
    node_name : str
        ``siso_sim``, ``mems_sim`` or ``two_link_sim`` (its section of a scenario file).
    plant_name : str
        The plant (:func:`plant_sims.make_plant`).
    argv : list of str, optional
        The command line (default ``sys.argv``), to name the parameters file in errors.

    Raises
    ------
    ConfigError
        A parameter of the wrong type, out of range, or an initial state or disturbance the
        plant refuses, as ``<file>: <key>: <reason>``.

    """

    def __init__(self, node_name: str, plant_name: str,
                 argv: Optional[List[str]] = None) -> None:
        super().__init__(node_name)
        values, sources = ros_common.declare_table(self, parameters.SIMULATOR, argv)
        self.realtime_options = realtime.Options.of(values)
        try:
            self._loop = loop = SimulationLoop(values, plant_name, self,
                                               lambda: self.get_clock().now().nanoseconds)
        except ValueError as error:
            raise ConfigError('%s: %s' % (sources.label, error)) from None
        period_ns = loop.period_ns  # effort_timeout_s >= 2 periods: a rule of the table
        self._state_out = loop.state_out
        self._clock_out = cdr.ClockWriter()
        self._state_pub = self.create_publisher(JointState, 'state', ros_common.PUBLISHER_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # Raw: read from the bytes (cdr), cheaper on the critical path than a message object.
        if loop.command_interface == 'float64_multi_array':
            effort = (Float64MultiArray, self._decoded(cdr.float64_multi_array, loop.on_command))
        else:
            effort = (JointState, self._decoded(cdr.joint_state, loop.on_effort))
        self.create_subscription(effort[0], 'effort', effort[1], ros_common.LATEST_QOS, raw=True)
        steady = ros_common.steady_clock()
        self.create_timer(DIAGNOSTICS_PERIOD_S, self.report, clock=steady)
        if loop.lockstep:
            self._clock_pub = self.create_publisher(Clock, '/clock', ros_common.CLOCK_QOS)
            self.create_timer(_WATCH_PERIOD_S, self._watch, clock=steady)
        else:
            self.create_timer(period_ns / timebase.NS_PER_S, self._on_wall_tick, clock=steady)
        # The first log call of a process is slow (rclpy's caller lookup fills inspect's
        # caches): made here, not when the watchdog trips.
        self.get_logger().info('%s, %s at %g Hz; effort watchdog %g s, safe effort %s' % (
            loop.plant.name, 'lockstep' if loop.lockstep else 'wall time', values['rate_hz'],
            values['effort_timeout_s'], values['safe_effort']))

    # ------------------------------------------------------------------ the loop's outputs
    def publish_state(self) -> None:
        """Publish the loop's state."""
        self._state_pub.publish(self._state_out.data())

    def publish_clock(self, t_ns: int) -> None:
        """Publish /clock at ``t_ns``."""
        self._clock_out.set_stamp(t_ns)
        self._clock_pub.publish(self._clock_out.data())

    def log(self, severity: str, text: str) -> None:
        """Log a line of the loop's."""
        ros_common.log(self, severity, text)

    def report(self) -> None:
        """Publish the simulation's diagnostics."""
        self._diagnostics_pub.publish(ros_common.diagnostic_array(
            self._loop.diagnostics(time.monotonic_ns()), '%s: simulation' % self.get_name(),
            self._loop.plant.name, self.get_clock().now().to_msg()))

    # ------------------------------------------------------------------ callbacks
    def _decoded(self, read, take):
        """Return the callback of ``effort``: ``take`` what ``read`` decodes, or refuse it."""
        def on_effort(data: bytes) -> None:
            try:
                msg = read(data)
            except cdr.CdrError as error:
                self._loop.refuse(str(error), time.monotonic_ns())
                return
            take(msg, time.monotonic_ns())
        return on_effort

    def _watch(self) -> None:
        self._loop.watch(time.monotonic_ns(), self._state_pub.get_subscription_count())

    def _on_wall_tick(self) -> None:
        self._loop.on_wall_tick(time.monotonic_ns())

    def finish(self) -> None:
        """Log the wall-time summary: late efforts, effort timeouts, own stalls."""
        summary = self._loop.summary()
        if summary is not None:
            self.get_logger().info(summary)


def _main(node_name: str, args: Optional[List[str]]) -> int:
    plant = SIMULATORS[node_name]
    return ros_common.run(lambda: SimulatorNode(node_name, plant, args), node_name, args)


def siso_main(args: Optional[List[str]] = None) -> int:
    """Run ``siso_sim`` (Example 1's benchmark plant (43)); return the exit status."""
    return _main('siso_sim', args)


def mems_main(args: Optional[List[str]] = None) -> int:
    """Run ``mems_sim`` (Example 2's MEMS actuator (44)-(45)); return the exit status."""
    return _main('mems_sim', args)


def two_link_main(args: Optional[List[str]] = None) -> int:
    """Run ``two_link_sim`` (Example 3's two-link arm (49)-(50)); return the exit status."""
    return _main('two_link_sim', args)


def main(args: Optional[List[str]] = None) -> int:
    """Run the simulator named by the first argument: ``python -m plant_sims.sim_node NAME``."""
    argv = sys.argv if args is None else args
    name = argv[1] if len(argv) > 1 else ''
    if name not in SIMULATORS:
        print('usage: python -m plant_sims.sim_node {%s} [--ros-args ...]'
              % ','.join(SIMULATORS), file=sys.stderr)
        return 2
    return _main(name, args)


if __name__ == '__main__':
    sys.exit(main())
