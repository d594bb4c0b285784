"""Skeleton frames: what a skeleton tracker reports about one user at one instant.

This module is shared by every ``SkeletonSource`` (the simulated tracker, recordings, a
real robot's ROS adapter); it imports numpy only.

Conventions (docs/architecture.md, DESIGN.md):

* 15 OpenNI joints, in the order of :data:`JOINTS`; left and right are the user's own.
* Positions in metres in the **sensor frame**, REP 103: x forward (along the optical
  axis), y left, z up, origin at the depth sensor.
* A confidence per joint, as openni_tracker reports it: 1.0 tracked, 0.5 estimated
  (occluded or out of view, position guessed), 0.0 lost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "BONES",
    "CONFIDENCE_ESTIMATED",
    "CONFIDENCE_LOST",
    "CONFIDENCE_TRACKED",
    "JOINTS",
    "JOINT_INDEX",
    "SkeletonFrame",
]

#: The 15 OpenNI joints, in the order used by every (15, ·) array of the project.
JOINTS: tuple[str, ...] = (
    "head",
    "neck",
    "torso",
    "left_shoulder",
    "left_elbow",
    "left_hand",
    "right_shoulder",
    "right_elbow",
    "right_hand",
    "left_hip",
    "left_knee",
    "left_foot",
    "right_hip",
    "right_knee",
    "right_foot",
)
#: Joint name → row in a (15, 3) positions array.
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINTS)}

#: The skeleton's bones, each (the joint nearer the torso, the joint further out).
BONES: tuple[tuple[str, str], ...] = (
    ("head", "neck"), ("neck", "torso"),
    ("neck", "left_shoulder"), ("left_shoulder", "left_elbow"), ("left_elbow", "left_hand"),
    ("neck", "right_shoulder"), ("right_shoulder", "right_elbow"),
    ("right_elbow", "right_hand"),
    ("torso", "left_hip"), ("left_hip", "left_knee"), ("left_knee", "left_foot"),
    ("torso", "right_hip"), ("right_hip", "right_knee"), ("right_knee", "right_foot"),
    ("left_hip", "right_hip"),
)  # fmt: skip

CONFIDENCE_TRACKED = 1.0
CONFIDENCE_ESTIMATED = 0.5
CONFIDENCE_LOST = 0.0


@dataclass(frozen=True, slots=True)
class SkeletonFrame:
    """One user's skeleton at one instant.

    Attributes
    ----------
    stamp : float
        Time of the measurement, seconds (simulated time in the simulator).
    user_id : int
        The tracker's id for this user: stable while the user stays tracked; a user who
        is lost and re-acquired gets a new id, as with openni_tracker.
    positions : (15, 3) float64
        Joint positions in the sensor frame, metres, rows in :data:`JOINTS` order.
    confidence : (15,) float64
        Per joint: 1.0 tracked, 0.5 estimated, 0.0 lost.
    """

    stamp: float
    user_id: int
    positions: np.ndarray
    confidence: np.ndarray

    def __post_init__(self) -> None:
        positions = np.asarray(self.positions, dtype=np.float64)
        confidence = np.asarray(self.confidence, dtype=np.float64)
        if positions.shape != (len(JOINTS), 3):
            raise ValueError(f"positions must be (15, 3), got {positions.shape}")
        if confidence.shape != (len(JOINTS),):
            raise ValueError(f"confidence must be (15,), got {confidence.shape}")
        if not (isinstance(self.stamp, int | float | np.floating) and math.isfinite(self.stamp)):
            raise ValueError(f"stamp must be a finite number of seconds, got {self.stamp!r}")
        if not np.all(np.isfinite(positions)):
            raise ValueError("positions must be finite (report a lost joint with confidence 0)")
        positions.setflags(write=False)
        confidence.setflags(write=False)
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "confidence", confidence)

    def joint(self, name: str) -> np.ndarray:
        """Position (3,) of the joint called ``name`` (one of :data:`JOINTS`)."""
        try:
            return self.positions[JOINT_INDEX[name]]
        except KeyError:
            raise KeyError(f"unknown joint {name!r}; joints are {', '.join(JOINTS)}") from None

    def hands_minus_torso(self) -> np.ndarray:
        """The paper's feature (6,): left hand − torso, then right hand − torso, metres."""
        p = self.positions
        torso = p[JOINT_INDEX["torso"]]
        return np.concatenate((p[JOINT_INDEX["left_hand"]] - torso,
                               p[JOINT_INDEX["right_hand"]] - torso))  # fmt: skip
