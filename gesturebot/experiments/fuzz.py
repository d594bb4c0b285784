"""Fuzzing that explores: damaged skeleton streams through the robot's loop, damaged
messages through the ``/tf`` and marker assemblers, from a seed drawn afresh each run.

A campaign (:func:`run_campaign`, ``gesturebot fuzz``) takes one recorded take — the
T-pose, a gesture taught, the attention pose and the same gesture commanded — and makes
case after case from it, each from its own generator (``default_rng([seed, case])``, so
``--seed S`` replays every case of a run and ``--case K`` one of them):

* **the loop** — 1 to 6 damages, each to a window of the stream (:data:`DAMAGES`: frozen
  frames, a teleporting joint, gaps, reversed or repeated stamps, huge and tiny values,
  another user id, dropped frames, frames arriving late in a burst, the tracker's clock
  stepping back), driven through :class:`~gesturebot.interaction.InteractionLoop` at
  30 Hz. Checked (:func:`drive`): ``step`` never raises; no damage reaches the loop's
  last-resort guard (no ``error`` event); every event is of a known kind and every refusal
  carries a reason; the memory grows only by a ``labelled`` event or a ``recognised`` one
  that says ``learned`` — nothing is learnt from a refused input; the base never moves
  without a behaviour;
* **the assemblers** — the same frames as openni_tracker's ``/tf`` messages
  (:class:`~gesturebot.sensing.openni.OpenNIAssembler`) and as the Azure Kinect driver's
  markers (:class:`~gesturebot.sensing.markers.MarkerAssembler`), with NaN, inf and huge
  values, unknown frame names, joints missing or repeated, shuffled order. Checked:
  neither raises, and every skeleton they give is finite, (15, 3), with a finite stamp.

A failing case is written to ``<out>/fuzz-<seed>-<case>.npz`` (:func:`save_case`: the
frames the loop received, the messages, the damages); :func:`replay_case` runs it again
(``tests/test_fuzz.py`` replays every file in ``tests/fuzz_cases/``).

* **the files** (:func:`file_case`) — with each loop case, one damaged file: a short take
  written by the project's own writers (a recording, Azure Kinect JSON, Kinect v2 rows and
  blocks, BVH) or a small gesture library, truncated, bit-flipped, overwritten with random
  bytes, a line repeated or deleted — for a library also its schema version or application
  id changed — then read. Checked: a reader returns sound frames or raises its own error
  (``RecordingError``, ``SkeletonImportError``); a library opens and loads and passes its
  check, or is refused with ``LibraryError`` and left byte for byte as it was. A failing
  file is saved as ``fuzz-<seed>-<case>-<target>.bin`` with a ``.json`` naming its target;
  :func:`replay_file` reads it again.
"""

from __future__ import annotations

import json
import math
import os
import secrets
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..interaction import CommandedBase, InteractionLoop
from ..interaction.controller import EVENT_KINDS, ControllerConfig
from ..recognition import Recognizer
from ..sensing.markers import MarkerAssembler
from ..sensing.openni import OpenNIAssembler
from ..sensing.skeleton import JOINTS, SkeletonFrame

__all__ = ["DAMAGES", "FILE_TARGETS", "FuzzReport", "damage_bytes", "damage_stream",
           "draw_plan", "drive", "file_case", "fuzz_seed", "make_case", "replay_case",
           "replay_file", "run_campaign", "save_case", "save_file"]  # fmt: skip

#: The gesture of the campaign's take.
GESTURE = "turn_back_and_forth"
#: What can be done to a window of the stream.
DAMAGES = ("freeze", "teleport", "gap", "reorder", "repeat", "scale", "user", "drop", "late",
           "clock_back")  # fmt: skip
#: Environment variable that fixes the seed (else a fresh one is drawn).
SEED_ENV = "GESTUREBOT_FUZZ_SEED"
_NEEDS_REASON = {"refused", "timeout", "user_lost", "error", "behaviour_cancelled"}
_KINDS = set(EVENT_KINDS)


def fuzz_seed() -> int:
    """``$GESTUREBOT_FUZZ_SEED`` if set (an integer ≥ 0), else a fresh random one."""
    text = os.environ.get(SEED_ENV, "").strip()
    if text:
        try:
            value = int(text)
        except ValueError:
            raise ValueError(f"{SEED_ENV} must be an integer, got {text!r}") from None
        if value < 0:
            raise ValueError(f"{SEED_ENV} must be >= 0, got {value}")
        return value
    return secrets.randbelow(2**32)


def draw_plan(rng: np.random.Generator) -> list[tuple]:
    """1–6 damages, each ``(kind, where in the stream 0–1, *args)``."""
    plan = []
    for _ in range(int(rng.integers(1, 7))):
        kind = DAMAGES[int(rng.integers(len(DAMAGES)))]
        where = float(rng.random())
        args: tuple = {
            "freeze": lambda: (int(rng.integers(5, 91)),),
            "teleport": lambda: (int(rng.integers(0, 15)), float(rng.uniform(-50, 50))),
            "gap": lambda: (float(rng.uniform(0.05, 3.0)),),
            "reorder": lambda: (int(rng.integers(2, 21)),),
            "repeat": lambda: (int(rng.integers(1, 11)),),
            "scale": lambda: (float(rng.choice([1e-300, 1e-12, 1e6, 1e150])),),
            "user": lambda: (int(rng.integers(2, 6)),),
            "drop": lambda: (int(rng.integers(1, 61)),),
            "late": lambda: (int(rng.integers(2, 40)), float(rng.uniform(0.05, 1.5))),
            "clock_back": lambda: (float(rng.uniform(0.01, 30.0)),),
        }[kind]()
        plan.append((kind, where, *args))
    return plan


def _frame(f: SkeletonFrame, **change: Any) -> SkeletonFrame:
    return SkeletonFrame(change.get("stamp", f.stamp), change.get("user_id", f.user_id),
                         change.get("positions", f.positions),
                         change.get("confidence", f.confidence))  # fmt: skip


#: Gaps and drops shorter than this (s) are routine for a tracker, not damage: the 10 Hz
#: resampling bridges them (the default controller's ``missing``, which the fuzzing runs).
ROUTINE_GAP = ControllerConfig().missing
#: A teleport smaller than this (m) cannot be told from fast motion (``joint_jump``).
ROUTINE_JUMP = ControllerConfig().joint_jump


def damage_stream(frames: Sequence[SkeletonFrame], plan: Sequence[tuple],
                  marks: list[bool] | None = None
                  ) -> tuple[list[SkeletonFrame], list[float]]:  # fmt: skip
    """The frames with ``plan``'s damages applied, and when each arrives (s, the robot's
    clock: a frame's stamp, later for ``late`` ones). The list's order is arrival order.
    ``marks``, if given, is filled with one flag per returned frame: whether it is damaged
    (or follows a gap of damage) — what :func:`drive` checks no learnt take contains.
    Delivery alone (``late``) and gaps or jumps within what trackers routinely do
    (:data:`ROUTINE_GAP`, :data:`ROUTINE_JUMP`) are not marked."""
    out = list(frames)
    arrive = [f.stamp for f in out]
    bad = [False] * len(out)
    for kind, where, *args in plan:
        n = len(out)
        if n < 2:
            break
        i = int(where * (n - 1))
        if kind == "freeze":
            f = out[i]
            for k in range(i + 1, min(n, i + args[0])):
                out[k] = _frame(out[k], positions=f.positions, confidence=f.confidence)
                bad[k] = True
        elif kind == "teleport":
            pos = out[i].positions.copy()
            pos[args[0]] += args[1]
            out[i] = _frame(out[i], positions=pos)
            bad[i] = bad[i] or abs(args[1]) > ROUTINE_JUMP
        elif kind == "gap":
            t0 = out[i].stamp
            keep = [k for k, f in enumerate(out) if not t0 < f.stamp < t0 + args[0]]
            after = next((j for j, k in enumerate(keep) if k > i), None)
            out, arrive, bad = ([out[k] for k in keep], [arrive[k] for k in keep],
                                [bad[k] for k in keep])  # fmt: skip
            if after is not None and args[0] > ROUTINE_GAP:
                bad[after] = True
        elif kind == "reorder":
            out[i : i + args[0]] = out[i : i + args[0]][::-1]  # marked below
        elif kind == "repeat":
            out[i + 1 : i + 1] = [out[i]] * args[0]  # marked below
            arrive[i + 1 : i + 1] = [arrive[i]] * args[0]
            bad[i + 1 : i + 1] = [False] * args[0]
        elif kind == "scale":  # a frame scaled past the largest float is left as it was
            with np.errstate(over="ignore"):  # (a SkeletonFrame cannot hold inf)
                pos = out[i].positions * args[0]
            if np.isfinite(pos).all():
                out[i] = _frame(out[i], positions=pos)
                bad[i] = True
        elif kind == "user":
            for k in range(i, min(n, i + 30)):
                out[k] = _frame(out[k], user_id=args[0])
                bad[k] = True
            if i + 30 < n:
                bad[i + 30] = True  # the user's own frames resume after a gap
        elif kind == "drop":
            gone = out[i : i + args[0]]
            del out[i : i + args[0]], arrive[i : i + args[0]], bad[i : i + args[0]]
            if i < len(out) and gone and out[i].stamp - gone[0].stamp > ROUTINE_GAP - 1 / 30:
                bad[i] = True
        elif kind == "late":  # a burst: these frames arrive together, late
            last = min(n, i + args[0])
            when = arrive[last - 1] + args[1]
            for k in range(i, last):
                arrive[k] = max(arrive[k], when)
        elif kind == "clock_back":  # the tracker's clock steps back from here on
            for k in range(i, n):  # marked below
                out[k] = _frame(out[k], stamp=out[k].stamp - args[0])
    order = sorted(range(len(out)), key=lambda k: arrive[k])  # stable: ties keep list order
    if marks is not None:
        # a frame that arrives stamped no later than its user's previous one: reversed,
        # repeated, the clock stepping back (a step under a frame period is only jitter)
        previous: dict[int, float] = {}
        for k in order:
            f = out[k]
            if f.stamp <= previous.get(f.user_id, -math.inf):
                bad[k] = True
            previous[f.user_id] = f.stamp
        marks[:] = [bad[k] for k in order]
    return [out[k] for k in order], [arrive[k] for k in order]


def _examples(rec: Recognizer) -> int:
    return sum(len(rec.examples(g)) for g in rec.gestures)


def drive(frames: Sequence[SkeletonFrame], arrive: Sequence[float] | None = None,
          rate: float = 30.0, ask: Callable[[Sequence[str]], str] | None = None,
          marks: Sequence[bool] | None = None) -> tuple[list, Recognizer, list[str]]:  # fmt: skip
    """Run ``frames`` (arriving at ``arrive``, s; default their stamps) through a fresh
    :class:`InteractionLoop` at ``rate`` Hz; the events, the recogniser and every broken
    property (module docstring) as a sentence. An exception out of ``step`` is one; with
    ``marks`` (:func:`damage_stream`), so is a learnt command whose recording holds a
    damaged frame."""
    arrive = [f.stamp for f in frames] if arrive is None else list(arrive)
    rec = Recognizer()
    clock = [0.0]
    base = CommandedBase(lambda v, w: None, lambda: clock[0])
    loop = InteractionLoop(rec, base, ask=ask or (lambda options: GESTURE))
    events: list = []
    timed: list = []
    problems: list[str] = []
    if not frames:
        return events, rec, problems
    t, end = min(arrive), max(arrive) + 2.0
    k, last_behaviour = 0, -math.inf
    while t <= end + 1e-9:
        clock[0] = t
        batch = []
        while k < len(frames) and arrive[k] <= t + 1e-9:
            batch.append(frames[k])
            k += 1
        before = _examples(rec)
        try:
            new = loop.step(t, batch)
        except Exception as exc:  # an exception out of the loop is the finding
            problems.append(f"t={t:.3f}: step raised {type(exc).__name__}: {exc}")
            return events, rec, problems
        grown = _examples(rec) - before
        allowed = sum(e.kind == "labelled" or (e.kind == "recognised" and bool(e.learned))
                      for e in new)  # fmt: skip
        if grown > allowed:
            problems.append(f"t={t:.3f}: {grown} examples learned from "
                            f"{[e.kind for e in new]}")  # fmt: skip
        for e in new:
            if e.kind not in _KINDS:
                problems.append(f"t={t:.3f}: unknown event kind {e.kind!r}")
            if e.kind in _NEEDS_REASON and not e.reason:
                problems.append(f"t={t:.3f}: {e.kind} without a reason")
            if e.kind == "error":
                problems.append(f"t={t:.3f}: damage reached the loop's guard: {e.reason}")
        if loop.busy:
            last_behaviour = t
        if base.moving and t - last_behaviour > 1.0:
            problems.append(f"t={t:.3f}: the base was left moving")
        events += new
        timed += [(t, e) for e in new]
        t += 1.0 / rate
    if marks is not None:
        problems += _learnt_from_damage(arrive, marks, timed)
    return events, rec, problems


def _learnt_from_damage(arrive, marks, timed) -> list[str]:
    """A learnt command during whose recording (from the tick of its ``recording_started``
    to that of its ``recognised``, the robot's clock) a damaged frame arrived. ``timed``:
    (tick time, event) pairs."""
    damaged = [a for a, m in zip(arrive, marks, strict=True) if m]
    out, started = [], {}
    for now, e in timed:
        if e.kind == "recording_started":
            started[e.user] = now
        elif e.kind == "recognised" and e.learned and e.user in started:
            t0 = started[e.user]
            # (frames of the tick that ends the recording may come after its last frame)
            if any(t0 - 1e-9 <= a < now - 1e-9 for a in damaged):
                out.append(f"t={now:.3f}: learnt a command recorded from {t0:.3f}, during "
                           "which damaged frames arrived")  # fmt: skip
    return out


_CORRUPT = (math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0)


def tf_messages(frames: Sequence[SkeletonFrame], rng: np.random.Generator) -> list[tuple]:
    """openni_tracker's ``/tf`` messages ``(stamp, parent, child, xyz)`` of ``frames``, with
    some values corrupted, names unknown, joints dropped or repeated, and shuffled runs."""
    out: list[tuple] = []
    for f in frames:
        for j, name in enumerate(JOINTS):
            xyz = [float(v) for v in f.positions[j]]
            stamp, parent, child = f.stamp, "openni_depth_frame", f"{name}_{f.user_id}"
            r = rng.random()
            if r < 0.02:
                xyz[int(rng.integers(3))] = float(rng.choice(_CORRUPT))
            elif r < 0.03:
                stamp = float(rng.choice(_CORRUPT))
            elif r < 0.035:
                child = rng.choice(["tail_1", f"{name}", f"{name}_x", "", f"{name}_-1"])
            elif r < 0.04:
                parent = rng.choice(["map", "/openni_depth_frame", ""])
            elif r < 0.045:
                continue  # dropped
            out.append((stamp, parent, str(child), xyz))
            if rng.random() < 0.005:
                out.append(out[-1])  # repeated
    k = 0
    while k < len(out):  # shuffle a few short runs
        if rng.random() < 0.01:
            run = out[k : k + 20]
            rng.shuffle(run)
            out[k : k + 20] = run
        k += 20
    return out


def marker_arrays(frames: Sequence[SkeletonFrame], rng: np.random.Generator) -> list[list]:
    """One MarkerArray's ``(id, action, stamp, xyz)`` per frame, with corrupted values,
    foreign ids, delete actions and missing joints."""
    arrays = []
    for f in frames:
        markers = []
        for mid, xyz in MarkerAssembler.to_markers(f, all_joints=bool(rng.random() < 0.2)):
            xyz = list(xyz)
            action = 0
            r = rng.random()
            if r < 0.02:
                xyz[int(rng.integers(3))] = float(rng.choice(_CORRUPT))
            elif r < 0.025:
                mid = int(rng.integers(-5, 10_000))
            elif r < 0.03:
                action = int(rng.choice([2, 3, 7]))
            elif r < 0.035:
                continue
            markers.append((mid, action, f.stamp, tuple(xyz)))
        arrays.append(markers)
    return arrays


def check_assemblers(messages: Sequence[tuple], arrays: Sequence[Sequence[tuple]]
                     ) -> tuple[int, list[str]]:  # fmt: skip
    """Feed both assemblers; the skeletons they gave and every broken property."""
    problems: list[str] = []
    given = 0

    def sound(f: SkeletonFrame | None, where: str) -> None:
        nonlocal given
        if f is None:
            return
        given += 1
        if np.asarray(f.positions).shape != (len(JOINTS), 3):
            problems.append(f"{where}: a skeleton of shape {np.asarray(f.positions).shape}")
        elif not (np.isfinite(f.positions).all() and math.isfinite(f.stamp)):
            problems.append(f"{where}: a non-finite skeleton got through")

    tf = OpenNIAssembler()
    for k, (stamp, parent, child, xyz) in enumerate(messages):
        try:
            sound(tf.add(stamp, parent, child, xyz), f"/tf message {k}")
        except Exception as exc:  # the finding
            problems.append(f"/tf message {k}: {type(exc).__name__}: {exc}")
            break
    markers = MarkerAssembler()
    for k, array in enumerate(arrays):
        try:
            for f in markers.frames(array):
                sound(f, f"marker array {k}")
        except Exception as exc:  # the finding
            problems.append(f"marker array {k}: {type(exc).__name__}: {exc}")
            break
    return given, problems


@dataclass
class Case:
    """One fuzz case: what the loop and the assemblers received."""

    seed: int
    case: int
    plan: list
    frames: list[SkeletonFrame]
    arrive: list[float]
    messages: list[tuple]
    arrays: list[list]
    marks: list[bool] | None = None  # damaged frames (None: not known, not checked)


def make_case(take: Sequence[SkeletonFrame], seed: int, case: int) -> Case:
    """Case ``case`` of the campaign of ``seed`` on ``take`` (reproducible)."""
    rng = np.random.default_rng([seed, case])
    plan = draw_plan(rng)
    marks: list[bool] = []
    frames, arrive = damage_stream(take, plan, marks)
    return Case(seed, case, plan, frames, arrive, tf_messages(frames, rng),
                marker_arrays(frames, rng), marks)  # fmt: skip


def run_case(c: Case) -> tuple[int, int, list[str]]:
    """(frames through the loop, skeletons out of the assemblers, problems) of a case."""
    _, _, problems = drive(c.frames, c.arrive, marks=c.marks)
    given, more = check_assemblers(c.messages, c.arrays)
    return len(c.frames), given, problems + more


def save_case(c: Case, path: str | os.PathLike[str], problems: Sequence[str] = ()) -> Path:
    """Write a case to ``path`` (.npz) for :func:`replay_case`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"seed": c.seed, "case": c.case, "plan": c.plan, "problems": list(problems),
            "messages": [[s, p, ch, list(x)] for s, p, ch, x in c.messages],
            "arrays": [[[m, a, s, list(x)] for m, a, s, x in arr] for arr in c.arrays]}  # fmt: skip
    np.savez_compressed(
        path,
        meta=np.array(json.dumps(meta, allow_nan=True)),
        stamps=np.array([f.stamp for f in c.frames], dtype=np.float64),
        users=np.array([f.user_id for f in c.frames], dtype=np.int64),
        positions=np.array([f.positions for f in c.frames], dtype=np.float64).reshape(-1, 15, 3),
        confidence=np.array([f.confidence for f in c.frames], dtype=np.float64).reshape(-1, 15),
        arrive=np.array(c.arrive, dtype=np.float64),
        marks=np.array(c.marks if c.marks is not None else [], dtype=bool),
    )
    return path


def load_case(path: str | os.PathLike[str]) -> Case:
    """A case written by :func:`save_case`."""
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        rows = zip(z["stamps"], z["users"], z["positions"], z["confidence"], strict=True)
        frames = [SkeletonFrame(float(s), int(u), p, c) for s, u, p, c in rows]
        arrive = z["arrive"].tolist()
        marks = z["marks"].tolist() if "marks" in z.files and len(z["marks"]) else None
    messages = [(s, p, ch, x) for s, p, ch, x in meta["messages"]]
    arrays = [[(m, a, s, tuple(x)) for m, a, s, x in arr] for arr in meta["arrays"]]
    return Case(meta["seed"], meta["case"], meta["plan"], frames, arrive, messages, arrays,
                marks)  # fmt: skip


def replay_case(path: str | os.PathLike[str]) -> list[str]:
    """Run a saved case again; its problems today (none once the bug is fixed)."""
    return run_case(load_case(path))[2]


#: What the file fuzzing reads: a format's writer's output, or a gesture library.
FILE_TARGETS = ("recording", "azure_kinect", "kinect_v2_rows", "kinect_v2_blocks", "bvh",
                "library")  # fmt: skip
_SUFFIX = {"recording": ".jsonl", "azure_kinect": ".json", "kinect_v2_rows": ".csv",
           "kinect_v2_blocks": ".skeleton", "bvh": ".bvh", "library": ".gbl"}  # fmt: skip


def file_originals(take: Sequence[SkeletonFrame]) -> dict[str, bytes]:
    """Each target's undamaged bytes: 40 frames of ``take`` by each writer; a library of
    three gestures cut from it."""
    import tempfile

    from ..sensing import importers
    from ..sensing.features import features
    from ..sensing.recording import write_recording

    frames = list(take[:40])
    writers = {"recording": write_recording, "azure_kinect": importers.write_azure_kinect,
               "kinect_v2_rows": importers.write_kinect_v2_rows,
               "kinect_v2_blocks": importers.write_kinect_v2_blocks,
               "bvh": importers.write_bvh}  # fmt: skip
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for target, write in writers.items():
            path = Path(tmp) / f"take{_SUFFIX[target]}"
            write(path, frames)
            out[target] = path.read_bytes()
        path = Path(tmp) / "lib.gbl"
        with Recognizer.open(path, clock=lambda: 1.7e9) as rec:
            for k, label in enumerate(("a", "b", "c")):
                rec.teach(label, features(list(take[100 * k : 100 * k + 60])))
        out["library"] = path.read_bytes()
    return out


def damage_bytes(data: bytes, target: str, rng: np.random.Generator) -> bytes:
    """``data`` (a ``target`` file's bytes) truncated, bit-flipped, partly overwritten, a
    line repeated or deleted, or (a library) its schema version or application id changed."""
    b = bytearray(data)
    kinds = ["truncate", "flip", "overwrite", "lines"] + (["header"] * 2 if target == "library"
                                                         else [])  # fmt: skip
    kind = kinds[int(rng.integers(len(kinds)))]
    if kind == "truncate":
        return bytes(b[: int(rng.integers(0, len(b)))])
    if kind == "flip":
        for _ in range(int(rng.integers(1, 9))):
            k = int(rng.integers(len(b)))
            b[k] ^= 1 << int(rng.integers(8))
        return bytes(b)
    if kind == "overwrite":
        k = int(rng.integers(len(b)))
        n = int(rng.integers(1, 64))
        b[k : k + n] = rng.integers(0, 256, min(n, len(b) - k), dtype=np.uint8).tobytes()
        return bytes(b)
    if kind == "header":  # the library's schema version (60) or application id (68)
        at = int(rng.choice([60, 68]))
        b[at : at + 4] = int(rng.integers(0, 2**31)).to_bytes(4, "big")
        return bytes(b)
    lines = bytes(b).split(b"\n")  # a line repeated or deleted
    k = int(rng.integers(len(lines)))
    lines[k : k + 1] = [] if rng.random() < 0.5 else [lines[k], lines[k]]
    return b"\n".join(lines)


def _read_target(target: str, path: Path) -> list[str]:
    """Read a (damaged) file as its reader would; the broken properties."""
    import warnings

    from ..recognition import GestureLibrary, LibraryError
    from ..sensing import importers
    from ..sensing.recording import RecordingError, read_recording

    problems: list[str] = []
    if target == "library":
        before = path.read_bytes()
        try:
            with GestureLibrary.open(path) as lib:
                lib.load()
                if lib.check():
                    problems.append(f"loaded although check() reports {lib.check()[:2]}")
        except LibraryError:
            if path.read_bytes() != before:
                problems.append("a refused library was changed")
        except Exception as exc:  # the finding
            problems.append(f"{type(exc).__name__} instead of LibraryError: {exc}")
        return problems
    readers = {"azure_kinect": importers.read_azure_kinect,
               "kinect_v2_rows": importers.read_kinect_v2_rows,
               "kinect_v2_blocks": importers.read_kinect_v2_blocks,
               "bvh": importers.read_bvh}  # fmt: skip
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if target == "recording":
                frames = list(read_recording(path, strict=True).frames)
            else:
                frames = readers[target](path)
        for f in frames:
            if not (np.isfinite(f.positions).all() and math.isfinite(f.stamp)):
                problems.append("a non-finite frame was read")
                break
    except (RecordingError, importers.SkeletonImportError) as exc:
        if str(path) not in str(exc):
            problems.append(f"the error does not name the file: {exc}")
    except Exception as exc:  # the finding
        problems.append(f"{type(exc).__name__} instead of the reader's error: {exc}")
    return problems


def file_case(originals: dict[str, bytes], seed: int, case: int
              ) -> tuple[str, bytes, list[str]]:  # fmt: skip
    """Case ``case``'s damaged file: (target, its bytes, broken properties)."""
    import tempfile

    rng = np.random.default_rng([seed, case, 1])
    target = FILE_TARGETS[int(rng.integers(len(FILE_TARGETS)))]
    data = damage_bytes(originals[target], target, rng)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"damaged{_SUFFIX[target]}"
        path.write_bytes(data)
        return target, data, _read_target(target, path)


def save_file(path: str | os.PathLike[str], target: str, data: bytes) -> Path:
    """Write a damaged file and its ``.json`` (the target) for :func:`replay_file`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    path.with_suffix(".json").write_text(json.dumps({"target": target}) + "\n")
    return path


def replay_file(path: str | os.PathLike[str]) -> list[str]:
    """Read a saved damaged file again (a copy: a library may be written); its problems."""
    import shutil
    import tempfile

    path = Path(path)
    target = json.loads(path.with_suffix(".json").read_text())["target"]
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / f"damaged{_SUFFIX[target]}"
        shutil.copyfile(path, copy)
        return _read_target(target, copy)


@dataclass
class FuzzReport:
    seed: int
    cases: int = 0
    frames: int = 0  # through the loop
    skeletons: int = 0  # out of the assemblers
    messages: int = 0  # /tf messages and markers into the assemblers
    files: int = 0  # damaged files read
    failures: list[dict] = field(default_factory=list)
    seconds: float = 0.0


def campaign_take() -> list[SkeletonFrame]:
    """The recorded take every case damages (the simulated tracker, seed 0)."""
    from ..sim.takes import TEACH_AND_COMMAND, protocol_take

    return list(protocol_take(TEACH_AND_COMMAND(GESTURE, tail=6.0), seed=0).frames)


def run_campaign(seed: int, frames: int | None = 100_000, minutes: float | None = None,
                 out: str | os.PathLike[str] | None = None, first_case: int = 0,
                 cases: int | None = None,
                 progress: Callable[[FuzzReport], None] | None = None) -> FuzzReport:  # fmt: skip
    """Cases ``first_case``, ``first_case + 1``… of ``seed`` until ``frames`` frames went
    through the loop, ``minutes`` passed or ``cases`` ran (whichever comes first; at least
    one case). Failing cases are saved to ``out`` (if given)."""
    take = campaign_take()
    originals = file_originals(take)
    report = FuzzReport(seed)
    t0 = time.perf_counter()
    k = first_case
    while True:
        c = make_case(take, seed, k)
        n, given, problems = run_case(c)
        report.cases += 1
        report.frames += n
        report.skeletons += given
        report.messages += len(c.messages) + sum(len(a) for a in c.arrays)
        target, data, file_problems = file_case(originals, seed, k)
        report.files += 1
        if file_problems:
            entry = {"case": k, "target": target, "problems": file_problems}
            if out is not None:
                entry["file"] = str(save_file(Path(out) / f"fuzz-{seed}-{k}-{target}.bin",
                                              target, data))  # fmt: skip
            report.failures.append(entry)
        if problems:
            entry = {"case": k, "plan": c.plan, "problems": problems}
            if out is not None:
                entry["file"] = str(save_case(c, Path(out) / f"fuzz-{seed}-{k}.npz", problems))
            report.failures.append(entry)
        report.seconds = time.perf_counter() - t0
        if progress:
            progress(report)
        k += 1
        if cases is not None and report.cases >= cases:
            break
        if frames is not None and report.frames >= frames:
            break
        if minutes is not None and report.seconds >= 60.0 * minutes:
            break
    return report


def main_fuzz(args: Any) -> int:
    """``gesturebot fuzz``: a campaign; exit 1 if any case failed."""
    seed = fuzz_seed() if args.seed is None else int(args.seed)
    frames = None if args.minutes is not None and args.frames is None else (args.frames or 100_000)
    print(f"fuzz seed {seed} (replay: gesturebot fuzz --seed {seed}"
          + (f" --case {args.case}" if args.case is not None else "") + ")")  # fmt: skip
    from ..progress import bar

    with bar(None, "cases", unit="case") as tick:
        report = run_campaign(seed, frames, args.minutes, args.out,
                              first_case=args.case or 0,
                              cases=1 if args.case is not None else None,
                              progress=lambda r: tick(r.cases, None))  # fmt: skip
    print(f"{report.cases} cases, {report.frames} frames through the loop, "
          f"{report.messages} /tf messages and markers ({report.skeletons} skeletons out), "
          f"{report.files} damaged files, {len(report.failures)} failing, in "
          f"{report.seconds:.0f} s")  # fmt: skip
    for f in report.failures:
        print(f"FAILED case {f['case']} {f.get('plan', f.get('target'))}: "
              f"{'; '.join(f['problems'][:3])}"
              + (f" -> {f['file']}" if "file" in f else ""))  # fmt: skip
    return 1 if report.failures else 0
