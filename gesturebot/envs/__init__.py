"""Gymnasium environments (docs/envs.md):

* ``gesturebot/GestureBot-v0`` (:class:`GestureBotEnv`): the agent drives the robot while
  a simulated user commands it through the real tracker, controller and recogniser;
* ``gesturebot/GestureRecognition-v0`` (:class:`GestureRecognitionEnv`): the agent is the
  decision rule — accept one of the known gestures, or reject.

They are registered when :mod:`gesturebot` is imported (if gymnasium is installed), so
``gymnasium.make("gesturebot/GestureBot-v0")`` works after ``import gesturebot``.
"""

from __future__ import annotations

ENV_IDS = ("gesturebot/GestureBot-v0", "gesturebot/GestureRecognition-v0")


def register_envs() -> None:
    """Register both environments with gymnasium (idempotent)."""
    import gymnasium

    entry = {
        ENV_IDS[0]: "gesturebot.envs.gesturebot_env:GestureBotEnv",
        ENV_IDS[1]: "gesturebot.envs.recognition_env:GestureRecognitionEnv",
    }
    for env_id, entry_point in entry.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point=entry_point)


def __getattr__(name: str):
    if name == "GestureBotEnv":
        from .gesturebot_env import GestureBotEnv

        return GestureBotEnv
    if name == "GestureRecognitionEnv":
        from .recognition_env import GestureRecognitionEnv

        return GestureRecognitionEnv
    raise AttributeError(name)
