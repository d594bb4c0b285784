"""GestureLibrary: the recogniser's memory in SQLite survives, round-trips exactly,
and refuses what is not its own without touching it."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gesturebot.recognition import (
    APPLICATION_ID,
    SCHEMA_VERSION,
    GestureLibrary,
    LibraryError,
    Recognizer,
)
from gesturebot.synthetic import PAPER_GESTURES, perform, random_user

from .test_recognizer import snapshot


def trained(rng, style, **settings) -> Recognizer:
    rec = Recognizer(clock=iter(range(10_000)).__next__, **settings)
    for name in PAPER_GESTURES:
        rec.teach(name, perform(name, rng, style))
    for _ in range(3):
        for name in PAPER_GESTURES:
            rec.recognize(perform(name, rng, style))
    return rec


def test_save_and_load_round_trip_exactly(tmp_path, rng, style):
    rec = trained(rng, style, max_examples=3, band=7)
    path = tmp_path / "memory.db"
    with GestureLibrary.open(path) as lib:
        lib.save(rec)
        assert lib.check() == []
    with GestureLibrary.open(path) as lib:
        loaded = lib.load()
    assert snapshot(loaded) == snapshot(rec)
    assert loaded.settings() == rec.settings()
    for a, b in zip(rec, loaded, strict=True):
        for ea, eb in zip(a.examples, b.examples, strict=True):
            assert ea.created == eb.created and ea.accepted_cost == eb.accepted_cost
            assert ea.sequence.dtype == eb.sequence.dtype == np.float64
    probes = [perform(g, rng, style) for g in PAPER_GESTURES for _ in range(3)]
    for x in probes:
        assert loaded.classify(x) == rec.classify(x)
    # undo works on the loaded copy exactly as on the original, set-aside examples included
    while (a := rec.undo_last_learned()) is not None:
        b = loaded.undo_last_learned()
        assert b is not None and (a.id, a.label) == (b.id, b.label)
        assert snapshot(loaded) == snapshot(rec)
    assert loaded.undo_last_learned() is None


def test_every_example_is_stored_with_label_source_time_and_accepted_cost(tmp_path, rng, style):
    rec = trained(rng, style)
    path = tmp_path / "memory.db"
    with GestureLibrary.open(path) as lib:
        lib.save(rec)
    db = sqlite3.connect(path)
    rows = db.execute("SELECT id, label, source, created, accepted_cost FROM examples").fetchall()
    db.close()
    by_id = {row[0]: row[1:] for row in rows}
    for gesture in rec:
        for e in gesture.examples:
            assert by_id[e.id] == (e.label, e.source, e.created, e.accepted_cost)
    sources = {row[2] for row in rows}
    assert sources == {"demonstration", "learned"}
    assert all((row[4] is None) == (row[2] == "demonstration") for row in rows)


LOAD_AND_CLASSIFY = """
import json, sys
import numpy as np
from gesturebot.recognition import GestureLibrary
with GestureLibrary.open(sys.argv[1], readonly=True) as lib:
    rec = lib.load()
probes = np.load(sys.argv[2])
out = []
for x in probes["inputs"]:
    r = rec.classify(x)
    out.append({"label": r.label, "accepted": r.accepted, "cost": r.cost,
                "costs": dict(r.costs), "nearest": r.nearest.example_id})
print(json.dumps(out))
"""


def test_a_library_reopened_in_a_new_process_gives_identical_decisions(tmp_path, rng, style):
    rec = trained(rng, style)
    path = tmp_path / "memory.db"
    with GestureLibrary.open(path) as lib:
        lib.save(rec)
    # equal-length probes so they fit one .npy array; include rejections (random noise)
    inputs = [perform(g, rng, style)[:35] for g in PAPER_GESTURES for _ in range(4)]
    inputs += [rng.normal(0.0, 0.4, size=(35, 6)) for _ in range(4)]
    np.savez(tmp_path / "probes.npz", inputs=np.stack(inputs))
    script = tmp_path / "child.py"
    script.write_text(LOAD_AND_CLASSIFY)
    proc = subprocess.run(
        [sys.executable, str(script), str(path), str(tmp_path / "probes.npz")],
        capture_output=True, text=True, check=True, timeout=600,
    )  # fmt: skip
    theirs = json.loads(proc.stdout)
    ours = [rec.classify(x) for x in inputs]
    assert len(theirs) == len(ours) == 20
    assert {t["accepted"] for t in theirs} == {True, False}
    for t, o in zip(theirs, ours, strict=True):
        assert t["label"] == o.label and t["accepted"] == o.accepted
        assert t["cost"] == o.cost  # bit-for-bit: JSON round-trips float64 exactly
        assert t["costs"] == dict(o.costs)
        assert t["nearest"] == o.nearest.example_id


# ---------------------------------------------------------------- a bound recogniser
def test_a_bound_recogniser_commits_every_change(tmp_path, rng, style):
    path = tmp_path / "robot.db"
    with Recognizer.open(path, max_examples=3) as rec:
        for name in PAPER_GESTURES[:2]:
            rec.teach(name, perform(name, rng, style))
        for _ in range(4):
            rec.recognize(perform("move_right", rng, style))
        rec.recognize(perform("move_left", rng, style))
        rec.undo_last_learned()
        expected = snapshot(rec)
        # a second reader sees every change at once (each call committed)
        with GestureLibrary.open(path, readonly=True) as other:
            assert snapshot(other.load()) == expected
        rec.forget("move_left")
        expected_after_forget = snapshot(rec)
    with Recognizer.open(path) as again:
        assert snapshot(again) == expected_after_forget
        assert again.max_examples == 3
        assert again.library is not None and again.library.check() == []


def test_opening_with_other_settings_than_stored_is_refused(tmp_path, rng, style):
    path = tmp_path / "robot.db"
    with Recognizer.open(path, band=5) as rec:
        rec.teach("wave", perform("move_right", rng, style))
    with pytest.raises(ValueError, match="band=5"):
        Recognizer.open(path, band=6)
    with Recognizer.open(path, band=5) as rec:  # the same settings are fine
        assert rec.band == 5 and rec.gestures == ("wave",)
    with GestureLibrary.open(path) as lib:  # a snapshot can be re-tuned in memory
        assert lib.load(band=8).band == 8
        assert lib.settings()["band"] == 5


def test_a_failed_write_leaves_memory_and_file_as_they_were(tmp_path, rng, style):
    path = tmp_path / "robot.db"
    with Recognizer.open(path) as rec:
        rec.teach("wave", perform("move_right", rng, style))
    rec = Recognizer.open(path)
    before = snapshot(rec)
    # another connection holds the write lock: our write cannot commit
    blocker = sqlite3.connect(path, isolation_level=None, timeout=0.1)
    blocker.execute("BEGIN EXCLUSIVE")
    rec.library._db.execute("PRAGMA busy_timeout = 50")
    with pytest.raises(LibraryError, match="cannot write"):
        rec.recognize(perform("move_right", rng, style))
    with pytest.raises(LibraryError, match="cannot write"):
        rec.teach("push", perform("move_left", rng, style))
    assert snapshot(rec) == before
    blocker.execute("ROLLBACK")
    blocker.close()
    assert rec.recognize(perform("move_right", rng, style)).learned is not None
    rec.close()
    with GestureLibrary.open(path) as lib:
        assert len(lib.load().examples("wave")) == 2


def test_a_read_only_library_can_be_used_but_not_changed(tmp_path, rng, style):
    path = tmp_path / "robot.db"
    with Recognizer.open(path) as rec:
        rec.teach("wave", perform("move_right", rng, style))
    with Recognizer.open(path, readonly=True) as rec:
        before = snapshot(rec)
        with pytest.raises(LibraryError, match="read-only"):
            rec.recognize(perform("move_right", rng, style))
        assert snapshot(rec) == before
        assert rec.recognize(perform("move_right", rng, style), learn=False).accepted
    with pytest.raises(LibraryError, match="does not exist"):
        GestureLibrary.open(tmp_path / "missing.db", readonly=True)


# ---------------------------------------------------------------- refusing what is not ours
def _digest(path: Path) -> bytes:
    return path.read_bytes()


def test_a_file_that_is_not_sqlite_is_refused_and_not_touched(tmp_path):
    path = tmp_path / "notes.db"
    path.write_bytes(b"these are my notes, not a database\n" * 100)
    before = _digest(path)
    for opener in (GestureLibrary.open, Recognizer.open):
        with pytest.raises(LibraryError, match="not an SQLite database"):
            opener(path)
    assert _digest(path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.db"]


def test_another_sqlite_database_is_refused_and_not_touched(tmp_path):
    path = tmp_path / "other.db"
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE t (x)")
    db.execute("INSERT INTO t VALUES (1)")
    db.commit()
    db.close()
    before = _digest(path)
    with pytest.raises(LibraryError, match="not a gesturebot library"):
        GestureLibrary.open(path)
    assert _digest(path) == before


def test_a_newer_schema_is_refused(tmp_path, rng, style):
    path = tmp_path / "future.db"
    with Recognizer.open(path) as rec:
        rec.teach("wave", perform("move_right", rng, style))
    db = sqlite3.connect(path)
    db.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    db.commit()
    db.close()
    before = _digest(path)
    with pytest.raises(LibraryError, match="newer"):
        GestureLibrary.open(path)
    assert _digest(path) == before


def test_a_damaged_file_is_refused_and_not_overwritten(tmp_path, rng, style):
    path = tmp_path / "damaged.db"
    rec = trained(rng, style)
    with GestureLibrary.open(path) as lib:
        lib.save(rec)
    raw = bytearray(path.read_bytes())
    assert raw[68:72] == APPLICATION_ID.to_bytes(4, "big")  # our mark in the header
    page = int.from_bytes(raw[16:18], "big")
    for k in (1, 2, 3):  # scribble over the headers of the first b-tree pages after the first
        raw[k * page : k * page + 12] = b"\xff" * 12
    path.write_bytes(bytes(raw))
    before = _digest(path)
    with pytest.raises(LibraryError, match=r"damaged|cannot be read"):
        with GestureLibrary.open(path) as lib:
            lib.load()
    assert _digest(path) == before


def test_a_blob_whose_crc_does_not_match_is_detected(tmp_path, rng, style):
    path = tmp_path / "bitrot.db"
    rec = trained(rng, style)
    with GestureLibrary.open(path) as lib:
        lib.save(rec)
    db = sqlite3.connect(path)
    (blob,) = db.execute("SELECT data FROM examples WHERE id = 3").fetchone()
    flipped = bytearray(blob)
    flipped[10] ^= 0x01
    db.execute("UPDATE examples SET data = ? WHERE id = 3", (bytes(flipped),))
    db.commit()
    db.close()
    with GestureLibrary.open(path) as lib:
        assert any("example 3" in p and "CRC" in p for p in lib.check())
        with pytest.raises(LibraryError, match="example 3: CRC mismatch"):
            lib.load()


def test_an_empty_file_becomes_a_new_library(tmp_path, rng, style):
    path = tmp_path / "new.db"
    path.touch()
    with Recognizer.open(path) as rec:
        rec.teach("wave", perform("move_right", rng, style))
    with GestureLibrary.open(path) as lib:
        assert lib.load().gestures == ("wave",)


def test_a_directory_is_refused(tmp_path):
    with pytest.raises(LibraryError, match="not a file"):
        GestureLibrary.open(tmp_path)


def test_integrity_check_finds_a_broken_invariant(tmp_path, rng, style):
    path = tmp_path / "broken.db"
    with GestureLibrary.open(path) as lib:
        lib.save(trained(rng, style))
    db = sqlite3.connect(path)
    db.execute(
        "UPDATE examples SET source = 'learned' WHERE source = 'demonstration' AND label = ?",
        ("move_left",),
    )
    db.commit()
    db.close()
    with GestureLibrary.open(path) as lib:
        assert any("'move_left' has 0 demonstrations" in p for p in lib.check())


def test_a_closed_library_says_so(tmp_path):
    lib = GestureLibrary.open(tmp_path / "x.db")
    lib.close()
    lib.close()  # idempotent
    with pytest.raises(LibraryError, match="closed"):
        lib.load()


def test_no_pickle_anywhere_in_the_file(tmp_path, rng, style):
    path = tmp_path / "memory.db"
    with GestureLibrary.open(path) as lib:
        lib.save(trained(rng, style))
    db = sqlite3.connect(path)
    for (value,) in db.execute("SELECT value FROM meta"):
        json.loads(value)  # settings and counters are JSON text
    for (blob,) in db.execute("SELECT data FROM examples"):
        assert not blob.startswith(b"\x80")  # no pickle protocol header
    db.close()


def test_many_users_libraries_are_independent(tmp_path):
    rng = np.random.default_rng(5)
    paths = []
    for k in range(3):
        style = random_user(rng)
        path = tmp_path / f"user{k}.db"
        with Recognizer.open(path) as rec:
            rec.teach("circle", perform("rotate_in_circle", rng, style))
        paths.append(path)
    loaded = [GestureLibrary.open(p, readonly=True).load() for p in paths]
    seqs = [r.examples("circle")[0].sequence for r in loaded]
    assert not np.array_equal(seqs[0][:10], seqs[1][:10])


# ---------------------------------------------------------------- history and undo on disk
def _fill(rec: Recognizer, rng, style, n: int) -> None:
    for _ in range(n):
        assert rec.recognize(perform("move_right", rng, style)).learned is not None


def test_a_reloaded_library_undoes_through_the_whole_chain_of_replacements(tmp_path, rng, style):
    rec = Recognizer(max_examples=2, clock=lambda: 0.0)
    rec.teach("a", perform("move_right", rng, style))
    _fill(rec, rng, style, 3)  # each learned example displaced the one before it
    path = tmp_path / "m.db"
    with GestureLibrary.open(path) as lib:
        lib.save(rec)
        loaded = lib.load()
    for _ in range(3):
        assert rec.undo_last_learned().id == loaded.undo_last_learned().id
        assert snapshot(loaded) == snapshot(rec)
    assert [e.source for e in loaded.examples("a")] == ["demonstration"]


def test_undo_after_reopening_keeps_the_file_sound(tmp_path, rng, style):
    path = tmp_path / "m.db"
    with Recognizer.open(path, max_examples=2) as rec:
        rec.teach("a", perform("move_right", rng, style))
        _fill(rec, rng, style, 3)
        in_memory = snapshot(rec)
    with Recognizer.open(path) as rec:
        assert snapshot(rec) == in_memory
        rec.undo_last_learned()
        rec.undo_last_learned()
        assert rec.library.check() == []
        expected = snapshot(rec)
    with GestureLibrary.open(path) as lib:
        assert snapshot(lib.load()) == expected


def test_forget_leaves_no_dangling_history(tmp_path, rng, style):
    rec = Recognizer(max_examples=2)
    rec.teach("a", perform("move_right", rng, style))
    rec.teach("b", perform("move_left", rng, style))
    _fill(rec, rng, style, 3)
    rec.forget("a")
    with GestureLibrary.open(tmp_path / "one.db") as lib:
        lib.save(rec)
        assert lib.check() == []
    rec.teach("a", perform("move_right", rng, style))
    with GestureLibrary.open(tmp_path / "two.db") as lib:
        lib.save(rec)
        assert lib.check() == []
        assert snapshot(lib.load()) == snapshot(rec)


def test_load_refuses_frames_whose_shape_breaks_the_library(tmp_path, rng, style):
    path = tmp_path / "m.db"
    with GestureLibrary.open(path) as lib:
        lib.save(trained(rng, style))
    db = sqlite3.connect(path)
    db.execute("UPDATE examples SET frames = frames * 6, dims = 1 WHERE label = 'move_left'")
    db.commit()
    db.close()
    with GestureLibrary.open(path) as lib, pytest.raises(LibraryError, match="different D"):
        lib.load()


def test_load_refuses_a_cap_below_what_the_library_holds(tmp_path, rng, style):
    path = tmp_path / "m.db"
    with GestureLibrary.open(path) as lib:
        lib.save(trained(rng, style))  # 4 examples of each gesture
        with pytest.raises(LibraryError, match="more than max_examples=2"):
            lib.load(max_examples=2)
        assert lib.load(max_examples=4).max_examples == 4


def test_a_foreign_wal_database_is_refused_without_touching_it_or_its_wal(tmp_path):
    path = tmp_path / "other.db"
    writer = sqlite3.connect(path)
    writer.execute("PRAGMA journal_mode = WAL")
    writer.execute("PRAGMA wal_autocheckpoint = 0")
    writer.execute("CREATE TABLE t (x)")
    writer.executemany("INSERT INTO t VALUES (?)", [(i,) for i in range(100)])
    writer.commit()
    wal = path.with_name(path.name + "-wal")
    before = (path.read_bytes(), wal.read_bytes())
    for readonly in (False, True):
        with pytest.raises(LibraryError, match="not a gesturebot library"):
            GestureLibrary.open(path, readonly=readonly)
    assert (path.read_bytes(), wal.read_bytes()) == before
    writer.close()


def test_a_rule_object_can_be_passed_when_opening(tmp_path, rng, style):
    from gesturebot.recognition import PaperRule

    path = tmp_path / "m.db"
    with Recognizer.open(path, rule=PaperRule(0.8)) as rec:
        rec.teach("a", perform("move_right", rng, style))
    with Recognizer.open(path, rule=PaperRule(0.8)) as rec:
        assert rec.rule.params() == {"bound": 0.8}
    with pytest.raises(ValueError, match="rule_params"):
        Recognizer.open(path, rule=PaperRule(0.9))


def _reload(path) -> Recognizer:
    with GestureLibrary.open(path) as lib:
        return lib.load()


def _rows(path) -> list[tuple[int, str, int | None]]:
    db = sqlite3.connect(path)
    try:
        return db.execute("SELECT id, source, set_aside_by FROM examples ORDER BY id").fetchall()
    finally:
        db.close()


@pytest.mark.parametrize("cap", [0, 3, None])
def test_history_is_capped_per_gesture_in_memory_and_on_disk(tmp_path, rng, cap):
    """Months of learning keep memory and the file bounded: at most max_examples +
    max_history examples per gesture; undo walks back through what the cap kept."""
    path = tmp_path / "memory.db"
    rec = Recognizer.open(path, max_examples=2, max_history=cap, clock=lambda: 0.0)
    walk = lambda n: np.cumsum(rng.normal(0, 0.05, (n, 6)), axis=0)  # noqa: E731
    rec.teach("a", walk(30))
    rec.teach("b", walk(30))
    learned = [rec.learn("a", walk(30), cost=0.5).example_id for _ in range(20)]
    rec.learn("b", walk(30), cost=0.5)
    kept = 20 - 1 if cap is None else min(cap, 20 - 1)
    assert rec.history == {"a": kept, "b": 0}
    rows = _rows(path)
    a_rows = [r for r in rows if r[0] == 1 or r[0] in learned]
    assert len(a_rows) == 1 + 1 + kept  # demonstration, the active learned one, history
    history_ids = sorted(r[0] for r in a_rows if r[2] is not None)
    assert history_ids == learned[19 - kept : 19]  # the newest set-aside ones survive
    assert rec.library.check() == []
    loaded = _reload(path)
    assert snapshot(loaded) == snapshot(rec) and loaded.history == rec.history
    assert loaded.settings()["max_history"] == cap
    # undo: the newest learned input first ("b"'s), then "a"'s, restoring the set-aside
    # examples while history lasts, then removing without restoring
    assert rec.undo_last_learned().label == "b"
    for step in range(kept + 1):
        assert rec.undo_last_learned().label == "a"
        left = [e.id for e in rec.examples("a")]
        assert left == ([1, learned[18 - step]] if step < kept else [1])
        assert snapshot(_reload(path)) == snapshot(rec)
    assert rec.undo_last_learned() is None
    rec.close()


def test_history_cap_is_validated_and_kept_with_the_library(tmp_path):
    for bad in (-1, 1.5, True, "3"):
        with pytest.raises(ValueError, match="max_history"):
            Recognizer(max_history=bad)
    path = tmp_path / "memory.db"
    Recognizer.open(path, max_history=3).close()
    with pytest.raises(ValueError, match="max_history"):
        Recognizer.open(path, max_history=5)
    rec = Recognizer.open(path)
    assert rec.settings()["max_history"] == 3
    rec.close()


_WITHOUT_FCNTL = r"""
import builtins, pathlib, sys
import numpy as np
real = builtins.__import__
def no_fcntl(name, *args, **kwargs):  # as on Windows
    if name == "fcntl":
        raise ImportError("no fcntl here")
    return real(name, *args, **kwargs)
builtins.__import__ = no_fcntl
from gesturebot.recognition import Recognizer, writers
assert not writers.SUPPORTED
with Recognizer.open(pathlib.Path(sys.argv[1])) as rec:
    rec.teach("a", np.cumsum(np.full((20, 6), 0.01), axis=0))
    rec.learn("a", np.cumsum(np.full((25, 6), 0.02), axis=0))
    print(rec.library.last_ticket, len(rec.examples("a")))
"""


def test_without_fcntl_the_library_works_without_the_writers_queue(tmp_path):
    """Where fcntl is missing (Windows) the recogniser still imports and writes: writers
    wait on SQLite's busy wait alone (docs/recognition.md)."""
    r = subprocess.run([sys.executable, "-c", _WITHOUT_FCNTL, str(tmp_path / "m.db")],
                       capture_output=True, text=True, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["None", "2"]
    assert not (tmp_path / "m.db-writers").exists()
