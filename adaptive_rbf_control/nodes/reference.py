"""
The ``reference`` node: the desired trajectory y_d and its derivatives on ``reference``.

Run it on a scenario file, or with no arguments for Example 1's y_d = sin(2 pi t)::

    ros2 run adaptive_rbf_control reference --ros-args --params-file config/<scenario>.yaml

Publishes ``reference`` (trajectory_msgs/JointTrajectory): joint_names = the plant's outputs
(by their ``joints`` names);
each point is the sample at header.stamp + its time_from_start, with positions = y_d,
velocities = y_d', accelerations = y_d'' and, for order 3, effort = y_d''' (JointTrajectoryPoint
has no jerk field); fields above ``order`` stay empty. A message is the samples of several
steps, a period of ``rate_hz`` apart: in wall time, ``publish_rate_hz`` times a second, from the
current step to ``look_ahead_s`` ahead (each replaces the one before); in lockstep, on each
``/clock``, those up to ``look_ahead_s`` ahead not published yet.

The design notes are in ``docs/DESIGN.md``.
"""

import os
import sys
from typing import Dict, List, Optional

from adaptive_rbf_control import cdr, factory, parameters, realtime, ros_common, timebase
from adaptive_rbf_control.config import ConfigError
from plant_sims import make_plant
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory


class ReferenceNode(Node):
    """
    Publish :func:`factory.make_reference` of the ``reference`` parameters.

    Parameters
    ----------
    argv : list of str, optional
        The command line (default ``sys.argv``), to name the parameters file in errors.

    Raises
    ------
    ConfigError
        A parameter of the wrong type or out of range, as ``<file>: <key>: <reason>``.

    """

    def __init__(self, argv: Optional[List[str]] = None) -> None:
        super().__init__('reference')
        values, sources = ros_common.declare_table(self, parameters.REFERENCE, argv)
        self.realtime_options = realtime.Options.of(values)
        try:
            self._plant = make_plant(values['plant'])
            self._reference = factory.make_reference(values, self._plant)
            self._outputs = factory.robot_outputs(factory.robot_joints(values, self._plant),
                                                  self._plant)
        except ValueError as error:
            raise ConfigError('%s: %s' % (sources.label, error)) from None
        self._fields = cdr.TRAJECTORY_FIELDS[:values['order'] + 1]  # y_d^(0..order)
        # Kept as bytes, one message per number of points: each publication writes the stamp
        # and the samples into them.
        self._messages: Dict[int, cdr.JointTrajectoryWriter] = {}
        self._publisher = self.create_publisher(JointTrajectory, 'reference',
                                                ros_common.PUBLISHER_QOS)
        self._start_ns: Optional[int] = None  # wall time: when t = 0
        self._loop_sub = None  # wall time, start_with_loop: until the loop's first tick
        # Kept with the MultiThreadedExecutor (docs/DESIGN.md, "The reference node").
        self._drop_loop_sub = os.environ.get(ros_common.EXECUTOR_VARIABLE, 'events') != 'multi'
        self._period_ns = timebase.period_ns(values['rate_hz'])
        # Whole periods, at least one: the next step's sample is always out.
        self._horizon_ns = self._period_ns * max(1, round(
            values['look_ahead_s'] * timebase.NS_PER_S / self._period_ns))
        # Wall time: the samples in a message, from the current step to the look-ahead.
        self._count = self._horizon_ns // self._period_ns + 1
        self._clock_ns: Optional[int] = None  # the latest /clock
        self._published_ns: Optional[int] = None  # the latest sample published ahead
        self._look_ahead = True
        self._beyond_logged = False
        if self.get_parameter('use_sim_time').value:
            self.create_subscription(Clock, '/clock', self._on_clock, ros_common.LATEST_QOS)
        else:
            if values['start_with_loop']:
                # The controller's internals, whatever its effort_output (a ros2_control
                # command topic has no stamp, and may be another node's). Raw: only the
                # arrival matters, the bytes are not read.
                self._loop_sub = self.create_subscription(
                    JointState, 'controller/internals', self._on_loop, ros_common.LATEST_QOS,
                    raw=True)
            publish_ns = timebase.period_ns(values['publish_rate_hz'])
            if self._horizon_ns < publish_ns:
                raise ConfigError(
                    '%s: look_ahead_s: in wall time the samples of a message must last until '
                    'the next: at least 1/publish_rate_hz = %g s (got %g s, %d periods of '
                    'rate_hz)' % (sources.label, publish_ns / timebase.NS_PER_S,
                                  values['look_ahead_s'], self._horizon_ns // self._period_ns))
            self.create_timer(publish_ns / timebase.NS_PER_S, self._on_timer)

    def _message(self, count: int) -> cdr.JointTrajectoryWriter:
        """Return the message of ``count`` points, a period apart."""
        message = self._messages.get(count)
        if message is None:
            message = cdr.JointTrajectoryWriter(
                self._outputs, self._fields,
                [k * self._period_ns for k in range(count)])
            self._messages[count] = message
        return message

    def _publish(self, stamp_ns: int, t_ns: int, count: int = 1, moving: bool = True) -> None:
        """
        Publish the samples of t_ns and the ``count - 1`` steps after it, stamped stamp_ns.

        Not ``moving``: every point is the sample of t_ns.
        """
        message = self._message(count)
        step_ns = self._period_ns if moving else 0
        for k in range(count):
            message.set_point(k, self._reference.sample(timebase.seconds(t_ns + k * step_ns)))
        message.set_stamp(stamp_ns)
        self._publisher.publish(message.data())

    def _on_clock(self, msg: Clock) -> None:
        """Publish the samples up to the look-ahead not out yet; from this one's if unforeseen."""
        t_ns = ros_common.to_ns(msg.clock)
        previous = self._clock_ns
        published = self._published_ns
        self._clock_ns = t_ns
        forward = previous is not None and t_ns > previous
        if self._look_ahead and forward and (t_ns - previous) % self._period_ns:
            self._look_ahead = False
            self.get_logger().error(
                '/clock stepped %.9f s, not a whole number of periods of rate_hz (%.9f s): '
                "in lockstep rate_hz must be the simulator's; each sample is now published "
                'on its own /clock only (one DDS hop more per step)' % (
                    (t_ns - previous) / timebase.NS_PER_S, self._period_ns / timebase.NS_PER_S))
        if not self._look_ahead:
            self._publish(t_ns, t_ns)
            return
        if forward and t_ns <= published:
            first_ns = published + self._period_ns
        else:
            first_ns = t_ns
            if forward and not self._beyond_logged:
                self._beyond_logged = True
                self.get_logger().warning(
                    '/clock %.9f s came after the samples published ahead (to %.9f s): '
                    'the steps in between waited for the simulator to send them again; if '
                    'this recurs, look_ahead_s (%g s) is shorter than the /clock period of '
                    'the simulator' % (t_ns / timebase.NS_PER_S, published / timebase.NS_PER_S,
                                       self._horizon_ns / timebase.NS_PER_S))
        last_ns = t_ns + self._horizon_ns
        self._publish(first_ns, first_ns, (last_ns - first_ns) // self._period_ns + 1)
        self._published_ns = last_ns

    def _on_loop(self, data: bytes) -> None:
        """Wall time: the loop has ticked, so t = 0 is now (see the module notes)."""
        del data
        if self._start_ns is None:
            self._start_ns = now_ns = self.get_clock().now().nanoseconds
            self._publish_ahead(now_ns)

    def _publish_ahead(self, now_ns: int) -> None:
        """Wall time: publish the samples from the step of ``now_ns`` to the look-ahead."""
        t_ns = max(now_ns - self._start_ns, 0) // self._period_ns * self._period_ns
        self._publish(self._start_ns + t_ns, t_ns, self._count)

    def _on_timer(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        if self._start_ns is None:
            if self._publisher.get_subscription_count() == 0:
                return
            if self._loop_sub is not None:
                # y_d(0) until the first tick; none before the controller's internals are
                # matched, so that the controller cannot tick unheard by this node.
                if self._loop_sub.get_publisher_count() > 0:
                    self._publish(now_ns, 0, self._count, moving=False)
                return
            self._start_ns = now_ns
        elif self._loop_sub is not None and self._drop_loop_sub:
            # Here rather than in its own callback, which the executor is still running.
            self.destroy_subscription(self._loop_sub)
            self._loop_sub = None
        self._publish_ahead(now_ns)


def main(args: Optional[List[str]] = None) -> int:
    """Run the reference node until SIGINT or SIGTERM; return the exit status."""
    return ros_common.run(lambda: ReferenceNode(args), 'reference', args)


if __name__ == '__main__':
    sys.exit(main())
