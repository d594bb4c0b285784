"""The interaction loop: pose detectors, the controller's state machine, behaviours,
scenario files, and a reduced, seeded run of the paper's study."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gesturebot.experiments.report import report_dict
from gesturebot.experiments.scenario import ScenarioError, load_scenario
from gesturebot.experiments.study import run_study
from gesturebot.interaction import DriveLimits
from gesturebot.interaction.behaviours import BEHAVIOURS, Behaviour, Turn, make, register
from gesturebot.interaction.controller import ControllerConfig, InteractionController, _Track
from gesturebot.interaction.poses import detect_pose
from gesturebot.recognition import Recognizer
from gesturebot.sensing import JOINT_INDEX, SkeletonFrame
from gesturebot.sim import TrackerConfig, World
from gesturebot.sim.gestures import POSES
from gesturebot.sim.users import SimUser

ROOT = Path(__file__).resolve().parents[1]


def seen_pose(height, angles, x=3.9):
    """What an ideal tracker reports of a person of ``height`` holding ``angles``."""
    with World() as world:
        robot = world.add_turtlebot()
        human = world.add_humanoid(height, x=x)
        tracker = world.add_tracker(robot, TrackerConfig.ideal(), render=False)
        human.set_angles(angles)
        world.run(0.1)
        return tracker.poll()[-1]


@pytest.mark.parametrize("height", [1.2, 1.75, 2.0])
def test_static_poses_are_detected_at_every_body_size(height):
    for name in ("t_pose", "attention", "idle"):
        assert detect_pose(seen_pose(height, POSES[name])) == name
    mid_gesture = {"right_shoulder_abduction": 1.0, "right_elbow_flexion": 1.2}
    assert detect_pose(seen_pose(height, mid_gesture)) is None


@pytest.mark.parametrize("height", [1.2, 1.75, 2.0])
def test_rest_needs_the_legs_standing_too_when_the_tracker_sees_them(height):
    """A kick, a step out to the side or a deep duck made with the arms hanging is not
    rest (a whole-body gesture is a movement out of it); standing, and legs the tracker
    does not see, leave the hands to decide."""
    idle = POSES["idle"]
    assert detect_pose(seen_pose(height, idle)) == "idle"
    kick = {**idle, "right_hip_flexion": 1.2}
    step = {**idle, "left_hip_abduction": 0.78}
    duck = {**idle, "left_hip_flexion": 1.4, "right_hip_flexion": 1.4,
            "left_knee_flexion": 1.6, "right_knee_flexion": 1.6}  # fmt: skip
    for angles in (kick, step, duck):
        frame = seen_pose(height, angles)
        assert detect_pose(frame) is None
        assert detect_pose(frame, held="idle") is None  # beyond the hysteresis too
        unseen = frame.confidence.copy()
        unseen[JOINT_INDEX["right_foot"]] = 0.5  # estimated: the legs are not judged
        assert detect_pose(SkeletonFrame(frame.stamp, frame.user_id, frame.positions,
                                         unseen)) == "idle"  # fmt: skip


def test_a_novice_s_lowest_attention_poses_still_arm_the_robot():
    """A novice's attention pose (every angle off by σ 0.08 rad) is the one that the robot
    missed in 1 % of commands with the old 0.15 a threshold: the lowest of 2000 holds are
    detected, and an arm held out at shoulder height is not an attention pose."""
    from gesturebot.sim.kinematics import arm_fk, arm_lengths, shoulder_offset
    from gesturebot.sim.users import Population

    # (the sloppiness alone: since 2026-12-18 novices also hold the pose low on purpose,
    # attention_drop, and those holds are meant to be missed now and then)
    user = Population("novice", 0, {"height": 1.75, "attention_drop": 0.0}).draw(1)[0]
    rng = np.random.default_rng(0)
    poses = [user.pose("attention", rng) for _ in range(2000)]
    body = user.body

    def height(a):
        _, hand = arm_fk(body, "left", *(a[f"left_{n}"] for n in ("shoulder_flexion",
                         "shoulder_abduction", "shoulder_rotation", "elbow_flexion")))  # fmt: skip
        return (hand[0, 2] - shoulder_offset(body, "left")[2]) / sum(arm_lengths(body))

    lowest = sorted(poses, key=height)[:6]
    assert height(lowest[0]) < 0.15  # the old threshold's misses are among them
    for a in lowest:
        assert detect_pose(seen_pose(1.75, a)) == "attention"
    level = {"left_shoulder_abduction": math.pi / 2, "right_shoulder_abduction": 0.06}
    assert detect_pose(seen_pose(1.75, level)) is None


def test_the_attention_pose_is_seen_by_the_kinect_of_a_tall_user():
    # the raised hand must stay inside the 43° vertical view at the study's 3.9 m
    with World() as world:
        robot = world.add_turtlebot()
        human = world.add_humanoid(2.0, x=3.9)
        tracker = world.add_tracker(robot, TrackerConfig(calibration_delay=0.2))
        human.set_angles(POSES["attention"])
        world.run(1.0)
        frame = tracker.poll()[-1]
    assert detect_pose(frame) == "attention"
    assert frame.confidence[5] == 1.0  # the left hand is tracked, not estimated


# -- the state machine, on frames composed from a few real skeletons -------------------


@pytest.fixture(scope="module")
def skeletons():
    out = {name: seen_pose(1.75, POSES[name]).positions for name in ("idle", "t_pose",
                                                                      "attention")}  # fmt: skip
    for k, a in enumerate(np.linspace(0.2, 1.6, 8)):
        out[f"g{k}"] = seen_pose(1.75, {"right_shoulder_abduction": float(a),
                                        "right_elbow_flexion": 1.0}).positions  # fmt: skip
    return out


class Script:
    """Frames at 30 Hz made by holding and blending the reference skeletons."""

    def __init__(self, skeletons, user=1, start=0.0):
        self.s, self.t, self.user, self.frames = skeletons, start, user, []

    def hold(self, name, seconds):
        for _ in range(round(seconds * 30)):
            self.t += 1 / 30
            self.frames.append(SkeletonFrame(self.t, self.user, self.s[name], np.ones(15)))
        return self

    def gesture(self, seconds, user=None):
        n = round(seconds * 30)
        keys = [f"g{k}" for k in range(8)]
        for i in range(n):
            self.t += 1 / 30
            phase = 7 * (0.5 - 0.5 * math.cos(2 * math.pi * i / max(n - 1, 1)))
            k = min(int(phase), 6)
            w = phase - k
            p = self.s[keys[k]] * (1 - w) + self.s[keys[k + 1]] * w
            self.frames.append(SkeletonFrame(self.t, user or self.user, p, np.ones(15)))
        return self

    def gap(self, seconds):
        self.t += seconds
        return self


def run(controller, frames):
    events = []
    for f in frames:
        events += controller.feed(f)
    return events


def controller(answer="wave", log=None):
    rec = Recognizer(exact_costs=True)
    return InteractionController(rec, ["wave", "move_right"], ask=lambda options: answer,
                                 log=log)  # fmt: skip


def kinds(events):
    return [e.kind for e in events]


def test_teaching_then_commanding_runs_the_whole_cycle(skeletons):
    c = controller()
    teach = Script(skeletons).hold("idle", 0.5).hold("t_pose", 1.3).hold("idle", 0.5)
    teach.gesture(2.0).hold("idle", 1.3)
    events = run(c, teach.frames)
    assert kinds(events) == ["teaching_started", "recording_started", "recorded", "labelled"]
    assert events[-1].label == "wave" and "wave" in c.recognizer
    recorded = events[2]
    assert 1.9 <= recorded.duration <= 2.2  # the trailing idle second is trimmed off
    cmd = Script(skeletons)
    cmd.t = teach.t
    cmd.hold("attention", 1.2).hold("idle", 0.4).gesture(2.0).hold("idle", 1.3)
    events = run(c, cmd.frames)
    assert kinds(events) == ["command_started", "recording_started", "recorded", "recognised",
                             "behaviour_started"]  # fmt: skip
    assert events[3].label == "wave" and events[3].cost < 0.2
    assert c.state == "behaving"
    assert run(c, Script(skeletons).hold("t_pose", 2.0).frames) == []  # ignored while behaving
    assert kinds(c.behaviour_finished(cmd.t + 5, "wave")) == ["behaviour_finished"]
    assert c.state == "waiting"


def test_a_resting_hand_near_the_idle_line_does_not_start_a_recording(skeletons):
    """A novice's right hand resting 0.32–0.39 a from the shoulder's vertical (the idle
    test's line is 0.35 a) flickers across the line with depth noise. Once at rest the user
    stays at rest until the hand is 0.1 a beyond it, so the recording starts with the
    gesture and not a second early, at a flicker (as one simulated user's demonstration of
    turn_back_and_forth did, which then matched their commands worse than clap)."""
    rest = {n: seen_pose(1.75, {"right_shoulder_abduction": math.asin(v)}).positions
            for n, v in (("in", 0.32), ("out", 0.39), ("away", 0.5))}  # fmt: skip
    frame = SkeletonFrame(0.0, 1, rest["out"], np.ones(15))
    assert detect_pose(frame) is None and detect_pose(frame, held="idle") == "idle"
    away = SkeletonFrame(0.0, 1, rest["away"], np.ones(15))
    assert detect_pose(away, held="idle") is None
    c = controller()
    script = Script({**skeletons, **rest}).hold("idle", 0.5).hold("t_pose", 1.3)
    script.hold("idle", 0.3)
    for _ in range(4):  # 1.6 s of rest, in and out of the line every 0.2 s
        script.hold("in", 0.2).hold("out", 0.2)
    start = script.t
    script.gesture(2.0).hold("idle", 1.3)
    events = run(c, script.frames)
    assert kinds(events) == ["teaching_started", "recording_started", "recorded", "labelled"]
    assert events[1].time >= start  # not at a flicker of the rest before the gesture


def test_a_command_nobody_taught_is_rejected(skeletons):
    c = controller()
    c.recognizer.teach("move_right", np.cumsum(np.full((30, 6), 0.05), axis=0))
    cmd = Script(skeletons).hold("attention", 1.2).hold("idle", 0.4).gesture(2.0).hold("idle", 1.3)
    events = run(c, cmd.frames)
    assert kinds(events)[-1] == "rejected" and events[-1].cost > 1.0


@pytest.mark.parametrize("seconds, reason", [(0.5, "too short"), (11.5, "too long")])
def test_gestures_too_short_or_too_long_are_refused(skeletons, seconds, reason):
    c = controller()
    s = Script(skeletons).hold("t_pose", 1.2).hold("idle", 0.4).gesture(seconds).hold("idle", 1.3)
    events = run(c, s.frames)
    refused = [e for e in events if e.kind == "refused"]
    assert refused and refused[0].reason == reason
    assert "wave" not in c.recognizer and c.state == "waiting"


def test_a_user_lost_mid_gesture_ends_the_recording(skeletons):
    c = controller()
    s = Script(skeletons).hold("t_pose", 1.2).hold("idle", 0.4).gesture(1.0)
    events = run(c, s.frames)
    assert c.state == "recording"
    lost = c.tick(s.t + 0.8)  # the tracker has been silent for 0.8 s
    assert kinds(lost) == ["user_lost"] and c.state == "waiting"
    # a short drop-out (under max_gap) is bridged instead
    c2 = controller()
    s2 = Script(skeletons).hold("t_pose", 1.2).hold("idle", 0.4).gesture(1.0).gap(0.3)
    s2.gesture(1.0).hold("idle", 1.3)
    assert "labelled" in kinds(run(c2, s2.frames))
    del events


def test_an_arming_pose_held_without_a_gesture_times_out(skeletons):
    c = InteractionController(Recognizer(), ["wave"], ask=lambda o: "wave",
                              config=ControllerConfig(arm_timeout=3.0))  # fmt: skip
    events = run(c, Script(skeletons).hold("t_pose", 5.0).frames)
    assert kinds(events) == ["teaching_started", "timeout"]
    assert events[-1].reason == "no rest after the pose"


def test_another_users_frames_do_not_disturb_the_user_being_served(skeletons):
    """Every user has their own interaction: a second person holding the attention pose
    is armed too, but their frames never enter the first user's recording."""
    s = Script(skeletons).hold("t_pose", 1.2).hold("idle", 0.4).gesture(2.0).hold("idle", 1.3)
    alone = run(controller(), s.frames)
    other = Script(skeletons, user=7).hold("attention", len(s.frames) / 30)
    mixed = sorted(s.frames + other.frames, key=lambda f: (f.stamp, f.user_id))
    events = run(controller(), mixed)
    mine = [e for e in events if e.user == 1]
    assert kinds(mine) == ["teaching_started", "recording_started", "recorded", "labelled"]
    assert [e.frames for e in mine] == [e.frames for e in alone]  # nothing of user 7 in it
    assert kinds([e for e in events if e.user == 7]) == ["command_started"]


def test_two_users_command_side_by_side_and_the_robot_serves_the_first_recognised(skeletons):
    """User 1 teaches; then users 1 and 2 command at the same time, user 2 a little later:
    both are recorded; user 1's command is recognised first, its behaviour starts, and user
    2's interaction is abandoned with a reason; after the behaviour, user 2 can command."""
    c = controller()
    run(c, Script(skeletons).hold("t_pose", 1.2).hold("idle", 0.4).gesture(2.0)
        .hold("idle", 1.3).frames)  # fmt: skip
    t0 = 10.0
    first = Script(skeletons, start=t0).hold("attention", 1.2).hold("idle", 0.4).gesture(2.0)
    first.hold("idle", 1.3)
    second = Script(skeletons, user=2, start=t0 + 0.5).hold("attention", 1.2).hold("idle", 0.4)
    second.gesture(2.0).hold("idle", 1.3)
    events = run(c, sorted(first.frames + second.frames, key=lambda f: (f.stamp, f.user_id)))
    by_user = {u: kinds([e for e in events if e.user == u]) for u in (1, 2)}
    assert by_user[1] == ["command_started", "recording_started", "recorded", "recognised",
                          "behaviour_started"]  # fmt: skip
    assert by_user[2][:2] == ["command_started", "recording_started"]
    assert by_user[2][-1] == "refused"
    assert [e.reason for e in events if e.kind == "refused"] == ["the robot serves user 1"]
    assert c.state == "behaving" and c.user == 1
    c.behaviour_finished(20.0, "wave")
    again = Script(skeletons, user=2, start=21.0).hold("attention", 1.2).hold("idle", 0.4)
    again.gesture(2.0).hold("idle", 1.3)
    assert "recognised" in kinds(run(c, again.frames))


def test_every_event_is_logged_as_a_json_line(skeletons, tmp_path):
    path = tmp_path / "events.jsonl"
    with path.open("w") as log:
        c = controller(log=log)
        run(c, Script(skeletons).hold("t_pose", 1.2).hold("idle", 0.4).gesture(2.0)
            .hold("idle", 1.3).frames)  # fmt: skip
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    assert [d["kind"] for d in lines] == ["teaching_started", "recording_started", "recorded",
                                          "labelled"]  # fmt: skip
    assert all("time" in d for d in lines)


# -- behaviours ---------------------------------------------------------------------------


def drive(name):
    with World(seed=1) as world:
        robot = world.add_turtlebot()
        behaviour = make(name)
        yaws, path = [], []
        while behaviour.step(robot):
            world.run(0.1)
            x, y, yaw = robot.true_pose()
            yaws.append(yaw)
            path.append((x, y))
        world.run(0.5)
        return robot.true_pose(), np.unwrap(yaws), np.array(path), behaviour


def test_move_right_and_move_left_really_move_the_robot_sideways():
    for name, side in (("move_right", -1), ("move_left", 1)):
        (x, y, yaw), yaws, _, b = drive(name)
        assert not b.timed_out
        assert side * y == pytest.approx(0.5, abs=0.05)  # 0.5 m to that side
        assert abs(x) < 0.05 and abs(math.degrees(yaw)) < 5  # facing as before
        assert np.degrees(side * yaws).max() == pytest.approx(90, abs=6)


def test_turn_back_and_forth_turns_both_ways_and_comes_back():
    (x, y, yaw), yaws, _, _ = drive("turn_back_and_forth")
    assert np.degrees(yaws.max()) == pytest.approx(45, abs=5)
    assert np.degrees(yaws.min()) == pytest.approx(-45, abs=5)
    assert math.hypot(x, y) < 0.03 and abs(math.degrees(yaw)) < 5


@pytest.mark.parametrize("physics_hz", [120.0, 240.0])
@pytest.mark.parametrize(("degrees", "max_rate"), [(45, 1.2), (-90, 1.2), (1.7, 1.2), (30, 0.6)])
def test_a_turn_brakes_at_its_goal_instead_of_hunting_around_it(physics_hz, degrees, max_rate):
    # commanding the dead band's minimum rate inside the 1° window overshot it, reversed
    # and overshot again (the code before: a 45° turn reversed 3 times at 240 Hz, 11 at 120 Hz)
    with World(seed=1, physics_hz=physics_hz) as world:
        robot = world.add_turtlebot()
        turn, rates = Turn(math.radians(degrees), max_rate=max_rate), []
        while (cmd := turn.step(robot.odometry())) is not None and world.time < 20.0:
            robot.command(*cmd)
            rates.append(cmd[1])
            world.run(0.1)
        yaw = robot.true_pose()[2]
    assert cmd is None, f"still turning after {world.time:.1f} s"
    moving = [r for r in rates if r != 0.0]  # braking ticks in between do not hide a reversal
    reversals = sum(a * b < 0 for a, b in itertools.pairwise(moving))
    assert reversals <= 1  # one correction of the first overshoot, no more
    # the turn at full rate, plus 2 s for the ramps and the stop
    assert len(rates) <= 20 + abs(degrees) / math.degrees(max_rate) * 10
    assert math.degrees(yaw) == pytest.approx(degrees, abs=3)


def test_rotate_in_circle_drives_a_full_circle():
    (x, y, _), yaws, path, _ = drive("rotate_in_circle")
    assert math.degrees(yaws[-1] - yaws[0]) == pytest.approx(360, abs=20)
    centre = path.mean(axis=0)
    radius = np.linalg.norm(path - centre, axis=1)
    assert radius.mean() == pytest.approx(0.4, abs=0.05)  # 0.2 m/s at 0.5 rad/s
    assert math.hypot(x, y) < 0.15  # back near where it started
    assert DriveLimits().max_turn_rate > 0.5


def test_users_can_register_their_own_behaviours():
    register("spin_twice", lambda: Behaviour("spin_twice", [Turn(2 * math.pi), Turn(2 * math.pi)]))
    try:
        assert make("spin_twice").name == "spin_twice"
        with pytest.raises(ValueError, match="exists"):
            register("spin_twice", lambda: Behaviour("x", []))
    finally:
        del BEHAVIOURS["spin_twice"]
    with pytest.raises(KeyError, match="known: move_right"):
        make("fetch_soda")


# -- scenarios ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(p.stem for p in (ROOT / "scenarios").glob("*.yaml")))
def test_the_shipped_scenarios_validate(name):
    sc = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
    assert sc.name == name and sc["users"]["count"] >= 1


def test_whole_body_gestures_are_taught_and_commanded_through_the_robots_loop(tmp_path):
    """Kicks, jumping jacks, a march: the pose detectors see them leave rest (the legs'
    test) and the recorder cuts them, so each is taught from its demonstration and each
    command reaches a decision."""
    path = tmp_path / "body.yaml"
    path.write_text(
        "name: body\nseed: 1\nusers: {count: 2}\n"
        "world: {behaviours: false, render: false}\n"
        "protocol: {teach: [kick, jumping_jacks, march, side_step],"
        " commands_each: 1}\n"
    )
    result = run_study(load_scenario(path), workers=1)
    assert all(len(g) == 4 for g in result.taught.values()), result.taught
    assert len(result.commands) == 8
    assert all(c.cost is not None for c in result.commands)  # recorded and classified
    assert sum(c.outcome == "tp" for c in result.commands) >= 7


@pytest.mark.parametrize(
    "text, message",
    [
        ("users:\n  count: 3\n  populaton: 4\n", r":3: users\.populaton: unknown key"),
        ("users:\n  count: three\n", r":2: users\.count: expected int"),
        ("seed: -1\n", r":1: seed: -1 is out of range"),
        ("world:\n  physics_hz: 100\n", r":2: world\.physics_hz: 100\.0 is out of range \(.*30"),
        ("world:\n  physics_hz: 60\n", r":2: world\.physics_hz: 60\.0 is out of range"),
        ("wrld:\n  render: true\n", r":1: unknown key 'wrld' \(did you mean 'world'\?\)"),
        ("protocol:\n  teach: [moonwalk]\n", r"protocol\.teach: unknown gesture 'moonwalk'"),
        ("users: [1, 2]\n", r":1: users: expected a mapping"),
        ("users:\n  overrides: {tempo: 9}\n", r"users\.overrides: SimUser\.tempo"),
        ("a: [\n", r"not valid YAML"),
    ],
)
def test_bad_scenarios_name_the_line_and_the_key(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=message):
        load_scenario(path)


# -- a reduced, seeded study ----------------------------------------------------------------


@pytest.fixture(scope="module")
def small_study(tmp_path_factory):
    path = tmp_path_factory.mktemp("scn") / "small.yaml"
    path.write_text(
        "name: small\nseed: 3\nusers: {preset: novice, count: 2}\n"
        "protocol: {commands_each: 1, everyday_each: 1}\n"
    )
    out = tmp_path_factory.mktemp("out")
    sc = load_scenario(path)
    return sc, run_study(sc, out, workers=2), out


def test_a_reduced_paper_study_recognises_the_commands(small_study):
    sc, result, out = small_study
    rates = result.rates()
    assert rates["commands"] == 8
    assert rates["true_positive"] >= 0.75 and rates["false_positive"] == 0.0
    assert all(len(t) == 4 for t in result.taught.values())  # every gesture was taught
    t2 = result.table_ii(list(sc["protocol"]["teach"]))
    assert np.nanmean(np.diag(t2)) < 1.0 < np.nanmean(t2[~np.eye(4, dtype=bool)])
    assert result.collisions == 0  # never touched anyone (contact points, every step)
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    done = {e["kind"] for e in events}
    assert {"teaching_started", "labelled", "command_started", "recognised",
            "behaviour_started", "behaviour_finished"} <= done  # fmt: skip


def test_the_same_seed_gives_the_same_report_on_any_number_of_cores(small_study):
    sc, result, _ = small_study
    again = run_study(sc, None, workers=1)
    a = report_dict(result, list(sc["protocol"]["teach"]))
    b = report_dict(again, list(sc["protocol"]["teach"]))
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


@pytest.mark.parametrize("attempts", [1, 2])
def test_a_demonstration_the_robot_did_not_take_is_made_again(tmp_path, monkeypatch,
                                                              attempts):  # fmt: skip
    """The simulated person does not answer the robot's question the first time (the
    demonstration is refused): with ``teach_attempts`` 2 they demonstrate again and the
    gesture is taught; with 1 it stays untaught and its command is a false negative."""
    from gesturebot.experiments import session as study

    act = study.UserSession.act
    asked = []

    def forgetful(self, pose, gesture, training, expected=None):
        if training and not asked:  # the first demonstration: no answer
            asked.append(gesture)
            answer, self.answer = self.answer, None
            try:
                return act(self, pose, gesture, training, expected)
            finally:
                self.answer = answer
        return act(self, pose, gesture, training, expected)

    monkeypatch.setattr(study.UserSession, "act", forgetful)
    path = tmp_path / "retry.yaml"
    path.write_text("name: retry\nusers: {count: 1, preset: expert}\n"
                    "world: {render: false, behaviours: false}\n"
                    f"protocol: {{teach: [move_right], commands_each: 1, "
                    f"teach_attempts: {attempts}}}\n")  # fmt: skip
    out = tmp_path / "out"
    result = run_study(load_scenario(path), out, workers=1)
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    refused = [e for e in events if e["kind"] == "refused"]
    assert asked == ["move_right"]
    assert refused and refused[0]["reason"] == "no behaviour chosen"
    if attempts == 1:
        assert result.taught[1] == [] and result.commands[0].outcome == "fn"
    else:
        assert result.taught[1] == ["move_right"] and result.commands[0].outcome == "tp"


def test_the_run_command_writes_the_report(tmp_path, capsys):
    from gesturebot.cli import main

    path = tmp_path / "tiny.yaml"
    path.write_text("name: tiny\nusers: {count: 1}\nworld: {render: false}\n"
                    "protocol: {teach: [wave, point], commands_each: 1,"
                    " behaviour_of: {wave: move_left, point: move_right}}\n")  # fmt: skip
    out = tmp_path / "report"
    assert main(["run", str(path), "--out", str(out)]) == 0
    for f in ("report.json", "report.md", "fig4.png", "table2.png", "events.jsonl"):
        assert (out / f).is_file(), f
    rep = json.loads((out / "report.json").read_text())
    assert rep["table_i"]["ours"]["commands"] == 2
    assert "Table I" in capsys.readouterr().out
    assert json.loads((out / "timing.json").read_text())["wall_seconds"] > 0
    from .test_sim_tools import read_png

    for f in ("fig4.png", "table2.png"):
        read_png(out / f)  # Pillow reads it, and it is not blank
    # the same seed again (on one process): byte for byte the same report and event log
    again = tmp_path / "again"
    prof = tmp_path / "run.prof"
    assert main(["run", str(path), "--out", str(again), "--workers", "1", "--profile",
                 str(prof)]) == 0  # fmt: skip
    for f in ("report.json", "report.md", "events.jsonl"):
        assert (again / f).read_bytes() == (out / f).read_bytes(), f
    import pstats  # the profile opens with the standard library, the users' code in it

    names = {func for _, _, func in pstats.Stats(str(prof)).stats}
    assert {"run_user", "_capture", "classify"} <= names
    assert "profile of the run" in capsys.readouterr().err
    # users in worker processes: their profiles are added into the one file
    prof2 = tmp_path / "two.prof"
    assert main(["run", str(path), "--out", str(tmp_path / "two"), "--users", "2",
                 "--workers", "2", "--profile", str(prof2)]) == 0  # fmt: skip
    stats = pstats.Stats(str(prof2)).stats
    assert sum(n for (_, _, func), (_, n, *_) in stats.items() if func == "run_user") == 2
    assert main(["run", str(tmp_path / "missing.yaml")]) == 2


def test_a_simulated_user_answers_with_the_behaviour_of_the_gesture():
    assert SimUser().pose("attention", np.random.default_rng(0))["left_shoulder_abduction"] > 2


def test_the_scenario_guide_lists_every_key():
    from gesturebot.experiments.scenario import SCHEMA

    text = (ROOT / "docs" / "scenarios.md").read_text()
    for section, keys in SCHEMA.items():
        for key in keys:
            name = f"{section}.{key}" if section else key
            assert (
                f"`{name}`" in text
                or f"`{section}.{key}`, " in text
                or (f"{section}.{key}" in text)
            ), name


def test_a_person_at_a_console_picks_the_behaviour_from_a_numbered_list():
    from gesturebot.interaction.controller import ask_console

    answers = iter(["7", "x", "2"])
    shown = []
    pick = ask_console(["move_right", "move_left"], read=lambda prompt: next(answers),
                       write=shown.append)  # fmt: skip
    assert pick == "move_left"
    assert shown[:2] == ["  1. move_right", "  2. move_left"]
    assert any("please answer" in line for line in shown)
    assert ask_console(["a"], read=lambda prompt: "", write=shown.append) is None


def test_frames_with_a_bad_stamp_are_refused_before_they_reach_the_loop():
    with pytest.raises(ValueError, match="stamp"):
        SkeletonFrame(float("nan"), 1, np.zeros((15, 3)), np.ones(15))


def test_a_one_frame_recording_is_refused_not_raised(skeletons):
    # the majority filter never lets a single frame start a recording; should one reach
    # the end anyway (min_gesture=0), it is refused instead of raising in the loop
    c = InteractionController(Recognizer(), ["wave"], ask=lambda o: "wave",
                              config=ControllerConfig(min_gesture=0.0))  # fmt: skip
    frame = SkeletonFrame(1.0, 1, skeletons["g3"], np.ones(15))
    c._tracks[1] = _Track("recording", "teach", 1.0, frames=[frame], idle_from=0, last=1.0)
    events = c._finish(1, 1.0)
    assert kinds(events) == ["recorded", "refused"] and c.state == "waiting"


@pytest.mark.parametrize("in_the_way", [True, False])
def test_a_simulated_behaviour_stops_for_a_person_in_its_path(in_the_way):
    """The study's behaviours run in the robot's loop, under its path guard
    (``path_blocked``): a forward drive stops short of a person standing 1.7 m ahead; with
    the person beside the path it drives its full metre.

    The person is injected into the tracker's output (a frame whose torso stays put in the
    world as the robot drives): the simulated tracker, like a Kinect, cannot see a whole
    adult closer than about 1.5 m, and reports the last skeleton of someone who left the
    view, so a real humanoid that close would not be seen (docs/reliability.md).
    """
    from gesturebot.experiments.session import UserSession as _Session
    from gesturebot.interaction.behaviours import BEHAVIOURS, Drive

    # without the re-centring after it, which would turn and drive toward the injected
    # person (they stand nearer than the 1.5 m the loop keeps people at)
    sc = load_scenario(ROOT / "scenarios" / "paper_study.yaml", overrides=["loop.recentre=false"])
    register("test_forward", lambda: Behaviour("test_forward", [Drive(1.0)]))
    try:
        session = _Session(sc, SimUser(), 0, None)
        with session.world:
            frame = seen_pose(1.75, POSES["idle"])
            where = np.array([1.7, 0.0 if in_the_way else 1.2, 0.0])
            real_poll = session.tracker.poll

            def poll():
                ahead = where - [session.robot.odometry().x, 0.0, 0.0]
                pos = frame.positions - frame.positions[2] + ahead
                return [*real_poll(), SkeletonFrame(session.world.time, 99, pos, frame.confidence)]

            session.tracker.poll = poll
            session.loop.begin(session.world.time, "test_forward")
            while session.loop.busy and session.world.time < 60.0:
                session._step(0.1)
            assert not session.loop.busy
            x = session.robot.odometry().x
            if in_the_way:
                assert session.path_stops == 1
                assert 0.5 < x < 1.7 - 0.8  # stopped at the guard's clearance
            else:
                assert session.path_stops == 0 and x == pytest.approx(1.0, abs=0.1)
            assert session.collisions == 0
    finally:
        BEHAVIOURS.pop("test_forward", None)


def test_scenario_keys_can_be_overridden_one_by_one_and_are_validated(tmp_path):
    path = ROOT / "scenarios" / "moving_robot.yaml"
    changes = ["world.sway_deg=0", "recognizer.features=paper", "recognizer.rule=margin",
               "recognizer.rule_params={ratio: 0.9}", "seed=4"]  # fmt: skip
    sc = load_scenario(path, overrides=changes)
    assert sc["world"]["sway_deg"] == 0.0 and sc["recognizer"]["features"] == "paper"
    assert sc["recognizer"]["rule_params"] == {"ratio": 0.9} and sc.seed == 4
    for bad, message in (("world.sway=3", "unknown key"), ("planet.x=1", "unknown section"),
                         ("world.sway_deg=90", "out of range"), ("nothing", "section.key=value"),
                         ("recognizer.features=elbows", "out of range"),
                         ("recognizer.rule_params={size: 2}", "bad parameters")):  # fmt: skip
        with pytest.raises(ScenarioError, match=message):
            load_scenario(path, overrides=[bad])


def test_a_swaying_robot_turns_its_heading_within_the_scenario_s_bounds():
    from gesturebot.experiments.session import UserSession as _Session

    sc = load_scenario(ROOT / "scenarios" / "moving_robot.yaml")
    session = _Session(sc, SimUser(), 0, None)
    with session.world:
        headings, xs = [], []
        for _ in range(int(sc["world"]["sway_period"] * 10)):
            session._step(0.1)
            odom = session.robot.odometry()
            headings.append(math.degrees(odom.theta))
            xs.append(odom.x)
    bound = sc["world"]["sway_deg"]
    assert bound * 0.6 < max(headings) <= bound * 1.2 and -bound * 1.2 <= min(headings) < 0
    assert 0.02 < max(xs) - min(xs) < 0.2  # it drove back and forth too


def test_the_robot_s_loop_records_the_features_its_library_was_built_with():
    from gesturebot.interaction import CommandedBase, InteractionLoop

    rec = Recognizer(features="body_velocity")
    loop = InteractionLoop(rec, CommandedBase(lambda v, w: None, lambda: 0.0), ask=lambda o: None)
    assert loop.controller.config.features == "body_velocity"


def test_no_band_has_one_name_none_in_scenarios_and_on_the_command_line(tmp_path):
    """``null`` in a scenario and ``none`` on the command line mean the API's
    ``band=None``; the kernels' −1 is refused where people write bands."""
    from gesturebot.cli import main
    from gesturebot.experiments.scenario import parse_band

    path = ROOT / "scenarios" / "paper_study.yaml"
    assert load_scenario(path, overrides=["recognizer.band=null"])["recognizer"]["band"] is None
    assert load_scenario(path, overrides=["recognizer.band=5"])["recognizer"]["band"] == 5
    with pytest.raises(ScenarioError, match="out of range"):
        load_scenario(path, overrides=["recognizer.band=-1"])
    with pytest.raises(ScenarioError, match="expected int or null"):
        load_scenario(path, overrides=["recognizer.band=wide"])
    assert parse_band("none") is None and parse_band(" 7 ") == 7
    for bad in ("-1", "2.5", "wide"):
        with pytest.raises(ValueError, match="band"):
            parse_band(bad)
    with pytest.raises(SystemExit):
        main(["demo", "--band", "-1"])


@pytest.mark.parametrize("change, message", [
    ({"max_gap": -0.5}, "max_gap must be a positive number s"),
    ({"missing": 0.0}, "missing must be"),
    ({"joint_jump": float("nan")}, "joint_jump must be"),
    ({"jump": -1.0}, "jump must be"),
    ({"body_change": 0}, "body_change must be"),
    ({"pose_hold": True}, "pose_hold must be"),
    ({"max_range": float("inf")}, "max_range must be"),
    ({"rest_min": -0.1}, "rest_min must be a number of seconds ≥ 0"),
    ({"min_gesture": 12.0}, "must not exceed max_gesture"),
])  # fmt: skip
def test_a_controller_setting_out_of_range_is_refused_by_name(change, message):
    """A negative, zero, NaN or infinite timing or distance would switch a check off (or
    make every frame trouble) without a word: each is refused, naming the setting."""
    with pytest.raises(ValueError, match=message):
        ControllerConfig(**change)
    ControllerConfig(min_gesture=0.0, rest_min=0.0)  # zero is a fine minimum


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6, allow_nan=False) | st.just(0.0) | st.just(-0.0),
                min_size=1, max_size=12))  # fmt: skip
def test_the_controllers_median_is_numpys_bit_for_bit(values):
    # the body-change check takes the median of nine bone changes on every frame; its
    # plain-Python median must give numpy's bits (every decision downstream depends on it)
    from gesturebot.interaction.controller import _median

    assert np.float64(_median(values)).tobytes() == np.median(np.array(values)).tobytes()
    assert math.isnan(_median([*values, math.nan]))
