"""What the robot's ROS 1 and ROS 2 nodes share: ticking the loop safely, the stall
watch, the question's answer, odometry and the events log.

A node (:class:`~gesturebot.hardware.ros1.RosNode`,
:class:`~gesturebot.hardware.ros2.Ros2Node`) mixes in :class:`LoopTicker` and provides
``loop`` (the :class:`~gesturebot.interaction.loop.InteractionLoop`), ``driver`` (its
:class:`~gesturebot.interaction.CommandedBase`), ``config.stall_timeout`` and the methods
``_now()`` (its clock, s), ``_shutting()`` (True once it is stopping), ``_zero(times)`` (a
zero velocity straight to the base), ``_warn(text)`` and ``_after_tick()`` (what follows a
tick: ROS 1 flushes its bag there).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable

from ..interaction.base import Odometry
from ..interaction.controller import Event

__all__ = ["LoopTicker", "answer_of", "odometry_of"]


def answer_of(text: str, options: list[str]) -> tuple[bool, str | None]:
    """A person's answer to the behaviour question: (whether it is an answer, the
    behaviour). A behaviour's name or its number (1-based) picks it; ``0`` or nothing
    discards the gesture (True, None); anything else is no answer (False, None)."""
    answer = text.strip()
    if answer in ("", "0"):
        return True, None
    if answer in options:
        return True, answer
    if answer.isdigit() and 1 <= int(answer) <= len(options):
        return True, options[int(answer) - 1]
    return False, None


def odometry_of(msg) -> Odometry | None:
    """A ``nav_msgs/Odometry`` (ROS 1's or ROS 2's: the same fields) as the base's
    :class:`~gesturebot.interaction.base.Odometry`; None for a message with a non-finite
    pose or velocity (ignored: odometry goes stale and behaviours stop)."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    v, w = msg.twist.twist.linear.x, msg.twist.twist.angular.z
    if not all(math.isfinite(x) for x in (p.x, p.y, yaw, v, w)):
        return None
    return Odometry(msg.header.stamp.to_sec(), p.x, p.y, yaw, v, w)


class LoopTicker:
    """Ticks of the loop, one at a time, that never leave the base moving on an
    exception; the stall watch; skeletons made stale by a question (see the module)."""

    def _init_ticks(self) -> None:
        self.slow_ticks = 0  # ticks that took over 0.1 s
        self.stalls = 0  # ticks the watch had to stop the base for
        self._tick_lock = threading.Lock()
        # the watch's check-and-set of _stalled and the tick's read-and-clear of it, with
        # its end of _ticking, happen under this one: a stall seen as the tick ends is
        # either this tick's (cancelled now) or none (never left set for the next tick)
        self._stall_lock = threading.Lock()
        self._ticking = False
        self._tick_started = 0.0
        self._last_tick = self._now()
        self._stalled = False
        self._asked = False
        self._in_ask = False
        self._discard_until = -math.inf  # tracker time: frames stamped earlier are stale

    def _asking(self, ask: Callable[[list[str]], str | None]):
        """``ask``, marked while it waits (the watch leaves a question alone) and after it
        (the skeletons that arrived meanwhile are stale)."""

        def wrapped(options: list[str]) -> str | None:
            self._in_ask = True
            try:
                return ask(options)
            finally:
                self._in_ask = False
                self._asked = True

        return wrapped

    def tick(self, frames=()) -> list[Event]:
        """One step of the loop with newly assembled frames (none: time passes). Never
        raises."""
        if self._shutting():
            return []
        with self._tick_lock:
            if self._shutting():
                return []
            try:
                return self._tick_locked(list(frames))
            except Exception as exc:  # the loop guards itself; this is the last resort
                self._zero()
                self._warn(f"gesturebot: tick failed: {type(exc).__name__}: {exc}")
                return []

    def _tick_locked(self, frames: list) -> list[Event]:
        now = self._tick_started = self._now()
        self._ticking = True
        try:
            if frames and frames[0].stamp < self._discard_until:
                frames = [f for f in frames if f.stamp >= self._discard_until]
            events = self.loop.step(now, frames)
            end = self._now()
            with self._stall_lock:
                stalled, self._stalled = self._stalled, False
                self._ticking = False
            if stalled:  # the watch stopped the base: the behaviour ends here
                why = f"the loop stalled for {end - now:.2f} s"
                events += self.loop.cancel(end, why)  # unless the tick ended it already
                self._warn(f"gesturebot: {why}; the watch stopped the base")
            if self._asked:  # the loop waited for an answer: skeletons from then are stale
                self._asked = False
                self._discard_until = self.loop.tracker_time(end)
            elif end - now > 0.1:
                self.slow_ticks += 1
                kinds = ", ".join(e.kind for e in events) or "no events"
                self._warn(f"gesturebot: a loop tick took {end - now:.3f} s ({kinds})")
            self._last_tick = end
            self._after_tick()
            return events
        finally:
            self._ticking = False

    def _watch(self) -> None:
        """A tick running for ``stall_timeout`` s while the base may move → a zero velocity
        now, non-zero ones refused (``_stalled``) until that tick has cancelled the
        behaviour. Never raises."""
        try:
            with self._stall_lock:
                busy = self._ticking and not self._in_ask and not self._stalled
                late = self._now() - self._tick_started > self.config.stall_timeout
                stop = busy and late and (self.driver.moving or self.loop.busy)
                if stop:
                    self._stalled = True
                    self.stalls += 1
            if stop:
                self._zero()
        except Exception as exc:
            self._warn(f"gesturebot: watch: {type(exc).__name__}: {exc}")

    def _log_event_line(self, text: str) -> None:
        """``text`` appended to the events log (``self._events_log``), if any; a full
        disk stops the log, never the node."""
        if self._events_log is None:
            return
        try:
            self._events_log.write(text + "\n")
            self._events_log.flush()
        except (OSError, ValueError) as exc:
            self._warn(f"gesturebot: events log stopped: {exc}")
            self._events_log = None

    def _after_tick(self) -> None:  # a node's hook; nothing by default
        pass
