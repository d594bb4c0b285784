"""``gesturebot kill-test`` and ``gesturebot writers-test``: the gesture library survives
being killed at any moment, and several processes writing it at once.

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
import math
import os
import signal
import sqlite3
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np

__all__ = ["run_kill_test", "run_writers_test", "writer"]


def writer(path: str, journal: str, seed: int, pause: float = 0.0,
           writes: int | None = None) -> dict | None:  # fmt: skip
    """The writer: teach and learn (forever, until killed, or ``writes`` times), journalling
    each done write.

    A write that gets no turn within the library's ``write_timeout`` (``LibraryLockedError``)
    is not journalled and is tried again: the recogniser is unchanged by it. ``pause``:
    seconds between writes (0: as fast as it can). With ``writes``, returns the figures:
    writes done, refusals, and the longest and median wait for a turn (seconds), and
    prints them as one JSON line.
    """
    from ..recognition import LibraryLockedError, Recognizer

    rng = np.random.default_rng(seed)
    rec = Recognizer.open(path)
    waits: list[float] = []
    refused = 0
    with open(journal, "a") as log:
        labels = list(rec.gestures)
        print("ready", flush=True)
        count = 0
        while writes is None or len(waits) < writes:
            try:
                _one_write(rec, rng, labels, seed, count, log)
                waits.append(rec.library.last_wait)
            except LibraryLockedError:
                refused += 1
            count += 1
            if pause:
                time.sleep(pause)
    rec.close()
    figures = {"writes": len(waits), "refused": refused, "longest_wait_s": max(waits, default=0.0),
               "median_wait_s": float(np.median(waits)) if waits else 0.0}  # fmt: skip
    print(json.dumps(figures), flush=True)
    return figures


def _one_write(rec, rng, labels: list, seed: int, count: int, log) -> None:
    """Teach a new gesture (now and then) or learn an example into one of the library's
    gestures (its own or another writer's); journal it once it returned, with the
    writers'-queue ticket of its turn."""
    n = int(rng.integers(20, 60))
    seq = np.cumsum(rng.normal(0.0, 0.05, (n, 6)), axis=0)
    rec.refresh()  # the gestures other writers taught are ours to learn into too
    labels[:] = list(rec.gestures)
    if len(labels) < 4 or rng.random() < 0.03:
        label = f"g{seed}_{count}"
        op, ex_id = "teach", rec.teach(label, seq).id
    else:
        label = str(labels[int(rng.integers(len(labels)))])
        op, ex_id = "learn", rec.learn(label, seq).example_id
    crc = zlib.crc32(np.ascontiguousarray(seq, dtype="<f8").tobytes())
    entry = {"op": op, "id": ex_id, "label": label, "crc": crc, "ticket": rec.library.last_ticket}
    log.write(json.dumps(entry) + "\n")
    log.flush()
    os.fsync(log.fileno())


def _verify(path: Path, journal: Path) -> tuple[list[str], int]:
    """Problems found in the library after a kill, and how many journalled writes it holds."""
    from ..recognition.library import GestureLibrary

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


def _new_library(path: Path, *others: Path) -> None:
    """An empty library at ``path`` (what was there and ``others`` removed) that keeps
    every set-aside example (``max_history=None``), so every journalled write stays
    checkable."""
    from ..recognition import Recognizer

    path.parent.mkdir(parents=True, exist_ok=True)
    for p in (path, *others):
        p.unlink(missing_ok=True)
    Recognizer.open(path, max_history=None).close()


def _sayer(out):
    """print to ``out`` (flushed), or nothing when ``out`` is None."""
    return (lambda text: print(text, file=out, flush=True)) if out is not None else (lambda t: None)


def run_kill_test(folder: str | Path, kills: int = 200, seed: int = 0,
                  max_delay: float = 0.25, out=None) -> dict:  # fmt: skip
    """Kill a writer ``kills`` times (see the module docstring); returns the figures.

    ``max_delay``: each kill comes uniformly within this many seconds of the writer's
    start. Raises AssertionError on the first kill after which the library is unsound or
    misses a reported write.
    """
    folder = Path(folder)
    path, journal = folder / "killed.gbl", folder / "journal.jsonl"
    _new_library(path, journal)
    journal.touch()
    rng = np.random.default_rng(seed)
    say = _sayer(out)
    start = time.perf_counter()
    done = 0
    for k in range(kills):
        proc = subprocess.Popen([sys.executable, "-m", "gesturebot.experiments.crash", str(path),
                                 str(journal), str(seed * 100_000 + k)], stdout=subprocess.PIPE,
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


def run_writers_test(folder: str | Path, writers: int = 4, writes: int = 500,
                     out=None) -> dict:  # fmt: skip
    """Several processes write one library as fast as they can, ``writes`` each.

    Each writer (:func:`writer`, seeds 1 … ``writers``) teaches and learns into a library
    shared with the others and journals every write that returned, with its writers'-queue
    ticket. Returns the figures: per writer, writes done, refusals (no turn within
    ``write_timeout``) and the longest and median wait for a turn (seconds); the problems
    found (a journalled write missing or altered, the integrity check); and whether the
    writes were committed in the order their turns were asked for (example ids, which
    rise with commits, against tickets). A hung writer is not waited for forever
    (30 minutes: a guard against a deadlock, not a bound on speed).
    """
    from ..recognition.library import GestureLibrary

    folder = Path(folder)
    path = folder / "shared.gbl"
    journals = [folder / f"writer{k}.jsonl" for k in range(1, writers + 1)]
    _new_library(path, *journals)
    say = _sayer(out)
    start = time.perf_counter()
    procs = []
    for k, journal in enumerate(journals, start=1):
        journal.touch()
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "gesturebot.experiments.crash", str(path), str(journal),
             str(k), "0", str(writes)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))  # fmt: skip
    figures, problems = [], []
    for k, proc in enumerate(procs, start=1):
        try:
            stdout, stderr = proc.communicate(timeout=1800)
        except subprocess.TimeoutExpired:
            proc.kill()
            stdout, stderr = proc.communicate()
            problems.append(f"writer {k} hung")
        lines = stdout.splitlines()
        if proc.returncode != 0 or len(lines) < 2 or lines[0] != "ready":
            problems.append(f"writer {k} failed ({proc.returncode}): {stderr.strip()[-500:]}")
            figures.append({"writes": 0, "refused": 0, "longest_wait_s": math.nan,
                            "median_wait_s": math.nan})  # fmt: skip
            continue
        figures.append(json.loads(lines[-1]))
        say(f"  writer {k}: {figures[-1]['writes']} writes, longest wait "
            f"{figures[-1]['longest_wait_s'] * 1000:.1f} ms")  # fmt: skip
    entries = []
    for k, journal in enumerate(journals, start=1):
        found, done = _verify(path, journal)
        problems += [f"writer {k}: {p}" for p in found]
        if done != figures[k - 1]["writes"]:
            problems.append(f"writer {k}: {done} writes journalled, {figures[k - 1]['writes']} "
                            "reported")  # fmt: skip
        entries += [json.loads(line) for line in journal.read_text().splitlines() if line]
    if len({e["id"] for e in entries}) != len(entries):
        problems.append("an example id was given to two writes")
    tickets = [e["ticket"] for e in sorted(entries, key=lambda e: e["id"])]
    in_order = None if None in tickets else tickets == sorted(tickets)
    with GestureLibrary.open(path) as lib:
        problems += lib.check()
    return {"writers": figures, "writes": writes, "problems": problems, "in_order": in_order,
            "seconds": time.perf_counter() - start}  # fmt: skip


def take_in_cost(folder: str | Path, examples: int, repeats: int = 20) -> tuple[float, float]:
    """Milliseconds (median of ``repeats``) a recogniser bound to a library of ``examples``
    examples (four gestures, every set-aside example kept) takes to take in one learned
    example written by another connection: through the change log, and by reading every
    row (what it does when the log cannot say)."""
    from ..recognition import Recognizer

    path = Path(folder) / f"take_in_{examples}.gbl"
    for p in (path, path.with_name(path.name + "-writers")):
        if p.exists():
            p.unlink()
    rng = np.random.default_rng(0)

    def walk() -> np.ndarray:
        return np.cumsum(rng.normal(0.0, 0.05, (40, 6)), axis=0)

    with Recognizer.open(path, max_history=None) as writer, Recognizer.open(path) as reader:
        for k in range(4):
            writer.teach(f"g{k}", walk())
        for k in range(examples - 4):
            writer.learn(f"g{k % 4}", walk())
        reader.refresh()
        times: dict[bool, list[float]] = {True: [], False: []}
        for k in range(2 * repeats):
            whole = k % 2 == 1
            writer.learn(f"g{k % 4}", walk())
            if whole:
                reader.library._seen_seq = None  # as if the log could not say
            start = time.perf_counter()
            reader.refresh()
            times[whole].append(time.perf_counter() - start)
    return (float(np.median(times[False])) * 1000, float(np.median(times[True])) * 1000)


def main_writers_test(args) -> int:
    """CLI glue: ``gesturebot writers-test``."""
    import tempfile

    status = 0
    for n in args.writers:
        with tempfile.TemporaryDirectory() as tmp:
            print(f"gesturebot writers-test: {n} processes writing one library flat out, "
                  f"{args.writes} writes each", flush=True)  # fmt: skip
            folder = Path(args.folder) / f"{n}-writers" if args.folder else tmp
            r = run_writers_test(folder, writers=n, writes=args.writes, out=sys.stdout)
        waits = [f["longest_wait_s"] for f in r["writers"]]
        medians = [f["median_wait_s"] for f in r["writers"]]
        refused = sum(f["refused"] for f in r["writers"])
        order = {True: "first come, first served", False: "OUT OF ORDER",
                 None: "order not checked (no writers' queue here)"}[r["in_order"]]  # fmt: skip
        print(f"{n} writers x {args.writes} writes: longest wait {max(waits) * 1000:.1f} ms "
              f"(per writer {', '.join(f'{w * 1000:.1f}' for w in waits)}), median "
              f"{np.median(medians) * 1000:.2f} ms; {refused} refused; turns {order}; "
              f"{'all writes intact, integrity check clean' if not r['problems'] else 'PROBLEMS'}"
              f" ({r['seconds']:.0f} s)")  # fmt: skip
        for problem in r["problems"][:10]:
            print(f"  problem: {problem}")
        if r["problems"] or r["in_order"] is False:
            status = 1
    for n in args.take_in:
        with tempfile.TemporaryDirectory() as tmp:
            log, whole = take_in_cost(tmp, n)
        print(f"taking in one write of another process, library of {n} examples: {log:.2f} ms "
              f"through the change log, {whole:.2f} ms reading every row")  # fmt: skip
    return status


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


if __name__ == "__main__":  # the writer process: PATH JOURNAL SEED [PAUSE [WRITES]]
    writer(
        sys.argv[1],
        sys.argv[2],
        int(sys.argv[3]),
        float(sys.argv[4]) if len(sys.argv) > 4 else 0.0,
        int(sys.argv[5]) if len(sys.argv) > 5 else None,
    )
