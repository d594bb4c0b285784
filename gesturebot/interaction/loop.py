"""The robot's loop: skeleton frames in, base commands out — the only one.

:class:`InteractionLoop` is what runs, tick by tick, wherever gesturebot drives a robot:
the ROS node (:mod:`gesturebot.hardware.ros1`), ``gesturebot replay``, every simulated
study (``gesturebot run``), the soak and the gymnasium environments. Each hands it the
frames that arrived from a :class:`~gesturebot.sensing.SkeletonSource` (the simulated
tracker, a recording, openni_tracker's ``/tf``) and a
:class:`~gesturebot.interaction.BaseDriver` to move (the simulated TurtleBot, a
:class:`~gesturebot.interaction.CommandedBase` publishing ``Twist``). The loop hands every
frame to the :class:`~gesturebot.interaction.controller.InteractionController`, notices users
whose frames stopped (the only way a robot learns that its tracker lost someone), steps the
running behaviour at the control rate, turns back to face its user when a behaviour is done,
and stops the base when it must:

* **watchdog** — while a behaviour that keeps its user in view runs, if that user has not
  been seen for ``watchdog`` s (or no skeleton at all has arrived for that long), the
  behaviour is cancelled and the base halted at once (event ``behaviour_cancelled`` with
  the reason). The paper's four behaviours turn the camera away from the user by design
  (``Behaviour.turns_away``): they are watched only with ``LoopConfig.watch_turning`` —
  with it they would be cancelled as soon as the user left the 57° view, and the robot
  left facing away;
* **path guard** — anyone too close, or ahead in the path of a forward drive, stops it
  (:func:`path_blocked`);
* **odometry lost** — a behaviour is closed-loop on odometry; without it, it is cancelled;
* **faults** — anything raised by the recogniser or the controller (a full disk under the
  gesture library, say) becomes an ``error`` event, anything raised by a behaviour or the
  base a ``behaviour_cancelled`` with the exception as its reason; both halt the base,
  never crash the loop. A failing ``on_event`` listener is ignored.

**Re-centring** (``LoopConfig.recentre``, on by default): after a behaviour finishes (or the
path guard stops it), the loop waits up to ``recentre_wait`` s for a frame of its user that
arrived at least ``recentre_settle`` s after the base stopped, then turns in place to put
that user in the middle of the camera's view (:func:`~gesturebot.interaction.behaviours.face_user`,
under the path guard and the odometry check), drives straight toward (or away from) them
if they stand outside ``recentre_range`` (1.5–4.0 m: where a Kinect tracks skeletons), and
reports a ``recentred`` event (``angle``: the turn, radians; ``distance``: the drive, m; or
a ``reason`` when nobody was seen) before the behaviour's
``behaviour_finished`` / ``behaviour_cancelled``. The controller stays in "behaving" until
then, so nobody can start a command during the turn. Its user is the one who commanded the
behaviour if the tracker still reports them, else the nearest person it reports (a tracker
that lost someone gives them a new id when it finds them again). Without it, odometry drift
and behaviours that do not return exactly to where they started walk users out of the view
over a long session (``scenarios/long_term.yaml``: 69.2 % true positives without it).

``LoopConfig.behaviours = False`` is a dry run: recognised commands are reported and
finished at once, the base never moves (scenarios with ``world.behaviours: false``).

Times are seconds on the caller's clock (``now``); liveness is measured on arrival (the
``now`` at which a frame was handed in), not on the tracker's stamps, and the controller —
which compares stamps — is given ``now`` converted to the tracker's clock
(:meth:`InteractionLoop.tracker_time`), so a tracker whose clock is skewed against the
robot's works the same. numpy only.
"""

from __future__ import annotations

import contextlib
import math
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import TextIO

from ..sensing.skeleton import JOINT_INDEX, SkeletonFrame
from .base import BaseDriver
from .behaviours import BEHAVIOURS, Behaviour, Drive, face_user, make
from .controller import ControllerConfig, Event, InteractionController

__all__ = ["InteractionLoop", "LoopConfig", "path_blocked"]

_TORSO = JOINT_INDEX["torso"]


@dataclass(frozen=True)
class LoopConfig:
    """Timings in seconds.

    ``control_period``: behaviours are stepped this often (10 Hz).
    ``lose_after``: a user the tracker has not reported for this long is lost.
    ``watchdog``: a running behaviour is cancelled when its user (or every skeleton) has
    been unseen this long — a behaviour that keeps its user in view; one marked
    ``turns_away`` (the paper's four: they turn the camera away from the user by design)
    is watched only with ``watch_turning``. ``watch_user``: False watches no behaviour.
    Unwatched, the path guard, the command timeout, the odometry check, faults and
    shutdown still stop the base.

    The path guard (metres, in the sensor frame: x forward from the camera, y left): a
    behaviour is cancelled when anyone the tracker sees has their torso within
    ``personal_space`` of the camera, or — while the base drives forward — less than
    ``path_clearance`` (plus half a second of travel) ahead inside a corridor
    ``corridor`` wide. It sees only people the tracker tracks (a Kinect tracks from about
    0.8 m): it is a second line of defence, not a bumper.

    ``behaviours``: False for a dry run (recognised commands finish at once, the base never
    moves). ``recentre``: turn back to face the user after a behaviour (see the module
    docstring); ``recentre_wait``: how long to wait for them to be seen again;
    ``recentre_settle``: only frames that arrived this long after the base stopped count
    (older ones were taken while it moved), and each move is followed by this long at rest;
    ``recentre_range`` (near, far) m: facing them, if they stand farther than ``far`` (or
    nearer than ``near``) drive straight toward (away from) them to 0.1 m inside it — by at
    most ``recentre_drive`` m (0: never drive). The default, 1.5–4.0 m, is where a Kinect
    tracks skeletons (beyond 4 m the pose detectors start to miss).
    """

    control_period: float = 0.1
    lose_after: float = 0.5
    watchdog: float = 0.5
    watch_user: bool = True
    watch_turning: bool = False
    personal_space: float = 0.45
    path_clearance: float = 0.8
    corridor: float = 0.7
    behaviours: bool = True
    recentre: bool = True
    recentre_wait: float = 8.0
    recentre_settle: float = 0.3
    recentre_range: tuple[float, float] = (1.5, 4.0)
    recentre_drive: float = 1.0
    controller: ControllerConfig = field(default_factory=ControllerConfig)

    def __post_init__(self) -> None:
        for name in ("control_period", "lose_after", "watchdog", "personal_space",
                     "path_clearance", "corridor", "recentre_wait"):  # fmt: skip
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"LoopConfig.{name} must be a positive number, got {value!r}")
        for name in ("recentre_settle", "recentre_drive"):
            s = getattr(self, name)
            if not (isinstance(s, int | float) and math.isfinite(s) and s >= 0):
                raise ValueError(f"LoopConfig.{name} must be a number ≥ 0, got {s!r}")
        near, far = self.recentre_range
        if not (math.isfinite(near) and math.isfinite(far) and 0.2 < near < far - 0.2):
            raise ValueError("LoopConfig.recentre_range must be (near, far) m with "
                             f"0.2 < near < far - 0.2, got {self.recentre_range!r}")  # fmt: skip


def path_blocked(torsos: Iterable[tuple[int, float, float]], v: float,
                 config: LoopConfig) -> str | None:  # fmt: skip
    """The path guard's verdict: why a behaviour must stop now, or None.

    ``torsos``: (user id, x, y) of everyone tracked now, metres in the sensor frame (x
    forward, y left); ``v``: the base's forward speed, m/s. Stop when someone is within
    ``personal_space``, or — driving forward — less than ``path_clearance`` plus half a
    second of travel ahead inside the ``corridor`` (see :class:`LoopConfig`). Checked by
    :class:`InteractionLoop` at every tick of a behaviour and of the turn that re-centres.
    """
    ahead = config.path_clearance + 0.5 * max(v, 0.0)
    for uid, x, y in torsos:
        distance = math.hypot(x, y)
        if distance < config.personal_space:
            return f"user {uid} {distance:.2f} m from the robot"
        if v > 0.01 and 0.0 < x < ahead and abs(y) < config.corridor / 2:
            return f"user {uid} {x:.2f} m ahead, in the path"
    return None


@dataclass
class _Recentring:
    """A behaviour's end, held back while the loop turns to face its user."""

    kind: str  # "finished" or "cancelled": what to report when done
    label: str
    reason: str | None
    since: float  # arrival time from which frames count (the base stopped, plus settle)
    deadline: float  # give up waiting for the user then
    phase: str = "wait"  # wait -> turn -> rest -> drive -> rest -> done
    move: Behaviour | None = None  # the turn, then the drive
    angle: float | None = None
    driven: float | None = None
    rest_until: float = 0.0


class InteractionLoop:
    """The interaction loop of a robot — real, replayed or simulated (see the module
    docstring).

    ``recognizer``: a :class:`~gesturebot.recognition.Recognizer` (bound to a library on
    disk, on a robot); ``driver``: the base (any :class:`~gesturebot.interaction.BaseDriver`;
    ``update(now)``, ``halt()`` and ``has_odometry()`` are called when it has them);
    ``ask(options)``: who names the behaviour of a taught gesture; ``behaviours``: the
    names offered (default: every registered behaviour); ``on_event``: called with each
    event (the ROS node publishes them); ``log``: a text file receiving each event as a
    JSON line.

    Counters for whoever measures the loop: :attr:`frames` handed in, :attr:`path_stops`
    (behaviours the path guard stopped), :attr:`recentred` (turns made to face the user);
    :attr:`lost_in_step`: the user ids noticed lost in the last :meth:`step`.
    """

    def __init__(self, recognizer, driver: BaseDriver, ask: Callable[[list[str]], str | None],
                 behaviours: Sequence[str] | None = None, config: LoopConfig | None = None,
                 on_event: Callable[[Event], None] | None = None,
                 log: TextIO | None = None) -> None:  # fmt: skip
        self.config = config or LoopConfig()
        self.driver = driver
        # the library decides the feature set: record what its templates are made of
        controller = replace(self.config.controller,
                             features=getattr(recognizer, "features", "paper"))  # fmt: skip
        self.controller = InteractionController(
            recognizer, list(behaviours) if behaviours is not None else list(BEHAVIOURS), ask,
            controller, log,
        )  # fmt: skip
        self.on_event = on_event
        self.behaviour: Behaviour | None = None
        self.label: str | None = None
        self._commander: int | None = None  # who commanded the running behaviour
        self._recentring: _Recentring | None = None
        self._next_control = 0.0
        self._seen: dict[int, float] = {}  # user id -> arrival time of the latest frame
        self._lost: set[int] = set()  # users reported lost to the controller
        self._torsos: dict[int, tuple[float, float, float]] = {}  # user -> (arrival, x, y)
        self._last_frame = -math.inf
        self._offsets: deque[float] = deque(maxlen=64)  # arrival − stamp of recent frames
        self.frames = 0
        self.path_stops = 0
        self.recentred = 0
        self.lost_in_step: tuple[int, ...] = ()

    @property
    def recognizer(self):
        return self.controller.recognizer

    @property
    def busy(self) -> bool:
        """Whether a behaviour (or the re-centring after it) is under way."""
        return self.behaviour is not None or self._recentring is not None

    @property
    def idle(self) -> bool:
        """Whether nothing is going on: no behaviour, and the controller waits for a pose."""
        return not self.busy and self.controller.state == "waiting"

    def tracker_time(self, now: float) -> float:
        """``now`` (the caller's clock) on the tracker's clock, which stamps the frames:
        ``now`` minus the smallest arrival − stamp of the last 64 frames (the delivery
        delay's floor), so a tracker whose clock is skewed against the robot's is read
        right. Before any frame: ``now``."""
        return now - min(self._offsets) if self._offsets else now

    def step(self, now: float, frames: Sequence[SkeletonFrame] = ()) -> list[Event]:
        """One tick at time ``now`` (s) with the frames that arrived since the last tick."""
        events: list[Event] = []
        lost: list[int] = []
        for f in frames:
            self._seen[f.user_id] = now
            self._lost.discard(f.user_id)
            torso = f.positions[_TORSO]
            self._torsos[f.user_id] = (now, float(torso[0]), float(torso[1]))
            self._last_frame = now
            self._offsets.append(now - f.stamp)
            self.frames += 1
            events += self._guard(now, lambda f=f: self.controller.feed(f))
        t = self.tracker_time(now)  # what the controller compares with frame stamps
        cfg = self.config
        for uid, seen in list(self._seen.items()):
            if now - seen > cfg.lose_after and uid not in self._lost:
                self._lost.add(uid)
                lost.append(uid)
                events += self._guard(now, lambda uid=uid: self.controller.user_lost(t, uid))
            if now - seen > 2.0 * max(cfg.lose_after, cfg.watchdog):  # long gone: forget
                del self._seen[uid]
                self._lost.discard(uid)
                self._torsos.pop(uid, None)
        self.lost_in_step = tuple(lost)
        events += self._guard(now, lambda: self.controller.tick(t))
        for e in events:
            if e.kind == "behaviour_started":
                events += self._start(now, e.label)
        events += self._control(now)
        update = getattr(self.driver, "update", None)
        if update is not None:
            events += self._guard(now, lambda: update(now) or [])
        self._tell(events)
        return events

    def begin(self, now: float, label: str) -> None:
        """Run behaviour ``label`` from ``now`` as a recognised command would (an operator's
        request, a test) — under the same guards, with the re-centring after it. Raises
        RuntimeError while another behaviour runs and KeyError for an unknown name."""
        if self.busy:
            raise RuntimeError(f"behaviour {self.label!r} is running")
        self.behaviour = make(label)
        self.label = label
        self._commander = None
        self._next_control = now

    def cancel(self, now: float, reason: str) -> list[Event]:
        """Stop the running behaviour (if any) and the base, for ``reason``."""
        events = self._cancel(now, reason) if self.busy else []
        self._halt()
        self._tell(events)
        return events

    def shutdown(self, now: float) -> list[Event]:
        """Stop the base and end what is going on (the node is shutting down)."""
        return self.cancel(now, "shutdown")

    # -- internals -------------------------------------------------------------------------
    def _tell(self, events: list[Event]) -> None:
        if self.on_event is None:
            return
        for e in events:
            with contextlib.suppress(Exception):  # a failing listener must not stop the loop
                self.on_event(e)

    def _guard(self, now: float, fn: Callable[[], list[Event]]) -> list[Event]:
        try:
            return fn()
        except Exception as exc:  # the loop's boundary: report, stop safely, go on
            self._halt()
            self.behaviour = None
            self._recentring = None
            return self.controller.error(self.tracker_time(now), f"{type(exc).__name__}: {exc}")

    def _halt(self) -> None:
        halt = getattr(self.driver, "halt", None)
        with contextlib.suppress(Exception):  # a base that cannot even stop: nothing better
            (halt or self.driver.stop)()

    def _start(self, now: float, label: str | None) -> list[Event]:
        if self.controller.state != "behaving":  # reset meanwhile (an error in this tick)
            return []
        t = self.tracker_time(now)
        if not self.config.behaviours:  # a dry run: done at once, the base never moves
            return self.controller.behaviour_finished(t, str(label))
        has = getattr(self.driver, "has_odometry", None)
        if has is not None and not has():
            return self.controller.behaviour_cancelled(t, str(label), "no odometry from the base")
        try:
            self.behaviour = make(str(label))
        except KeyError as exc:
            return self.controller.behaviour_cancelled(t, str(label), str(exc))
        self.label = label
        self._commander = self.controller.user
        self._next_control = now
        return []

    def _cancel(self, now: float, reason: str) -> list[Event]:
        """End the behaviour (or the re-centring after it) now and report it cancelled."""
        label = self._recentring.label if self._recentring is not None else (self.label or "")
        self.behaviour = None
        self._recentring = None
        self._halt()
        return self.controller.behaviour_cancelled(self.tracker_time(now), label, reason)

    def _end(self, now: float, kind: str, reason: str | None = None) -> list[Event]:
        """The behaviour is over (``kind`` "finished", or "cancelled" by the path guard):
        re-centre first when configured, else report it."""
        label = self.label or ""
        self.behaviour = None
        if self.config.recentre:
            settle = self.config.recentre_settle
            self._recentring = _Recentring(kind, label, reason, now + settle,
                                           now + settle + self.config.recentre_wait)  # fmt: skip
            return []
        return self._report(now, kind, label, reason)

    def _report(self, now: float, kind: str, label: str, reason: str | None) -> list[Event]:
        t = self.tracker_time(now)
        if kind == "finished":
            return self.controller.behaviour_finished(t, label)
        return self.controller.behaviour_cancelled(t, label, reason or "")

    def _in_the_path(self, now: float) -> str | None:
        """Why the path guard stops the base now, or None (see :class:`LoopConfig`)."""
        cfg = self.config
        try:
            v = float(self.driver.odometry().v)
        except Exception:  # no odometry: the odometry check deals with it
            v = 0.0
        fresh = [(uid, x, y) for uid, (seen, x, y) in self._torsos.items()
                 if now - seen <= cfg.lose_after]  # fmt: skip
        return path_blocked(fresh, v, cfg)

    def _face_whom(self, since: float) -> tuple[int, float, float] | None:
        """(user, x, y) of whom to face: the commander if seen since ``since``, else the
        nearest person seen since then; None when nobody was."""
        fresh = {uid: (x, y) for uid, (seen, x, y) in self._torsos.items() if seen >= since}
        if not fresh:
            return None
        uid = self._commander if self._commander in fresh else min(
            fresh, key=lambda u: math.hypot(*fresh[u]))  # fmt: skip
        return uid, *fresh[uid]

    def _distance_of(self, uid: int | None, since: float) -> float | None:
        """Distance (m, camera to torso, in the floor plane) of user ``uid`` from a frame
        that arrived at ``since`` or later; None if there is none."""
        seen = self._torsos.get(uid) if uid is not None else None
        if seen is None or seen[0] < since:
            return None
        return math.hypot(seen[1], seen[2])

    def _recentre(self, now: float) -> list[Event]:
        """One tick of the re-centring after a behaviour (see the module docstring): wait to
        see the user, turn to face them, rest, drive them back into ``recentre_range`` if
        they stand outside it, rest, report."""
        r = self._recentring
        assert r is not None
        cfg = self.config
        t = self.tracker_time(now)
        if r.phase == "wait":
            if now + 1e-9 < r.since:
                return []
            whom = self._face_whom(r.since)
            if whom is None:
                if now < r.deadline:
                    return []
                why = f"nobody seen for {cfg.recentre_wait:g} s: not turned"
                return self._recentred(now, Event("recentred", t, self._commander, label=r.label,
                                                  reason=why))  # fmt: skip
            uid, x, y = whom
            r.phase, r.move, r.angle = "turn", face_user((x, y, 0.0)), math.atan2(y, x)
            self._commander = uid
            self._next_control = now
        if r.phase in ("turn", "drive"):
            has = getattr(self.driver, "has_odometry", None)
            if has is not None and not has():
                return self._cancel(now, "odometry lost")
            blocked = self._in_the_path(now)
            if blocked is not None:  # stop moving; the behaviour itself is over
                self._halt()
                return self._recentred(now, Event("recentred", t, self._commander, label=r.label,
                                                  angle=r.angle,
                                                  reason=f"stopped: {blocked}"))  # fmt: skip
            if now + 1e-9 < self._next_control:
                return []
            self._next_control = max(self._next_control + cfg.control_period, now)
            try:
                going = r.move is not None and r.move.step(self.driver)
            except Exception as exc:
                return self._cancel(now, f"{type(exc).__name__}: {exc}")
            if going:
                return []
            if r.phase == "turn":
                self.recentred += 1
            r.phase = "rest" if r.phase == "turn" else "rested"
            r.rest_until = now + cfg.recentre_settle
        if r.phase in ("rest", "rested") and now + 1e-9 < r.rest_until:
            return []
        if r.phase == "rest":  # facing them: into the range where the sensor tracks best
            seen = self._distance_of(self._commander, r.rest_until - 1e-9)
            near, far = cfg.recentre_range
            gap = 0.0
            if seen is not None and seen > far:  # drive in to 0.1 m inside the range
                gap = seen - (far - 0.1)
            elif seen is not None and seen < near:
                gap = seen - (near + 0.1)
            if gap != 0.0 and cfg.recentre_drive > 0:
                r.driven = max(-cfg.recentre_drive, min(cfg.recentre_drive, gap))
                r.phase, r.move = "drive", Behaviour("recentre", [Drive(r.driven, max_speed=0.2)])
                self._next_control = now
                return []
        return self._recentred(now, Event("recentred", t, self._commander, label=r.label,
                                          angle=r.angle, distance=r.driven))  # fmt: skip

    def _recentred(self, now: float, event: Event) -> list[Event]:
        r = self._recentring
        assert r is not None
        self._recentring = None
        return [*self.controller.note(event), *self._report(now, r.kind, r.label, r.reason)]

    def _control(self, now: float) -> list[Event]:
        if self._recentring is not None:
            return self._recentre(now)
        if self.behaviour is None:
            return []
        cfg = self.config
        if cfg.watch_user and (cfg.watch_turning or not self.behaviour.turns_away):
            user = self.controller.user
            if now - self._last_frame > cfg.watchdog:
                return self._cancel(now, f"no skeleton for {cfg.watchdog:g} s")
            if user is not None and now - self._seen.get(user, -math.inf) > cfg.watchdog:
                return self._cancel(now, f"user {user} lost")
        has = getattr(self.driver, "has_odometry", None)
        if has is not None and not has():
            return self._cancel(now, "odometry lost")
        blocked = self._in_the_path(now)
        if blocked is not None:
            self.path_stops += 1
            self._halt()
            return self._end(now, "cancelled", blocked)
        if now + 1e-9 < self._next_control:
            return []
        self._next_control = max(self._next_control + cfg.control_period, now)
        try:
            going = self.behaviour.step(self.driver)
        except Exception as exc:
            return self._cancel(now, f"{type(exc).__name__}: {exc}")
        if going:
            return []
        return self._end(now, "finished")
