"""The recogniser's memory on disk: an SQLite database (standard library, no pickle).

Every example is stored with its label, its source (demonstration or learned), the time
it was stored and the cost J at which it was accepted; the frames are a little-endian
float64 blob with a CRC-32, so a reload is bit-for-bit exact and silent corruption is
detected. Examples set aside by the replacement policy stay in the file as history.
The recogniser's settings (band, cap, rule, threshold line, …) are stored beside them,
so a reopened library makes the same decisions. The schema is versioned
(``PRAGMA user_version``) and the file is marked as ours (``PRAGMA application_id``);
anything else — another SQLite database, a file that is not SQLite, a damaged file, a
library written by a newer gesturebot — is refused with :class:`LibraryError` and is
never written to.

Writes are transactions (``BEGIN IMMEDIATE`` … ``COMMIT``, ``synchronous=FULL``): a
change that returned has reached the disk; one that raised has left the file as it was.
Several processes may share one library: writers take turns first come, first served
(:mod:`.writers`), and a bound recogniser takes in what other processes wrote — reading
only the examples it does not hold — before each of its decisions and changes, so no
write is refused for being late and no writer waits for more than the writers ahead of
it. A writer that gets no turn within ``write_timeout`` seconds (another program holds
the library) gets a :class:`LibraryError` and its recogniser is unchanged.
The schema is documented in docs/recognition.md.

This module is built on the recogniser (it imports :mod:`.recognizer`; the recogniser
does not import it, but for :meth:`Recognizer.open`'s deferred import) and uses only its
public interface: :meth:`Recognizer.settings`, :attr:`~Recognizer.next_id`,
:attr:`~Recognizer.gestures`, :meth:`~Recognizer.examples`,
:meth:`~Recognizer.held_examples`, :meth:`~Recognizer.set_aside_examples` to write or
compare it, :meth:`~Recognizer.restore` and :meth:`~Recognizer.adopt` to fill it. A bound
recogniser calls back :meth:`GestureLibrary.write`, :meth:`~GestureLibrary.refresh`,
:meth:`~GestureLibrary.unsync`, :meth:`~GestureLibrary.initialise` and
:meth:`~GestureLibrary.close` (the interface :mod:`.binding` names), and writes its rows
through :class:`LibraryWrite`.
"""

from __future__ import annotations

import errno
import json
import math
import os
import sqlite3
import threading
import time
import zlib
from collections.abc import Iterator, Sequence
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

import numpy as np

from . import writers
from .errors import LibraryError, LibraryLockedError
from .recognizer import Recognizer, merge_settings
from .values import Example

__all__ = [
    "APPLICATION_ID",
    "DEFAULT_WRITE_TIMEOUT",
    "SCHEMA_VERSION",
    "GestureLibrary",
    "LibraryError",
    "LibraryLockedError",
    "LibraryWrite",
]

#: ``PRAGMA application_id`` of a gesturebot library: the bytes "GBOT".
APPLICATION_ID = 0x47424F54
#: Version of the schema this code reads and writes.
#: 2 adds the change log (``changes``); a library of schema 1 is upgraded by its first
#: write, and gesturebot before the log (schema 1) refuses a library of schema 2.
SCHEMA_VERSION = 2
_SQLITE_HEADER = b"SQLite format 3\x00"
#: Seconds a write waits for its turn and SQLite's write lock before it gives up with a
#: LibraryError ("locked by another process"). Between gesturebot processes a turn comes
#: within the writes of those queued ahead (milliseconds each); this bound is for another
#: program holding the file.
DEFAULT_WRITE_TIMEOUT = 10.0
#: errno values of a file system that has no open-file-description locks
_NO_LOCKS = (errno.ENOLCK, errno.EINVAL, errno.EOPNOTSUPP, errno.ENOSYS)
#: Examples whose frames one query fetches while taking in another process's changes.
_FETCH_CHUNK = 500
#: Entries of the change log kept; a recogniser further behind reads the whole table.
CHANGES_KEPT = 10_000
# an example's row as the library takes it in (everything but its frames)
_ROW = "id, label, source, created, accepted_cost, frames, dims, crc32, set_aside_by"

_SCHEMA = """
CREATE TABLE meta (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL               -- JSON text
);
CREATE TABLE gestures (
    label    TEXT PRIMARY KEY,
    position INTEGER NOT NULL UNIQUE  -- teaching order
);
CREATE TABLE examples (
    id            INTEGER PRIMARY KEY,  -- the recogniser's example id, increasing
    label         TEXT NOT NULL REFERENCES gestures(label) ON DELETE CASCADE,
    source        TEXT NOT NULL CHECK (source IN ('demonstration', 'learned')),
    created       REAL NOT NULL,        -- seconds since the Unix epoch
    accepted_cost REAL,                 -- J at acceptance, NULL for the demonstration
    frames        INTEGER NOT NULL CHECK (frames >= 1),
    dims          INTEGER NOT NULL CHECK (dims >= 1),
    data          BLOB NOT NULL,        -- frames x dims little-endian float64, row-major
    crc32         INTEGER NOT NULL,     -- zlib.crc32 of data
    set_aside_by  INTEGER               -- learned example that replaced it, NULL: in memory
);
CREATE INDEX examples_by_label ON examples(label, id);
"""
# schema 2: what each write touched, so that another process reads only those examples
_CHANGES_TABLE = """
CREATE TABLE IF NOT EXISTS changes (
    seq     INTEGER PRIMARY KEY,  -- rises by one with every entry (max + 1: the newest
                                  -- entry is never deleted, so no number comes back)
    example INTEGER,                    -- an example inserted, changed or deleted
    whole   INTEGER NOT NULL DEFAULT 0  -- 1: the whole library was replaced (a snapshot)
)
"""


# (device, inode) of the library files this process has open, with how many times: a file
# open here is not read for its header again, because closing a descriptor of a file drops
# every POSIX lock the process holds on it — SQLite's too, in the middle of a transaction
_OPEN_HERE: dict[tuple[int, int], int] = {}
_OPEN_HERE_LOCK = threading.Lock()


def _file_key(path: Path) -> tuple[int, int] | None:
    try:
        st = path.stat()
    except OSError:
        return None
    return st.st_dev, st.st_ino


def _opened_here(path: Path) -> bool:
    key = _file_key(path)
    with _OPEN_HERE_LOCK:
        return key is not None and key in _OPEN_HERE


def _register(path: Path) -> tuple[int, int] | None:
    key = _file_key(path)
    if key is not None:
        with _OPEN_HERE_LOCK:
            _OPEN_HERE[key] = _OPEN_HERE.get(key, 0) + 1
    return key


def _unregister(key: tuple[int, int] | None) -> None:
    if key is None:
        return
    with _OPEN_HERE_LOCK:
        left = _OPEN_HERE.get(key, 0) - 1
        if left > 0:
            _OPEN_HERE[key] = left
        else:
            _OPEN_HERE.pop(key, None)


def _is_busy(exc: sqlite3.OperationalError) -> bool:
    return "locked" in str(exc) or "busy" in str(exc)


def _encode(sequence: np.ndarray) -> bytes:
    return np.ascontiguousarray(sequence, dtype="<f8").tobytes()


def _decode(ex_id: int, frames: int, dims: int, data: bytes, crc: int, path: Path) -> np.ndarray:
    if len(data) != frames * dims * 8 or zlib.crc32(data) != crc:
        raise LibraryError(f"{path}: example {ex_id} is damaged (size or CRC); not loaded")
    return np.frombuffer(data, dtype="<f8").reshape(frames, dims).astype(np.float64)


class GestureLibrary:
    """A gesture memory in an SQLite file. Open with :meth:`open`; use as a context manager.

    :meth:`save` writes a snapshot of a :class:`Recognizer` (replacing what the file held);
    :meth:`load` builds a recogniser from the file. :meth:`Recognizer.open` gives a
    recogniser *bound* to a library, whose every change is committed before it returns.
    """

    def __init__(self, connection: sqlite3.Connection, path: Path, readonly: bool,
                 write_timeout: float = DEFAULT_WRITE_TIMEOUT) -> None:  # fmt: skip
        # Use GestureLibrary.open(); this only wraps an already-checked connection.
        self._db: sqlite3.Connection | None = connection
        self.path = path
        self.readonly = readonly
        #: Seconds a write may wait for its turn and the write lock (see :meth:`open`).
        self.write_timeout = write_timeout
        self._write_lock = threading.RLock()
        # the writers' queue: None until the first write, False where it cannot be used
        self._queue: writers.WriterQueue | bool | None = None
        # PRAGMA data_version at which the bound recogniser's memory matched the file
        # (None: unknown); it changes whenever another connection commits
        self._seen_version: int | None = None
        self._seen_seq: int | None = None  # the last change (log entry) taken in
        self._schema = SCHEMA_VERSION  # of the open file (_inspect); 1 is upgraded on write
        self._tx_version: int | None = None
        self._committed = False  # whether the last write transaction committed
        self._key: tuple[int, int] | None = None  # the file's (device, inode), see _register
        self._crcs: dict[int, int] = {}  # example id -> CRC-32 of the frames this side holds
        #: Seconds the last write waited for its turn and SQLite's write lock.
        self.last_wait = 0.0
        #: The writers' queue ticket of the last write (None without the queue).
        self.last_ticket: int | None = None

    # ------------------------------------------------------------------ opening
    @classmethod
    def open(cls, path: str | os.PathLike[str], *, readonly: bool = False,
             write_timeout: float = DEFAULT_WRITE_TIMEOUT) -> GestureLibrary:  # fmt: skip
        """Open the library at ``path``, creating it (unless ``readonly``) if absent.

        Raises :class:`LibraryError` when the file is not a gesturebot library, is
        damaged, was written by a newer schema, or cannot be created. A refused file is
        left untouched: nothing is written before these checks pass. ``write_timeout``:
        seconds a write waits for its turn among the library's writers and for SQLite's
        write lock before it raises :class:`LibraryError` (also the wait of a read while
        another process commits).
        """
        if (
            isinstance(write_timeout, bool)
            or not isinstance(write_timeout, int | float)
            or not (math.isfinite(write_timeout) and write_timeout > 0)
        ):
            raise ValueError(f"write_timeout must be a positive number of seconds, got "
                             f"{write_timeout!r}")  # fmt: skip
        path = Path(path)
        exists = path.exists()
        if exists and not path.is_file():
            raise LibraryError(f"{path} is not a file")
        if not exists and readonly:
            raise LibraryError(f"{path} does not exist")
        if exists and path.stat().st_size > 0 and not _opened_here(path):
            cls._check_header(path)
        try:
            if readonly:
                uri = f"{path.resolve().as_uri()}?mode=ro"
                db = sqlite3.connect(uri, uri=True, isolation_level=None,
                                     timeout=write_timeout, check_same_thread=False)  # fmt: skip
            else:
                # any thread may use the library (a robot's node ticks in ROS's threads);
                # writes are serialised by self._write_lock
                db = sqlite3.connect(path, isolation_level=None, timeout=write_timeout,
                                     check_same_thread=False)  # fmt: skip
        except sqlite3.Error as exc:
            raise LibraryError(f"cannot open {path}: {exc}") from None
        library = cls(db, path, readonly, float(write_timeout))
        try:
            db.execute("PRAGMA foreign_keys = ON")
            is_library = library._inspect()
            if not readonly:
                db.execute("PRAGMA synchronous = FULL")
                if not is_library:
                    library._create_schema()
        except (sqlite3.DatabaseError, UnicodeDecodeError) as exc:  # text no longer UTF-8
            db.close()
            raise LibraryError(
                f"{path} is damaged or not a database ({exc}); it was not modified"
            ) from None
        except BaseException:
            db.close()
            raise
        library._key = _register(path)
        return library

    @staticmethod
    def _check_header(path: Path) -> None:
        """Refuse a file that is not ours from its header alone, before SQLite touches it.

        Opening a database lets SQLite recover it (replay a WAL, roll back a hot journal),
        which writes to the file: that is fine for our own library, never for another's.
        """
        try:
            with path.open("rb") as fh:
                header = fh.read(100)
        except OSError as exc:
            raise LibraryError(f"cannot read {path}: {exc}") from None
        if not header.startswith(_SQLITE_HEADER):
            raise LibraryError(
                f"{path} is not a gesturebot library (it is not an SQLite database); "
                "it was not modified"
            )
        if len(header) < 100:
            raise LibraryError(f"{path} is damaged (truncated header); it was not modified")
        app_id = int.from_bytes(header[68:72], "big")
        if app_id == APPLICATION_ID:
            return
        sidecars = [p.name for p in (path.with_name(path.name + s) for s in ("-wal", "-journal"))
                    if p.exists()]  # fmt: skip
        pages = int.from_bytes(header[28:32], "big")
        schema_cookie = int.from_bytes(header[40:44], "big")
        if app_id != 0 or sidecars or pages > 1 or schema_cookie != 0:
            raise LibraryError(
                f"{path} is an SQLite database but not a gesturebot library "
                f"(application_id {app_id:#x}); it was not modified"
            )

    def _inspect(self) -> bool:
        """Check that the open file is a sound library of ours; False if it is empty (new)."""
        db, path = self._conn, self.path
        app_id = db.execute("PRAGMA application_id").fetchone()[0]
        version = db.execute("PRAGMA user_version").fetchone()[0]
        tables = db.execute("SELECT count(*) FROM sqlite_master").fetchone()[0]
        if app_id != APPLICATION_ID:
            if app_id == 0 and tables == 0:
                return False  # an empty SQLite database: a new library
            raise LibraryError(
                f"{path} is an SQLite database but not a gesturebot library "
                f"(application_id {app_id:#x}); it was not modified"
            )
        if version > SCHEMA_VERSION:
            raise LibraryError(
                f"{path} uses library schema {version}, newer than this gesturebot's "
                f"({SCHEMA_VERSION}); upgrade gesturebot to open it"
            )
        if version < 1:
            raise LibraryError(
                f"{path} has no valid schema version ({version}); it was not modified"
            )
        self._schema = version
        check = db.execute("PRAGMA quick_check").fetchall()
        if check != [("ok",)]:
            problems = "; ".join(row[0] for row in check[:3])
            raise LibraryError(f"{path} is damaged ({problems}); it was not modified")
        return True

    def _create_schema(self) -> None:
        with self._transaction() as db:
            if db.execute("SELECT count(*) FROM sqlite_master").fetchone()[0]:
                # another process created it between our look and our write lock
                if db.execute("PRAGMA application_id").fetchone()[0] != APPLICATION_ID:
                    raise LibraryError(
                        f"{self.path} became an SQLite database that is not a gesturebot "
                        "library while it was being created; it was not modified"
                    )
                self._schema = db.execute("PRAGMA user_version").fetchone()[0]
                return
            for statement in _SCHEMA.split(";"):
                if statement.strip():
                    db.execute(statement)
            db.execute(_CHANGES_TABLE)
            db.execute(f"PRAGMA application_id = {APPLICATION_ID}")
            db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")

    # ------------------------------------------------------------------ plumbing
    @property
    def _conn(self) -> sqlite3.Connection:
        if self._db is None:
            raise LibraryError(f"the library {self.path} is closed")
        return self._db

    @contextmanager
    def _snapshot(self) -> Iterator[sqlite3.Connection]:
        """Reads that see one state of the file: one read transaction (its SHARED lock
        holds off another process's commit until the reads are done). Re-entrant."""
        with self._write_lock:
            db = self._conn
            if db.in_transaction:
                yield db
                return
            try:
                db.execute("BEGIN")
            except sqlite3.Error as exc:
                raise LibraryError(f"cannot read {self.path}: {exc}") from None
            try:
                yield db
            finally:
                if db.in_transaction:
                    try:
                        db.execute("COMMIT")
                    except sqlite3.Error:  # a damaged file: the reads are done (or refused)
                        with suppress(sqlite3.Error):
                            db.execute("ROLLBACK")

    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        """One write transaction: this writer's turn (the writers' queue), then SQLite's
        write lock (``BEGIN IMMEDIATE``), both within ``write_timeout``; committed when the
        body returns, rolled back when it raises. Sets ``_tx_version`` to the file's
        ``data_version`` at the start (what the body sees)."""
        self._committed = False
        with self._write_lock:
            if self.readonly:
                raise LibraryError(f"the library {self.path} was opened read-only")
            db = self._conn
            start = time.monotonic()
            deadline = start + self.write_timeout
            with self._turn(deadline):
                try:
                    # SQLite's busy wait (for the lock, and at COMMIT for readers to finish)
                    # gets what is left of write_timeout, not write_timeout again
                    self._begin_immediate(db, deadline)
                    self.last_wait = time.monotonic() - start
                    self._tx_version = self._data_version(db)
                    if self._schema < SCHEMA_VERSION:
                        self._upgrade(db)
                    yield db
                    db.execute("COMMIT")
                    self._committed = True
                    self._schema = SCHEMA_VERSION
                except sqlite3.Error as exc:
                    if db.in_transaction:
                        db.execute("ROLLBACK")
                    if isinstance(exc, sqlite3.OperationalError) and _is_busy(exc):
                        raise self._locked(f"SQLite: {exc}") from None
                    raise LibraryError(
                        f"cannot write {self.path}: {exc}; nothing was changed"
                    ) from None
                except BaseException:
                    if db.in_transaction:
                        db.execute("ROLLBACK")
                    raise
                finally:
                    with suppress(sqlite3.Error):
                        db.execute(f"PRAGMA busy_timeout = {int(self.write_timeout * 1000)}")

    @staticmethod
    def _upgrade(db: sqlite3.Connection) -> None:
        """Schema 1 -> 2 (the change log), inside a write transaction; idempotent, so two
        processes upgrading the same file is fine."""
        if db.execute("PRAGMA user_version").fetchone()[0] >= SCHEMA_VERSION:
            return  # another process upgraded it
        if db.execute("SELECT count(*) FROM sqlite_master").fetchone()[0] == 0:
            return  # a new file: its schema is about to be created
        db.execute(_CHANGES_TABLE)
        db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")

    @contextmanager
    def _turn(self, deadline: float) -> Iterator[None]:
        """This writer's turn among the library's writers (see :mod:`.writers`)."""
        if self._queue is None:
            self._queue = self._open_queue()
        if self._queue is False:  # no queue here: SQLite's busy wait alone (safe, not fair)
            self.last_ticket = None
            yield
            return
        queue = self._queue
        entered = False
        try:
            with queue.turn(deadline):
                entered = True
                self.last_ticket = queue.last_ticket
                yield
        except writers.QueueTimeoutError as exc:
            raise self._locked(f"no turn came: {exc}") from None
        except OSError as exc:
            if entered or exc.errno not in _NO_LOCKS:
                raise
            queue.close()  # a file system without these locks: SQLite's busy wait alone
            self._queue, self.last_ticket = False, None
            yield

    def _open_queue(self) -> writers.WriterQueue | bool:
        if not writers.SUPPORTED:
            return False
        try:
            return writers.WriterQueue(self.path)
        except OSError as exc:
            where = writers.queue_path(self.path)
            if exc.errno in (errno.EROFS, errno.EACCES, errno.EPERM):
                raise LibraryError(
                    f"cannot write {self.path}: its folder is read-only or not writable "
                    f"({exc.strerror} for {where.name}); nothing was changed"
                ) from None
            raise LibraryError(
                f"cannot write {self.path}: cannot open its writers' queue {where} "
                f"({exc.strerror}); nothing was changed"
            ) from None

    def _begin_immediate(self, db: sqlite3.Connection, deadline: float) -> None:
        """SQLite's write lock, waiting at most until ``deadline`` (SQLite's busy wait,
        which stays set to what is left until the transaction ends)."""
        left_ms = max(1, int((deadline - time.monotonic()) * 1000))
        db.execute(f"PRAGMA busy_timeout = {left_ms}")
        db.execute("BEGIN IMMEDIATE")

    def _locked(self, detail: str) -> LibraryLockedError:
        return LibraryLockedError(
            f"cannot write {self.path}: the library is locked by another process (waited "
            f"write_timeout = {self.write_timeout:g} s; {detail}); nothing was changed"
        )

    def unsync(self) -> None:
        """Forget where the bound recogniser stands: its next refresh or write reads the
        whole table. The recogniser calls it when a change committed here could not be
        taken into its memory (which it then empties)."""
        self._seen_version = self._seen_seq = None

    @staticmethod
    def _data_version(db: sqlite3.Connection) -> int:
        """SQLite's ``PRAGMA data_version``: changes when another connection commits."""
        return int(db.execute("PRAGMA data_version").fetchone()[0])

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._db is not None:
            self._db.close()
            self._db = None
            _unregister(self._key)
            self._key = None
        if isinstance(self._queue, writers.WriterQueue):
            self._queue.close()
        self._queue = None

    def __enter__(self) -> GestureLibrary:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self._db is None else ("read-only" if self.readonly else "open")
        return f"GestureLibrary({str(self.path)!r}, {state})"

    # ------------------------------------------------------------------ queries
    def is_empty(self) -> bool:
        """True when no recogniser has been saved in the file yet."""
        try:
            row = self._conn.execute("SELECT 1 FROM meta WHERE key = 'settings'").fetchone()
        except sqlite3.OperationalError:  # a read-only, never-initialised file
            return True
        return row is None

    def settings(self) -> dict[str, Any]:
        """The stored recogniser settings (as :meth:`Recognizer.settings`)."""
        return self._meta("settings")

    def _meta(self, key: str) -> Any:
        try:
            row = self._conn.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
            if row is None:
                raise LibraryError(f"{self.path} holds no saved recogniser ({key!r} missing)")
            return json.loads(row[0])
        except (sqlite3.Error, json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise LibraryError(f"{self.path} cannot be read: {exc}") from None

    def check(self) -> list[str]:
        """Integrity check; returns a list of problems (empty when the library is sound).

        Checks SQLite's own integrity, every blob's size and CRC, that every gesture has
        exactly one demonstration, first, that all examples share one D, that no gesture
        holds more examples than the cap, and that set-aside marks point at learned examples.
        """
        with self._snapshot():
            return self._check()

    def _check(self) -> list[str]:
        problems: list[str] = []
        db = self._conn
        try:
            rows = db.execute("PRAGMA integrity_check").fetchall()
            if rows != [("ok",)]:
                problems.extend(f"sqlite: {r[0]}" for r in rows)
                return problems
            settings = self.settings() if not self.is_empty() else None
            dims = set()
            ids = {}
            for row in db.execute(
                "SELECT id, label, source, frames, dims, length(data), data, crc32, set_aside_by "
                "FROM examples ORDER BY id"
            ):
                ex_id, label, source, frames, d, size, data, crc, by = row
                ids[ex_id] = (label, source, by)
                dims.add(d)
                if size != frames * d * 8:
                    problems.append(f"example {ex_id}: {size} bytes for {frames}x{d} frames")
                elif zlib.crc32(data) != crc:
                    problems.append(f"example {ex_id}: CRC mismatch (data damaged)")
            if len(dims) > 1:
                problems.append(f"examples have different D: {sorted(dims)}")
            for (label,) in db.execute("SELECT label FROM gestures"):
                own = [(i, s, b) for i, (lab, s, b) in ids.items() if lab == label]
                demos = [i for i, s, _ in own if s == "demonstration"]
                if len(demos) != 1:
                    problems.append(f"gesture {label!r} has {len(demos)} demonstrations")
                elif demos[0] != min(i for i, _, _ in own):
                    problems.append(f"gesture {label!r}: demonstration is not its first example")
                if any(b is not None for i, s, b in own if s == "demonstration"):
                    problems.append(f"gesture {label!r}: demonstration was set aside")
                active = sum(1 for _, _, b in own if b is None)
                if settings is not None and active > settings["max_examples"]:
                    problems.append(
                        f"gesture {label!r} holds {active} examples, cap {settings['max_examples']}"
                    )
            for ex_id, (label, _, by) in ids.items():
                if by is not None and (
                    by not in ids or ids[by][1] != "learned" or ids[by][0] != label
                ):
                    problems.append(f"example {ex_id}: set aside by {by}, not a learned {label!r}")
        except (sqlite3.Error, LibraryError) as exc:
            problems.append(str(exc))
        except (UnicodeDecodeError, TypeError, ValueError) as exc:  # damaged text or types
            problems.append(f"{self.path}: unreadable rows ({type(exc).__name__}: {exc})")
        return problems

    # ------------------------------------------------------------------ snapshot
    def save(self, recognizer: Recognizer) -> None:
        """Replace the file's content with ``recognizer``'s settings and memory, atomically."""
        if recognizer.library is self:
            return  # a bound recogniser is already on disk
        with self._transaction() as db:
            self._write_snapshot(db, recognizer)
        self._seen_version = self._seen_seq = None  # a bound recogniser takes it in anew
        self._crcs.clear()

    def initialise(self, recognizer: Recognizer) -> bool:
        """Save ``recognizer`` if the file holds none yet, in one transaction; True if saved
        (``recognizer`` then matches the file, for :meth:`write`); False, writing nothing,
        if another process saved one first. :meth:`Recognizer.open` uses it to create a
        new library."""
        with self._transaction() as db:
            if db.execute("SELECT 1 FROM meta WHERE key = 'settings'").fetchone() is not None:
                return False  # another process initialised it first
            self._write_snapshot(db, recognizer)
            seq = self._last_change(db)
        self._seen_version, self._seen_seq = self._tx_version, seq
        return True

    def _write_snapshot(self, db: sqlite3.Connection, recognizer: Recognizer) -> None:
        db.execute("INSERT INTO changes (whole) VALUES (1)")
        db.execute("DELETE FROM examples")
        db.execute("DELETE FROM gestures")
        db.execute("DELETE FROM meta")
        self._put_meta(db, "settings", recognizer.settings())
        self._put_meta(db, "next_id", recognizer.next_id)
        for position, label in enumerate(recognizer.gestures):
            db.execute("INSERT INTO gestures VALUES (?, ?)", (label, position))
            for example in recognizer.examples(label):
                self._insert(db, example)
        for by, example in recognizer.set_aside_examples().items():
            self._insert(db, example, set_aside_by=by)

    def load(self, **overrides: Any) -> Recognizer:
        """Build a recogniser (not bound to the file) from the stored settings and memory.

        ``overrides`` replace stored settings for this recogniser only (e.g. ``rule=`` for
        a rule whose name is not registered in this process).
        """
        with self._snapshot():  # settings, check and examples from one state of the file
            return self._load(overrides)

    def _load(self, overrides: dict[str, Any]) -> Recognizer:
        version = self._data_version(self._conn)
        logged = self._last_change(self._conn)
        settings = merge_settings(self.settings(), overrides)
        try:
            recognizer = Recognizer(**settings)
        except (KeyError, ValueError, TypeError) as exc:
            raise LibraryError(f"{self.path}: stored settings cannot be used: {exc}") from None
        problems = self.check()
        if problems:
            shown = "; ".join(problems[:3]) + (
                f" (+{len(problems) - 3} more)" if len(problems) > 3 else ""
            )
            raise LibraryError(f"{self.path} fails its integrity check: {shown}; not loaded")
        next_id = int(self._meta("next_id"))
        active: list[Example] = []
        set_aside: dict[int, Example] = {}
        try:
            rows = self._conn.execute(
                "SELECT e.id, e.label, e.source, e.created, e.accepted_cost, e.frames, e.dims, "
                "e.data, e.crc32, e.set_aside_by FROM examples e JOIN gestures g USING (label) "
                "ORDER BY g.position, e.id"
            ).fetchall()
        except (sqlite3.Error, UnicodeDecodeError) as exc:
            raise LibraryError(f"{self.path} cannot be read: {exc}") from None
        by_id: dict[int, Example] = {}
        pending: list[tuple[int, int]] = []
        crcs: dict[int, int] = {}
        for ex_id, label, source, created, cost, frames, dims, data, crc, by in rows:
            seq = _decode(ex_id, frames, dims, data, crc, self.path)
            example = Example(ex_id, label, seq, source, created, cost)
            by_id[ex_id] = example
            crcs[ex_id] = crc
            if by is None:
                active.append(example)
            else:
                pending.append((by, ex_id))
        for by, ex_id in pending:
            set_aside[by] = by_id[ex_id]  # check() has made sure `by` exists
        try:
            recognizer.restore(active, set_aside, next_id)
        except ValueError as exc:
            raise LibraryError(f"{self.path}: {exc}") from None
        self._seen_version, self._seen_seq, self._crcs = version, logged, crcs
        return recognizer

    # ------------------------------------------------------------------ sharing
    @contextmanager
    def write(self, recognizer: Recognizer) -> Iterator[LibraryWrite]:
        """A change of the recogniser bound to this library, as one transaction.

        Waits for this writer's turn and SQLite's write lock (at most ``write_timeout``),
        then brings ``recognizer`` up to date with what other processes committed since
        it last matched the file (see :meth:`refresh`), and yields a :class:`LibraryWrite`
        through which the change is written; committed when the block returns. The
        caller changes its memory after the block, so a change that raised (a
        :class:`LibraryError`, or the caller's own error) leaves the file and the
        recogniser's own change undone — the recogniser keeps what it took in, which is
        what the file holds.
        """
        seq: int | None = None
        try:
            with self._transaction() as db:
                if self._tx_version != self._seen_version:
                    self._take_in(db, recognizer)
                self._seen_version = self._tx_version  # our own commit does not change it
                yield LibraryWrite(self, db)
                seq = self._last_change(db)  # the log exists: the transaction upgraded it
                if seq is not None and seq > CHANGES_KEPT:
                    db.execute("DELETE FROM changes WHERE seq <= ?", (seq - CHANGES_KEPT,))
        except BaseException:
            if self._committed:  # committed, then interrupted (releasing the turn, say):
                self.unsync()  # the caller will not change its memory; read it all back
            raise
        self._seen_seq = seq  # only now: a commit that failed logged nothing

    def refresh(self, recognizer: Recognizer) -> bool:
        """Bring the bound ``recognizer`` up to date with what other processes committed;
        True if anything changed. Costs one ``PRAGMA data_version`` when nothing did;
        otherwise it reads the examples' ids, labels and CRCs (not their frames) and the
        frames of the examples ``recognizer`` does not hold. Raises :class:`LibraryError`
        when the file cannot be read or another process replaced the library with one of
        other settings (reopen it then)."""
        with self._snapshot() as db:
            try:
                version = self._data_version(db)
            except sqlite3.OperationalError as exc:
                if _is_busy(exc):
                    raise LibraryLockedError(
                        f"{self.path} cannot be read: it is locked by another process ({exc})"
                    ) from None
                raise LibraryError(f"{self.path} cannot be read: {exc}") from None
            except sqlite3.Error as exc:
                raise LibraryError(f"{self.path} cannot be read: {exc}") from None
            if version == self._seen_version:
                return False
            self._take_in(db, recognizer)
            self._seen_version = version
            return True

    def _take_in(self, db: sqlite3.Connection, recognizer: Recognizer) -> None:
        """Make ``recognizer``'s memory what the file holds. Reads the change log for the
        examples written since this side last matched the file, and only their rows; the
        whole table's rows (without frames) when the log cannot say (a library of schema 1,
        a log pruned past that point, a library replaced whole). Reuses the examples it
        holds (same id, label, source and CRC) and fetches the frames of the others."""
        try:
            # a setting added after the library was made (count_correction, learn_margin) is
            # at the value it was used with: the recogniser's default
            defaults = json.loads(json.dumps(type(recognizer)().settings()))
            stored = {**defaults, **self._meta("settings")}
            mine = json.loads(json.dumps(recognizer.settings()))
            if stored != mine:
                diff = sorted(k for k in set(stored) | set(mine) if stored.get(k) != mine.get(k))
                raise LibraryError(
                    f"{self.path} was replaced by another process with a library of other "
                    f"settings ({', '.join(diff)} differ); reopen the library"
                )
            next_id = int(self._meta("next_id"))
            order = [label for (label,) in db.execute(
                "SELECT label FROM gestures ORDER BY position")]  # fmt: skip
            touched, seq = self._changed_since(db, self._seen_seq)
            held = recognizer.held_examples()
            if touched is None:  # the whole table
                rows = db.execute(f"SELECT {_ROW} FROM examples ORDER BY id").fetchall()
                active: dict[int, Example] = {}
                set_aside: dict[int, Example] = {}
            else:
                rows = self._rows(db, _ROW, sorted(touched))
                active = {e.id: e for e in held.values()}
                set_aside = {}
                for by, example in recognizer.set_aside_examples().items():
                    del active[example.id]
                    if example.id not in touched:
                        set_aside[by] = example
                for ex_id in touched:
                    active.pop(ex_id, None)
            reuse: dict[int, Example] = {}
            fetch: list[int] = []
            for ex_id, label, source, _, _, _, _, crc, _ in rows:
                mine_ex = held.get(ex_id)
                if (mine_ex is not None and mine_ex.label == label and mine_ex.source == source
                        and self._crc_of(mine_ex) == crc):  # fmt: skip
                    reuse[ex_id] = mine_ex
                else:
                    fetch.append(ex_id)
            fetched = {ex_id: _decode(ex_id, frames, dims, data, crc, self.path)
                       for ex_id, frames, dims, data, crc
                       in self._rows(db, "id, frames, dims, data, crc32", fetch)}  # fmt: skip
        except sqlite3.Error as exc:
            raise LibraryError(f"{self.path} cannot be read: {exc}") from None
        known = set(order)
        for ex_id, label, source, created, cost, _, _, _, by in rows:
            example = reuse.get(ex_id) or Example(ex_id, label, fetched[ex_id], source,
                                                  created, cost)  # fmt: skip
            if by is None:
                active[ex_id] = example
            else:
                set_aside[by] = example
        # examples of gestures no longer in the file (forgotten) are not kept; in the file
        # they cannot exist (foreign key), and load() ignores them the same way
        kept = [e for e in active.values() if e.label in known]
        history = {by: e for by, e in set_aside.items() if e.label in known}
        try:
            recognizer.adopt(order, kept, history, next_id)
        except ValueError as exc:
            raise LibraryError(f"{self.path}: {exc}; not taken in") from None
        if touched is None:
            self._crcs = {}
        else:  # examples deleted from the file are gone from memory too
            for ex_id in touched:
                self._crcs.pop(ex_id, None)
        self._crcs.update((row[0], row[7]) for row in rows)
        self._seen_seq = seq

    @staticmethod
    def _rows(db: sqlite3.Connection, columns: str, ids: Sequence[int]) -> list[tuple]:
        """Rows of the examples ``ids`` (those still in the file), ``_FETCH_CHUNK`` a query."""
        out: list[tuple] = []
        for k in range(0, len(ids), _FETCH_CHUNK):
            chunk = list(ids[k : k + _FETCH_CHUNK])
            marks = ",".join("?" * len(chunk))
            out += db.execute(
                f"SELECT {columns} FROM examples WHERE id IN ({marks}) ORDER BY id", chunk
            ).fetchall()
        return out

    @staticmethod
    def _changed_since(
        db: sqlite3.Connection, seen: int | None
    ) -> tuple[set[int] | None, int | None]:
        """The example ids written since change ``seen`` (None: the log cannot say: read
        the whole table), and the last change's number (0: none logged; None: schema 1,
        no log, so the next time too the whole table is read)."""
        try:
            first, last = db.execute("SELECT min(seq), max(seq) FROM changes").fetchone()
        except sqlite3.OperationalError:  # schema 1: no log
            return None, None
        last = last or 0
        if seen is None or seen > last or (first is not None and first > seen + 1):
            return None, last  # never in step, a log that went back, or pruned past `seen`
        touched: set[int] = set()
        for example, whole in db.execute(
            "SELECT example, whole FROM changes WHERE seq > ?", (seen,)
        ):
            if whole:
                return None, last
            touched.add(example)
        if not touched:  # the file changed (data_version) but not through the log: a writer
            return None, last  # that does not keep it (the sqlite3 shell, say): read it all
        return touched, last

    @staticmethod
    def _last_change(db: sqlite3.Connection) -> int | None:
        """The last change's number (0: none logged yet); None for a library of schema 1,
        which keeps no log (so whoever read it must later read the whole table once)."""
        try:
            return int(db.execute("SELECT coalesce(max(seq), 0) FROM changes").fetchone()[0])
        except sqlite3.OperationalError:  # schema 1: no log
            return None

    def _crc_of(self, example: Example) -> int:
        crc = self._crcs.get(example.id)
        if crc is None:
            crc = self._crcs[example.id] = zlib.crc32(_encode(example.sequence))
        return crc

    # ------------------------------------------------------------------ rows
    @staticmethod
    def _put_meta(db: sqlite3.Connection, key: str, value: Any) -> None:
        db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, json.dumps(value)))

    @staticmethod
    def _insert(db: sqlite3.Connection, example: Example, set_aside_by: int | None = None) -> None:
        data = _encode(example.sequence)
        frames, dims = example.sequence.shape
        db.execute(
            "INSERT INTO examples VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                example.id, example.label, example.source, example.created,
                example.accepted_cost, frames, dims, data, zlib.crc32(data), set_aside_by,
            ),
        )  # fmt: skip


class LibraryWrite:
    """The rows of one change of a bound recogniser, written inside the transaction of
    :meth:`GestureLibrary.write` (which has brought the recogniser up to date first).

    Each method checks, in the transaction, that the file holds what the change assumes
    (the example counter, the examples it sets aside or removes) and raises
    :class:`LibraryError` otherwise: after the update that cannot happen, so such an error
    means a writer that bypassed the library (and the transaction is rolled back).
    """

    def __init__(self, library: GestureLibrary, db: sqlite3.Connection) -> None:
        self._library = library
        self._db = db

    def _expect_next_id(self, expected: int) -> None:
        row = self._db.execute("SELECT value FROM meta WHERE key = 'next_id'").fetchone()
        if row is None or json.loads(row[0]) != expected:
            raise self._diverged("its example counter")

    def _diverged(self, what: str) -> LibraryError:
        return LibraryError(
            f"{self._library.path} does not hold what this recogniser's memory does ({what} "
            "differs: changed outside gesturebot's transactions?); nothing was changed: "
            "reopen the library"
        )

    def _insert(self, example: Example, set_aside_by: int | None = None) -> None:
        GestureLibrary._insert(self._db, example, set_aside_by)
        self._library._crcs[example.id] = zlib.crc32(_encode(example.sequence))

    def _log(self, *examples: int | None) -> None:
        """Note in the change log the examples this write inserts, changes or deletes."""
        rows = [(k,) for k in examples if k is not None]
        self._db.executemany("INSERT INTO changes (example) VALUES (?)", rows)

    def teach(self, example: Example, position: int, next_id: int) -> None:
        """A new gesture, taught by ``example`` (its demonstration), at ``position``."""
        db = self._db
        self._expect_next_id(example.id)
        top = db.execute("SELECT coalesce(max(position) + 1, 0) FROM gestures").fetchone()[0]
        db.execute("INSERT INTO gestures VALUES (?, ?)", (example.label, max(top, position)))
        self._insert(example)
        GestureLibrary._put_meta(db, "next_id", next_id)
        self._log(example.id)

    def learned(self, example: Example, set_aside: int | None, next_id: int,
                expired: Sequence[int] = (), keep: bool = True) -> None:  # fmt: skip
        """Add a learned example, mark the one it replaced as set aside (``keep``; else
        delete it), and delete the set-aside examples ``expired`` by the history cap."""
        db = self._db
        self._expect_next_id(example.id)
        for old in expired:
            gone = db.execute(
                "DELETE FROM examples WHERE id = ? AND label = ? AND set_aside_by IS NOT NULL",
                (old, example.label),
            ).rowcount
            if gone != 1:
                raise self._diverged(f"set-aside example {old}")
        if set_aside is not None and keep:
            changed = db.execute(
                "UPDATE examples SET set_aside_by = ? WHERE id = ? AND label = ? "
                "AND source = 'learned' AND set_aside_by IS NULL",
                (example.id, set_aside, example.label),
            ).rowcount
            if changed != 1:
                raise self._diverged(f"example {set_aside}")
        elif set_aside is not None:  # no history kept: the replaced example goes
            changed = db.execute(
                "DELETE FROM examples WHERE id = ? AND label = ? "
                "AND source = 'learned' AND set_aside_by IS NULL",
                (set_aside, example.label),
            ).rowcount
            if changed != 1:
                raise self._diverged(f"example {set_aside}")
        self._insert(example)
        GestureLibrary._put_meta(db, "next_id", next_id)
        self._log(example.id, set_aside, *expired)

    def forget(self, label: str) -> None:
        """Remove gesture ``label`` and all its examples."""
        db = self._db
        gone = [k for (k,) in db.execute("SELECT id FROM examples WHERE label = ?", (label,))]
        self._log(*gone)
        db.execute("DELETE FROM examples WHERE label = ?", (label,))
        if db.execute("DELETE FROM gestures WHERE label = ?", (label,)).rowcount != 1:
            raise self._diverged(f"gesture {label!r}")

    def undo(self, example_id: int, restored: int | None) -> None:
        """Remove learned example ``example_id`` and bring back ``restored``, which it had
        set aside (None: it had set none aside)."""
        db = self._db
        deleted = db.execute(
            "DELETE FROM examples WHERE id = ? AND source = 'learned' AND set_aside_by IS NULL",
            (example_id,),
        ).rowcount
        if deleted != 1:
            raise self._diverged(f"example {example_id}")
        rows = db.execute(
            "SELECT id FROM examples WHERE set_aside_by = ?", (example_id,)
        ).fetchall()
        if [r[0] for r in rows] != ([] if restored is None else [restored]):
            raise self._diverged(f"what example {example_id} had set aside")
        db.execute("UPDATE examples SET set_aside_by = NULL WHERE set_aside_by = ?", (example_id,))
        self._log(example_id, restored)
