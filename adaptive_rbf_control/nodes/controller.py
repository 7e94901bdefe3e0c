"""
The ``controller`` node: one law of Kar and Behera (2009), or a baseline, as a ROS 2 loop.

Run it on a scenario file, or with no arguments for Example 1 with Theorem 2::

    ros2 run adaptive_rbf_control controller --ros-args --params-file config/<scenario>.yaml

Subscribes ``state`` (sensor_msgs/JointState; the ``joints`` by name, e.g. ``/joint_states``)
and ``reference`` (trajectory_msgs/JointTrajectory);
publishes ``effort`` (sensor_msgs/JointState, effort = u, stamped as its state; or with
``effort_output:=float64_multi_array`` std_msgs/Float64MultiArray, for a ros2_control
JointGroupEffortController),
``controller/internals`` (sensor_msgs/JointState: the law's internals, then
:data:`~adaptive_rbf_control.loop.LOOP_INTERNALS` and ``effort_<input>``, in position) every
tick and ``/diagnostics`` at 1 Hz and on watchdog events; service ``~/reset_adaptation``
(std_srvs/Trigger). Gains are parameters named after the paper's symbols, changeable while it
runs (``ros2 param set /controller kv 30.0``). What it decides is :mod:`adaptive_rbf_control.loop`.
"""

import array
import sys
import time
from typing import List, Optional

from adaptive_rbf_control import cdr, parameters, realtime, ros_common, timebase
from adaptive_rbf_control.config import ConfigError
from adaptive_rbf_control.loop import ControllerLoop
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

__all__ = ['ControllerNode', 'main']

DIAGNOSTICS_PERIOD_S = 1.0
# How long the final safe effort may take to be acknowledged before the node goes (a reader
# starved of CPU acknowledges late; the wait ends as soon as every reader has).
FINAL_EFFORT_ACK_S = 2.0
#: With ``use_sim_time``, how many reference messages the subscription keeps.
REFERENCE_DEPTH = 4


def _plain(value):
    """Return a parameter value with arrays as lists (rclpy gives array.array for doubles)."""
    return list(value) if isinstance(value, array.array) else value


class ControllerNode(Node):
    """
    Run a :class:`~adaptive_rbf_control.loop.ControllerLoop` on the ``state`` topic.

    Parameters
    ----------
    argv : list of str, optional
        The command line (default ``sys.argv``), to name the parameters file in errors.

    Raises
    ------
    ConfigError
        A parameter of the wrong type, out of range, or a set of values the law refuses,
        as ``<file>: <key>: <reason>``.

    """

    def __init__(self, argv: Optional[List[str]] = None) -> None:
        super().__init__('controller')
        # Only the parameters of the law's own table are declared (parameters.law_table).
        values, sources = ros_common.declare_table(self, parameters.CONTROLLER, argv)
        self.realtime_options = realtime.Options.of(values)
        table = parameters.law_table(values['law'])
        period_ns = timebase.period_ns(values['rate_hz'])
        timeout_ns = round(values['state_timeout_s'] * timebase.NS_PER_S)
        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        try:
            self._loop = ControllerLoop(values, self._sim_time, self, table)
        except ValueError as error:
            raise ConfigError('%s: %s' % (sources.label, error)) from None
        self._effort_out = self._loop.effort_out
        self._internals_out = self._loop.internals_out

        effort_type = (Float64MultiArray if values['effort_output'] == 'float64_multi_array'
                       else JointState)
        self._effort_pub = self.create_publisher(effort_type, 'effort', ros_common.PUBLISHER_QOS)
        self._internals_pub = self.create_publisher(JointState, 'controller/internals',
                                                    ros_common.PUBLISHER_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # Raw: read from the bytes (cdr), cheaper on the critical path than a message object.
        self.create_subscription(JointState, 'state', self._on_state, ros_common.LATEST_QOS,
                                 raw=True)
        reference_qos = ros_common.LATEST_QOS
        if self._sim_time:
            reference_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=REFERENCE_DEPTH,
                                       reliability=ReliabilityPolicy.RELIABLE,
                                       durability=DurabilityPolicy.VOLATILE)
        self.create_subscription(JointTrajectory, 'reference', self._on_reference,
                                 reference_qos, raw=True)
        self.create_service(Trigger, '~/reset_adaptation', self._on_reset)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        steady = ros_common.steady_clock()
        if values['trigger'] == 'timer':
            # In wall time a monotonic timer and clock: an NTP step cannot move the ticks.
            self.create_timer(period_ns / timebase.NS_PER_S, self._on_timer,
                              clock=None if self._sim_time else steady)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self.report_periodic, clock=steady)
        # A tick of a wall-time timer checks the watchdog itself; otherwise nothing ticks
        # while the input is missing, so a steady timer does.
        if values['trigger'] != 'timer' or self._sim_time:
            self.create_timer(timeout_ns / 2 / timebase.NS_PER_S, self._watch, clock=steady)
        # The first log call of a process is slow (rclpy's caller lookup fills inspect's
        # caches): made here, not when the watchdog trips.
        self.get_logger().info(
            '%s on %s, trigger %s at %g Hz; watchdog %g s, safe effort %s, reference loss %s' % (
                values['law'], self._loop.plant.name, values['trigger'], values['rate_hz'],
                values['state_timeout_s'], values['safe_effort'], values['reference_loss']))

    # ------------------------------------------------------------------ the loop's outputs
    def publish_effort(self) -> None:
        """Publish the loop's effort."""
        self._effort_pub.publish(self._effort_out.data())

    def publish_internals(self) -> None:
        """Publish the loop's internals."""
        self._internals_pub.publish(self._internals_out.data())

    def log(self, severity: str, text: str) -> None:
        """Log a line of the loop's."""
        ros_common.log(self, severity, text)

    def report(self, periodic: bool = False) -> None:
        """Publish the loop's diagnostics."""
        status = self._loop.diagnostics(time.monotonic_ns(), self.get_clock().now().nanoseconds,
                                        periodic)
        self._diagnostics_pub.publish(ros_common.diagnostic_array(
            status, '%s: control loop' % self.get_name(), self._loop.plant.name,
            self.get_clock().now().to_msg()))

    def report_periodic(self) -> None:
        """Publish the 1 Hz diagnostics, closing the window of the rates."""
        self.report(periodic=True)

    # ------------------------------------------------------------------ callbacks
    def _clock_ns(self) -> int:
        """Return the node's clock (ROS time: system time, or /clock) in nanoseconds."""
        return self.get_clock().now().nanoseconds if self._sim_time else time.time_ns()

    def _on_state(self, data: bytes) -> None:
        try:
            msg = cdr.joint_state(data)
        except cdr.CdrError as error:
            self._loop.refuse('state', str(error), time.monotonic_ns())
            return
        self._loop.on_state(msg, self._clock_ns(), time.monotonic_ns())

    def _on_reference(self, data: bytes) -> None:
        try:
            msg = cdr.joint_trajectory(data)
        except cdr.CdrError as error:
            self._loop.refuse('reference', str(error), time.monotonic_ns())
            return
        self._loop.on_reference(msg, self._clock_ns(), time.monotonic_ns())

    def _on_timer(self) -> None:
        now_ns = time.monotonic_ns()
        tick_ns = self.get_clock().now().nanoseconds if self._sim_time else now_ns
        self._loop.on_timer(tick_ns, now_ns)

    def _watch(self) -> None:
        self._loop.watch(time.monotonic_ns())

    def _on_set_parameters(self, changes: List[Parameter]) -> SetParametersResult:
        reason = self._loop.set_parameters([(p.name, _plain(p.value)) for p in changes])
        if reason is None:
            return SetParametersResult(successful=True)
        return SetParametersResult(successful=False, reason=reason)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        del request
        response.success = True
        response.message = self._loop.request_reset()
        return response

    def finish(self) -> None:
        """Publish the safe effort once more before the node goes."""
        self._loop.publish_safe()
        self._effort_pub.wait_for_all_acked(Duration(seconds=FINAL_EFFORT_ACK_S))


def main(args: Optional[List[str]] = None) -> int:
    """Run the controller node until SIGINT or SIGTERM; return the exit status."""
    return ros_common.run(lambda: ControllerNode(args), 'controller', args)


if __name__ == '__main__':
    sys.exit(main())
