"""An MCAP output that is a complete, stock-readable file after every commit.

``mcap.writer.Writer`` only writes the summary and footer in ``finish()``: a recorder killed
with SIGKILL, or stopped by a full disk, used to leave a file that ``mcap.reader.make_reader``
refuses ("expected footer at end of MCAP file"). ``CommittedFile`` is the stream the writer
writes into instead of the file: it holds the writer's bytes in memory and, at each
``commit()``, puts them on disk followed by a provisional end (``DataEnd``, a ``Footer``
without a summary, the closing magic) in one ``pwrite``. The next commit writes over that end.
So what is on disk is always: every committed record, then a valid end; a stock reader finds
no summary and reads the records front to back (``SeekingReader`` falls back to
``NonSeekingReader``). ``finish()`` writes mcap's real end (indexes, statistics, summary) in
place of the provisional one.

A full disk (ENOSPC, EDQUOT, EFBIG) during a commit puts the provisional end back where it was
(those bytes were already allocated, so that write cannot run out of space) and cuts off what
the failed commit had added: the file is again the last committed state. ``DiskFull`` then
tells the caller, which stops writing. The one window in which the file is not valid is the
``pwrite`` of a commit itself (a SIGKILL that lands inside it); ``recover.recover`` rewrites
any cut or damaged file into a complete one.
"""

from __future__ import annotations

import errno
import os
import struct
from pathlib import Path

MAGIC = b"\x89MCAP0\r\n"
FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)
"""Errors that mean "no room for more": the file is kept as last committed."""


def provisional_end() -> bytes:
    """DataEnd (CRC 0: not computed) + Footer (no summary: summary_start 0, crc 0) + magic."""
    data_end = struct.pack("<BQI", 0x0F, 4, 0)
    footer = struct.pack("<BQQQI", 0x02, 20, 0, 0, 0)
    return data_end + footer + MAGIC


END = provisional_end()


class DiskFull(OSError):
    """A commit found no room on the file system; the file holds what was committed before."""


class CommittedFile:
    """The file-like object ``mcap.writer.Writer`` writes into (``write``, ``tell``, ``flush``).

    Bytes written are buffered until ``commit()`` (called by ``flush()``: mcap's
    ``Writer.flush`` and every chunk boundary the caller chooses), so only whole records,
    as mcap writes them, ever reach the disk."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._end = 0
        """Bytes of committed records on disk; the provisional end follows them."""
        self._buf = bytearray()
        self.failed: DiskFull | None = None
        self.finished = False

    # what mcap's Writer calls
    def write(self, data: bytes) -> int:
        self._buf += data
        return len(data)

    def tell(self) -> int:
        return self._end + len(self._buf)

    def flush(self) -> None:
        self.commit()

    @property
    def pending(self) -> int:
        """Bytes written since the last commit."""
        return len(self._buf)

    @property
    def committed(self) -> int:
        """Bytes of records on disk (without the provisional end)."""
        return self._end

    def commit(self) -> None:
        """Put the buffered records on disk, then a provisional end; DiskFull if there is no
        room (the file is then as it was after the previous commit)."""
        if self.failed is not None or self.finished or not self._buf:
            return
        self._put(bytes(self._buf) + END, final=False)

    def finish(self) -> None:
        """Put the buffer, which holds mcap's real end (``Writer.finish``), in place of the
        provisional end; the file is then exactly mcap's. DiskFull if there is no room (the
        provisional end stays: the file is valid without a summary)."""
        if self.failed is not None or self.finished:
            return
        self._put(bytes(self._buf), final=True)
        self.finished = True

    def _put(self, data: bytes, final: bool) -> None:
        try:
            _pwrite_all(self._fd, data, self._end)
            if final:
                os.ftruncate(self._fd, self._end + len(data))
        except OSError as e:
            if e.errno not in FULL_ERRNOS:
                raise
            self._restore()
            self.failed = DiskFull(e.errno, f"{os.strerror(e.errno)} writing {self.path}")
            raise self.failed from None
        self._end += len(data) - (0 if final else len(END))
        self._buf.clear()

    def _restore(self) -> None:
        """After a failed write: the provisional end back at the last committed length, and
        nothing after it (the failed write's bytes freed)."""
        self._buf.clear()
        if self._end == 0:  # not even the header made it: nothing to keep
            os.ftruncate(self._fd, 0)
            return
        _pwrite_all(self._fd, END, self._end)
        os.ftruncate(self._fd, self._end + len(END))

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def _pwrite_all(fd: int, data: bytes, offset: int) -> None:
    view = memoryview(data)
    while view:
        n = os.pwrite(fd, view, offset)
        view, offset = view[n:], offset + n


__all__ = ["CommittedFile", "DiskFull", "END", "FULL_ERRNOS", "MAGIC", "provisional_end"]
