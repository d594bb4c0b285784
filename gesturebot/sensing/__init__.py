"""Sensing: skeleton frames, their sources, and the features the recogniser reads.

numpy only. The simulator's tracker, recordings and the ROS adapter all produce
:class:`SkeletonFrame` values.
"""

from .skeleton import (
    BONES,
    CONFIDENCE_ESTIMATED,
    CONFIDENCE_LOST,
    CONFIDENCE_TRACKED,
    JOINT_INDEX,
    JOINTS,
    SkeletonFrame,
)
from .source import ReplaySource, SkeletonSource

__all__ = [
    "BONES",
    "CONFIDENCE_ESTIMATED",
    "CONFIDENCE_LOST",
    "CONFIDENCE_TRACKED",
    "JOINTS",
    "JOINT_INDEX",
    "ReplaySource",
    "SkeletonFrame",
    "SkeletonSource",
]
