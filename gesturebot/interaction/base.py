"""The robot's base, as the rest of the system sees it: a ``BaseDriver``.

A behaviour commands a forward speed v (m/s) and a turn rate ω (rad/s, counter-clockwise
positive, REP 103) and reads odometry. The simulated TurtleBot
(:class:`gesturebot.sim.SimTurtleBot`) and a real robot's adapter both implement
:class:`BaseDriver`; nothing above it knows which one it drives. numpy only.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

__all__ = [
    "BaseDriver",
    "CommandedBase",
    "DriveLimits",
    "Odometry",
    "VelocityLimiter",
    "wheel_speeds",
]


@dataclass(frozen=True, slots=True)
class DriveLimits:
    """Speed and acceleration limits of a differential-drive base.

    The defaults are the Kobuki's (TurtleBot 2): 0.7 m/s and 180°/s at most, and the
    acceleration limits of the TurtleBot's velocity smoother (turtlebot_bringup's
    ``yocs_velocity_smoother``: 1.0 m/s², 2.0 rad/s²; deceleration the same).
    """

    max_speed: float = 0.7  # m/s
    max_turn_rate: float = math.pi  # rad/s
    max_accel: float = 1.0  # m/s²
    max_turn_accel: float = 2.0  # rad/s²

    def __post_init__(self) -> None:
        for name in ("max_speed", "max_turn_rate", "max_accel", "max_turn_accel"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"DriveLimits.{name} must be a positive number, got {value!r}")


@dataclass(frozen=True, slots=True)
class Odometry:
    """The base's own estimate of its motion, in its odometry frame.

    ``x``, ``y`` (m) and ``theta`` (rad, wrapped to (−π, π]) are the pose relative to where
    odometry started; ``v`` (m/s) and ``omega`` (rad/s) the current velocity estimate;
    ``stamp`` the time (s) of the estimate.
    """

    stamp: float
    x: float
    y: float
    theta: float
    v: float
    omega: float


def wheel_speeds(v: float, omega: float, wheel_radius: float, wheel_separation: float):
    """Wheel angular velocities (left, right) in rad/s for body velocity (v, ω)."""
    half = 0.5 * wheel_separation
    return (v - omega * half) / wheel_radius, (v + omega * half) / wheel_radius


class VelocityLimiter:
    """Clamps a commanded (v, ω) to the limits and ramps toward it at the acceleration
    limits: what the Kobuki's firmware and velocity smoother do to a ``cmd_vel``."""

    def __init__(self, limits: DriveLimits) -> None:
        self.limits = limits
        self.v = 0.0
        self.omega = 0.0

    def target(self, v: float, omega: float) -> tuple[float, float]:
        """The commanded velocity clamped to the speed limits; non-finite → ValueError."""
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise ValueError(f"velocity command must be finite, got v={v!r}, omega={omega!r}")
        lim = self.limits
        return (min(max(v, -lim.max_speed), lim.max_speed),
                min(max(omega, -lim.max_turn_rate), lim.max_turn_rate))  # fmt: skip

    def step(self, v_target: float, omega_target: float, dt: float) -> tuple[float, float]:
        """Advance dt seconds toward the (clamped) target; returns the new (v, ω)."""
        lim = self.limits
        dv = lim.max_accel * dt
        dw = lim.max_turn_accel * dt
        self.v += min(max(v_target - self.v, -dv), dv)
        self.omega += min(max(omega_target - self.omega, -dw), dw)
        return self.v, self.omega


class BaseDriver(ABC):
    """A differential-drive base: take (v, ω), stop, report odometry.

    Implementations clamp commands to :attr:`limits` and ramp at its acceleration limits;
    a command holds until the next one (or until the implementation's command timeout,
    if it has one).
    """

    limits: DriveLimits

    @abstractmethod
    def command(self, v: float, omega: float) -> None:
        """Drive at forward speed ``v`` (m/s) and turn rate ``omega`` (rad/s, CCW +)."""

    def stop(self) -> None:
        """Come to a halt (at the deceleration limits)."""
        self.command(0.0, 0.0)

    @abstractmethod
    def odometry(self) -> Odometry:
        """The latest odometry estimate."""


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
