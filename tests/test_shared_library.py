"""One gesture library shared by several recognisers (processes, or connections in one
process): each takes in the others' changes, no write is refused for being late, writers
take turns first come, first served, and a writer that cannot get a turn says so and
changes nothing. (The multi-process contention tests are in test_reliability.py.)"""

from __future__ import annotations

import contextlib
import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from unittest.mock import patch

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gesturebot.recognition import (
    GestureLibrary,
    LibraryError,
    LibraryLockedError,
    Recognizer,
    writers,
)
from gesturebot.recognition import library as library_module
from gesturebot.synthetic import perform

pytestmark = pytest.mark.skipif(not writers.SUPPORTED, reason="needs Linux's OFD locks")


def _walk(seed: int, n: int = 30, d: int = 6) -> np.ndarray:
    return np.cumsum(np.random.default_rng(seed).normal(0.0, 0.05, (n, d)), axis=0)


def state(rec: Recognizer):
    """What a recogniser holds: gestures in order with their examples (id, source, frames),
    the set-aside history (replacer id -> id) and the next id."""
    gestures = [
        (g.label, [(e.id, e.source, e.sequence.tobytes()) for e in g.examples]) for g in rec
    ]
    return gestures, {k: e.id for k, e in rec._set_aside.items()}, rec._next_id


def file_state(path):
    with GestureLibrary.open(path, readonly=True) as lib:
        assert lib.check() == []
        return state(lib.load())


def test_a_second_recogniser_takes_in_the_first_ones_changes_instead_of_being_refused(
    tmp_path, rng, style
):
    path = tmp_path / "m.db"
    first = Recognizer.open(path)
    first.teach("a", perform("move_right", rng, style))
    second = Recognizer.open(path)
    assert first.recognize(perform("move_right", rng, style)).learned is not None
    first.teach("b", perform("move_left", rng, style))
    assert second.gestures == ("a",)  # nothing read until it decides, changes or refreshes
    r = second.recognize(perform("move_left", rng, style))
    assert r.label == "b" and r.learned is not None  # it saw "b", and its write went through
    assert second.refresh() is False  # nothing new since its own write
    assert first.refresh() is True
    assert state(first) == state(second) == file_state(path)
    assert [len(second.examples(g)) for g in ("a", "b")] == [2, 2]
    first.close()
    second.close()


def test_two_recognisers_share_a_library_made_before_its_newest_settings(tmp_path, rng, style):
    """A library written by older code lacks the settings added since (count_correction,
    learn_margin): they are at the defaults it was used with, so two processes still take
    in each other's changes."""
    import json

    path = tmp_path / "old.db"
    with Recognizer.open(path) as rec:
        rec.teach("a", perform("move_right", rng, style))
    with sqlite3.connect(path) as db:
        stored = json.loads(db.execute("SELECT value FROM meta WHERE key = 'settings'")
                            .fetchone()[0])  # fmt: skip
        for newer in ("count_correction", "learn_margin"):
            del stored[newer]
        db.execute("UPDATE meta SET value = ? WHERE key = 'settings'", (json.dumps(stored),))
    first, second = Recognizer.open(path), Recognizer.open(path)
    first.teach("b", perform("move_left", rng, style))
    assert second.refresh() is True and second.gestures == ("a", "b")
    second.teach("c", perform("rotate_in_circle", rng, style))
    assert first.refresh() is True and state(first) == state(second)
    first.close()
    second.close()


def test_a_write_after_another_recogniser_forgot_or_undid_is_made_on_what_the_file_holds(
    tmp_path, rng, style
):
    path = tmp_path / "m.db"
    with Recognizer.open(path) as one, Recognizer.open(path) as two:
        one.teach("a", perform("move_right", rng, style))
        one.teach("b", perform("move_left", rng, style))
        for _ in range(3):
            one.learn("a", perform("move_right", rng, style), cost=0.5)
        two.refresh()
        assert one.undo_last_learned() is not None
        one.forget("b")
        # two still holds "b" and the undone example; its write is made on the file's state
        assert "b" in two.gestures and len(two.examples("a")) == 4
        two.learn("a", perform("move_right", rng, style), cost=0.5)
        assert two.gestures == ("a",) and len(two.examples("a")) == 4
        with pytest.raises(KeyError, match="b"):
            two.learn("b", perform("move_left", rng, style))  # forgotten by the other
        assert one.refresh()
        assert state(one) == state(two) == file_state(path)


def test_a_gesture_forgotten_between_decision_and_learning_is_acted_on_not_learned(
    tmp_path, rng, style
):
    path = tmp_path / "m.db"
    with Recognizer.open(path) as one, Recognizer.open(path) as two:
        one.teach("a", perform("move_right", rng, style))
        two.refresh()
        real_classify = two.classify

        def classify_then_other_forgets(x):
            result = real_classify(x)
            one.forget("a")  # lands after the decision, before the learning write
            return result

        two.classify = classify_then_other_forgets
        r = two.recognize(perform("move_right", rng, style))
        assert r.accepted and r.label == "a" and r.learned is None
        assert two.gestures == () and file_state(path)[0] == []


def test_a_read_only_recogniser_sees_what_a_writer_teaches(tmp_path, rng, style):
    path = tmp_path / "m.db"
    with Recognizer.open(path) as teacher:
        teacher.teach("a", perform("move_right", rng, style))
        with Recognizer.open(path, readonly=True) as robot:
            teacher.teach("b", perform("move_left", rng, style))
            assert robot.classify(perform("move_left", rng, style)).label == "b"
            assert robot.gestures == ("a", "b")


def test_a_library_replaced_with_other_settings_is_refused_until_reopened(tmp_path, rng, style):
    path = tmp_path / "m.db"
    rec = Recognizer.open(path)
    rec.teach("a", perform("move_right", rng, style))
    before = state(rec)
    other = Recognizer(band=3)
    other.teach("z", perform("move_left", rng, style))
    with GestureLibrary.open(path) as lib:
        lib.save(other)
    with pytest.raises(LibraryError, match=r"other settings.*band"):
        rec.teach("b", perform("move_left", rng, style))
    assert state(rec) == before
    rec.close()
    with Recognizer.open(path) as again:
        assert again.gestures == ("z",) and again.band == 3


def test_a_library_replaced_with_the_same_settings_is_taken_in_whole(tmp_path, rng, style):
    path = tmp_path / "m.db"
    with Recognizer.open(path) as rec:
        rec.teach("a", perform("move_right", rng, style))
        other = Recognizer()
        other.teach("z", perform("move_left", rng, style))
        other.learn("z", perform("move_left", rng, style), cost=0.5)
        with GestureLibrary.open(path) as lib:
            lib.save(other)
        assert rec.refresh()
        assert state(rec) == state(other) == file_state(path)


# ---------------------------------------------------------------- reading only what changed
def _statements(rec: Recognizer) -> list[str]:
    seen: list[str] = []
    rec.library._db.set_trace_callback(seen.append)
    return seen


def test_taking_in_a_change_reads_only_the_examples_it_touched(tmp_path):
    path = tmp_path / "m.db"
    with Recognizer.open(path, max_history=None) as one, Recognizer.open(path) as two:
        for g in range(4):
            one.teach(f"g{g}", _walk(g))
        for k in range(200):
            one.learn(f"g{k % 4}", _walk(100 + k), cost=0.5)
        two.refresh()
        seen = _statements(two)
        one.learn("g1", _walk(999), cost=0.5)  # sets one example aside, adds one
        assert two.refresh()
        reads = [q for q in seen if "FROM examples" in q]
        assert reads and all("WHERE id IN (" in q for q in reads), reads
        fetched = [q for q in reads if " data" in q]
        assert len(fetched) == 1 and fetched[0].count(",") <= 4  # one new example's frames
        assert state(two) == state(one) == file_state(path)


def test_a_recogniser_behind_a_pruned_log_reads_the_whole_table(tmp_path):
    path = tmp_path / "m.db"
    with patch.object(library_module, "CHANGES_KEPT", 3):
        with Recognizer.open(path) as one, Recognizer.open(path) as two:
            one.teach("a", _walk(0))
            two.refresh()
            for k in range(6):
                one.learn("a", _walk(1 + k), cost=0.5)
            seen = _statements(two)
            assert two.refresh()
            assert any("FROM examples ORDER BY id" in q for q in seen)
            assert state(two) == state(one) == file_state(path)


def test_a_library_of_schema_1_is_read_and_upgraded_by_its_first_write(tmp_path, rng, style):
    path = tmp_path / "old.db"
    with Recognizer.open(path) as rec:
        rec.teach("a", perform("move_right", rng, style))
    db = sqlite3.connect(path, isolation_level=None)
    db.execute("DROP TABLE changes")  # as gesturebot wrote it before the change log
    db.execute("PRAGMA user_version = 1")
    db.close()
    with Recognizer.open(path, readonly=True) as reader, Recognizer.open(path) as writer:
        assert reader.gestures == ("a",)
        writer.teach("b", perform("move_left", rng, style))  # upgrades the file
        assert reader.refresh() and reader.gestures == ("a", "b")
        writer.learn("b", perform("move_left", rng, style), cost=0.5)
        assert reader.refresh() and state(reader) == state(writer)
    db = sqlite3.connect(path)
    assert db.execute("PRAGMA user_version").fetchone()[0] == library_module.SCHEMA_VERSION
    db.close()
    assert file_state(path)[0][1][0] == "b"


# ---------------------------------------------------------------- locks and bounds
def test_a_foreign_writer_holding_the_file_gives_a_clear_error_and_changes_nothing(
    tmp_path, rng, style
):
    path = tmp_path / "m.db"
    with Recognizer.open(path) as setup:
        setup.teach("a", perform("move_right", rng, style))
    rec = Recognizer.open(path, write_timeout=0.2)
    before, file_before = state(rec), file_state(path)
    blocker = sqlite3.connect(path, isolation_level=None)  # the sqlite3 shell, say
    blocker.execute("BEGIN IMMEDIATE")
    for change in (
        lambda: rec.learn("a", perform("move_right", rng, style)),
        lambda: rec.teach("b", perform("move_left", rng, style)),
        lambda: rec.forget("a"),
    ):
        with pytest.raises(LibraryLockedError, match=r"locked by another process.*nothing was"):
            change()
        assert state(rec) == before
    # decisions go on from what is held while the file is locked
    assert rec.classify(perform("move_right", rng, style)).label == "a"
    blocker.execute("ROLLBACK")
    blocker.close()
    assert file_state(path) == file_before
    assert rec.learn("a", perform("move_right", rng, style)) is not None
    rec.close()


def test_a_queued_writer_that_keeps_its_turn_gives_a_clear_error_and_changes_nothing(
    tmp_path, rng, style
):
    path = tmp_path / "m.db"
    rec = Recognizer.open(path, write_timeout=0.2)
    rec.teach("a", perform("move_right", rng, style))
    before = state(rec)
    holder = writers.WriterQueue(path)
    with holder.turn(time.monotonic() + 5):
        with pytest.raises(LibraryLockedError, match="no turn came"):
            rec.learn("a", perform("move_right", rng, style))
        assert state(rec) == before
    holder.close()
    assert rec.learn("a", perform("move_right", rng, style)) is not None
    rec.close()


def test_a_writer_killed_holding_its_turn_does_not_block_the_others(tmp_path, rng, style):
    path = tmp_path / "m.db"
    with Recognizer.open(path) as rec:
        rec.teach("a", perform("move_right", rng, style))
    child = subprocess.Popen(
        [sys.executable, "-c",
         "import sys, time; from pathlib import Path\n"
         "from gesturebot.recognition.writers import WriterQueue\n"
         "q = WriterQueue(Path(sys.argv[1]))\n"
         "with q.turn(time.monotonic() + 5):\n"
         "    print(q.last_ticket, flush=True); time.sleep(600)\n",
         str(path)],
        stdout=subprocess.PIPE, text=True)  # fmt: skip
    try:
        dead_ticket = int(child.stdout.readline())
        child.send_signal(signal.SIGKILL)
        child.wait()
    finally:
        child.kill()
        child.stdout.close()
    # the dead writer's ticket is being served and its lock is gone: it is skipped
    with Recognizer.open(path, write_timeout=5) as rec:
        assert rec.learn("a", perform("move_right", rng, style)) is not None
        assert rec.library.last_ticket > dead_ticket


def test_turns_are_served_in_the_order_they_were_asked_for(tmp_path):
    path = tmp_path / "m.db"
    path.touch()
    first = writers.WriterQueue(path)
    served: list[str] = []
    queues = {name: writers.WriterQueue(path) for name in ("b", "c", "d")}

    def wait_turn(name: str) -> None:
        with queues[name].turn(time.monotonic() + 60):
            served.append(name)

    threads = []
    with first.turn(time.monotonic() + 5):
        for expected_ticket, name in enumerate(("d", "b", "c"), start=1):
            t = threading.Thread(target=wait_turn, args=(name,))
            t.start()
            threads.append(t)
            while queues[name].last_ticket != expected_ticket:  # its ticket is taken
                time.sleep(0.001)
    for t in threads:
        t.join()
    assert served == ["d", "b", "c"]
    for q in (first, *queues.values()):
        q.close()


def test_a_folder_that_cannot_hold_the_queue_file_gives_a_clear_error(tmp_path, rng, style):
    path = tmp_path / "m.db"
    with Recognizer.open(path) as rec:
        rec.teach("a", perform("move_right", rng, style))
        before = state(rec)
        rec.library._queue = None  # as on the first write
        writers.queue_path(path).unlink()
        writers.queue_path(path).mkdir()  # the name is taken by something not a file
        with pytest.raises(LibraryError, match="cannot write"):
            rec.learn("a", perform("move_right", rng, style))
        assert state(rec) == before


def test_a_commit_refused_by_a_reader_hides_no_later_write_of_another(tmp_path, rng, style):
    path = tmp_path / "m.db"
    with Recognizer.open(path) as setup:
        setup.teach("a", perform("move_right", rng, style))
    rec = Recognizer.open(path, write_timeout=0.3)
    before = state(rec)
    reader = sqlite3.connect(path, isolation_level=None)  # holds a read lock: no COMMIT
    reader.execute("BEGIN")
    reader.execute("SELECT count(*) FROM examples").fetchone()
    with pytest.raises(LibraryLockedError, match="locked by another process"):
        rec.learn("a", perform("move_right", rng, style))  # its COMMIT waits, then gives up
    assert state(rec) == before
    reader.execute("COMMIT")
    reader.close()
    with Recognizer.open(path) as other:  # writes the log entries the failed write had used
        other.learn("a", perform("move_right", rng, style), cost=0.5)
        other.teach("b", perform("move_left", rng, style))
    assert rec.refresh()
    assert state(rec) == file_state(path) and rec.gestures == ("a", "b")
    rec.close()


def test_a_change_made_outside_the_log_is_still_taken_in(tmp_path, rng, style):
    path = tmp_path / "m.db"
    with Recognizer.open(path) as rec:
        rec.teach("a", perform("move_right", rng, style))
        learned = rec.learn("a", perform("move_right", rng, style), cost=0.5)
        rec.learn("a", perform("move_right", rng, style), cost=0.5)
        shell = sqlite3.connect(path, isolation_level=None)  # the sqlite3 shell, say
        shell.execute("DELETE FROM examples WHERE id = ?", (learned.example_id,))
        shell.close()
        assert rec.refresh()
        assert state(rec) == file_state(path) and len(rec.examples("a")) == 2


def test_memory_that_failed_to_take_a_committed_change_is_read_back(tmp_path, rng, style):
    path = tmp_path / "m.db"
    with Recognizer.open(path) as rec:
        rec.teach("a", perform("move_right", rng, style))
        real_add = rec._store_add

        def failing_add(example):
            raise MemoryError("no room")

        rec._store_add = failing_add
        with pytest.raises(MemoryError):
            rec.learn("a", perform("move_right", rng, style), cost=0.5)  # on disk, not in memory
        rec._store_add = real_add
        assert rec.refresh()
        assert state(rec) == file_state(path) and len(rec.examples("a")) == 2
        assert rec.classify(perform("move_right", rng, style)).label == "a"


def test_an_interrupt_while_a_turn_is_handed_on_gives_the_turn_up(tmp_path, rng, style):
    path = tmp_path / "m.db"
    with Recognizer.open(path) as rec:
        rec.teach("a", perform("move_right", rng, style))
        queue = rec.library._queue
        real = queue._counters
        calls = []

        def interrupted_on_release(deadline):
            calls.append(deadline)
            if len(calls) == 3:  # take a ticket, see it served, hand it on: interrupted
                raise KeyboardInterrupt
            return real(deadline)

        queue._counters = interrupted_on_release
        with pytest.raises(KeyboardInterrupt):
            rec.learn("a", perform("move_right", rng, style), cost=0.5)  # committed
        queue._counters = real
        other = writers.WriterQueue(path)
        with other.turn(time.monotonic() + 2):  # the interrupted ticket was given up
            pass
        other.close()
        assert rec.refresh()  # the committed example is read back into memory
        assert state(rec) == file_state(path) and len(rec.examples("a")) == 2


_FORKED_HOLDER = """
import os, sys, time
from pathlib import Path
from gesturebot.recognition.writers import WriterQueue
q = WriterQueue(Path(sys.argv[1]))
with q.turn(time.monotonic() + 5):
    if os.fork() == 0:  # a child that lives on after the parent dies
        print("child", q._fd is None, flush=True)
        time.sleep(60)
        os._exit(0)
    time.sleep(0.2)
    print("holding", flush=True)
    time.sleep(60)
"""


def test_a_writer_killed_holding_its_turn_is_skipped_though_its_forked_child_lives(
    tmp_path, rng, style
):
    path = tmp_path / "m.db"
    with Recognizer.open(path) as rec:
        rec.teach("a", perform("move_right", rng, style))
    proc = subprocess.Popen([sys.executable, "-c", _FORKED_HOLDER, str(path)],
                            stdout=subprocess.PIPE, text=True)  # fmt: skip
    child_pid = None
    try:
        lines = {proc.stdout.readline().split()[0] for _ in range(2)}
        assert lines == {"child", "holding"}
        child_pid = int(subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True,
                                       text=True).stdout.split()[0])  # fmt: skip
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        with Recognizer.open(path, write_timeout=5) as rec:  # the child still runs
            assert rec.learn("a", perform("move_right", rng, style)) is not None
    finally:
        proc.kill()
        proc.wait()
        proc.stdout.close()
        if child_pid is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(child_pid, signal.SIGKILL)


_TRY_WRITE = """
import sqlite3, sys
db = sqlite3.connect(sys.argv[1], isolation_level=None, timeout=0)
try:
    db.execute("BEGIN IMMEDIATE")
    print("got the write lock")
except sqlite3.OperationalError as exc:
    print("refused:", exc)
"""


def test_opening_the_library_again_in_a_process_keeps_its_write_lock(tmp_path, rng, style):
    """Reading a file's header through a descriptor of its own and closing it would drop
    every POSIX lock the process holds on it, SQLite's among them: another process could
    then write in the middle of this one's transaction."""
    path = tmp_path / "m.db"
    with Recognizer.open(path) as rec:
        rec.teach("a", perform("move_right", rng, style))
        with rec.library._transaction():  # this process holds the write lock
            with GestureLibrary.open(path, readonly=True) as again:
                assert again.load().gestures == ("a",)
            out = subprocess.run([sys.executable, "-c", _TRY_WRITE, str(path)],
                                 capture_output=True, text=True).stdout  # fmt: skip
        assert out.startswith("refused:") and "locked" in out, out


def test_a_library_created_by_another_process_meanwhile_is_not_created_again(tmp_path):
    path = tmp_path / "m.db"
    with GestureLibrary.open(path) as lib:
        lib._create_schema()  # as when another process created it after our look
        assert lib.check() == [] and lib.is_empty()


def test_a_recogniser_behind_another_that_changed_the_features_width_catches_up_first(
    tmp_path,
):
    path = tmp_path / "m.db"
    with Recognizer.open(path) as one, Recognizer.open(path) as two:
        one.teach("six", _walk(0, d=6))
        two.refresh()
        one.forget("six")
        one.teach("four", _walk(1, d=4))
        two.teach("four_too", _walk(2, d=4))  # D 4 is right once it has caught up
        assert two.gestures == ("four", "four_too")
        with pytest.raises(ValueError, match=r"6|4"):
            two.learn("four", _walk(3, d=6))


def test_options_not_stored_with_the_memory_hold_for_an_existing_library(tmp_path):
    path = tmp_path / "m.db"
    with Recognizer.open(path) as rec:
        rec.teach("a", _walk(0))
    with Recognizer.open(path, pruning=True, exact_costs=True, clock=lambda: 5.0) as rec:
        assert (rec._pruning, rec._exact_costs) == (True, True)
        assert rec.learn("a", _walk(1)) is not None
        assert rec.examples("a")[-1].created == 5.0


def test_write_timeout_must_be_a_positive_number(tmp_path):
    for bad in (0, -1, float("nan"), float("inf"), True, "10"):
        with pytest.raises(ValueError, match="write_timeout"):
            GestureLibrary.open(tmp_path / "m.db", write_timeout=bad)


# ---------------------------------------------------------------- any interleaving
_OPS = st.lists(
    st.tuples(
        st.integers(0, 2),  # which recogniser
        st.sampled_from(
            ["teach", "learn", "learn", "learn", "forget", "undo", "undo", "recognize"]
        ),  # which operation
        st.integers(0, 2),  # which gesture
        st.integers(0, 10_000),  # data seed
    ),
    min_size=1,
    max_size=25,
)


@settings(max_examples=60)
@given(ops=_OPS, kept=st.sampled_from([library_module.CHANGES_KEPT, 2]))
def test_any_interleaving_of_changes_leaves_every_recogniser_holding_the_file(
    tmp_path_factory, ops, kept
):
    """Three recognisers on one file, changes in any order from any of them: every change
    either lands on what the file holds or fails as it would alone (a known label taught
    again, an unknown one learned), and after a refresh all three hold exactly the file —
    through the change log, or (``kept`` 2: the log pruned past them) the whole table."""
    path = tmp_path_factory.mktemp("shared") / "m.db"
    with patch.object(library_module, "CHANGES_KEPT", kept):
        _interleave(path, ops)


def _interleave(path, ops) -> None:
    # a small cap and history: examples are set aside, restored and expired early
    # pruning: search the engine's store, which taking in keeps in step
    recs = [Recognizer.open(path, max_examples=2, max_history=2, pruning=True) for _ in range(3)]
    try:
        for who, op, g, seed in ops:
            rec, label = recs[who], f"g{g}"
            x = _walk(seed, n=20 + seed % 20)
            try:
                if op == "teach":
                    rec.teach(label, x)
                elif op == "learn":
                    rec.learn(label, x, cost=0.5)
                elif op == "forget":
                    rec.forget(label)
                elif op == "undo":
                    rec.undo_last_learned()
                else:
                    rec.recognize(x)
            except KeyError:
                assert op in ("learn", "forget") and label not in rec.gestures
            except ValueError as exc:
                assert op == "teach" and "already known" in str(exc) and label in rec.gestures
            truth = file_state(path)
            assert state(rec) == truth  # the one that acted is up to date
            with GestureLibrary.open(path, readonly=True) as lib:
                loaded = lib.load(pruning=True)
            probe = _walk(seed + 1, n=25)
            want = loaded.classify(probe)
            for other in recs:
                other.refresh()
                assert state(other) == truth
                # decisions too: the engine's store was kept in step, not only the lists
                got = other.classify(probe)
                assert (got.label, got.accepted, dict(got.costs)) == (
                    want.label, want.accepted, dict(want.costs))  # fmt: skip
    finally:
        for rec in recs:
            rec.close()
