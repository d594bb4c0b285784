"""``gesturebot kill-test``: the gesture library survives being killed at any moment.

A writer process teaches and learns gestures into a library as fast as it can, and after
each write that *returned* it appends the example's id, label and data CRC to a journal
(flushed and fsynced): the journal is what the writer was told is done. The harness kills
the writer with SIGKILL at a random moment, then — as the next start of the robot would —
opens the library, runs its integrity check, loads it, and checks that every journalled
example is in the file with its label and its exact data (set aside by the replacement
policy counts: the test's library keeps all history, ``max_history=None``). Then it
starts the next writer on the same file.
Repeated ``kills`` times; any failure is reported with the kill it happened after.

The library's guarantee this tests (docs/recognition.md): every write is one SQLite
transaction with ``synchronous=FULL``, so a write that returned is on disk, and a write cut
off by the kill leaves the file as it was before it.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np

__all__ = ["run_kill_test", "writer"]


def writer(path: str, journal: str, seed: int, pause: float = 0.0) -> None:
    """The writer: teach and learn forever (until killed), journalling each done write.

    A write refused because another process changed the library meanwhile
    (``LibraryError``: the library's one-writer rule) is not journalled; the writer
    reopens the library and goes on, as an application sharing a library must. ``pause``:
    seconds between writes (0: as fast as it can).
    """
    from .recognition import Recognizer
    from .recognition.library import LibraryError

    rng = np.random.default_rng(seed)
    rec = Recognizer.open(path)
    with open(journal, "a") as log:
        labels = list(rec.gestures)
        print("ready", flush=True)
        count = 0
        while True:
            try:
                _one_write(rec, rng, labels, seed, count, log)
            except LibraryError:
                rec.close()
                rec = Recognizer.open(path)
                labels = list(rec.gestures)
            count += 1
            if pause:
                time.sleep(pause)


def _one_write(rec, rng, labels: list, seed: int, count: int, log) -> None:
    """Teach a new gesture (now and then) or learn an example; journal it once it returned."""
    n = int(rng.integers(20, 60))
    seq = np.cumsum(rng.normal(0.0, 0.05, (n, 6)), axis=0)
    if len(labels) < 4 or rng.random() < 0.03:
        label = f"g{seed}_{count}"
        op, ex_id = "teach", rec.teach(label, seq).id
        labels.append(label)
    else:
        label = str(labels[int(rng.integers(len(labels)))])
        op, ex_id = "learn", rec.learn(label, seq).example_id
    crc = zlib.crc32(np.ascontiguousarray(seq, dtype="<f8").tobytes())
    log.write(json.dumps({"op": op, "id": ex_id, "label": label, "crc": crc}) + "\n")
    log.flush()
    os.fsync(log.fileno())


def _verify(path: Path, journal: Path) -> tuple[list[str], int]:
    """Problems found in the library after a kill, and how many journalled writes it holds."""
    from .recognition.library import GestureLibrary

    problems: list[str] = []
    with GestureLibrary.open(path) as lib:  # opened as the robot's next start would
        problems += lib.check()
        if not lib.is_empty():
            lib.load()
    db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
    try:
        stored = {i: (lab, crc) for i, lab, crc in db.execute(
            "SELECT id, label, crc32 FROM examples")}  # fmt: skip
    finally:
        db.close()
    done = 0
    for line in journal.read_text().splitlines():
        try:
            entry = json.loads(line)
        except ValueError:  # the line the kill cut off: its write was never reported done
            continue
        done += 1
        got = stored.get(entry["id"])
        if got is None:
            problems.append(f"example {entry['id']} ({entry['op']} {entry['label']}) reported "
                            "done but missing")  # fmt: skip
        elif got != (entry["label"], entry["crc"]):
            problems.append(f"example {entry['id']} differs from what was written")
    return problems, done


def run_kill_test(folder: str | Path, kills: int = 200, seed: int = 0,
                  max_delay: float = 0.25, out=None) -> dict:  # fmt: skip
    """Kill a writer ``kills`` times (see the module docstring); returns the figures.

    ``max_delay``: each kill comes uniformly within this many seconds of the writer's
    start. Raises AssertionError on the first kill after which the library is unsound or
    misses a reported write.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path, journal = folder / "killed.gbl", folder / "journal.jsonl"
    for p in (path, journal):
        if p.exists():
            p.unlink()
    journal.touch()
    from .recognition import Recognizer

    # every write must stay checkable: no history cap deleting set-aside examples
    Recognizer.open(path, max_history=None).close()
    rng = np.random.default_rng(seed)
    say = (lambda text: print(text, file=out, flush=True)) if out is not None else (lambda t: None)
    start = time.perf_counter()
    done = 0
    for k in range(kills):
        proc = subprocess.Popen([sys.executable, "-m", "gesturebot.crash", str(path), str(journal),
                                 str(seed * 100_000 + k)], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)  # fmt: skip
        ready = proc.stdout.readline()
        if "ready" not in ready:
            proc.kill()
            raise AssertionError(f"kill {k}: the writer did not start ({proc.wait()})")
        time.sleep(float(rng.uniform(0.0, max_delay)))
        if proc.poll() is not None:  # it must still be writing when it is killed
            raise AssertionError(f"kill {k}: the writer died on its own:\n{proc.stderr.read()}")
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        proc.stdout.close()
        proc.stderr.close()
        problems, done = _verify(path, journal)
        if problems:
            raise AssertionError(f"after kill {k + 1}: " + "; ".join(problems[:5]))
        if (k + 1) % max(1, kills // 10) == 0:
            say(f"  {k + 1}/{kills} kills, {done} writes reported done, all in the library "
                f"({time.perf_counter() - start:.0f} s)")  # fmt: skip
    with sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True) as db:
        examples = db.execute("SELECT COUNT(*) FROM examples").fetchone()[0]
    return {"kills": kills, "writes_done": done, "examples_in_file": examples,
            "seconds": time.perf_counter() - start}  # fmt: skip


def main_kill_test(args) -> int:
    """CLI glue: ``gesturebot kill-test``."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        print(f"gesturebot kill-test: {args.kills} SIGKILLs of a writer teaching and learning",
              flush=True)  # fmt: skip
        r = run_kill_test(args.folder or tmp, kills=args.kills, seed=args.seed, out=sys.stdout)
    print(f"{r['kills']} kills, {r['writes_done']} writes reported done and all found intact; "
          f"{r['examples_in_file']} examples in the file; integrity check clean after every "
          f"kill ({r['seconds']:.0f} s)")  # fmt: skip
    return 0


if __name__ == "__main__":  # the writer process
    writer(
        sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4]) if len(sys.argv) > 4 else 0
    )
