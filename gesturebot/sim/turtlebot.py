"""The simulated TurtleBot 2: a Kobuki base driven through its wheels, with odometry.

``command(v, ω)`` is clamped to the Kobuki's limits and ramped at its acceleration limits
(:class:`~gesturebot.interaction.VelocityLimiter`); the ramped (v, ω) becomes left and right
wheel speeds, which PyBullet's velocity motors drive; the base moves by wheel-ground
friction, so it can slip. The base's loop runs at 50 Hz, as the Kobuki's does: each
tick reads the encoders, integrates odometry, and sets new wheel speeds. Odometry is
integrated from the wheel encoders only, as the
Kobuki's driver does without its gyro: encoder ticks (2578.33 per wheel turn) and a
per-wheel radius error (:class:`OdometryNoise`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..interaction.base import BaseDriver, DriveLimits, Odometry, VelocityLimiter, wheel_speeds

if TYPE_CHECKING:
    from .world import World

__all__ = ["OdometryNoise", "SimTurtleBot"]

WHEEL_RADIUS = 0.035  # m
WHEEL_SEPARATION = 0.230  # m
TICKS_PER_TURN = 2578.33  # Kobuki encoder ticks per wheel revolution
WHEEL_TORQUE = 1.5  # N·m, more than the ramps ever ask for (≈ 0.1 N·m)
CONTROL_HZ = 50.0  # the Kobuki's control and odometry rate
_SETTLE_S = 0.1  # s a parked base must be still for (24 physics steps at 240 Hz)
# A stopped base whose speeds stay below these for _SETTLE_S is still. PyBullet's solver (10
# iterations) does not hold the wheels' zero-velocity motors exactly: after a turn a
# stopped base creeps at about 0.4 mm/s (wheels 0.03 rad/s) at 240 Hz and 0.9 mm/s (0.06)
# at 120 Hz, where a stopped Kobuki stands; the thresholds of a base that has moved sit
# above that creep. A base that has never moved keeps the tighter ones its settling on the
# ground was measured with (0.16 mm/s of creep at most), so that the recordings of dry runs,
# where the base never moves, stay bit for bit what they were (docs/simulation.md)
_STILL_SPEED = 3e-3  # m/s and rad/s, a base that has moved
_STILL_WHEEL = 0.15  # rad/s (5 mm/s at the rim), a base that has moved
_SETTLING_SPEED = 1e-3  # m/s and rad/s, a base that has never moved
_SETTLING_WHEEL = 2e-2  # rad/s (0.7 mm/s at the rim), a base that has never moved


@dataclass(frozen=True, slots=True)
class OdometryNoise:
    """Wheel-odometry error model.

    ``ticks_per_turn``: encoder resolution (None: exact wheel angles).
    ``scale_sigma``: each wheel's effective radius differs from the nominal 35 mm by a
    relative error drawn once per robot from N(0, scale_sigma²) — tyre wear, load,
    calibration — so odometry drifts in proportion to the distance driven, and a
    difference between the wheels curves the estimated path (the dominant, systematic
    errors of wheel odometry; Borenstein & Feng, "Measurement and correction of
    systematic odometry errors in mobile robots", IEEE T-RA 1996). 0 disables it.
    Slip is not modelled here: PyBullet's wheels can slip by themselves.
    """

    ticks_per_turn: float | None = TICKS_PER_TURN
    scale_sigma: float = 0.005

    def __post_init__(self) -> None:
        if self.ticks_per_turn is not None and not (
            math.isfinite(self.ticks_per_turn) and self.ticks_per_turn > 0
        ):
            raise ValueError(f"ticks_per_turn must be > 0 or None, got {self.ticks_per_turn!r}")
        if not (math.isfinite(self.scale_sigma) and 0 <= self.scale_sigma < 0.2):
            raise ValueError(f"scale_sigma must be in [0, 0.2), got {self.scale_sigma!r}")

    @classmethod
    def ideal(cls) -> OdometryNoise:
        """Exact wheel angles, exact radii."""
        return cls(ticks_per_turn=None, scale_sigma=0.0)


class SimTurtleBot(BaseDriver):
    """A TurtleBot 2 in a :class:`~gesturebot.sim.World` (create it with
    :meth:`World.add_turtlebot`)."""

    def __init__(
        self,
        world: World,
        body: int,
        limits: DriveLimits,
        noise: OdometryNoise,
        rng: np.random.Generator,
        command_timeout: float | None,
    ) -> None:
        self.world = world
        self.body = body
        self.limits = limits
        self.noise = noise
        self._rng = rng
        self._p = world.p
        cid = world.client
        names = {}
        for j in range(self._p.getNumJoints(body, physicsClientId=cid)):
            info = self._p.getJointInfo(body, j, physicsClientId=cid)
            names[info[1].decode()] = j
            names[info[12].decode()] = j  # link name → the index of the link (= its joint)
        self._wheels = [names["wheel_left_joint"], names["wheel_right_joint"]]
        self.camera_link = names["camera_link"]
        if command_timeout is not None and not (command_timeout > 0):
            raise ValueError(f"command_timeout must be > 0 s or None, got {command_timeout!r}")
        self.command_timeout = command_timeout
        self._limiter = VelocityLimiter(limits)
        self._target = (0.0, 0.0)
        self._last_command = -math.inf
        # odometry state
        e = rng.standard_normal(2) * noise.scale_sigma
        #: the radius odometry assumes / the true radius, per wheel (drawn once)
        self._scale = (1.0 + float(e[0]), 1.0 + float(e[1]))
        self._angles = self._wheel_angles()
        self._ticks = self._quantise(self._angles)
        self._x = self._y = self._theta = 0.0
        # velocities over the last three control periods (60 ms)
        self._recent: deque[tuple[float, float, float]] = deque(maxlen=3)
        self._next_control = world.time
        self._last_control: float | None = None
        self._motors_set = False
        self._still = 0  # physics steps the parked base has been still for (_at_rest)
        self._moved = False  # the motors have been driven (then the looser thresholds)
        self._settle_steps = max(1, round(_SETTLE_S * world.physics_hz))
        self._odom = Odometry(world.time, 0.0, 0.0, 0.0, 0.0, 0.0)

    # -- BaseDriver -------------------------------------------------------------------
    def command(self, v: float, omega: float) -> None:
        self._target = self._limiter.target(float(v), float(omega))
        self._last_command = self.world.time

    def odometry(self) -> Odometry:
        return self._odom

    # -- ground truth (the simulator knows; a real robot does not) --------------------
    def true_pose(self) -> tuple[float, float, float]:
        """(x, y, yaw) of base_link in the world frame (m, m, rad)."""
        pos, orn = self._p.getBasePositionAndOrientation(
            self.body, physicsClientId=self.world.client
        )
        yaw = self._p.getEulerFromQuaternion(orn)[2]
        return pos[0], pos[1], yaw

    def true_velocity(self) -> tuple[float, float]:
        """(forward speed m/s, yaw rate rad/s) of the base in the world."""
        lin, ang = self._p.getBaseVelocity(self.body, physicsClientId=self.world.client)
        yaw = self.true_pose()[2]
        return lin[0] * math.cos(yaw) + lin[1] * math.sin(yaw), ang[2]

    def ramped_command(self) -> tuple[float, float]:
        """The (v, ω) the wheels are being driven at now (after limits and ramps)."""
        return self._limiter.v, self._limiter.omega

    def camera_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """camera_link in the world: position (3,) m and rotation matrix (3, 3), whose
        columns are the sensor's x (optical axis), y and z axes."""
        state = self._p.getLinkState(self.body, self.camera_link, computeForwardKinematics=True,
                                     physicsClientId=self.world.client)  # fmt: skip
        rot = np.array(self._p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        return np.array(state[4]), rot

    def _driven_target(self, now: float) -> tuple[float, float]:
        """The (v, ω) the base drives toward at ``now``: the last command, or zero once it
        is older than ``command_timeout`` (like the Kobuki: no fresh command, stop)."""
        if self.command_timeout is not None and now - self._last_command > self.command_timeout:
            return (0.0, 0.0)
        return self._target

    def _at_rest(self) -> bool:
        """Whether the base is parked: no command to move, the wheels' motors set to zero
        and the base and wheels still (below ``_STILL_SPEED`` m/s and rad/s, wheels below
        ``_STILL_WHEEL`` rad/s; ``_SETTLING_*`` until the base first moves) for the last
        ``_SETTLE_S`` seconds of physics steps. Then a physics step changes nothing that
        matters and the World may skip it (:attr:`World.skip_at_rest`)."""
        if self._driven_target(self.world.time) != (0.0, 0.0) or self._moving():
            self._still = 0
            return False
        if not self._motors_set:
            return False
        if self._still < self._settle_steps:
            p, cid = self._p, self.world.client
            lin, ang = p.getBaseVelocity(self.body, physicsClientId=cid)
            wheels = p.getJointStates(self.body, self._wheels, physicsClientId=cid)
            # PyBullet lets a stopped base creep (see _STILL_SPEED); a parked Kobuki does
            # not: below these, still
            speed, wheel = ((_STILL_SPEED, _STILL_WHEEL) if self._moved
                            else (_SETTLING_SPEED, _SETTLING_WHEEL))  # fmt: skip
            still = (max(map(abs, (*lin, *ang))) < speed
                     and max(abs(wheels[0][1]), abs(wheels[1][1])) < wheel)  # fmt: skip
            self._still = self._still + 1 if still else 0
        return self._still >= self._settle_steps

    def _moving(self) -> bool:
        """Whether the ramped command is not zero: then :meth:`_at_rest` answers False
        until the next control tick (the only time it changes), with no effect but
        setting ``_still`` to 0 (which World.run does when it takes the steps)."""
        return self._limiter.v != 0.0 or self._limiter.omega != 0.0

    def _parked(self) -> bool:
        """Whether :meth:`_at_rest` answers True until the next control tick, with no
        effect: its own tests, once settled (an expired command timeout stays expired)."""
        return self._still >= self._settle_steps and self._motors_set and not self._moving() and (
            self._driven_target(self.world.time) == (0.0, 0.0))  # fmt: skip

    # -- called by the World before each physics step ----------------------------------
    def _before_step(self, dt: float) -> None:
        """The base's control loop, at CONTROL_HZ like the Kobuki's: read the encoders and
        integrate odometry, then ramp toward the command and set the wheel motors."""
        now = self.world.time
        if now < self._next_control - 1e-9:
            return
        self._next_control += 1.0 / CONTROL_HZ
        # ticks fall on physics steps, so periods vary by a step (4 or 5 at 240 Hz, 2 or 3
        # at 120 Hz)
        period = now - self._last_control if self._last_control is not None else 1.0 / CONTROL_HZ
        self._last_control = now
        self._integrate_odometry(now, period)
        target = self._driven_target(now)
        before = (self._limiter.v, self._limiter.omega)
        v, omega = self._limiter.step(target[0], target[1], period)
        if (v, omega) != before or not self._motors_set:
            # the ramp starts at zero: its first non-zero output always lands here
            self._moved = self._moved or (v, omega) != (0.0, 0.0)
            left, right = wheel_speeds(v, omega, WHEEL_RADIUS, WHEEL_SEPARATION)
            self._p.setJointMotorControlArray(
                self.body, self._wheels, self._p.VELOCITY_CONTROL,
                targetVelocities=[left, right], forces=[WHEEL_TORQUE, WHEEL_TORQUE],
                physicsClientId=self.world.client,
            )  # fmt: skip
            self._motors_set = True

    def _integrate_odometry(self, now: float, period: float) -> None:
        ticks = self._quantise(self._wheel_angles())
        d_left = (ticks[0] - self._ticks[0]) * WHEEL_RADIUS * self._scale[0]
        d_right = (ticks[1] - self._ticks[1]) * WHEEL_RADIUS * self._scale[1]
        self._ticks = ticks
        ds = 0.5 * (d_left + d_right)
        dth = (d_right - d_left) / WHEEL_SEPARATION
        mid = self._theta + 0.5 * dth
        self._x += ds * math.cos(mid)
        self._y += ds * math.sin(mid)
        self._theta = math.atan2(math.sin(self._theta + dth), math.cos(self._theta + dth))
        self._recent.append((ds, dth, period))
        span = sum(r[2] for r in self._recent)
        v = sum(r[0] for r in self._recent) / span
        w = sum(r[1] for r in self._recent) / span
        self._odom = Odometry(now, self._x, self._y, self._theta, v, w)

    def _wheel_angles(self) -> tuple[float, float]:
        states = self._p.getJointStates(self.body, self._wheels, physicsClientId=self.world.client)
        return states[0][0], states[1][0]

    def _quantise(self, angles: tuple[float, float]) -> tuple[float, float]:
        """Wheel angles (rad) as the encoders see them (whole ticks)."""
        tpt = self.noise.ticks_per_turn
        if tpt is None:
            return angles
        step = 2 * math.pi / tpt
        return math.floor(angles[0] / step) * step, math.floor(angles[1] / step) * step
