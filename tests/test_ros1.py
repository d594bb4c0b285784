"""The ROS 1 adapter against a real ROS master (roscore on loopback).

These tests need Debian's ROS packages (``./run ros-setup``). Without them they are
skipped with the reason; with ``GESTUREBOT_REQUIRE_ROS=1`` (set by ``.ci/run``) a missing
ROS fails them instead. The node runs as its own process (``gesturebot live --ros``),
exactly as on a robot; this process plays the other side: openni_tracker (a recorded take
published as ``/tf`` at 30 Hz), the base (it receives the ``Twist`` commands and
publishes the odometry they imply) and the person answering the node's question.
"""

from __future__ import annotations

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

from gesturebot.hardware.ros1 import missing_ros
from gesturebot.sensing.recording import SkeletonWriter, read_recording
from tests.stalled_node import STALLED_NODE, check_stall, stall_times

REQUIRED = os.environ.get("GESTUREBOT_REQUIRE_ROS") == "1"
GESTURE = "turn_back_and_forth"


@pytest.fixture(scope="module")
def ros():
    """A private roscore, and this process as a ROS node."""
    why = missing_ros()
    if why is not None:
        if REQUIRED:
            pytest.fail(f"GESTUREBOT_REQUIRE_ROS=1 but ROS cannot be used: {why}", pytrace=False)
        pytest.skip(why)
    from gesturebot.hardware.master import RosCore

    with RosCore() as core:
        os.environ.update({k: core.env[k] for k in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOME")})
        import rospy

        if not rospy.core.is_initialized():
            rospy.init_node("gesturebot_test", anonymous=True, disable_signals=True)
        yield core


def _take(tmp_path_factory, name, steps, seed):
    """A take recorded through the simulated tracker, written and read back as a
    gesturebot-skeleton recording (what the test plays is a recording)."""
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


class Base:
    """The robot's base, as seen from ROS: receives Twists, publishes the odometry they
    imply (50 Hz), remembers every Twist with its arrival time."""

    def __init__(self, cmd_topic: str, odom_topic: str) -> None:
        import rospy
        from geometry_msgs.msg import Twist
        from nav_msgs.msg import Odometry

        self.rospy = rospy
        self.twists: list[tuple[float, float, float]] = []
        self.pose = [0.0, 0.0, 0.0]
        self.v = self.w = 0.0
        self.headings: list[tuple[float, float]] = []
        self._lock = threading.Lock()
        self._sub = rospy.Subscriber(cmd_topic, Twist, self._on_twist, queue_size=100)
        self._pub = rospy.Publisher(odom_topic, Odometry, queue_size=5)
        self._Odometry = Odometry
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _on_twist(self, msg) -> None:
        with self._lock:
            self.twists.append((time.monotonic(), msg.linear.x, msg.angular.z))
            self.v, self.w = msg.linear.x, msg.angular.z

    def _run(self) -> None:
        last = time.monotonic()
        while not self._stop.is_set():
            time.sleep(0.02)
            now = time.monotonic()
            dt, last = now - last, now
            with self._lock:
                x, y, th = self.pose
                th += self.w * dt
                x += self.v * dt * math.cos(th)
                y += self.v * dt * math.sin(th)
                self.pose = [x, y, th]
                self.headings.append((now, th))
                v, w = self.v, self.w
            msg = self._Odometry()
            msg.header.stamp = self.rospy.Time.now()
            msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
            msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = (
                math.sin(th / 2),
                math.cos(th / 2),
            )
            msg.twist.twist.linear.x, msg.twist.twist.angular.z = v, w
            self._pub.publish(msg)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self._sub.unregister()
        self._pub.unregister()


class Listener:
    """The node's events, and an answer to its question."""

    def __init__(self, answer: str | None) -> None:
        import rospy
        from std_msgs.msg import String

        self.events: list[dict] = []
        self.questions: list[list[str]] = []
        self._answer_pub = rospy.Publisher("/gesturebot/answer", String, queue_size=5)
        self._answer = answer
        self._String = String
        self._subs = [
            rospy.Subscriber("/gesturebot/events", String, self._on_event, queue_size=100),
            rospy.Subscriber("/gesturebot/question", String, self._on_question, queue_size=5),
        ]

    def _on_event(self, msg) -> None:
        self.events.append({**json.loads(msg.data), "_received": time.monotonic()})

    def _on_question(self, msg) -> None:
        options = json.loads(msg.data)["options"]
        self.questions.append(options)
        if self._answer is not None:
            time.sleep(0.2)  # a person takes a moment
            self._answer_pub.publish(self._String(data=self._answer))

    def kinds(self) -> list[str]:
        return [e["kind"] for e in self.events]

    def wait_for(self, kind: str, timeout: float) -> dict | None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for e in self.events:
                if e["kind"] == kind:
                    return e
            time.sleep(0.05)
        return None

    def close(self) -> None:
        for s in self._subs:
            s.unregister()
        self._answer_pub.unregister()


def _start_node(ros, library, *extra, program=("-m", "gesturebot")):
    proc = subprocess.Popen(
        [sys.executable, *program, "live", "--ros", "--library", str(library),
         "--ask", "topic", "--cmd-topic", "/test/cmd_vel", "--odom-topic", "/test/odom",
         *extra],
        env=ros.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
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


@contextmanager
def _robot(ros, library, *extra, answer: str | None = None, program=("-m", "gesturebot")):
    """The node (its own process), the base and the person answering; torn down after."""
    node = _start_node(ros, library, *extra, program=program)
    base = Base("/test/cmd_vel", "/test/odom")
    people = Listener(answer=answer)
    try:
        yield node, base, people
    finally:
        people.close()
        base.close()
        if node.poll() is None:
            node.kill()


def _wait_connected(pub, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while pub.get_num_connections() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert pub.get_num_connections() > 0, "the node never subscribed"


def _stop_node(proc) -> int:
    proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(20)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise


def _play(frames, stop=None):
    import rospy
    from tf2_msgs.msg import TFMessage

    from gesturebot.hardware.ros1 import publish_take

    pub = rospy.Publisher("/tf", TFMessage, queue_size=100)
    _wait_connected(pub)
    done: dict = {}

    def run() -> None:
        done["frames"] = publish_take(frames, stop=stop)
        done["end"] = time.monotonic()

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t, done


def test_the_node_is_taught_through_the_t_pose_then_runs_the_behaviour_it_recognises(
    ros, teach_take, tmp_path
):
    from gesturebot.recognition import Recognizer

    library = tmp_path / "robot.gbl"
    bag = tmp_path / "seen.bag"
    with _robot(ros, library, "--record", str(bag), answer=GESTURE) as (node, base, people):
        player, _ = _play(teach_take)
        player.join(teach_take[-1].stamp + 30)
        finished = people.wait_for("behaviour_finished", 15)
        kinds = people.kinds()
        assert finished is not None, (
            f"no behaviour finished; events: {kinds}\n{''.join(node.lines)}"
        )
        for kind in ("teaching_started", "labelled", "command_started", "recognised",
                     "behaviour_started"):  # fmt: skip
            assert kind in kinds, kinds
        assert people.questions and GESTURE in people.questions[0]
        labelled = next(e for e in people.events if e["kind"] == "labelled")
        recognised = next(e for e in people.events if e["kind"] == "recognised")
        assert labelled["label"] == recognised["label"] == GESTURE
        assert recognised["cost"] < 1.0
        time.sleep(0.8)  # the stop's trailing zeros
        twists = list(base.twists)
        headings = [h for _, h in base.headings]
        assert _stop_node(node) == 0, "".join(node.lines)
    # the behaviour's Twist sequence: a turn in place, +45°, -90°, +45°, within the limits
    assert len(twists) > 60
    v = np.array([t[1] for t in twists])
    w = np.array([t[2] for t in twists])
    assert np.all(v == 0.0), "turning in place: no forward speed"
    assert np.max(np.abs(w)) <= math.pi + 1e-9
    # ramped at 2 rad/s²: 0.067 rad/s per 30 Hz step, 0.2 at most after a late tick
    assert np.max(np.abs(np.diff(w))) <= 2.0 * 0.1 + 1e-9
    # the three turns (the closed loop's small corrections near each goal, at most
    # 0.15 rad/s plus the gain times an overshoot of a degree or two, are left out)
    sign = np.sign(w[np.abs(w) > 0.3])
    changes = [s for i, s in enumerate(sign) if i == 0 or s != sign[i - 1]]
    assert changes == [1.0, -1.0, 1.0], "left, right, left"
    assert math.degrees(max(headings)) == pytest.approx(45, abs=6)
    assert math.degrees(min(headings)) == pytest.approx(-45, abs=6)
    assert math.degrees(headings[-1]) == pytest.approx(0, abs=6)
    assert w[-1] == 0.0 and v[-1] == 0.0, "the last command is a stop"
    # what the node taught and learned is on disk: the demonstration and the command
    with Recognizer.open(library, readonly=True) as rec:
        assert rec.gestures == (GESTURE,)
        assert len(rec.examples(GESTURE)) == 2
    # and the bag it recorded replays through the same loop without ROS, to the same end
    from gesturebot.hardware.replay import replay_bag

    result = replay_bag(bag)
    kinds = [e.kind for e in result["events"]]
    assert kinds.count("labelled") == 1 and kinds.count("recognised") == 1, kinds
    assert "behaviour_finished" in kinds
    assert next(e for e in result["events"] if e.kind == "recognised").label == GESTURE


def _taught(library, teach_take) -> None:
    """``library`` taught offline, with the same loop, from the teaching half of a take."""
    from gesturebot.interaction import CommandedBase, InteractionLoop
    from gesturebot.recognition import Recognizer

    with Recognizer.open(library) as rec:
        clock = [0.0]
        loop = InteractionLoop(rec, CommandedBase(lambda v, w: None, lambda: clock[0]),
                        ask=lambda options: GESTURE)  # fmt: skip
        for f in teach_take:
            clock[0] = f.stamp
            if any(e.kind == "labelled" for e in loop.step(f.stamp, [f])):
                break
        assert rec.gestures == (GESTURE,)


def test_a_stalled_tick_stops_the_base_while_it_is_still_stalled(
    ros, teach_take, command_take, tmp_path
):
    """The stall watch of ``gesturebot live --ros`` (a rospy timer): a tick that stalls 6 s
    in the middle of a behaviour (``tests/stalled_node.py``), 12 times the default
    ``stall_timeout`` of 0.5 s, gets the base a zero Twist before the tick returns, and
    only zeros after it; the behaviour is cancelled and the node says so (the checks are
    tests/stalled_node.py's, shared with the ROS 2 node's test)."""
    library = tmp_path / "robot.gbl"
    _taught(library, teach_take)
    with _robot(ros, library, program=(STALLED_NODE, "6")) as (node, base, people):
        _play(command_take)
        stall = stall_times(node.lines, command_take[-1].stamp + 30)
        cancelled = people.wait_for("behaviour_cancelled", 10)
        time.sleep(1.0)
        with base._lock:
            twists = list(base.twists)
        assert _stop_node(node) == 0, "".join(node.lines)
    check_stall(twists, stall, cancelled, node.lines)


def test_a_lost_user_stops_the_base_within_the_watchdog_time(
    ros, teach_take, command_take, tmp_path
):
    library = tmp_path / "robot.gbl"
    _taught(library, teach_take)
    watchdog = 0.5
    stop = threading.Event()
    with _robot(ros, library, "--watchdog", str(watchdog), "--watch-turning") as (
        node,
        base,
        people,
    ):
        player, done = _play(command_take, stop=stop)
        deadline = time.monotonic() + command_take[-1].stamp + 10
        while time.monotonic() < deadline and not any(abs(t[2]) > 0.3 for t in base.twists):
            time.sleep(0.02)
        assert any(abs(t[2]) > 0.3 for t in base.twists), people.kinds()
        stop.set()  # the tracker loses the user in the middle of the behaviour
        player.join(2)
        lost_at = done["end"]
        cancelled = people.wait_for("behaviour_cancelled", 5)
        time.sleep(1.0)
        twists = list(base.twists)
        assert _stop_node(node) == 0, "".join(node.lines)
    assert cancelled is not None, people.kinds()
    assert "lost" in cancelled["reason"] or "no skeleton" in cancelled["reason"]
    assert "behaviour_finished" not in people.kinds()
    after = [(t, v, w) for t, v, w in twists if t > lost_at]
    first_zero = next(t for t, v, w in after if v == 0.0 and w == 0.0)
    # the watchdog time, plus one loop period and the message's way through ROS
    assert first_zero - lost_at <= watchdog + 0.25, first_zero - lost_at
    assert all(v == 0.0 and w == 0.0 for t, v, w in after if t >= first_zero), (
        "once stopped, the base stays stopped"
    )


def test_the_node_stops_the_base_when_it_is_shut_down(ros, teach_take, command_take, tmp_path):
    from gesturebot.recognition import Recognizer
    from gesturebot.sensing.features import hands_minus_torso

    library = tmp_path / "robot.gbl"
    seg = [f for f in command_take if f.stamp >= 3.0]  # any motion will do as the template
    with Recognizer.open(library) as rec:
        rec.teach(GESTURE, hands_minus_torso(seg[:60]))
    with _robot(ros, library, "--odom-topic", "") as (node, base, _):
        # no behaviour: the node must still send a stop on the way out, and exit cleanly
        time.sleep(1.0)
        sent_at = time.monotonic()
        assert _stop_node(node) == 0, "".join(node.lines)
        time.sleep(0.3)
        final = [t for t in base.twists if t[0] >= sent_at]
    assert final and all(v == 0.0 and w == 0.0 for _, v, w in final)


def _refused(ros, library, *flags) -> str:
    """Start the node on ``library`` with ``flags``; it must refuse (status 2) without ever
    coming up. Its output."""
    out = subprocess.run(
        [sys.executable, "-m", "gesturebot", "live", "--ros", "--library", str(library),
         "--ask", "topic", "--cmd-topic", "/test/cmd_vel", "--odom-topic", "/test/odom",
         *flags],
        env=ros.env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    text = out.stdout + out.stderr
    assert out.returncode == 2 and "gesturebot: ready" not in text, text
    return text


def test_the_node_builds_a_new_library_with_the_features_asked_for_and_refuses_a_mismatch(
    ros, tmp_path
):
    from gesturebot.recognition import Recognizer

    library = tmp_path / "robot.gbl"
    with _robot(ros, library, "--features", "body_velocity") as (node, _, _):
        assert _stop_node(node) == 0, "".join(node.lines)
    with Recognizer.open(library, readonly=True) as rec:
        assert rec.features == "body_velocity"
    # a library keeps its features: asking for others is refused with both names, and the
    # node never comes up (rather than comparing the wrong kind of template)
    text = _refused(ros, library, "--features", "paper")
    assert "features: stored 'body_velocity', asked 'paper'" in text, text
    assert "Traceback" not in text, text


def test_the_node_builds_a_library_from_a_named_configuration_and_refuses_another(ros, tmp_path):
    from gesturebot.recognition import RECOMMENDED, Recognizer, configuration

    library = tmp_path / "new.gbl"
    with _robot(ros, library, "--config", "recommended") as (node, _, _):
        assert _stop_node(node) == 0, "".join(node.lines)
    with Recognizer.open(library, readonly=True) as rec:
        stored = rec.settings()
    assert {k: stored[k] for k in RECOMMENDED if k != "rule_params"} == {
        k: v for k, v in RECOMMENDED.items() if k != "rule_params"}  # fmt: skip
    assert stored["rule_params"].items() >= RECOMMENDED.get("rule_params", {}).items()
    assert stored == configuration("recommended")  # every other setting at its default
    # the same library opens again with the same configuration
    with _robot(ros, library, "--config", "recommended") as (node, _, _):
        assert _stop_node(node) == 0, "".join(node.lines)

    # a library built with the paper's settings is refused: one line naming each
    # difference, its stored and asked value; status 2; the node never comes up
    paper = tmp_path / "paper.gbl"
    Recognizer.open(paper).close()
    before = paper.read_bytes()
    text = _refused(ros, paper, "--config", "recommended")
    assert "Traceback" not in text, text
    refusal = [line for line in text.splitlines() if "other recogniser settings" in line]
    assert len(refusal) == 1 and refusal[0].startswith("gesturebot live: "), text
    assert "count_correction: stored 0.0, asked 0.2" in refusal[0], text
    assert "learn_margin: stored none, asked 0.9" in refusal[0], text
    assert "features: stored 'paper', asked 'paper_jackknife'" in refusal[0], text
    for same in ("band:", "max_examples:", "slope:"):  # the same in both: not a difference
        assert same not in refusal[0], text
    assert paper.read_bytes() == before

    # a single setting given as a ~private parameter is checked the same way
    out = subprocess.run(
        [sys.executable, "-m", "gesturebot", "live", "--ros", "--library", str(paper),
         "--ask", "topic", "--cmd-topic", "/test/cmd_vel", "--odom-topic", "/test/odom",
         "_band:=none"],
        env=ros.env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    text = out.stdout + out.stderr
    assert out.returncode == 2 and "gesturebot: ready" not in text, text
    assert "band: stored 10, asked none" in text and "Traceback" not in text, text
