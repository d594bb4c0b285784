"""The interaction loop of the paper (§IV) as a state machine over skeleton frames.

Teaching: the user holds the **T-pose** (``pose_hold`` s); lowers the arms to rest; performs
the gesture; holds the **idle** pose (``idle_hold`` s, about 1 s). The idle frames that end
the recording are trimmed; the controller asks which behaviour the gesture means (a
numbered list, answered by ``ask``) and teaches it. Commanding: the **attention** pose
(the left hand raised), rest, the gesture, idle; the recording is recognised, and the
behaviour is started or "nothing recognised" reported.

Decisions the paper leaves open (docs/interaction.md):

* A recording starts at the first frame that is no longer at rest *after* the arming pose
  has been released through rest, so lowering the arms from the T-pose or the attention
  pose is never part of a gesture, and templates and commands start alike.
* Gestures must last ``min_gesture``–``max_gesture`` s (1–10 s); others are refused with a
  reason. Waiting for rest or for the gesture to start times out after ``arm_timeout`` s.
* Gaps in the tracker's frames up to ``max_gap`` s are bridged (the 10 Hz resampling
  interpolates across them); a longer gap, or the tracker losing the user, ends what was
  going on with the event ``user_lost``.

Every step is a typed :class:`Event`; ``log`` (a text file) receives each as a JSON line.
numpy only (and the recogniser).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import TextIO

from ..sensing.features import DEFAULT_FEATURES, FEATURE_SETS, features
from ..sensing.skeleton import SkeletonFrame
from .poses import PoseThresholds, detect_pose

__all__ = ["ControllerConfig", "Event", "InteractionController", "ask_console"]


@dataclass(frozen=True)
class ControllerConfig:
    """Timings in seconds; ``features``: the feature set of the recordings
    (:data:`~gesturebot.sensing.features.FEATURE_SETS`; the recogniser must have been built
    with the same)."""

    pose_hold: float = 1.0  # T-pose or attention held this long arms the controller
    idle_hold: float = 1.0  # idle held this long ends a recording
    rest_min: float = 0.1  # rest needed between the arming pose and the gesture
    min_gesture: float = 1.0
    max_gesture: float = 10.0
    arm_timeout: float = 10.0
    max_gap: float = 0.5
    thresholds: PoseThresholds = field(default_factory=PoseThresholds)
    features: str = DEFAULT_FEATURES

    def __post_init__(self) -> None:
        if self.features not in FEATURE_SETS:
            raise ValueError(f"unknown feature set {self.features!r}; known: "
                             f"{', '.join(FEATURE_SETS)}")  # fmt: skip


@dataclass(frozen=True)
class Event:
    """One step of the interaction. ``kind`` is one of: teaching_started,
    command_started, recording_started, recorded, refused, labelled, recognised,
    rejected, behaviour_started, behaviour_finished, behaviour_cancelled, user_lost,
    timeout, error."""

    kind: str
    time: float
    user: int | None = None
    label: str | None = None
    cost: float | None = None
    costs: dict[str, float] | None = None
    frames: int | None = None
    duration: float | None = None
    reason: str | None = None
    learned: bool | None = None

    def to_json(self) -> str:
        d = {k: v for k, v in asdict(self).items() if v is not None}
        if "cost" in d and not math.isfinite(d["cost"]):
            d["cost"] = None
        if "costs" in d:
            d["costs"] = {k: (v if math.isfinite(v) else None) for k, v in d["costs"].items()}
        return json.dumps(d, sort_keys=True)


WAITING, ARMED, READY, RECORDING, BEHAVING = "waiting", "armed", "ready", "recording", "behaving"


class InteractionController:
    """Feeds on one user's skeleton frames and drives teaching and commanding.

    ``recognizer`` is a :class:`~gesturebot.recognition.Recognizer`; ``ask(options)``
    returns the behaviour the user picks for a taught gesture (or None to discard it);
    ``behaviours`` are the names offered. Call :meth:`feed` with each new frame and
    :meth:`tick` as time passes without frames; both return the events they caused.
    After a ``behaviour_started`` event the controller ignores frames until
    :meth:`behaviour_finished`.
    """

    def __init__(
        self,
        recognizer,
        behaviours: Sequence[str],
        ask: Callable[[list[str]], str | None],
        config: ControllerConfig | None = None,
        log: TextIO | None = None,
    ) -> None:
        self.recognizer = recognizer
        self.behaviours = list(behaviours)
        self.ask = ask
        self.config = config or ControllerConfig()
        built = getattr(recognizer, "features", DEFAULT_FEATURES)
        if built != self.config.features:
            wanted = self.config.features
            raise ValueError(f"the recogniser was built for features {built!r}, the "
                             f"controller records {wanted!r}: use the same")  # fmt: skip
        self.log = log
        self.state = WAITING
        self.mode: str | None = None  # "teach" or "command" once armed
        self.user: int | None = None
        self._pose: str | None = None
        self._last = 0.0  # the served user's latest frame
        # per user id: (latest stamp, recent raw poses, filtered pose, since when)
        self._seen: dict[int, tuple] = {}
        self._armed_at = 0.0
        self._released = False
        self._rest_since: float | None = None
        self._frames: list[SkeletonFrame] = []
        self._idle_from: int | None = None

    # -- inputs --------------------------------------------------------------------------
    def feed(self, frame: SkeletonFrame) -> list[Event]:
        """Process one frame of the user (frames of other ids are ignored while one user is
        being served)."""
        events: list[Event] = []
        uid = frame.user_id
        if self.user is not None and uid != self.user:
            return events  # someone else, while this user is served
        last = self._seen.get(uid)
        if last is not None and frame.stamp <= last[0]:
            return events  # a repeated or out-of-order frame: ignored
        if self.user is not None and frame.stamp - self._last > self.config.max_gap:
            events += self._lost(frame.stamp, "gap in the tracker's frames")
        self._last = frame.stamp
        if self.state == BEHAVING:
            return self._emit(events)
        # per user, a majority over the last five frames: one noisy frame does not break
        # a pose, and two users' frames never mix
        if last is None or frame.stamp - last[0] > self.config.max_gap:
            last = (frame.stamp, [], None, frame.stamp)
        _, recent, prev, since = last
        recent = [*recent[-4:], detect_pose(frame, self.config.thresholds)]
        pose = max(set(recent), key=recent.count)
        if recent.count(pose) < 3:
            pose = prev
        if pose != prev:
            since = frame.stamp
        self._seen[uid] = (frame.stamp, recent, pose, since)
        self._pose = pose
        held = frame.stamp - since
        t = frame.stamp
        cfg = self.config
        if self.state == WAITING:
            if pose in ("t_pose", "attention") and held >= cfg.pose_hold - 1e-9:
                self.state, self.mode, self.user = (
                    ARMED,
                    ("teach" if pose == "t_pose" else "command"),
                    frame.user_id,
                )
                self._armed_at, self._released, self._rest_since = t, False, None
                kind = "teaching_started" if self.mode == "teach" else "command_started"
                events.append(Event(kind, t, self.user))
        elif self.state == ARMED:
            if pose not in ("t_pose", "attention"):
                self._released = True
            if self._released and pose == "idle":
                if self._rest_since is None:
                    self._rest_since = t
                if t - self._rest_since >= cfg.rest_min - 1e-9:
                    self.state = READY
            elif pose != "idle":
                self._rest_since = None
            if self.state == ARMED and t - self._armed_at > cfg.arm_timeout:
                events.append(Event("timeout", t, self.user, reason="no rest after the pose"))
                self._reset()
        elif self.state == READY:
            if pose != "idle":
                self.state = RECORDING
                self._frames, self._idle_from = [frame], None
                events.append(Event("recording_started", t, self.user))
            elif t - self._armed_at > cfg.arm_timeout:
                events.append(Event("timeout", t, self.user, reason="the gesture never began"))
                self._reset()
        elif self.state == RECORDING:
            self._frames.append(frame)
            if pose == "idle":
                if self._idle_from is None:
                    self._idle_from = len(self._frames) - 1
                if t - self._frames[self._idle_from].stamp >= cfg.idle_hold - 1e-9:
                    events += self._finish(t)
            else:
                self._idle_from = None
                if t - self._frames[0].stamp > cfg.max_gesture + cfg.idle_hold:
                    events.append(
                        Event(
                            "refused",
                            t,
                            self.user,
                            reason="too long",
                            duration=t - self._frames[0].stamp,
                        )
                    )
                    self._reset()
        return self._emit(events)

    def tick(self, now: float) -> list[Event]:
        """Time passes without frames: a recording or a wait ends if the gap is too long."""
        if self.state in (ARMED, READY, RECORDING) and now - self._last > self.config.max_gap:
            return self._emit(self._lost(now, "the tracker stopped reporting the user"))
        return []

    def user_lost(self, now: float, user: int | None = None) -> list[Event]:
        """The tracker reports that it lost ``user`` (default: the one being served)."""
        if user is not None:
            self._seen.pop(user, None)
            if user != self.user:
                return []
        return self._emit(self._lost(now, "lost by the tracker"))

    def behaviour_finished(self, now: float, label: str) -> list[Event]:
        """The running behaviour is done; the controller waits for the next pose."""
        if self.state != BEHAVING:
            return []
        self._reset()
        return self._emit([Event("behaviour_finished", now, label=label)])

    def behaviour_cancelled(self, now: float, label: str, reason: str) -> list[Event]:
        """The running behaviour was stopped before its end (a watchdog, a shutdown, a
        fault of the base); the controller waits for the next pose."""
        if self.state != BEHAVING:
            return []
        user = self.user
        self._reset()
        return self._emit([Event("behaviour_cancelled", now, user, label=label, reason=reason)])

    def error(self, now: float, reason: str) -> list[Event]:
        """Something failed outside the controller (the caller caught it): logged as an
        ``error`` event; the interaction in progress is abandoned."""
        user = self.user
        self._reset()
        return self._emit([Event("error", now, user, reason=reason)])

    # -- internals -------------------------------------------------------------------------
    def _emit(self, events: list[Event]) -> list[Event]:
        if self.log is not None:
            for e in events:
                self.log.write(e.to_json() + "\n")
        return events

    def _lost(self, now: float, reason: str) -> list[Event]:
        if self.state in (ARMED, READY, RECORDING):
            user = self.user
            self._reset()
            return [Event("user_lost", now, user, reason=reason)]
        return []

    def _reset(self) -> None:
        if self.user is not None:
            self._seen.pop(self.user, None)  # the next pose must be held afresh
        self.state, self.mode, self.user = WAITING, None, None
        self._frames, self._idle_from, self._rest_since = [], None, None
        self._pose = None

    def _finish(self, t: float) -> list[Event]:
        cfg = self.config
        frames = self._frames[: self._idle_from + 1]  # trim the idle frames that end it
        user, mode = self.user, self.mode
        duration = frames[-1].stamp - frames[0].stamp
        events = [Event("recorded", t, user, frames=len(frames), duration=duration)]
        if len(frames) < 2 or not cfg.min_gesture - 1e-9 <= duration <= cfg.max_gesture + 1e-9:
            events.append(
                Event(
                    "refused",
                    t,
                    user,
                    duration=duration,
                    reason="too short" if duration < cfg.min_gesture else "too long",
                )
            )
            self._reset()
            return events
        sequence = features(frames, self.config.features)
        if mode == "teach":
            label = self.ask(list(self.behaviours))
            if label is None:
                events.append(Event("refused", t, user, reason="no behaviour chosen"))
            elif label in self.recognizer:  # forget it first to teach it anew
                events.append(Event("refused", t, user, label=label, reason="already taught"))
            else:
                self.recognizer.teach(label, sequence)
                events.append(Event("labelled", t, user, label=label, frames=len(sequence)))
            self._reset()
            return events
        r = self.recognizer.recognize(sequence)
        costs = {k: float(v) for k, v in r.costs.items()}
        if r.accepted:
            events.append(
                Event(
                    "recognised",
                    t,
                    user,
                    label=r.label,
                    cost=float(r.cost),
                    costs=costs,
                    learned=bool(r.learned),
                )
            )
            if r.label in self.behaviours:
                self.state = BEHAVING
                events.append(Event("behaviour_started", t, user, label=r.label))
                return events
        else:
            events.append(Event("rejected", t, user, cost=float(r.cost), costs=costs))
        self._reset()
        return events


def ask_console(options: list[str], read: Callable[[str], str] = input,
                write: Callable[[str], None] = print) -> str | None:  # fmt: skip
    """Ask a person at a console which behaviour a taught gesture means: a numbered list,
    answered with a number (empty or "0": discard the gesture). Re-asks on bad answers."""
    for k, name in enumerate(options, start=1):
        write(f"  {k}. {name}")
    while True:
        answer = read("Which behaviour does this gesture mean? (number, 0 to discard) ").strip()
        if answer in ("", "0"):
            return None
        if answer.isdigit() and 1 <= int(answer) <= len(options):
            return options[int(answer) - 1]
        write(f"  please answer 1–{len(options)}, or 0")
