"""ROS bags of openni_tracker's ``/tf``: export and import, without a ROS install.

openni_tracker publishes, for each tracked user, one transform per joint: child frame
``<joint>_<user>`` (e.g. ``left_hand_1``) under the camera frame (``openni_depth_frame``
by default), whose axes are REP 103 (x forward, y left, z up) — the same as the project's
sensor frame. Its left and right are **mirrored**: NiTE's "left hand" is the user's
right. Exported bags follow openni_tracker (the user's left hand is written as
``right_hand_<user>``); imported bags are un-mirrored back to the user's own sides.
openni_tracker sends no confidences and no joint orientations that the project uses: an
export writes identity rotations, an import gives every joint confidence 1.

Formats (via the pure-Python ``rosbags`` library, ``pip install rosbags``): ROS 1
``.bag`` (``tf2_msgs/TFMessage``) and ROS 2 bags with MCAP storage (a directory). A
written ``TFMessage`` holds one user's 15 joints at one stamp (or one joint, with
``per_joint``); reading groups joints per user whatever the layout (see
:class:`~gesturebot.sensing.openni.OpenNIAssembler`).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable
from pathlib import Path

from .openni import OpenNIAssembler, mirror_name
from .skeleton import JOINTS, SkeletonFrame

__all__ = ["bag_topics", "mirror_name", "read_marker_bag", "read_tf_bag", "typestore",
           "write_tf_bag"]  # fmt: skip

_TF_MSG = "geometry_msgs/TransformStamped[] transforms"


def typestore(fmt: str):
    """The rosbags type store for ``fmt`` ("ros1" or "mcap"/ROS 2) with the message types
    the project reads and writes registered."""
    try:
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("ROS bags need the rosbags package: pip install rosbags") from exc
    store = get_typestore(Stores.ROS1_NOETIC if fmt == "ros1" else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in store.types:
        store.register(get_types_from_msg(_TF_MSG, "tf2_msgs/msg/TFMessage"))
    return store


def write_tf_bag(path: str | Path, frames: Iterable[SkeletonFrame], fmt: str = "ros1",
                 camera_frame: str = "openni_depth_frame", topic: str = "/tf",
                 per_joint: bool = False) -> Path:  # fmt: skip
    """Write ``frames`` as openni_tracker's ``/tf``; ``fmt`` is "ros1" (a ``.bag`` file) or
    "mcap" (a ROS 2 bag directory). One ``TFMessage`` per skeleton, or with ``per_joint``
    one per joint, each 1 µs after the last (as openni_tracker sends them). Returns the
    path."""
    if fmt not in ("ros1", "mcap"):
        raise ValueError(f"fmt must be 'ros1' or 'mcap', got {fmt!r}")
    path = Path(path)
    store = typestore(fmt)
    T = store.types
    TF, TS = T["tf2_msgs/msg/TFMessage"], T["geometry_msgs/msg/TransformStamped"]
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Transform, V3, Q = (T["geometry_msgs/msg/Transform"], T["geometry_msgs/msg/Vector3"],
                        T["geometry_msgs/msg/Quaternion"])  # fmt: skip

    def header(ns: int):
        stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        return (Header(seq=0, stamp=stamp, frame_id=camera_frame) if fmt == "ros1"
                else Header(stamp=stamp, frame_id=camera_frame))  # fmt: skip

    def messages(f: SkeletonFrame):
        ns = round(f.stamp * 1e9)
        tfs = [TS(header=header(ns + (1000 * k if per_joint else 0)),
                  child_frame_id=f"{mirror_name(j)}_{f.user_id}",
                  transform=Transform(translation=V3(x=float(p[0]), y=float(p[1]),
                                                     z=float(p[2])),
                                      rotation=Q(x=0.0, y=0.0, z=0.0, w=1.0)))
               for k, (j, p) in enumerate(zip(JOINTS, f.positions, strict=True))]  # fmt: skip
        if not per_joint:
            return [(ns, TF(transforms=tfs))]
        return [(ns + 1000 * k, TF(transforms=[t])) for k, t in enumerate(tfs)]

    msgtype = "tf2_msgs/msg/TFMessage"
    if fmt == "ros1":
        from rosbags.rosbag1 import Writer

        if path.exists():
            path.unlink()
        with Writer(path) as w:
            conn = w.add_connection(topic, msgtype, typestore=store)
            for f in frames:
                for ns, msg in messages(f):
                    w.write(conn, ns, store.serialize_ros1(msg, msgtype))
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        if path.exists():
            import shutil

            shutil.rmtree(path)
        with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as w:
            conn = w.add_connection(topic, msgtype, typestore=store)
            for f in frames:
                for ns, msg in messages(f):
                    w.write(conn, ns, store.serialize_cdr(msg, msgtype))
    return path


def read_tf_bag(path: str | Path, camera_frame: str = "openni_depth_frame",
                topic: str = "/tf", mirrored: bool = True) -> list[SkeletonFrame]:  # fmt: skip
    """openni_tracker's skeletons from a bag (ROS 1 ``.bag`` or a ROS 2 bag directory),
    un-mirrored (unless ``mirrored`` is False), in time order.

    Joints are grouped into skeletons by :class:`~gesturebot.sensing.openni.OpenNIAssembler`:
    one ``TFMessage`` per joint with its own stamp (what openni_tracker publishes) and one
    message holding a whole skeleton (what :func:`write_tf_bag` writes) both work.
    Transforms under other parents are ignored; incomplete or non-finite skeletons are
    skipped, with one warning that counts them.
    """
    try:
        from rosbags.highlevel import AnyReader
    except ImportError as exc:  # pragma: no cover
        raise ImportError("ROS bags need the rosbags package: pip install rosbags") from exc
    path = Path(path)
    assembler = OpenNIAssembler(camera_frame=camera_frame, mirrored=mirrored)
    frames: list[SkeletonFrame] = []
    store = typestore("ros1" if path.is_file() else "mcap")
    with AnyReader([path], default_typestore=store) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            for tf in msg.transforms:
                st = tf.header.stamp
                t = tf.transform.translation
                f = assembler.add(st.sec + st.nanosec * 1e-9, tf.header.frame_id,
                                  tf.child_frame_id, (t.x, t.y, t.z))  # fmt: skip
                if f is not None:
                    frames.append(f)
    if assembler.dropped:
        warnings.warn(f"{path}: {assembler.dropped} incomplete or non-finite skeletons skipped",
                      stacklevel=2)  # fmt: skip
    frames.sort(key=lambda f: (f.stamp, f.user_id))
    return frames


def bag_topics(path: str | Path) -> dict[str, str]:
    """Topic → message type of every connection in the bag at ``path``."""
    from rosbags.highlevel import AnyReader

    path = Path(path)
    store = typestore("ros1" if path.is_file() else "mcap")
    with AnyReader([path], default_typestore=store) as reader:
        return {c.topic: c.msgtype for c in reader.connections}


def read_marker_bag(path: str | Path, topic: str = "/body_tracking_data",
                    axes: str = "optical") -> list[SkeletonFrame]:  # fmt: skip
    """The Azure Kinect ROS driver's skeletons from a ROS 2 bag of its MarkerArray
    (:mod:`gesturebot.sensing.markers`), in time order; damaged messages and incomplete
    bodies are skipped, with one warning that counts them."""
    from rosbags.highlevel import AnyReader

    from .markers import MarkerAssembler, MarkerError, parse_marker_array_cdr

    path = Path(path)
    if path.is_file():
        raise ValueError(f"{path}: MarkerArray skeletons are read from ROS 2 bags (a folder)")
    assembler = MarkerAssembler(axes=axes)
    frames: list[SkeletonFrame] = []
    damaged = 0
    with AnyReader([path], default_typestore=typestore("mcap")) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for _, _, raw in reader.messages(connections=conns):
            try:
                frames += assembler.frames(parse_marker_array_cdr(raw))
            except MarkerError:
                damaged += 1
    if damaged or assembler.dropped:
        warnings.warn(f"{path}: {damaged} damaged MarkerArray messages and {assembler.dropped} "
                      "incomplete bodies skipped", stacklevel=2)  # fmt: skip
    frames.sort(key=lambda f: (f.stamp, f.user_id))
    return frames
