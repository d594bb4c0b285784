"""``gesturebot replay BAG``: a recorded bag through the full loop, without ROS.

Reads openni_tracker's ``/tf`` from a ROS 1 ``.bag`` (or a ROS 2 bag directory) with the
pure-Python ``rosbags`` library, and runs the frames through
:class:`~gesturebot.interaction.loop.InteractionLoop` — the controller, recogniser and behaviours of
the robot — on a dead-reckoned :class:`~gesturebot.interaction.loop.CommandedBase`, on the
bag's clock and faster than real time. Behaviours of taught gestures are answered, in
order, from ``--answer`` options, else from the answers the node recorded in the bag
(its events topic: ``labelled``, or refused as declined or already taught), else at the
console when there is one.

The library given with ``--library`` is read, never written: the replay learns in memory.
Recogniser options (``--config``, ``--band``, ``--rule``, ...; :mod:`.settings`) must match
that library's own settings, else the replay is refused; without a library, the replay's
fresh recogniser is built with them.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TextIO

from ..interaction import CommandedBase, InteractionLoop, LoopConfig
from ..interaction.controller import Event, ask_console
from ..sensing.rosbag import bag_topics, read_marker_bag, read_tf_bag
from ..sensing.source import ReplaySource

__all__ = ["recorded_answers", "replay_bag"]


def recorded_answers(path: str | Path, topic: str | None = None) -> list[str | None]:
    """The answers the node got to its questions, in order, from the events it recorded
    in the bag: the label of a ``labelled`` event, the label of one refused as "already
    taught", and None for one declined ("no behaviour chosen"). ``topic``: the events
    topic (default: any ``std_msgs/String`` topic whose name ends in ``events``, e.g.
    ``/gesturebot/events`` under any node name or namespace)."""
    from rosbags.highlevel import AnyReader

    from ..sensing.rosbag import typestore

    path = Path(path)
    out: list[str | None] = []
    store = typestore("ros1" if path.is_file() else "mcap")
    with AnyReader([path], default_typestore=store) as reader:
        conns = [c for c in reader.connections
                 if (c.topic == topic if topic else c.topic.endswith("events"))
                 and c.msgtype == "std_msgs/msg/String"]  # fmt: skip
        for conn, _, raw in reader.messages(connections=conns):
            try:
                event = json.loads(reader.deserialize(raw, conn.msgtype).data)
            except (ValueError, AttributeError):
                continue
            kind, reason = event.get("kind"), event.get("reason")
            if kind == "labelled" and event.get("label"):
                out.append(str(event["label"]))
            elif kind == "refused" and reason == "already taught":
                out.append(str(event.get("label")))
            elif kind == "refused" and reason == "no behaviour chosen":
                out.append(None)
    return out


def replay_bag(path: str | Path, library: str | Path | None = None,
               answers: list[str] | None = None, camera_frame: str = "openni_depth_frame",
               topic: str = "/tf", rate: float = 30.0, config: LoopConfig | None = None,
               out: TextIO | None = None,
               ask: Callable[[list[str]], str | None] | None = None,
               settings: Mapping[str, Any] | None = None,
               rerun: str | Path | None = None, marker_axes: str = "optical") -> dict:  # fmt: skip
    """Replay the bag at ``path``; returns the events, the velocities sent and a summary
    (with the recogniser's settings).

    ``answers``: behaviours for the taught gestures, in order (None: those recorded in the
    bag; when they run out, ``ask`` or — at a terminal — the console). ``settings``: the
    recogniser's (as :meth:`Recognizer.settings`, all or some): the ``library``'s must
    match them (else :class:`~gesturebot.recognition.SettingsMismatchError`, before the bag
    is read); without a library, the fresh recogniser is built with them. ``topic``: the
    skeletons' topic: openni_tracker's ``/tf`` (the default), or a ROS 2 bag's
    ``visualization_msgs/MarkerArray`` of the Azure Kinect driver (``marker_axes`` as
    :mod:`gesturebot.sensing.markers`). ``rerun``: an
    ``.rrd`` path that receives the replay for rerun's viewer (:mod:`gesturebot.rerunlog`:
    skeletons in the sensor frame, recognitions, events).
    """
    from ..recognition import Recognizer
    from ..recognition.configs import check_settings
    from ..recognition.library import GestureLibrary

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no bag at {path}")
    settings = dict(settings or {})
    if library is not None:
        with GestureLibrary.open(library, readonly=True) as lib:
            check_settings(lib.settings(), settings, str(lib.path))
            recognizer = lib.load()
    else:
        recognizer = Recognizer(**settings)
    if bag_topics(path).get(topic) == "visualization_msgs/msg/MarkerArray":
        frames = read_marker_bag(path, topic=topic, axes=marker_axes)  # the Azure driver's
        if not frames:
            raise ValueError(f"{path}: no complete bodies in the markers on {topic}")
    else:
        frames = read_tf_bag(path, camera_frame=camera_frame, topic=topic)
        if not frames:
            raise ValueError(f"{path}: no openni_tracker skeletons on {topic} under "
                             f"{camera_frame}")  # fmt: skip
    pending: list[str | None] = list(answers) if answers is not None else recorded_answers(path)
    fallback = ask or (ask_console if sys.stdin.isatty() else (lambda options: None))

    def answer(options: list[str]) -> str | None:
        return pending.pop(0) if pending else fallback(options)

    clock = [frames[0].stamp]
    driver = CommandedBase(lambda v, w: None, lambda: clock[0])
    driver.sent = []
    loop = InteractionLoop(recognizer, driver, answer, config=config)
    source = ReplaySource(frames, lambda: clock[0])  # the bag's frames as their stamps come
    say = (lambda text: print(text, file=out, flush=True)) if out is not None else (lambda t: None)
    events: list[Event] = []
    t0, end = frames[0].stamp, frames[-1].stamp
    viz = None
    if rerun is not None:
        from ..rerunlog import RerunLog

        viz = RerunLog(rerun, recording_id=f"replay-{path.name}")
    k = 0
    while True:
        now = t0 + k / rate
        clock[0] = now
        polled = source.poll()
        stepped = loop.step(now, polled)
        if viz is not None:
            viz.set_time(now - t0)
            viz.skeletons(polled)
            viz.events(stepped)
        for e in stepped:
            events.append(e)
            fields = (("label", e.label), ("cost", e.cost), ("reason", e.reason))
            detail = " ".join(f"{key}={val:.3f}" if isinstance(val, float) else f"{key}={val}"
                              for key, val in fields if val is not None)  # fmt: skip
            say(f"  {now - t0:8.2f} s  {e.kind:<20} {detail}")
        k += 1
        if now > end and loop.idle:
            break
        if now > end + 60.0:  # a behaviour cannot outlast the watchdog: never reached
            break
    events += loop.shutdown(clock[0])
    if viz is not None:
        viz.close()
    kinds: dict[str, int] = {}
    for e in events:
        kinds[e.kind] = kinds.get(e.kind, 0) + 1
    summary = {"frames": len(frames), "users": sorted({f.user_id for f in frames}),
               "seconds": end - t0, "events": kinds,
               "gestures": list(recognizer.gestures), "settings": recognizer.settings(),
               "velocities_sent": len(driver.sent)}  # fmt: skip
    say(f"{len(frames)} frames of users {summary['users']} over {summary['seconds']:.1f} s; "
        + ", ".join(f"{v} {k}" for k, v in sorted(kinds.items())))  # fmt: skip
    return {"events": events, "sent": driver.sent, "summary": summary}


def main_replay(args) -> int:
    """CLI glue: ``gesturebot replay BAG``."""
    from .settings import recognizer_settings

    result = replay_bag(args.bag, library=args.library, answers=args.answer,
                        camera_frame=args.camera_frame, topic=args.topic,
                        out=None if args.quiet else sys.stdout,
                        settings=recognizer_settings(args),
                        rerun=getattr(args, "rerun", None),
                        marker_axes=getattr(args, "marker_axes", "optical"))  # fmt: skip
    if args.events:
        with open(args.events, "w") as fh:
            for e in result["events"]:
                fh.write(e.to_json() + "\n")
    if args.twists:
        with open(args.twists, "w") as fh:
            fh.write("time_s,v_m_s,omega_rad_s\n")
            for t, v, w in result["sent"]:
                fh.write(f"{t:.4f},{v:.5f},{w:.5f}\n")
    if args.json:
        print(json.dumps(result["summary"], indent=2))
    return 0
