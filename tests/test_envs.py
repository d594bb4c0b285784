"""The gymnasium environments: first-class citizens (check_env, seeding, pickling, vector
envs), and agents that do what the user asked are rewarded for it."""

from __future__ import annotations

import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import gesturebot  # noqa: F401 - registers the environments
from gesturebot.envs.agents import ScriptedAgent, evaluate
from gesturebot.envs.recognition_env import paper_rule
from gesturebot.sim.users import STANDING_DISTANCE_M

BOT = "gesturebot/GestureBot-v0"
REC = "gesturebot/GestureRecognition-v0"
SHORT = {"commands": 2, "max_steps": 400}
QUICK_REC = {"inputs": 6, "gestures": ["move_right", "rotate_in_circle"], "takes": "simulated"}
# recorded takes: a small population, kept in this process only
RECORDED = {
    "inputs": 6,
    "gestures": ["move_right", "rotate_in_circle"],
    "pool_users": 2,
    "takes_each": 1,
    "cache": None,
    "untaught": ["wave"],
    "everyday": ["check_watch"],
}
GESTURES = ["move_right", "move_left", "turn_back_and_forth", "rotate_in_circle"]


@pytest.mark.parametrize("env_id, config", [(BOT, SHORT), (REC, QUICK_REC), (REC, RECORDED)])
def test_check_env_passes_without_warnings(env_id, config):
    env = gym.make(env_id, config=config)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []
    env.close()


def rollout(env, actions):
    out = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs.tobytes(), r, term, trunc, info.get("commands_given")))
        if term or trunc:
            break
    return out


def test_same_seed_and_actions_give_identical_rollouts_even_after_pickling():
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1.0, 1.0, 2).astype(np.float32) for _ in range(60)]
    a = gym.make(BOT, config=SHORT)
    b = gym.make(BOT, config=SHORT)
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=5)
    assert oa.tobytes() == ob.tobytes()
    first_a, first_b = rollout(a, actions[:30]), rollout(b, actions[:30])
    assert first_a == first_b
    c = pickle.loads(pickle.dumps(a.unwrapped))  # rebuilt from its seed and its actions
    assert rollout(a, actions[30:]) == rollout(c, actions[30:])
    other = gym.make(BOT, config=SHORT)
    oo, _ = other.reset(seed=6)
    assert oo.tobytes() != oa.tobytes() or rollout(other, actions[:30]) != first_a
    for env in (a, b, c, other):
        env.close()


def test_the_recognition_env_replays_after_pickling():
    env = gym.make(REC, config=QUICK_REC)
    env.reset(seed=2)
    env.step(1)
    copy = pickle.loads(pickle.dumps(env.unwrapped))
    for k in (0, 2, 1):
        x, y = env.step(k), copy.step(k)
        assert x[0].tobytes() == y[0].tobytes() and x[1:4] == y[1:4]


def test_the_recognition_env_segments_as_the_robot_does():
    env = gym.make(REC, config=QUICK_REC).unwrapped
    obs, _ = env.reset(seed=0)
    assert env.config["distance"] == STANDING_DISTANCE_M
    kinds = [e.kind for e in env.events]
    assert kinds.count("labelled") == 2  # taught through the loop: T-pose, gesture, idle
    # every input is the controller's segment: its "recorded" event after the attention pose
    assert len(env.recorded) == 6 and {e.kind for e in env.recorded} == {"recorded"}
    assert kinds.count("command_started") >= 6
    # the loop classified but learned nothing: the agent decides (and learns) in step
    decided = [e for e in env.events if e.kind == "recognised"]
    assert decided and not any(e.learned for e in decided)
    assert [len(env.recognizer.examples(g)) for g in QUICK_REC["gestures"]] == [1, 1]
    done = False
    for rec in env.recorded:
        assert not done
        # the input's length (obs: duration / 10 s) is the recording's, at 10 Hz
        assert round(float(obs[2]) * 100) == int(np.floor(rec.duration * 10 + 1e-9)) + 1
        obs, _, done, _, _ = env.step(1)  # accepted: learned as move_right
    assert done and len(env.recognizer.examples("move_right")) > 1


def test_recorded_takes_replay_the_loop_s_segments_deterministically(tmp_path):
    """Recorded takes: every user of the pool was taught and commanded through the loop
    once; episodes draw a user and their takes (fresh tempo and noise), the same seed gives
    the same episode, pickling replays, and the cache file gives the same pool in a new
    process (here: a cleared memo) — or, damaged, is recorded again with a warning."""
    from gesturebot.envs import recognition_env as renv

    cfg = {**RECORDED, "cache": str(tmp_path)}
    pool = renv.recorded_pool({**renv.default_config(), **cfg})
    assert len(pool) == 2
    for user in pool:
        assert set(user["teach"]) == set(cfg["gestures"])
        assert all(t.ndim == 2 and t.shape[1] == 6 for ts in user["takes"].values() for t in ts)
    a, b = gym.make(REC, config=cfg), gym.make(REC, config=cfg)
    oa, ia = a.reset(seed=3)
    ob, ib = b.reset(seed=3)
    assert oa.tobytes() == ob.tobytes() and ia == ib
    actions = [1, 0, 2, 1, 0, 2]
    ra = [a.step(k)[:4] for k in actions[:2]]
    rb = [b.step(k)[:4] for k in actions[:2]]
    assert [(o.tobytes(), *rest) for o, *rest in ra] == [(o.tobytes(), *rest) for o, *rest in rb]
    copy = pickle.loads(pickle.dumps(a.unwrapped))
    for k in actions[2:]:
        x, y = a.step(k), copy.step(k)
        assert x[0].tobytes() == y[0].tobytes() and x[1:4] == y[1:4]
        if x[2]:
            break
    (cached,) = tmp_path.glob("recognition-pool-*.npz")
    renv._POOLS.clear()  # a new process: read from the file
    again = renv.recorded_pool({**renv.default_config(), **cfg})
    assert all(np.array_equal(again[u]["teach"][g], pool[u]["teach"][g])
               for u in range(2) for g in cfg["gestures"])  # fmt: skip
    cached.write_bytes(cached.read_bytes()[:100])  # damaged
    renv._POOLS.clear()
    with pytest.warns(UserWarning, match="recording them again"):
        renv.recorded_pool({**renv.default_config(), **cfg})
    assert np.load(cached)  # written whole again
    with pytest.raises(ValueError, match="takes must be"):
        gym.make(REC, config={**cfg, "takes": "dreamt"}).reset(seed=0)


def test_async_vector_envs_run():
    envs = gym.make_vec(BOT, num_envs=2, vectorization_mode="async", config=SHORT)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (2, 26)
    for _ in range(5):
        obs, reward, *_ = envs.step(envs.action_space.sample())
    assert reward.shape == (2,) and np.all(np.isfinite(reward))
    envs.close()


def test_the_scripted_agent_earns_more_than_the_random_agent():
    random_returns = evaluate(BOT, lambda env: lambda obs: env.action_space.sample(), seeds=(0,),
                              config=SHORT)  # fmt: skip
    scripted = evaluate(BOT, lambda env: ScriptedAgent(GESTURES), seeds=(0,), config=SHORT)
    assert scripted[0] > random_returns[0] + 50


def test_the_scripted_agent_follows_the_whole_reference_turn_back_included():
    """The loop turns back to face its user after a behaviour; an agent that stops when its
    behaviour ends leaves the reference waiting for that turn until the behaviour's
    timeout, penalised step after step. The scripted agent makes the turn: every command
    it follows completes, and what it does differs little from the reference. (An expert
    gives the commands: a novice holds the attention pose too briefly now and then, and
    a command the robot never heard is the user's miss, not the agent's.)"""
    env = gym.make(BOT, config={"commands": 2, "preset": "expert"})
    agent = ScriptedAgent(GESTURES)
    obs, _ = env.reset(seed=0)
    terms, done = {}, False
    while not done:
        obs, _, term, trunc, info = env.step(agent(obs))
        for k, v in info["reward_terms"].items():
            terms[k] = terms.get(k, 0.0) + v
        done = term or trunc
    env.close()
    assert term and not trunc  # both commands given and ended before max_steps
    assert terms["complete"] == 2 * 5.0  # both completed (weight 5)
    assert terms["follow"] > -2.0  # the agent before, which did not turn back: -6.3 here


def test_the_paper_rule_beats_a_random_decision_rule():
    paper = evaluate(REC, lambda env: lambda obs: paper_rule(obs, 2), seeds=(0, 1),
                     config=QUICK_REC)  # fmt: skip
    rand = evaluate(REC, lambda env: lambda obs: env.action_space.sample(), seeds=(0, 1),
                    config=QUICK_REC)  # fmt: skip
    assert np.mean(paper) > np.mean(rand)


def test_reward_terms_are_reported_and_follow_the_docs():
    env = gym.make(BOT, config=SHORT)
    env.reset(seed=1)
    _, r, _, _, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
    terms = info["reward_terms"]
    assert set(terms) == {"follow", "complete", "tracked", "wrong_motion"}
    assert r == pytest.approx(sum(terms.values()))
    assert terms["wrong_motion"] < 0  # driving with no command active is wrong motion
    env.close()


@pytest.mark.parametrize("mode, shape", [("rgb_array", (240, 320, 3)), ("depth", (120, 160, 3))])
def test_render_modes(mode, shape):
    env = gym.make(BOT, config=SHORT, render_mode=mode)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == shape and frame.dtype == np.uint8 and frame.any()
    assert env.metadata["render_fps"] == 10
    env.close()


def test_configuration_merges_and_changes_at_reset():
    with pytest.raises(KeyError, match="unknown config key 'speed'"):
        gym.make(BOT, config={"speed": 3})
    env = gym.make(BOT, config={**SHORT, "action_type": "discrete"})
    assert isinstance(env.action_space, gym.spaces.Discrete) and env.action_space.n == 5
    env.reset(seed=0, options={"config": {"observation": "dict"}})
    assert isinstance(env.observation_space, gym.spaces.Dict)
    obs, *_ = env.step(0)
    assert env.observation_space.contains(obs)
    env.close()


def test_an_episode_ends_only_after_its_last_command_was_carried_out():
    env = gym.make(BOT, config={"commands": 1, "max_steps": 900})
    obs, _ = env.reset(seed=0)
    agent = ScriptedAgent(GESTURES)
    info, steps, done = {}, 0, False
    while not done:
        obs, _, term, trunc, info = env.step(agent(obs))
        steps += 1
        done = term or trunc
    assert term and steps > 50  # the command was performed, decided and carried out
    assert info["last_decision"] is not None and info["commands_given"] == 1
    env.close()


def test_pickling_keeps_unseeded_resets_changed_configs_and_skips_bad_actions():
    env = gym.make(BOT, config=SHORT).unwrapped
    env.reset(seed=3)
    env.reset(options={"config": {"distance": 3.0}})  # unseeded, and a new config
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan, 0.0], dtype=np.float32))
    env.step(np.array([0.3, 0.1]))  # float64: replayed as float64
    copy = pickle.loads(pickle.dumps(env))
    assert copy.config["distance"] == 3.0 and copy.user == env.user
    a = np.array([0.2, -0.4])
    x, y = env.step(a), copy.step(a)
    assert x[0].tobytes() == y[0].tobytes() and x[1] == y[1]
    assert env.robot.true_pose() == copy.robot.true_pose()
    # later resets continue the same random stream
    assert env.reset()[0].tobytes() == copy.reset()[0].tobytes()
    env.close()
    copy.close()


def test_bench_envs_physics_clock_counts_every_pybullet_step_and_lets_go():
    """``gesturebot bench-env`` says how much of GestureBot-v0's step is PyBullet's
    physics (what bounds its speed): its clock must see every physics step of an env
    step, at the env's rate, and put PyBullet back as it was."""
    import pybullet

    from gesturebot.envs.agents import _PhysicsClock

    real = pybullet.stepSimulation
    for hz, per_step in ((None, 12), (240.0, 24)):  # the env's default 120 Hz, the scenarios'
        config = {} if hz is None else {"config": {"physics_hz": hz}}
        env = gym.make("gesturebot/GestureBot-v0", **config)
        env.reset(seed=1)
        with _PhysicsClock() as clock:
            for _ in range(3):
                env.step(np.array([0.5, 0.2], dtype=np.float32))  # the base moves: no skips
        env.close()
        assert clock.calls == 3 * per_step and clock.seconds > 0
        assert pybullet.stepSimulation is real


@pytest.mark.parametrize("hz", [100.0, 60.0, 2000.0, math.nan, "240", True])
def test_a_physics_rate_the_env_cannot_run_is_refused(hz):
    with pytest.raises(ValueError, match="physics_hz"):
        gym.make("gesturebot/GestureBot-v0", config={"physics_hz": hz})
    env = gym.make("gesturebot/GestureBot-v0", config={"physics_hz": np.int64(240)})
    env.reset(seed=1)
    assert env.unwrapped._world.physics_hz == 240.0  # numpy numbers are numbers
    space = env.action_space
    with pytest.raises(ValueError, match="physics_hz"):
        env.reset(options={"config": {"physics_hz": hz}})
    with pytest.raises(TypeError, match="gestures"):
        env.reset(options={"config": {"gestures": 5}})
    assert env.action_space is space  # nothing rebuilt (a seeded space keeps its seed)
    env.reset(seed=1)  # the refused changes are not kept
    assert env.unwrapped._world.physics_hz == 240.0 and env.unwrapped.config["physics_hz"] == 240
    assert env.unwrapped.config["gestures"] == GESTURES
    env.close()


def test_an_env_pickled_before_it_had_a_physics_rate_replays_at_240_hz():
    env = gym.make("gesturebot/GestureBot-v0", config={"physics_hz": 240.0}).unwrapped
    env.reset(seed=3)
    for _ in range(5):
        env.step(np.array([0.4, 0.3], dtype=np.float32))
    pose = env.robot.true_pose()
    state = env.__getstate__()
    env.close()
    # what such a pickle held: configs without the key
    state["config"] = {k: v for k, v in state["config"].items() if k != "physics_hz"}
    seed, config, rng, actions = state["replay"]
    state["replay"] = (seed, {k: v for k, v in config.items() if k != "physics_hz"}, rng, actions)
    old = pickle.loads(pickle.dumps(state))
    again = type(env).__new__(type(env))
    again.__setstate__(old)
    assert again._world.physics_hz == 240.0 and again.robot.true_pose() == pose
    again.close()


def test_the_physics_fidelity_measure_is_zero_for_the_same_rate_and_not_for_another():
    """bench-env's fidelity lines compare the base's path at two physics rates: the same
    rate must replay exactly, a coarser one must show a gap (so the measure can see one)."""
    from gesturebot.envs.agents import physics_fidelity

    same = physics_fidelity((120.0,), reference_hz=120.0, seeds=(3,), seconds=5.0)[120.0]
    other = physics_fidelity((120.0,), reference_hz=240.0, seeds=(3,), seconds=5.0)[120.0]
    assert same[0][:2] == (0.0, 0.0) and same[0][2] > 0.5  # it drove
    assert other[0][0] > 1e-4 and other[0][2] == pytest.approx(same[0][2], rel=0.05)
