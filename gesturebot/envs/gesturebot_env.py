"""``gesturebot/GestureBot-v0``: the agent drives the robot while a simulated user commands it.

Each episode: a user is drawn from a population (seeded by ``reset(seed=...)``), stands in
front of the robot and, during ``reset``, teaches it the configured gestures through the
real tracker, controller and recogniser (about 40 simulated seconds, the base still).
Then every :meth:`step` is 0.1 s of the robot's own loop
(:class:`~gesturebot.interaction.loop.InteractionLoop`, three ticks at the tracker's 30 Hz):
the user keeps commanding (attention pose, gesture, idle — waiting whenever the tracker has
lost them), the controller segments, the recogniser decides, the loop notices lost users
from frames stopping, and the agent's action drives the base. The loop runs the commanded
behaviour — under its watchdog and path guard, with the re-centring turn after it — on a
shadow of the base that moves nothing: what it commands is the reference the agent is
rewarded for following.

Actions (``action_type``): ``"continuous"`` (default) — (v / 0.7 m/s, ω / π rad/s) in
[−1, 1]², the Kobuki's limits normalised; ``"discrete"`` — 0 stay (stop), k ≥ 1 start
the k-th registered behaviour (``env.behaviour_names``, fixed when the env is made; it
then runs to its end, or until 0 or another behaviour is chosen).

Reward per step (each term in ``info["reward_terms"]``, weights in the config):

* ``follow`` — while a recognised command is active: −|a − a_ref|² (normalised), where
  a_ref is what the loop commands now for the behaviour (and the turn back to the user
  after it), run closed-loop on the robot's own odometry (so the reference adapts to where
  the robot really is); the command ends when the loop reports the behaviour finished
  (``+complete`` once) or cancelled (a watchdog: the user left the view; no bonus);
* ``tracked`` — +1 while the tracker has the user;
* ``wrong_motion`` — −(|v|/v_max + |ω|/ω_max) while no command is active.

Physics: PyBullet steps at ``physics_hz`` (default 120 Hz, half the scenarios' 240 Hz: an
env step is 12 physics steps, the env about 1.3× faster; under random driving the base's
path strays 0.5–1.5 % of the distance driven from a 480 Hz world's, about three times the
240 Hz world's error — docs/envs.md). ``config={"physics_hz": 240}`` gives the scenarios'
physics rate; multiples of 30 from 120 to 1980 Hz are accepted.

Observation: pluggable (``observation``: "vector" default, or "dict"), see
:mod:`gesturebot.envs.observations`.
"""

from __future__ import annotations

import math
from copy import deepcopy
from typing import ClassVar

import gymnasium as gym
import numpy as np

from ..interaction.base import BaseDriver, DriveLimits, Odometry
from ..interaction.behaviours import BEHAVIOURS, make
from ..interaction.loop import InteractionLoop
from ..paper import PAPER_GESTURES
from ..sim.users import STANDING_DISTANCE_M
from .observations import OBSERVATIONS

__all__ = ["BEHAVIOUR_NAMES", "GestureBotEnv", "default_config"]

BEHAVIOUR_NAMES = PAPER_GESTURES  # each taught gesture means the behaviour of its name
STEP_S = 0.1


def default_config() -> dict:
    """The env's configuration; ``gym.make(..., config={...})`` and
    ``reset(options={"config": {...}})`` merge changes into it."""
    return {
        "preset": "novice",  # user population preset
        "gestures": list(BEHAVIOUR_NAMES),  # taught at reset, each meaning that behaviour
        "commands": 4,  # commands per episode
        "distance": STANDING_DISTANCE_M,  # m between robot and user
        "render_depth": False,  # render depth + segmentation (occlusion) in the tracker
        "calibration_delay": 3.0,
        "physics_hz": 120.0,  # PyBullet steps per simulated second (the scenarios' is 240)
        "action_type": "continuous",
        "observation": "vector",
        "max_steps": 1200,  # 120 s
        "weights": {"follow": 1.0, "complete": 5.0, "tracked": 0.1, "wrong_motion": 0.2},
    }


#: What a config pickled before the env had its own physics rate lacks: it ran at 240 Hz.
_BEFORE_PHYSICS_HZ = {"physics_hz": 240.0}


def _merge(base: dict, changes: dict | None) -> dict:
    out = deepcopy(base)
    for k, v in (changes or {}).items():
        if k not in out:
            raise KeyError(f"unknown config key {k!r}; known: {', '.join(out)}")
        out[k] = {**out[k], **v} if isinstance(out[k], dict) else v
    return out


class _Shadow(BaseDriver):
    """A driver that only records what it is told: runs a reference behaviour on the real
    robot's odometry without moving it."""

    def __init__(self, robot) -> None:
        self.robot = robot
        self.limits = robot.limits
        self.last = (0.0, 0.0)

    def command(self, v: float, omega: float) -> None:
        lim = self.limits
        self.last = (
            max(-lim.max_speed, min(lim.max_speed, v)),
            max(-lim.max_turn_rate, min(lim.max_turn_rate, omega)),
        )

    def odometry(self) -> Odometry:
        return self.robot.odometry()


class GestureBotEnv(gym.Env):
    """See the module docstring."""

    metadata: ClassVar[dict] = {
        "render_modes": ["rgb_array", "depth"],
        "render_fps": round(1 / STEP_S),
    }

    def __init__(self, config: dict | None = None, render_mode: str | None = None) -> None:
        self._base_config = _merge(default_config(), config)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        lim = DriveLimits()
        self._scale = np.array([lim.max_speed, lim.max_turn_rate])  # actions are normalised
        self._configure(self._base_config)
        self._world = None
        self._replay: tuple | None = None

    def _configure(self, cfg: dict) -> None:
        """Check ``cfg`` and make it the config in force, with its spaces. A refused
        config raises before anything of the env changes."""
        from ..sim.world import LOOP_PHYSICS_HZ, loop_physics_hz_ok  # PyBullet when built

        gestures = cfg["gestures"]
        if isinstance(gestures, str) or not isinstance(gestures, list | tuple):
            raise TypeError(f"gestures must be a list of behaviour names, got {gestures!r}")
        for g in gestures:
            if g not in BEHAVIOURS:
                raise KeyError(
                    f"gesture {g!r} has no behaviour of that name; known: {', '.join(BEHAVIOURS)}"
                )
        if not loop_physics_hz_ok(cfg["physics_hz"]):
            raise ValueError(f"physics_hz must be {LOOP_PHYSICS_HZ}, got {cfg['physics_hz']!r}")
        names = None
        if cfg["action_type"] == "continuous":  # normalised: (v / v_max, ω / ω_max)
            action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        elif cfg["action_type"] == "discrete":  # stay, or one of the registered behaviours
            names = tuple(BEHAVIOURS)
            action_space = gym.spaces.Discrete(1 + len(names))
        else:
            raise ValueError("action_type must be 'continuous' or 'discrete'")
        observation = cfg["observation"]
        if not isinstance(observation, str) or observation not in OBSERVATIONS:
            raise KeyError(f"unknown observation {observation!r}; known: {', '.join(OBSERVATIONS)}")
        observer = OBSERVATIONS[observation](list(gestures))
        cfg["physics_hz"] = float(cfg["physics_hz"])
        self.config = cfg
        if names is not None:
            self.behaviour_names = names
        self.action_space, self.observer = action_space, observer
        self.observation_space = observer.space()

    # -- gymnasium API ------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        changes = (options or {}).get("config")
        if changes:  # a refused config raises here, before anything changes
            self._configure(_merge(self._base_config, changes))
        super().reset(seed=seed)
        episode_seed = int(self.np_random.integers(2**31 - 1))
        # what rebuilds this episode exactly (pickling): its seed, the config in force, the
        # generator's state for later resets, and the actions since
        self._replay = (
            episode_seed,
            deepcopy(self.config),
            deepcopy(self.np_random.bit_generator.state),
            [],
        )
        self._build(episode_seed)
        return self.observer.observe(self), self._info({})

    def step(self, action):
        if self._world is None:
            raise RuntimeError("call reset() before step()")
        v, omega = self._apply(action)  # raises on a bad action, which is then not recorded
        if self._replay is not None:
            self._replay[3].append(np.asarray(action).tolist())
        w = self.config["weights"]
        terms = {"follow": 0.0, "complete": 0.0, "tracked": 0.0, "wrong_motion": 0.0}
        lim = self.robot.limits
        # the world advances one step; the user acts; the loop decides and runs the reference
        active = self._commanded is not None
        self._ended = None
        self._advance(STEP_S)
        if active or self._commanded is not None:
            ref = self._shadow.last if self.loop.busy else (0.0, 0.0)
            terms["follow"] = -w["follow"] * (
                ((v - ref[0]) / lim.max_speed) ** 2 + ((omega - ref[1]) / lim.max_turn_rate) ** 2
            )
            if self._ended == "behaviour_finished":
                terms["complete"] = w["complete"]
        else:
            terms["wrong_motion"] = -w["wrong_motion"] * (
                abs(v) / lim.max_speed + abs(omega) / lim.max_turn_rate
            )
        if self.tracker.state_of(self.human).state == "tracked":
            terms["tracked"] = w["tracked"]
        self._steps += 1
        reward = float(sum(terms.values()))
        terminated = (
            self._commands_done >= self.config["commands"]
            and not self.loop.busy
            and self.human.script is None
            and self.controller.state == "waiting"
        )  # the last command has been performed, decided and carried out
        truncated = self._steps >= self.config["max_steps"] and not terminated
        return self.observer.observe(self), reward, terminated, truncated, self._info(terms)

    def render(self):
        if self.render_mode is None or self._world is None:
            return None
        if self.render_mode == "rgb_array":
            x, y, yaw = self.robot.true_pose()
            eye = (
                x - 1.6 * math.cos(yaw) - 0.8 * math.sin(yaw),
                y - 1.6 * math.sin(yaw) + 0.8 * math.cos(yaw),
                1.6,
            )
            return self._world.render_view(
                eye=eye,
                target=(x + 2.0 * math.cos(yaw), y + 2.0 * math.sin(yaw), 0.8),
                width=320,
                height=240,
            )
        from ..sim.picture import colorize_depth, draw_skeleton

        image = self.tracker.image
        if image is None:  # no rendering in the tracker: render one depth frame now, with
            # a throwaway generator, so that looking never changes what happens next
            saved = self.tracker._image_rng
            self.tracker._image_rng = np.random.default_rng(0)
            try:
                image = self.tracker._render(self._world.time, *self.robot.camera_pose())
            finally:
                self.tracker._image_rng = saved
        rgb = colorize_depth(image.depth)
        if self._last_frame is not None:
            draw_skeleton(rgb, self._last_frame, self.tracker.camera)
        return rgb

    def close(self) -> None:
        if self._world is not None:
            self._world.close()
            self._world = None

    # -- pickling: the env is rebuilt from its seed and the actions since reset ------------
    def __getstate__(self):
        return {
            "config": self._base_config,
            "current": self.config,
            "render_mode": self.render_mode,
            "replay": self._replay,
            "np_random_state": None,
        }

    def __setstate__(self, state):
        self.__init__({**_BEFORE_PHYSICS_HZ, **state["config"]}, state["render_mode"])
        replay = state["replay"]
        if replay is not None:
            episode_seed, config, rng_state, actions = replay
            self._configure(deepcopy({**_BEFORE_PHYSICS_HZ, **config}))
            self._np_random = np.random.Generator(np.random.PCG64())
            self._np_random.bit_generator.state = deepcopy(rng_state)
            self._replay = (episode_seed, deepcopy(config), deepcopy(rng_state), [])
            self._build(episode_seed)
            for a in actions:
                continuous = self.config["action_type"] == "continuous"
                self.step(np.asarray(a, dtype=np.float64) if continuous else int(a))

    # -- internals --------------------------------------------------------------------------
    def _build(self, episode_seed: int) -> None:
        from ..recognition import Recognizer
        from ..sim.tracker import TrackerConfig
        from ..sim.users import Population
        from ..sim.world import World

        self.close()
        cfg = self.config
        self._rng = np.random.default_rng(episode_seed)
        self.user = Population(cfg["preset"], seed=episode_seed).draw(1)[0]
        self._world = World(seed=episode_seed, physics_hz=float(cfg["physics_hz"]))
        self.robot = self._world.add_turtlebot()
        self.human = self._world.add_humanoid(self.user.height, x=cfg["distance"])
        render = bool(cfg["render_depth"])
        tracker_cfg = TrackerConfig(calibration_delay=cfg["calibration_delay"], occlusion=render)
        self.tracker = self._world.add_tracker(self.robot, tracker_cfg, render=render)
        self.recognizer = Recognizer(exact_costs=True, clock=lambda: self._world.time)
        self._answer: str | None = None
        self._shadow = _Shadow(self.robot)
        self.loop = InteractionLoop(
            self.recognizer, self._shadow, ask=lambda options: self._answer,
            behaviours=list(cfg["gestures"]),
        )  # fmt: skip
        self.controller = self.loop.controller
        self._commanded: str | None = None  # the command whose reference is active
        self._ended: str | None = None  # how it ended in this step
        self._last_frame = None
        self._last_decision: str | None = None  # "reject", a gesture, or None
        self._decided_at: float | None = None  # when (s)
        self._behaviour = None  # discrete actions: the behaviour the agent runs
        self._steps = 0
        self._commands_done = 0
        self._script_end = 0.0
        self._intended: str | None = None
        # teaching, inside reset: the base stays still
        self._world.run(cfg["calibration_delay"] + 0.5)
        for g in cfg["gestures"]:
            self._answer = g
            self._perform("t_pose", g, training=True)
            self._advance(self._script_end - self._world.time + 1.0)
        self._answer = None

    def _perform(self, pose: str, gesture: str, training: bool) -> None:
        from ..sim.users import sequence

        hold = self.user.hold(pose, self._rng)
        perf = sequence(
            self.user, [("pose", pose, hold), ("gesture", gesture, training)], self._rng
        )
        self.human.script = perf.script(self._world.time, self.human.pose())
        self._script_end = self._world.time + perf.duration
        self._intended = gesture if not training else None

    def _advance(self, seconds: float) -> None:
        """Run the world for ``seconds``, stepping the robot's loop with the tracker's
        frames at each 30 Hz tick, and keep the user's commands coming."""
        end = self._world.time + max(0.0, seconds)
        while self._world.time < end - 1e-9:
            self._world.run(1.0 / 30.0)
            if self._world.time >= self._script_end and self.human.script is not None:
                self.human.script = None
            frames = self.tracker.poll()
            for f in frames:
                if self.tracker.owner(f.user_id) is self.human:
                    self._last_frame = f
            for e in self.loop.step(self._world.time, frames):
                self._on_event(e)
        self._maybe_command()

    def _on_event(self, e) -> None:
        if e.kind == "recognised":
            self._last_decision, self._decided_at = e.label, e.time
        elif e.kind == "rejected":
            self._last_decision, self._decided_at = "reject", e.time
        if e.kind == "behaviour_started":
            self._commanded = e.label
        elif e.kind in ("behaviour_finished", "behaviour_cancelled"):
            self._commanded = None
            self._ended = e.kind

    def _maybe_command(self) -> None:
        """The simulated user starts the next command when idle, tracked and not waiting
        for the robot."""
        if (
            self._answer is not None
            or self.human.script is not None
            or not self.loop.idle
            or self._commands_done >= self.config["commands"]
        ):
            return
        if self.tracker.state_of(self.human).state != "tracked":
            return
        g = self.config["gestures"][int(self._rng.integers(len(self.config["gestures"])))]
        self._perform("attention", g, training=False)
        self._commands_done += 1

    def _apply(self, action) -> tuple[float, float]:
        if self.config["action_type"] == "continuous":
            a = np.asarray(action, dtype=np.float64).reshape(2)
            if not np.all(np.isfinite(a)):
                raise ValueError(f"action must be finite, got {action!r}")
            a = np.clip(a, -1.0, 1.0) * self._scale
            v, omega = float(a[0]), float(a[1])
            self.robot.command(v, omega)
            return v, omega
        k = int(action)
        if not self.action_space.contains(k):
            raise ValueError(f"action must be 0–{self.action_space.n - 1}, got {action!r}")
        if k == 0:
            self._behaviour = None
        elif self._behaviour is None or self._behaviour.name != self.behaviour_names[k - 1]:
            self._behaviour = make(self.behaviour_names[k - 1])
        if self._behaviour is not None and not self._behaviour.step(self.robot):
            self._behaviour = None
        if self._behaviour is None:
            self.robot.stop()
            return 0.0, 0.0
        return self.robot.ramped_command()

    def _info(self, terms: dict) -> dict:
        st = self.tracker.state_of(self.human)
        return {
            "reward_terms": terms,
            "commanded": self._commanded,
            "last_decision": self._last_decision,
            "user_tracked": st.state == "tracked",
            "commands_given": self._commands_done,
            "time": self._world.time,
        }
