"""
Play a recording back: its serialized messages republished with their recorded timing.

::

    status = play(Path('run.mcap'), rate=2.0, topics=['/state'], clock_hz=40.0)

The only part of the package that needs rclpy (imported inside :func:`play`).
"""

import math
from pathlib import Path
import sys
import time
from typing import Optional, Sequence

from adaptive_rbf_control.recording.definitions import message_class
from adaptive_rbf_control.recording.metadata import QOS_METADATA_KEY
from adaptive_rbf_control.recording.qos import (
    playback_profile, qos_profiles_from_yaml, to_rclpy)
from adaptive_rbf_control.recording.reader import RecordingReader
from adaptive_rbf_control.timebase import NS_PER_S, seconds

ACK_TIMEOUT_S = 2.0


def play(path: Path, rate: float = 1.0, topics: Optional[Sequence[str]] = None,
         clock_hz: Optional[float] = None, wait_for_subscribers: bool = False,
         wait_timeout_s: float = 10.0, ros_args: Sequence[str] = ()) -> int:
    """
    Republish a recording's serialized messages with their recorded timing.

    Messages go out in file order (the order they were received), each at its recorded log
    time relative to the first, divided by ``rate``. The bytes are the recorded ones
    (``Publisher.publish`` takes serialized bytes). With ``clock_hz``, ``/clock`` is published
    at that rate with the recording's time, and a recorded ``/clock`` is not played.

    Returns
    -------
    int
        The exit status (0, or 1 when nothing could be played).

    """
    import rclpy
    from rclpy.duration import Duration
    from rclpy.node import Node
    if not (rate > 0 and math.isfinite(rate)):
        raise ValueError('rate must be a finite number > 0 (got %r)' % rate)
    reader = RecordingReader(path)
    reader.scan()
    types = reader.topic_types()
    if topics is not None:
        topics = [t if t.startswith('/') else '/' + t for t in topics]
    selected = [t for t in types if topics is None or t in topics]
    if clock_hz:
        selected = [t for t in selected if t != '/clock']
    missing = sorted(set(topics or ()) - set(types))
    if missing:
        print('replay: not in %s: %s' % (path, ', '.join(missing)), file=sys.stderr)
    if not selected:
        print('replay: nothing to play', file=sys.stderr)
        return 1
    rclpy.init(args=['--ros-args', *ros_args] if ros_args else None)
    node = Node('replay_player')
    try:
        publishers = {}
        qos_of = {c.topic: c.metadata.get(QOS_METADATA_KEY, '')
                  for c in reader.channels.values()}
        for topic in selected:
            qos = playback_profile(qos_profiles_from_yaml(qos_of.get(topic, '')))
            publishers[topic] = node.create_publisher(message_class(types[topic]), topic,
                                                      to_rclpy(qos))
        clock = None
        if clock_hz:
            from rosgraph_msgs.msg import Clock
            clock = (node.create_publisher(Clock, '/clock', 10), Clock())
        if wait_for_subscribers:
            deadline = time.monotonic() + wait_timeout_s
            while time.monotonic() < deadline and not all(
                    p.get_subscription_count() > 0 for p in publishers.values()):
                time.sleep(0.02)
        _play_loop(reader, publishers, rate, clock, clock_hz)
        # Reliable subscribers get the last messages before the publishers go away (Fast DDS
        # acknowledges on its heartbeat, so this can take a while; it is bounded).
        deadline = time.monotonic() + ACK_TIMEOUT_S
        for publisher in publishers.values():
            publisher.wait_for_all_acked(Duration(nanoseconds=int(
                max(0.0, deadline - time.monotonic()) * NS_PER_S)))
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _play_loop(reader, publishers, rate: float, clock, clock_hz) -> None:
    start = time.monotonic()
    first = None
    next_clock = start
    for message in reader.messages(list(publishers)):
        if first is None:
            first = message.log_time_ns
        due = start + seconds(message.log_time_ns - first) / rate
        while True:
            now = time.monotonic()
            if clock is not None and now >= next_clock:
                stamp = first + int((now - start) * rate * NS_PER_S)
                clock[1].clock.sec, clock[1].clock.nanosec = divmod(stamp, NS_PER_S)
                clock[0].publish(clock[1])
                next_clock += 1.0 / clock_hz
            wake = min(due, next_clock) if clock is not None else due
            if now >= due:
                break
            time.sleep(max(0.0, min(wake - now, 0.05)))
        publishers[message.topic].publish(message.data)
