"""``gesturebot/GestureRecognition-v0``: the agent is the decision rule.

At ``reset`` a simulated user (seeded) teaches the configured gestures once, through the
tracker, and then performs a seeded mix of ``inputs`` executions: taught gestures, gestures
nobody taught, and everyday motions. Each is segmented as the controller would (the
performance's own segment of the tracker's frames) and each step presents one: the
recogniser's normalised cost J against every known gesture (its closest example) and the
input's length and movement. The action is 0 "reject" or k ≥ 1 "it is the k-th gesture";
an accepted input is learned as an example of the chosen gesture (the paper's online
learning — so a wrong acceptance pollutes the library, as on the robot).

Reward, as the paper argues (a false positive is worse than a miss, since it is learned):
+1 for a correct acceptance, +1 for rejecting an input that is no known gesture, −1 for
a miss (rejecting a known gesture), ``false_positive`` (default −3) for accepting the wrong
gesture or a non-gesture. The paper's rule for comparison: accept the lowest J if < 1.

Observation: float32 vector of G + 2 values: the G costs J (capped at 10), the input's
duration / 10 s, and its movement / 10 m.
"""

from __future__ import annotations

from copy import deepcopy
from typing import ClassVar

import gymnasium as gym
import numpy as np

from ..recognition.thresholds import movement

__all__ = ["GestureRecognitionEnv", "default_config", "paper_rule"]


def default_config() -> dict:
    return {
        "preset": "novice",
        "gestures": ["move_right", "move_left", "turn_back_and_forth", "rotate_in_circle"],
        "untaught": ["wave", "swipe_up", "small_circle", "high_move_right"],
        "everyday": ["scratch_head", "check_watch", "hands_on_hips"],
        "inputs": 16,  # steps per episode
        "known_share": 0.6,  # share of inputs that are taught gestures
        "false_positive": -3.0,
        "distance": 3.6,
    }


def paper_rule(obs: np.ndarray, n_gestures: int) -> int:
    """The paper's decision from an observation: the lowest J if it is below 1."""
    costs = obs[:n_gestures]
    k = int(np.argmin(costs))
    return k + 1 if costs[k] < 1.0 else 0


class GestureRecognitionEnv(gym.Env):
    """See the module docstring."""

    metadata: ClassVar[dict] = {"render_modes": [], "render_fps": 1}

    def __init__(self, config: dict | None = None, render_mode: str | None = None) -> None:
        self._base_config = deepcopy(default_config())
        for k, v in (config or {}).items():
            if k not in self._base_config:
                raise KeyError(f"unknown config key {k!r}; known: {', '.join(self._base_config)}")
            self._base_config[k] = v
        if render_mode is not None:
            raise ValueError("GestureRecognition-v0 has no render modes")
        self.render_mode = None
        self.config = self._base_config
        self._set_spaces()
        self._replay = None
        self._inputs: list = []

    def _set_spaces(self) -> None:
        n = len(self.config["gestures"])
        self.action_space = gym.spaces.Discrete(n + 1)
        self.observation_space = gym.spaces.Box(0.0, 10.0, shape=(n + 2,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        changes = (options or {}).get("config")
        if changes:
            self.config = {**self._base_config, **changes}
            self._set_spaces()
        episode_seed = int(self.np_random.integers(2**31 - 1))
        self._replay = (
            episode_seed,
            deepcopy(self.config),
            deepcopy(self.np_random.bit_generator.state),
            [],
        )
        self._make_episode(episode_seed)
        self._i = 0
        return self._observe(), {"truth": self._inputs[0][0]}

    def step(self, action):
        if not self._inputs:
            raise RuntimeError("call reset() before step()")
        k = int(action)
        if not self.action_space.contains(k):
            raise ValueError(f"action must be 0–{self.action_space.n - 1}, got {action!r}")
        if self._replay is not None:
            self._replay[3].append(k)
        truth, features = self._inputs[self._i]
        gestures = self.config["gestures"]
        known = truth in gestures
        if k == 0:
            reward, outcome = (-1.0, "miss") if known else (1.0, "correct reject")
        elif known and gestures[k - 1] == truth:
            reward, outcome = 1.0, "correct accept"
        else:
            reward, outcome = float(self.config["false_positive"]), "false positive"
        if k > 0:  # online learning, on the agent's decision
            self.recognizer.learn(gestures[k - 1], features)
        self._i += 1
        terminated = self._i >= len(self._inputs)
        obs = (
            self._observe()
            if not terminated
            else np.zeros(self.observation_space.shape, np.float32)
        )
        info = {
            "outcome": outcome,
            "truth": truth,
            "next_truth": None if terminated else self._inputs[self._i][0],
        }
        return obs, reward, terminated, False, info

    def _observe(self) -> np.ndarray:
        _, features = self._inputs[self._i]
        r = self.recognizer.classify(features)
        costs = [min(10.0, r.costs.get(g, 10.0)) for g in self.config["gestures"]]
        extra = [len(features) / 100.0, min(10.0, movement(features) / 10.0)]
        return np.asarray(costs + extra, dtype=np.float32)

    def _make_episode(self, seed: int) -> None:
        from ..recognition import Recognizer
        from ..sim.session import watch
        from ..sim.tracker import TrackerConfig
        from ..sim.users import Population
        from ..sim.world import World

        cfg = self.config
        rng = np.random.default_rng(seed)
        user = Population(cfg["preset"], seed=seed).draw(1)[0]
        self.recognizer = Recognizer(exact_costs=True)
        with World(seed=seed) as world:
            robot = world.add_turtlebot()
            human = world.add_humanoid(user.height, x=cfg["distance"])
            tracker = world.add_tracker(
                robot, TrackerConfig(occlusion=False, calibration_delay=0.5), render=False
            )
            world.run(1.0)

            def take(name: str, training: bool = False):
                for _ in range(3):  # the tracker may drop a take: perform it again
                    t = watch(world, human, tracker, user.perform(name, rng, training=training))
                    if t.features is not None:
                        return t.features
                raise RuntimeError(f"the tracker lost the user three times during {name!r}")

            for g in cfg["gestures"]:
                self.recognizer.teach(g, take(g, training=True))
            self._inputs = []
            others = list(cfg["untaught"]) + list(cfg["everyday"])
            for _ in range(cfg["inputs"]):
                if rng.random() < cfg["known_share"] or not others:
                    name = cfg["gestures"][int(rng.integers(len(cfg["gestures"])))]
                else:
                    name = others[int(rng.integers(len(others)))]
                self._inputs.append((name, take(name)))

    def __getstate__(self):
        return {"config": self._base_config, "replay": self._replay}

    def __setstate__(self, state):
        self.__init__(state["config"])
        if state["replay"] is not None:
            episode_seed, config, rng_state, actions = state["replay"]
            self.config = deepcopy(config)
            self._set_spaces()
            self._np_random = np.random.Generator(np.random.PCG64())
            self._np_random.bit_generator.state = deepcopy(rng_state)
            self._replay = (episode_seed, deepcopy(config), deepcopy(rng_state), [])
            self._make_episode(episode_seed)
            self._i = 0
            for a in actions:
                self.step(a)
