"""
MCAP recordings in the rosbag2 ``ros2`` profile, written and read without rclpy.

A recording is one MCAP file laid out as rosbag2's MCAP storage plugin (Jazzy) lays it out, so
``ros2 bag info`` / ``ros2 bag play`` and Foxglove read it as one of theirs:

- header profile ``ros2``;
- one schema per message type, named ``pkg/msg/Type``, encoding ``ros2msg``, whose data is the
  type's ``.msg`` text followed by the text of every type it depends on, each introduced by a
  line of 80 ``=`` and a line ``MSG: pkg/Type`` (the "full text" of rosbag2's
  LocalMessageDefinitionSource), read from ``<prefix>/share/<pkg>/msg/<Type>.msg``;
- one channel per topic, message encoding ``cdr``, with the metadata ``offered_qos_profiles``
  (the publishers' QoS as the YAML list rosbag2 writes, metadata version 9) and
  ``topic_type_hash`` (``RIHS01_...``);
- messages stored as the serialized CDR bytes received, never decoded and re-encoded;
- a metadata record ``rosbag2`` with key ``serialized_metadata`` (the bag's metadata YAML),
  written on close; metadata records of our own (``parameters``, see the recorder node);
- the summary: schemas, channels, statistics, chunk indexes, metadata indexes, summary offsets.

Durability
----------
Messages are grouped in chunks (compressed with zstd when the ``zstandard`` module is there,
else lz4, else stored). A chunk is closed when its messages reach ``chunk_size`` bytes or when
it has been open for ``chunk_duration_s`` (checked on every message and on :meth:`poll`). A
closed chunk goes to the kernel at once with ``write(2)`` (no user-space buffering), as does
every metadata record. So when the writing process dies without closing (SIGKILL, a crash),
only the open chunk is lost: at most ``chunk_size`` bytes of message data plus the one message
that crossed the limit, and at most the messages of the last ``chunk_duration_s`` (plus the
:meth:`poll` period of the caller). What was written before the death is read back with
:class:`RecordingReader`, which stops at the first incomplete record.

fsync policy: with ``fsync=True`` (the default) every finished chunk and metadata record is
also fsync-ed, by a background thread right after it is written, so the writer (the
recorder's executor) never waits for the disk (an fsync takes 5-10 ms here, ten ticks at
1 kHz); :meth:`RecordingWriter.close` fsyncs synchronously. This guards against an operating
system crash or power loss, with at most the chunk being synced lost besides the open one.
With ``fsync=False`` the file is fsync-ed only on close; the kernel's page cache still
survives the death of the process.

"""

from dataclasses import dataclass, field
import errno
from io import BytesIO
import json
import os
from pathlib import Path
import re
import stat
import struct
import sys
import threading
import time
from typing import (Callable, Dict, Iterator, List, Mapping, NamedTuple, Optional, Sequence,
                    Tuple, Union)

from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError, UnsupportedCompressionError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (Channel, Chunk, Footer, Header, Message, Metadata, Schema,
                          Statistics)
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer
import yaml

ROS2_PROFILE = 'ros2'
PARAMETERS_METADATA_NAME = 'parameters'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
ROSBAG2_METADATA_NAME = 'rosbag2'
ROSBAG2_METADATA_KEY = 'serialized_metadata'
ROSBAG2_METADATA_VERSION = 9
STORAGE_IDENTIFIER = 'mcap'
QOS_METADATA_KEY = 'offered_qos_profiles'
TYPE_HASH_METADATA_KEY = 'topic_type_hash'
DEFINITION_SEPARATOR = '=' * 80
LIBRARY = 'adaptive_rbf_control.recording'

DEFAULT_CHUNK_SIZE = 256 * 1024
DEFAULT_CHUNK_DURATION_S = 0.5
MIN_CHUNK_SIZE = 1024

# rmw's RMW_DURATION_INFINITE, the value rosbag2 writes for an unset deadline/lifespan/lease.
INFINITE_NS = 2 ** 63 - 1

# A Message record is opcode (1) + length (8) + channel (2) + sequence (4) + two times (16).
_MESSAGE_RECORD_OVERHEAD = 31

HISTORY_POLICIES = ('system_default', 'keep_last', 'keep_all', 'unknown')
RELIABILITY_POLICIES = ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available')
DURABILITY_POLICIES = ('system_default', 'transient_local', 'volatile', 'unknown',
                       'best_available')
LIVELINESS_POLICIES = ('system_default', 'automatic', 'manual_by_topic', 'unknown',
                       'best_available')

_PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring'))
# The field type at the start of a .msg line: "pkg/Type[] name", "Type[<=3] name", "string<=8 s".
_FIELD_TYPE = re.compile(r'^\s*([A-Za-z0-9_/]+)(?:<=\d+)?(?:\[[^\]]*\])?\s+')
_TYPE_NAME = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(?:(msg|srv|action)/)?([A-Za-z][A-Za-z0-9_]*)$')


class RecordingError(OSError):
    """A recording that cannot be created or written; the message names the file and why."""

    def __str__(self) -> str:
        return self.strerror or super().__str__()


class DefinitionNotFound(LookupError):
    """No ``.msg`` definition could be found for a message type."""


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


@dataclass(frozen=True)
class QosProfile:
    """
    One offered QoS profile, in the words rosbag2 (metadata version 9) writes it.

    Attributes
    ----------
    history, reliability, durability, liveliness : str
        rmw policy names (``keep_last``, ``reliable``, ``volatile``, ``automatic``, ...).
    depth : int
        History depth (0 when the middleware does not report it).
    deadline_ns, lifespan_ns, liveliness_lease_duration_ns : int
        Durations in nanoseconds; :data:`INFINITE_NS` means unset.
    avoid_ros_namespace_conventions : bool
        As in rmw_qos_profile_t.

    """

    history: str = 'keep_last'
    depth: int = 10
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    liveliness: str = 'automatic'
    liveliness_lease_duration_ns: int = INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        for name, allowed in (('history', HISTORY_POLICIES),
                              ('reliability', RELIABILITY_POLICIES),
                              ('durability', DURABILITY_POLICIES),
                              ('liveliness', LIVELINESS_POLICIES)):
            if getattr(self, name) not in allowed:
                raise ValueError('%s must be one of %s (got %r)' % (
                    name, ', '.join(allowed), getattr(self, name)))
        for name in ('depth', 'deadline_ns', 'lifespan_ns', 'liveliness_lease_duration_ns'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError('%s must be an integer >= 0 (got %r)' % (name, value))

    def to_yaml_node(self) -> dict:
        """Return the mapping rosbag2 writes for one profile, keys in its order."""
        return {
            'history': self.history,
            'depth': self.depth,
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': _duration_node(self.deadline_ns),
            'lifespan': _duration_node(self.lifespan_ns),
            'liveliness': self.liveliness,
            'liveliness_lease_duration': _duration_node(self.liveliness_lease_duration_ns),
            'avoid_ros_namespace_conventions': self.avoid_ros_namespace_conventions,
        }

    @classmethod
    def from_yaml_node(cls, node: Mapping) -> 'QosProfile':
        """Build a profile from one element of an ``offered_qos_profiles`` list."""
        def duration(key: str) -> int:
            return int(node[key]['sec']) * 1_000_000_000 + int(node[key]['nsec'])
        return cls(history=str(node['history']), depth=int(node['depth']),
                   reliability=str(node['reliability']), durability=str(node['durability']),
                   deadline_ns=duration('deadline'), lifespan_ns=duration('lifespan'),
                   liveliness=str(node['liveliness']),
                   liveliness_lease_duration_ns=duration('liveliness_lease_duration'),
                   avoid_ros_namespace_conventions=bool(node['avoid_ros_namespace_conventions']))


def _duration_node(nanoseconds: int) -> dict:
    sec, nsec = divmod(nanoseconds, 1_000_000_000)
    return {'sec': sec, 'nsec': nsec}


def _dump_yaml(node) -> str:
    # yaml-cpp's Dump (what rosbag2 uses) writes block style and no final newline.
    return yaml.safe_dump(node, default_flow_style=False, sort_keys=False).rstrip('\n')


def qos_profiles_to_yaml(profiles: Sequence[QosProfile]) -> str:
    """Return the ``offered_qos_profiles`` channel metadata text for ``profiles``."""
    return _dump_yaml([profile.to_yaml_node() for profile in profiles])


def qos_profiles_from_yaml(text: str) -> List[QosProfile]:
    """Parse ``offered_qos_profiles`` channel metadata text (empty text: no profiles)."""
    if not text.strip():
        return []
    return [QosProfile.from_yaml_node(node) for node in yaml.safe_load(text) or []]


def split_type_name(type_name: str) -> Tuple[str, str, str]:
    """
    Split ``pkg/msg/Type`` (or ``pkg/Type``) into (package, interface kind, type).

    Raises
    ------
    ValueError
        If the name is not of that form.

    """
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise ValueError('message type must be "package/msg/Type" or "package/Type" '
                         '(got %r)' % type_name)
    return match.group(1), match.group(2) or 'msg', match.group(3)


def normalise_type_name(type_name: str) -> str:
    """Return ``pkg/msg/Type`` for ``pkg/Type`` or ``pkg/msg/Type``."""
    package, kind, name = split_type_name(type_name)
    return '%s/%s/%s' % (package, kind, name)


def _default_share_directory(package: str) -> Path:
    """
    Find ``share/<package>`` with ament_index_python, or in this interpreter's prefix.

    The fallback covers a venv with the ROS wheels whose prefix is missing from
    ``AMENT_PREFIX_PATH``; the layout searched is the same.
    """
    from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
    try:
        return Path(get_package_share_directory(package))
    except (PackageNotFoundError, ValueError, LookupError, OSError):
        fallback = Path(sys.prefix) / 'share' / package
        if fallback.is_dir():
            return fallback
    raise DefinitionNotFound(
        'package %r is not in the ament index (AMENT_PREFIX_PATH=%r) nor in %s' % (
            package, os.environ.get('AMENT_PREFIX_PATH', ''), Path(sys.prefix) / 'share'))


def msg_dependencies(text: str, package: str) -> List[str]:
    """
    Return the non-primitive field types of a ``.msg`` text, as ``pkg/Type``, sorted.

    Unqualified types are taken to be in ``package``, as rosidl does.
    """
    found = set()
    for line in text.splitlines():
        match = _FIELD_TYPE.match(line)
        if match is None:
            continue
        name = match.group(1)
        if name in _PRIMITIVE_TYPES:
            continue
        found.add(name if '/' in name else '%s/%s' % (package, name))
    return sorted(found)


class MessageDefinitions:
    """
    Full message definition texts and type hashes from installed ``.msg``/``.json`` files.

    Parameters
    ----------
    share_directory : callable, optional
        ``package -> Path`` of its ``share`` directory; ament_index_python by default.

    """

    def __init__(self, share_directory: Optional[Callable[[str], Path]] = None) -> None:
        self._share_directory = share_directory or _default_share_directory
        self._texts: Dict[str, str] = {}
        self._full: Dict[str, str] = {}

    def _interface_path(self, type_name: str, suffix: str) -> Path:
        package, kind, name = split_type_name(type_name)
        return Path(self._share_directory(package)) / kind / (name + suffix)

    def msg_text(self, type_name: str) -> str:
        """Return the text of one ``.msg`` file (cached)."""
        key = normalise_type_name(type_name)
        if key not in self._texts:
            path = self._interface_path(key, '.msg')
            try:
                self._texts[key] = path.read_text()
            except OSError as error:
                raise DefinitionNotFound('no definition of %s: cannot read %s (%s)' % (
                    key, path, error.strerror)) from None
        return self._texts[key]

    def full_text(self, type_name: str) -> str:
        r"""
        Return the schema text of ``type_name``: its ``.msg`` and all its dependencies.

        Dependencies follow depth first, sorted by name within each type, each once, each
        introduced by ``\\n`` + 80 ``=`` + ``\\nMSG: pkg/Type\\n`` (rosbag2's full text).
        """
        key = normalise_type_name(type_name)
        if key in self._full:
            return self._full[key]
        seen = set()

        def expand(name: str, depth: int) -> str:
            if depth > 50:
                raise DefinitionNotFound('definition of %s nests deeper than 50 levels' % key)
            text = self.msg_text(name)
            parts = [text]
            for dependency in msg_dependencies(text, split_type_name(name)[0]):
                if dependency in seen:
                    continue
                seen.add(dependency)
                parts.append('\n%s\nMSG: %s\n' % (DEFINITION_SEPARATOR, dependency))
                parts.append(expand(dependency, depth + 1))
            return ''.join(parts)

        self._full[key] = expand(key, 0)
        return self._full[key]

    def type_hash(self, type_name: str) -> str:
        """Return the ``RIHS01_...`` hash from the type's ``.json`` description, or ``''``."""
        key = normalise_type_name(type_name)
        try:
            description = json.loads(self._interface_path(key, '.json').read_text())
        except (OSError, ValueError, DefinitionNotFound):
            return ''
        for entry in description.get('type_hashes', ()):
            if entry.get('type_name') == key:
                return str(entry.get('hash_string', ''))
        return ''


def _fsync(fd: int) -> None:
    try:
        os.fsync(fd)
    except OSError as error:
        # Character devices and some pipes cannot be synced; there is nothing to sync.
        if error.errno not in (errno.EINVAL, errno.EROFS):
            raise


class _Syncer:
    """
    Fsync a file in a thread of its own, so the writer never waits for the disk.

    :meth:`request` returns at once; the thread syncs once per burst of requests. An error of
    the thread is raised by the next :meth:`check`.
    """

    def __init__(self, fd: int) -> None:
        self._fd = fd
        self._wanted = threading.Event()
        self._stopping = False
        self.error: Optional[OSError] = None
        self._thread = threading.Thread(target=self._run, name='recording-fsync', daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            self._wanted.wait()
            self._wanted.clear()
            if self._stopping:
                return
            try:
                _fsync(self._fd)
            except OSError as error:
                self.error = error
                return

    def request(self) -> None:
        self.check()
        self._wanted.set()

    def check(self) -> None:
        if self.error is not None:
            raise self.error

    def stop(self) -> None:
        self._stopping = True
        self._wanted.set()
        self._thread.join()


class _UnbufferedFile:
    """
    A write-only file that hands every write to the kernel at once (no user-space buffer).

    ``flush`` is what the MCAP writer calls after a finished chunk: it asks the background
    syncer for an fsync when something was written since the last one. ``close`` stops the
    syncer and fsyncs synchronously.
    """

    def __init__(self, path: Path, exclusive: bool, fsync: bool) -> None:
        flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, 'O_CLOEXEC', 0)
        if exclusive:
            flags |= os.O_EXCL
        self._fd = os.open(path, flags, 0o644)
        self._position = 0
        self._dirty = False
        self._syncer = _Syncer(self._fd) if fsync else None

    def write(self, data: bytes) -> int:
        if self._syncer is not None:
            self._syncer.check()
        view = memoryview(data)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
        self._position += len(data)
        self._dirty = self._dirty or bool(data)
        return len(data)

    def tell(self) -> int:
        return self._position

    def flush(self) -> None:
        if self._syncer is not None and self._dirty:
            self._syncer.request()
        self._dirty = False

    def sync(self) -> None:
        """Stop the background syncer and fsync now (on close, whatever the policy)."""
        if self._syncer is not None:
            self._syncer.stop()
            self._syncer.check()
            self._syncer = None
        _fsync(self._fd)

    def close(self) -> None:
        if self._syncer is not None:
            self._syncer.stop()
            self._syncer = None
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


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

    Use as a context manager, or call :meth:`close`::

        with RecordingWriter('run.mcap') as writer:
            writer.add_topic('/state', 'sensor_msgs/msg/JointState', offered_qos=[QosProfile()])
            writer.write('/state', cdr_bytes, log_time_ns=time.time_ns())

    Not thread-safe: call it from one thread (the recorder node's executor).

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

    def _open(self, overwrite: bool) -> _UnbufferedFile:
        try:
            if self.path.is_dir():
                raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR))
            if not overwrite and self.path.exists() and stat.S_ISREG(self.path.stat().st_mode):
                raise FileExistsError(errno.EEXIST, 'the file exists (set overwrite to '
                                      'replace it, or choose another output)')
            self.path.parent.mkdir(parents=True, exist_ok=True)
            return _UnbufferedFile(self.path, exclusive=not self.path.exists(),
                                   fsync=self.fsync)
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
        start = self._first_log_time or 0
        duration = (self._last_log_time or 0) - start
        file_name = self.path.name
        topics = [{
            'topic_metadata': {
                'name': info.name,
                'type': info.type_name,
                'serialization_format': MESSAGE_ENCODING,
                'offered_qos_profiles': [q.to_yaml_node() for q in info.offered_qos],
                'type_description_hash': info.type_hash,
            },
            'message_count': info.message_count,
        } for info in self._topics.values()]
        return {
            'version': ROSBAG2_METADATA_VERSION,
            'storage_identifier': STORAGE_IDENTIFIER,
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self._message_count,
            'topics_with_message_count': topics,
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [file_name],
            'files': [{
                'path': file_name,
                'starting_time': {'nanoseconds_since_epoch': start},
                'duration': {'nanoseconds': duration},
                'message_count': self._message_count,
            }],
            'custom_data': {},
            'ros_distro': self._ros_distro,
        }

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
                ROSBAG2_METADATA_KEY: _dump_yaml(self.rosbag2_metadata())}), 'write to')
            self._guard(self._mcap.finish, 'finish')
            self._guard(self._file.sync, 'sync')
        finally:
            self._closed = True
            self._file.close()

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError('the recording %s is closed' % self.path)


ParameterValue = Union[bool, int, float, str, bytes, List[bool], List[int], List[float],
                       List[str]]


def nest_parameters(values: Mapping[str, ParameterValue]) -> dict:
    """
    Turn dotted names (``rbf.neurons``) into nested groups, as a parameters file has them.

    A name that is both a value and a group (``a`` and ``a.b``) stays flat.
    """
    tree: dict = {}
    for name in sorted(values):
        node = tree
        parts = name.split('.')
        for part in parts[:-1]:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                node = None
                break
            node = child
        if node is None or (parts[-1] in node and isinstance(node[parts[-1]], dict)):
            tree[name] = values[name]
        else:
            node[parts[-1]] = values[name]
    return tree


def flatten_parameters(tree: Mapping, prefix: str = '') -> Dict[str, ParameterValue]:
    """Join nested groups with dots: the inverse of :func:`nest_parameters`."""
    flat: Dict[str, ParameterValue] = {}
    for key, value in tree.items():
        name = prefix + str(key)
        if isinstance(value, Mapping):
            flat.update(flatten_parameters(value, name + '.'))
        else:
            flat[name] = value
    return flat


def parameters_record(node: str, values: Mapping[str, ParameterValue],
                      log_time_ns: int) -> Dict[str, str]:
    """
    Return the data of a ``parameters`` metadata record: one node's parameters at a time.

    Keys: ``node`` (fully qualified name), ``log_time_ns`` (when they were read, on the
    recording's clock) and ``params_file``: the values as a ROS 2 parameters file
    (``/node: {ros__parameters: {...}}``), so ``--params-file`` can start the node again with
    the configuration of the run.
    """
    values = {name: list(value) if isinstance(value, (list, tuple)) else value
              for name, value in values.items()}
    text = yaml.safe_dump({node: {'ros__parameters': nest_parameters(values)}},
                          default_flow_style=None, sort_keys=True)
    return {'node': node, 'log_time_ns': str(int(log_time_ns)), 'params_file': text}


def parse_parameters_record(data: Mapping[str, str]) -> Tuple[str, int, Dict[str, ParameterValue]]:
    """Return (node, log_time_ns, flat values) of a ``parameters`` metadata record."""
    node = data['node']
    tree = yaml.safe_load(data.get('params_file', '')) or {}
    body = tree.get(node, {}).get('ros__parameters', {}) if isinstance(tree, dict) else {}
    return node, int(data.get('log_time_ns', '0')), flatten_parameters(body)


@dataclass(frozen=True)
class RecordedMessage:
    """One message as stored: the channel's topic and type, the times and the CDR bytes."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes
    channel_id: int


class _RawMessage(NamedTuple):
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


_MESSAGE_FIELDS = struct.Struct('<HIQQ')


def _decompress(chunk: Chunk) -> bytes:
    if chunk.compression == 'zstd':
        import zstandard
        return zstandard.decompress(chunk.data, chunk.uncompressed_size)
    if chunk.compression == 'lz4':
        import lz4.frame
        return lz4.frame.decompress(chunk.data)
    if chunk.compression:
        raise UnsupportedCompressionError(chunk.compression)
    return chunk.data


def _chunk_records(chunk: Chunk) -> Iterator[object]:
    """Yield a chunk's records; messages as _RawMessage (a tight loop: this is the hot part)."""
    data = _decompress(chunk)
    offset, size = 0, len(data)
    while offset + 9 <= size:
        opcode = data[offset]
        body = offset + 9
        end = body + int.from_bytes(data[offset + 1:body], 'little')
        if opcode == Opcode.MESSAGE:
            channel_id, sequence, log_time, publish_time = _MESSAGE_FIELDS.unpack_from(data, body)
            yield _RawMessage(channel_id, sequence, log_time, publish_time, data[body + 22:end])
        elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
            stream = ReadDataStream(BytesIO(data[body:end]))
            yield (Schema if opcode == Opcode.SCHEMA else Channel).read(stream)
        offset = end


class _Prefix:
    """A read-only view of the first ``limit`` bytes of a file."""

    def __init__(self, stream, limit: int) -> None:
        self._stream = stream
        self._remaining = limit

    def read(self, size: int = -1) -> bytes:
        if size < 0 or size > self._remaining:
            size = self._remaining
        data = self._stream.read(size)
        self._remaining -= len(data)
        return data


def complete_prefix_length(path: Union[str, Path]) -> Tuple[int, bool]:
    """
    Return (bytes of whole top-level records from the start, whether the footer is there).

    A file cut short (the writer was killed) ends inside a record; everything before that
    record is whole and readable.
    """
    size = os.path.getsize(path)
    with open(path, 'rb') as stream:
        magic = stream.read(8)
        if len(magic) < 8 or magic[1:5] != b'MCAP':
            raise McapError('%s is not an MCAP file' % path)
        offset = 8
        while offset + 9 <= size:
            stream.seek(offset)
            head = stream.read(9)
            opcode, length = head[0], int.from_bytes(head[1:], 'little')
            end = offset + 9 + length
            if end > size:
                break
            offset = end
            if opcode == 0x02:  # Footer
                return offset, True
        return offset, False


class RecordingReader:
    """
    Read a recording, complete or cut short.

    The whole file is read when its footer is there; otherwise everything up to the first
    incomplete record (a chunk being written when the recorder was killed is lost, every
    chunk before it is read).

    Parameters
    ----------
    path : str or Path
        The MCAP file.

    """

    def __init__(self, path: Union[str, Path]) -> None:
        self.path = Path(path)
        self.length, self.complete = complete_prefix_length(self.path)
        self.header: Optional[Header] = None
        self.schemas: Dict[int, Schema] = {}
        self.channels: Dict[int, Channel] = {}
        self.metadata: List[Tuple[str, Dict[str, str]]] = []
        self.statistics: Optional[Statistics] = None
        self._scanned = False

    def __enter__(self) -> 'RecordingReader':
        return self

    def __exit__(self, *exc_info) -> None:
        return None

    def _records(self) -> Iterator[object]:
        with open(self.path, 'rb') as stream:
            reader = StreamReader(_Prefix(stream, self.length), skip_magic=False,
                                  emit_chunks=True)
            records = reader.records
            while True:
                try:
                    record = next(records)
                except (StopIteration, EndOfFile):
                    return
                if isinstance(record, Chunk):
                    yield from _chunk_records(record)
                    continue
                if isinstance(record, Message):
                    record = _RawMessage(record.channel_id, record.sequence, record.log_time,
                                         record.publish_time, record.data)
                yield record
                if isinstance(record, Footer):
                    return

    def _note(self, record: object, metadata: list) -> None:
        if isinstance(record, Header):
            self.header = record
        elif isinstance(record, Schema):
            self.schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            self.channels.setdefault(record.id, record)
        elif isinstance(record, Metadata):
            metadata.append((record.name, dict(record.metadata)))
        elif isinstance(record, Statistics):
            self.statistics = record

    def scan(self) -> 'RecordingReader':
        """Read every record once to fill ``schemas``, ``channels``, ``metadata``."""
        if not self._scanned:
            for _ in self.messages():
                pass
        return self

    def messages(self, topics: Optional[Sequence[str]] = None) -> Iterator[RecordedMessage]:
        """
        Yield the messages in file order (the order they were received).

        Parameters
        ----------
        topics : sequence of str, optional
            Only these topics.

        """
        wanted = None if topics is None else set(topics)
        metadata: List[Tuple[str, Dict[str, str]]] = []
        for record in self._records():
            if isinstance(record, _RawMessage):
                channel = self.channels.get(record.channel_id)
                if channel is None or (wanted is not None and channel.topic not in wanted):
                    continue
                schema = self.schemas.get(channel.schema_id)
                yield RecordedMessage(topic=channel.topic,
                                      type_name=schema.name if schema is not None else '',
                                      log_time_ns=record.log_time,
                                      publish_time_ns=record.publish_time,
                                      sequence=record.sequence, data=record.data,
                                      channel_id=record.channel_id)
            else:
                self._note(record, metadata)
        # Only a pass that reached the end knows every metadata record.
        self.metadata = metadata
        self._scanned = True

    def metadata_named(self, name: str) -> List[Dict[str, str]]:
        """Return the data of every metadata record called ``name``, in file order."""
        self.scan()
        return [data for record_name, data in self.metadata if record_name == name]

    def topic_types(self) -> Dict[str, str]:
        """Return ``{topic: pkg/msg/Type}`` of every channel."""
        self.scan()
        return {channel.topic: self.schemas[channel.schema_id].name
                for channel in self.channels.values() if channel.schema_id in self.schemas}


@dataclass
class RecordingSummary:
    """Counts and times of a recording (from its messages, so also for a cut-short file)."""

    path: Path
    complete: bool
    profile: str
    library: str
    message_count: int = 0
    first_log_time_ns: int = 0
    last_log_time_ns: int = 0
    counts: Dict[str, int] = field(default_factory=dict)
    types: Dict[str, str] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        """Return the time from the first to the last message (s)."""
        return (self.last_log_time_ns - self.first_log_time_ns) * 1e-9


def summarise(path: Union[str, Path]) -> RecordingSummary:
    """
    Count the messages of a recording per topic (works on a cut-short file).

    A complete file's counts come from its statistics record; a cut-short file is read.
    """
    reader = RecordingReader(path)
    if reader.complete:
        with open(reader.path, 'rb') as stream:
            mcap_reader = make_reader(stream)
            header, summary = mcap_reader.get_header(), mcap_reader.get_summary()
        if summary is not None and summary.statistics is not None:
            stats = summary.statistics
            channels = summary.channels.values()
            types = {c.topic: summary.schemas[c.schema_id].name for c in channels
                     if c.schema_id in summary.schemas}
            counts = {c.topic: stats.channel_message_counts.get(c.id, 0) for c in channels}
            return RecordingSummary(path=reader.path, complete=True, profile=header.profile,
                                    library=header.library,
                                    message_count=stats.message_count,
                                    first_log_time_ns=stats.message_start_time,
                                    last_log_time_ns=stats.message_end_time, counts=counts,
                                    types=types)
    counts: Dict[str, int] = {}
    first = last = None
    total = 0
    for message in reader.messages():
        counts[message.topic] = counts.get(message.topic, 0) + 1
        first = message.log_time_ns if first is None else min(first, message.log_time_ns)
        last = message.log_time_ns if last is None else max(last, message.log_time_ns)
        total += 1
    header = reader.header
    types = reader.topic_types()
    for topic in types:
        counts.setdefault(topic, 0)
    return RecordingSummary(path=reader.path, complete=reader.complete,
                            profile=header.profile if header else '',
                            library=header.library if header else '', message_count=total,
                            first_log_time_ns=first or 0, last_log_time_ns=last or 0,
                            counts=counts, types=types)
