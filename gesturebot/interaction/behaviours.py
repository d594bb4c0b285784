"""Behaviours: what the robot does when it recognises a gesture, closed-loop on odometry.

A behaviour is a sequence of primitive moves, each driven to completion on the base's
odometry (not on time): :class:`Turn` (rotate in place by an angle), :class:`Drive`
(straight by a distance, holding the heading), :class:`Arc` (forward speed and turn rate
until the heading has changed by an angle). The paper's four:

* ``move_right``: turn right 90°, drive 0.5 m, turn left 90° — the robot ends 0.5 m to
  its right, facing as before;
* ``move_left``: the mirror image;
* ``turn_back_and_forth``: turn left 45°, right 90°, left 45°;
* ``rotate_in_circle``: a full circle of 0.4 m radius (0.2 m/s, 0.5 rad/s).

All four turn the camera away from the user (a Kinect sees 57°), so they are marked
``turns_away``: the loop's user watchdog lets them run unseen unless
``LoopConfig.watch_turning`` is set (see docs/interaction.md, "the one loop").

:func:`register` adds a behaviour under a new name. numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from .base import BaseDriver, Odometry

__all__ = ["BEHAVIOURS", "Arc", "Behaviour", "Drive", "Turn", "face_user", "make", "register"]


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


@dataclass
class Turn:
    """Rotate in place by ``angle`` rad (CCW +) to 1° on odometry."""

    angle: float
    max_rate: float = 1.2
    gain: float = 2.5
    _goal: float | None = None

    def step(self, odom: Odometry) -> tuple[float, float] | None:
        if self._goal is None:
            self._goal = odom.theta + self.angle
        err = _wrap(self._goal - odom.theta)
        if abs(err) < math.radians(1.0):
            # at the goal: brake and end once still. Commanding the dead band's minimum
            # rate here instead would overshoot the 2° window and hunt around the goal
            return None if abs(odom.omega) < 0.1 else (0.0, 0.0)
        rate = max(-self.max_rate, min(self.max_rate, self.gain * err))
        if abs(rate) < 0.15:
            rate = math.copysign(0.15, err)  # overcome the ramp's dead band near the goal
        return 0.0, rate


@dataclass
class Drive:
    """Drive straight by ``distance`` m (negative: backwards) to 1 cm, holding the heading."""

    distance: float
    max_speed: float = 0.3
    gain: float = 1.5
    _start: tuple[float, float, float] | None = None

    def step(self, odom: Odometry) -> tuple[float, float] | None:
        if self._start is None:
            self._start = (odom.x, odom.y, odom.theta)
        x0, y0, th0 = self._start
        along = (odom.x - x0) * math.cos(th0) + (odom.y - y0) * math.sin(th0)
        err = self.distance - along
        if abs(err) < 0.01 and abs(odom.v) < 0.05:
            return None
        v = max(-self.max_speed, min(self.max_speed, self.gain * err))
        if abs(v) < 0.04:
            v = math.copysign(0.04, err)
        return v, 2.0 * _wrap(th0 - odom.theta)


@dataclass
class Arc:
    """Drive at ``speed`` m/s turning at ``rate`` rad/s until the heading has turned by
    ``angle`` rad (accumulated on odometry, so a full circle is 2π)."""

    speed: float
    rate: float
    angle: float
    _turned: float = 0.0
    _last: float | None = None

    def step(self, odom: Odometry) -> tuple[float, float] | None:
        if self._last is not None:
            self._turned += _wrap(odom.theta - self._last)
        self._last = odom.theta
        if abs(self._turned) >= abs(self.angle) - math.radians(1.0):
            return None
        return self.speed, math.copysign(abs(self.rate), self.angle)


class Behaviour:
    """A named sequence of primitives, run on a :class:`~gesturebot.interaction.BaseDriver`
    by calling :meth:`step` at the control rate until it returns False."""

    def __init__(self, name: str, moves: list, timeout: float = 40.0,
                 turns_away: bool = False) -> None:  # fmt: skip
        self.name = name
        self.moves = list(moves)
        self.timeout = timeout
        #: the behaviour turns the camera away from its user by design (the paper's four
        #: do): the loop's user watchdog lets it run unseen unless told to watch it too
        self.turns_away = bool(turns_away)
        self._i = 0
        self._started: float | None = None
        self.timed_out = False

    @property
    def done(self) -> bool:
        return self._i >= len(self.moves)

    def step(self, driver: BaseDriver) -> bool:
        """One control step: command the driver; False when finished (then stopped)."""
        odom = driver.odometry()
        if self._started is None:
            self._started = odom.stamp
        if odom.stamp - self._started > self.timeout:
            self.timed_out = True
            self._i = len(self.moves)
        while not self.done:
            cmd = self.moves[self._i].step(odom)
            if cmd is not None:
                driver.command(*cmd)
                return True
            self._i += 1
        driver.stop()
        return False


BEHAVIOURS: dict[str, Callable[[], Behaviour]] = {
    "move_right": lambda: Behaviour("move_right", [Turn(-math.pi / 2), Drive(0.5),
                                                   Turn(math.pi / 2)], turns_away=True),
    "move_left": lambda: Behaviour("move_left", [Turn(math.pi / 2), Drive(0.5),
                                                 Turn(-math.pi / 2)], turns_away=True),
    "turn_back_and_forth": lambda: Behaviour("turn_back_and_forth",
                                             [Turn(math.pi / 4), Turn(-math.pi / 2),
                                              Turn(math.pi / 4)], turns_away=True),
    "rotate_in_circle": lambda: Behaviour("rotate_in_circle", [Arc(0.2, 0.5, 2 * math.pi)],
                                          turns_away=True),
}  # fmt: skip


def face_user(torso_in_sensor) -> Behaviour:
    """Turn toward a user whose torso is at ``torso_in_sensor`` (3,) m in the sensor frame
    (the robot re-centres its user after a behaviour, so that odometry drift never walks
    them out of the camera's view)."""
    bearing = math.atan2(float(torso_in_sensor[1]), float(torso_in_sensor[0]))
    return Behaviour("face_user", [Turn(bearing, max_rate=0.6)] if abs(bearing) > 0.03 else [])


def register(name: str, factory: Callable[[], Behaviour]) -> None:
    """Add a behaviour; ``factory()`` makes a fresh one each time it is run."""
    if not (isinstance(name, str) and name):
        raise ValueError("a behaviour needs a non-empty name")
    if name in BEHAVIOURS:
        raise ValueError(f"behaviour {name!r} exists already")
    BEHAVIOURS[name] = factory


def make(name: str) -> Behaviour:
    """A fresh behaviour ``name``; unknown names raise KeyError listing the known ones."""
    try:
        return BEHAVIOURS[name]()
    except KeyError:
        raise KeyError(f"unknown behaviour {name!r}; known: {', '.join(BEHAVIOURS)}") from None
