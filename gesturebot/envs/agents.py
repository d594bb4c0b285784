"""Example agents for the environments, their returns over fixed seeds, and the
environments' speed (``gesturebot env-agents``, ``gesturebot bench-env``).

* GestureBot-v0: a **random** agent (uniform actions) and a **scripted** agent that reads
  the commanded gesture from the observation (the one-hot and the "command active" flag),
  runs that behaviour closed-loop on the observed odometry and then turns to face the
  user (their torso in the observation), a simpler version of the loop's re-centring —
  using nothing but the observation.
* GestureRecognition-v0: a random agent, the paper's rule (the lowest J if < 1), and
  "accept always" (the lowest J, whatever it is).
"""

from __future__ import annotations

import time

import numpy as np

from ..interaction.base import BaseDriver, DriveLimits, Odometry
from ..interaction.behaviours import face_user, make
from ..paper import PAPER_GESTURES

__all__ = ["ScriptedAgent", "evaluate", "main_bench_env", "main_env_agents", "physics_fidelity"]

SEEDS = (0, 1, 2)


class _ObservedDriver(BaseDriver):
    def __init__(self) -> None:
        self.limits = DriveLimits()
        self.odom = Odometry(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self.cmd = (0.0, 0.0)

    def command(self, v: float, omega: float) -> None:
        self.cmd = (v, omega)

    def odometry(self) -> Odometry:
        return self.odom


class ScriptedAgent:
    """Runs the commanded behaviour, then turns to face the user (while the command stays
    active, once the tracker sees them: a simpler version of the loop's re-centring, which
    waits for a fresh frame after the base stops and may drive back into range), from the
    observation alone (vector observation)."""

    def __init__(self, gestures: list[str]) -> None:
        self.gestures = gestures
        self.driver = _ObservedDriver()
        self.behaviour = None
        self.label: str | None = None
        self.turned = False  # the turn back to the user has been started
        self.t = 0.0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        self.t += 0.1
        x, y, c, s, v, w = (float(u) for u in obs[:6])
        self.driver.odom = Odometry(self.t, x, y, float(np.arctan2(s, c)), v, w)
        active = obs[16] > 0.5
        onehot = obs[22 : 22 + len(self.gestures)]
        label = self.gestures[int(np.argmax(onehot))] if active and onehot.max() > 0.5 else None
        if label is None:
            self.behaviour, self.label = None, None
            return np.zeros(2, dtype=np.float32)
        if label != self.label:
            self.behaviour, self.label, self.turned = make(label), label, False
        if self.behaviour is None and not self.turned and obs[6] > 0.5:
            # the behaviour is over but the command is not: the loop waits to face the user
            self.behaviour, self.turned = face_user(obs[7:10]), True
        if self.behaviour is not None and not self.behaviour.step(self.driver):
            self.behaviour = None
        cmd = self.driver.cmd if self.behaviour else (0.0, 0.0)
        lim = self.driver.limits  # the action space is normalised to the limits
        return np.asarray((cmd[0] / lim.max_speed, cmd[1] / lim.max_turn_rate), dtype=np.float32)


def evaluate(env_id: str, make_agent, seeds=SEEDS, **kwargs) -> list[float]:
    """The return of ``make_agent(env)`` on ``env_id`` for each seed."""
    import gymnasium as gym

    returns = []
    for seed in seeds:
        env = gym.make(env_id, **kwargs)
        env.action_space.seed(seed)
        agent = make_agent(env)
        obs, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(agent(obs))
            total += float(r)
            done = term or trunc
        env.close()
        returns.append(total)
    return returns


def main_env_agents(args) -> int:
    from . import register_envs

    register_envs()

    from .recognition_env import paper_rule

    gestures = list(PAPER_GESTURES)
    rows = [
        ("GestureBot-v0", "random", lambda env: lambda obs: env.action_space.sample()),
        ("GestureBot-v0", "scripted", lambda env: ScriptedAgent(gestures)),
        ("GestureRecognition-v0", "random", lambda env: lambda obs: env.action_space.sample()),
        ("GestureRecognition-v0", "paper rule", lambda env: lambda obs: paper_rule(obs, 4)),
        (
            "GestureRecognition-v0",
            "accept always",
            lambda env: lambda obs: int(np.argmin(obs[:4])) + 1,
        ),
    ]
    seeds = tuple(range(args.seeds))
    print(f"returns over seeds {list(seeds)}", flush=True)
    print(f"  {'env':<24}{'agent':<15}{'mean':>9}   per seed")
    for env_name, agent, factory in rows:
        rets = evaluate(f"gesturebot/{env_name}", factory, seeds)
        print(
            f"  {env_name:<24}{agent:<15}{np.mean(rets):9.1f}   "
            + ", ".join(f"{r:.1f}" for r in rets),
            flush=True,
        )
    return 0


class _PhysicsClock:
    """Times every ``pybullet.stepSimulation`` while in use (a single process): the share
    of an env step that is physics, whatever the rest of the code does."""

    def __init__(self) -> None:
        self.seconds, self.calls = 0.0, 0

    def __enter__(self):
        import pybullet

        self._module, self._real = pybullet, pybullet.stepSimulation

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return self._real(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - t0
                self.calls += 1

        pybullet.stepSimulation = timed
        return self

    def __exit__(self, *exc) -> None:
        self._module.stepSimulation = self._real


def _steps_per_second(env_id: str, steps: int, vector: int = 0, clock=None, **kwargs) -> float:
    import gymnasium as gym

    if vector:
        envs = gym.make_vec(env_id, num_envs=vector, vectorization_mode="async", **kwargs)
        envs.reset(seed=0)
        envs.action_space.seed(0)
        t0 = time.perf_counter()
        for _ in range(steps):
            envs.step(envs.action_space.sample())
        dt = time.perf_counter() - t0
        envs.close()
        return steps * vector / dt
    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    if clock is not None:
        clock.seconds, clock.calls = 0.0, 0
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    dt = time.perf_counter() - t0
    env.close()
    return steps / dt


def _random_drive(physics_hz: float, seed: int, seconds: float) -> np.ndarray:
    """The base's true (x m, y m, yaw rad) every 0.1 s, shape (10·seconds, 3), while it is
    commanded a random (v, ω) each second (v in −0.3…0.5 m/s, ω in −1.5…1.5 rad/s)."""
    from ..sim.world import World

    rng = np.random.default_rng(seed)
    out = []
    with World(seed=1, physics_hz=physics_hz) as world:
        robot = world.add_turtlebot()
        for k in range(round(seconds * 10)):
            if k % 10 == 0:
                v, omega = rng.uniform(-0.3, 0.5), rng.uniform(-1.5, 1.5)
            robot.command(v, omega)
            world.run(0.1)
            out.append(robot.true_pose())
    return np.asarray(out)


def physics_fidelity(rates=(120.0, 240.0), reference_hz: float = 480.0, seeds=(3, 4, 5),
                     seconds: float = 60.0) -> dict[float, list[tuple]]:  # fmt: skip
    """How far the base's path at each of ``rates`` (Hz) strays from the same random drive
    at ``reference_hz`` (driven once per seed): per rate, per seed (largest position gap m,
    largest heading gap rad, metres driven at the reference rate)."""
    out: dict[float, list[tuple[float, float, float]]] = {hz: [] for hz in rates}
    for seed in seeds:
        ref = _random_drive(reference_hz, seed, seconds)
        driven = float(np.hypot(*np.diff(ref[:, :2], axis=0).T).sum())
        for hz in rates:
            got = _random_drive(hz, seed, seconds)
            gap = np.hypot(*(got[:, :2] - ref[:, :2]).T)
            yaw = np.abs(np.angle(np.exp(1j * (got[:, 2] - ref[:, 2]))))
            out[hz].append((float(gap.max()), float(yaw.max()), driven))
    return out


def main_bench_env(args) -> int:
    from . import register_envs

    register_envs()

    n = args.steps
    print(f"env steps per second ({n} steps per run, resets excluded at the start)", flush=True)
    cases = [
        ("GestureBot-v0, no rendering", "gesturebot/GestureBot-v0", 0, {}),
        ("GestureBot-v0, no rendering, 240 Hz physics", "gesturebot/GestureBot-v0", 0,
         {"config": {"physics_hz": 240.0}}),
        (
            "GestureBot-v0, depth rendered",
            "gesturebot/GestureBot-v0",
            0,
            {"config": {"render_depth": True}},
        ),
        ("GestureBot-v0, no rendering, 2 async", "gesturebot/GestureBot-v0", 2, {}),
        ("GestureRecognition-v0, recorded takes", "gesturebot/GestureRecognition-v0", 0, {}),
        ("GestureRecognition-v0, recorded, 2 async", "gesturebot/GestureRecognition-v0", 2,
         {}),
        ("GestureRecognition-v0, simulated takes", "gesturebot/GestureRecognition-v0", 0,
         {"config": {"takes": "simulated"}}),
    ]  # fmt: skip
    goals = {"GestureBot-v0, no rendering": "  (120 Hz physics; goal ≥ 800 on one core; 404 at "
             "240 Hz when issue 26 was filed)",
             "GestureBot-v0, no rendering, 240 Hz physics": "  (the scenarios' rate)",
             "GestureRecognition-v0, recorded takes": "  (goal ≥ 1000 on one core; 5 when "
             "issue 26 was filed)"}  # fmt: skip
    # the recorded takes are recorded once (a minute or two) into the user's cache, before
    # anything is timed; later runs read them
    from .recognition_env import default_config, recorded_pool

    recorded_pool(default_config())
    for label, env_id, vec, kw in cases:
        # simulated takes: the cost is in the resets (each performs an episode's takes, some
        # seconds), so time three episodes, two resets included
        steps = n if "simulated" not in label else 3 * default_config()["inputs"]
        timed = label.startswith("GestureBot-v0, no rendering") and not vec
        if timed:
            with _PhysicsClock() as clock:
                sps = _steps_per_second(env_id, steps, vec, clock=clock, **kw)
        else:
            sps = _steps_per_second(env_id, steps, vec, **kw)
        print(f"  {label:<46}{sps:9.0f} steps/s{goals.get(label, '')}", flush=True)
        if timed and clock.calls:
            # what PyBullet's physics alone leaves: 12 (24) steps of 1/120 (1/240) s a step
            print(f"    (physics: {clock.calls / steps:.1f} PyBullet steps per env step, "
                  f"{clock.seconds / clock.calls * 1e6:.0f} µs each, "
                  f"{clock.seconds * sps / steps * 100:.0f} % of the time: physics alone "
                  f"allows {steps / clock.seconds:.0f} steps/s)", flush=True)  # fmt: skip
    # what the env's coarser physics costs: the base's path on a random drive, per seed
    print(
        "the base's true path over 60 s of random driving against the same at 480 Hz "
        "(seeds 3, 4, 5: largest gap, largest heading gap, metres driven):",
        flush=True,
    )
    for hz, rows in physics_fidelity((120.0, 240.0)).items():
        print(f"  {hz:.0f} Hz: " + ", ".join(
            f"{g * 100:.1f} cm / {np.degrees(y):.1f}° of {d:.1f} m" for g, y, d in rows),
            flush=True)  # fmt: skip
    return 0
