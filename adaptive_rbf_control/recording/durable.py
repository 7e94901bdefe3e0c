"""
The durable file: what lets a recorder killed mid-run leave a readable recording.

Writing, :class:`DurableFile` hands every write to the kernel at once (no user-space buffer)
and fsyncs in a background thread when asked; reading, :func:`complete_prefix_length` finds
where the whole records of a file cut short end, and :class:`Prefix` reads only those::

    file = DurableFile(path, exclusive=True, fsync=True)
    file.write(record_bytes)
    file.flush()          # a finished chunk: ask for an fsync, do not wait for it
    file.sync()           # on close: fsync now
    length, complete = complete_prefix_length(path)
"""

import errno
import os
from pathlib import Path
import threading
from typing import Optional, Tuple, Union

from mcap.exceptions import McapError
from mcap.opcode import Opcode

# A top-level MCAP record: opcode (1 byte) and length (8).
RECORD_HEAD = 9
MAGIC_SIZE = 8


def fsync(fd: int) -> None:
    """Fsync ``fd``; a file that cannot be synced (a character device, a pipe) is left be."""
    try:
        os.fsync(fd)
    except OSError as error:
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
                fsync(self._fd)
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


class DurableFile:
    """
    A write-only file that hands every write to the kernel at once (no user-space buffer).

    ``flush`` is what the MCAP writer calls after a finished chunk: it asks the background
    syncer for an fsync when something was written since the last one (with ``fsync``).
    ``sync`` stops the syncer and fsyncs synchronously.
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
        """Write all of ``data`` to the kernel now; return its length."""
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
        """Return the bytes written so far."""
        return self._position

    def flush(self) -> None:
        """Ask the background syncer for an fsync if anything was written since the last."""
        if self._syncer is not None and self._dirty:
            self._syncer.request()
        self._dirty = False

    def sync(self) -> None:
        """Stop the background syncer and fsync now (on close, whatever the policy)."""
        if self._syncer is not None:
            self._syncer.stop()
            self._syncer.check()
            self._syncer = None
        fsync(self._fd)

    def close(self) -> None:
        """Stop the syncer and close the file descriptor (safe to call twice)."""
        if self._syncer is not None:
            self._syncer.stop()
            self._syncer = None
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


class Prefix:
    """A read-only view of the first ``limit`` bytes of a file."""

    def __init__(self, stream, limit: int) -> None:
        self._stream = stream
        self._remaining = limit

    def read(self, size: int = -1) -> bytes:
        """Read up to ``size`` bytes (all that is left with -1), never past the limit."""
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
        magic = stream.read(MAGIC_SIZE)
        if len(magic) < MAGIC_SIZE or magic[1:5] != b'MCAP':
            raise McapError('%s is not an MCAP file' % path)
        offset = MAGIC_SIZE
        while offset + RECORD_HEAD <= size:
            stream.seek(offset)
            head = stream.read(RECORD_HEAD)
            opcode, length = head[0], int.from_bytes(head[1:], 'little')
            end = offset + RECORD_HEAD + length
            if end > size:
                break
            offset = end
            if opcode == Opcode.FOOTER:
                return offset, True
        return offset, False
