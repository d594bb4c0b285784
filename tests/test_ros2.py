"""The ROS 2 node against DDS peers on loopback (Cyclone DDS, ROS 2's wire types).

No ROS 2 installation is used or needed: the node (``gesturebot live --ros2``, its own
process, exactly as on a robot) and this test are Cyclone DDS participants with ROS 2's
topic and type names. The test plays the other side: the tracker (a recorded take as
openni_tracker's ``/tf``, or as the Azure Kinect driver's MarkerArray, at 30 Hz), the
base (it reads ``/cmd_vel`` and publishes the odometry the commands imply, at 50 Hz) and
``ros2 node list`` (it reads ``ros_discovery_info``). The wire types are checked byte for
byte against ``rosbags``, which carries ROS 2's own message definitions.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("cyclonedds", reason="the ROS 2 node's tests need cyclonedds (test extra)")

from gesturebot.hardware import ros2_msgs as M  # noqa: N812
from gesturebot.hardware.ros2 import (
    LOOPBACK_CONFIG,
    dds_qos,
    participant,
    play_take,
    topic_name,
)
from gesturebot.sensing.recording import SkeletonWriter, read_recording
from tests.stalled_node import STALLED_NODE, check_stall, stall_times

GESTURE = "turn_back_and_forth"
#: a domain of its own, so that nothing else on the machine talks to these tests
DOMAIN = 100 + os.getpid() % 100


@pytest.fixture(scope="module")
def dds():
    """This process as a DDS participant on the test's domain, on loopback."""
    os.environ["CYCLONEDDS_URI"] = LOOPBACK_CONFIG  # loopback only, unicast discovery
    os.environ["ROS_DOMAIN_ID"] = str(DOMAIN)
    return participant(), dict(os.environ)


# -- the wire types -------------------------------------------------------------------------
def _ros_name(struct) -> str:
    pkg, kind, _, name = type(struct).__idl_typename__.split("::")
    return f"{pkg}/{kind}/{name.rstrip('_')}"


def _to_rosbags(value, store):
    """The same message as a rosbags object (ROS 2's definitions)."""
    if dataclasses.is_dataclass(value):
        cls = store.types[_ros_name(value)]
        defs = dict(store.fielddefs[_ros_name(value)][1])
        kwargs = {}
        for f in dataclasses.fields(value):
            v = getattr(value, f.name)
            kind, detail = defs[f.name]
            if isinstance(v, list) and (not v or not dataclasses.is_dataclass(v[0])):
                base = detail[0][1][0] if kind.name in ("ARRAY", "SEQUENCE") else None
                if base in ("string",):
                    kwargs[f.name] = list(v)
                else:
                    dtype = {"float64": np.float64, "float32": np.float32, "uint8": np.uint8,
                             "char": np.uint8, "int32": np.int32}[base]  # fmt: skip
                    kwargs[f.name] = np.array(v, dtype=dtype)
            elif isinstance(v, list):
                kwargs[f.name] = [_to_rosbags(x, store) for x in v]
            else:
                kwargs[f.name] = _to_rosbags(v, store)
        return cls(**kwargs)
    return value


def _stamp(t=12.345678901):
    return M.Header(stamp=M.Time.from_sec(t), frame_id="openni_depth_frame")


def _samples():
    tf = M.TransformStamped(header=_stamp(), child_frame_id="left_hand_1",
                            transform=M.Transform(M.Vector3(1.5, -0.25, 0.75),
                                                  M.Quaternion(0.0, 0.0, 0.6, 0.8)))  # fmt: skip
    pose = M.Pose(M.Point(1, 2, 0), M.Quaternion(0, 0, 0.1, 0.99))
    odom = M.Odometry(header=_stamp(3.5), child_frame_id="base_footprint",
                      pose=M.PoseWithCovariance(pose, [0.01 * k for k in range(36)]),
                      twist=M.TwistWithCovariance(M.Twist(M.Vector3(0.2), M.Vector3(z=-0.4)),
                                                  [0.5] * 36))  # fmt: skip
    marker = M.Marker(header=_stamp(), ns="body", id=1 * 100 + 8, type=2, action=0,
                      pose=M.Pose(M.Point(-0.1, 0.2, 2.5)), scale=M.Vector3(0.05, 0.05, 0.05),
                      color=M.ColorRGBA(1.0, 0.5, 0.25, 1.0), lifetime=M.Duration(0, 250_000_000),
                      points=[M.Point(1, 2, 3)], colors=[M.ColorRGBA(0.5, 0.5, 0.5, 1.0)],
                      texture=M.CompressedImage(_stamp(), "png", [1, 2, 3]),
                      uv_coordinates=[M.UVCoordinate(0.25, 0.75)], text="x",
                      mesh_file=M.MeshFile("m.stl", [9, 8]))  # fmt: skip
    return [
        M.Twist(M.Vector3(0.3, 0.0, 0.0), M.Vector3(0.0, 0.0, -1.25)),
        M.TwistStamped(_stamp(), M.Twist(M.Vector3(0.1), M.Vector3(z=0.5))),
        M.String('{"kind": "recognised", "label": "wave"}'),
        M.TFMessage([tf, dataclasses.replace(tf, child_frame_id="torso_1")]),
        odom,
        M.MarkerArray([marker, dataclasses.replace(marker, id=115)]),
    ]


@pytest.mark.parametrize("sample", _samples(), ids=lambda s: type(s).__name__)
def test_each_wire_type_is_byte_for_byte_what_rosbags_writes(sample):
    from rosbags.typesys import Stores, get_typestore

    for distro in (Stores.ROS2_HUMBLE, Stores.ROS2_JAZZY):
        store = get_typestore(distro)
        theirs = bytes(store.serialize_cdr(_to_rosbags(sample, store), _ros_name(sample)))
        assert sample.serialize() == theirs, distro
        back = store.deserialize_cdr(sample.serialize(), _ros_name(sample))
        assert type(sample).deserialize(theirs) == sample
        assert back is not None


@pytest.mark.parametrize("distro", ["humble", "jazzy"])
def test_the_discovery_types_match_each_distribution(distro):
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE if distro == "humble" else Stores.ROS2_JAZZY)
    Gid, Node, Part = M.discovery_types(distro)
    n = M.GID_BYTES[distro]
    info = Part(gid=Gid(list(range(n))), node_entities_info_seq=[Node(
        node_namespace="/", node_name="gesturebot", reader_gid_seq=[Gid([7] * n)],
        writer_gid_seq=[Gid([1] * n), Gid([2] * n)])])  # fmt: skip
    theirs = bytes(store.serialize_cdr(_to_rosbags(info, store), _ros_name(info)))
    assert info.serialize() == theirs


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.text(max_size=12), st.text(max_size=20),
                          st.lists(st.floats(allow_nan=False, width=64), min_size=7, max_size=7),
                          st.integers(0, 2**31 - 1), st.integers(0, 10**9 - 1)),
                max_size=6))  # fmt: skip
def test_tf_is_read_from_its_bytes_as_the_binding_reads_it(items):
    from gesturebot.sensing.openni import TfError, parse_tf_cdr

    msg = M.TFMessage([M.TransformStamped(M.Header(M.Time(sec, ns), parent), child,
                                          M.Transform(M.Vector3(*v[:3]), M.Quaternion(*v[3:])))
                       for parent, child, v, sec, ns in items])  # fmt: skip
    data = msg.serialize()
    got = parse_tf_cdr(data)
    back = M.TFMessage.deserialize(data).transforms
    assert [(g[1], g[2]) for g in got] == [(t.header.frame_id, t.child_frame_id) for t in back]
    assert [g[3] + g[4] for g in got] == [
        (t.transform.translation.x, t.transform.translation.y, t.transform.translation.z,
         t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z,
         t.transform.rotation.w) for t in back]  # fmt: skip
    assert [g[0] for g in got] == [t.header.stamp.to_sec() for t in back]
    if items:
        with pytest.raises(TfError):
            parse_tf_cdr(data[: len(data) // 2])  # truncated


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3299), st.integers(0, 3),
                          st.lists(st.floats(allow_nan=False, width=64), min_size=3, max_size=3),
                          st.text(max_size=8), st.integers(0, 3)),
                max_size=5))  # fmt: skip
def test_markers_are_read_from_their_bytes_whatever_else_they_carry(items):
    from gesturebot.sensing.markers import MarkerError, parse_marker_array_cdr

    h = M.Header(M.Time(3, 500), "depth_camera_link")
    markers = [M.Marker(header=h, ns=text, id=mid, type=2, action=action,
                        pose=M.Pose(M.Point(*xyz)), points=[M.Point(1, 2, 3)] * extra,
                        colors=[M.ColorRGBA(1, 1, 1, 1)] * extra, text=text * extra,
                        texture=M.CompressedImage(h, text, list(range(extra))),
                        uv_coordinates=[M.UVCoordinate(0.5, 0.5)] * extra,
                        mesh_file=M.MeshFile(text, [7] * extra))
               for mid, action, xyz, text, extra in items]  # fmt: skip
    data = M.MarkerArray(markers).serialize()
    assert parse_marker_array_cdr(data) == [(m.id, m.action, 3.0000005,
                                             (m.pose.position.x, m.pose.position.y,
                                              m.pose.position.z)) for m in markers]  # fmt: skip
    if items:
        with pytest.raises(MarkerError):
            parse_marker_array_cdr(data[:-30])


def test_a_body_of_markers_is_the_skeleton_it_was_made_from(command_take):
    from gesturebot.sensing.markers import MarkerAssembler

    frame = command_take[40]
    for axes in ("optical", "rep103"):
        markers = MarkerAssembler.to_markers(frame, axes=axes, all_joints=True)
        assert len(markers) == 32
        got = MarkerAssembler(axes=axes).frames((m, 0, frame.stamp, xyz) for m, xyz in markers)
        assert len(got) == 1 and got[0].user_id == frame.user_id
        np.testing.assert_allclose(got[0].positions, frame.positions, atol=1e-12)
    a = MarkerAssembler()
    short = MarkerAssembler.to_markers(frame)[1:]  # a joint missing: no skeleton
    assert a.frames((m, 0, 1.0, xyz) for m, xyz in short) == [] and a.dropped == 1
    with pytest.raises(ValueError, match="axes"):
        MarkerAssembler(axes="sideways")


def test_topic_names_and_domains_follow_ros2(monkeypatch):
    from gesturebot.hardware.ros2 import domain_id

    assert topic_name("/cmd_vel") == "rt/cmd_vel" and topic_name("tf") == "rt/tf"
    with pytest.raises(ValueError, match="not a topic"):
        topic_name("bad name")
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    assert domain_id() == 42 and domain_id(7) == 7
    monkeypatch.setenv("ROS_DOMAIN_ID", "x")
    with pytest.raises(ValueError, match="ROS_DOMAIN_ID"):
        domain_id()
    with pytest.raises(ValueError, match="0–232"):
        domain_id(300)


# -- the node against peers -----------------------------------------------------------------
def _take(tmp_path_factory, name, steps, seed):
    from gesturebot.sim.takes import protocol_take

    path = tmp_path_factory.mktemp("takes") / f"{name}.jsonl"
    with SkeletonWriter(path, source=name) as w:
        w.frames(protocol_take(steps, seed=seed).frames)
    return read_recording(path).frames


@pytest.fixture(scope="module")
def teach_take(tmp_path_factory):
    from gesturebot.sim.takes import TEACH_AND_COMMAND

    return _take(tmp_path_factory, "teach", TEACH_AND_COMMAND(GESTURE, tail=9.0), seed=0)


@pytest.fixture(scope="module")
def command_take(tmp_path_factory):
    from gesturebot.sim.takes import COMMAND

    return _take(tmp_path_factory, "command", COMMAND(GESTURE, tail=9.0), seed=1)


@pytest.fixture(scope="module")
def library(teach_take, tmp_path_factory):
    """A library taught offline, through the same loop, from the take's teaching half."""
    from gesturebot.interaction import CommandedBase, InteractionLoop
    from gesturebot.recognition import Recognizer

    path = tmp_path_factory.mktemp("lib") / "robot.gbl"
    with Recognizer.open(path) as rec:
        clock = [0.0]
        loop = InteractionLoop(rec, CommandedBase(lambda v, w: None, lambda: clock[0]),
                               ask=lambda options: GESTURE)  # fmt: skip
        for f in teach_take:
            clock[0] = f.stamp
            if any(e.kind == "labelled" for e in loop.step(f.stamp, [f])):
                break
        assert rec.gestures == (GESTURE,)
    return path


class Base:
    """The robot's base on DDS: reads ``/cmd_vel`` (Twist or TwistStamped), publishes
    ``/odom`` at 50 Hz from the commands, remembers each command with its arrival time."""

    def __init__(self, dp, stamped: bool = False) -> None:
        from cyclonedds.pub import DataWriter
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic

        kind = M.TwistStamped if stamped else M.Twist
        self.reader = DataReader(dp, Topic(dp, "rt/test/cmd_vel", kind),
                                 qos=dds_qos(reliable=True, depth=100))  # fmt: skip
        self.writer = DataWriter(dp, Topic(dp, "rt/test/odom", M.Odometry),
                                 qos=dds_qos(reliable=False, depth=5))  # fmt: skip
        self.twists: list[tuple[float, float, float]] = []
        self.headings: list[float] = []
        self.pose = [0.0, 0.0, 0.0]
        self.v = self.w = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        last = time.monotonic()
        while not self._stop.is_set():
            time.sleep(0.02)
            now = time.monotonic()
            for s in self.reader.take(N=100):
                t = s.twist if isinstance(s, M.TwistStamped) else s
                self.twists.append((now, t.linear.x, t.angular.z))
                self.v, self.w = t.linear.x, t.angular.z
            dt, last = now - last, now
            x, y, th = self.pose
            th += self.w * dt
            x += self.v * dt * math.cos(th)
            y += self.v * dt * math.sin(th)
            self.pose = [x, y, th]
            self.headings.append(th)
            self.writer.write(M.Odometry(
                header=M.Header(stamp=M.Time.from_sec(time.time()), frame_id="odom"),
                pose=M.PoseWithCovariance(M.Pose(M.Point(x, y, 0.0),
                                                 M.Quaternion(0, 0, math.sin(th / 2),
                                                              math.cos(th / 2)))),
                twist=M.TwistWithCovariance(M.Twist(M.Vector3(self.v),
                                                    M.Vector3(z=self.w)))))  # fmt: skip

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)


class Tracker:
    """The tracker on DDS: plays frames at 30 Hz as ``/tf`` (openni_tracker: mirrored
    names under ``openni_depth_frame``) or as the Azure driver's MarkerArray."""

    def __init__(self, dp, markers: bool = False) -> None:
        from cyclonedds.pub import DataWriter
        from cyclonedds.topic import Topic

        self.markers = markers
        name, kind = (("rt/body_tracking_data", M.MarkerArray) if markers
                      else ("rt/tf", M.TFMessage))  # fmt: skip
        self.writer = DataWriter(dp, Topic(dp, name, kind), qos=dds_qos(reliable=True, depth=100))
        self.done: dict = {}

    def play(self, frames, stop: threading.Event | None = None) -> threading.Thread:
        def run() -> None:
            play_take(self.writer, frames, stop=stop, markers=self.markers)
            self.done["end"] = time.monotonic()

        t = threading.Thread(target=run, daemon=True)
        t.start()
        return t


class Events:
    """The node's ``~/events``."""

    def __init__(self, dp) -> None:
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic

        self.reader = DataReader(dp, Topic(dp, "rt/gesturebot/events", M.String),
                                 qos=dds_qos(reliable=True, depth=100))  # fmt: skip
        self.events: list[dict] = []

    def poll(self) -> list[dict]:
        for s in self.reader.take(N=100):
            self.events.append(json.loads(s.data))
        return self.events

    def kinds(self) -> list[str]:
        return [e["kind"] for e in self.poll()]

    def wait_for(self, kind: str, timeout: float) -> dict | None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for e in self.poll():
                if e["kind"] == kind:
                    return e
            time.sleep(0.05)
        return None


def _start_node(env, library, *extra, program=("-m", "gesturebot")):
    proc = subprocess.Popen(
        [sys.executable, *program, "live", "--ros2", "--library", str(library),
         "--ask", "topic", "--cmd-topic", "/test/cmd_vel", "--odom-topic", "/test/odom",
         *extra],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    lines: list[str] = []
    ready = threading.Event()

    def read() -> None:
        for line in proc.stdout:
            lines.append(line)
            if "gesturebot: ready" in line:
                ready.set()

    threading.Thread(target=read, daemon=True).start()
    if not ready.wait(120):
        proc.kill()
        pytest.fail("the node never became ready:\n" + "".join(lines))
    proc.lines = lines
    return proc


def _stop_node(proc) -> int:
    proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(20)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise


@contextmanager
def _robot(dds, library, *extra, markers=False, stamped=False, program=("-m", "gesturebot")):
    dp, env = dds
    base, tracker, events = Base(dp, stamped), Tracker(dp, markers), Events(dp)
    node = _start_node(env, library, *extra, program=program)
    try:
        time.sleep(1.0)  # discovery between the participants
        yield node, base, tracker, events
    finally:
        base.close()
        if node.poll() is None:
            node.kill()


def _turns(twists) -> list[float]:
    w = np.array([t[2] for t in twists])
    sign = np.sign(w[np.abs(w) > 0.3])
    return [s for i, s in enumerate(sign) if i == 0 or s != sign[i - 1]]


def test_a_gesture_on_tf_runs_its_behaviour_and_the_node_is_discoverable(
        dds, library, command_take, tmp_path):  # fmt: skip
    """openni_tracker's /tf in, Twist out: the recorded person's command makes the base
    receive the behaviour's velocities; ``ros2 node list`` would show the node; what the
    node saw and did is in its ROS 2 bag, which replays to the same end without DDS."""
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    from gesturebot.hardware.replay import replay_bag

    dp, _ = dds
    _, _, Part = M.discovery_types("humble")
    discovery = DataReader(dp, Topic(dp, "ros_discovery_info", Part),
                           qos=dds_qos(reliable=True, depth=10, transient_local=True))  # fmt: skip
    bag = tmp_path / "seen"
    with _robot(dds, library, "--record", str(bag)) as (node, base, tracker, events):
        tracker.play(command_take).join(command_take[-1].stamp + 5)
        finished = events.wait_for("behaviour_finished", 20)
        assert finished is not None, f"{events.kinds()}\n{''.join(node.lines)}"
        recognised = next(e for e in events.events if e["kind"] == "recognised")
        assert recognised["label"] == GESTURE and recognised["cost"] < 1.0
        time.sleep(0.5)
        seen = discovery.take(N=10)
        assert _stop_node(node) == 0, "".join(node.lines)
    twists = list(base.twists)
    assert _turns(twists) == [1.0, -1.0, 1.0], "left, right, left"
    v = np.array([t[1] for t in twists])
    w = np.array([t[2] for t in twists])
    assert np.all(v == 0.0) and np.max(np.abs(w)) <= math.pi + 1e-9
    assert math.degrees(max(base.headings)) == pytest.approx(45, abs=8)
    assert w[-1] == 0.0, "the last command is a stop"
    names = [n.node_name for s in seen for n in s.node_entities_info_seq]
    assert "gesturebot" in names
    info = next(n for s in seen for n in s.node_entities_info_seq if n.node_name == "gesturebot")
    assert len(info.reader_gid_seq) >= 3 and len(info.writer_gid_seq) >= 3
    # the node's bag: the /tf it read, the odometry, the commands it sent, its events; it
    # replays through the same loop, from the library the node started with, to the same end
    result = replay_bag(bag, library=library)
    kinds = [e.kind for e in result["events"]]
    assert kinds.count("recognised") == 1 and "behaviour_finished" in kinds, kinds


def test_markers_in_twist_stamped_out_and_the_watchdog_stops_the_base(
        dds, library, command_take, tmp_path):  # fmt: skip
    """The Azure Kinect driver's MarkerArray in, TwistStamped out; the tracker stops in
    the middle of the behaviour: the base gets a stop within 0.5 s and stays stopped; the
    node's bag of markers replays to the same recognition."""
    from gesturebot.hardware.replay import replay_bag

    stop = threading.Event()
    bag = tmp_path / "markers"
    flags = ("--skeletons", "markers", "--stamped", "--watchdog", "0.3", "--watch-turning",
             "--record", str(bag))  # fmt: skip
    with _robot(dds, library, *flags, markers=True, stamped=True) as (node, base, tracker,
                                                                      events):  # fmt: skip
        player = tracker.play(command_take, stop=stop)
        deadline = time.monotonic() + command_take[-1].stamp + 10
        while time.monotonic() < deadline and not any(abs(t[2]) > 0.3 for t in base.twists):
            time.sleep(0.02)
        assert any(abs(t[2]) > 0.3 for t in base.twists), f"{events.kinds()}\n{''.join(node.lines)}"
        stop.set()  # the tracker loses the user in the middle of the behaviour
        player.join(2)
        lost_at = tracker.done["end"]
        cancelled = events.wait_for("behaviour_cancelled", 5)
        time.sleep(1.0)
        twists = list(base.twists)
        assert _stop_node(node) == 0, "".join(node.lines)
    assert cancelled is not None, events.kinds()
    after = [(t, v, w) for t, v, w in twists if t > lost_at]
    first_zero = next(t for t, v, w in after if v == 0.0 and w == 0.0)
    assert first_zero - lost_at <= 0.5, first_zero - lost_at
    assert all(v == 0.0 and w == 0.0 for t, v, w in after if t >= first_zero)
    result = replay_bag(bag, library=library, topic="/body_tracking_data")
    kinds = [e.kind for e in result["events"]]
    assert (
        "recognised" in kinds
        and next(e for e in result["events"] if e.kind == "recognised").label == GESTURE
    ), kinds


def test_a_stalled_tick_stops_the_base_while_it_is_still_stalled(dds, library, command_take):
    """The stall watch of ``gesturebot live --ros2`` (a thread of its own): a tick that
    stalls 6 s in the middle of a behaviour (``tests/stalled_node.py``), 12 times the
    default ``stall_timeout`` of 0.5 s, gets the base a zero Twist before the tick returns, and
    only zeros after it; the behaviour is cancelled and the node says so."""
    program = (STALLED_NODE, "6")
    with _robot(dds, library, program=program) as (node, base, tracker, events):
        tracker.play(command_take)
        stall = stall_times(node.lines, command_take[-1].stamp + 30)
        cancelled = events.wait_for("behaviour_cancelled", 10)
        time.sleep(1.0)
        twists = list(base.twists)
        assert _stop_node(node) == 0, "".join(node.lines)
    check_stall(twists, stall, cancelled, node.lines)


def test_sigint_stops_the_base_and_the_node_exits_cleanly(dds, library):
    with _robot(dds, library, "--odom-topic", "") as (node, base, _, _):
        time.sleep(0.5)
        sent_at = time.monotonic()
        assert _stop_node(node) == 0, "".join(node.lines)
        time.sleep(0.5)
        final = [t for t in base.twists if t[0] >= sent_at]
    assert final and all(v == 0.0 and w == 0.0 for _, v, w in final)


def test_a_node_refuses_bad_settings_before_it_starts(dds, library, tmp_path):
    _, env = dds
    out = subprocess.run(
        [sys.executable, "-m", "gesturebot", "live", "--ros2", "--library", str(library),
         "--features", "body_velocity", "--ask", "topic"],
        env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    text = out.stdout + out.stderr
    assert out.returncode == 2 and "gesturebot: ready" not in text and "features" in text, text
    out = subprocess.run(
        [sys.executable, "-m", "gesturebot", "live", "--ros2", "--library",
         str(tmp_path / "new.gbl"), "--domain-id", "400", "--ask", "topic"],
        env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode == 2 and "0–232" in out.stdout + out.stderr
