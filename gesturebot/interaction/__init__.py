"""Interaction: what runs the same in the simulator and on a robot — for now the
``BaseDriver`` interface that behaviours command and robots implement. numpy only."""

from .base import BaseDriver, DriveLimits, Odometry, VelocityLimiter, wheel_speeds

__all__ = ["BaseDriver", "DriveLimits", "Odometry", "VelocityLimiter", "wheel_speeds"]
