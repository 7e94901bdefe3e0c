"""
Read a recording, complete or cut short, without rclpy.

::

    reader = RecordingReader('run.mcap')
    for message in reader.messages(['/state']):     # RecordedMessage: topic, times, CDR bytes
        ...
    reader.metadata_named('parameters')              # after a full pass
    summary = summarise('run.mcap')                  # counts per topic, duration

A file whose writer was killed is read up to its last whole record
(:func:`adaptive_rbf_control.recording.durable.complete_prefix_length`).
"""

from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
import struct
from typing import Dict, Iterator, List, NamedTuple, Optional, Sequence, Tuple, Union

from adaptive_rbf_control.recording.durable import complete_prefix_length, Prefix, RECORD_HEAD
from adaptive_rbf_control.timebase import seconds
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, UnsupportedCompressionError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Footer, Header, Message, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader


class RecordedMessage(NamedTuple):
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


# A Message record's fields before its data: channel, sequence, log and publish times.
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
    while offset + RECORD_HEAD <= size:
        opcode = data[offset]
        body = offset + RECORD_HEAD
        end = body + int.from_bytes(data[offset + 1:body], 'little')
        if opcode == Opcode.MESSAGE:
            channel_id, sequence, log_time, publish_time = _MESSAGE_FIELDS.unpack_from(data, body)
            yield _RawMessage(channel_id, sequence, log_time, publish_time,
                              data[body + _MESSAGE_FIELDS.size:end])
        elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
            stream = ReadDataStream(BytesIO(data[body:end]))
            yield (Schema if opcode == Opcode.SCHEMA else Channel).read(stream)
        offset = end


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
            reader = StreamReader(Prefix(stream, self.length), skip_magic=False,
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
                yield RecordedMessage(channel.topic, schema.name if schema is not None else '',
                                      record.log_time, record.publish_time, record.sequence,
                                      record.data, record.channel_id)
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
        return seconds(self.last_log_time_ns - self.first_log_time_ns)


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
