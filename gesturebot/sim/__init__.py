"""The simulated world: a PyBullet TurtleBot 2 whose depth camera and skeleton tracker
watch scripted humanoids.

Needs PyBullet (``pip install 'gesturebot[sim]'``). The recognition core never imports
this package. See docs/simulation.md.
"""

from .bodygestures import BODY_GESTURES
from .camera import CameraSpec, DepthImage, DepthNoise
from .humanoid import ANGLE_LIMITS, ANGLES, BodyProportions, Humanoid
from .tracker import TRACKER_ERRORS, JointNoise, SkeletonTracker, TrackerConfig, TrackerErrors
from .turtlebot import OdometryNoise, SimTurtleBot
from .world import World

__all__ = [
    "ANGLES",
    "ANGLE_LIMITS",
    "BODY_GESTURES",
    "TRACKER_ERRORS",
    "BodyProportions",
    "CameraSpec",
    "DepthImage",
    "DepthNoise",
    "Humanoid",
    "JointNoise",
    "OdometryNoise",
    "SimTurtleBot",
    "SkeletonTracker",
    "TrackerConfig",
    "TrackerErrors",
    "World",
]
