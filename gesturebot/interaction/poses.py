"""Static pose detectors: T-pose (teach), attention (command), idle (the end of a gesture).

Every test is made in the user's own body frame, found from the frame itself (up: the
sensor's z, since the TurtleBot's Kinect is level and people stand upright — the
spine's own neck–torso line is 0.2 m long and, with 2 cm of depth noise on each end,
tilts by 7°, which moves a hanging hand by 8 cm; left: the shoulder line, made
horizontal; forward: left × up), with distances in units of the user's arm length
measured in the same frame, so the detectors work for a child and a tall adult, and for
a user who does not face the camera squarely. numpy only.

=============  ===============================================================================
pose           test (a = arm length, heights and offsets relative to the same side's shoulder)
=============  ===============================================================================
``t_pose``     both hands out to their own side by ≥ 0.7 a, within 0.3 a of shoulder height,
               and within 0.45 a of the shoulder plane (not in front)
``attention``  the left hand ≥ 0.15 a above the left shoulder; the right hand below the
               torso
``idle``       both hands ≥ 0.7 a below their shoulder and within 0.35 a of the
               shoulder's vertical (hanging at the sides)
=============  ===============================================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sensing.skeleton import JOINT_INDEX as J
from ..sensing.skeleton import SkeletonFrame

__all__ = ["POSE_NAMES", "PoseThresholds", "body_coordinates", "detect_pose"]

POSE_NAMES = ("t_pose", "attention", "idle")


@dataclass(frozen=True)
class PoseThresholds:
    """The tests' thresholds, in arm lengths (see the module docstring)."""

    t_out: float = 0.7
    t_height: float = 0.3
    t_forward: float = 0.45
    idle_drop: float = 0.7
    idle_spread: float = 0.35
    attention_raise: float = 0.15


def body_coordinates(frame: SkeletonFrame) -> tuple[np.ndarray, float]:
    """The frame's joints (15, 3) in the user's body frame (x forward, y left, z up,
    origin at the torso) and the user's arm length (m, mean of both arms)."""
    p = frame.positions
    up = np.array([0.0, 0.0, 1.0])  # a level sensor and a person standing upright
    left = p[J["left_shoulder"]] - p[J["right_shoulder"]]
    left[2] = 0.0  # the shoulder line, made horizontal
    n = np.linalg.norm(left)
    if n < 1e-9:
        raise ValueError("degenerate skeleton: the shoulders coincide seen from above")
    left /= n
    fwd = np.cross(left, up)
    R = np.stack([fwd, left, up])
    coords = (p - p[J["torso"]]) @ R.T
    arm = 0.0
    for side in ("left", "right"):
        s, e, h = (p[J[f"{side}_{j}"]] for j in ("shoulder", "elbow", "hand"))
        arm += np.linalg.norm(e - s) + np.linalg.norm(h - e)
    return coords, arm / 2.0


def detect_pose(frame: SkeletonFrame, th: PoseThresholds = PoseThresholds()) -> str | None:
    """Which static pose the frame shows ("t_pose", "attention", "idle") or None."""
    try:
        c, a = body_coordinates(frame)
    except ValueError:
        return None
    if a <= 1e-6:
        return None
    rel = {}
    for side in ("left", "right"):
        rel[side] = (c[J[f"{side}_hand"]] - c[J[f"{side}_shoulder"]]) / a
    lt, rt = rel["left"], rel["right"]
    if (lt[1] >= th.t_out and -rt[1] >= th.t_out and abs(lt[2]) <= th.t_height
            and abs(rt[2]) <= th.t_height and abs(lt[0]) <= th.t_forward
            and abs(rt[0]) <= th.t_forward):  # fmt: skip
        return "t_pose"
    if lt[2] >= th.attention_raise and c[J["right_hand"], 2] < 0.0:
        return "attention"
    if all(r[2] <= -th.idle_drop and np.hypot(r[0], r[1]) <= th.idle_spread for r in (lt, rt)):
        return "idle"
    return None
