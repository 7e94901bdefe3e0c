"""
The ``recorder`` node: the control loop's topics and configuration into one MCAP file.

::

    ros2 run adaptive_rbf_control recorder --ros-args -p output:=run.mcap

The file is rosbag2's MCAP layout (:mod:`adaptive_rbf_control.recording`). It holds the topics
of ``topics`` as the bytes received (each subscribed once it has a publisher, with a QoS that
matches every offer), ``/parameter_events``, and a ``parameters`` record of every node of the
run, read with its ``list_parameters`` / ``get_parameters`` services. SIGINT and SIGTERM finish
the file and exit 0; after a SIGKILL all but the open chunk is readable. The design:
``docs/DESIGN.md``, "Recording and replay".
"""

from datetime import datetime
from functools import partial
import signal
import sys
import time
from typing import Dict, List, Optional, Tuple

from adaptive_rbf_control import parameters, realtime, ros_common
from adaptive_rbf_control.config import check_parameter_files, ConfigError
from adaptive_rbf_control.recording.definitions import message_class
from adaptive_rbf_control.recording.metadata import (
    parameter_value, PARAMETERS_METADATA_NAME, parameters_record)
from adaptive_rbf_control.recording.qos import adapted_request, QosProfile, to_rclpy
from adaptive_rbf_control.recording.writer import RecordingError, RecordingWriter
from rcl_interfaces.srv import GetParameters, ListParameters
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node

DEFAULT_TOPICS = parameters.defaults(parameters.RECORDER)['topics']
GRAPH_PERIOD_S = 0.1
# After a stop signal, keep taking what DDS delivers until it has been quiet this long ...
DRAIN_QUIET_S = 0.1
# ... or for at most this long (a publisher that goes on publishing).
DRAIN_MAX_S = 3.0


class _ParameterSnapshot:
    """Reading one node's parameters: list, then get, then one metadata record."""

    def __init__(self, recorder: 'Recorder', node_name: str, first_seen: float) -> None:
        self.node_name = node_name
        self.first_seen = first_seen
        self.done = False
        self.pending = False
        self._recorder = recorder
        self._list = recorder.create_client(ListParameters, node_name + '/list_parameters')
        self._get = recorder.create_client(GetParameters, node_name + '/get_parameters')
        self._names: List[str] = []

    def step(self) -> None:
        """Send the next request when the services are there and nothing is in flight."""
        if self.done or self.pending or self._list is None:
            return
        if not (self._list.service_is_ready() and self._get.service_is_ready()):
            return
        self.pending = True
        request = ListParameters.Request()
        request.depth = ListParameters.Request.DEPTH_RECURSIVE
        self._list.call_async(request).add_done_callback(self._on_list)

    def _on_list(self, future) -> None:
        response = future.result()
        if response is None:
            self.pending = False
            return
        self._names = list(response.result.names)
        request = GetParameters.Request()
        request.names = self._names
        self._get.call_async(request).add_done_callback(self._on_get)

    def _on_get(self, future) -> None:
        response = future.result()
        self.pending = False
        if response is None:
            return
        values = {name: parameter_value(value)
                  for name, value in zip(self._names, response.values)}
        self._recorder.write_parameters(self.node_name, values)
        self.done = True

    def release(self) -> None:
        """Destroy the service clients (outside their own callbacks)."""
        self.done = True
        if self._list is not None:
            self._recorder.destroy_client(self._list)
            self._recorder.destroy_client(self._get)
            self._list = self._get = None


class Recorder(Node):
    """
    Record topics and parameters of a run to an MCAP file (see the module notes).

    Raises
    ------
    RecordingError
        At construction, when the output cannot be created.
    ConfigError
        At construction, for a parameter of the wrong type, out of range or unknown, as
        ``<file>: <key>: <reason>``.

    """

    def __init__(self, **kwargs) -> None:
        super().__init__('recorder', **kwargs)
        # Declared from the table, as the other nodes are: a wrong type, a value out of range
        # or an unknown key in a parameters file stops the recorder with one line.
        values, _ = ros_common.declare_table(self, parameters.RECORDER)
        self.realtime_options = realtime.Options.of(values)
        output = values['output'] or datetime.now().strftime('recording_%Y%m%d-%H%M%S.mcap')
        self._wanted = [self.resolve_topic_name(name) for name in values['topics']]
        self._discovery_timeout = values['discovery_timeout_s']
        self._qos_depth = values['qos_depth']
        self._record_parameters = values['record_parameters']
        self.failure: Optional[RecordingError] = None
        self.stop_requested = False
        self.last_message = 0.0
        self._writer = RecordingWriter(
            output, chunk_size=values['chunk_size'], chunk_duration_s=values['chunk_duration_s'],
            compression=values['compression'], fsync=values['fsync'],
            overwrite=values['overwrite'])
        self._recorded: Dict[str, object] = {}
        self._snapshots: Dict[str, _ParameterSnapshot] = {}
        self._started = time.monotonic()
        self._missing_reported = False
        self.get_logger().info('recording %s to %s (chunks of %d bytes or %.2f s, %s)' % (
            ', '.join(self._wanted), self._writer.path, self._writer.chunk_size,
            self._writer.chunk_duration_s, self._writer.compression))
        if self._record_parameters:
            own = {name: parameter.value
                   for name, parameter in self.get_parameters_by_prefix('').items()}
            self.write_parameters(self.get_fully_qualified_name(), own)
        self._graph_timer = self.create_timer(GRAPH_PERIOD_S, self._poll_graph)

    @property
    def output(self) -> str:
        """Return the file being written."""
        return str(self._writer.path)

    @property
    def subscribed_topics(self) -> Tuple[str, ...]:
        """Return the topics subscribed so far."""
        return tuple(self._recorded)

    def _fail(self, error: RecordingError) -> None:
        if self.failure is None:
            self.failure = error
            self.get_logger().error(str(error))
        self.stop_requested = True

    def _on_message(self, topic: str, data: bytes) -> None:
        if self.failure is not None:
            return
        self.last_message = time.monotonic()
        try:
            self._writer.write(topic, data, self.get_clock().now().nanoseconds)
        except RecordingError as error:
            self._fail(error)

    def write_parameters(self, node_name: str, values: Dict[str, object]) -> None:
        """Write one node's parameters as a ``parameters`` metadata record."""
        try:
            self._writer.add_metadata(PARAMETERS_METADATA_NAME, parameters_record(
                node_name, values, self.get_clock().now().nanoseconds))
        except RecordingError as error:
            self._fail(error)

    def _poll_graph(self) -> None:
        if self.failure is not None:
            return
        try:
            self._writer.poll()
        except RecordingError as error:
            self._fail(error)
            return
        types = dict(self.get_topic_names_and_types())
        for topic in self._wanted:
            if topic not in self._recorded and topic in types:
                self._subscribe(topic, types[topic])
        if self._record_parameters:
            self._poll_nodes()
        waited = time.monotonic() - self._started
        if not self._missing_reported and waited > self._discovery_timeout:
            self._missing_reported = True
            missing = [t for t in self._wanted if t not in self._recorded]
            if missing:
                self.get_logger().warning(
                    'no publisher after %.1f s for %s; recording them once one appears' % (
                        self._discovery_timeout, ', '.join(missing)))

    def _subscribe(self, topic: str, type_names: List[str]) -> None:
        infos = self.get_publishers_info_by_topic(topic)
        offers = [QosProfile.from_rclpy(info.qos_profile) for info in infos]
        if not offers:
            return
        if len(type_names) > 1:
            self.get_logger().warning('topic %s has several types %s; recording %s' % (
                topic, type_names, type_names[0]))
        type_name = type_names[0]
        type_hash = next((str(i.topic_type_hash) for i in infos
                          if str(i.topic_type_hash).startswith('RIHS')), '')
        try:
            message_type = message_class(type_name)
            self._writer.add_topic(topic, type_name, offers, type_hash=type_hash)
        except RecordingError as error:
            self._fail(error)
            return
        except (ImportError, AttributeError, LookupError, ValueError) as error:
            self.get_logger().error('cannot record %s (%s): %s' % (topic, type_name, error))
            self._recorded[topic] = None
            return
        self._recorded[topic] = self.create_subscription(
            message_type, topic, partial(self._on_message, topic),
            to_rclpy(adapted_request(offers, self._qos_depth)), raw=True)
        self.get_logger().info('recording %s [%s]' % (topic, type_name))

    def _poll_nodes(self) -> None:
        now = time.monotonic()
        me = self.get_fully_qualified_name()
        for name, namespace in self.get_node_names_and_namespaces():
            if name.startswith('_'):
                continue
            full = (namespace.rstrip('/') + '/' + name)
            if full == me or full in self._snapshots:
                continue
            self._snapshots[full] = _ParameterSnapshot(self, full, now)
        for snapshot in self._snapshots.values():
            if snapshot.done:
                snapshot.release()
                continue
            snapshot.step()
            if not snapshot.pending and now - snapshot.first_seen > self._discovery_timeout:
                self.get_logger().warning('no parameter services on %s after %.1f s; its '
                                          'parameters are not recorded' % (
                                              snapshot.node_name, self._discovery_timeout))
                snapshot.release()

    def finish(self) -> None:
        """Close the file: last chunk, rosbag2 metadata, summary. Safe to call twice."""
        if self._writer.closed:
            return
        try:
            self._writer.close()
        except RecordingError as error:
            self._fail(error)
            return
        counts = {t: i.message_count for t, i in self._writer.topics.items()}
        self.get_logger().info('wrote %d messages to %s: %s' % (
            sum(counts.values()), self._writer.path,
            ', '.join('%s %d' % item for item in counts.items()) or 'no topics'))


def drain(executor: EventsExecutor, recorder: Recorder, clock=time.monotonic) -> None:
    """
    Take what DDS delivers after a stop request until it is quiet, so no backlog is lost.

    A recorder starved of CPU lags its topics by up to seconds; the messages published before
    the stop are in its subscriptions' queues. It spins until no message came for
    ``DRAIN_QUIET_S``, at most ``DRAIN_MAX_S`` (``clock``: the one ``last_message`` is on).
    """
    started = clock()
    recorder.last_message = max(recorder.last_message, started)
    while recorder.failure is None:
        now = clock()
        if now - recorder.last_message >= DRAIN_QUIET_S or now - started >= DRAIN_MAX_S:
            return
        executor.spin_once(timeout_sec=DRAIN_QUIET_S)


def main(args=None) -> int:
    """Run the recorder until SIGINT or SIGTERM; return the exit status."""
    try:
        check_parameter_files(sys.argv if args is None else args)
    except ConfigError as error:
        print('recorder: %s' % error, file=sys.stderr)
        return 1
    rclpy.init(args=args)
    recorder = None
    status = 0
    try:
        try:
            recorder = Recorder()
        except (RecordingError, ValueError) as error:
            print('recorder: %s' % error, file=sys.stderr)
            return 1
        # A signal only asks the loop to stop, so it never lands in the middle of a write.
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, lambda *_: setattr(recorder, 'stop_requested', True))
        executor = EventsExecutor()
        executor.add_node(recorder)
        while rclpy.ok() and not recorder.stop_requested:
            executor.spin_once(timeout_sec=0.1)
        drain(executor, recorder)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if recorder is not None:
            recorder.finish()
            status = 1 if recorder.failure is not None else 0
            recorder.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
