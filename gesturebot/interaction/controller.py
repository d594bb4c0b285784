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
* A command whose recording had tracker trouble — frames out of order or repeated, frozen
  (two frames alike to the bit), missing for more than ``missing`` (0.15 s), a joint moving
  more than ``joint_jump`` (1 m) between two frames while tracked in both, a glitch
  frame, a frame unlike the user's body — is recognised and acted on but not learnt
  (``recognised`` with ``learned=False`` and the reason): damaged input never becomes an
  example.
* A frame with a joint farther than ``max_range`` m from the sensor (20 m: no body tracker
  sees beyond about 8 m) is a tracker glitch: ignored, as a missing frame, and counted in
  :attr:`InteractionController.implausible`; it never reaches a recording.
* A frame stamped at most ``max_gap`` s before the user's last is out of order: ignored.
  One stamped further back means the tracker's clock stepped back: the user's interaction
  in progress ends (``user_lost``, "the tracker's clock stepped back") and the user is
  followed afresh from that frame.
* Another body under the same id — two people crossed and the tracker swapped their ids —
  ends that id's interaction (``user_lost``, "the tracker's id now follows another body"):
  the torso jumped further than ``jump`` (0.3 m) and faster than 3 m/s between two frames,
  or the bone lengths differ from those of the body that armed (their median over its
  first 15 frames) by more than ``body_change`` (20 %, the median over nine bones) for 3
  frames in a row. Nothing spliced across two people is recognised or learnt. Two people
  of nearly one size who swap ids standing close together are not told apart.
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

import numpy as np

from ..sensing.features import DEFAULT_FEATURES, feature_set, features
from ..sensing.skeleton import CONFIDENCE_TRACKED, JOINT_INDEX, SkeletonFrame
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
    max_range: float = 20.0  # m: a joint farther from the sensor is a glitch (frame ignored)
    # another body under the same id (two people crossed and the tracker swapped their ids)
    body_change: float = 0.2  # median relative change of the bone lengths from the arming
    jump: float = 0.3  # m: the torso moving further between two frames (and faster than 3 m/s)
    # a command whose recording had tracker trouble is acted on but not learnt
    joint_jump: float = 1.0  # m: a tracked joint moving further between two frames (30 m/s)
    missing: float = 0.15  # s: frames missing for longer inside a recording
    thresholds: PoseThresholds = field(default_factory=PoseThresholds)
    features: str = DEFAULT_FEATURES

    def __post_init__(self) -> None:
        feature_set(self.features)
        positive = {"pose_hold": "s", "idle_hold": "s", "max_gesture": "s", "arm_timeout": "s",
                    "max_gap": "s", "missing": "s", "max_range": "m", "jump": "m",
                    "joint_jump": "m", "body_change": "(a fraction)"}  # fmt: skip
        for name, unit in positive.items():
            value = getattr(self, name)
            if not (isinstance(value, int | float) and not isinstance(value, bool)
                    and math.isfinite(value) and value > 0):  # fmt: skip
                raise ValueError(f"{name} must be a positive number {unit}, got {value!r}")
        for name in ("rest_min", "min_gesture"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and not isinstance(value, bool)
                    and math.isfinite(value) and value >= 0):  # fmt: skip
                raise ValueError(f"{name} must be a number of seconds ≥ 0, got {value!r}")
        if self.min_gesture > self.max_gesture:
            raise ValueError(f"min_gesture ({self.min_gesture} s) must not exceed max_gesture "
                             f"({self.max_gesture} s)")  # fmt: skip


@dataclass(frozen=True)
class Event:
    """One step of the interaction. ``kind`` is one of: teaching_started,
    command_started, recording_started, recorded, refused, labelled, recognised,
    rejected, behaviour_started, behaviour_finished, behaviour_cancelled, user_lost,
    timeout, error, and ``recentred`` (from :class:`~gesturebot.interaction.loop.InteractionLoop`:
    the turn back to the user after a behaviour; ``angle`` in radians, CCW +; ``distance``:
    the drive back to the distance the user commanded from, m, forward +)."""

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
    angle: float | None = None
    distance: float | None = None

    def to_json(self) -> str:
        d = {k: v for k, v in asdict(self).items() if v is not None}
        if "cost" in d and not math.isfinite(d["cost"]):
            d["cost"] = None
        if "costs" in d:
            d["costs"] = {k: (v if math.isfinite(v) else None) for k, v in d["costs"].items()}
        return json.dumps(d, sort_keys=True)


#: Every kind of :class:`Event`, in the order an interaction produces them.
EVENT_KINDS = (
    "teaching_started", "command_started", "recording_started", "recorded", "refused",
    "labelled", "recognised", "rejected", "behaviour_started", "recentred",
    "behaviour_finished", "behaviour_cancelled", "user_lost", "timeout", "error",
)  # fmt: skip

WAITING, ARMED, READY, RECORDING, BEHAVING = "waiting", "armed", "ready", "recording", "behaving"
_RANK = {ARMED: 1, READY: 2, RECORDING: 3}


#: Bones whose lengths tell one body from another: shoulders, upper arms, forearms, hips,
#: thighs, the spine (joint index pairs).
_BONES = np.array([[JOINT_INDEX[a], JOINT_INDEX[b]] for a, b in (
    ("left_shoulder", "right_shoulder"), ("left_shoulder", "left_elbow"),
    ("left_elbow", "left_hand"), ("right_shoulder", "right_elbow"), ("right_elbow", "right_hand"),
    ("left_hip", "right_hip"), ("left_hip", "left_knee"), ("right_hip", "right_knee"),
    ("neck", "torso"))])  # fmt: skip
_TORSO = JOINT_INDEX["torso"]
_BODY_FRAMES = 15  # frames from the arming that make the body's signature (0.5 s at 30 Hz)
_BODY_STRIKES = 3  # frames in a row of another body that end the interaction
_TORSO_SPEED = 3.0  # m/s no person's torso reaches


def _jumped(prev: SkeletonFrame, frame: SkeletonFrame, limit: float) -> bool:
    """Whether a joint tracked in both frames moved more than ``limit`` m between them (a
    joint the tracker only estimated, or lost, may leap back when it is seen again)."""
    seen = (prev.confidence >= CONFIDENCE_TRACKED) & (frame.confidence >= CONFIDENCE_TRACKED)
    if not seen.any():
        return False
    return bool(np.abs(frame.positions[seen] - prev.positions[seen]).max() > limit)


def _median(values: list[float]) -> float:
    """``np.median`` of a short list, bit for bit — numpy's mean of the middle value or
    two, a sum that starts from 0.0 (so −0.0 comes out +0.0) — without numpy's overhead:
    it runs on every frame of every recording (nine bones). NaN if any value is NaN."""
    if any(v != v for v in values):
        return math.nan
    ordered = sorted(values)
    mid = len(ordered) // 2
    if len(ordered) % 2:
        return 0.0 + ordered[mid]
    return (0.0 + ordered[mid - 1] + ordered[mid]) / 2.0


def _bone_lengths(frame: SkeletonFrame) -> np.ndarray:
    p = frame.positions
    return np.linalg.norm(p[_BONES[:, 0]] - p[_BONES[:, 1]], axis=1)


@dataclass
class _Track:
    """One user's interaction in progress: armed by a held pose, then ready, recording."""

    state: str
    mode: str  # "teach" or "command"
    armed_at: float
    released: bool = False  # the arming pose has been let go
    rest_since: float | None = None
    frames: list[SkeletonFrame] = field(default_factory=list)
    idle_from: int | None = None  # index of the first idle frame at the end of a recording
    last: float = 0.0  # stamp of the user's latest frame
    bodies: list = field(default_factory=list)  # bone lengths of the first frames
    signature: np.ndarray | None = None  # their median: the body armed
    strikes: int = 0  # frames in a row unlike the signature
    torso: np.ndarray | None = None  # the latest frame's torso, m
    trouble: str | None = None  # the tracker's trouble seen while recording (not learnt)


class InteractionController:
    """Feeds on tracked users' skeleton frames and drives teaching and commanding.

    ``recognizer`` is a :class:`~gesturebot.recognition.Recognizer`; ``ask(options)``
    returns the behaviour the user picks for a taught gesture (or None to discard it);
    ``behaviours`` are the names offered. Call :meth:`feed` with each new frame and
    :meth:`tick` as time passes without frames; both return the events they caused.
    After a ``behaviour_started`` event the controller ignores frames until
    :meth:`behaviour_finished`.

    Several people: every tracked user has their own interaction (pose filter, armed,
    ready, recording), so two people can teach or command side by side and a bystander's
    motion is never part of anyone else's recording; only a held T-pose or attention pose
    starts one. When a command of one user is recognised and its behaviour starts, the
    robot attends to that user: every other interaction in progress is abandoned
    (``refused``, "the robot serves user N"), since the base can carry out one behaviour
    at a time.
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
        # per user id: (latest stamp, recent raw poses, filtered pose, since when)
        self._seen: dict[int, tuple] = {}
        # per user id: that user's interaction in progress (no entry: waiting)
        self._tracks: dict[int, _Track] = {}
        self._behaving: int | None = None  # whose command the running behaviour carries out
        #: Frames ignored as tracker glitches (a joint beyond ``config.max_range``).
        self.implausible = 0

    # -- what is going on ------------------------------------------------------------------
    @property
    def state(self) -> str:
        """``behaving`` while a behaviour runs; else the state of the user furthest along
        (recording, ready, armed; see :attr:`user`), or ``waiting``."""
        if self._behaving is not None:
            return BEHAVING
        focus = self._focus()
        return WAITING if focus is None else self._tracks[focus].state

    @property
    def user(self) -> int | None:
        """The user the running behaviour serves; else the user furthest along (the one
        armed first among equals); None when nobody is."""
        return self._behaving if self._behaving is not None else self._focus()

    @property
    def mode(self) -> str | None:
        """``"teach"`` or ``"command"`` of :attr:`user`'s interaction (None: none)."""
        if self._behaving is not None:
            return "command"
        focus = self._focus()
        return None if focus is None else self._tracks[focus].mode

    @property
    def users(self) -> dict[int, str]:
        """Every user with an interaction in progress, and its state."""
        return {uid: track.state for uid, track in self._tracks.items()}

    def _focus(self) -> int | None:
        best, key = None, None
        for uid, track in self._tracks.items():
            k = (_RANK[track.state], -track.armed_at, -uid)
            if key is None or k > key:
                best, key = uid, k
        return best

    # -- inputs --------------------------------------------------------------------------
    def feed(self, frame: SkeletonFrame) -> list[Event]:
        """Process one frame of one tracked user. Every user has their own interaction:
        any of them may arm the controller with a held pose and record, side by side;
        while a behaviour runs, frames are ignored."""
        events: list[Event] = []
        if not np.abs(frame.positions).max() <= self.config.max_range:
            self.implausible += 1  # a glitch: as if the frame had not come
            self._trouble(frame.user_id, "a glitch frame")
            return events
        uid = frame.user_id
        last = self._seen.get(uid)
        if last is not None and frame.stamp <= last[0]:
            if last[0] - frame.stamp <= self.config.max_gap:
                self._trouble(uid, "frames out of order or repeated")
                return events  # a repeated or out-of-order frame: ignored
            # the tracker's clock stepped back: this user starts afresh from this frame
            # (what was going on ends), instead of going unheard until the clock catches up
            events += self._lost(uid, frame.stamp, "the tracker's clock stepped back")
            self._seen.pop(uid, None)
            last = None
        if self._behaving is not None:
            return self._emit(events)
        track = self._tracks.get(uid)
        if track is not None and frame.stamp - track.last > self.config.max_gap:
            events += self._lost(uid, frame.stamp, "gap in the tracker's frames")
            track, last = None, None
        # per user, a majority over the last five frames: one noisy frame does not break
        # a pose, and two users' frames never mix
        if last is None or frame.stamp - last[0] > self.config.max_gap:
            last = (frame.stamp, [], None, frame.stamp)
        _, recent, prev, since = last
        recent = [*recent[-4:], detect_pose(frame, self.config.thresholds, held=prev)]
        pose = max(set(recent), key=recent.count)
        if recent.count(pose) < 3:
            pose = prev
        if pose != prev:
            since = frame.stamp
        self._seen[uid] = (frame.stamp, recent, pose, since)
        held = frame.stamp - since
        t = frame.stamp
        cfg = self.config
        if track is None:
            if pose in ("t_pose", "attention") and held >= cfg.pose_hold - 1e-9:
                mode = "teach" if pose == "t_pose" else "command"
                self._tracks[uid] = _Track(ARMED, mode, t, last=t)
                kind = "teaching_started" if mode == "teach" else "command_started"
                events.append(Event(kind, t, uid))
            return self._emit(events)
        dt, track.last = t - track.last, t
        if self._another_body(track, frame, dt):
            events += self._lost(uid, t, "the tracker's id now follows another body")
            return self._emit(events)
        if track.state == ARMED:
            if pose not in ("t_pose", "attention"):
                track.released = True
            if track.released and pose == "idle":
                if track.rest_since is None:
                    track.rest_since = t
                if t - track.rest_since >= cfg.rest_min - 1e-9:
                    track.state = READY
            elif pose != "idle":
                track.rest_since = None
            if track.state == ARMED and t - track.armed_at > cfg.arm_timeout:
                events.append(Event("timeout", t, uid, reason="no rest after the pose"))
                self._reset(uid)
        elif track.state == READY:
            if pose != "idle":
                track.state = RECORDING
                track.frames, track.idle_from = [frame], None
                events.append(Event("recording_started", t, uid))
            elif t - track.armed_at > cfg.arm_timeout:
                events.append(Event("timeout", t, uid, reason="the gesture never began"))
                self._reset(uid)
        elif track.state == RECORDING:
            prev = track.frames[-1]
            if track.trouble is None:
                if frame.stamp - prev.stamp > cfg.missing:
                    track.trouble = "frames missing"
                elif np.array_equal(frame.positions, prev.positions):
                    track.trouble = "frozen frames"
                elif _jumped(prev, frame, cfg.joint_jump):
                    track.trouble = "a joint jumped"
                elif track.strikes:
                    track.trouble = "a body unlike the user's"
            track.frames.append(frame)
            if pose == "idle":
                if track.idle_from is None:
                    track.idle_from = len(track.frames) - 1
                if t - track.frames[track.idle_from].stamp >= cfg.idle_hold - 1e-9:
                    events += self._finish(uid, t)
            else:
                track.idle_from = None
                if t - track.frames[0].stamp > cfg.max_gesture + cfg.idle_hold:
                    duration = t - track.frames[0].stamp
                    events.append(Event("refused", t, uid, reason="too long", duration=duration))
                    self._reset(uid)
        return self._emit(events)

    def tick(self, now: float) -> list[Event]:
        """Time passes without frames: a recording or a wait ends if its user's frames
        stopped for too long."""
        events: list[Event] = []
        for uid, track in list(self._tracks.items()):
            if now - track.last > self.config.max_gap:
                events += self._lost(uid, now, "the tracker stopped reporting the user")
        return self._emit(events)

    def user_lost(self, now: float, user: int | None = None) -> list[Event]:
        """The tracker reports that it lost ``user`` (default: :attr:`user`)."""
        if user is None:
            user = self.user
            if user is None:
                return []
        self._seen.pop(user, None)
        return self._emit(self._lost(user, now, "lost by the tracker"))

    def behaviour_finished(self, now: float, label: str) -> list[Event]:
        """The running behaviour is done; the controller waits for the next pose."""
        if self._behaving is None:
            return []
        self._reset_all()
        return self._emit([Event("behaviour_finished", now, label=label)])

    def behaviour_cancelled(self, now: float, label: str, reason: str) -> list[Event]:
        """The running behaviour was stopped before its end (a watchdog, a shutdown, a
        fault of the base); the controller waits for the next pose."""
        if self._behaving is None:
            return []
        user = self._behaving
        self._reset_all()
        return self._emit([Event("behaviour_cancelled", now, user, label=label, reason=reason)])

    def note(self, event: Event) -> list[Event]:
        """Log an event that happened outside the controller (the loop's ``recentred``)
        and return it; the controller's state does not change."""
        return self._emit([event])

    def error(self, now: float, reason: str) -> list[Event]:
        """Something failed outside the controller (the caller caught it): logged as an
        ``error`` event; every interaction in progress is abandoned."""
        user = self.user
        self._reset_all()
        return self._emit([Event("error", now, user, reason=reason)])

    # -- internals -------------------------------------------------------------------------
    def _trouble(self, uid: int, what: str) -> None:
        """Note tracker trouble in ``uid``'s recording, if one is in progress."""
        track = self._tracks.get(uid)
        if track is not None and track.state == RECORDING and track.trouble is None:
            track.trouble = what

    def _another_body(self, track: _Track, frame: SkeletonFrame, dt: float) -> bool:
        """Whether ``frame`` shows another body than the one that armed ``track``: its
        torso jumped (further than ``jump`` and faster than a person moves), or, for
        :data:`_BODY_STRIKES` frames in a row, its bone lengths differ from the
        signature (their median over the first :data:`_BODY_FRAMES` frames) by more than
        ``body_change`` in the median (one glitching joint moves one or two bones only)."""
        torso = frame.positions[_TORSO]
        moved = math.inf if track.torso is None else float(np.linalg.norm(torso - track.torso))
        jumped = track.torso is not None and moved > max(self.config.jump, _TORSO_SPEED * dt)
        track.torso = torso
        bones = _bone_lengths(frame)
        if track.signature is None:
            track.bodies.append(bones)
            if len(track.bodies) >= _BODY_FRAMES:
                track.signature = np.median(np.array(track.bodies), axis=0)
            return jumped
        change = _median((np.abs(bones - track.signature)
                          / np.maximum(track.signature, 0.05)).tolist())  # fmt: skip
        track.strikes = track.strikes + 1 if change > self.config.body_change else 0
        return jumped or track.strikes >= _BODY_STRIKES

    def _emit(self, events: list[Event]) -> list[Event]:
        if self.log is not None:
            for e in events:
                self.log.write(e.to_json() + "\n")
        return events

    def _lost(self, uid: int, now: float, reason: str) -> list[Event]:
        if uid in self._tracks:
            self._reset(uid)
            return [Event("user_lost", now, uid, reason=reason)]
        return []

    def _reset(self, uid: int) -> None:
        """End ``uid``'s interaction; the next pose must be held afresh."""
        self._tracks.pop(uid, None)
        self._seen.pop(uid, None)

    def _reset_all(self) -> None:
        if self._behaving is not None:
            self._seen.pop(self._behaving, None)
        for uid in list(self._tracks):
            self._reset(uid)
        self._behaving = None

    def _finish(self, uid: int, t: float) -> list[Event]:
        cfg = self.config
        track = self._tracks[uid]
        frames = track.frames[: track.idle_from + 1]  # trim the idle frames that end it
        mode = track.mode
        duration = frames[-1].stamp - frames[0].stamp
        events = [Event("recorded", t, uid, frames=len(frames), duration=duration)]
        if len(frames) < 2 or not cfg.min_gesture - 1e-9 <= duration <= cfg.max_gesture + 1e-9:
            reason = "too short" if duration < cfg.min_gesture else "too long"
            events.append(Event("refused", t, uid, duration=duration, reason=reason))
            self._reset(uid)
            return events
        sequence = features(frames, self.config.features)
        if mode == "teach":
            label = self.ask(list(self.behaviours))
            if label is None:
                events.append(Event("refused", t, uid, reason="no behaviour chosen"))
            elif label in self.recognizer:  # forget it first to teach it anew
                events.append(Event("refused", t, uid, label=label, reason="already taught"))
            else:
                self.recognizer.teach(label, sequence)
                events.append(Event("labelled", t, uid, label=label, frames=len(sequence)))
            self._reset(uid)
            return events
        trouble = track.trouble
        r = self.recognizer.recognize(sequence, learn=trouble is None)
        costs = {k: float(v) for k, v in r.costs.items()}
        self._reset(uid)
        if not r.accepted:
            events.append(Event("rejected", t, uid, cost=float(r.cost), costs=costs))
            return events
        why = None if trouble is None else f"not learnt: {trouble}"
        events.append(Event("recognised", t, uid, label=r.label, cost=float(r.cost),
                            costs=costs, learned=bool(r.learned), reason=why))  # fmt: skip
        if r.label in self.behaviours:
            # the robot attends to this user: everyone else's interaction is abandoned
            for other in sorted(self._tracks):
                events.append(Event("refused", t, other,
                                    reason=f"the robot serves user {uid}"))  # fmt: skip
            self._reset_all()
            self._behaving = uid
            events.append(Event("behaviour_started", t, uid, label=r.label))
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
