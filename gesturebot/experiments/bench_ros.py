"""``gesturebot bench-ros``: the ROS node's CPU use at 30 Hz.

Starts a private ROS master on loopback, a node (``gesturebot live --ros``) with a
20-example library (the paper's four gestures × 5 examples), and a publisher that plays a
simulated user commanding a gesture, over and over, as openni_tracker's ``/tf`` at 30 Hz
(15 messages per skeleton, as openni_tracker sends them). It reads the node's CPU time
from ``/proc`` over the measured seconds (after a warm-up) and prints it as a share of
one core, against the goal (< 5 %), and beside it what two peers on the same stream cost:
a node that only keeps a ``tf2_ros.TransformListener`` (the usual way to read
openni_tracker from Python) and a bare rospy ``/tf`` subscriber. Needs ROS
(docs/hardware.md).

``gesturebot bench-ros --ros2`` does the same for the ROS 2 node (``gesturebot live
--ros2``) over Cyclone DDS, no ROS needed: the take as ``/tf`` (15 ``TFMessage`` per
skeleton) or, with ``--markers``, as the Azure Kinect driver's MarkerArray (one per
skeleton), and beside it a bare Cyclone DDS reader of the same stream in Python. Without
``CYCLONEDDS_URI`` it runs on loopback (:data:`~gesturebot.hardware.ros2.LOOPBACK_CONFIG`).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

__all__ = ["cpu_seconds", "main_bench_ros", "main_bench_ros2"]


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _library(path: Path) -> int:
    from ..paper import PAPER_GESTURES
    from ..recognition import Recognizer
    from ..synthetic import perform, random_user

    rng = np.random.default_rng(0)
    style = random_user(rng)
    with Recognizer.open(path) as rec:
        for name in PAPER_GESTURES:
            rec.teach(name, perform(name, rng, style))
            for _ in range(4):
                rec.learn(name, perform(name, rng, style))
        return sum(len(rec.examples(g)) for g in rec.gestures)


#: Peers on the same /tf stream: what any Python node reading openni_tracker pays.
PEERS = {
    "tf2_ros.TransformListener only": (
        "import rospy, tf2_ros; rospy.init_node('peer_listener', anonymous=True); "
        "b = tf2_ros.Buffer(); l = tf2_ros.TransformListener(b); print('ready', flush=True); "
        "rospy.spin()"),
    "rospy /tf subscriber, empty callback": (
        "import rospy; from tf2_msgs.msg import TFMessage; "
        "rospy.init_node('peer_sub', anonymous=True); "
        "rospy.Subscriber('/tf', TFMessage, lambda m: None, queue_size=200); "
        "print('ready', flush=True); rospy.spin()"),
}  # fmt: skip


def _measure(pid: int, seconds: float) -> float:
    c0, t0 = cpu_seconds(pid), time.monotonic()
    time.sleep(seconds)
    return (cpu_seconds(pid) - c0) / (time.monotonic() - t0)


def main_bench_ros(args) -> int:
    from ..hardware.master import RosCore
    from ..hardware.ros1 import missing_ros

    why = missing_ros()
    if why is not None:
        print(f"gesturebot bench-ros: {why}", file=sys.stderr)
        return 2
    from ..sim.takes import COMMAND, protocol_take

    seconds = float(args.seconds)
    frames = protocol_take(COMMAND("turn_back_and_forth", tail=4.0), seed=1).frames
    with tempfile.TemporaryDirectory() as tmp, RosCore() as core:
        lib = Path(tmp) / "bench.gbl"
        examples = _library(lib)
        events = Path(tmp) / "events.jsonl"
        os.environ.update({k: core.env[k] for k in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOME")})
        import rospy

        from ..hardware.ros1 import publish_take

        node = subprocess.Popen(
            [sys.executable, "-m", "gesturebot", "live", "--ros", "--library", str(lib),
             "--ask", "topic", "--odom-topic", "", "--cmd-topic", "/bench/cmd_vel",
             "--events", str(events)],
            env=core.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        try:
            for line in node.stdout:
                if "gesturebot: ready" in line:
                    break
            else:
                raise RuntimeError("the node exited before it was ready")
            threading.Thread(target=lambda: [None for _ in node.stdout], daemon=True).start()
            rospy.init_node("gesturebot_bench", anonymous=True, disable_signals=True)
            stop = threading.Event()
            sent = [0]

            def play() -> None:
                while not stop.is_set():
                    publish_take(frames, stop=stop, counter=sent)

            player = threading.Thread(target=play, daemon=True)
            player.start()
            time.sleep(5.0)  # warm-up: connections made, caches loaded
            c0, t0, n0 = cpu_seconds(node.pid), time.monotonic(), sent[0]
            time.sleep(seconds)
            c1, t1, n1 = cpu_seconds(node.pid), time.monotonic(), sent[0]
            peers = {}
            for name, code in PEERS.items():
                peer = subprocess.Popen([sys.executable, "-c", code], env=core.env,
                                        stdout=subprocess.PIPE, text=True)  # fmt: skip
                try:
                    peer.stdout.readline()
                    time.sleep(3.0)
                    peers[name] = _measure(peer.pid, min(seconds, 10.0))
                finally:
                    peer.send_signal(2)
                    peer.wait(15)
            stop.set()
            player.join(5.0)
        finally:
            node.send_signal(2)
            try:
                node.wait(15)
            except subprocess.TimeoutExpired:
                node.kill()
        kinds: dict[str, int] = {}
        reasons: list[str] = []
        for line in events.read_text().splitlines():
            event = json.loads(line)
            kind = event["kind"]
            kinds[kind] = kinds.get(kind, 0) + 1
            if kind in ("error", "behaviour_cancelled", "refused", "user_lost"):
                reasons.append(f"{kind}: {event.get('reason')}")
    share = (c1 - c0) / (t1 - t0)
    rate = (n1 - n0) / (t1 - t0)
    print(f"gesturebot bench-ros: {examples}-example library, one tracked user, "
          f"{rate:.1f} skeletons/s published (15 /tf messages each), "
          f"{t1 - t0:.1f} s measured")  # fmt: skip
    print(f"  node CPU: {100 * share:.2f} % of one core (goal < 5 %)")
    for name, peer in peers.items():
        print(f"  peer: {name:<38} {100 * peer:.2f} % (the node: {share / peer:.2f}x this)"
              if peer > 0 else f"  peer: {name}: no CPU measured")  # fmt: skip
    print("  node events: " + ", ".join(f"{v} {k}" for k, v in sorted(kinds.items())))
    for reason in reasons:
        print(f"    {reason}")
    return 0


#: The ROS 2 peer: a bare Cyclone DDS reader of the same stream, in Python (what any
#: Python DDS node reading the tracker pays before doing anything with it).
_DDS_PEER = (
    "import sys, time; from cyclonedds.sub import DataReader; from cyclonedds.topic import "
    "Topic; from gesturebot.hardware import ros2_msgs as M; "
    "from gesturebot.hardware.ros2 import dds_qos, participant; dp = participant(); "
    "kind = M.MarkerArray if sys.argv[1] == 'markers' else M.TFMessage; "
    "name = 'rt/body_tracking_data' if sys.argv[1] == 'markers' else 'rt/tf'; "
    "r = DataReader(dp, Topic(dp, name, kind), qos=dds_qos(False, 100)); "
    "print('ready', flush=True)\n"
    "while True:\n    r.take(N=1000); time.sleep(0.01)")  # fmt: skip


def main_bench_ros2(args) -> int:
    """``gesturebot bench-ros --ros2``: the ROS 2 node's CPU at 30 Hz (see the module)."""
    from ..hardware.ros2 import LOOPBACK_CONFIG, missing_dds

    why = missing_dds()
    if why is not None:
        print(f"gesturebot bench-ros --ros2: {why}", file=sys.stderr)
        return 2
    from cyclonedds.pub import DataWriter
    from cyclonedds.topic import Topic

    from ..hardware import ros2_msgs as M  # noqa: N812
    from ..hardware.ros2 import dds_qos, participant, play_take
    from ..sim.takes import COMMAND, protocol_take

    os.environ.setdefault("CYCLONEDDS_URI", LOOPBACK_CONFIG)
    markers = bool(getattr(args, "markers", False))
    seconds = float(args.seconds)
    frames = protocol_take(COMMAND("turn_back_and_forth", tail=4.0), seed=1).frames
    with tempfile.TemporaryDirectory() as tmp:
        lib = Path(tmp) / "bench.gbl"
        examples = _library(lib)
        events = Path(tmp) / "events.jsonl"
        node = subprocess.Popen(
            [sys.executable, "-m", "gesturebot", "live", "--ros2", "--library", str(lib),
             "--ask", "topic", "--odom-topic", "", "--cmd-topic", "/bench/cmd_vel",
             "--events", str(events), *(["--skeletons", "markers"] if markers else [])],
            env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        try:
            for line in node.stdout:
                if "gesturebot: ready" in line:
                    break
            else:
                raise RuntimeError("the node exited before it was ready")
            threading.Thread(target=lambda: [None for _ in node.stdout], daemon=True).start()
            dp = participant()
            name, kind = (("rt/body_tracking_data", M.MarkerArray) if markers
                          else ("rt/tf", M.TFMessage))  # fmt: skip
            writer = DataWriter(dp, Topic(dp, name, kind), qos=dds_qos(True, 100))
            stop = threading.Event()
            sent = [0]

            def play() -> None:
                while not stop.is_set():
                    play_take(writer, frames, stop=stop, markers=markers,
                              per_joint=not markers, counter=sent)  # fmt: skip

            player = threading.Thread(target=play, daemon=True)
            player.start()
            time.sleep(5.0)  # warm-up: discovery done, caches loaded
            c0, t0, n0 = cpu_seconds(node.pid), time.monotonic(), sent[0]
            time.sleep(seconds)
            c1, t1, n1 = cpu_seconds(node.pid), time.monotonic(), sent[0]
            peer = subprocess.Popen([sys.executable, "-c", _DDS_PEER,
                                     "markers" if markers else "tf"], env=dict(os.environ),
                                    stdout=subprocess.PIPE, text=True)  # fmt: skip
            try:
                peer.stdout.readline()
                time.sleep(3.0)
                peer_share = _measure(peer.pid, min(seconds, 10.0))
            finally:
                peer.kill()
                peer.wait(15)
            stop.set()
            player.join(5.0)
        finally:
            node.send_signal(2)
            try:
                node.wait(15)
            except subprocess.TimeoutExpired:
                node.kill()
        kinds: dict[str, int] = {}
        for line in events.read_text().splitlines() if events.exists() else []:
            kind = json.loads(line)["kind"]
            kinds[kind] = kinds.get(kind, 0) + 1
    share = (c1 - c0) / (t1 - t0)
    rate = (n1 - n0) / (t1 - t0)
    what = "a MarkerArray of 32 markers each" if markers else "15 /tf messages each"
    print(f"gesturebot bench-ros --ros2: {examples}-example library, one tracked user, "
          f"{rate:.1f} skeletons/s published over Cyclone DDS ({what}), "
          f"{t1 - t0:.1f} s measured")  # fmt: skip
    print(f"  node CPU: {100 * share:.2f} % of one core (goal < 5 %)")
    if peer_share > 0:
        print(f"  peer: a bare Cyclone DDS reader in Python  {100 * peer_share:.2f} % "
              f"(the node: {share / peer_share:.2f}x this)")  # fmt: skip
    print("  node events: " + ", ".join(f"{v} {k}" for k, v in sorted(kinds.items())))
    return 0
