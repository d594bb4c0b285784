"""``gesturebot/GestureRecognition-v0``: the agent is the decision rule.

At ``reset`` a simulated user (seeded) stands before the robot and teaches the configured
gestures once, then performs a seeded mix of ``inputs`` executions: taught gestures,
gestures nobody taught, and everyday motions. They are segmented as on the robot, by the
one loop (:class:`~gesturebot.interaction.loop.InteractionLoop`, a dry run: the base never
moves), stepped at the tracker's 30 Hz with the frames the tracker reported: a teaching
take is the T-pose held, the gesture, idle; an input is the attention pose, the motion,
idle — and the controller's pose detectors and recorder cut the segment (its ``recorded``
event), with whatever they get wrong. A take the loop did not segment (the tracker lost
the user, the pose was not detected, the recording was refused) is performed again, up to
three times; an input none of whose takes was segmented would never reach a decision on the
robot, so it is left out and another drawn (:attr:`GestureRecognitionEnv.unsegmented`;
mostly ``hands_on_hips``, which the idle detector often reads as rest). The loop's
recogniser defers to the agent: teaching goes to the env's recogniser, a command's segment
is kept for the agent and only classified (nothing is learned), so the loop's events stay
meaningful.

Each step presents one input: the recogniser's normalised cost J against every known
gesture (its closest example) and the input's length and movement. The action is 0
"reject" or k ≥ 1 "it is the k-th gesture"; an accepted input is learned as an example of
the chosen gesture (the paper's online learning — so a wrong acceptance pollutes the
library, as on the robot).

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
from ..sim.users import STANDING_DISTANCE_M

__all__ = ["GestureRecognitionEnv", "default_config", "paper_rule"]

ATTEMPTS = 3  # a take the loop did not segment is performed again, up to this often
TICK_S = 1.0 / 30.0  # the loop is stepped at the tracker's rate
# after a take the user stays idle until the loop is (the controller's waits time out after
# 10 s), so every take is over — segmented, refused or timed out — before the next begins
WAIT_S = 12.0


def default_config() -> dict:
    return {
        "preset": "novice",
        "gestures": ["move_right", "move_left", "turn_back_and_forth", "rotate_in_circle"],
        "untaught": ["wave", "swipe_up", "small_circle", "high_move_right"],
        "everyday": ["scratch_head", "check_watch", "hands_on_hips"],
        "inputs": 16,  # steps per episode
        "known_share": 0.6,  # share of inputs that are taught gestures
        "false_positive": -3.0,
        "distance": STANDING_DISTANCE_M,  # m between robot and user
    }


def paper_rule(obs: np.ndarray, n_gestures: int) -> int:
    """The paper's decision from an observation: the lowest J if it is below 1."""
    costs = obs[:n_gestures]
    k = int(np.argmin(costs))
    return k + 1 if costs[k] < 1.0 else 0


class _Deferring:
    """The loop's recogniser in this env: the agent decides, not the loop.

    Teaching (``teach``, ``label in``, ``features``) goes to the env's recogniser. A
    command's segment (``recognize``) is kept in :attr:`segments` for the agent and only
    classified — nothing is learned; the env learns on the agent's decision.
    """

    def __init__(self, recognizer) -> None:
        self._recognizer = recognizer
        self.segments: list[np.ndarray] = []

    @property
    def features(self) -> str:
        return self._recognizer.features

    def __contains__(self, label: object) -> bool:
        return label in self._recognizer

    def teach(self, label: str, sequence):
        return self._recognizer.teach(label, sequence)

    def recognize(self, sequence, learn: bool = True):
        result = self._recognizer.classify(sequence)  # raises for a malformed segment
        self.segments.append(np.array(sequence, dtype=np.float64))
        return result


class _Robot:
    """The simulated user before the robot's loop, for one episode's takes."""

    def __init__(self, world, user, distance: float, deferring: _Deferring,
                 gestures: list[str], rng: np.random.Generator) -> None:  # fmt: skip
        from ..interaction.loop import InteractionLoop, LoopConfig
        from ..sim.tracker import TrackerConfig

        self.world, self.user, self.rng, self.deferring = world, user, rng, deferring
        robot = world.add_turtlebot()
        self.human = world.add_humanoid(user.height, x=distance)
        self.tracker = world.add_tracker(
            robot, TrackerConfig(occlusion=False, calibration_delay=0.5), render=False
        )
        self.answer: str | None = None
        # a dry run: the base never moves; recognised commands finish at once
        self.loop = InteractionLoop(
            deferring, robot, ask=lambda options: self.answer, behaviours=gestures,
            config=LoopConfig(behaviours=False),
        )  # fmt: skip
        self.events: list = []  # every event of the loop in this episode
        self._glitch = None  # (start, Glitch) of the take being performed

    def run(self, seconds: float) -> list:
        """Advance the world, stepping the loop with the tracker's frames at each tick."""
        from ..sim.takes import apply_glitch

        out = []
        end = self.world.time + seconds
        while self.world.time < end - 1e-9:
            self.world.run(TICK_S)
            frames = self.tracker.poll()
            if self._glitch is not None:
                start, glitch = self._glitch
                frames = [apply_glitch([f], glitch, start)[0]
                          if self.tracker.owner(f.user_id) is self.human else f
                          for f in frames]  # fmt: skip
            out += self.loop.step(self.world.time, frames)
        self.events += out
        return out

    def act(self, pose: str, name: str, training: bool) -> list:
        """Hold ``pose``, perform ``name``, stay idle until the loop is (up to
        :data:`WAIT_S`); returns the loop's events from the start (waiting to be tracked)."""
        from ..sim.users import sequence

        events, waited = [], 0.0  # the user waits to be tracked (they see the robot face them)
        while self.tracker.state_of(self.human).state != "tracked" and waited < 20.0:
            events += self.run(0.2)
            waited += 0.2
        hold = self.user.hold(pose, self.rng)
        perf = sequence(self.user, [("pose", pose, hold), ("gesture", name, training)], self.rng)
        start = self.world.time
        self._glitch = None if perf.glitch is None else (start, perf.glitch)
        self.human.script = perf.script(start, self.human.pose())
        events += self.run(perf.duration)
        self.human.script = None  # the humanoid holds its last (idle) pose
        self._glitch = None
        extra = 0.0
        while not self.loop.idle and extra < WAIT_S:
            events += self.run(0.2)
            extra += 0.2
        return events

    def teach(self, name: str) -> None:
        """T-pose, the gesture, idle — until the loop labels it."""
        self.answer = name
        try:
            for _ in range(ATTEMPTS):
                if any(e.kind == "labelled" for e in self.act("t_pose", name, training=True)):
                    return
        finally:
            self.answer = None
        raise RuntimeError(f"the robot's loop did not record {name!r} in {ATTEMPTS} takes")

    def command(self, name: str):
        """Attention, the motion, idle — until the loop segments it; returns the segment
        and its ``recorded`` event, or None when no take of the three was segmented."""
        for _ in range(ATTEMPTS):
            n = len(self.deferring.segments)
            events = self.act("attention", name, training=False)
            if len(self.deferring.segments) > n:
                decided = next(i for i, e in enumerate(events)
                               if e.kind in ("recognised", "rejected"))  # fmt: skip
                recorded = next(e for e in reversed(events[:decided]) if e.kind == "recorded")
                return self.deferring.segments[n], recorded
        return None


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
        #: the loop's events at the last reset; the ``recorded`` event of each input
        self.events: list = []
        self.recorded: list = []
        #: inputs dropped at the last reset: the loop segmented none of their takes
        self.unsegmented: list[str] = []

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
        from ..sim.users import Population
        from ..sim.world import World

        cfg = self.config
        rng = np.random.default_rng(seed)
        user = Population(cfg["preset"], seed=seed).draw(1)[0]
        self.recognizer = Recognizer(exact_costs=True)
        self._inputs, self.recorded, self.unsegmented = [], [], []
        with World(seed=seed) as world:
            robot = _Robot(world, user, cfg["distance"], _Deferring(self.recognizer),
                           list(cfg["gestures"]), rng)  # fmt: skip
            robot.run(1.0)
            for g in cfg["gestures"]:
                robot.teach(g)
            others = list(cfg["untaught"]) + list(cfg["everyday"])
            while len(self._inputs) < cfg["inputs"]:
                if rng.random() < cfg["known_share"] or not others:
                    name = cfg["gestures"][int(rng.integers(len(cfg["gestures"])))]
                else:
                    name = others[int(rng.integers(len(others)))]
                got = robot.command(name)
                if got is None:  # the robot never saw it: it is no decision to make
                    self.unsegmented.append(name)
                    if len(self.unsegmented) > 4 * cfg["inputs"]:
                        raise RuntimeError("the robot's loop segments almost none of the inputs")
                    continue
                self._inputs.append((name, got[0]))
                self.recorded.append(got[1])
            self.events = robot.events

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
