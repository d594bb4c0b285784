"""Whole interaction takes, recorded through the simulated tracker.

A take is what a skeleton tracker would report of one person going through the paper's
protocol — teach a gesture (T-pose, gesture, idle), then command it (attention, gesture,
idle) — as 30 Hz :class:`~gesturebot.sensing.SkeletonFrame` values. The ROS adapter's
integration test plays such a take to the node as openni_tracker's ``/tf``, and
``gesturebot bench-ros`` loops one; ``gesturebot record-take`` writes one to a
gesturebot-skeleton recording (``docs/recordings.md``).
"""

from __future__ import annotations

import numpy as np

from ..sensing.skeleton import SkeletonFrame
from .session import watch
from .tracker import TrackerConfig
from .users import PRESETS, Population, SimUser, sequence
from .world import World

__all__ = ["COMMAND", "TEACH_AND_COMMAND", "protocol_take"]


def TEACH_AND_COMMAND(gesture: str, tail: float = 12.0) -> list[tuple]:  # noqa: N802
    """Steps of :func:`~gesturebot.sim.users.sequence`: teach ``gesture``, then command it
    once, then stand at rest for ``tail`` s (while the robot carries out the behaviour)."""
    return [("pose", "idle", 1.0), ("pose", "t_pose", 1.6), ("gesture", gesture, True),
            ("pose", "idle", 3.0), ("pose", "attention", 1.6), ("gesture", gesture, False),
            ("pose", "idle", tail)]  # fmt: skip


def COMMAND(gesture: str, tail: float = 12.0) -> list[tuple]:  # noqa: N802
    """Steps: command ``gesture`` once, then rest for ``tail`` s."""
    return [("pose", "idle", 1.0), ("pose", "attention", 1.6), ("gesture", gesture, False),
            ("pose", "idle", tail)]  # fmt: skip


def protocol_take(steps: list[tuple], seed: int = 0, preset: str = "expert",
                  distance: float = 3.9, height: float = 1.75,
                  user: SimUser | None = None) -> list[SkeletonFrame]:  # fmt: skip
    """The tracker's frames of one simulated user performing ``steps``.

    The user (``preset`` of :data:`~gesturebot.sim.users.PRESETS`, ``height`` m; or
    ``user``, a given :class:`~gesturebot.sim.users.SimUser`, whose own height is used)
    stands ``distance`` m in front of a stationary TurtleBot; the tracker has its default
    depth noise (no rendering, so no occlusion). Stamps start at 0 with the first frame.
    Deterministic for a given seed (which, with ``user`` given, only varies the execution).
    """
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; known: {', '.join(PRESETS)}")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 8]))
    if user is None:
        user = Population(preset, seed=seed, overrides={"height": height}).draw(1)[0]
    height = float(user.height)
    world = World(seed=seed)
    with world:
        robot = world.add_turtlebot()
        human = world.add_humanoid(height, x=distance, y=0.0)
        tracker = world.add_tracker(robot, TrackerConfig(calibration_delay=0.5, occlusion=False),
                                    render=False)  # fmt: skip
        world.run(1.0)
        take = watch(world, human, tracker, sequence(user, steps, rng))
    if not take.frames:
        raise RuntimeError("the tracker never saw the simulated user")
    t0 = take.frames[0].stamp
    return [SkeletonFrame(f.stamp - t0, 1, f.positions, f.confidence) for f in take.frames]
