"""Watching a simulated user perform: from a :class:`~gesturebot.sim.users.Performance`
through the humanoid and the tracker to the recogniser's features."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sensing.features import hands_minus_torso
from ..sensing.skeleton import JOINT_INDEX, SkeletonFrame
from .users import Glitch, Performance

__all__ = ["Take", "apply_glitch", "watch"]


@dataclass(frozen=True)
class Take:
    """What the tracker reported of one performance.

    ``frames``: the performer's frames over the whole performance (world time stamps);
    ``segment``: the gesture's (start, end) in world time; ``features``: (N, 6) at 10 Hz
    over the segment, or None when the tracker did not follow the user through it.
    """

    label: str
    frames: list[SkeletonFrame]
    segment: tuple[float, float]
    features: np.ndarray | None


def apply_glitch(frames: list[SkeletonFrame], glitch: Glitch, start: float) -> list[SkeletonFrame]:
    """The frames with ``glitch`` applied (its times relative to ``start``)."""
    j = JOINT_INDEX[glitch.joint]
    t0, t1 = start + glitch.start, start + glitch.start + glitch.duration
    out = []
    for f in frames:
        if t0 <= f.stamp <= t1:
            pos = f.positions.copy()
            pos[j] += glitch.offset
            f = SkeletonFrame(f.stamp, f.user_id, pos, f.confidence)
        out.append(f)
    return out


def watch(world, human, tracker, performance: Performance) -> Take:
    """Play ``performance`` on ``human`` from now and return what ``tracker`` saw of it.

    Other users' frames are left in the tracker for others to poll. After the
    performance the humanoid holds its last (idle) pose.
    """
    tracker.poll()  # earlier frames are not part of this take
    start = world.time
    human.script = performance.script(start, human.pose())
    human.set_angles(performance.at(0.0))
    world.run(performance.duration + 1.0 / world.pose_hz)
    human.script = None
    mine = [f for f in tracker.poll() if tracker.owner(f.user_id) is human]
    if performance.glitch is not None:
        mine = apply_glitch(mine, performance.glitch, start)
    seg = (start + performance.segment[0], start + performance.segment[1])
    features = None
    ids = {f.user_id for f in mine if seg[0] <= f.stamp <= seg[1]}
    if len(ids) == 1:  # followed through the gesture by one id (not lost and re-acquired)
        inside = [f for f in mine if f.user_id in ids]
        if inside and inside[0].stamp <= seg[0] + 0.1 and inside[-1].stamp >= seg[1] - 0.1:
            features = hands_minus_torso(inside, seg[0], seg[1])
    return Take(performance.label, mine, seg, features)
