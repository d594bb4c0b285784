"""First come, first served turns to write one gesture library, across processes.

SQLite serialises writers, but not fairly: a writer that finds the database locked sleeps
and polls (1, 2, 5, … 100 ms), and a writer that commits and begins again at once wins
nearly every race, so a second process can wait without bound. :class:`WriterQueue` puts
the writers of one library in a queue, a ticket lock kept in a small file beside the
library (``<library>-writers``, 16 bytes):

- bytes 0–15 hold two little-endian unsigned 64-bit counters, the next ticket and the
  ticket being served, read and changed only under an exclusive lock on those bytes;
- a writer takes the next ticket ``t`` and, under the same lock, locks byte ``BASE + t``
  (past the end of the file: a lock, not data) for as long as it holds the ticket;
- its turn comes when the ticket being served is ``t``. A ticket being served whose byte
  is no longer locked belongs to a writer that died (the kernel dropped its locks) or
  gave up waiting, and is skipped;
- after its write the writer moves the counter on and unlocks its byte, both under the
  counter lock, so "served here, byte unlocked" can only mean a dead or abandoned ticket.

A writer therefore waits for at most the writers that took a ticket before it, one
write each, however fast they write: after its write a writer's next ticket is behind
every waiting one. The locks are Linux's open-file-description locks (``F_OFD_SETLK``):
held per open file, so two libraries in one process exclude each other too, and dropped
by the kernel when the file is closed or the process dies (SIGKILL included). Where they
are missing (not Linux) there is no queue, and writers fall back on SQLite's busy wait:
just as safe, not fair.

The queue is for fairness only; SQLite's own locking still makes every write safe, so a
writer that does not use the queue (the ``sqlite3`` shell, an older gesturebot) cannot
corrupt the library — it can only make a queued writer wait, up to its bound.
"""

from __future__ import annotations

import contextlib
import errno
import os
import struct
import time
import weakref
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

__all__ = ["SUPPORTED", "QueueTimeoutError", "WriterQueue", "queue_path"]

try:
    import fcntl
except ImportError:  # Windows: no queue (the library falls back on SQLite's busy wait)
    fcntl = None  # type: ignore[assignment]

#: True where the queue works (Linux open-file-description locks).
SUPPORTED = fcntl is not None and hasattr(fcntl, "F_OFD_SETLK")

_COUNTERS = struct.Struct("<QQ")  # next ticket, ticket being served
_FLOCK = struct.Struct("hhqqi4x")  # struct flock: type, whence, start, len, pid
#: Ticket ``t`` is held as a lock on byte ``_BASE + t`` (a lock past the end of the file).
_BASE = 1 << 20
#: Poll interval while waiting for a turn, seconds: from the first to the last, doubling.
POLL_FIRST, POLL_LAST = 0.0002, 0.005
#: Seconds a writer waits for the counters' lock to hand its turn on before it just drops
#: its ticket (the next writer then skips it: the same outcome, found a poll later).
RELEASE_WAIT = 1.0


class QueueTimeoutError(Exception):
    """The turn did not come before the deadline (another writer holds the library)."""


def queue_path(library: Path) -> Path:
    """The queue file of the library at ``library``."""
    return library.with_name(library.name + "-writers")


class WriterQueue:
    """Turns to write the library at ``library``, first come, first served.

    Opens (creating it if needed, with the library file's permission bits) the queue file
    beside the library. Raises ``OSError`` when it cannot (a read-only folder, say).
    """

    def __init__(self, library: Path) -> None:
        self.path = queue_path(library)
        self._library = library
        self._fd: int | None = None
        self._forked = False
        self._open()
        #: The ticket of the last turn taken (for tests and diagnostics).
        self.last_ticket: int | None = None
        _OPEN.add(self)

    def _open(self) -> None:
        created = not self.path.exists()
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        self._forked = False
        if created:  # as the library's own (another owner's file keeps what it has)
            with contextlib.suppress(OSError):
                os.fchmod(self._fd, self._library.stat().st_mode & 0o666)

    def close(self) -> None:
        """Close the queue file (the kernel drops any lock this object held)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        self._forked = False

    def _close_in_child(self) -> None:
        # a forked child shares the parent's open file, and so its locks: were it to keep
        # them, a parent killed while holding a turn would block every writer for as long
        # as the child lives. The child lets go of the file and opens its own when it writes
        if self._fd is not None:
            os.close(self._fd)
            self._fd, self._forked = None, True

    # ------------------------------------------------------------------ locks
    def _lock(self, kind: int, start: int, length: int, *, wait: bool = False) -> bool:
        """Take (or with ``F_UNLCK`` drop) a lock on ``length`` bytes at ``start``; False if
        another holds a conflicting one (``wait``: block until it is free instead)."""
        command = fcntl.F_OFD_SETLKW if wait else fcntl.F_OFD_SETLK
        try:
            fcntl.fcntl(self._fd, command, _FLOCK.pack(kind, os.SEEK_SET, start, length, 0))
        except OSError as exc:
            if exc.errno in (errno.EAGAIN, errno.EACCES):
                return False
            raise
        return True

    def _held_by_another(self, start: int) -> bool:
        """Whether another open file (any process) holds a lock on byte ``start``."""
        query = _FLOCK.pack(fcntl.F_WRLCK, os.SEEK_SET, start, 1, 0)
        kind = _FLOCK.unpack(fcntl.fcntl(self._fd, fcntl.F_OFD_GETLK, query))[0]
        return kind != fcntl.F_UNLCK

    @contextmanager
    def _counters(self, deadline: float) -> Iterator[list[int]]:
        """The two counters under their lock (held for microseconds: no fairness needed);
        what the body leaves in the list is written back. The lock is dropped whatever
        happens, an interrupt while waiting for it included (dropping a lock not held is
        a no-op)."""
        try:
            pause = POLL_FIRST / 4
            while not self._lock(fcntl.F_WRLCK, 0, _COUNTERS.size):
                if time.monotonic() > deadline:
                    raise QueueTimeoutError("the writers' queue stayed locked")
                time.sleep(pause)
                pause = min(2 * pause, POLL_LAST)
            raw = os.pread(self._fd, _COUNTERS.size, 0)
            values = list(_COUNTERS.unpack(raw)) if len(raw) == _COUNTERS.size else [0, 0]
            if values[1] > values[0]:  # damaged: nobody can be served past the last ticket
                values[1] = values[0]
            before = list(values)
            yield values
            if values != before:
                os.pwrite(self._fd, _COUNTERS.pack(*values), 0)
        finally:
            self._lock(fcntl.F_UNLCK, 0, _COUNTERS.size)

    # ------------------------------------------------------------------ turns
    @contextmanager
    def turn(self, deadline: float) -> Iterator[float]:
        """Wait for this writer's turn; yields the seconds waited. Raises
        :class:`QueueTimeoutError` if the turn has not come by ``deadline`` (a
        ``time.monotonic()`` value); the ticket is then given up and later skipped."""
        if self._fd is None:
            if not self._forked:
                raise ValueError(f"the writers' queue {self.path} is closed")
            self._open()  # closed in a forked child: this process's own file now
        start = time.monotonic()
        ticket = None
        try:
            with self._counters(deadline) as c:
                ticket = c[0]
                # a ticket whose byte is still locked is held by a live writer: only
                # possible if the counters were reset under it; take the next free one
                while not self._lock(fcntl.F_WRLCK, _BASE + ticket, 1):
                    ticket += 1
                c[0] = ticket + 1
        except BaseException:  # an interrupt while taking it: the ticket is not kept
            if ticket is not None:
                self._lock(fcntl.F_UNLCK, _BASE + ticket, 1)
            raise
        self.last_ticket = ticket
        served = False
        try:
            pause = POLL_FIRST
            while True:
                with self._counters(deadline) as c:
                    # skip tickets whose writers died or gave up (their bytes are unlocked)
                    while c[1] < ticket and not self._held_by_another(_BASE + c[1]):
                        c[1] += 1
                    if c[1] >= ticket:
                        break
                if time.monotonic() > deadline:
                    raise QueueTimeoutError(f"{ticket - c[1]} writer(s) ahead kept their turn")
                time.sleep(pause)
                pause = min(2 * pause, POLL_LAST)
            served = True
            yield time.monotonic() - start
        finally:
            # move the counter on and drop the ticket together, under the counters' lock;
            # a writer that gave up drops its ticket only, and is skipped when its turn
            # comes (as is this one if the counters' lock cannot be had: it is the same)
            try:
                with self._counters(time.monotonic() + RELEASE_WAIT) as c:
                    if served and c[1] == ticket:
                        c[1] = ticket + 1
                    self._lock(fcntl.F_UNLCK, _BASE + ticket, 1)
            except QueueTimeoutError:
                pass
            finally:  # whatever happened (an interrupt too), the ticket is given up
                self._lock(fcntl.F_UNLCK, _BASE + ticket, 1)


#: Queues open in this process (closed in a forked child, see _close_in_child).
_OPEN: weakref.WeakSet[WriterQueue] = weakref.WeakSet()


def _after_fork_in_child() -> None:
    for queue in list(_OPEN):
        queue._close_in_child()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)
