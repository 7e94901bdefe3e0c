"""
The floors of the ROS benchmarks: a bare rclpy timer and a bare echo, as processes.

::

    python -m benchmarks.bare timer --rate HZ --duration S --out FILE.npy
    python -m benchmarks.bare echo --timeout S

``timer``: one node whose timer callback only stores ``time.monotonic_ns()``; it runs for the
duration after its first tick and saves the tick times (int64 ns) to FILE. ``echo``: one node
that publishes on ``pong`` every ``sensor_msgs/JointState`` it receives on ``ping``, with the
QoS of the loop's topics. Both spin the way the package's nodes do (the executor of
:func:`adaptive_rbf_control.nodes.common.make_executor`, chosen by ``ADAPTIVE_RBF_EXECUTOR``,
with ``spin_once`` and a timeout), stop on SIGINT or SIGTERM and never run longer than their
duration or timeout.
"""

import argparse
import sys
import time
from typing import List, Optional

from adaptive_rbf_control.nodes import common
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


class BareEcho(Node):
    """Publish on ``pong`` each message received on ``ping``."""

    def __init__(self) -> None:
        super().__init__('bare_echo')
        self._publisher = self.create_publisher(JointState, 'pong', common.PUBLISHER_QOS)
        self.create_subscription(JointState, 'ping', self._publisher.publish,
                                 common.LATEST_QOS)


def _spin(node: Node, stop: common.StopRequest, until) -> None:
    executor = common.make_executor()
    executor.add_node(node)
    while not stop.requested and rclpy.ok() and not until():
        executor.spin_once(timeout_sec=common.SPIN_TIMEOUT_S)


def main(argv: Optional[List[str]] = None) -> int:
    """Run the bare timer or the bare echo; return the exit status."""
    parser = argparse.ArgumentParser(prog='benchmarks.bare', description=__doc__.split('\n')[1])
    parser.add_argument('kind', choices=('timer', 'echo'))
    parser.add_argument('--rate', type=float, default=1000.0, help='timer rate (Hz)')
    parser.add_argument('--duration', type=float, default=5.0, help='timer: run time (s)')
    parser.add_argument('--out', default=None, help='timer: .npy file of the tick times')
    parser.add_argument('--timeout', type=float, default=60.0, help='echo: longest run (s)')
    args = parser.parse_args(argv)
    stop = common.StopRequest()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        if args.kind == 'timer':
            node = BareTimer(args.rate, int(args.rate * args.duration) + 1)
            deadline = time.monotonic() + args.duration + 30.0
            _spin(node, stop, lambda: node.count >= node.times.size
                  or time.monotonic() > deadline)
            np.save(args.out, node.times[:node.count])
        else:
            node = BareEcho()
            deadline = time.monotonic() + args.timeout
            _spin(node, stop, lambda: time.monotonic() > deadline)
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
