"""Skeleton sources: anything that hands out :class:`SkeletonFrame` values as time passes.

The simulated tracker (``SkeletonTracker``), a recording or bag being replayed
(:class:`ReplaySource`: ``gesturebot replay``, the soak) and the ROS node's ``/tf``
listener are all sources: whoever steps the
:class:`~gesturebot.interaction.loop.InteractionLoop` calls ``poll()`` and hands it the
frames that arrived since the last call. numpy only.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Protocol, runtime_checkable

from .skeleton import SkeletonFrame

__all__ = ["ReplaySource", "SkeletonSource"]


@runtime_checkable
class SkeletonSource(Protocol):
    """Hands out skeleton frames."""

    def poll(self) -> list[SkeletonFrame]:
        """Frames that arrived since the last call, oldest first."""
        ...


class ReplaySource:
    """Replays recorded frames as a clock advances: ``poll()`` returns the frames whose
    stamp is at most ``clock()`` (s) and that were not returned before.

    ``offset`` (s) is added to every stamp on the way out, so a recording can be replayed
    at any time of a run (e.g. ``offset = world.time - frames[0].stamp``).
    """

    def __init__(self, frames: Iterable[SkeletonFrame], clock: Callable[[], float],
                 offset: float = 0.0) -> None:  # fmt: skip
        self._frames = sorted(frames, key=lambda f: f.stamp)
        self._clock = clock
        self._offset = float(offset)
        self._next = 0

    @property
    def done(self) -> bool:
        """Whether every frame has been handed out."""
        return self._next >= len(self._frames)

    def poll(self) -> list[SkeletonFrame]:
        now = self._clock()
        out = []
        while self._next < len(self._frames):
            f = self._frames[self._next]
            t = f.stamp + self._offset
            if t > now + 1e-9:  # the same tolerance as the loop's clock comparisons
                break
            out.append(f if self._offset == 0 else SkeletonFrame(t, f.user_id, f.positions,
                                                                 f.confidence))  # fmt: skip
            self._next += 1
        return out
