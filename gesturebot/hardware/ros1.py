"""The ROS 1 node: openni_tracker's ``/tf`` in, ``geometry_msgs/Twist`` out.

Thin on purpose: it turns ROS messages into :class:`~gesturebot.sensing.SkeletonFrame`
values (through :class:`~gesturebot.sensing.openni.OpenNIAssembler`) and the base's
commands into ``Twist`` messages (through :class:`~gesturebot.interaction.loop.CommandedBase`);
everything between is :class:`~gesturebot.interaction.loop.InteractionLoop` — the controller,
recogniser and behaviours that run in simulation.

Topics (names relative to the node, ``gesturebot`` by default):

======================  =========================  ====================================
``/tf``, ``/tf_static``  tf2_msgs/TFMessage (in)    openni_tracker's joints; the camera
                                                    chain if joints hang under another
                                                    frame
``/odom``                nav_msgs/Odometry (in)     the base's odometry (``--odom-topic``;
                                                    empty: dead reckoning)
``/cmd_vel_mux/input/    geometry_msgs/Twist (out)  velocity commands (``--cmd-topic``;
navi``                                              ``/cmd_vel`` for most bases)
``~events``              std_msgs/String (out)      every event as a JSON object
``~question``            std_msgs/String (out,      ``{"options": [...]}`` when a taught
                         latched)                   gesture needs its behaviour
``~answer``              std_msgs/String (in)       the answer: a behaviour's name or
                                                    number; ``0`` or empty discards
======================  =========================  ====================================

Safety: the base is halted when a behaviour's user is lost or no skeleton arrives for
``watchdog`` s (:class:`~gesturebot.interaction.loop.LoopConfig`), when the node's loop stalls
for ``stall_timeout`` s (a timer thread sends a zero ``Twist``), when odometry stops, and on
shutdown (``rospy.on_shutdown``). Needs Debian's (or ROS's) rospy, tf2_ros, geometry_msgs,
std_msgs, tf2_msgs and nav_msgs; see docs/hardware.md for making the ``.venv`` see them.
"""

from __future__ import annotations

import contextlib
import json
import math
import queue
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..interaction import CommandedBase, InteractionLoop, LoopConfig
from ..interaction.base import DriveLimits, Odometry
from ..interaction.controller import Event, ask_console
from ..sensing.openni import OpenNIAssembler, TfError, parse_tf_message
from .nodecore import LoopTicker, answer_of, odometry_of

__all__ = ["ROS_MODULES", "NodeConfig", "RosNode", "missing_ros", "publish_take"]

#: What the node imports; :func:`missing_ros` says which of them cannot be imported.
ROS_MODULES = ("rospy", "tf2_ros", "geometry_msgs.msg", "std_msgs.msg", "tf2_msgs.msg",
               "nav_msgs.msg")  # fmt: skip


def missing_ros() -> str | None:
    """None when the ROS 1 Python packages import; otherwise why not, and what to do."""
    import importlib

    missing, first = [], ""
    for name in ROS_MODULES:
        try:
            importlib.import_module(name)
        except Exception as exc:  # ImportError, or a broken ROS install
            missing.append(name)
            first = first or f"{type(exc).__name__}: {exc}"
    if not missing:
        return None
    return (f"ROS 1 Python packages not importable: {', '.join(missing)} ({first}). "
            "On Debian 12: "
            "`./run ros-setup` (apt-get install ros-core python3-rospy python3-tf2-ros "
            "python3-geometry-msgs python3-nav-msgs, then lets .venv see them); see "
            "docs/hardware.md")  # fmt: skip


@dataclass
class NodeConfig:
    """The node's settings (CLI flags of ``gesturebot live --ros``, or ``~private``
    parameters of the same names with ``_`` for ``-``)."""

    library: Path
    camera_frame: str = "openni_depth_frame"
    mirrored: bool = True
    cmd_topic: str = "/cmd_vel_mux/input/navi"
    odom_topic: str = "/odom"
    idle_rate: float = 10.0  # Hz: ticks when no skeleton arrives (skeletons tick the loop)
    ask: str = "console"  # "console" or "topic"
    answer_timeout: float = 60.0
    stall_timeout: float = 0.5
    record: Path | None = None
    events_log: Path | None = None
    behaviours: list[str] | None = None
    limits: DriveLimits = field(default_factory=DriveLimits)
    loop: LoopConfig = field(default_factory=LoopConfig)
    #: The recogniser's settings (as ``Recognizer.settings()``, all or some): a new library
    #: is created with them, an existing one built with other values is refused
    #: (``SettingsMismatchError``); empty: a library's own, the paper's defaults for a new
    #: one. ``gesturebot live`` fills it from the recogniser options.
    recognizer: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.ask not in ("console", "topic"):
            raise ValueError(f"ask must be 'console' or 'topic', got {self.ask!r}")
        if not (math.isfinite(self.idle_rate) and 2.0 <= self.idle_rate <= 100.0):
            raise ValueError(f"idle_rate must be 2–100 Hz, got {self.idle_rate!r}")
        for name in ("answer_timeout", "stall_timeout"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number of seconds, got {v!r}")


def _rotate(q: tuple[float, float, float, float], p: np.ndarray) -> np.ndarray:
    """Point p (3,) rotated by the unit quaternion q = (x, y, z, w)."""
    x, y, z, w = q
    u = np.array([x, y, z])
    return p + 2.0 * np.cross(u, np.cross(u, p) + w * p)


class RosNode(LoopTicker):
    """The running node (``rospy.init_node`` must have been called).

    Threads: rospy's ``/tf`` thread ticks the loop whenever it completes a skeleton; an
    idle timer ticks it when none comes; a watch timer sends a zero ``Twist`` when a tick
    has been running for ``stall_timeout`` s while the base may move. Ticks run one at a
    time (``_tick_lock``); nothing a tick calls can leave the base moving on an exception.
    """

    def __init__(self, config: NodeConfig) -> None:
        import rospy
        import tf2_ros
        from geometry_msgs.msg import TransformStamped, Twist
        from nav_msgs.msg import Odometry as OdometryMsg
        from std_msgs.msg import String
        from tf2_msgs.msg import TFMessage

        from ..recognition.engine import warm_up
        from .settings import open_recognizer

        self.rospy, self._Twist, self._String = rospy, Twist, String
        self._TransformStamped, self._TFMessage = TransformStamped, TFMessage
        self.config = c = config
        # state first: callbacks may fire as soon as they are registered
        self.malformed = 0  # /tf messages that could not be parsed
        self._shut = False
        self._lock = threading.Lock()  # the bag and its queue
        self._init_ticks()  # one tick at a time, the stall watch (nodecore)
        self.assembler = OpenNIAssembler(camera_frame=c.camera_frame, mirrored=c.mirrored)
        self.buffer = tf2_ros.Buffer(cache_time=rospy.Duration(10.0))
        self._answers: queue.Queue[str] = queue.Queue()
        self._odom: tuple[float, Odometry] | None = None
        self._bag = None
        self._bag_queue: deque = deque()
        # first: a library built with other settings is refused before anything else opens
        self.recognizer = open_recognizer(c.library, c.recognizer)
        if c.record is not None:
            import rosbag

            c.record.parent.mkdir(parents=True, exist_ok=True)
            self._bag = rosbag.Bag(str(c.record), "w")
        self._events_log = open(c.events_log, "a") if c.events_log else None  # noqa: SIM115
        warm_up()  # load the DTW kernels now, not in the tick that first recognises
        self.cmd_pub = rospy.Publisher(c.cmd_topic, Twist, queue_size=5)
        self.events_pub = rospy.Publisher("~events", String, queue_size=100)
        self._events_topic = rospy.resolve_name("~events")
        self.question_pub = rospy.Publisher("~question", String, queue_size=1, latch=True)
        self.driver = CommandedBase(self._send, rospy.get_time, c.limits,
                                    self._odometry if c.odom_topic else None)  # fmt: skip
        ask = ask_console if c.ask == "console" else self._ask_topic
        self.loop = InteractionLoop(self.recognizer, self.driver, self._asking(ask), c.behaviours,
                             c.loop, on_event=self._publish_event)  # fmt: skip
        self._subs = [
            # raw bytes, parsed by parse_tf_message: 450 messages/s per tracked user
            rospy.Subscriber("/tf", rospy.AnyMsg, self._on_tf, queue_size=200),
            rospy.Subscriber("/tf_static", TFMessage, self._on_tf_static, queue_size=50),
            rospy.Subscriber("~answer", String, self._on_answer, queue_size=10),
        ]
        if c.odom_topic:
            self._subs.append(rospy.Subscriber(c.odom_topic, OdometryMsg, self._on_odom,
                                               queue_size=5))  # fmt: skip
        self._idle_timer = rospy.Timer(rospy.Duration(1.0 / c.idle_rate), self._on_idle)
        self._watch_timer = rospy.Timer(rospy.Duration(0.2), self._on_watch)
        rospy.on_shutdown(self._on_shutdown)

    # -- callbacks (rospy's threads) -------------------------------------------------------
    def _on_tf(self, msg) -> None:
        buf = msg._buff
        try:
            transforms = parse_tf_message(buf)
        except TfError:
            self.malformed += 1
            return
        frames = []
        camera, assembler = self.config.camera_frame, self.assembler
        for stamp, parent, child, xyz, rot in transforms:
            parent = parent.lstrip("/")
            if assembler.joint_of(child) is None:
                self._set_transform(stamp, parent, child, xyz, rot)  # the camera's chain
                continue
            if parent == camera:
                f = assembler.add(stamp, parent, child, xyz)
            else:
                f = self._via_buffer(stamp, parent, child, xyz)  # a joint under another frame
            if f is not None:
                frames.append(f)
        if frames:
            self.tick(frames)
        if self._bag is not None:
            self._queue_bag("/tf", ("tf2_msgs/TFMessage", bytes(buf), self._TFMessage._md5sum,
                                    None, self._TFMessage), raw=True)  # fmt: skip

    def _set_transform(self, stamp, parent, child, xyz, rot) -> None:
        t = self._TransformStamped()
        t.header.stamp = self.rospy.Time.from_sec(stamp)
        t.header.frame_id, t.child_frame_id = parent, child
        tr, q = t.transform.translation, t.transform.rotation
        tr.x, tr.y, tr.z = xyz
        q.x, q.y, q.z, q.w = rot
        try:
            self.buffer.set_transform(t, "gesturebot")
        except Exception:  # tf2 refuses bad transforms (NaN, unnormalised)
            self.malformed += 1

    def _via_buffer(self, stamp: float, parent: str, child: str, xyz):
        try:
            cam = self.buffer.lookup_transform(self.config.camera_frame, parent,
                                               self.rospy.Time(0))  # fmt: skip
        except Exception:  # no chain yet: the joint cannot be placed
            self.assembler.ignored += 1
            return None
        r, t = cam.transform.rotation, cam.transform.translation
        p = _rotate((r.x, r.y, r.z, r.w), np.array(xyz, dtype=float))
        return self.assembler.add(stamp, self.config.camera_frame, child,
                                  p + np.array([t.x, t.y, t.z]))  # fmt: skip

    def _on_tf_static(self, msg) -> None:
        for tf in msg.transforms:
            try:
                self.buffer.set_transform_static(tf, "gesturebot")
            except Exception:
                self.malformed += 1
        self._queue_bag("/tf_static", msg)

    def _on_answer(self, msg) -> None:
        self._answers.put(msg.data)

    def _on_odom(self, msg) -> None:
        odom = odometry_of(msg)
        if odom is not None:  # a broken message is ignored: odometry goes stale
            self._odom = (self.rospy.get_time(), odom)

    def _odometry(self) -> Odometry | None:
        got = self._odom
        if got is None or self.rospy.get_time() - got[0] > 1.0:
            return None  # none yet, or stale
        return got[1]

    def _on_idle(self, _event) -> None:
        """Idle timer: tick when no skeleton has for a period (the watchdog and the
        base's ramp need time to pass). Never raises (rospy ends a timer that does)."""
        try:
            if self._shut:
                return
            due = self.rospy.get_time() - self._last_tick >= 0.9 / self.config.idle_rate
            if due and self._tick_lock.acquire(blocking=False):
                try:
                    self._tick_locked([])
                finally:
                    self._tick_lock.release()
        except Exception as exc:
            self._zero()
            self.rospy.logerr(f"gesturebot: idle tick failed: {type(exc).__name__}: {exc}")

    def _on_watch(self, _event) -> None:
        """Watch timer: the stall watch (:meth:`LoopTicker._watch`). Never raises."""
        self._watch()

    # -- what LoopTicker needs -------------------------------------------------------------
    def _now(self) -> float:
        return self.rospy.get_time()

    def _shutting(self) -> bool:
        return self._shut

    def _warn(self, text: str) -> None:
        self.rospy.logwarn(text)

    def _after_tick(self) -> None:
        self._flush_bag()

    def _on_shutdown(self) -> None:
        if self._shut:
            return
        self._shut = True  # from now on: no ticks, no velocity but zero
        self._zero(3)
        locked = self._tick_lock.acquire(timeout=2.0)  # not while a tick waits for an answer
        try:
            if locked:
                with contextlib.suppress(Exception):
                    self.loop.shutdown(self.rospy.get_time())
            self._zero(3)
            time.sleep(0.1)  # let the zeros go out before rospy closes its connections
        finally:
            if locked:  # a tick still running keeps what it uses; the process ends anyway
                self._flush_bag()
                with self._lock:
                    if self._bag is not None:
                        with contextlib.suppress(Exception):
                            self._bag.close()
                        self._bag = None
                self.recognizer.close()
                if self._events_log is not None:
                    with contextlib.suppress(Exception):
                        self._events_log.close()
                    self._events_log = None
                self._tick_lock.release()

    # -- outputs ---------------------------------------------------------------------------
    def _zero(self, times: int = 1) -> None:
        """Zero velocity, straight to the base (also recorded)."""
        for _ in range(times):
            msg = self._Twist()
            self.cmd_pub.publish(msg)
            self._queue_bag(self.config.cmd_topic, msg)

    def _send(self, v: float, omega: float) -> None:
        if (v != 0.0 or omega != 0.0) and (self._shut or self._stalled):
            v = omega = 0.0  # shutting down, or the loop stalled: only zeros go out
        msg = self._Twist()
        msg.linear.x, msg.angular.z = float(v), float(omega)
        self.cmd_pub.publish(msg)
        self._queue_bag(self.config.cmd_topic, msg)

    def _publish_event(self, e: Event) -> None:
        text = e.to_json()
        self.events_pub.publish(self._String(data=text))
        self._log_event_line(text)
        self._queue_bag(self._events_topic, self._String(data=text))
        fields = (("label", e.label), ("cost", e.cost), ("reason", e.reason))
        detail = " ".join(f"{k}={v}" for k, v in fields if v is not None)
        self.rospy.loginfo(f"gesturebot: {e.kind} {detail}".rstrip())

    def _ask_topic(self, options: list[str]) -> str | None:
        """The question on ``~question``; the answer from ``~answer`` (a name, a number,
        or 0/empty to discard); None after ``answer_timeout`` s or on shutdown."""
        while not self._answers.empty():  # answers given before the question don't count
            self._answers.get_nowait()
        self.question_pub.publish(self._String(data=json.dumps({"options": options})))
        deadline = self.rospy.get_time() + self.config.answer_timeout
        while not (self._shut or self.rospy.core.is_shutdown_requested()):
            left = deadline - self.rospy.get_time()
            if left <= 0:
                return None
            try:
                text = self._answers.get(timeout=min(left, 0.2))
            except queue.Empty:
                continue
            done, answer = answer_of(text, options)
            if done:
                return answer
            self.rospy.logwarn(f"gesturebot: {text.strip()!r} is not one of {options}; ask again")
        return None

    def _queue_bag(self, topic: str, msg, raw: bool = False) -> None:
        if self._bag is not None:
            with self._lock:
                self._bag_queue.append((topic, msg, self.rospy.Time.now(), raw))

    def _flush_bag(self) -> None:
        with self._lock:
            if self._bag is None:
                self._bag_queue.clear()
                return
            try:
                while self._bag_queue:
                    topic, msg, t, raw = self._bag_queue.popleft()
                    self._bag.write(topic, msg, t, raw=raw)
            except Exception as exc:  # a full disk: stop recording, go on
                self.rospy.logerr(f"gesturebot: recording stopped: {type(exc).__name__}: {exc}")
                with contextlib.suppress(Exception):
                    self._bag.close()
                self._bag = None
                self._bag_queue.clear()

    # -- the loop: tick() and the rest are LoopTicker's (nodecore) ---------------------------
    def spin(self) -> None:
        """Run until ROS shuts down (ticks happen in rospy's threads)."""
        try:
            self.rospy.spin()
        finally:
            self._on_shutdown()


def publish_take(frames, rate: float = 30.0, camera_frame: str = "openni_depth_frame",
                 stop: threading.Event | None = None, per_joint: bool = True,
                 counter: list[int] | None = None) -> int:  # fmt: skip
    """Publish ``frames`` on ``/tf`` as openni_tracker does, in real time at ``rate`` Hz:
    mirrored names, one ``TFMessage`` per joint (``per_joint``), each stamped with
    ``rospy.Time.now()``. Returns how many frames went out (fewer if ``stop`` is set);
    ``counter[0]`` is incremented after each. ``rospy.init_node`` must have been called."""
    import rospy
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage

    from ..sensing.openni import mirror_name
    from ..sensing.skeleton import JOINTS

    pub = rospy.Publisher("/tf", TFMessage, queue_size=100)
    names = [mirror_name(j) for j in JOINTS]
    r = rospy.Rate(rate)
    sent = 0
    for f in frames:
        if (stop is not None and stop.is_set()) or rospy.is_shutdown():
            break
        batch = []
        for name, p in zip(names, f.positions, strict=True):
            t = TransformStamped()
            t.header.stamp = rospy.Time.now()
            t.header.frame_id = camera_frame
            t.child_frame_id = f"{name}_{f.user_id}"
            t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = (
                float(p[0]), float(p[1]), float(p[2]))  # fmt: skip
            t.transform.rotation.w = 1.0
            if per_joint:
                pub.publish(TFMessage(transforms=[t]))
            else:
                batch.append(t)
        if batch:
            pub.publish(TFMessage(transforms=batch))
        sent += 1
        if counter is not None:
            counter[0] += 1
        r.sleep()
    return sent


def main_live(args) -> int:
    """``gesturebot live --ros``: start the node and spin until shutdown."""
    why = missing_ros()
    if why is not None:
        print(f"gesturebot live --ros: {why}", file=sys.stderr)
        return 2
    import rospy

    rospy.init_node(args.node_name, argv=args.ros_args, anonymous=False)

    def param(name: str, given, default):
        return given if given is not None else rospy.get_param("~" + name, default)

    from ..recognition import LibraryError
    from ..recognition.configs import check_library
    from .settings import recognizer_settings

    library = Path(param("library", args.library, "gestures.gbl")).expanduser()
    try:  # the recogniser's settings (flags, else ~params), checked against the library's
        settings = recognizer_settings(args, lambda name: rospy.get_param("~" + name, None))
        check_library(library, settings)
    except (ValueError, LibraryError) as exc:
        print(f"gesturebot live: {exc}", file=sys.stderr, flush=True)
        return 2
    loop = LoopConfig(watchdog=float(param("watchdog", args.watchdog, 0.5)),
                      watch_user=not bool(param("no_watch_user", args.no_watch_user or None,
                                                False)),
                      watch_turning=bool(param("watch_turning", args.watch_turning or None,
                                               False)),
                      recentre=not bool(param("no_recentre", args.no_recentre or None,
                                              False)))  # fmt: skip
    config = NodeConfig(
        library=library,
        camera_frame=param("camera_frame", args.camera_frame, "openni_depth_frame"),
        mirrored=not bool(param("not_mirrored", args.not_mirrored or None, False)),
        cmd_topic=param("cmd_topic", args.cmd_topic, "/cmd_vel_mux/input/navi"),
        odom_topic=param("odom_topic", args.odom_topic, "/odom"),
        ask=param("ask", args.ask, "console" if sys.stdin.isatty() else "topic"),
        answer_timeout=float(param("answer_timeout", args.answer_timeout, 60.0)),
        record=Path(r) if (r := param("record", args.record, "")) else None,
        events_log=Path(e) if (e := param("events", args.events, "")) else None,
        behaviours=b.split(",") if (b := param("behaviours", args.behaviours, "")) else None,
        limits=DriveLimits(
            max_speed=float(param("max_speed", args.max_speed, 0.7)),
            max_turn_rate=float(param("max_turn_rate", args.max_turn_rate, math.pi)),
        ),
        loop=loop,
        recognizer=settings,
    )
    try:
        node = RosNode(config)
    except (ValueError, LibraryError) as exc:  # e.g. another process made the library since
        print(f"gesturebot live: {exc}", file=sys.stderr, flush=True)
        return 2
    g, s = node.recognizer.gestures, node.recognizer.settings()
    rule = ",".join(f"{k}={v}" for k, v in s["rule_params"].items())
    rospy.loginfo(f"gesturebot: {len(g)} gestures in {config.library} "
                  f"({', '.join(g) or 'none yet: teach one with the T-pose'}); recogniser: "
                  f"band {'none' if s['band'] is None else s['band']}, {s['features']} "
                  f"features, rule {s['rule']}{':' + rule if rule else ''}; Twist on "
                  f"{config.cmd_topic}; behaviours asked on the {config.ask}")  # fmt: skip
    print("gesturebot: ready", flush=True)
    node.spin()
    return 0
