"""``gesturebot bench-ros``: the ROS node's CPU use at 30 Hz.

Starts a private ``roscore`` on loopback, a node (``gesturebot live --ros``) with a
20-example library (the paper's four gestures × 5 examples), and a publisher that plays a
simulated user commanding a gesture, over and over, as openni_tracker's ``/tf`` at 30 Hz
(15 messages per skeleton, as openni_tracker sends them). It reads the node's CPU time
from ``/proc`` over the measured seconds (after a warm-up) and prints it as a share of
one core, against the goal (< 5 %), and beside it what two peers on the same stream cost:
a node that only keeps a ``tf2_ros.TransformListener`` (the usual way to read
openni_tracker from Python) and a bare rospy ``/tf`` subscriber. Needs ROS
(docs/hardware.md).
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

__all__ = ["cpu_seconds", "main_bench_ros"]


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
