"""Observation models for :class:`~gesturebot.envs.GestureBotEnv`: one small class per
sensor model, each with its space. Add one to :data:`OBSERVATIONS` to use it by name.

``vector`` (default), a float32 vector of 22 + G values (G = number of taught gestures):

====  ========================================================================
0–5   odometry: x, y (m), cos θ, sin θ, v (m/s), ω (rad/s)
6     1 if the tracker has the user, else 0
7–9   the user's torso in the sensor frame (m; zeros when not tracked)
10–15 the latest hand features: left hand − torso, right hand − torso (m)
16    1 while a recognised command is active
17    seconds since the last decision / 10 (capped at 1)
18    1 if the last decision was a rejection
19    1 if no decision yet
20    the controller is recording (1) or not
21    the controller is armed or ready (1) or not
22…   one-hot of the last recognised (or active) gesture, in the config's order
====  ========================================================================

``dict``: the same values as named entries.
"""

from __future__ import annotations

import math
from typing import ClassVar

import gymnasium as gym
import numpy as np

from ..sensing.skeleton import JOINT_INDEX as J

__all__ = ["OBSERVATIONS", "DictObservation", "VectorObservation"]


class VectorObservation:
    """See the module docstring."""

    def __init__(self, gestures: list[str]) -> None:
        self.gestures = gestures
        self.size = 22 + len(gestures)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Finite bounds: odometry within ±100 m, speeds within the base's reach, positions
        within the camera's range; values outside are clipped."""
        hi = np.ones(self.size, dtype=np.float32)
        hi[0:2] = 100.0
        hi[4], hi[5] = 1.0, 4.0
        hi[7:10] = 10.0
        hi[10:16] = 3.0
        lo = -hi
        lo[6:7] = 0.0
        lo[16:] = 0.0
        return lo, hi

    def space(self) -> gym.spaces.Box:
        lo, hi = self.bounds()
        return gym.spaces.Box(lo, hi, dtype=np.float32)

    def values(self, env) -> np.ndarray:
        o = np.zeros(self.size, dtype=np.float64)
        odom = env.robot.odometry()
        o[0:6] = (odom.x, odom.y, math.cos(odom.theta), math.sin(odom.theta), odom.v, odom.omega)
        tracked = env.tracker.state_of(env.human).state == "tracked"
        o[6] = float(tracked)
        f = env._last_frame
        if tracked and f is not None:
            o[7:10] = f.positions[J["torso"]]
            o[10:16] = f.hands_minus_torso()
        o[16] = float(env._commanded is not None)  # a behaviour (or the turn after it) runs
        if env._decided_at is not None:  # kept by the env: no scan of the history per step
            o[17] = min(1.0, (env._world.time - env._decided_at) / 10.0)
            o[18] = float(env._last_decision == "reject")
        else:
            o[19] = 1.0
        o[20] = float(env.controller.state == "recording")
        o[21] = float(env.controller.state in ("armed", "ready"))
        label = env._commanded or (env._last_decision if env._last_decision != "reject" else None)
        if label in self.gestures:
            o[22 + self.gestures.index(label)] = 1.0
        return o

    def observe(self, env) -> np.ndarray:
        lo, hi = self.bounds()
        return np.clip(self.values(env).astype(np.float32), lo, hi)


class DictObservation(VectorObservation):
    """The vector's values as a :class:`gymnasium.spaces.Dict`."""

    def space(self) -> gym.spaces.Dict:
        lo, hi = self.bounds()
        f = np.float32
        return gym.spaces.Dict(
            {name: gym.spaces.Box(lo[a:b], hi[a:b], dtype=f) for name, (a, b) in self.PARTS.items()}
        )

    PARTS: ClassVar[dict] = {
        "odometry": (0, 6),
        "tracked": (6, 7),
        "torso": (7, 10),
        "hands": (10, 16),
        "decision": (16, None),
    }

    def observe(self, env) -> dict:
        lo, hi = self.bounds()
        o = np.clip(self.values(env).astype(np.float32), lo, hi)
        return {
            "odometry": o[0:6],
            "tracked": o[6:7],
            "torso": o[7:10],
            "hands": o[10:16],
            "decision": o[16:],
        }


OBSERVATIONS = {"vector": VectorObservation, "dict": DictObservation}
