"""
MCAP recordings of the loop in rosbag2's ``ros2`` profile, written and read without rclpy.

A recording opens in ``ros2 bag info`` / ``ros2 bag play`` and Foxglove as one of rosbag2's.
The modules, as mcap's own package splits writer, reader and records:

- :mod:`.writer`: :class:`~.writer.RecordingWriter`, the file being recorded;
- :mod:`.reader`: :class:`~.reader.RecordingReader` and :func:`~.reader.summarise`;
- :mod:`.durable`: the unbuffered, background-fsynced file and the whole-record prefix of a
  file cut short (what a killed recorder leaves readable);
- :mod:`.qos`: offered QoS profiles (``offered_qos_profiles`` YAML) and the request that
  matches them;
- :mod:`.definitions`: message definition texts (schemas) and type hashes;
- :mod:`.metadata`: the profile's names, the ``rosbag2`` and ``parameters`` records.

Import what you use from its module::

    from adaptive_rbf_control.recording.writer import RecordingWriter
    from adaptive_rbf_control.recording.reader import RecordingReader
"""
