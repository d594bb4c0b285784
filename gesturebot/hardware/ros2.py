"""The ROS 2 node, over DDS: skeletons in, ``geometry_msgs/Twist`` out, no ROS 2 install.

ROS 2 nodes talk DDS on the wire; its tier-1 middleware is Eclipse Cyclone DDS. This
node is a Cyclone DDS participant (``pip install cyclonedds``: the C library is inside
the wheel) that uses ROS 2's topic names (``rt/cmd_vel``), type names
(``geometry_msgs::msg::dds_::Twist_``) and encoding (XCDR1): to every ROS 2 node on the
same domain its topics are ordinary ROS 2 topics (:mod:`gesturebot.hardware.ros2_msgs`).
Everything between input and output is :class:`~gesturebot.interaction.loop.InteractionLoop`
— the one loop of the ROS 1 node, the replays and every simulated study.

Topics (node ``gesturebot`` by default; ``~`` is ``/<node name>``):

==========================  ====================================  ======================
``/tf``                      tf2_msgs/TFMessage (in; ``--skeletons  openni_tracker's
                             tf``, the default)                    conventions: joints
                                                                   under ``--camera-frame``
``/body_tracking_data``      visualization_msgs/MarkerArray (in;   the Azure Kinect ROS
                             ``--skeletons markers``)              driver (sensing.markers)
``/odom``                    nav_msgs/Odometry (in)                ``''``: dead reckoning
``/cmd_vel``                 geometry_msgs/Twist, or TwistStamped  the behaviours'
                             with ``--stamped`` (out)              velocities
``~/events``                 std_msgs/String (out)                 every event as JSON
``~/question``               std_msgs/String (out, transient       ``{"options": [...]}``
                             local)
``~/answer``                 std_msgs/String (in)                  a behaviour, its
                                                                   number, 0 or empty
``ros_discovery_info``       rmw_dds_common/ParticipantEntitiesInfo  so that ``ros2 node
                             (out, transient local)                list`` shows the node
==========================  ====================================  ======================

QoS: every input is read best effort, depth 100 (a best-effort reader matches reliable
and best-effort writers alike: openni_tracker's reliable ``/tf``, the Azure driver's
default, the Create 3's best-effort ``/odom``); every output is written reliable,
volatile, depth 10 (what ``/cmd_vel`` subscribers ask for; a reliable writer serves
best-effort readers too), but the question (transient local, depth 1). The domain is
``ROS_DOMAIN_ID`` (0 if unset) or ``--domain-id``; which network interfaces and peers Cyclone
DDS uses is its own ``CYCLONEDDS_URI`` (docs/hardware.md).

Safety as on ROS 1: the base is halted when a behaviour's user is lost or no skeleton
arrives for ``watchdog`` s, when a tick stalls for ``stall_timeout`` s (a watch thread
sends a zero velocity), when odometry stops for a second, and on SIGINT/SIGTERM (zeros go
out before the process exits).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import queue
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..interaction import CommandedBase, InteractionLoop, LoopConfig
from ..interaction.base import DriveLimits, Odometry
from ..interaction.controller import Event, ask_console
from ..sensing.markers import MARKER_AXES, MarkerAssembler, MarkerError, parse_marker_array_cdr
from ..sensing.openni import OpenNIAssembler, TfError, parse_tf_cdr
from .nodecore import LoopTicker, answer_of, odometry_of

__all__ = ["DISTROS", "LOOPBACK_CONFIG", "Ros2Config", "Ros2Node", "dds_qos", "main_live_ros2",
           "missing_dds", "participant", "play_take", "skeleton_messages"]  # fmt: skip

#: A Cyclone DDS configuration (``CYCLONEDDS_URI``) for loopback only, with unicast
#: discovery: what the tests and ``bench-ros --ros2`` use, and what a machine without
#: multicast needs for processes on it to find each other.
LOOPBACK_CONFIG = ("<CycloneDDS><Domain id='any'><General><Interfaces>"
                   "<NetworkInterface address='127.0.0.1'/></Interfaces>"
                   "<AllowMulticast>false</AllowMulticast></General><Discovery>"
                   "<ParticipantIndex>auto</ParticipantIndex>"
                   "<MaxAutoParticipantIndex>60</MaxAutoParticipantIndex>"
                   "<Peers><Peer address='127.0.0.1'/></Peers></Discovery></Domain>"
                   "</CycloneDDS>")  # fmt: skip

DISTROS = ("humble", "jazzy")
SKELETON_SOURCES = ("tf", "markers")


def missing_dds() -> str | None:
    """None when Cyclone DDS's Python binding imports; otherwise why not, and what to do."""
    try:
        import cyclonedds.domain  # noqa: F401
    except Exception as exc:  # ImportError, or a wheel without its library
        return (f"the ROS 2 node needs Cyclone DDS's Python binding ({type(exc).__name__}: "
                f"{exc}): pip install -e '.[ros2]' (or ./run live --ros2)")  # fmt: skip
    return None


def domain_id(given: int | None = None) -> int:
    """``given``, else ``ROS_DOMAIN_ID``, else 0; checked against ROS 2's range 0–232."""
    if given is None:
        text = os.environ.get("ROS_DOMAIN_ID", "").strip()
        try:
            given = int(text) if text else 0
        except ValueError:
            raise ValueError(f"ROS_DOMAIN_ID={text!r} is not a number") from None
    if not 0 <= given <= 232:
        raise ValueError(f"ROS domain id must be 0–232, got {given}")
    return given


def topic_name(ros_name: str) -> str:
    """A ROS 2 topic name (``/cmd_vel``) → its DDS topic name (``rt/cmd_vel``)."""
    name = ros_name.strip()
    if not name or any(c.isspace() for c in name):
        raise ValueError(f"not a topic name: {ros_name!r}")
    return "rt/" + name.lstrip("/")


def dds_qos(reliable: bool, depth: int = 10, transient_local: bool = False):
    """Cyclone DDS QoS as ROS 2's rmw sets it: XCDR1, keep-last ``depth``."""
    from cyclonedds.core import Policy, Qos
    from cyclonedds.util import duration

    return Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)) if reliable
        else Policy.Reliability.BestEffort,
        Policy.History.KeepLast(depth),
        Policy.Durability.TransientLocal if transient_local else Policy.Durability.Volatile,
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )  # fmt: skip


def participant(domain: int | None = None):
    """A Cyclone DDS domain participant on the ROS domain (:func:`domain_id`)."""
    from cyclonedds.domain import DomainParticipant

    return DomainParticipant(domain_id(domain))


@dataclass
class Ros2Config:
    """The node's settings (the flags of ``gesturebot live --ros2``)."""

    library: Path
    skeletons: str = "tf"  # "tf" (openni_tracker's conventions) or "markers" (Azure Kinect)
    camera_frame: str = "openni_depth_frame"
    mirrored: bool = True
    markers_topic: str = "/body_tracking_data"
    marker_axes: str = "optical"
    cmd_topic: str = "/cmd_vel"
    stamped: bool = False  # TwistStamped (Jazzy's nav2 default) instead of Twist
    odom_topic: str = "/odom"  # "": dead reckoning
    node_name: str = "gesturebot"
    namespace: str = "/"
    distro: str = "humble"
    domain: int | None = None
    idle_rate: float = 10.0  # Hz: ticks when no skeleton arrives
    ask: str = "console"
    answer_timeout: float = 60.0
    stall_timeout: float = 0.5
    record: Path | None = None
    events_log: Path | None = None
    behaviours: list[str] | None = None
    limits: DriveLimits = field(default_factory=DriveLimits)
    loop: LoopConfig = field(default_factory=LoopConfig)
    recognizer: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.skeletons not in SKELETON_SOURCES:
            raise ValueError(f"skeletons must be one of {', '.join(SKELETON_SOURCES)}, "
                             f"got {self.skeletons!r}")  # fmt: skip
        if self.marker_axes not in MARKER_AXES:
            raise ValueError(f"marker axes must be one of {', '.join(MARKER_AXES)}")
        if self.distro not in DISTROS:
            raise ValueError(f"distro must be one of {', '.join(DISTROS)}, got {self.distro!r}")
        if self.ask not in ("console", "topic"):
            raise ValueError(f"ask must be 'console' or 'topic', got {self.ask!r}")
        if not (math.isfinite(self.idle_rate) and 2.0 <= self.idle_rate <= 100.0):
            raise ValueError(f"idle_rate must be 2–100 Hz, got {self.idle_rate!r}")
        for name in ("answer_timeout", "stall_timeout"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number of seconds, got {v!r}")
        if not self.node_name.replace("_", "").isalnum():
            raise ValueError(f"node name {self.node_name!r}: letters, digits and _ only")
        for t in (self.cmd_topic, self.markers_topic, *([self.odom_topic] * bool(self.odom_topic))):
            topic_name(t)
        domain_id(self.domain)

    @property
    def private(self) -> str:
        """``~``: the node's own namespace, ``/<namespace>/<node name>``."""
        ns = self.namespace.strip("/")
        return f"/{ns}/{self.node_name}" if ns else f"/{self.node_name}"


def _raw_take():
    """Cyclone DDS's take of serialized samples ((CDR bytes, info) pairs), or None where the
    binding has no such call: ``/tf`` is parsed from its bytes (:func:`parse_tf_cdr`),
    twelve times cheaper than the binding's own deserializer at 450 messages a second."""
    try:
        from cyclonedds._clayer import ddspy_take
        from cyclonedds.core import InstanceState, SampleState, ViewState
    except ImportError:  # pragma: no cover - another binding version
        return None
    mask = SampleState.Any | ViewState.Any | InstanceState.Any

    def take(reader, n: int) -> list[bytes]:
        got = ddspy_take(reader._ref, mask, n)
        if isinstance(got, int):
            raise RuntimeError(f"Cyclone DDS take failed ({got})")
        return [data for data, info in got if info.valid_data]

    return take


class _Recorder:
    """The node's ROS 2 bag (MCAP, through rosbags): every message in and out, as the CDR
    bytes that went over the wire."""

    def __init__(self, path: Path) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        if path.exists():
            raise ValueError(f"--record {path}: already exists (a ROS 2 bag is a new folder)")
        path.parent.mkdir(parents=True, exist_ok=True)
        self.store = get_typestore(Stores.ROS2_HUMBLE)
        self.writer = Writer(path, version=8, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self.conns: dict[str, object] = {}
        self.lock = threading.Lock()
        self.failed: str | None = None

    def write(self, topic: str, msgtype: str, sample) -> None:
        """``sample``: a message, or its CDR bytes as they came over the wire."""
        if self.failed:
            return
        with self.lock:
            try:
                conn = self.conns.get(topic)
                if conn is None:
                    conn = self.writer.add_connection(topic, msgtype, typestore=self.store)
                    self.conns[topic] = conn
                data = sample if isinstance(sample, bytes) else sample.serialize()
                self.writer.write(conn, time.time_ns(), data)
            except Exception as exc:  # a full disk: stop recording, go on
                self.failed = f"{type(exc).__name__}: {exc}"
                print(f"gesturebot: recording stopped: {self.failed}", file=sys.stderr,
                      flush=True)  # fmt: skip

    def close(self) -> None:
        with self.lock, contextlib.suppress(Exception):
            self.writer.close()


class Ros2Node(LoopTicker):
    """The running node: one DDS participant, one thread that waits on every input and
    ticks the loop, one watch thread. Ticks run one at a time; nothing a tick calls can
    leave the base moving on an exception."""

    def __init__(self, config: Ros2Config) -> None:
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet
        from cyclonedds.pub import DataWriter
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic

        from ..recognition.engine import warm_up
        from . import ros2_msgs as M  # noqa: N812 (the messages, as in ROS code)
        from .settings import open_recognizer

        self.M = M
        self.config = c = config
        self.malformed = 0  # samples that could not be used
        self.frames_in = 0
        self._shut = threading.Event()
        self._init_ticks()  # one tick at a time, the stall watch (nodecore)
        self._odom: tuple[float, Odometry] | None = None
        self._answers: queue.Queue[str] = queue.Queue()
        self._raw = _raw_take()
        # first: a library built with other settings is refused before anything else opens
        self.recognizer = open_recognizer(c.library, c.recognizer)
        self._bag = _Recorder(c.record) if c.record is not None else None
        self._events_log = open(c.events_log, "a") if c.events_log else None  # noqa: SIM115
        warm_up()  # the DTW kernels now, not in the tick that first recognises
        self.dp = participant(c.domain)
        dp = self.dp
        inputs = dds_qos(reliable=False, depth=100)
        outputs = dds_qos(reliable=True, depth=10)

        def reader(name: str, kind):
            return DataReader(dp, Topic(dp, topic_name(name), kind), qos=inputs)

        def writer(name: str, kind, qos=outputs):
            return DataWriter(dp, Topic(dp, topic_name(name), kind), qos=qos)

        self.cmd_type = M.TwistStamped if c.stamped else M.Twist
        self.cmd_msgtype = ("geometry_msgs/msg/TwistStamped" if c.stamped
                            else "geometry_msgs/msg/Twist")  # fmt: skip
        self.cmd_pub = writer(c.cmd_topic, self.cmd_type)
        self.events_pub = writer(f"{c.private}/events", M.String,
                                 dds_qos(reliable=True, depth=100))  # fmt: skip
        latched = dds_qos(reliable=True, depth=1, transient_local=True)
        self.question_pub = writer(f"{c.private}/question", M.String, latched)
        self.readers = {}
        if c.skeletons == "tf":
            self.skeleton_topic = "/tf"
            self.readers["/tf"] = reader("/tf", M.TFMessage)
            self.tf_assembler = OpenNIAssembler(camera_frame=c.camera_frame, mirrored=c.mirrored)
        else:
            self.skeleton_topic = c.markers_topic
            self.readers[c.markers_topic] = reader(c.markers_topic, M.MarkerArray)
            self.marker_assembler = MarkerAssembler(axes=c.marker_axes)
        if c.odom_topic:
            self.readers[c.odom_topic] = reader(c.odom_topic, M.Odometry)
        self.answer_sub = DataReader(dp, Topic(dp, topic_name(f"{c.private}/answer"), M.String),
                                     qos=dds_qos(reliable=True, depth=10))  # fmt: skip
        self._announce()
        self.waitset = WaitSet(dp)
        any_state = SampleState.Any | ViewState.Any | InstanceState.Any
        self._conditions = [ReadCondition(r, any_state) for r in self.readers.values()]
        for cond in self._conditions:
            self.waitset.attach(cond)
        self.driver = CommandedBase(self._send, time.time, c.limits,
                                    self._odometry if c.odom_topic else None)  # fmt: skip
        ask = ask_console if c.ask == "console" else self._ask_topic
        self.loop = InteractionLoop(self.recognizer, self.driver, self._asking(ask),
                                    c.behaviours, c.loop, on_event=self._publish_event)  # fmt: skip
        self._watch_thread = threading.Thread(target=self._watch_loop, daemon=True, name="watch")
        self._watch_thread.start()

    # -- discovery ---------------------------------------------------------------------------
    def _announce(self) -> None:
        """Publish the node on ``ros_discovery_info`` as rmw_cyclonedds does: the
        participant's GUID and the node's readers and writers, so ``ros2 node list`` and
        ``ros2 node info`` see it."""
        from cyclonedds.pub import DataWriter
        from cyclonedds.topic import Topic

        Gid, NodeInfo, ParticipantInfo = self.M.discovery_types(self.config.distro)
        n = len(Gid().data)

        def gid(entity) -> object:
            raw = list(entity.guid.bytes) + [0] * n
            return Gid(data=raw[:n])

        readers = [*self.readers.values(), self.answer_sub]
        writers = [self.cmd_pub, self.events_pub, self.question_pub]
        ns = "/" + self.config.namespace.strip("/")
        info = ParticipantInfo(gid=gid(self.dp), node_entities_info_seq=[NodeInfo(
            node_namespace=ns, node_name=self.config.node_name,
            reader_gid_seq=[gid(r) for r in readers],
            writer_gid_seq=[gid(w) for w in writers])])  # fmt: skip
        self.discovery_pub = DataWriter(
            self.dp, Topic(self.dp, "ros_discovery_info", ParticipantInfo),
            qos=dds_qos(reliable=True, depth=1, transient_local=True))  # fmt: skip
        self.discovery_pub.write(info)
        self.discovery_info = info

    # -- inputs (the node's own thread) ----------------------------------------------------------
    def _take(self) -> list:
        """Everything that arrived: returns the frames it completes (odometry is stored on
        the way)."""
        frames = []
        tf = self.config.skeletons == "tf"
        for topic, r in self.readers.items():
            if topic == self.skeleton_topic and self._raw is not None:
                kind = "tf2_msgs/msg/TFMessage" if tf else "visualization_msgs/msg/MarkerArray"
                for data in self._raw(r, 1000):  # skeletons straight from their bytes
                    if self._bag is not None:
                        self._bag.write(topic, kind, data)
                    frames += self._frames_of_tf(data) if tf else self._frames_of_markers(data)
                continue
            samples = r.take(N=1000)
            if topic == self.skeleton_topic:
                kind = "tf2_msgs/msg/TFMessage" if tf else "visualization_msgs/msg/MarkerArray"
                for s in samples:
                    if self._bag is not None:
                        self._bag.write(topic, kind, s)
                    frames += self._frames_of_tf(s.serialize()) if tf else self._frames_of(s)
            else:
                for s in samples:
                    self._on_odom(s)
        self.frames_in += len(frames)
        return frames

    def _frames_of_tf(self, data: bytes) -> list:
        try:
            transforms = parse_tf_cdr(data)
        except TfError:
            self.malformed += 1
            return []
        out = []
        for stamp, parent, child, xyz, _ in transforms:
            f = self.tf_assembler.add(stamp, parent, child, xyz)
            if f is not None:
                out.append(f)
        return out

    def _frames_of_markers(self, data: bytes) -> list:
        try:
            return self.marker_assembler.frames(parse_marker_array_cdr(data))
        except MarkerError:
            self.malformed += 1
            return []

    def _frames_of(self, sample) -> list:
        try:
            return self.marker_assembler.frames(
                (m.id, m.action, m.header.stamp.to_sec(),
                 (m.pose.position.x, m.pose.position.y, m.pose.position.z))
                for m in sample.markers)  # fmt: skip
        except Exception:  # a malformed sample: counted, never the loop's end
            self.malformed += 1
            return []

    def _on_odom(self, msg) -> None:
        if self._bag is not None:
            self._bag.write(self.config.odom_topic, "nav_msgs/msg/Odometry", msg)
        odom = odometry_of(msg)
        if odom is None:  # ignored: odometry goes stale, behaviours stop
            self.malformed += 1
            return
        self._odom = (time.time(), odom)

    def _odometry(self) -> Odometry | None:
        got = self._odom
        if got is None or time.time() - got[0] > 1.0:
            return None  # none yet, or stale
        return got[1]

    # -- outputs ------------------------------------------------------------------------------
    def _twist(self, v: float, omega: float):
        M = self.M
        twist = M.Twist(linear=M.Vector3(x=float(v)), angular=M.Vector3(z=float(omega)))
        if self.config.stamped:
            return M.TwistStamped(header=M.Header(stamp=M.Time.from_sec(time.time())),
                                  twist=twist)  # fmt: skip
        return twist

    def _write_cmd(self, v: float, omega: float) -> None:
        msg = self._twist(v, omega)
        self.cmd_pub.write(msg)
        if self._bag is not None:
            self._bag.write(self.config.cmd_topic, self.cmd_msgtype, msg)

    def _zero(self, times: int = 1) -> None:
        for _ in range(times):
            with contextlib.suppress(Exception):
                self._write_cmd(0.0, 0.0)

    def _send(self, v: float, omega: float) -> None:
        if (v != 0.0 or omega != 0.0) and (self._shut.is_set() or self._stalled):
            v = omega = 0.0  # shutting down, or the loop stalled: only zeros go out
        self._write_cmd(v, omega)

    def _publish_event(self, e: Event) -> None:
        text = e.to_json()
        msg = self.M.String(data=text)
        self.events_pub.write(msg)
        if self._bag is not None:
            self._bag.write(f"{self.config.private}/events", "std_msgs/msg/String", msg)
        self._log_event_line(text)
        fields = (("label", e.label), ("cost", e.cost), ("reason", e.reason))
        detail = " ".join(f"{k}={v}" for k, v in fields if v is not None)
        print(f"gesturebot: {e.kind} {detail}".rstrip(), flush=True)

    # -- the question -----------------------------------------------------------------------------
    def _ask_topic(self, options: list[str]) -> str | None:
        """The question on ``~/question``; the answer from ``~/answer`` (a name, a number,
        or 0/empty to discard); None after ``answer_timeout`` s or on shutdown."""
        self.answer_sub.take(N=100)  # answers given before the question don't count
        self.question_pub.write(self.M.String(data=json.dumps({"options": options})))
        deadline = time.time() + self.config.answer_timeout
        while not self._shut.is_set() and time.time() < deadline:
            for s in self.answer_sub.take(N=10):
                done, answer = answer_of(s.data, options)
                if done:
                    return answer
                self._warn(f"gesturebot: {s.data.strip()!r} is not one of {options}; ask again")
            time.sleep(0.05)
        return None

    # -- the loop: tick() and the rest are LoopTicker's (nodecore) -------------------------------
    def _now(self) -> float:
        return time.time()

    def _shutting(self) -> bool:
        return self._shut.is_set()

    def _warn(self, text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    def _watch_loop(self) -> None:
        """The stall watch (:meth:`LoopTicker._watch`) every 50 ms until shutdown."""
        while not self._shut.wait(0.05):
            self._watch()

    def stop(self, *_args) -> None:
        """Ask the node to stop (a signal handler): :meth:`spin` returns soon after; a
        question waiting at the console is abandoned."""
        self._shut.set()
        if self._in_ask and self.config.ask == "console":
            raise KeyboardInterrupt

    def spin(self) -> None:
        """Wait on every input and tick the loop until :meth:`stop`; then shut down."""
        from cyclonedds.util import duration

        period = 1.0 / self.config.idle_rate
        batch = 1.0 / 30.0  # s: what arrives within it is taken at once (15 /tf messages
        # make one skeleton; waking for each would cost more than the loop itself)
        woke = 0.0
        try:
            while not self._shut.is_set():
                self.waitset.wait(duration(seconds=period))
                if self._shut.is_set():
                    break
                wait = woke + batch - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                woke = time.monotonic()
                frames = self._take()
                if frames:
                    self.tick(frames)
                elif time.time() - self._last_tick >= 0.9 * period:
                    self.tick([])
        finally:
            self.shutdown()

    def shutdown(self) -> None:
        """Zeros to the base, the loop's own shutdown, the library and the bag closed."""
        self._shut.set()
        self._zero(3)
        locked = self._tick_lock.acquire(timeout=2.0)
        try:
            if locked:
                with contextlib.suppress(Exception):
                    self.loop.shutdown(time.time())
            self._zero(3)
            time.sleep(0.2)  # let the zeros go out before the participant closes
        finally:
            if locked:
                if self._bag is not None:
                    self._bag.close()
                    self._bag = None
                with contextlib.suppress(Exception):
                    self.recognizer.close()
                if self._events_log is not None:
                    with contextlib.suppress(Exception):
                        self._events_log.close()
                    self._events_log = None
                self._tick_lock.release()


def skeleton_messages(frame, stamp: float, markers: bool = False, per_joint: bool = False,
                      camera_frame: str = "openni_depth_frame") -> list:  # fmt: skip
    """``frame`` as a tracker sends it, stamped ``stamp`` (s): openni_tracker's ``/tf``
    (mirrored joint names ``<joint>_<user>`` under ``camera_frame``; one ``TFMessage``, or
    one per joint with ``per_joint``), or the Azure Kinect driver's ``MarkerArray``
    (``markers``: all 32 joints' spheres, as the driver sends them; ids and axes of
    :mod:`gesturebot.sensing.markers`)."""
    from ..sensing.markers import MarkerAssembler
    from ..sensing.openni import mirror_name
    from ..sensing.skeleton import JOINTS
    from . import ros2_msgs as M  # noqa: N812 (the messages, as in ROS code)

    header = M.Header(stamp=M.Time.from_sec(stamp), frame_id=camera_frame)
    if markers:
        header = M.Header(stamp=header.stamp, frame_id="depth_camera_link")
        return [M.MarkerArray([M.Marker(header=header, ns="joints", id=mid, type=2,
                                        pose=M.Pose(M.Point(*xyz)),
                                        scale=M.Vector3(0.05, 0.05, 0.05),
                                        color=M.ColorRGBA(0.2, 0.8, 0.2, 1.0),
                                        lifetime=M.Duration(0, 250_000_000))
                               for mid, xyz in MarkerAssembler.to_markers(frame, all_joints=True)
                               ])]  # fmt: skip
    tfs = [M.TransformStamped(header=header, child_frame_id=f"{mirror_name(j)}_{frame.user_id}",
                              transform=M.Transform(M.Vector3(*map(float, p))))
           for j, p in zip(JOINTS, frame.positions, strict=True)]  # fmt: skip
    return [M.TFMessage([t]) for t in tfs] if per_joint else [M.TFMessage(tfs)]


def play_take(writer, frames, rate: float = 30.0, stop: threading.Event | None = None,
              markers: bool = False, per_joint: bool = False,
              counter: list[int] | None = None) -> int:  # fmt: skip
    """Write ``frames`` with ``writer`` (a DataWriter of ``/tf`` or of the markers topic)
    in real time at ``rate`` Hz, each stamped with the wall clock; returns how many went
    out (fewer if ``stop`` is set), ``counter[0]`` counting along."""
    start = time.monotonic()
    sent = 0
    for k, f in enumerate(frames):
        if stop is not None and stop.is_set():
            break
        wait = start + k / rate - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        for msg in skeleton_messages(f, time.time(), markers, per_joint):
            writer.write(msg)
        sent += 1
        if counter is not None:
            counter[0] += 1
    return sent


def main_live_ros2(args) -> int:
    """``gesturebot live --ros2``: start the node and run until SIGINT or SIGTERM."""
    why = missing_dds()
    if why is not None:
        print(f"gesturebot live --ros2: {why}", file=sys.stderr)
        return 2
    from ..recognition import LibraryError
    from ..recognition.configs import check_library
    from .settings import recognizer_settings

    library = Path(args.library or "gestures.gbl").expanduser()
    try:
        settings = recognizer_settings(args)
        check_library(library, settings)
        config = Ros2Config(
            library=library,
            skeletons=args.skeletons,
            camera_frame=args.camera_frame or "openni_depth_frame",
            mirrored=not args.not_mirrored,
            markers_topic=args.markers_topic,
            marker_axes=args.marker_axes,
            cmd_topic=args.cmd_topic or "/cmd_vel",
            stamped=args.stamped,
            odom_topic="/odom" if args.odom_topic is None else args.odom_topic,
            node_name=args.node_name,
            distro=args.distro,
            domain=args.domain_id,
            ask=args.ask or ("console" if sys.stdin.isatty() else "topic"),
            answer_timeout=60.0 if args.answer_timeout is None else args.answer_timeout,
            record=Path(args.record) if args.record else None,
            events_log=Path(args.events) if args.events else None,
            behaviours=args.behaviours.split(",") if args.behaviours else None,
            limits=DriveLimits(max_speed=0.7 if args.max_speed is None else args.max_speed,
                               max_turn_rate=(math.pi if args.max_turn_rate is None
                                              else args.max_turn_rate)),
            loop=LoopConfig(watchdog=0.5 if args.watchdog is None else args.watchdog,
                            watch_user=not args.no_watch_user, watch_turning=args.watch_turning,
                            recentre=not args.no_recentre),
            recognizer=settings,
        )  # fmt: skip
        node = Ros2Node(config)
    except (ValueError, LibraryError) as exc:
        print(f"gesturebot live: {exc}", file=sys.stderr, flush=True)
        return 2
    signal.signal(signal.SIGINT, node.stop)
    signal.signal(signal.SIGTERM, node.stop)
    g, s = node.recognizer.gestures, node.recognizer.settings()
    print(f"gesturebot: {len(g)} gestures in {config.library} "
          f"({', '.join(g) or 'none yet: teach one with the T-pose'}); features "
          f"{s['features']}, rule {s['rule']}; skeletons from {node.skeleton_topic}, "
          f"{'TwistStamped' if config.stamped else 'Twist'} on {config.cmd_topic}, domain "
          f"{domain_id(config.domain)}, node {config.private} ({config.distro})",
          flush=True)  # fmt: skip
    print("gesturebot: ready", flush=True)
    node.spin()
    return 0
