"""Skeletons from what real sensors and motion capture export, onto the project's 15
OpenNI joints in the sensor frame (REP 103: x forward, y left, z up; metres; the user's own
left and right) — and writers of the same formats, so tests and users can make files.

Formats (docs/recordings.md has the joint maps and the axes):

* **Azure Kinect Body Tracking**, the offline processor's JSON (``.json``):
  ``{"joint_names": [32 names], "frames": [{"timestamp_usec": …, "bodies":
  [{"body_id": …, "joint_positions": [[x, y, z] × 32]}]}]}`` — millimetres, the depth
  camera's axes (x right, y down, z forward). :func:`read_azure_kinect`, :func:`write_azure_kinect`.
* **Kinect v2** skeletons, 25 joints in camera space (metres; x to the sensor's left, y up,
  z forward): one frame per row (``.csv`` / ``.txt``: time in s, then x y z of the 25
  joints in the SDK's ``JointType`` order, optionally a tracking state 0/1/2 after each
  joint's z; comma- or space-separated; a header line and ``#`` comments are skipped) —
  :func:`read_kinect_v2_rows`, :func:`write_kinect_v2_rows`; or one block per frame (the
  ``.skeleton`` layout of the NTU RGB+D datasets: frame count; per frame a body count, per
  body a line of 10 body values whose first is the tracking id, the joint count 25, then 25
  lines of 12 values: x y z, depth and colour pixel, orientation w x y z, tracking state;
  30 Hz) — :func:`read_kinect_v2_blocks`, :func:`write_kinect_v2_blocks`; or one take per
  binary file, as .NET's BinaryWriter writes it (the gesture's name, the frame count, 21
  joints × x y z float32 per frame, then the time stamps; recorded at 90 Hz with the
  ticks that had no new sensor frame written as zeros; recognised by its content, not by
  its name, which has no extension) — :func:`read_kinect_v2_binary`,
  :func:`write_kinect_v2_binary`. Its errors give the byte offset where a line would be.
* **BVH** motion capture (``.bvh``): the hierarchy, then the motion; joints are found by
  their usual names (Mixamo, CMU, the project's own), positions by forward kinematics
  (rotation channels in the order written, degrees; position channels on any joint);
  the performer faces +z with y up, seen by a sensor 3 m in front; units guessed from the
  skeleton's height (taller than 3 units: centimetres) unless ``scale`` is given.
  :func:`read_bvh`, :func:`write_bvh` (every joint with position channels, no rotation).

Every reader returns frames (one user per file, time in s from the file's first frame)
and raises :class:`SkeletonImportError` — a ``ValueError`` whose message starts with
``file:line:`` — for a damaged file: truncated, malformed numbers, NaN, a frame with the
wrong number of joints, time that does not increase, an unknown layout.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from .skeleton import (
    CONFIDENCE_ESTIMATED,
    CONFIDENCE_LOST,
    CONFIDENCE_TRACKED,
    JOINTS,
    SkeletonFrame,
)

__all__ = [
    "AZURE_JOINTS",
    "AZURE_TO_OPENNI",
    "KINECT_V2_BINARY_JOINTS",
    "KINECT_V2_BINARY_TO_OPENNI",
    "KINECT_V2_JOINTS",
    "KINECT_V2_TO_OPENNI",
    "SkeletonImportError",
    "is_kinect_v2_binary",
    "read_azure_kinect",
    "read_bvh",
    "read_kinect_v2_binary",
    "read_kinect_v2_blocks",
    "read_kinect_v2_rows",
    "write_azure_kinect",
    "write_bvh",
    "write_kinect_v2_binary",
    "write_kinect_v2_blocks",
    "write_kinect_v2_rows",
]


class SkeletonImportError(ValueError):
    """A file an importer cannot read: ``path:line: message`` (line 0: the whole file)."""

    def __init__(self, path: str | Path, line: int, message: str) -> None:
        super().__init__(f"{path}:{line}: {message}")
        self.path, self.line = str(path), line


#: Azure Kinect Body Tracking's 32 joints (k4abt_joint_id_t order).
AZURE_JOINTS: tuple[str, ...] = (
    "PELVIS", "SPINE_NAVEL", "SPINE_CHEST", "NECK", "CLAVICLE_LEFT", "SHOULDER_LEFT",
    "ELBOW_LEFT", "WRIST_LEFT", "HAND_LEFT", "HANDTIP_LEFT", "THUMB_LEFT", "CLAVICLE_RIGHT",
    "SHOULDER_RIGHT", "ELBOW_RIGHT", "WRIST_RIGHT", "HAND_RIGHT", "HANDTIP_RIGHT",
    "THUMB_RIGHT", "HIP_LEFT", "KNEE_LEFT", "ANKLE_LEFT", "FOOT_LEFT", "HIP_RIGHT",
    "KNEE_RIGHT", "ANKLE_RIGHT", "FOOT_RIGHT", "HEAD", "NOSE", "EYE_LEFT", "EAR_LEFT",
    "EYE_RIGHT", "EAR_RIGHT",
)  # fmt: skip
#: OpenNI joint → the Azure joint that stands for it (OpenNI's torso is the middle of the
#: trunk: the navel's spine joint; its foot sits at the ankle).
AZURE_TO_OPENNI: dict[str, str] = {
    "head": "HEAD", "neck": "NECK", "torso": "SPINE_NAVEL",
    "left_shoulder": "SHOULDER_LEFT", "left_elbow": "ELBOW_LEFT", "left_hand": "HAND_LEFT",
    "right_shoulder": "SHOULDER_RIGHT", "right_elbow": "ELBOW_RIGHT",
    "right_hand": "HAND_RIGHT", "left_hip": "HIP_LEFT", "left_knee": "KNEE_LEFT",
    "left_foot": "ANKLE_LEFT", "right_hip": "HIP_RIGHT", "right_knee": "KNEE_RIGHT",
    "right_foot": "ANKLE_RIGHT",
}  # fmt: skip
#: Kinect v2's 25 joints (the SDK's JointType order).
KINECT_V2_JOINTS: tuple[str, ...] = (
    "SpineBase", "SpineMid", "Neck", "Head", "ShoulderLeft", "ElbowLeft", "WristLeft",
    "HandLeft", "ShoulderRight", "ElbowRight", "WristRight", "HandRight", "HipLeft",
    "KneeLeft", "AnkleLeft", "FootLeft", "HipRight", "KneeRight", "AnkleRight", "FootRight",
    "SpineShoulder", "HandTipLeft", "ThumbLeft", "HandTipRight", "ThumbRight",
)  # fmt: skip
#: OpenNI joint → Kinect v2 joint. OpenNI's neck is the point between the shoulders
#: (SpineShoulder; Kinect v2's Neck is higher, under the head), its torso the middle of the
#: spine, its foot the ankle.
KINECT_V2_TO_OPENNI: dict[str, str] = {
    "head": "Head", "neck": "SpineShoulder", "torso": "SpineMid",
    "left_shoulder": "ShoulderLeft", "left_elbow": "ElbowLeft", "left_hand": "HandLeft",
    "right_shoulder": "ShoulderRight", "right_elbow": "ElbowRight", "right_hand": "HandRight",
    "left_hip": "HipLeft", "left_knee": "KneeLeft", "left_foot": "AnkleLeft",
    "right_hip": "HipRight", "right_knee": "KneeRight", "right_foot": "AnkleRight",
}  # fmt: skip
_KINECT_RATE_HZ = 30.0
_V2_INDEX = [KINECT_V2_JOINTS.index(KINECT_V2_TO_OPENNI[j]) for j in JOINTS]


def _read_text(path: str | Path) -> str:
    try:
        return Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SkeletonImportError(path, 0, f"cannot read: {exc}") from exc


def _frame(path, line, stamp, positions, confidence=None, user=1) -> SkeletonFrame:
    positions = np.asarray(positions, dtype=np.float64)
    if not np.all(np.isfinite(positions)):
        raise SkeletonImportError(path, line, "NaN or infinite joint position")
    conf = np.full(len(JOINTS), CONFIDENCE_TRACKED) if confidence is None else confidence
    return SkeletonFrame(float(stamp), int(user), positions, np.asarray(conf, dtype=np.float64))


def _increasing(path, frames_lines: list[tuple[int, SkeletonFrame]]) -> list[SkeletonFrame]:
    for (_, a), (line, b) in itertools.pairwise(frames_lines):
        if not b.stamp > a.stamp:
            raise SkeletonImportError(path, line, f"time does not increase: {b.stamp!r} s "
                                                  f"after {a.stamp!r} s")  # fmt: skip
    if len(frames_lines) < 2:
        raise SkeletonImportError(path, 0, f"{len(frames_lines)} frame(s): a take needs two")
    return [f for _, f in frames_lines]


# ------------------------------------------------------------------ Azure Kinect JSON
def _azure_to_sensor(p_mm: np.ndarray) -> np.ndarray:
    """Depth-camera axes (x right, y down, z forward), mm → REP 103, m."""
    return np.stack([p_mm[..., 2], -p_mm[..., 0], -p_mm[..., 1]], axis=-1) / 1000.0


def _element_lines(text: str, key: str) -> list[int]:
    """Line numbers (1-based) where each element of the top-level array ``key`` begins."""
    at = text.find(f'"{key}"')
    if at < 0:
        return []
    pos = text.find("[", at)
    dec = json.JSONDecoder()
    lines = []
    pos += 1
    while True:
        while pos < len(text) and text[pos] in " \t\r\n,":
            pos += 1
        if pos >= len(text) or text[pos] == "]":
            return lines
        lines.append(text.count("\n", 0, pos) + 1)
        try:
            _, pos = dec.raw_decode(text, pos)
        except json.JSONDecodeError:
            return lines


def read_azure_kinect(path: str | Path, body: int | None = None) -> list[SkeletonFrame]:
    """The frames of one body (``body``: its ``body_id``; default the body seen in most
    frames) of an Azure Kinect Body Tracking offline-processor JSON file."""
    text = _read_text(path)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SkeletonImportError(path, exc.lineno, f"not JSON (truncated?): {exc.msg}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("frames"), list):
        raise SkeletonImportError(path, 1, "not an Azure Kinect body-tracking file (no frames)")
    names = doc.get("joint_names", list(AZURE_JOINTS))
    try:
        index = [list(names).index(AZURE_TO_OPENNI[j]) for j in JOINTS]
    except (ValueError, TypeError):
        raise SkeletonImportError(path, 1, "joint_names lacks joints the OpenNI map needs: "
                                  f"{sorted(AZURE_TO_OPENNI.values())}") from None  # fmt: skip
    lines = _element_lines(text, "frames")
    counts: dict[int, int] = {}
    for fr in doc["frames"]:
        for b in fr.get("bodies", []) if isinstance(fr, dict) else []:
            if isinstance(b, dict) and "body_id" in b:
                counts[b["body_id"]] = counts.get(b["body_id"], 0) + 1
    if body is None:
        if not counts:
            raise SkeletonImportError(path, 1, "no body in any frame")
        body = max(counts, key=lambda k: (counts[k], -k))
    out: list[tuple[int, SkeletonFrame]] = []
    t0 = None
    for k, fr in enumerate(doc["frames"]):
        line = lines[k] if k < len(lines) else 1
        if not isinstance(fr, dict) or "timestamp_usec" not in fr:
            raise SkeletonImportError(path, line, f"frame {k} has no timestamp_usec")
        for b in fr.get("bodies", []):
            if not isinstance(b, dict) or b.get("body_id") != body:
                continue
            p = b.get("joint_positions")
            try:
                p = np.asarray(p, dtype=np.float64)
                t = float(fr["timestamp_usec"]) * 1e-6
            except (TypeError, ValueError):
                raise SkeletonImportError(path, line, f"frame {k}: malformed numbers") from None
            if p.shape != (len(names), 3):
                raise SkeletonImportError(path, line, f"frame {k}: body {body} has "
                                          f"{p.size // 3 if p.ndim else 0} joint positions, "
                                          f"expected {len(names)}")  # fmt: skip
            t0 = t if t0 is None else t0
            out.append((line, _frame(path, line, t - t0, _azure_to_sensor(p[index]))))
    return _increasing(path, out)


def write_azure_kinect(path: str | Path, frames: Iterable[SkeletonFrame]) -> Path:
    """Write one user's frames as an Azure Kinect Body Tracking JSON file (the 32 joints;
    those OpenNI lacks are put at their nearest OpenNI joint)."""
    nearest = {"PELVIS": "torso", "SPINE_CHEST": "neck", "CLAVICLE_LEFT": "neck",
               "CLAVICLE_RIGHT": "neck", "WRIST_LEFT": "left_hand", "HANDTIP_LEFT": "left_hand",
               "THUMB_LEFT": "left_hand", "WRIST_RIGHT": "right_hand",
               "HANDTIP_RIGHT": "right_hand", "THUMB_RIGHT": "right_hand",
               "FOOT_LEFT": "left_foot", "FOOT_RIGHT": "right_foot"}  # fmt: skip
    inverse = {v: k for k, v in AZURE_TO_OPENNI.items()}
    rows = []
    for f in frames:
        p = f.positions
        mm = np.stack([-p[:, 1], -p[:, 2], p[:, 0]], axis=1) * 1000.0
        joints = []
        for name in AZURE_JOINTS:
            o = inverse.get(name) or nearest.get(name, "head")
            joints.append([float(v) for v in mm[JOINTS.index(o)]])
        rows.append({"frame_id": len(rows), "num_bodies": 1,
                     "timestamp_usec": round(f.stamp * 1e6),
                     "bodies": [{"body_id": 1, "joint_positions": joints}]})  # fmt: skip
    doc = {"k4abt_sdk_version": "1.1.2", "joint_names": list(AZURE_JOINTS), "frames": []}
    text = json.dumps(doc, indent=1)
    body = ",\n".join(json.dumps(r) for r in rows)
    Path(path).write_text(text.replace('"frames": []', '"frames": [\n' + body + "\n]") + "\n",
                          encoding="utf-8")  # fmt: skip
    return Path(path)


# ------------------------------------------------------------------ Kinect v2
def _v2_to_sensor(p: np.ndarray) -> np.ndarray:
    """Kinect v2 camera space (x to the sensor's left, y up, z forward) → REP 103."""
    return np.stack([p[..., 2], p[..., 0], p[..., 1]], axis=-1)


def _v2_confidence(states: np.ndarray | None) -> np.ndarray | None:
    if states is None:
        return None
    s = states[_V2_INDEX]
    return np.where(s >= 2, CONFIDENCE_TRACKED, np.where(s >= 1, CONFIDENCE_ESTIMATED,
                                                         CONFIDENCE_LOST))  # fmt: skip


def _numbers(path, line: int, text: str) -> list[float]:
    try:
        values = [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        raise SkeletonImportError(path, line, "malformed number") from None
    if any(math.isnan(v) or math.isinf(v) for v in values):
        raise SkeletonImportError(path, line, "NaN or infinite value")
    return values


def read_kinect_v2_rows(path: str | Path) -> list[SkeletonFrame]:
    """Kinect v2 frames, one per row: t (s), then 25 × (x, y, z) or 25 × (x, y, z, state)."""
    out: list[tuple[int, SkeletonFrame]] = []
    lines = _read_text(path).split("\n")
    for number, raw in enumerate(lines, start=1):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        if number == 1 and not (s[0].isdigit() or s[0] in "+-."):
            continue  # a header
        v = _numbers(path, number, s)
        if len(v) == 1 + 25 * 3:
            p, states = np.asarray(v[1:]).reshape(25, 3), None
        elif len(v) == 1 + 25 * 4:
            a = np.asarray(v[1:]).reshape(25, 4)
            p, states = a[:, :3], a[:, 3]
        else:
            trunc = " (truncated?)" if number >= len(lines) - 1 else ""
            raise SkeletonImportError(path, number, f"{len(v)} values: a row is t and 25 joints "
                                      f"× 3 (76 values) or × 4 with the tracking state (101)"
                                      f"{trunc}")  # fmt: skip
        frame = _frame(path, number, v[0], _v2_to_sensor(p[_V2_INDEX]), _v2_confidence(states))
        out.append((number, frame))
    return _increasing(path, out)


def write_kinect_v2_rows(path: str | Path, frames: Iterable[SkeletonFrame]) -> Path:
    """Write frames as Kinect v2 rows (t, then x y z state per joint, comma-separated; the
    joints OpenNI lacks at their nearest OpenNI joint)."""
    lines = ["t," + ",".join(f"{j}_{c}" for j in KINECT_V2_JOINTS for c in "xyzs")]
    for f in frames:
        cam = _v2_from_sensor(f)
        vals = [repr(float(f.stamp))]
        for k in range(25):
            vals += [repr(float(x)) for x in cam[k]] + ["2"]
        lines.append(",".join(vals))
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
    return Path(path)


def _v2_from_sensor(f: SkeletonFrame) -> np.ndarray:
    p = f.positions
    cam = np.stack([p[:, 1], p[:, 2], p[:, 0]], axis=1)
    nearest = {"SpineBase": "torso", "Neck": "neck", "WristLeft": "left_hand",
               "WristRight": "right_hand", "FootLeft": "left_foot", "FootRight": "right_foot",
               "HandTipLeft": "left_hand", "ThumbLeft": "left_hand",
               "HandTipRight": "right_hand", "ThumbRight": "right_hand"}  # fmt: skip
    inverse = {v: k for k, v in KINECT_V2_TO_OPENNI.items()}
    return np.stack([cam[JOINTS.index(inverse.get(j) or nearest[j])] for j in KINECT_V2_JOINTS])


def read_kinect_v2_blocks(path: str | Path, body: int | None = None) -> list[SkeletonFrame]:
    """Kinect v2 frames, one block per frame (the NTU RGB+D ``.skeleton`` layout), of one
    body (``body``: its tracking id; default the body seen in most frames); 30 Hz."""
    lines = _read_text(path).split("\n")
    pos = 0

    def take() -> tuple[int, list[float]]:
        nonlocal pos
        while pos < len(lines) and not lines[pos].strip():
            pos += 1
        if pos >= len(lines):
            raise SkeletonImportError(path, len(lines), "the file ends inside a frame (truncated)")
        pos += 1
        return pos, _numbers(path, pos, lines[pos - 1])

    line, v = take()
    if len(v) != 1 or v[0] != int(v[0]) or v[0] < 0:
        raise SkeletonImportError(path, line, "the first line must be the number of frames")
    per_body: dict[int, list[tuple[int, SkeletonFrame]]] = {}
    for k in range(int(v[0])):
        line, v = take()
        if len(v) != 1 or v[0] != int(v[0]) or v[0] < 0:
            raise SkeletonImportError(path, line, f"frame {k}: expected the number of bodies")
        for _ in range(int(v[0])):
            line, info = take()
            if len(info) != 10:
                raise SkeletonImportError(path, line, f"frame {k}: a body line has 10 values, "
                                                      f"got {len(info)}")  # fmt: skip
            bid = int(info[0])
            line, n = take()
            if n != [25.0]:
                raise SkeletonImportError(path, line, f"frame {k}: expected 25 joints, got "
                                                      f"{n[0] if len(n) == 1 else n}")  # fmt: skip
            rows = []
            for _ in range(25):
                jl, jv = take()
                if len(jv) != 12:
                    raise SkeletonImportError(path, jl, f"frame {k}: a joint line has 12 values"
                                                        f", got {len(jv)}")  # fmt: skip
                rows.append(jv)
            a = np.asarray(rows)
            f = _frame(path, line, k / _KINECT_RATE_HZ, _v2_to_sensor(a[_V2_INDEX, :3]),
                       _v2_confidence(a[:, 11]))  # fmt: skip
            per_body.setdefault(bid, []).append((line, f))
    if not per_body:
        raise SkeletonImportError(path, 1, "no body in any frame")
    if body is None:
        body = max(per_body, key=lambda b: (len(per_body[b]), -b))
    if body not in per_body:
        raise SkeletonImportError(path, 1, f"no body with tracking id {body}")
    return _increasing(path, per_body[body])


def write_kinect_v2_blocks(path: str | Path, frames: Sequence[SkeletonFrame],
                           body: int = 72057594037928000) -> Path:  # fmt: skip
    """Write frames (taken to be 30 Hz) as a Kinect v2 ``.skeleton`` block file, one body."""
    out = [str(len(frames))]
    for f in frames:
        out += ["1", f"{body} 0 1 1 1 1 0 0.0 0.0 2", "25"]
        for x, y, z in _v2_from_sensor(f):
            out.append(f"{float(x)!r} {float(y)!r} {float(z)!r} 0 0 0 0 1 0 0 0 2")
    Path(path).write_text("\n".join(out) + "\n", encoding="utf-8")
    return Path(path)


# ------------------------------------------------------------------ Kinect v2, binary takes
#: The 21 joints of a binary Kinect v2 take (the SDK's JointType without its hand tips and
#: thumbs), in the file's order.
KINECT_V2_BINARY_JOINTS: tuple[str, ...] = (
    "SpineBase", "SpineMid", "Neck", "Head", "ShoulderLeft", "ElbowLeft", "WristLeft",
    "HandLeft", "ShoulderRight", "ElbowRight", "WristRight", "HandRight", "HipLeft",
    "KneeLeft", "AnkleLeft", "FootLeft", "HipRight", "KneeRight", "AnkleRight", "FootRight",
    "SpineShoulder",
)  # fmt: skip
#: OpenNI joint → binary take joint: the map the data set's README gives (its feet are
#: Kinect's feet, where :data:`KINECT_V2_TO_OPENNI` takes the ankles).
KINECT_V2_BINARY_TO_OPENNI: dict[str, str] = {
    **KINECT_V2_TO_OPENNI,
    "left_foot": "FootLeft",
    "right_foot": "FootRight",
}
_BIN_INDEX = [KINECT_V2_BINARY_JOINTS.index(KINECT_V2_BINARY_TO_OPENNI[j]) for j in JOINTS]
_BIN_COMPONENTS = 3 * len(KINECT_V2_BINARY_JOINTS)
_BIN_MAX_NAME = 1024  # bytes: longer is no gesture name, and no such file


def _varint(data: bytes, at: int) -> tuple[int, int] | None:
    """.NET's 7-bit encoded length at ``at``: (value, offset after it), None if malformed."""
    value = shift = 0
    for k in range(5):
        if at + k >= len(data):
            return None
        byte = data[at + k]
        value |= (byte & 0x7F) << shift
        if not byte & 0x80:
            return value, at + k + 1
        shift += 7
    return None


def _binary_head(data: bytes) -> tuple[str, int] | None:
    """(name, offset after it) when ``data`` starts with a short printable UTF-8 name and
    has room for the three counts after it, as a binary Kinect v2 take does; else None."""
    got = _varint(data, 0)
    if got is None or not 0 < got[0] <= _BIN_MAX_NAME or got[1] + got[0] + 12 > len(data):
        return None
    n, at = got
    try:
        name = data[at : at + n].decode("utf-8")
    except UnicodeDecodeError:
        return None
    return (name, at + n) if name.isprintable() else None


def _binary_layout(data: bytes) -> tuple[str, int, int, int] | None:
    """(name, speed, frames, offset of the positions) when ``data`` starts as a binary
    Kinect v2 take does (a short UTF-8 name, then the counts with 63 components); else
    None. Only the head is judged; :func:`read_kinect_v2_binary` checks the rest."""
    head = _binary_head(data)
    if head is None:
        return None
    name, at = head
    speed, frames, components = np.frombuffer(data, "<i4", 3, at).tolist()
    if components != _BIN_COMPONENTS or frames < 0:
        return None
    return name, speed, frames, at + 12


def is_kinect_v2_binary(path: str | Path, *, damaged: bool = False) -> bool:
    """Whether ``path``'s content is a binary Kinect v2 take (whatever its name says).
    ``damaged``: also when only its head (a printable name and room for the counts) is
    one's, so that a take damaged after its name is read, and refused, not passed over."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(1 + 5 + _BIN_MAX_NAME + 12)
    except OSError:
        return False
    if damaged:
        return _binary_head(head) is not None
    return _binary_layout(head) is not None


def read_kinect_v2_binary(path: str | Path) -> list[SkeletonFrame]:
    """A binary Kinect v2 take (the ``kinect-v2-takes`` layout, as .NET's BinaryWriter
    writes it, little-endian): the gesture's name (a 7-bit length prefix, UTF-8), int32
    speed, int32 frames F, int32 components C = 63, F × C float32 (21 joints × x y z, m,
    Kinect camera space: x to the sensor's left, y up, z away), int32 F again, F float32
    time stamps (s). Frames that are all zeros (the recorder's ticks without a new sensor
    frame) are dropped; the rest become frames in REP 103 (x = z, y = x, z = y), time from
    the first kept frame. Errors give the byte offset: ``path:offset: message``."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise SkeletonImportError(path, 0, f"cannot read: {exc}") from exc
    head = _binary_head(data)
    if head is None:
        raise SkeletonImportError(
            path,
            0,
            "not a binary Kinect v2 take (a length-prefixed name, then int32 speed, "
            f"frames and {_BIN_COMPONENTS} components)",
        )
    _, at0 = head
    _, frames, components = np.frombuffer(data, "<i4", 3, at0).tolist()
    if components != _BIN_COMPONENTS:
        raise SkeletonImportError(
            path,
            at0 + 8,
            f"{components} components a frame: a binary Kinect v2 take has "
            f"{_BIN_COMPONENTS} (21 joints × x y z)",
        )
    if frames < 0:
        raise SkeletonImportError(path, at0 + 4, f"{frames} frames")
    count, at = frames, at0 + 12
    size = count * _BIN_COMPONENTS * 4
    if at + size + 4 > len(data):
        raise SkeletonImportError(
            path,
            len(data),
            f"truncated: {count} frames need {size + 4} more bytes from offset {at}",
        )
    joints = len(KINECT_V2_BINARY_JOINTS)
    values = np.frombuffer(data, "<f4", count * _BIN_COMPONENTS, at).reshape(count, joints, 3)
    stamps_at = at + size
    (stamps,) = np.frombuffer(data, "<i4", 1, stamps_at).tolist()
    if stamps != count:
        raise SkeletonImportError(path, stamps_at, f"{stamps} time stamps for {count} frames")
    end = stamps_at + 4 + 4 * count
    if end > len(data):
        raise SkeletonImportError(
            path,
            len(data),
            f"truncated: {count} time stamps need {4 * count} bytes from offset {stamps_at + 4}",
        )
    if end < len(data):
        raise SkeletonImportError(path, end, f"{len(data) - end} bytes after the time stamps")
    times = np.frombuffer(data, "<f4", count, stamps_at + 4).astype(np.float64)
    out: list[tuple[int, SkeletonFrame]] = []
    t0 = None
    flat = values.reshape(count, _BIN_COMPONENTS)
    for k in np.flatnonzero(np.any(flat != 0.0, axis=1)).tolist():
        offset = at + k * _BIN_COMPONENTS * 4
        p = values[k].astype(np.float64)
        if not (np.all(np.isfinite(p)) and math.isfinite(times[k])):
            bad = ~np.isfinite(flat[k])
            where = offset + 4 * int(np.argmax(bad)) if bad.any() else stamps_at + 4 + 4 * k
            raise SkeletonImportError(path, where, f"frame {k}: NaN or infinite value")
        t0 = times[k] if t0 is None else t0
        out.append(
            (
                stamps_at + 4 + 4 * k,
                _frame(path, offset, times[k] - t0, _v2_to_sensor(p[_BIN_INDEX])),
            )
        )
    return _increasing(path, out)


def write_kinect_v2_binary(
    path: str | Path,
    frames: Sequence[SkeletonFrame],
    name: str = "gesture",
    speed: int = 1,
    empty_ticks: int = 2,
    start: float = 0.0,
) -> Path:
    """Write frames as a binary Kinect v2 take (:func:`read_kinect_v2_binary`'s layout),
    each followed by ``empty_ticks`` all-zero frames as the recorder writes them (stamped
    between it and the next); the joints OpenNI lacks at their nearest OpenNI joint (the
    spine base at the torso, the neck at OpenNI's neck, wrists at the hands, ankles at the
    feet); time stamps from ``start`` s (float32, as the format holds them)."""
    inverse = {v: k for k, v in KINECT_V2_BINARY_TO_OPENNI.items()}
    nearest = {
        "SpineBase": "torso",
        "Neck": "neck",
        "WristLeft": "left_hand",
        "WristRight": "right_hand",
        "AnkleLeft": "left_foot",
        "AnkleRight": "right_foot",
    }
    index = [JOINTS.index(inverse.get(j) or nearest[j]) for j in KINECT_V2_BINARY_JOINTS]
    rows, stamps = [], []
    for k, f in enumerate(frames):
        p = f.positions
        rows.append(np.stack([p[:, 1], p[:, 2], p[:, 0]], axis=1)[index].reshape(-1))
        stamps.append(start + f.stamp)
        step = (frames[k + 1].stamp - f.stamp if k + 1 < len(frames) else 1 / 30) / (
            empty_ticks + 1
        )
        for e in range(1, empty_ticks + 1):
            rows.append(np.zeros(_BIN_COMPONENTS))
            stamps.append(start + f.stamp + e * step)
    encoded = name.encode("utf-8")
    if not (0 < len(encoded) <= _BIN_MAX_NAME and name.isprintable()):
        raise ValueError(
            f"a take's name must be 1–{_BIN_MAX_NAME} printable UTF-8 bytes, got {name!r}"
        )
    head, n = bytearray(), len(encoded)
    while True:
        head.append((n & 0x7F) | (0x80 if n > 0x7F else 0))
        n >>= 7
        if not n:
            break
    body = np.asarray(rows, dtype="<f4").tobytes() if rows else b""
    Path(path).write_bytes(
        bytes(head)
        + encoded
        + np.array([speed, len(rows), _BIN_COMPONENTS], "<i4").tobytes()
        + body
        + np.array([len(rows)], "<i4").tobytes()
        + np.asarray(stamps, dtype="<f4").tobytes()
    )
    return Path(path)


# ------------------------------------------------------------------ BVH
#: OpenNI joint → the names a BVH file may give it (lower case, first found wins):
#: Mixamo / MotionBuilder, CMU's ASF-derived files, and :func:`write_bvh`'s own.
BVH_NAMES: dict[str, tuple[str, ...]] = {
    "head": ("head",),
    "neck": ("neck", "neck1", "lowerneck", "upperneck"),
    "torso": ("torso", "spine1", "spine", "chest", "abdomen", "lowerback"),
    "left_shoulder": ("left_shoulder", "leftarm", "lhumerus", "leftupperarm", "l_upperarm"),
    "left_elbow": ("left_elbow", "leftforearm", "lradius", "leftlowerarm", "l_forearm"),
    "left_hand": ("left_hand", "lefthand", "lwrist", "lhand", "l_hand"),
    "right_shoulder": ("right_shoulder", "rightarm", "rhumerus", "rightupperarm", "r_upperarm"),
    "right_elbow": ("right_elbow", "rightforearm", "rradius", "rightlowerarm", "r_forearm"),
    "right_hand": ("right_hand", "righthand", "rwrist", "rhand", "r_hand"),
    "left_hip": ("left_hip", "leftupleg", "lfemur", "leftthigh", "lhipjoint", "l_thigh"),
    "left_knee": ("left_knee", "leftleg", "ltibia", "leftshin", "l_calf"),
    "left_foot": ("left_foot", "leftfoot", "lfoot", "l_foot"),
    "right_hip": ("right_hip", "rightupleg", "rfemur", "rightthigh", "rhipjoint", "r_thigh"),
    "right_knee": ("right_knee", "rightleg", "rtibia", "rightshin", "r_calf"),
    "right_foot": ("right_foot", "rightfoot", "rfoot", "r_foot"),
}
#: m: how far in front of the performer's first position the virtual sensor stands.
BVH_SENSOR_DISTANCE_M = 3.0
_AXES = {"X": 0, "Y": 1, "Z": 2}


def _rot(axis: int, deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    m = np.eye(3)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def read_bvh(path: str | Path, scale: float | None = None) -> list[SkeletonFrame]:
    """Frames of a BVH file (module docstring): joint positions by forward kinematics,
    metres (``scale``: file units → m; default 0.01 when the skeleton stands taller than 3
    units, else 1), in the frame of a sensor 3 m in front of the performer."""
    lines = _read_text(path).split("\n")
    tokens: list[tuple[int, str]] = []
    motion_at = None
    for number, raw in enumerate(lines, start=1):
        if raw.strip().upper() == "MOTION":
            motion_at = number
            break
        tokens += [(number, t) for t in raw.replace("{", " { ").replace("}", " } ").split()]
    if not tokens or tokens[0][1].upper() != "HIERARCHY":
        raise SkeletonImportError(path, 1, "not a BVH file (no HIERARCHY)")
    if motion_at is None:
        raise SkeletonImportError(path, len(lines), "no MOTION section (truncated?)")
    names: list[str] = []
    parents: list[int] = []
    offsets: list[np.ndarray] = []
    channels: list[list[str]] = []
    stack: list[int] = []
    k = 1

    def need(kind: str) -> tuple[int, str]:
        nonlocal k
        if k >= len(tokens):
            raise SkeletonImportError(path, motion_at, f"the hierarchy ends early: expected {kind}")
        k += 1
        return tokens[k - 1]

    while k < len(tokens):
        line, tok = need("a joint")
        up = tok.upper()
        if up in ("ROOT", "JOINT", "END"):
            if up == "END":
                need("Site")
            name = need("a name")[1] if up != "END" else f"{names[stack[-1]]}_end"
            if need("{")[1] != "{":
                raise SkeletonImportError(path, line, "expected { after a joint's name")
            names.append(name)
            parents.append(stack[-1] if stack else -1)
            offsets.append(np.zeros(3))
            channels.append([])
            stack.append(len(names) - 1)
        elif up == "OFFSET":
            try:
                offsets[stack[-1]] = np.array([float(need("a number")[1]) for _ in range(3)])
            except (ValueError, IndexError):
                raise SkeletonImportError(path, line, "OFFSET needs three numbers") from None
        elif up == "CHANNELS":
            try:
                n = int(need("a count")[1])
            except ValueError:
                raise SkeletonImportError(path, line, "CHANNELS needs a count") from None
            chans = [need("a channel")[1] for _ in range(n)]
            bad = [c for c in chans if c[:1].upper() not in _AXES or
                   c[1:].lower() not in ("position", "rotation")]  # fmt: skip
            if bad or not stack:
                raise SkeletonImportError(path, line, f"unknown channel(s) {bad}")
            channels[stack[-1]] = chans
        elif up == "}":
            if not stack:
                raise SkeletonImportError(path, line, "unbalanced }")
            stack.pop()
        else:
            raise SkeletonImportError(path, line, f"unexpected {tok!r} in the hierarchy")
    if stack:
        raise SkeletonImportError(path, motion_at, "the hierarchy is not closed")
    lower = [n.lower() for n in names]
    index = {}
    for joint, aliases in BVH_NAMES.items():
        found = next((lower.index(a) for a in aliases if a in lower), None)
        if found is None:
            raise SkeletonImportError(path, 1, f"no joint for OpenNI's {joint} (looked for "
                                               f"{', '.join(aliases)})")  # fmt: skip
        index[joint] = found
    width = sum(len(c) for c in channels)
    try:
        count = int(lines[motion_at].split(":")[1])
        frame_time = float(lines[motion_at + 1].split(":")[1])
    except (IndexError, ValueError):
        raise SkeletonImportError(path, motion_at + 1, "expected 'Frames: n' and "
                                                       "'Frame Time: s'") from None  # fmt: skip
    if not (frame_time > 0 and math.isfinite(frame_time)):
        raise SkeletonImportError(path, motion_at + 2, "Frame Time must be a positive number")
    rows = []
    for number in range(motion_at + 3, motion_at + 3 + count):
        if number > len(lines) or not lines[number - 1].strip():
            raise SkeletonImportError(path, number, f"frame {len(rows)} of {count} missing "
                                                    "(truncated?)")  # fmt: skip
        v = _numbers(path, number, lines[number - 1])
        if len(v) != width:
            raise SkeletonImportError(path, number, f"{len(v)} values, the channels need {width}")
        rows.append((number, v))
    positions = []
    for _number, v in rows:
        world = [None] * len(names)
        at = 0
        for j in range(len(names)):
            rot, trans = np.eye(3), offsets[j].copy()
            for c in channels[j]:
                axis = _AXES[c[0].upper()]
                if c[1:].lower() == "position":
                    trans[axis] = offsets[j][axis] + v[at]
                else:
                    rot = rot @ _rot(axis, v[at])
                at += 1
            if parents[j] < 0:
                world[j] = (rot, trans)
            else:
                pr, pt = world[parents[j]]
                world[j] = (pr @ rot, pt + pr @ trans)
        positions.append(np.stack([world[index[jn]][1] for jn in JOINTS]))
    p = np.asarray(positions)
    if scale is None:
        height = float(np.ptp(p[0, :, 1]))
        scale = 0.01 if height > 3.0 else 1.0
    p = p * scale
    x0, z0 = p[0, JOINTS.index("torso"), 0], p[0, JOINTS.index("torso"), 2]
    sensor = np.stack([BVH_SENSOR_DISTANCE_M - (p[..., 2] - z0), -(p[..., 0] - x0), p[..., 1]],
                      axis=-1)  # fmt: skip
    out = [(number, _frame(path, number, i * frame_time, sensor[i]))
           for i, (number, _) in enumerate(rows)]  # fmt: skip
    return _increasing(path, out)


#: The tree :func:`write_bvh` writes (parent of each OpenNI joint; the torso is the root).
_BVH_PARENT = {"neck": "torso", "head": "neck", "left_shoulder": "neck",
               "left_elbow": "left_shoulder", "left_hand": "left_elbow",
               "right_shoulder": "neck", "right_elbow": "right_shoulder",
               "right_hand": "right_elbow", "left_hip": "torso", "left_knee": "left_hip",
               "left_foot": "left_knee", "right_hip": "torso", "right_knee": "right_hip",
               "right_foot": "right_knee"}  # fmt: skip


def write_bvh(path: str | Path, frames: Sequence[SkeletonFrame], frame_time: float = 1 / 30,
              scale: float = 100.0) -> Path:  # fmt: skip
    """Write frames as BVH (every joint with position channels, no rotation; ``scale``:
    m → file units, centimetres by default), the performer facing +z, y up — the inverse
    of :func:`read_bvh` for a sensor 3 m in front."""
    p = np.stack([f.positions for f in frames])  # sensor frame
    t = p[0, JOINTS.index("torso")]
    # sensor (x fwd, y left, z up) → BVH (x, y up, z toward the sensor), the torso's first
    # position on the vertical axis (read_bvh gives the frames back up to a translation)
    bvh = np.stack([-(p[..., 1] - t[1]), p[..., 2], -(p[..., 0] - t[0])], axis=-1) * scale
    order = ["torso"] + [j for j in JOINTS if j != "torso"]
    children = {j: [c for c in order if _BVH_PARENT.get(c) == j] for j in order}
    out = ["HIERARCHY"]
    first = bvh[0]

    def emit(j: str, depth: int) -> None:
        pad = "  " * depth
        kind = "ROOT" if depth == 0 else "JOINT"
        off = first[JOINTS.index(j)] - first[JOINTS.index(_BVH_PARENT[j])] if depth else np.zeros(3)
        out.append(f"{pad}{kind} {j}")
        out.append(pad + "{")
        out.append(f"{pad}  OFFSET " + " ".join(repr(float(v)) for v in off))
        out.append(f"{pad}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation")
        for c in children[j]:
            emit(c, depth + 1)
        if not children[j]:
            out.extend([f"{pad}  End Site", pad + "  {", f"{pad}    OFFSET 0 0 0", pad + "  }"])
        out.append(pad + "}")

    emit("torso", 0)
    out += ["MOTION", f"Frames: {len(frames)}", f"Frame Time: {frame_time!r}"]
    flat = []

    def rows(j: str, frame: np.ndarray) -> None:
        rel = frame[JOINTS.index(j)] - (frame[JOINTS.index(_BVH_PARENT[j])] if j != "torso" else 0)
        if j != "torso":
            rel = rel - (first[JOINTS.index(j)] - first[JOINTS.index(_BVH_PARENT[j])])
        flat.extend([*rel, 0.0, 0.0, 0.0])
        for c in children[j]:
            rows(c, frame)

    for frame in bvh:
        flat.clear()
        rows("torso", frame)
        out.append(" ".join(repr(float(v)) for v in flat))
    Path(path).write_text("\n".join(out) + "\n", encoding="utf-8")
    return Path(path)
