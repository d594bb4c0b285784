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

**Recorded takes** (``takes: "recorded"``, the default). Performing every input through
PyBullet makes an episode cost seconds; an agent that learns a rule needs hundreds of
thousands of steps. So, as the sweep does, each population is recorded once: ``pool_users``
simulated users (seeded by ``pool_seed``) each teach the gestures and perform every input
name ``takes_each`` times through the same world, tracker and loop as above, and the
segments the loop cut are kept (in memory per process, and as one ``.npz`` in ``cache``:
the user's cache folder by default, any folder, or None for none; keyed by everything that
shapes them, so a changed config records afresh; a damaged file is recorded again). An
episode then draws one of those users, teaches their demonstrations, and presents their
recorded takes of the drawn inputs, each at a fresh tempo (×0.85–1.15, resampled) with
5 mm of fresh noise: thousands of steps per second, the same decisions to make.
``takes: "simulated"`` performs every episode afresh, as before.
"""

from __future__ import annotations

import os
import warnings
import zipfile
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
        "takes": "recorded",  # or "simulated": every episode performed through PyBullet
        "pool_users": 10,  # recorded takes: users recorded per population
        "takes_each": 3,  # recorded takes: takes per user of every input name
        "pool_seed": 0,  # recorded takes: the seed of the recorded population
        # recorded takes: the folder keeping them between processes ("default": the user's
        # cache, $XDG_CACHE_HOME/gesturebot or ~/.cache/gesturebot; None: this process only)
        "cache": "default",
    }


#: Recorded populations of this process, by cache key (see the module docstring).
_POOLS: dict[str, list[dict]] = {}
_POOL_VERSION = 1  # bump when what a recording holds changes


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
        if self.config["takes"] == "recorded":
            self._replay_episode(seed)
        elif self.config["takes"] == "simulated":
            self._simulate_episode(seed)
        else:
            raise ValueError(f"takes must be 'recorded' or 'simulated', got "
                             f"{self.config['takes']!r}")  # fmt: skip

    def _replay_episode(self, seed: int) -> None:
        """An episode from the recorded population: one recorded user, their
        demonstrations, their takes of the drawn inputs at a fresh tempo and noise."""
        from ..recognition import Recognizer

        cfg = self.config
        pool = recorded_pool(cfg)
        rng = np.random.default_rng(seed)
        user = pool[int(rng.integers(len(pool)))]
        self.recognizer = Recognizer(exact_costs=True)
        for g in cfg["gestures"]:
            self.recognizer.teach(g, user["teach"][g])
        self._inputs, self.recorded, self.unsegmented, self.events = [], [], [], []
        names = [n for n in [*cfg["untaught"], *cfg["everyday"]] if user["takes"].get(n)]
        known = [g for g in cfg["gestures"] if user["takes"].get(g)]
        if not known:
            raise RuntimeError("the recorded user has no segmented take of any taught gesture")
        while len(self._inputs) < cfg["inputs"]:
            name = _draw_input(rng, known, names, cfg["known_share"])
            takes = user["takes"][name]
            take = takes[int(rng.integers(len(takes)))]
            self._inputs.append((name, _vary(take, rng)))

    def _simulate_episode(self, seed: int) -> None:
        from ..recognition import Recognizer
        from ..sim.users import Population
        from ..sim.world import World

        cfg = self.config
        rng = np.random.default_rng(seed)
        user = Population(cfg["preset"], seed=seed).draw(1)[0]
        self.recognizer = Recognizer(exact_costs=True)
        self._inputs, self.recorded, self.unsegmented = [], [], []
        with World(seed=seed) as world:
            robot = _taught_robot(world, user, cfg, self.recognizer, rng)
            others = list(cfg["untaught"]) + list(cfg["everyday"])
            while len(self._inputs) < cfg["inputs"]:
                name = _draw_input(rng, cfg["gestures"], others, cfg["known_share"])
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


def _taught_robot(world, user, cfg: dict, recognizer, rng: np.random.Generator) -> _Robot:
    """``user`` before the robot of ``world``, one second in, having taught every gesture
    of ``cfg`` through the loop into ``recognizer``."""
    robot = _Robot(world, user, cfg["distance"], _Deferring(recognizer), list(cfg["gestures"]),
                   rng)  # fmt: skip
    robot.run(1.0)
    for g in cfg["gestures"]:
        robot.teach(g)
    return robot


def _draw_input(rng: np.random.Generator, known: list[str], others: list[str],
                share: float) -> str:  # fmt: skip
    """One input's name: a taught gesture with probability ``share`` (always when there
    are no others), else one of ``others``."""
    if rng.random() < share or not others:
        return known[int(rng.integers(len(known)))]
    return others[int(rng.integers(len(others)))]


def _vary(take: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A recorded segment (N, D) at a fresh tempo (×0.85–1.15: resampled by linear
    interpolation to round(N / tempo) frames, kept within the recogniser's frame limits)
    with 5 mm of fresh Gaussian noise on every value (m)."""
    from ..recognition import DEFAULT_MAX_FRAMES, DEFAULT_MIN_FRAMES

    n = len(take)
    frames = int(np.clip(round(n / rng.uniform(0.85, 1.15)), DEFAULT_MIN_FRAMES,
                         DEFAULT_MAX_FRAMES))  # fmt: skip
    at = np.linspace(0.0, n - 1.0, frames)
    out = np.stack([np.interp(at, np.arange(n), take[:, d]) for d in range(take.shape[1])], 1)
    return out + rng.normal(0.0, 0.005, out.shape)


def _pool_key(cfg: dict) -> str:
    import hashlib
    import json

    what = {k: cfg[k] for k in ("preset", "gestures", "untaught", "everyday", "distance",
                                "pool_users", "takes_each", "pool_seed")}  # fmt: skip
    what["version"] = _POOL_VERSION
    return hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()[:16]


def recorded_pool(cfg: dict, progress=None) -> list[dict]:
    """The recorded population of ``cfg`` (see the module docstring): per user, ``teach``
    (gesture -> the demonstration's segment) and ``takes`` (input name -> the segments the
    loop cut of its takes; a take the loop did not segment in three tries is missing).
    Recorded on first use, then kept in this process and, with ``cfg["cache"]``, in a
    ``.npz`` file there (no pickle). ``progress(done, total)`` follows the recording."""
    from pathlib import Path

    key = _pool_key(cfg)
    folder = cfg["cache"]
    if folder == "default":
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        folder = os.path.join(base, "gesturebot")
    path = None if folder is None else Path(folder) / f"recognition-pool-{key}.npz"
    pool = _POOLS.get(key)
    on_disk = path is not None and path.is_file()
    if pool is None and on_disk:
        try:
            pool = _read_pool(path)
        except (OSError, ValueError, KeyError, IndexError, zipfile.BadZipFile) as exc:
            warnings.warn(f"{path}: unreadable recorded takes ({exc}); recording them again",
                          stacklevel=2)  # fmt: skip
    if pool is None:
        on_disk = False  # absent or damaged: (re)written below
        if progress is None:
            from ..progress import Bar

            with Bar(cfg["pool_users"], "recording GestureRecognition-v0's takes",
                     unit="user") as bar:  # fmt: skip
                pool = _record_pool(cfg, bar)
        else:
            pool = _record_pool(cfg, progress)
    if path is not None and not on_disk:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")
        np.savez_compressed(tmp, **_pool_arrays(pool))
        tmp.replace(path)  # whole or not at all, whoever writes last
    _POOLS[key] = pool
    return pool


def _record_pool(cfg: dict, progress=None) -> list[dict]:
    from ..recognition import Recognizer
    from ..sim.users import Population
    from ..sim.world import World

    names = [*cfg["gestures"], *cfg["untaught"], *cfg["everyday"]]
    users = Population(cfg["preset"], seed=cfg["pool_seed"]).draw(cfg["pool_users"])
    pool = []
    for u, user in enumerate(users):
        seed = cfg["pool_seed"] * 100_003 + u
        rng = np.random.default_rng(seed)
        recognizer = Recognizer(exact_costs=True)
        with World(seed=seed) as world:
            robot = _taught_robot(world, user, cfg, recognizer, rng)
            teach = {g: recognizer.examples(g)[0].sequence for g in cfg["gestures"]}
            takes: dict[str, list[np.ndarray]] = {n: [] for n in names}
            for _ in range(cfg["takes_each"]):
                for name in names:
                    got = robot.command(name)
                    if got is not None:
                        takes[name].append(got[0])
        pool.append({"teach": teach, "takes": takes})
        if progress:
            progress(u + 1, len(users))
    return pool


def _pool_arrays(pool: list[dict]) -> dict[str, np.ndarray]:
    out = {}
    for u, user in enumerate(pool):
        for g, seq in user["teach"].items():
            out[f"u{u}/teach/{g}"] = seq
        for name, takes in user["takes"].items():
            out[f"u{u}/count/{name}"] = np.array(len(takes))
            for k, seq in enumerate(takes):
                out[f"u{u}/take/{name}/{k}"] = seq
    return out


def _read_pool(path) -> list[dict]:
    """The pool :func:`_pool_arrays` wrote; raises on a damaged or incomplete file."""
    with np.load(path, allow_pickle=False) as z:
        users: dict[int, dict] = {}
        for key in z.files:
            u, kind, name, *rest = key.split("/")
            user = users.setdefault(int(u[1:]), {"teach": {}, "takes": {}})
            if kind == "teach":
                user["teach"][name] = z[key]
            elif kind == "count":
                user["takes"].setdefault(name, [None] * int(z[key]))
        for key in z.files:
            u, kind, name, *rest = key.split("/")
            if kind == "take":
                users[int(u[1:])]["takes"][name][int(rest[0])] = z[key]
    pool = [users[u] for u in sorted(users)]
    if not pool or any(t is None for user in pool for ts in user["takes"].values() for t in ts):
        raise ValueError("incomplete recording")
    return pool
