"""
Write a recording: one MCAP file in rosbag2's ``ros2`` profile, durable chunk by chunk.

::

    with RecordingWriter('run.mcap') as writer:
        writer.add_topic('/state', 'sensor_msgs/msg/JointState', offered_qos=[QosProfile()])
        writer.write('/state', cdr_bytes, log_time_ns=time.time_ns())
        writer.poll()    # now and then: closes a chunk open longer than chunk_duration_s

Messages are stored as the CDR bytes given; a chunk goes to the kernel when it reaches
``chunk_size`` bytes or ``chunk_duration_s`` of age, so a killed writer loses only the open
chunk (:mod:`adaptive_rbf_control.recording.durable`).
"""

from dataclasses import dataclass
import errno
import os
from pathlib import Path
import stat
import time
from typing import Callable, Dict, Mapping, Optional, Sequence, Tuple, Union

from adaptive_rbf_control.recording.definitions import MessageDefinitions, normalise_type_name
from adaptive_rbf_control.recording.durable import DurableFile
from adaptive_rbf_control.recording.metadata import (
    LIBRARY, MESSAGE_ENCODING, QOS_METADATA_KEY, ROS2_PROFILE, rosbag2_metadata,
    ROSBAG2_METADATA_KEY, ROSBAG2_METADATA_NAME, SCHEMA_ENCODING, TYPE_HASH_METADATA_KEY)
from adaptive_rbf_control.recording.qos import dump_yaml, qos_profiles_to_yaml, QosProfile
from mcap.writer import CompressionType, IndexType, Writer

DEFAULT_CHUNK_SIZE = 256 * 1024
DEFAULT_CHUNK_DURATION_S = 0.5
MIN_CHUNK_SIZE = 1024

# A Message record is opcode (1) + length (8) + channel (2) + sequence (4) + two times (16).
_MESSAGE_RECORD_OVERHEAD = 31


class RecordingError(OSError):
    """A recording that cannot be created or written; the message names the file and why."""

    def __str__(self) -> str:
        return self.strerror or super().__str__()


def available_compressions() -> Tuple[str, ...]:
    """Return the chunk compressions usable here, best first, always ending with ``'none'``."""
    found = []
    try:
        import zstandard  # noqa: F401
        found.append('zstd')
    except ImportError:
        pass
    try:
        import lz4.frame  # noqa: F401
        found.append('lz4')
    except ImportError:
        pass
    return tuple(found) + ('none',)


def resolve_compression(name: str) -> str:
    """
    Turn ``'auto'`` into the best available compression and check any other name.

    Raises
    ------
    ValueError
        If the compression is unknown or its module is not installed.

    """
    available = available_compressions()
    if name == 'auto':
        return available[0]
    if name not in available:
        raise ValueError('compression must be one of auto, %s (got %r)' % (
            ', '.join(available), name))
    return name


@dataclass
class TopicInfo:
    """A topic registered in a recording."""

    name: str
    type_name: str
    offered_qos: Tuple[QosProfile, ...] = ()
    type_hash: str = ''
    channel_id: int = 0
    message_count: int = 0


class RecordingWriter:
    """
    Write an MCAP file in the rosbag2 ``ros2`` profile (see the module notes).

    Use as a context manager, or call :meth:`close`. Not thread-safe: call it from one
    thread (the recorder node's executor).

    Parameters
    ----------
    path : str or Path
        The file to create. Missing parent directories are created.
    chunk_size : int
        Close a chunk when its records reach this many bytes (>= 1024).
    chunk_duration_s : float
        Close a chunk that has been open this long (s, > 0), checked on each message and on
        :meth:`poll`.
    compression : str
        ``auto`` (zstd, else lz4, else none), ``zstd``, ``lz4`` or ``none``.
    fsync : bool
        fsync (in a background thread) after every finished chunk and metadata record;
        otherwise only on close.
    overwrite : bool
        Replace an existing file; by default an existing file is an error.
    definitions : MessageDefinitions, optional
        Where schema texts come from.
    ros_distro : str, optional
        Written in the rosbag2 metadata; ``$ROS_DISTRO`` or ``jazzy`` by default.
    clock : callable
        Monotonic clock (s) that times chunk durations.

    Raises
    ------
    RecordingError
        If the file cannot be created or its header cannot be written; the message names
        the path and the reason.
    ValueError
        On a bad chunk size, duration or compression.

    """

    def __init__(self, path: Union[str, Path], *, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 chunk_duration_s: float = DEFAULT_CHUNK_DURATION_S, compression: str = 'auto',
                 fsync: bool = True, overwrite: bool = False,
                 definitions: Optional[MessageDefinitions] = None,
                 ros_distro: Optional[str] = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) \
                or chunk_size < MIN_CHUNK_SIZE:
            raise ValueError('chunk_size must be an integer >= %d bytes (got %r)' % (
                MIN_CHUNK_SIZE, chunk_size))
        if not (isinstance(chunk_duration_s, (int, float)) and chunk_duration_s > 0
                and chunk_duration_s < float('inf')):
            raise ValueError('chunk_duration_s must be a finite number > 0 (got %r)'
                             % (chunk_duration_s,))
        self.path = Path(path)
        self.chunk_size = chunk_size
        self.chunk_duration_s = float(chunk_duration_s)
        self.compression = resolve_compression(compression)
        self.fsync = bool(fsync)
        self._definitions = definitions or MessageDefinitions()
        self._ros_distro = ros_distro or os.environ.get('ROS_DISTRO') or 'jazzy'
        self._clock = clock
        self._topics: Dict[str, TopicInfo] = {}
        self._schema_ids: Dict[str, int] = {}
        self._chunk_bytes = 0
        self._chunk_opened_at: Optional[float] = None
        self._first_log_time: Optional[int] = None
        self._last_log_time: Optional[int] = None
        self._message_count = 0
        self._closed = False
        self._file = self._open(overwrite)
        compression_type = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                            'none': CompressionType.NONE}[self.compression]
        # Chunks are closed here (by size and age), never by the mcap writer itself.
        self._mcap = Writer(self._file, chunk_size=2 ** 62, compression=compression_type,
                            index_types=IndexType.ALL, repeat_channels=True,
                            repeat_schemas=True, use_chunking=True, use_statistics=True,
                            use_summary_offsets=True, enable_crcs=True)
        try:
            self._guard(lambda: (self._mcap.start(profile=ROS2_PROFILE, library=LIBRARY),
                                 self._file.flush()), 'write the header of')
        except RecordingError:
            self._closed = True
            self._file.close()
            raise

    def _open(self, overwrite: bool) -> DurableFile:
        try:
            if self.path.is_dir():
                raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR))
            if not overwrite and self.path.exists() and stat.S_ISREG(self.path.stat().st_mode):
                raise FileExistsError(errno.EEXIST, 'the file exists (set overwrite to '
                                      'replace it, or choose another output)')
            self.path.parent.mkdir(parents=True, exist_ok=True)
            return DurableFile(self.path, exclusive=not self.path.exists(), fsync=self.fsync)
        except OSError as error:
            raise self._error(error, 'create') from None

    def _error(self, error: OSError, what: str) -> RecordingError:
        failure = RecordingError(error.errno, 'cannot %s the recording %s: %s' % (
            what, self.path, error.strerror or error))
        failure.filename = str(self.path)
        return failure

    def _guard(self, action: Callable[[], object], what: str):
        try:
            return action()
        except OSError as error:
            raise self._error(error, what) from None

    def __enter__(self) -> 'RecordingWriter':
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    @property
    def topics(self) -> Mapping[str, TopicInfo]:
        """Return the registered topics by name."""
        return dict(self._topics)

    @property
    def message_count(self) -> int:
        """Return the number of messages written so far."""
        return self._message_count

    @property
    def closed(self) -> bool:
        """Return whether :meth:`close` has run."""
        return self._closed

    def add_topic(self, name: str, type_name: str, offered_qos: Sequence[QosProfile] = (),
                  type_hash: str = '') -> TopicInfo:
        """
        Register a topic (its schema once per type, and a channel).

        Parameters
        ----------
        name : str
            Fully qualified topic name (``/state``).
        type_name : str
            ``pkg/msg/Type``.
        offered_qos : sequence of QosProfile
            The QoS of the topic's publishers when recording started.
        type_hash : str
            ``RIHS01_...``; read from the installed type description when empty.

        Raises
        ------
        DefinitionNotFound
            If the ``.msg`` files of the type or a dependency are not installed.
        ValueError
            If the topic is already registered with another type.

        """
        self._check_open()
        type_name = normalise_type_name(type_name)
        if name in self._topics:
            known = self._topics[name]
            if known.type_name != type_name:
                raise ValueError('topic %s is recorded as %s; cannot add it again as %s' % (
                    name, known.type_name, type_name))
            return known
        schema_id = self._schema_ids.get(type_name)
        if schema_id is None:
            text = self._definitions.full_text(type_name)
            schema_id = self._mcap.register_schema(name=type_name, encoding=SCHEMA_ENCODING,
                                                   data=text.encode())
            self._schema_ids[type_name] = schema_id
        type_hash = type_hash or self._definitions.type_hash(type_name)
        offered = tuple(offered_qos)
        metadata = {QOS_METADATA_KEY: qos_profiles_to_yaml(offered),
                    TYPE_HASH_METADATA_KEY: type_hash}
        channel_id = self._mcap.register_channel(topic=name, message_encoding=MESSAGE_ENCODING,
                                                 schema_id=schema_id, metadata=metadata)
        info = TopicInfo(name=name, type_name=type_name, offered_qos=offered, type_hash=type_hash,
                         channel_id=channel_id)
        self._topics[name] = info
        return info

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: Optional[int] = None, sequence: int = 0) -> None:
        """
        Append one serialized message.

        Parameters
        ----------
        topic : str
            A registered topic.
        data : bytes
            The CDR bytes as received.
        log_time_ns : int
            Receive time (ns since the epoch), rosbag2's ``recv_timestamp``.
        publish_time_ns : int, optional
            Send time; the receive time when not known.
        sequence : int
            Publisher's sequence number, when known (0 otherwise).

        Raises
        ------
        RecordingError
            When the file cannot be written (disk full, I/O error).

        """
        self._check_open()
        info = self._topics.get(topic)
        if info is None:
            raise KeyError('topic %s is not registered; call add_topic first' % topic)
        if self._chunk_opened_at is None:
            self._chunk_opened_at = self._clock()
        self._mcap.add_message(channel_id=info.channel_id, log_time=log_time_ns, data=data,
                               publish_time=log_time_ns if publish_time_ns is None
                               else publish_time_ns, sequence=sequence & 0xFFFFFFFF)
        info.message_count += 1
        self._message_count += 1
        if self._first_log_time is None:
            self._first_log_time = log_time_ns
        self._first_log_time = min(self._first_log_time, log_time_ns)
        self._last_log_time = max(self._last_log_time or log_time_ns, log_time_ns)
        self._chunk_bytes += len(data) + _MESSAGE_RECORD_OVERHEAD
        if self._chunk_bytes >= self.chunk_size:
            self.flush()
        else:
            self.poll()

    def poll(self) -> bool:
        """Close the open chunk if it is older than ``chunk_duration_s``; return whether."""
        if self._chunk_opened_at is not None and \
                self._clock() - self._chunk_opened_at >= self.chunk_duration_s:
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Close the open chunk (if it has messages), write it out and fsync per the policy."""
        self._check_open()
        self._guard(self._mcap.flush, 'write to')
        self._chunk_bytes = 0
        self._chunk_opened_at = None

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write a metadata record at once (outside chunks) and fsync per the policy."""
        self._check_open()
        values = {str(key): str(value) for key, value in data.items()}
        self._guard(lambda: (self._mcap.add_metadata(name, values), self._file.flush()),
                    'write to')

    def rosbag2_metadata(self) -> dict:
        """Return the bag metadata rosbag2 would write for what has been recorded so far."""
        return rosbag2_metadata(
            self.path.name, [(info.name, info.type_name, info.offered_qos, info.type_hash,
                              info.message_count) for info in self._topics.values()],
            self._first_log_time, self._last_log_time, self._ros_distro)

    def close(self) -> None:
        """
        Write the last chunk, the ``rosbag2`` metadata record and the summary; close.

        Safe to call more than once.
        """
        if self._closed:
            return
        try:
            self.flush()
            self._guard(lambda: self._mcap.add_metadata(ROSBAG2_METADATA_NAME, {
                ROSBAG2_METADATA_KEY: dump_yaml(self.rosbag2_metadata())}), 'write to')
            self._guard(self._mcap.finish, 'finish')
            self._guard(self._file.sync, 'sync')
        finally:
            self._closed = True
            self._file.close()

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError('the recording %s is closed' % self.path)
