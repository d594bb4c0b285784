"""The Azure Kinect ROS driver's skeletons: ``/body_tracking_data`` markers → frames.

The driver (Azure_Kinect_ROS_Driver, ROS 1 and ROS 2) publishes every body-tracking
result as one ``visualization_msgs/MarkerArray``: a sphere marker per joint of each body,
``id = body_id × 100 + joint`` with ``joint`` in the Body Tracking SDK's order of 32 joints
(:data:`~gesturebot.sensing.importers.AZURE_JOINTS`), the position in metres in the
header's frame (``depth_camera_link``), all markers of one result at one stamp.

:class:`MarkerAssembler` turns one array's markers into one
:class:`~gesturebot.sensing.SkeletonFrame` per body, through the same joint map as the
Azure Kinect JSON importer (:data:`~gesturebot.sensing.importers.AZURE_TO_OPENNI`: the
navel's spine joint is OpenNI's torso, the ankles its feet). Axes: the driver copies the
SDK's joint positions (the depth camera's own axes: x right, y down, z forward) into its
``depth_camera_link`` frame, so ``axes="optical"`` (the default) maps them onto REP 103
(x forward = z, y left = −x, z up = −y); ``axes="rep103"`` takes them as they are (a
tracker that publishes in a REP 103 frame). That reading of the driver is from its source,
not from a device: check it on yours (docs/hardware.md). Every joint gets confidence 1
(the driver's markers carry none). A body missing any of the 15 joints, or with a
non-finite one, is dropped and counted (:attr:`MarkerAssembler.dropped`).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from .importers import AZURE_JOINTS, AZURE_TO_OPENNI
from .skeleton import CONFIDENCE_TRACKED, JOINTS, SkeletonFrame

__all__ = ["MARKER_AXES", "MarkerAssembler", "MarkerError", "marker_id", "parse_marker_array_cdr"]

MARKER_AXES = ("optical", "rep103")
#: Azure joint index for each of the 15 OpenNI joints, in JOINTS order
_INDEX = [AZURE_JOINTS.index(AZURE_TO_OPENNI[j]) for j in JOINTS]
_WANTED = {a: k for k, a in enumerate(_INDEX)}  # Azure joint → OpenNI position
#: visualization_msgs/Marker actions that delete markers rather than draw them
_DELETE = (2, 3)


class MarkerError(ValueError):
    """A serialized ``visualization_msgs/MarkerArray`` that cannot be parsed."""


_U32 = struct.Struct("<I")
_TIME = struct.Struct("<iI")
_ID = struct.Struct("<3i")  # id, type, action
_POSITION = struct.Struct("<3d")


def parse_marker_array_cdr(buf: bytes | memoryview) -> list[tuple]:
    """(id, action, stamp s, (x, y, z) m) of each marker of one ROS 2 serialized
    ``visualization_msgs/msg/MarkerArray`` (XCDR1 little endian, as on the wire), read
    straight from the bytes — the rest of each marker (scale, colours, points, texture,
    mesh, …) is stepped over, not decoded. :class:`MarkerError` on a malformed buffer."""
    b = memoryview(buf)
    if len(b) < 8 or bytes(b[:2]) != b"\x00\x01":
        raise MarkerError("not a little-endian XCDR1 MarkerArray")
    b = b[4:]
    off = 0

    def align(n: int) -> None:
        nonlocal off
        off += -off % n

    def u32() -> int:
        nonlocal off
        align(4)
        (v,) = _U32.unpack_from(b, off)
        off += 4
        return v

    def skip_string() -> None:
        nonlocal off
        n = u32()
        if n > len(b) - off:
            raise MarkerError("a string runs past the end")
        off += n

    def skip_seq(item: int, alignment: int) -> None:
        nonlocal off
        n = u32()
        if n:
            align(alignment)
        if n * item > len(b) - off:
            raise MarkerError("a sequence runs past the end")
        off += n * item

    try:
        count = u32()
        if count > len(b) // 200:  # every marker takes at least 200 bytes
            raise MarkerError(f"MarkerArray claims {count} markers in {len(buf)} bytes")
        out = []
        for _ in range(count):
            align(4)
            sec, nsec = _TIME.unpack_from(b, off)
            off += 8
            skip_string()  # frame_id
            skip_string()  # ns
            align(4)
            mid, _kind, action = _ID.unpack_from(b, off)
            off += 12
            align(8)
            x, y, z = _POSITION.unpack_from(b, off)
            off += 56 + 24  # the pose (position, orientation), then the scale
            off += 16 + 8 + 1  # colour (4 float32), lifetime (2 × 32 bit), frame_locked
            skip_seq(24, 8)  # points
            skip_seq(16, 4)  # colors
            skip_string()  # texture_resource
            align(4)
            off += 8  # texture: its header's stamp
            skip_string()  # … its frame_id
            skip_string()  # … format
            skip_seq(1, 1)  # … data
            skip_seq(8, 4)  # uv_coordinates
            skip_string()  # text
            skip_string()  # mesh_resource
            skip_string()  # mesh_file: filename
            skip_seq(1, 1)  # … data
            off += 1  # mesh_use_embedded_materials
            if off > len(b):
                raise MarkerError("a marker runs past the end")
            out.append((mid, action, sec + nsec * 1e-9, (x, y, z)))
    except struct.error as exc:
        raise MarkerError(f"malformed MarkerArray: {exc}") from None
    return out


def marker_id(body: int, joint: int) -> int:
    """The driver's marker id of ``joint`` (0–31, SDK order) of body ``body``."""
    return body * 100 + joint


@dataclass
class MarkerAssembler:
    """One MarkerArray's markers → one frame per complete body (see the module)."""

    axes: str = "optical"
    dropped: int = 0  # bodies left out: a joint missing or not finite
    ignored: int = 0  # markers that are no joint (another id range, a delete action)

    def __post_init__(self) -> None:
        if self.axes not in MARKER_AXES:
            raise ValueError(f"axes must be one of {', '.join(MARKER_AXES)}, got {self.axes!r}")

    def frames(self, markers: Iterable[tuple[int, int, float, tuple[float, float, float]]]
               ) -> list[SkeletonFrame]:  # fmt: skip
        """``markers``: (id, action, stamp s, (x, y, z) m) of one MarkerArray. Returns the
        bodies it completes, by body id."""
        bodies: dict[int, tuple[float, np.ndarray, np.ndarray]] = {}
        for mid, action, stamp, xyz in markers:
            body, joint = divmod(int(mid), 100)
            if action in _DELETE or joint >= len(AZURE_JOINTS) or body < 0:
                self.ignored += 1
                continue
            k = _WANTED.get(joint)
            if k is None:
                continue  # a joint the 15 do not use (hand tips, eyes, …)
            if body not in bodies:
                bodies[body] = (float(stamp), np.full((len(JOINTS), 3), np.nan),
                                np.zeros(len(JOINTS), dtype=bool))  # fmt: skip
            _, pos, have = bodies[body]
            pos[k] = [float(v) for v in xyz]
            have[k] = True
        out = []
        for body in sorted(bodies):
            stamp, pos, have = bodies[body]
            if not have.all() or not np.isfinite(pos).all() or not math.isfinite(stamp):
                self.dropped += 1
                continue
            if self.axes == "optical":
                pos = np.stack([pos[:, 2], -pos[:, 0], -pos[:, 1]], axis=1)
            out.append(SkeletonFrame(stamp, body, pos, np.full(len(JOINTS), CONFIDENCE_TRACKED)))
        return out

    @staticmethod
    def to_markers(frame: SkeletonFrame, axes: str = "optical", all_joints: bool = False
                   ) -> list[tuple[int, tuple[float, float, float]]]:  # fmt: skip
        """The inverse, for tests and benchmarks: (marker id, position in the driver's
        frame) of each of the 15 joints of ``frame``; with ``all_joints``, the driver's 32
        (each of the other 17 placed at the torso: as many markers as the driver sends)."""
        p = np.asarray(frame.positions, dtype=np.float64)
        if axes == "optical":
            p = np.stack([-p[:, 1], -p[:, 2], p[:, 0]], axis=1)
        out = [(marker_id(frame.user_id, _INDEX[k]), tuple(float(v) for v in p[k]))
               for k in range(len(JOINTS))]  # fmt: skip
        if all_joints:
            torso = tuple(float(v) for v in p[JOINTS.index("torso")])
            out += [(marker_id(frame.user_id, j), torso)
                    for j in range(len(AZURE_JOINTS)) if j not in _WANTED]  # fmt: skip
        return out
