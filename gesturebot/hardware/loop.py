"""The robot's loop without ROS: skeleton frames in, base commands out.

:class:`LiveLoop` is what the ROS node (:mod:`gesturebot.hardware.ros1`) and
``gesturebot replay`` run, tick by tick: it hands every frame to the
:class:`~gesturebot.interaction.InteractionController` (the same controller, recogniser and
behaviours as in simulation), notices users the tracker stopped reporting, steps the
running behaviour at the control rate, and stops the base when it must:

* **watchdog** — while a behaviour runs, if the user who commanded it has not been seen
  for ``watchdog`` s (or no skeleton at all has arrived for that long), the behaviour is
  cancelled and the base halted at once (event ``behaviour_cancelled`` with the reason);
* **odometry lost** — a behaviour is closed-loop on odometry; without it, it is cancelled;
* **faults** — anything raised by the recogniser or the controller (a full disk under the
  gesture library, say) becomes an ``error`` event, anything raised by a behaviour or the
  base a ``behaviour_cancelled`` with the exception as its reason; both halt the base,
  never crash the loop. A failing ``on_event`` listener is ignored.

:class:`CommandedBase` is a :class:`~gesturebot.interaction.BaseDriver` for bases driven by
velocity messages: it ramps toward the last command at the acceleration limits, sends each
step through a callable (the ROS node's ``Twist`` publisher), stops by itself when commands
stop coming (``command_timeout``), and dead-reckons odometry when the base reports none.

Times are seconds on the caller's clock (``now``); liveness is measured on arrival (the
``now`` at which a frame was handed in), not on the tracker's stamps, and the controller —
which compares stamps — is given ``now`` converted to the tracker's clock
(:meth:`LiveLoop.tracker_time`), so a tracker whose clock is skewed against the robot's
works the same. numpy only.
"""

from __future__ import annotations

import contextlib
import math
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import TextIO

from ..interaction.base import BaseDriver, DriveLimits, Odometry, VelocityLimiter
from ..interaction.behaviours import BEHAVIOURS, Behaviour, make
from ..interaction.controller import ControllerConfig, Event, InteractionController
from ..sensing.skeleton import JOINT_INDEX, SkeletonFrame

__all__ = ["CommandedBase", "LiveLoop", "LoopConfig", "path_blocked"]

_TORSO = JOINT_INDEX["torso"]


@dataclass(frozen=True)
class LoopConfig:
    """Timings in seconds.

    ``control_period``: behaviours are stepped this often (10 Hz, as in simulation).
    ``lose_after``: a user the tracker has not reported for this long is lost.
    ``watchdog``: a running behaviour is cancelled when its user (or every skeleton) has
    been unseen this long. ``watch_user``: False lets behaviours finish without seeing the
    user (behaviours that turn the camera away from them, on open floor); the command
    timeout, the odometry check, faults and shutdown still stop the base.

    The path guard (metres, in the sensor frame: x forward from the camera, y left): a
    behaviour is cancelled when anyone the tracker sees has their torso within
    ``personal_space`` of the camera, or — while the base drives forward — less than
    ``path_clearance`` (plus half a second of travel) ahead inside a corridor
    ``corridor`` wide. It sees only people the tracker tracks (a Kinect tracks from about
    0.8 m): it is a second line of defence, not a bumper.
    """

    control_period: float = 0.1
    lose_after: float = 0.5
    watchdog: float = 0.5
    watch_user: bool = True
    personal_space: float = 0.45
    path_clearance: float = 0.8
    corridor: float = 0.7
    controller: ControllerConfig = field(default_factory=ControllerConfig)

    def __post_init__(self) -> None:
        for name in ("control_period", "lose_after", "watchdog", "personal_space",
                     "path_clearance", "corridor"):  # fmt: skip
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"LoopConfig.{name} must be a positive number of seconds, "
                                 f"got {value!r}")  # fmt: skip


def path_blocked(torsos: Iterable[tuple[int, float, float]], v: float,
                 config: LoopConfig) -> str | None:  # fmt: skip
    """The path guard's verdict: why a behaviour must stop now, or None.

    ``torsos``: (user id, x, y) of everyone tracked now, metres in the sensor frame (x
    forward, y left); ``v``: the base's forward speed, m/s. Stop when someone is within
    ``personal_space``, or — driving forward — less than ``path_clearance`` plus half a
    second of travel ahead inside the ``corridor`` (see :class:`LoopConfig`). Shared by
    :class:`LiveLoop` and the simulated studies.
    """
    ahead = config.path_clearance + 0.5 * max(v, 0.0)
    for uid, x, y in torsos:
        distance = math.hypot(x, y)
        if distance < config.personal_space:
            return f"user {uid} {distance:.2f} m from the robot"
        if v > 0.01 and 0.0 < x < ahead and abs(y) < config.corridor / 2:
            return f"user {uid} {x:.2f} m ahead, in the path"
    return None


class CommandedBase(BaseDriver):
    """A base driven by velocity messages (a ROS ``Twist`` topic, or nothing at all).

    Parameters
    ----------
    send : callable (v, omega) -> None
        Sends one velocity (m/s, rad/s); called by :meth:`update` at the caller's rate
        while the base moves, then for ``linger`` s of zeros so the base hears the stop,
        then no more (other inputs of a velocity multiplexer are not blocked).
    clock : callable () -> float
        Seconds.
    limits : DriveLimits
        Commands are clamped to the speeds and ramped at the accelerations.
    odometry_source : callable () -> Odometry | None, optional
        The base's own odometry (None: none fresh). Without a source, odometry is
        dead-reckoned from the velocities sent (open loop: for replays and tests).
    command_timeout : float
        Seconds: a command not renewed for this long decays to a stop (a stalled caller
        never leaves the base running).
    linger : float
        Seconds of zeros sent after the base has stopped.
    max_step : float
        Seconds: the longest interval one :meth:`update` ramps over. After a late update
        the velocity changes by at most ``max_step`` × the acceleration limit — slower
        than allowed, never faster.
    """

    def __init__(self, send: Callable[[float, float], None], clock: Callable[[], float],
                 limits: DriveLimits | None = None,
                 odometry_source: Callable[[], Odometry | None] | None = None,
                 command_timeout: float = 0.5, linger: float = 0.3,
                 max_step: float = 0.1) -> None:  # fmt: skip
        self.limits = limits or DriveLimits()
        self._send = send
        self._clock = clock
        self._source = odometry_source
        self._limiter = VelocityLimiter(self.limits)
        self.command_timeout = float(command_timeout)
        self.linger = float(linger)
        self.max_step = float(max_step)
        self._target = (0.0, 0.0)
        self._commanded_at = -math.inf
        self._last_update: float | None = None
        self._zeros_until = -math.inf
        self._pose = (0.0, 0.0, 0.0)
        self._sent = (0.0, 0.0)  # the velocity in force since the last update
        self.timeouts = 0  # commands that decayed because nobody renewed them
        self.sent: list[tuple[float, float, float]] | None = None  # (t, v, ω) if recording

    # -- BaseDriver ------------------------------------------------------------------------
    def command(self, v: float, omega: float) -> None:
        self._target = self._limiter.target(v, omega)
        self._commanded_at = self._clock()

    def halt(self) -> None:
        """Stop now: zero is sent at once, without the deceleration ramp (a safety stop;
        the base's own controller brakes)."""
        now = self._clock()
        self._integrate(now)
        self._target = (0.0, 0.0)
        self._limiter.v = self._limiter.omega = 0.0
        self._sent = (0.0, 0.0)
        self._emit(now, 0.0, 0.0)
        self._zeros_until = now + self.linger

    def odometry(self) -> Odometry:
        if self._source is not None:
            odom = self._source()
            if odom is None:
                raise RuntimeError("no odometry from the base")
            return odom
        x, y, th = self._pose
        return Odometry(self._clock(), x, y, th, self._limiter.v, self._limiter.omega)

    def has_odometry(self) -> bool:
        """Whether :meth:`odometry` can answer now."""
        return self._source is None or self._source() is not None

    # -- the caller's tick -----------------------------------------------------------------
    @property
    def moving(self) -> bool:
        """Whether a velocity other than zero is commanded or still being ramped down."""
        return self._target != (0.0, 0.0) or self._limiter.v != 0.0 or self._limiter.omega != 0.0

    def update(self, now: float | None = None) -> None:
        """Advance the ramp to ``now`` and send the velocity (call at 10–50 Hz)."""
        now = self._clock() if now is None else now
        dt = min(self._integrate(now), self.max_step)  # the ramp: max_step at most at once
        if self._target != (0.0, 0.0) and now - self._commanded_at > self.command_timeout:
            self._target = (0.0, 0.0)
            self.timeouts += 1
        was_moving = self._limiter.v != 0.0 or self._limiter.omega != 0.0
        v, w = self._limiter.step(*self._target, dt)
        if abs(v) < 1e-9 and abs(w) < 1e-9 and self._target == (0.0, 0.0):
            v = w = self._limiter.v = self._limiter.omega = 0.0
        self._sent = (v, w)
        if v != 0.0 or w != 0.0:
            self._emit(now, v, w)
            self._zeros_until = now + self.linger
        elif was_moving or now <= self._zeros_until:
            if was_moving:
                self._zeros_until = now + self.linger
            self._emit(now, 0.0, 0.0)

    def _integrate(self, now: float) -> float:
        """Dead reckoning up to ``now``: the velocity sent last held since the last update
        (midpoint heading, over the real elapsed time). Returns that time."""
        elapsed = 0.0 if self._last_update is None else max(now - self._last_update, 0.0)
        self._last_update = now
        v, w = self._sent
        x, y, th = self._pose
        mid = th + 0.5 * w * elapsed
        end = th + w * elapsed
        self._pose = (x + v * elapsed * math.cos(mid), y + v * elapsed * math.sin(mid),
                      math.atan2(math.sin(end), math.cos(end)))  # fmt: skip
        return elapsed

    def _emit(self, now: float, v: float, w: float) -> None:
        if self.sent is not None:
            self.sent.append((now, v, w))
        self._send(v, w)


class LiveLoop:
    """The interaction loop on a real (or replayed) robot.

    ``recognizer``: a :class:`~gesturebot.recognition.Recognizer` (bound to a library on
    disk, usually); ``driver``: the base (a :class:`CommandedBase`, or any
    :class:`~gesturebot.interaction.BaseDriver`; ``update(now)`` and ``halt()`` are called
    when it has them); ``ask(options)``: who names the behaviour of a taught gesture;
    ``behaviours``: the names offered (default: every registered behaviour);
    ``on_event``: called with each event (the ROS node publishes them); ``log``: a text
    file receiving each event as a JSON line.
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
        self._next_control = 0.0
        self._seen: dict[int, float] = {}  # user id -> arrival time of the latest frame
        self._lost: set[int] = set()  # users reported lost to the controller
        self._torsos: dict[int, tuple[float, float, float]] = {}  # user -> (arrival, x, y)
        self._last_frame = -math.inf
        self._offsets: deque[float] = deque(maxlen=64)  # arrival − stamp of recent frames
        self.frames = 0

    @property
    def recognizer(self):
        return self.controller.recognizer

    def tracker_time(self, now: float) -> float:
        """``now`` (the caller's clock) on the tracker's clock, which stamps the frames:
        ``now`` minus the smallest arrival − stamp of the last 64 frames (the delivery
        delay's floor), so a tracker whose clock is skewed against the robot's is read
        right. Before any frame: ``now``."""
        return now - min(self._offsets) if self._offsets else now

    def step(self, now: float, frames: Sequence[SkeletonFrame] = ()) -> list[Event]:
        """One tick at time ``now`` (s) with the frames that arrived since the last tick."""
        events: list[Event] = []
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
                events += self._guard(now, lambda uid=uid: self.controller.user_lost(t, uid))
            if now - seen > 2.0 * max(cfg.lose_after, cfg.watchdog):  # long gone: forget
                del self._seen[uid]
                self._lost.discard(uid)
                self._torsos.pop(uid, None)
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

    def cancel(self, now: float, reason: str) -> list[Event]:
        """Stop the running behaviour (if any) and the base, for ``reason``."""
        events = self._cancel(now, reason) if self.behaviour is not None else []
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
            return self.controller.error(self.tracker_time(now), f"{type(exc).__name__}: {exc}")

    def _halt(self) -> None:
        halt = getattr(self.driver, "halt", None)
        with contextlib.suppress(Exception):  # a base that cannot even stop: nothing better
            (halt or self.driver.stop)()

    def _start(self, now: float, label: str | None) -> list[Event]:
        if self.controller.state != "behaving":  # reset meanwhile (an error in this tick)
            return []
        t = self.tracker_time(now)
        has = getattr(self.driver, "has_odometry", None)
        if has is not None and not has():
            return self.controller.behaviour_cancelled(t, str(label), "no odometry from the base")
        try:
            self.behaviour = make(str(label))
        except KeyError as exc:
            return self.controller.behaviour_cancelled(t, str(label), str(exc))
        self.label = label
        self._next_control = now
        return []

    def _cancel(self, now: float, reason: str) -> list[Event]:
        label = self.label or ""
        self.behaviour = None
        self._halt()
        return self.controller.behaviour_cancelled(self.tracker_time(now), label, reason)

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

    def _control(self, now: float) -> list[Event]:
        if self.behaviour is None:
            return []
        cfg = self.config
        if cfg.watch_user:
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
            return self._cancel(now, blocked)
        if now + 1e-9 < self._next_control:
            return []
        self._next_control = max(self._next_control + cfg.control_period, now)
        label = self.label or ""
        try:
            going = self.behaviour.step(self.driver)
        except Exception as exc:
            return self._cancel(now, f"{type(exc).__name__}: {exc}")
        if going:
            return []
        self.behaviour = None
        return self.controller.behaviour_finished(self.tracker_time(now), label)
