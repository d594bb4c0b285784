"""Interaction: what runs the same in the simulator and on a robot — the ``BaseDriver``
interface that behaviours command and robots implement, the pose detectors, the
controller, the behaviours and :class:`~gesturebot.interaction.loop.InteractionLoop`, the one
loop every study, env, replay and the ROS node step. numpy and sensing only."""

from .base import BaseDriver, CommandedBase, DriveLimits, Odometry, VelocityLimiter, wheel_speeds
from .loop import InteractionLoop, LoopConfig, path_blocked

__all__ = [
    "BaseDriver",
    "CommandedBase",
    "DriveLimits",
    "InteractionLoop",
    "LoopConfig",
    "Odometry",
    "VelocityLimiter",
    "path_blocked",
    "wheel_speeds",
]
