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
The schema is documented in docs/recognition.md.
"""

from __future__ import annotations

import json
import os
import sqlite3
import threading
import zlib
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from .recognizer import Example, Recognizer, merge_settings

__all__ = ["APPLICATION_ID", "SCHEMA_VERSION", "GestureLibrary", "LibraryError"]

#: ``PRAGMA application_id`` of a gesturebot library: the bytes "GBOT".
APPLICATION_ID = 0x47424F54
#: Version of the schema this code reads and writes.
SCHEMA_VERSION = 1
_SQLITE_HEADER = b"SQLite format 3\x00"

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


class LibraryError(Exception):
    """A gesture library cannot be opened, read or written; the message says why."""


def _encode(sequence: np.ndarray) -> bytes:
    return np.ascontiguousarray(sequence, dtype="<f8").tobytes()


class GestureLibrary:
    """A gesture memory in an SQLite file. Open with :meth:`open`; use as a context manager.

    :meth:`save` writes a snapshot of a :class:`Recognizer` (replacing what the file held);
    :meth:`load` builds a recogniser from the file. :meth:`Recognizer.open` gives a
    recogniser *bound* to a library, whose every change is committed before it returns.
    """

    def __init__(self, connection: sqlite3.Connection, path: Path, readonly: bool) -> None:
        # Use GestureLibrary.open(); this only wraps an already-checked connection.
        self._db: sqlite3.Connection | None = connection
        self.path = path
        self.readonly = readonly
        self._write_lock = threading.RLock()

    # ------------------------------------------------------------------ opening
    @classmethod
    def open(cls, path: str | os.PathLike[str], *, readonly: bool = False) -> GestureLibrary:
        """Open the library at ``path``, creating it (unless ``readonly``) if absent.

        Raises :class:`LibraryError` when the file is not a gesturebot library, is
        damaged, was written by a newer schema, or cannot be created. A refused file is
        left untouched: nothing is written before these checks pass.
        """
        path = Path(path)
        exists = path.exists()
        if exists and not path.is_file():
            raise LibraryError(f"{path} is not a file")
        if not exists and readonly:
            raise LibraryError(f"{path} does not exist")
        if exists and path.stat().st_size > 0:
            cls._check_header(path)
        try:
            if readonly:
                uri = f"{path.resolve().as_uri()}?mode=ro"
                db = sqlite3.connect(uri, uri=True, isolation_level=None, timeout=10.0,
                                     check_same_thread=False)  # fmt: skip
            else:
                # any thread may use the library (a robot's node ticks in ROS's threads);
                # writes are serialised by self._write_lock
                db = sqlite3.connect(path, isolation_level=None, timeout=10.0,
                                     check_same_thread=False)  # fmt: skip
        except sqlite3.Error as exc:
            raise LibraryError(f"cannot open {path}: {exc}") from None
        library = cls(db, path, readonly)
        try:
            db.execute("PRAGMA foreign_keys = ON")
            is_library = library._inspect()
            if not readonly:
                db.execute("PRAGMA synchronous = FULL")
                if not is_library:
                    library._create_schema()
        except sqlite3.DatabaseError as exc:
            db.close()
            raise LibraryError(
                f"{path} is damaged or not a database ({exc}); it was not modified"
            ) from None
        except BaseException:
            db.close()
            raise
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
        check = db.execute("PRAGMA quick_check").fetchall()
        if check != [("ok",)]:
            problems = "; ".join(row[0] for row in check[:3])
            raise LibraryError(f"{path} is damaged ({problems}); it was not modified")
        return True

    def _create_schema(self) -> None:
        with self._transaction() as db:
            for statement in _SCHEMA.split(";"):
                if statement.strip():
                    db.execute(statement)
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
                    db.execute("COMMIT")

    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        with self._write_lock:
            with self._transaction_unlocked() as db:
                yield db

    @contextmanager
    def _transaction_unlocked(self) -> Iterator[sqlite3.Connection]:
        if self.readonly:
            raise LibraryError(f"the library {self.path} was opened read-only")
        db = self._conn
        try:
            db.execute("BEGIN IMMEDIATE")
        except sqlite3.Error as exc:
            raise LibraryError(f"cannot write {self.path}: {exc}") from None
        try:
            yield db
            db.execute("COMMIT")
        except sqlite3.Error as exc:
            if db.in_transaction:
                db.execute("ROLLBACK")
            raise LibraryError(f"cannot write {self.path}: {exc}; nothing was changed") from None
        except BaseException:
            if db.in_transaction:
                db.execute("ROLLBACK")
            raise

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._db is not None:
            self._db.close()
            self._db = None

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
        except (sqlite3.Error, json.JSONDecodeError) as exc:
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
        return problems

    # ------------------------------------------------------------------ snapshot
    def save(self, recognizer: Recognizer) -> None:
        """Replace the file's content with ``recognizer``'s settings and memory, atomically."""
        if recognizer.library is self:
            return  # a bound recogniser is already on disk
        with self._transaction() as db:
            self._write_snapshot(db, recognizer)

    def _initialise(self, recognizer: Recognizer) -> bool:
        """Save ``recognizer`` if the file holds none yet, in one transaction; True if saved."""
        with self._transaction() as db:
            if db.execute("SELECT 1 FROM meta WHERE key = 'settings'").fetchone() is not None:
                return False  # another process initialised it first
            self._write_snapshot(db, recognizer)
            return True

    def _write_snapshot(self, db: sqlite3.Connection, recognizer: Recognizer) -> None:
        db.execute("DELETE FROM examples")
        db.execute("DELETE FROM gestures")
        db.execute("DELETE FROM meta")
        self._put_meta(db, "settings", recognizer.settings())
        self._put_meta(db, "next_id", recognizer._next_id)
        for position, label in enumerate(recognizer.gestures):
            db.execute("INSERT INTO gestures VALUES (?, ?)", (label, position))
            for example in recognizer.examples(label):
                self._insert(db, example)
        for by, example in recognizer._set_aside.items():
            self._insert(db, example, set_aside_by=by)

    def load(self, **overrides: Any) -> Recognizer:
        """Build a recogniser (not bound to the file) from the stored settings and memory.

        ``overrides`` replace stored settings for this recogniser only (e.g. ``rule=`` for
        a rule whose name is not registered in this process).
        """
        with self._snapshot():  # settings, check and examples from one state of the file
            return self._load(overrides)

    def _load(self, overrides: dict[str, Any]) -> Recognizer:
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
        except sqlite3.Error as exc:
            raise LibraryError(f"{self.path} cannot be read: {exc}") from None
        by_id: dict[int, Example] = {}
        pending: list[tuple[int, int]] = []
        for ex_id, label, source, created, cost, frames, dims, data, crc, by in rows:
            if len(data) != frames * dims * 8 or zlib.crc32(data) != crc:
                raise LibraryError(
                    f"{self.path}: example {ex_id} is damaged (size or CRC); not loaded"
                )
            seq = np.frombuffer(data, dtype="<f8").reshape(frames, dims).astype(np.float64)
            example = Example(ex_id, label, seq, source, created, cost)
            by_id[ex_id] = example
            if by is None:
                active.append(example)
            else:
                pending.append((by, ex_id))
        for by, ex_id in pending:
            set_aside[by] = by_id[ex_id]  # check() has made sure `by` exists
        try:
            recognizer._restore(active, set_aside, next_id)
        except ValueError as exc:
            raise LibraryError(f"{self.path}: {exc}") from None
        return recognizer

    # ------------------------------------------------------------------ write-through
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

    def _expect_next_id(self, db: sqlite3.Connection, expected: int) -> None:
        row = db.execute("SELECT value FROM meta WHERE key = 'next_id'").fetchone()
        if row is None or json.loads(row[0]) != expected:
            raise self._diverged("its example counter")

    def _diverged(self, what: str) -> LibraryError:
        return LibraryError(
            f"{self.path} no longer matches this recogniser's memory ({what} differs; was "
            "it changed by another process?); nothing was changed: reopen the library"
        )

    def _write_teach(self, example: Example, position: int, next_id: int) -> None:
        with self._transaction() as db:
            self._expect_next_id(db, example.id)
            top = db.execute("SELECT coalesce(max(position) + 1, 0) FROM gestures").fetchone()[0]
            db.execute("INSERT INTO gestures VALUES (?, ?)", (example.label, max(top, position)))
            self._insert(db, example)
            self._put_meta(db, "next_id", next_id)

    def _write_learned(self, example: Example, set_aside: int | None, next_id: int,
                       expired: Sequence[int] = (), keep: bool = True) -> None:  # fmt: skip
        """Add a learned example, mark the one it replaced as set aside (``keep``; else
        delete it), and delete the set-aside examples ``expired`` by the history cap: one
        transaction."""
        with self._transaction() as db:
            self._expect_next_id(db, example.id)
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
            self._insert(db, example)
            self._put_meta(db, "next_id", next_id)

    def _write_forget(self, label: str) -> None:
        with self._transaction() as db:
            db.execute("DELETE FROM examples WHERE label = ?", (label,))
            if db.execute("DELETE FROM gestures WHERE label = ?", (label,)).rowcount != 1:
                raise self._diverged(f"gesture {label!r}")

    def _write_undo(self, example_id: int, restored: int | None) -> None:
        with self._transaction() as db:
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
            db.execute(
                "UPDATE examples SET set_aside_by = NULL WHERE set_aside_by = ?", (example_id,)
            )
