"""
Watch a control loop and print what it does as JSON lines (a helper of test_faults.py).

The across-hosts test runs it inside a network namespace, where the test process cannot
subscribe itself. Every 0.05 s it prints one line::

    {"t": <monotonic s>, "ticks": <internals received>, "max_abs_e": <over the last 200>,
     "window_from": <stamp (epoch s) of the oldest of those 200>,
     "controller": {"level": .., "message": .., "state_timeouts": .., "trip_t": ..},
     "simulator": {"level": .., "message": .., "effort_timeouts": ..}}

``trip_t`` is when a controller status last reported one more state timeout (the controller
reports a trip at once). SIGINT or SIGTERM stops it (status 0).
"""

import json
import math
import signal
import sys
import time
from typing import Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState

PRINT_PERIOD_S = 0.05
WINDOW = 200


class LoopWatch(Node):
    """Keep the last errors e and the controller's and simulator's newest statuses."""

    def __init__(self) -> None:
        super().__init__('loop_watch')
        self.ticks = 0
        self.errors: List[float] = []
        self.stamps: List[float] = []
        self.statuses: Dict[str, dict] = {'controller': {}, 'simulator': {}}
        self.trip_t: Optional[float] = None
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(JointState, 'controller/internals', self._on_internals, qos)
        self.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, qos)

    def _on_internals(self, msg: JointState) -> None:
        self.ticks += 1
        self.errors.append(abs(msg.position[list(msg.name).index('e')]))
        self.stamps.append(msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec)
        del self.errors[:-WINDOW], self.stamps[:-WINDOW]

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            report = {'level': int.from_bytes(status.level, 'little'),
                      'message': status.message}
            if status.name.startswith('controller'):
                report['state_timeouts'] = int(values['state_timeouts'])
                if report['state_timeouts'] > self.statuses['controller'].get(
                        'state_timeouts', 0):
                    self.trip_t = time.monotonic()
                report['trip_t'] = self.trip_t
                self.statuses['controller'] = report
            elif 'simulation' in status.name:
                report['effort_timeouts'] = int(values['effort_timeouts'])
                self.statuses['simulator'] = report

    def line(self) -> str:
        """Return the report of now."""
        return json.dumps({'t': time.monotonic(), 'ticks': self.ticks,
                           'max_abs_e': max(self.errors) if self.errors else math.inf,
                           'window_from': self.stamps[0] if self.stamps else -math.inf,
                           **self.statuses})


def main() -> int:
    """Print a report every PRINT_PERIOD_S until SIGINT or SIGTERM."""
    stop = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.append(True))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    watch = LoopWatch()
    executor = SingleThreadedExecutor()
    executor.add_node(watch)
    next_print = time.monotonic()
    try:
        while not stop:
            executor.spin_once(timeout_sec=0.01)
            if time.monotonic() >= next_print:
                print(watch.line(), flush=True)
                next_print += PRINT_PERIOD_S
    finally:
        watch.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
