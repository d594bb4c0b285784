"""Recorded skeleton streams: a documented, line-oriented file format, a writer and a reader.

Format ``gesturebot-skeleton`` version 1 (docs/recordings.md): UTF-8 JSON Lines, one
object per line.

* Line 1, the header: ``{"format": "gesturebot-skeleton", "version": 1, "units": "m",
  "frame": "sensor (REP 103: x forward, y left, z up)", "joints": [the 15 names],
  "source": "..."}``.
* A frame: ``{"t": stamp_s, "user": id, "p": [45 numbers: x, y, z per joint in the
  header's order], "c": [15 confidences]}``.
* A labelled segment: ``{"segment": "label", "user": id, "start": s, "end": s}``.

Numbers are written with Python's shortest round-trip repr, so a take read back is equal
to the take written, bit for bit. Time stamps increase per user. No pickle.

Bad files: :func:`read_recording` reports every damaged line with the file and line
number — truncated (no closing newline or broken JSON), missing or extra values, NaN,
time going backwards, an unknown joint order — and, unless ``strict``, skips it with a
warning and keeps the rest, so a long recording with one bad line still plays.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .skeleton import JOINTS, SkeletonFrame

__all__ = ["FORMAT", "Recording", "RecordingError", "Segment", "SkeletonWriter",
           "read_recording", "write_recording"]  # fmt: skip

FORMAT = "gesturebot-skeleton"
VERSION = 1


class RecordingError(ValueError):
    """A recording that cannot be read (strict mode), with ``path`` and ``line``."""

    def __init__(self, path: str, line: int, message: str) -> None:
        super().__init__(f"{path}:{line}: {message}")
        self.path, self.line = path, line


@dataclass(frozen=True)
class Segment:
    """A labelled interval of one user's frames (s)."""

    label: str
    user: int
    start: float
    end: float


@dataclass
class Recording:
    """A read recording: its header, frames (file order), segments and the problems
    found (``(line, message)`` for each skipped line)."""

    header: dict
    frames: list[SkeletonFrame] = field(default_factory=list)
    segments: list[Segment] = field(default_factory=list)
    problems: list[tuple[int, str]] = field(default_factory=list)

    def frames_of(self, user: int, start: float = -math.inf, end: float = math.inf):
        """``user``'s frames with stamps in [start, end]."""
        return [f for f in self.frames if f.user_id == user and start <= f.stamp <= end]

    def takes(self) -> Iterator[tuple[Segment, list[SkeletonFrame]]]:
        """Each segment with its frames."""
        for s in self.segments:
            yield s, self.frames_of(s.user, s.start, s.end)


class SkeletonWriter:
    """Writes a recording; use as a context manager. ``source`` names where the frames
    came from (free text, kept in the header)."""

    def __init__(self, path: str | Path, source: str = "") -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("w", encoding="utf-8", newline="\n")
        self._last: dict[int, float] = {}
        header = {"format": FORMAT, "version": VERSION, "units": "m",
                  "frame": "sensor (REP 103: x forward, y left, z up)",
                  "joints": list(JOINTS), "source": source}  # fmt: skip
        self._write(header)

    def _write(self, obj: dict) -> None:
        self._file.write(json.dumps(obj, allow_nan=False, separators=(",", ":")) + "\n")

    def frame(self, f: SkeletonFrame) -> None:
        """Append one frame (its stamp must be later than the user's previous one)."""
        last = self._last.get(f.user_id)
        if last is not None and not f.stamp > last:
            raise ValueError(f"user {f.user_id}: stamp {f.stamp!r} does not follow {last!r}")
        self._last[f.user_id] = f.stamp
        self._write({"t": float(f.stamp), "user": int(f.user_id),
                     "p": [float(v) for v in f.positions.ravel()],
                     "c": [float(v) for v in f.confidence]})  # fmt: skip

    def frames(self, frames: Iterable[SkeletonFrame]) -> None:
        for f in frames:
            self.frame(f)

    def segment(self, label: str, user: int, start: float, end: float) -> None:
        """Label one user's frames from ``start`` to ``end`` (s)."""
        if not (isinstance(label, str) and label):
            raise ValueError(f"a segment needs a non-empty label, got {label!r}")
        if not (math.isfinite(start) and math.isfinite(end) and start <= end):
            raise ValueError(f"segment times must be finite with start ≤ end: {start!r}, {end!r}")
        self._write({"segment": label, "user": int(user), "start": float(start),
                     "end": float(end)})  # fmt: skip

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()

    def __enter__(self) -> SkeletonWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_recording(path: str | Path, frames: Iterable[SkeletonFrame],
                    segments: Iterable[Segment] = (), source: str = "") -> Path:  # fmt: skip
    """Write ``frames`` and ``segments`` to ``path``; returns the path."""
    with SkeletonWriter(path, source) as w:
        w.frames(frames)
        for s in segments:
            w.segment(s.label, s.user, s.start, s.end)
    return Path(path)


def read_recording(path: str | Path, strict: bool = False) -> Recording:
    """Read a recording. Damaged lines raise :class:`RecordingError` when ``strict``;
    otherwise each is skipped with a warning naming the file and line, and listed in
    :attr:`Recording.problems`."""
    path = Path(path)
    name = str(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RecordingError(name, 0, f"cannot read: {exc}") from exc
    lines = data.split(b"\n")
    complete = data.endswith(b"\n")
    if complete:
        lines = lines[:-1]
    if not lines or not lines[0].strip():
        raise RecordingError(name, 1, "empty file: no header")
    try:
        header = json.loads(lines[0])
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise RecordingError(name, 1, f"the header is not JSON: {exc}") from exc
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise RecordingError(name, 1, f"not a {FORMAT} recording")
    if header.get("version") != VERSION:
        raise RecordingError(name, 1, f"version {header.get('version')!r}; this reader "
                             f"reads version {VERSION}")  # fmt: skip
    if header.get("joints") != list(JOINTS):
        raise RecordingError(name, 1, "unknown joint order (expected the 15 OpenNI joints)")
    rec = Recording(header)
    last: dict[int, float] = {}

    def problem(line: int, message: str) -> None:
        if strict:
            raise RecordingError(name, line, message)
        rec.problems.append((line, message))
        warnings.warn(f"{name}:{line}: {message}; line skipped", stacklevel=3)

    for number, raw in enumerate(lines[1:], start=2):
        if not raw.strip():
            continue
        if number == len(lines) and not complete:
            problem(number, "truncated: the last line has no end")
            continue
        try:
            obj = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            problem(number, f"not JSON ({exc.msg if hasattr(exc, 'msg') else exc})")
            continue
        if not isinstance(obj, dict):
            problem(number, "not a JSON object")
            continue
        if "segment" in obj:
            try:
                seg = Segment(str(obj["segment"]), int(obj["user"]), float(obj["start"]),
                              float(obj["end"]))  # fmt: skip
            except (KeyError, TypeError, ValueError) as exc:
                problem(number, f"bad segment: {exc}")
                continue
            if not (math.isfinite(seg.start) and math.isfinite(seg.end) and seg.start <= seg.end):
                problem(number, "bad segment times")
                continue
            rec.segments.append(seg)
            continue
        try:
            t = float(obj["t"])
            user = int(obj["user"])
            p = np.asarray(obj["p"], dtype=np.float64)
            c = np.asarray(obj["c"], dtype=np.float64)
        except (KeyError, TypeError, ValueError) as exc:
            problem(number, f"bad frame: missing or malformed {exc}")
            continue
        if p.shape != (45,) or c.shape != (15,):
            problem(number, f"a frame needs 45 positions and 15 confidences, got "
                    f"{p.size} and {c.size} (missing joints?)")  # fmt: skip
            continue
        if not (math.isfinite(t) and np.all(np.isfinite(p)) and np.all(np.isfinite(c))):
            problem(number, "NaN or infinite value")
            continue
        if user in last and not t > last[user]:
            problem(number, f"time goes backwards for user {user}: {t!r} after {last[user]!r}")
            continue
        last[user] = t
        rec.frames.append(SkeletonFrame(t, user, p.reshape(15, 3), c))
    return rec
