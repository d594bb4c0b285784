"""The gesture library is never lost: SIGKILL at random moments, a full disk, a read-only
file, several writers at once. (``gesturebot kill-test --kills 200`` is the full kill count;
the suite runs GESTUREBOT_KILLS, default 30.)"""

from __future__ import annotations

import ctypes
import json
import os
import subprocess
import sys
import time
import zlib
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from gesturebot.experiments.crash import _verify, run_kill_test, run_writers_test
from gesturebot.recognition import Recognizer
from gesturebot.recognition.library import GestureLibrary

KILLS = int(os.environ.get("GESTUREBOT_KILLS", "30"))


def _walk(seed: int, n: int = 30) -> np.ndarray:
    return np.cumsum(np.random.default_rng(seed).normal(0.0, 0.05, (n, 6)), axis=0)


def test_the_library_survives_sigkill_at_random_moments(tmp_path):
    r = run_kill_test(tmp_path, kills=KILLS, seed=0)
    assert r["kills"] == KILLS
    assert r["writes_done"] > KILLS  # the writer got real work done between kills
    assert r["examples_in_file"] >= r["writes_done"]


def test_the_kill_test_catches_a_lost_or_altered_write(tmp_path):
    """The verifier is what makes the kill test able to fail: show that it does."""
    path, journal = tmp_path / "lib.gbl", tmp_path / "journal.jsonl"
    with Recognizer.open(path) as rec:
        ex = rec.teach("a", _walk(0))
    crc = zlib.crc32(np.ascontiguousarray(_walk(0), dtype="<f8").tobytes())
    journal.write_text(json.dumps({"op": "teach", "id": ex.id, "label": "a", "crc": crc}) + "\n")
    assert _verify(path, journal) == ([], 1)
    with journal.open("a") as fh:
        fh.write(json.dumps({"op": "learn", "id": 99, "label": "a", "crc": 1}) + "\n")
        fh.write(json.dumps({"op": "teach", "id": ex.id, "label": "a", "crc": crc + 1}) + "\n")
        fh.write('{"op": "learn", "id": 1')  # cut off by a kill: never reported done
    problems, done = _verify(path, journal)
    assert done == 3
    assert any("99" in p and "missing" in p for p in problems)
    assert any("differs" in p for p in problems)


_CHILD = """
import resource, sys
import numpy as np
from gesturebot.recognition import Recognizer
from gesturebot.recognition.library import LibraryError

rec = Recognizer.open(sys.argv[1])
before = len(rec.examples("a"))
if sys.argv[2] == "limit":
    import os
    size = os.path.getsize(sys.argv[1])
    resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))  # the disk is full from here on
done = 0
for k in range(200):
    x = np.cumsum(np.random.default_rng(100 + k).normal(0, 0.05, (60, 6)), axis=0)
    try:
        rec.learn("a", x)
        done += 1
    except LibraryError as exc:
        print("ERROR", exc)
        break
print("DONE", done, before, len(rec.examples("a")))
"""


def _child(path: Path, mode: str, as_user: bool = False) -> str:
    """Run the child on ``path``; ``as_user``: when this is root, the child runs without
    the capabilities by which root ignores file permissions (:func:`_as_a_user`)."""
    pre = _as_a_user if as_user and os.geteuid() == 0 else None
    r = subprocess.run([sys.executable, "-c", _CHILD, str(path), mode], capture_output=True,
                       text=True, timeout=120, preexec_fn=pre)  # fmt: skip
    assert r.returncode == 0, r.stderr
    return r.stdout


#: Linux capabilities by which root passes file permissions (linux/capability.h):
#: CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH, CAP_FOWNER; and prctl's PR_CAPBSET_DROP.
_FILE_POWERS = (1, 2, 3)
_PR_CAPBSET_DROP = 24
_prctl = ctypes.CDLL(None, use_errno=True).prctl  # resolved here, not in the forked child


def _as_a_user() -> None:
    """``preexec_fn``: drop root's file powers from the bounding set. The exec that follows
    gives root the bounding set's capabilities only, so the child, still uid 0, obeys file
    permissions as any user does. It needs CAP_SETPCAP (in a container's default set), no
    mount and no CAP_SYS_ADMIN."""
    for cap in _FILE_POWERS:
        if _prctl(_PR_CAPBSET_DROP, cap, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), f"prctl(PR_CAPBSET_DROP, {cap}) failed")


def _library_with_a(path: Path, learned: int = 2, **settings) -> None:
    with Recognizer.open(path, **settings) as rec:
        rec.teach("a", _walk(0))
        for k in range(learned):
            rec.learn("a", _walk(1 + k))


def test_a_full_disk_gives_a_clear_error_and_keeps_the_last_good_state(tmp_path):
    path = tmp_path / "lib.gbl"
    _library_with_a(path)
    with GestureLibrary.open(path) as lib:
        before = lib.load()
    out = _child(path, "limit")  # RLIMIT_FSIZE: no write may grow the file (or its journal)
    error = next(line for line in out.splitlines() if line.startswith("ERROR"))
    assert "cannot write" in error and "nothing was changed" in error, error
    done, had, now = (int(v) for v in out.split("DONE")[1].split())
    assert now == had + done or now == min(5, had + done)  # the failed write left memory as it was
    with GestureLibrary.open(path) as lib:
        assert lib.check() == []
        after = lib.load()
    assert len(after.examples("a")) == min(5, len(before.examples("a")) + done)


@contextmanager
def _read_only(folder: Path):
    """``folder`` and its files, read-only by permissions (for root, run the child with
    ``as_user``: root ignores permissions otherwise)."""
    for p in folder.iterdir():
        p.chmod(0o444)
    folder.chmod(0o555)
    try:
        yield folder
    finally:
        folder.chmod(0o755)
        for p in folder.iterdir():
            p.chmod(0o644)


def test_a_read_only_file_gives_a_clear_error_and_keeps_the_last_good_state(tmp_path):
    folder = tmp_path / "lib"
    folder.mkdir()
    _library_with_a(folder / "lib.gbl")
    digest = (folder / "lib.gbl").read_bytes()
    with _read_only(folder) as ro:
        out = _child(ro / "lib.gbl", "plain", as_user=True)
    error = next(line for line in out.splitlines() if line.startswith("ERROR"))
    assert "cannot write" in error and "readonly" in error.replace("read-only", "readonly"), error
    assert out.split("DONE")[1].split()[0] == "0"
    assert (folder / "lib.gbl").read_bytes() == digest
    with GestureLibrary.open(folder / "lib.gbl") as lib:
        assert lib.check() == []


#: Writes each writer makes in the contention tests (a fixed count, never a fixed time).
CONTENDED_WRITES = int(os.environ.get("GESTUREBOT_CONTENDED_WRITES", "150"))


@pytest.mark.parametrize("writers", [2, 4])
def test_processes_writing_one_library_flat_out_all_get_through_in_turn(
    tmp_path, writers, record_property
):
    """Several processes write one library as fast as they can, a fixed number of writes
    each (never a fixed time): every writer finishes (none starves), every write reported
    done is in the file with its exact data, the file is sound, and the turns were served
    first come, first served (the examples' ids, which rise with commits, rise with the
    queue's tickets). Each writer's longest wait is printed and recorded, not bounded."""
    r = run_writers_test(tmp_path, writers=writers, writes=CONTENDED_WRITES)
    waits = [f["longest_wait_s"] for f in r["writers"]]
    print(f"{writers} writers x {CONTENDED_WRITES} writes: longest wait per writer (ms): "
          + ", ".join(f"{w * 1000:.1f}" for w in waits))  # fmt: skip
    record_property("longest_waits_s", waits)
    assert r["problems"] == []
    assert [f["writes"] for f in r["writers"]] == [CONTENDED_WRITES] * writers
    assert r["in_order"] is True, "turns were not served in the order they were asked for"
    with GestureLibrary.open(tmp_path / "shared.gbl") as lib:
        memory = lib.load()
    journals = {k: [json.loads(line) for line in (tmp_path / f"writer{k}.jsonl").read_text()
                    .splitlines()] for k in range(1, writers + 1)}  # fmt: skip
    taught = {e["label"] for es in journals.values() for e in es if e["op"] == "teach"}
    assert taught <= set(memory.gestures)
    # they share one memory: writers learn into gestures that other writers taught
    crossed = sum(1 for k, es in journals.items() for e in es
                  if e["op"] == "learn" and e["label"] in taught
                  and not e["label"].startswith(f"g{k}_"))  # fmt: skip
    assert crossed > 0


def test_the_writers_test_command_reports_each_writer_and_fails_on_a_lost_write(
    capsys, monkeypatch
):
    from gesturebot.cli import main
    from gesturebot.experiments import crash

    assert main(["writers-test", "--writers", "2", "--writes", "10", "--take-in", "8"]) == 0
    out = capsys.readouterr().out
    assert "2 writers x 10 writes: longest wait" in out and "turns first come, first served" in out
    assert "library of 8 examples" in out and "through the change log" in out
    real_verify = crash._verify

    def losing_verify(path, journal):  # as if the library had lost a reported write
        problems, done = real_verify(path, journal)
        return [*problems, "example 7 (learn a) reported done but missing"], done

    monkeypatch.setattr(crash, "_verify", losing_verify)
    assert main(["writers-test", "--writers", "2", "--writes", "5", "--take-in", ""]) == 1
    assert "PROBLEMS" in capsys.readouterr().out


def test_reads_see_one_state_of_the_file_while_another_process_writes(tmp_path):
    """check() and load() read several tables; another process's commit in between must
    not make a sound library look broken (each runs in one read transaction)."""
    path, journal = tmp_path / "lib.gbl", tmp_path / "j.jsonl"
    _library_with_a(path)
    journal.touch()
    cmd = [sys.executable, "-m", "gesturebot.experiments.crash", str(path), str(journal), "3"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "ready" in proc.stdout.readline(), proc.stderr.read()
        checks, deadline = 0, time.monotonic() + 3.0
        with GestureLibrary.open(path, readonly=True) as lib:
            while time.monotonic() < deadline:
                assert lib.check() == []
                lib.load()
                checks += 1
        assert proc.poll() is None, proc.stderr.read()
    finally:
        proc.kill()
        proc.wait()
        proc.stdout.close()
        proc.stderr.close()
    assert checks > 10
    assert _verify(path, journal)[0] == []


def test_the_drift_experiment_runs_both_ways_on_the_same_takes():
    """Small: 2 users. The guard learns fewer look-alikes; the rates are well-formed."""
    from gesturebot.experiments.drift import LOOKALIKES, run_drift

    assert set(LOOKALIKES) == {"small_circle", "high_move_right", "swipe_left"}
    r = run_drift(users=2, executions=5, guards=(None, 0.6), seed=0)
    paper, guarded = r["rows"]
    assert paper["commands"] == guarded["commands"] == r["commands"] > 0
    assert guarded["lookalikes_learned"] < paper["lookalikes_learned"]
    for row in r["rows"]:
        assert all(0.0 <= v <= 1.0 for v in row["lookalikes_accepted_per_third"])
        assert 0.0 <= row["false_positive"] <= 1.0 and row["true_positive"] > 0.5
