"""ROS 2's message types on the wire, as Cyclone DDS IDL structs (``pip install cyclonedds``).

A ROS 2 node publishing ``geometry_msgs/msg/Twist`` on ``/cmd_vel`` writes, in DDS terms,
samples of the type ``geometry_msgs::msg::dds_::Twist_`` on the topic ``rt/cmd_vel``,
serialised as XCDR1 (plain CDR, little endian). Each struct below has the exact field
order and types of its ROS 2 definition (Humble and Jazzy agree on all of them but
``rmw_dds_common/msg/Gid``: 24 bytes on Humble, 16 on Jazzy), so a sample written here is
an ordinary message to every ROS 2 node on the same domain. ``tests/test_ros2.py`` checks
each against the CDR bytes ``rosbags`` writes from ROS 2's own definitions.

Only the types the node uses are here: ``builtin_interfaces`` Time and Duration;
``std_msgs`` Header, String, ColorRGBA; ``geometry_msgs`` Vector3, Point, Quaternion, Pose,
Transform, TransformStamped, Twist, TwistStamped, PoseWithCovariance, TwistWithCovariance;
``nav_msgs/Odometry``; ``tf2_msgs/TFMessage``; ``sensor_msgs/CompressedImage``;
``visualization_msgs`` UVCoordinate, MeshFile, Marker, MarkerArray; and ``rmw_dds_common``'s
Gid, NodeEntitiesInfo and ParticipantEntitiesInfo (the ``ros_discovery_info`` topic through
which ``ros2 node list`` sees a node), per distribution (:func:`discovery_types`).
"""

# (no ``from __future__ import annotations``: cyclonedds reads the field types at import)
import functools
from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import (
    array,
    bounded_str,
    float32,
    float64,
    int32,
    sequence,
    uint8,
    uint32,
)

__all__ = [
    "ROS_TYPES",
    "ColorRGBA",
    "CompressedImage",
    "Duration",
    "Header",
    "Marker",
    "MarkerArray",
    "MeshFile",
    "Odometry",
    "Point",
    "Pose",
    "PoseWithCovariance",
    "Quaternion",
    "String",
    "TFMessage",
    "Time",
    "Transform",
    "TransformStamped",
    "Twist",
    "TwistStamped",
    "TwistWithCovariance",
    "UVCoordinate",
    "Vector3",
    "discovery_types",
]


def _dds(ros: str) -> str:
    """``pkg/msg/Name`` → the DDS type name ``pkg::msg::dds_::Name_``."""
    pkg, kind, name = ros.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


@dataclass
class Time(IdlStruct, typename=_dds("builtin_interfaces/msg/Time")):
    sec: int32 = 0
    nanosec: uint32 = 0

    @classmethod
    def from_sec(cls, t: float) -> "Time":
        ns = round(t * 1e9)
        return cls(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def to_sec(self) -> float:
        return self.sec + self.nanosec * 1e-9


@dataclass
class Duration(IdlStruct, typename=_dds("builtin_interfaces/msg/Duration")):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename=_dds("std_msgs/msg/Header")):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class String(IdlStruct, typename=_dds("std_msgs/msg/String")):
    data: str = ""


@dataclass
class ColorRGBA(IdlStruct, typename=_dds("std_msgs/msg/ColorRGBA")):
    r: float32 = 0.0
    g: float32 = 0.0
    b: float32 = 0.0
    a: float32 = 0.0


@dataclass
class Vector3(IdlStruct, typename=_dds("geometry_msgs/msg/Vector3")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Point(IdlStruct, typename=_dds("geometry_msgs/msg/Point")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename=_dds("geometry_msgs/msg/Quaternion")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Pose(IdlStruct, typename=_dds("geometry_msgs/msg/Pose")):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class Transform(IdlStruct, typename=_dds("geometry_msgs/msg/Transform")):
    translation: Vector3 = field(default_factory=Vector3)
    rotation: Quaternion = field(default_factory=Quaternion)


@dataclass
class TransformStamped(IdlStruct, typename=_dds("geometry_msgs/msg/TransformStamped")):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    transform: Transform = field(default_factory=Transform)


@dataclass
class TFMessage(IdlStruct, typename=_dds("tf2_msgs/msg/TFMessage")):
    transforms: sequence[TransformStamped] = field(default_factory=list)


@dataclass
class Twist(IdlStruct, typename=_dds("geometry_msgs/msg/Twist")):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class TwistStamped(IdlStruct, typename=_dds("geometry_msgs/msg/TwistStamped")):
    header: Header = field(default_factory=Header)
    twist: Twist = field(default_factory=Twist)


def _zeros36() -> list[float]:
    return [0.0] * 36


@dataclass
class PoseWithCovariance(IdlStruct, typename=_dds("geometry_msgs/msg/PoseWithCovariance")):
    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=_zeros36)


@dataclass
class TwistWithCovariance(IdlStruct, typename=_dds("geometry_msgs/msg/TwistWithCovariance")):
    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = field(default_factory=_zeros36)


@dataclass
class Odometry(IdlStruct, typename=_dds("nav_msgs/msg/Odometry")):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
class CompressedImage(IdlStruct, typename=_dds("sensor_msgs/msg/CompressedImage")):
    header: Header = field(default_factory=Header)
    format: str = ""
    data: sequence[uint8] = field(default_factory=list)


@dataclass
class UVCoordinate(IdlStruct, typename=_dds("visualization_msgs/msg/UVCoordinate")):
    u: float32 = 0.0
    v: float32 = 0.0


@dataclass
class MeshFile(IdlStruct, typename=_dds("visualization_msgs/msg/MeshFile")):
    filename: str = ""
    data: sequence[uint8] = field(default_factory=list)


@dataclass
class Marker(IdlStruct, typename=_dds("visualization_msgs/msg/Marker")):
    header: Header = field(default_factory=Header)
    ns: str = ""
    id: int32 = 0
    type: int32 = 0
    action: int32 = 0
    pose: Pose = field(default_factory=Pose)
    scale: Vector3 = field(default_factory=Vector3)
    color: ColorRGBA = field(default_factory=ColorRGBA)
    lifetime: Duration = field(default_factory=Duration)
    frame_locked: bool = False
    points: sequence[Point] = field(default_factory=list)
    colors: sequence[ColorRGBA] = field(default_factory=list)
    texture_resource: str = ""
    texture: CompressedImage = field(default_factory=CompressedImage)
    uv_coordinates: sequence[UVCoordinate] = field(default_factory=list)
    text: str = ""
    mesh_resource: str = ""
    mesh_file: MeshFile = field(default_factory=MeshFile)
    mesh_use_embedded_materials: bool = False


@dataclass
class MarkerArray(IdlStruct, typename=_dds("visualization_msgs/msg/MarkerArray")):
    markers: sequence[Marker] = field(default_factory=list)


#: ROS 2 type name → struct, for the types a bag of the node's topics holds.
ROS_TYPES: dict[str, type] = {
    "builtin_interfaces/msg/Time": Time, "std_msgs/msg/String": String,
    "geometry_msgs/msg/Twist": Twist, "geometry_msgs/msg/TwistStamped": TwistStamped,
    "nav_msgs/msg/Odometry": Odometry, "tf2_msgs/msg/TFMessage": TFMessage,
    "visualization_msgs/msg/MarkerArray": MarkerArray,
}  # fmt: skip

#: Bytes of a ``rmw_dds_common/msg/Gid`` per distribution.
GID_BYTES = {"humble": 24, "jazzy": 16}


@functools.cache
def discovery_types(distro: str) -> tuple[type, type, type]:
    """(Gid, NodeEntitiesInfo, ParticipantEntitiesInfo) as ``distro`` ("humble" or
    "jazzy") defines them."""
    if distro not in GID_BYTES:
        raise ValueError(f"distro must be one of {', '.join(GID_BYTES)}, got {distro!r}")
    n = GID_BYTES[distro]

    @dataclass
    class Gid(IdlStruct, typename=_dds("rmw_dds_common/msg/Gid")):
        data: array[uint8, n] = field(default_factory=lambda: [0] * n)

    @dataclass
    class NodeEntitiesInfo(IdlStruct, typename=_dds("rmw_dds_common/msg/NodeEntitiesInfo")):
        node_namespace: bounded_str[256] = "/"
        node_name: bounded_str[256] = ""
        reader_gid_seq: sequence[Gid] = field(default_factory=list)
        writer_gid_seq: sequence[Gid] = field(default_factory=list)

    participant_info = _dds("rmw_dds_common/msg/ParticipantEntitiesInfo")

    @dataclass
    class ParticipantEntitiesInfo(IdlStruct, typename=participant_info):
        gid: Gid = field(default_factory=Gid)
        node_entities_info_seq: sequence[NodeEntitiesInfo] = field(default_factory=list)

    return Gid, NodeEntitiesInfo, ParticipantEntitiesInfo
