"""
The ``reference`` node: the desired trajectory y_d and its derivatives on ``reference``.

Run it on a scenario file, or with no arguments for Example 1's y_d = sin(2 pi t)::

    ros2 run adaptive_rbf_control reference --ros-args --params-file config/<scenario>.yaml

Publishes ``reference`` (trajectory_msgs/JointTrajectory): joint_names = the plant's outputs,
one point with positions = y_d, velocities = y_d', accelerations = y_d'' and, for order 3,
effort = y_d''' (JointTrajectoryPoint has no jerk field); fields above ``order`` stay empty.

Notes
-----
With ``use_sim_time`` (lockstep) it publishes on every ``/clock`` message t_k the sample for
the next step, t_k + period (the period of ``rate_hz``, which must be the simulator's), stamped
with that time: the controller holds it until the state of the same stamp comes, and computes
with the pair. So the reference is off the loop's critical path: a step costs the two DDS hops
state -> controller -> effort, instead of three in series (/clock -> reference -> controller)
when the reference answered each /clock with its own instant. A ``/clock`` it did not foresee
(the first one, a simulator restarted from t = 0, a jump, one it missed, or a pending step the
simulator sends again for a subscriber that joined late) gets its own sample first, then the
next one. The subscription is reliable, so no simulated step goes without its reference.

A ``/clock`` step that is not a whole number of periods means ``rate_hz`` is not the
simulator's: that is logged as an error, once, and from then on each sample is published on its
own ``/clock`` only, one hop slower per step. (With the simulator's period the shorter, the
controller refuses the sample published ahead of the step that told, and the loop resumes when
its watchdog has tripped and the simulator sends that step again.)

In wall time it publishes on a ``rate_hz`` timer, stamped with the node's clock, for t counted
from the moment the first subscriber (the controller) was matched: the trajectory starts when
someone listens, not when the process started.

"""

import sys
from typing import List, Optional

from adaptive_rbf_control import factory, parameters
from adaptive_rbf_control.config import ConfigError
from adaptive_rbf_control.nodes import common
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

# The JointTrajectoryPoint fields carrying y_d^(0..3).
DERIVATIVE_FIELDS = ('positions', 'velocities', 'accelerations', 'effort')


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
        values, sources = common.declare_table(self, parameters.REFERENCE, argv)
        try:
            plant = factory.make_plant(values['plant'])
            self._reference = factory.make_reference(values, plant)
        except ValueError as error:
            raise ConfigError('%s: %s' % (sources.label, error)) from None
        order = values['order']
        message = JointTrajectory(joint_names=list(plant.output_names))
        point = JointTrajectoryPoint()
        fields = DERIVATIVE_FIELDS[:order + 1]
        for field in fields:
            setattr(point, field, [0.0] * plant.n_outputs)
        message.points = [point]
        # Kept serialized: each sample writes the stamp and the values into the bytes.
        self._message = common.SerializedMessage(message, [(point, f) for f in fields],
                                                 message.header.stamp)
        self._columns = self._message.views
        self._publisher = self.create_publisher(JointTrajectory, 'reference',
                                                common.PUBLISHER_QOS)
        self._start_ns: Optional[int] = None
        self._period_ns = factory.period_ns(values['rate_hz'])
        self._clock_ns: Optional[int] = None  # the latest /clock
        self._ahead_ns: Optional[int] = None  # the sample published ahead: the /clock foreseen
        self._look_ahead = True
        if self.get_parameter('use_sim_time').value:
            self.create_subscription(Clock, '/clock', self._on_clock, common.LATEST_QOS)
        else:
            self.create_timer(1.0 / values['rate_hz'], self._on_timer)

    def _publish(self, stamp_ns: int, t_ns: int) -> None:
        sample = self._reference.sample(factory.seconds(t_ns))
        for k, column in enumerate(self._columns):
            column[:] = sample[:, k]
        self._message.set_stamp(stamp_ns)
        self._message.publish(self._publisher)

    def _on_clock(self, msg: Clock) -> None:
        """Publish the sample of the next step; first this one's, if it was not foreseen."""
        t_ns = common.to_ns(msg.clock)
        previous = self._clock_ns
        self._clock_ns = t_ns
        if t_ns != self._ahead_ns:
            if (self._look_ahead and previous is not None and t_ns > previous
                    and (t_ns - previous) % self._period_ns):
                self._look_ahead = False
                self._ahead_ns = None
                self.get_logger().error(
                    '/clock stepped %.9f s, not a whole number of periods of rate_hz (%.9f s): '
                    "in lockstep rate_hz must be the simulator's; each sample is now published "
                    'on its own /clock only (one DDS hop more per step)' % (
                        (t_ns - previous) / common.NS_PER_S, self._period_ns / common.NS_PER_S))
            self._publish(t_ns, t_ns)
        if self._look_ahead:
            self._ahead_ns = t_ns + self._period_ns
            self._publish(self._ahead_ns, self._ahead_ns)

    def _on_timer(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        if self._start_ns is None:
            if self._publisher.get_subscription_count() == 0:
                return
            self._start_ns = now_ns
        self._publish(now_ns, now_ns - self._start_ns)


def main(args: Optional[List[str]] = None) -> int:
    """Run the reference node until SIGINT or SIGTERM; return the exit status."""
    return common.run(lambda: ReferenceNode(args), 'reference', args)


if __name__ == '__main__':
    sys.exit(main())
