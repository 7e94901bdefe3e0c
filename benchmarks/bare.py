"""
The floors of the ROS benchmarks: a bare rclpy timer, publish and echo, as processes.

::

    python -m benchmarks.bare timer --rate HZ --duration S --out FILE.npy
    python -m benchmarks.bare publish --rate HZ --duration S --out FILE.npy
    python -m benchmarks.bare echo --timeout S

``timer``: one node whose timer callback only stores ``time.monotonic_ns()``; it runs for the
duration after its first tick and saves the tick times (int64 ns) to FILE. ``publish``: the
same timer, whose callback publishes an effort-sized ``sensor_msgs/JointState`` (one name, one
effort, kept as bytes: the controller's own publish) on ``bare_effort`` with the loop's QoS
and times that publish; from the first tick with a reader on the topic it saves (tick time,
publish wall time) in ns, shape (K, 2). ``echo``: one node that publishes on ``pong`` every
``sensor_msgs/JointState`` it receives on ``ping``, with the QoS of the loop's topics. All
spin the way the package's nodes do (the executor of
:func:`adaptive_rbf_control.ros_common.make_executor`, chosen by ``ADAPTIVE_RBF_EXECUTOR``,
with ``spin_once`` and a timeout), at the loop's default scheduling (``thread_priority``
50: SCHED_FIFO where the system allows it, with the EventsExecutor only, as the nodes), stop
on SIGINT or SIGTERM and never run longer than their duration or timeout.
"""

import argparse
import os
import sys
import time
from typing import List, Optional

from adaptive_rbf_control import cdr, parameters, realtime, ros_common
import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState


class BareTimer(Node):
    """A timer whose callback stores the tick time and nothing else."""

    def __init__(self, rate_hz: float, ticks: int) -> None:
        super().__init__('bare_timer')
        self.times = np.zeros(ticks, dtype=np.int64)
        self.count = 0
        self.create_timer(1.0 / rate_hz, self._on_timer)

    def _on_timer(self) -> None:
        if self.count < self.times.size:
            self.times[self.count] = time.monotonic_ns()
            self.count += 1


class BarePublish(Node):
    """A timer whose callback publishes an effort-sized message and times the publish."""

    def __init__(self, rate_hz: float, ticks: int) -> None:
        super().__init__('bare_publish')
        self.times = np.zeros((ticks, 2), dtype=np.int64)
        self.count = 0
        self._message = cdr.JointStateWriter(['u'], effort=1)
        self._publisher = self.create_publisher(JointState, 'bare_effort',
                                                ros_common.PUBLISHER_QOS)
        self.create_timer(1.0 / rate_hz, self._on_timer)

    def _on_timer(self) -> None:
        if self.count == 0 and self._publisher.get_subscription_count() == 0:
            return  # the floor is a publish to one reader, as the controller's to the simulator
        if self.count < len(self.times):
            tick_ns, start = time.monotonic_ns(), time.perf_counter_ns()
            self._publisher.publish(self._message.data())  # timed as the controller times its own
            self.times[self.count] = (tick_ns, time.perf_counter_ns() - start)
            self.count += 1


class BareEcho(Node):
    """Publish on ``pong`` each message received on ``ping``."""

    def __init__(self) -> None:
        super().__init__('bare_echo')
        self._publisher = self.create_publisher(JointState, 'pong', ros_common.PUBLISHER_QOS)
        self.create_subscription(JointState, 'ping', self._publisher.publish,
                                 ros_common.LATEST_QOS)


def _spin(node: Node, stop: ros_common.StopRequest, until) -> None:
    executor = ros_common.make_executor()
    executor.add_node(node)
    while not stop.requested and rclpy.ok() and not until():
        executor.spin_once(timeout_sec=ros_common.SPIN_TIMEOUT_S)


def main(argv: Optional[List[str]] = None) -> int:
    """Run the bare timer or the bare echo; return the exit status."""
    parser = argparse.ArgumentParser(prog='benchmarks.bare', description=__doc__.split('\n')[1])
    parser.add_argument('kind', choices=('timer', 'publish', 'echo'))
    parser.add_argument('--rate', type=float, default=1000.0, help='timer rate (Hz)')
    parser.add_argument('--duration', type=float, default=5.0,
                        help='timer, publish: run time (s)')
    parser.add_argument('--out', default=None,
                        help='timer, publish: .npy file of the tick (and publish) times')
    parser.add_argument('--timeout', type=float, default=60.0, help='echo: longest run (s)')
    args = parser.parse_args(argv)
    stop = ros_common.StopRequest()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        if args.kind in ('timer', 'publish'):
            kind = BareTimer if args.kind == 'timer' else BarePublish
            node = kind(args.rate, int(args.rate * args.duration) + 1)
        else:
            node = BareEcho()
        if os.environ.get(ros_common.EXECUTOR_VARIABLE, 'events') == 'events':
            realtime.apply(realtime.Options.of(parameters.defaults(parameters.REALTIME)))
        if args.kind in ('timer', 'publish'):
            deadline = time.monotonic() + args.duration + 30.0
            _spin(node, stop, lambda: node.count >= len(node.times)
                  or time.monotonic() > deadline)
            np.save(args.out, node.times[:node.count])
        else:
            deadline = time.monotonic() + args.timeout
            _spin(node, stop, lambda: time.monotonic() > deadline)
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
