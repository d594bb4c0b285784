"""The robot's base, as the rest of the system sees it: a ``BaseDriver``.

A behaviour commands a forward speed v (m/s) and a turn rate ω (rad/s, counter-clockwise
positive, REP 103) and reads odometry. The simulated TurtleBot
(:class:`gesturebot.sim.SimTurtleBot`) and a real robot's adapter both implement
:class:`BaseDriver`; nothing above it knows which one it drives. numpy only.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

__all__ = ["BaseDriver", "DriveLimits", "Odometry", "VelocityLimiter", "wheel_speeds"]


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
