"""openni_tracker's ``/tf`` as skeleton frames: grouping per-joint transforms into frames.

openni_tracker publishes one transform per joint and tracked user: child frame
``<joint>_<user>`` (``left_hand_1``, ``torso_2``, …) under the camera frame
(``openni_depth_frame`` by default, REP 103 axes: x forward, y left, z up — the project's
sensor frame). It sends them one ``sendTransform`` at a time, each stamped with its own
``ros::Time::now()``, so the 15 joints of one skeleton arrive as 15 messages whose stamps
differ by microseconds. Its left and right are **mirrored**: NiTE's "left hand" is the
user's right.

:class:`OpenNIAssembler` turns that stream back into :class:`SkeletonFrame` values: per
user it collects joints until all 15 are present, then hands out one frame (stamped with
the latest joint's stamp), with left and right un-mirrored. A set that is still incomplete
when one of its joints comes again, or that spans more than ``max_spread`` seconds, is
dropped and counted (:attr:`OpenNIAssembler.dropped`) — never half-filled from two moments.
A non-finite translation drops that user's set too. numpy only (used by the ROS node and
by the bag reader, which needs no ROS).
"""

from __future__ import annotations

import math
import re
import struct
from dataclasses import dataclass, field

import numpy as np

from .skeleton import JOINT_INDEX, JOINTS, SkeletonFrame

__all__ = ["OpenNIAssembler", "TfError", "mirror_name", "parse_child", "parse_tf_cdr",
           "parse_tf_message"]  # fmt: skip

_CHILD = re.compile(r"^(?P<joint>[a-z_]+?)_(?P<user>\d+)$")
_HEADER = struct.Struct("<4I")  # seq, sec, nsec, len(frame_id)
_LEN = struct.Struct("<I")
_POSE = struct.Struct("<7d")  # translation x y z, rotation x y z w


class TfError(ValueError):
    """A serialized ``tf2_msgs/TFMessage`` that cannot be parsed (truncated, garbage)."""


def parse_tf_message(buf: bytes | memoryview) -> list[tuple]:
    """The transforms of one ROS 1 serialized ``tf2_msgs/TFMessage``.

    Returns ``(stamp_s, parent, child, (tx, ty, tz), (qx, qy, qz, qw))`` per transform.
    A direct reading of the wire format (uint32 count; per transform a header — seq, sec,
    nsec, frame_id —, child_frame_id, 7 float64), four times cheaper than genpy's
    deserializer and without its objects: openni_tracker sends 450 messages a second per
    user. Raises :class:`TfError` on a malformed buffer.
    """
    try:
        (count,) = _LEN.unpack_from(buf, 0)
        if count > len(buf) // 76:  # every transform takes at least 76 bytes
            raise TfError(f"TFMessage claims {count} transforms in {len(buf)} bytes")
        off = 4
        out = []
        for _ in range(count):
            _, sec, nsec, n = _HEADER.unpack_from(buf, off)
            off += 16
            parent = bytes(buf[off : off + n]).decode()
            off += n
            (n,) = _LEN.unpack_from(buf, off)
            off += 4
            child = bytes(buf[off : off + n]).decode()
            off += n
            tx, ty, tz, qx, qy, qz, qw = _POSE.unpack_from(buf, off)
            off += 56
            out.append((sec + nsec * 1e-9, parent, child, (tx, ty, tz), (qx, qy, qz, qw)))
    except (struct.error, UnicodeDecodeError) as exc:
        raise TfError(f"malformed TFMessage: {exc}") from None
    return out


_CDR_TIME = struct.Struct("<iII")  # sec, nanosec, len(frame_id)


def parse_tf_cdr(buf: bytes | memoryview) -> list[tuple]:
    """The transforms of one ROS 2 serialized ``tf2_msgs/msg/TFMessage`` (XCDR1, as on the
    wire and in ROS 2 bags: a 4-byte encapsulation header, then the message aligned from
    its start). Returns what :func:`parse_tf_message` does; :class:`TfError` on a
    malformed buffer, a big-endian one included (no ROS 2 middleware sends those here)."""
    try:
        if len(buf) < 8 or bytes(buf[:2]) != b"\x00\x01":
            raise TfError("not a little-endian XCDR1 TFMessage")
        body = memoryview(buf)[4:]
        (count,) = _LEN.unpack_from(body, 0)
        if count > len(body) // 80:  # every transform takes at least 80 bytes
            raise TfError(f"TFMessage claims {count} transforms in {len(buf)} bytes")
        off = 4
        out = []
        for _ in range(count):
            off += -off % 4
            sec, nsec, n = _CDR_TIME.unpack_from(body, off)
            off += 12
            if n < 1:
                raise TfError("a frame_id without its terminating NUL")
            parent = bytes(body[off : off + n - 1]).decode()
            off += n
            off += -off % 4
            (n,) = _LEN.unpack_from(body, off)
            off += 4
            if n < 1:
                raise TfError("a child_frame_id without its terminating NUL")
            child = bytes(body[off : off + n - 1]).decode()
            off += n
            off += -off % 8
            tx, ty, tz, qx, qy, qz, qw = _POSE.unpack_from(body, off)
            off += 56
            out.append((sec + nsec * 1e-9, parent, child, (tx, ty, tz), (qx, qy, qz, qw)))
    except (struct.error, UnicodeDecodeError) as exc:
        raise TfError(f"malformed TFMessage: {exc}") from None
    return out


def mirror_name(joint: str) -> str:
    """openni_tracker's name for the user's ``joint`` (and back): left ↔ right."""
    if joint.startswith("left_"):
        return "right_" + joint[5:]
    if joint.startswith("right_"):
        return "left_" + joint[6:]
    return joint


def parse_child(child: str, mirrored: bool = True) -> tuple[str, int] | None:
    """``("left_hand", 1)`` for openni_tracker's ``right_hand_1`` (un-mirrored when
    ``mirrored``); None for a frame that is not a tracked joint."""
    m = _CHILD.match(child.lstrip("/"))
    if m is None:
        return None
    joint = mirror_name(m["joint"]) if mirrored else m["joint"]
    if joint not in JOINT_INDEX:
        return None
    return joint, int(m["user"])


@dataclass
class _Pending:
    first: float
    last: float
    positions: np.ndarray  # (15, 3)
    have: np.ndarray  # (15,) bool
    bad: bool = False  # a joint was not finite


@dataclass
class OpenNIAssembler:
    """Collects openni_tracker's joint transforms into whole skeletons.

    Parameters
    ----------
    camera_frame : str
        The parent frame of the joints (openni_tracker's ``camera_frame_id`` parameter).
        Transforms under other parents are not joints of this tracker and are ignored
        (:meth:`add` returns None and counts them in :attr:`ignored`).
    mirrored : bool
        openni_tracker's names are the mirror image of the user's sides (True, default);
        False for a tracker that names the user's own sides.
    max_spread : float
        Seconds: a skeleton whose joints' stamps span more than this is dropped
        (openni_tracker's span a few microseconds; 30 Hz frames are 33 ms apart).
    """

    camera_frame: str = "openni_depth_frame"
    mirrored: bool = True
    max_spread: float = 0.02
    dropped: int = 0
    ignored: int = 0
    _pending: dict[int, _Pending] = field(default_factory=dict, repr=False)
    _names: dict[str, tuple[str, int] | None] = field(default_factory=dict, repr=False)

    def add(self, stamp: float, parent: str, child: str, xyz) -> SkeletonFrame | None:
        """One transform: ``stamp`` (s), its parent and child frame ids, and the
        translation ``xyz`` (3,) m. Returns the skeleton it completes, if any."""
        if parent.lstrip("/") != self.camera_frame:
            self.ignored += 1
            return None
        parsed = self.joint_of(child)
        if parsed is None:
            self.ignored += 1
            return None
        joint, user = parsed
        j = JOINT_INDEX[joint]
        x, y, z = (float(v) for v in xyz)
        pend = self._pending.get(user)
        if pend is not None and (pend.have[j] or abs(stamp - pend.first) > self.max_spread):
            self.dropped += 1  # an incomplete (or spoiled) set: it never became whole
            pend = None
        if pend is None:
            pend = _Pending(stamp, stamp, np.zeros((len(JOINTS), 3)),
                            np.zeros(len(JOINTS), dtype=bool))  # fmt: skip
            self._pending[user] = pend
        if math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and math.isfinite(stamp):
            pend.positions[j] = (x, y, z)
            pend.last = max(pend.last, stamp)
            pend.first = min(pend.first, stamp)
        else:
            pend.bad = True  # this moment's skeleton is spoiled; its other joints are absorbed
        pend.have[j] = True
        if pend.have.all():
            del self._pending[user]
            if pend.bad:
                self.dropped += 1
                return None
            return SkeletonFrame(pend.last, user, pend.positions, np.ones(len(JOINTS)))
        return None

    def joint_of(self, child: str) -> tuple[str, int] | None:
        """``(joint, user)`` of a child frame id (un-mirrored as configured), or None for
        a frame that is not a tracked joint; cached."""
        parsed = self._names.get(child, False)
        if parsed is False:
            parsed = parse_child(child, self.mirrored)
            if len(self._names) < 10_000:  # joints × users seen: small; never unbounded
                self._names[child] = parsed
        return parsed

    def forget(self, user: int) -> None:
        """Drop whatever is pending for ``user`` (e.g. the tracker lost them)."""
        self._pending.pop(user, None)
