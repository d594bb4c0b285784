"""A researcher's folder of recorded takes: every file a reader knows, each take labelled
with the person who made it and the gesture it is.

Layout (docs/recordings.md):

* ``takes.csv`` at the top of the folder, if present, lists the takes and nothing else is
  read: ``file,person,label,start,end`` (a header line; ``file`` relative to the folder;
  ``start``/``end`` in s on the file's own clock, empty for the whole file). Takes inside
  long recordings (ROS bags, Azure Kinect sessions) are labelled this way.
* Otherwise, one take per file at ``<person>/<label>/<any name>.<ext>``; and project
  recordings (``.jsonl``) anywhere, whose labelled segments are the takes (person: the
  header's ``person`` if it has one, else the folder it is in, else its name).

A take labelled ``negative`` or ``negative_<anything>`` is a negative: a motion no gesture
should match (an everyday motion, a gesture never taught).

Readers by extension: ``.jsonl`` project recordings, ``.json`` Azure Kinect Body Tracking,
``.csv``/``.txt`` Kinect v2 rows, ``.skeleton`` Kinect v2 blocks, ``.bvh`` BVH, ``.bag`` (or
a directory with ``metadata.yaml``) a ROS bag of openni_tracker's ``/tf``; and, by their
content whatever their name, binary Kinect v2 takes (the real ``kinect-v2-takes``
recordings: ``<person>/<gesture>/ex_K_moderate``)
(:mod:`gesturebot.sensing.importers`, :mod:`~gesturebot.sensing.recording`,
:mod:`~gesturebot.sensing.rosbag`).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from .importers import (
    SkeletonImportError,
    is_kinect_v2_binary,
    read_azure_kinect,
    read_bvh,
    read_kinect_v2_binary,
    read_kinect_v2_blocks,
    read_kinect_v2_rows,
)
from .recording import RecordingError, read_recording
from .skeleton import SkeletonFrame

__all__ = ["READERS", "LabelledTake", "is_negative", "load_takes", "read_skeletons"]


@dataclass(frozen=True)
class LabelledTake:
    """One take: who made it, what it is, the tracker's frames of it (one user, oldest
    first), and where it came from (``file`` or ``file@start–end``)."""

    person: str
    label: str
    frames: tuple[SkeletonFrame, ...]
    source: str

    @property
    def negative(self) -> bool:
        """A motion no gesture should match (label ``negative`` or ``negative_…``)."""
        return is_negative(self.label)


def is_negative(label: str) -> bool:
    """``negative`` or ``negative_<anything>``."""
    return label == "negative" or label.startswith("negative_")


def _bag(path: Path) -> list[SkeletonFrame]:
    from .rosbag import read_tf_bag

    try:
        return read_tf_bag(path)
    except Exception as exc:  # rosbags raises its own kinds for damaged bags
        raise SkeletonImportError(path, 0, f"cannot read the bag: {exc}") from None


#: Extension → reader of one file's frames.
READERS: dict[str, Callable[[Path], list[SkeletonFrame]]] = {
    ".json": read_azure_kinect,
    ".csv": read_kinect_v2_rows,
    ".txt": read_kinect_v2_rows,
    ".skeleton": read_kinect_v2_blocks,
    ".bvh": read_bvh,
    ".bag": _bag,
}


def read_skeletons(path: str | Path) -> list[SkeletonFrame]:
    """Every frame of a file (or ROS 2 bag directory) a reader knows."""
    path = Path(path)
    if path.is_dir() and (path / "metadata.yaml").exists():
        return _bag(path)
    if path.suffix.lower() == ".jsonl":
        return read_recording(path, strict=True).frames
    if path.is_file() and is_kinect_v2_binary(path):  # known by its content, whatever its name
        return read_kinect_v2_binary(path)
    reader = READERS.get(path.suffix.lower())
    if reader is None and path.is_file() and is_kinect_v2_binary(path, damaged=True):
        return read_kinect_v2_binary(path)  # one damaged after its name: refused, with where
    if reader is None:
        raise SkeletonImportError(path, 0, f"no reader for {path.suffix!r} files; known: "
                                           f".jsonl, {', '.join(READERS)}, and binary "
                                           "Kinect v2 takes by their content")  # fmt: skip
    return reader(path)


def _cut(frames, start: float, end: float):
    return tuple(f for f in frames if start <= f.stamp <= end)


def _one_user(frames: list[SkeletonFrame]) -> list[SkeletonFrame]:
    users: dict[int, int] = {}
    for f in frames:
        users[f.user_id] = users.get(f.user_id, 0) + 1
    if len(users) <= 1:
        return frames
    main = max(users, key=lambda u: (users[u], -u))
    return [f for f in frames if f.user_id == main]


def load_takes(folder: str | Path) -> tuple[list[LabelledTake], list[str]]:
    """The takes of ``folder`` and the problems met (``file:line: message`` per damaged or
    unlabelled file; such files are left out, the rest is read). Takes come in file order
    (sorted paths), then segment order."""
    root = Path(folder)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: not a folder of recordings")
    takes: list[LabelledTake] = []
    problems: list[str] = []
    listing = root / "takes.csv"
    if listing.exists():
        return _from_listing(root, listing)
    for path in sorted(p for p in root.rglob("*") if p.is_file() or (p / "metadata.yaml").exists()):
        rel = path.relative_to(root)
        if any(part.startswith(".") for part in rel.parts) or path.name == "metadata.yaml":
            continue
        if path.suffix.lower() == ".jsonl":
            try:
                rec = read_recording(path, strict=True)
            except RecordingError as exc:
                problems.append(str(exc))
                continue
            person = str(rec.header.get("person") or (rel.parts[-2] if len(rel.parts) > 1
                                                      else path.stem))  # fmt: skip
            for seg, frames in rec.takes():
                takes.append(LabelledTake(person, seg.label, tuple(frames),
                                          f"{rel}@{seg.start:.3f}–{seg.end:.3f}"))  # fmt: skip
            continue
        known = path.suffix.lower() in READERS or path.is_dir()
        if not known and not is_kinect_v2_binary(path, damaged=True):
            continue
        if len(rel.parts) < 3:
            problems.append(f"{path}:0: cannot tell the person and gesture: put it at "
                            "<person>/<label>/<file> or list it in takes.csv")  # fmt: skip
            continue
        try:
            frames = _one_user(read_skeletons(path))
        except (SkeletonImportError, RecordingError) as exc:
            problems.append(str(exc))
            continue
        takes.append(LabelledTake(rel.parts[-3], rel.parts[-2], tuple(frames), str(rel)))
    return takes, problems


def _from_listing(root: Path, listing: Path) -> tuple[list[LabelledTake], list[str]]:
    takes: list[LabelledTake] = []
    problems: list[str] = []
    cache: dict[str, list[SkeletonFrame] | None] = {}
    with listing.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    for number, row in enumerate(rows, start=1):
        if number == 1 and row and row[0].strip().lower() == "file":
            continue
        if not row or not "".join(row).strip() or row[0].startswith("#"):
            continue
        if len(row) not in (3, 5):
            problems.append(f"{listing}:{number}: expected file,person,label[,start,end]")
            continue
        name, person, label = (c.strip() for c in row[:3])
        try:
            start = float(row[3]) if len(row) == 5 and row[3].strip() else -math.inf
            end = float(row[4]) if len(row) == 5 and row[4].strip() else math.inf
        except ValueError:
            problems.append(f"{listing}:{number}: start and end must be numbers of seconds")
            continue
        if not (person and label) or not start < end:
            problems.append(f"{listing}:{number}: needs a person, a label and start < end")
            continue
        if name not in cache:
            try:
                cache[name] = _one_user(read_skeletons(root / name))
            except (SkeletonImportError, RecordingError, FileNotFoundError) as exc:
                cache[name] = None
                problems.append(str(exc))
        frames = cache[name]
        if frames is None:
            continue
        cut = _cut(frames, start, end)
        if len(cut) < 2:
            problems.append(f"{listing}:{number}: fewer than two frames of {name} between "
                            f"{start} and {end} s")  # fmt: skip
            continue
        src = name if math.isinf(start) and math.isinf(end) else f"{name}@{start:g}–{end:g}"
        takes.append(LabelledTake(person, label, cut, src))
    return takes, problems
