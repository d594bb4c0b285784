"""Gestures, simulated users and recorded motion, through the humanoid and the tracker."""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gesturebot.recognition import Recognizer, dtw_distance
from gesturebot.recognition.thresholds import threshold
from gesturebot.sensing import JOINT_INDEX, JOINTS, SkeletonFrame
from gesturebot.sensing.features import hands_minus_torso
from gesturebot.sensing.recording import (
    RecordingError,
    Segment,
    read_recording,
    write_recording,
)
from gesturebot.sensing.rosbag import mirror_name, read_tf_bag, write_tf_bag
from gesturebot.sim import TrackerConfig, World
from gesturebot.sim.gestures import CONFUSABLE, GESTURES, PAPER_GESTURES, POSES, gesture
from gesturebot.sim.humanoid import ANGLE_LIMITS, BodyProportions
from gesturebot.sim.kinematics import arm_fk, arm_ik
from gesturebot.sim.mocap import load_clip
from gesturebot.sim.takes import watch
from gesturebot.sim.users import PRESETS, Population, SimUser


def stage(height=1.75, seed=0, config=None, render=True):
    world = World(seed=seed)
    robot = world.add_turtlebot()
    human = world.add_humanoid(height, x=3.6, y=0.0)
    tracker = world.add_tracker(robot, config or TrackerConfig(calibration_delay=0.5),
                                render=render)  # fmt: skip
    world.run(1.0)
    return world, human, tracker


@pytest.fixture(scope="module")
def ideal_takes():
    """Two executions of every gesture by the ideal user, seen through the default
    tracker (noise, occlusion from the rendered images)."""
    world, human, tracker = stage()
    rng = np.random.default_rng(0)
    user = SimUser()
    with world:
        return {name: [watch(world, human, tracker, user.perform(name, rng)) for _ in range(2)]
                for name in GESTURES}  # fmt: skip


def test_every_gesture_demonstrated_once_is_recognised_through_the_tracker(ideal_takes):
    rec = Recognizer()
    for name, (demo, _) in ideal_takes.items():
        assert demo.features is not None, f"the tracker lost the user during {name}"
        rec.teach(name, demo.features)
    for name, (_, again) in ideal_takes.items():
        result = rec.classify(again.features)
        assert result.accepted and result.label == name, (name, result.label, result.cost)


@pytest.mark.parametrize("left_out", PAPER_GESTURES)
def test_a_paper_gesture_is_rejected_when_only_the_other_three_are_known(ideal_takes, left_out):
    rec = Recognizer()
    for name in PAPER_GESTURES:
        if name != left_out:
            rec.teach(name, ideal_takes[name][0].features)
    result = rec.classify(ideal_takes[left_out][1].features)
    assert not result.accepted and result.label is None
    assert min(result.costs.values()) > 1.0


def test_confusable_pairs_are_closer_than_unrelated_gestures(ideal_takes):
    def j(a, b):
        tmpl = ideal_takes[b][0].features
        return dtw_distance(ideal_takes[a][1].features, tmpl, 10) / threshold(tmpl)

    for a, b in CONFUSABLE:
        assert j(a, b) < j(a, "turn_back_and_forth") or a == "turn_back_and_forth"


def test_the_same_seed_gives_the_same_users_and_the_same_motion_bit_for_bit():
    assert Population("novice", seed=4).draw(6) == Population("novice", seed=4).draw(6)
    assert Population("novice", seed=4).draw(6) != Population("novice", seed=5).draw(6)
    user = Population("nervous", seed=1).draw(1)[0]
    a = user.perform("wave", np.random.default_rng(9))
    b = user.perform("wave", np.random.default_rng(9))
    assert a.times.tobytes() == b.times.tobytes()
    for name in a.angles:
        assert a.angles[name].tobytes() == b.angles[name].tobytes()

    def seen(seed):
        world, human, tracker = stage(seed=seed, config=TrackerConfig(occlusion=False,
                                      calibration_delay=0.3), render=False)  # fmt: skip
        with world:
            take = watch(world, human, tracker, user.perform("wave", np.random.default_rng(9)))
            return np.stack([f.positions for f in take.frames])

    assert seen(2).tobytes() == seen(2).tobytes()


def test_user_traits_change_the_motion_as_documented():
    rng = np.random.default_rng
    slow = SimUser(tempo=0.6).perform("move_right", rng(0))
    fast = SimUser(tempo=1.6).perform("move_right", rng(0))
    assert slow.segment[1] - slow.segment[0] > 2 * (fast.segment[1] - fast.segment[0])
    assert SimUser(hesitation=2.0).perform("move_right", rng(3)).segment[0] > 0.3

    def reach(perf, body):  # the right hand's largest lateral excursion, m
        _, hand = arm_fk(body, "right", *(perf.angles[f"right_{n}"] for n in
                         ("shoulder_flexion", "shoulder_abduction", "shoulder_rotation",
                          "elbow_flexion")))  # fmt: skip
        return np.ptp(hand[:, 1])

    body = BodyProportions.from_height(1.75)
    wide = SimUser(wide_probability=1.0).perform("move_right", rng(0))
    assert wide.wide and reach(wide, body) > 1.2 * reach(
        SimUser().perform("move_right", rng(0)), body
    )
    glitchy = SimUser(glitch_probability=1.0)
    assert glitchy.perform("move_right", rng(0), training=True).glitch is not None
    assert glitchy.perform("move_right", rng(0)).glitch is None  # only the training take


def test_static_poses_are_held_sloppily_by_sloppy_users():
    rng = np.random.default_rng(0)
    neat = SimUser().pose("t_pose", rng)
    assert neat["left_shoulder_abduction"] == pytest.approx(math.pi / 2)
    sloppy = [SimUser(pose_sloppiness=0.2).pose("t_pose", rng)["left_shoulder_abduction"]
              for _ in range(50)]  # fmt: skip
    assert 0.1 < np.std(sloppy) < 0.3
    assert set(POSES) == {"idle", "t_pose", "attention"}


def test_unknown_names_are_refused_with_the_known_ones():
    with pytest.raises(KeyError, match="known: move_right"):
        gesture("moonwalk")
    with pytest.raises(KeyError, match="known: ideal"):
        Population("sleepy")
    with pytest.raises(KeyError, match="unknown pose"):
        SimUser().pose("salute", np.random.default_rng(0))
    with pytest.raises(KeyError, match="unknown user traits"):
        Population("novice", overrides={"charisma": 3})
    with pytest.raises(ValueError, match="tempo"):
        SimUser(tempo=5.0)
    assert len(GESTURES) >= 14 and set(PAPER_GESTURES) <= set(GESTURES)
    assert set(PRESETS) >= {"ideal", "novice", "expert", "nervous"}


@given(st.floats(-0.5, 2.5), st.floats(-0.3, 2.5), st.floats(-1.2, 1.2), st.floats(0.05, 2.5))
def test_arm_ik_reaches_what_arm_fk_reached(f, a, r, e):
    body = BodyProportions.from_height(1.6)
    _, hand = arm_fk(body, "left", f, a, r, e)
    angles = arm_ik(body, "left", hand)
    _, again = arm_fk(body, "left", *angles.values())
    np.testing.assert_allclose(again, hand, atol=1e-9)
    for name, v in angles.items():
        lo, hi = ANGLE_LIMITS[name]
        assert lo - 1e-9 <= v[0] <= hi + 1e-9


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 40), st.sampled_from(["left", "right"]),
       st.floats(0.1, 1.5))  # fmt: skip
def test_arm_ik_of_a_whole_take_is_bit_for_bit_its_frames_solved_one_by_one(seed, n, side,
                                                                          spread):  # fmt: skip
    # arm_ik computes every frame's candidate postures at once and only chooses among them
    # frame by frame: the angles must be exactly those of solving each frame alone, handed
    # the frame before's posture (the simulated users' takes, and every figure made from
    # them, depend on the bits). Targets near and out of reach exercise both paths.
    rng = np.random.default_rng(seed)
    body = BodyProportions.from_height(float(rng.uniform(1.2, 2.0)))
    from gesturebot.sim.kinematics import shoulder_offset

    start = shoulder_offset(body, side) + rng.normal(0.0, spread, 3)
    targets = start + np.cumsum(rng.normal(0.0, 0.05, (n, 3)), axis=0)
    whole = arm_ik(body, side, targets)
    previous = None
    for k in range(n):
        alone = arm_ik(body, side, targets[k : k + 1], previous)
        for name, value in alone.items():
            assert value[0].tobytes() == whole[name][k].tobytes(), (k, name)
        previous = {name: float(value[0]) for name, value in alone.items()}


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 30), st.floats(-2.0, 12.0))
def test_a_performance_interpolates_every_angle_bit_for_bit_as_np_interp(seed, n, t):
    # Performance.at interpolates all angles in one pass; each value must be exactly
    # np.interp's (the takes and every simulated figure depend on the bits): inside an
    # interval, on a sample time, before the start and after the end.
    from gesturebot.sim.users import Performance

    rng = np.random.default_rng(seed)
    times = np.cumsum(rng.uniform(0.01, 0.7, n)) - 0.01
    angles = {name: rng.uniform(-2.0, 2.0, n) for name in ("a", "b", "c")}
    perf = Performance("x", times, angles, (0.0, float(times[-1])))
    for when in (t, float(times[int(seed % n)]), float(times[0]), float(times[-1])):
        got = perf.at(when)
        assert list(got) == list(angles)
        for name, row in angles.items():
            assert np.float64(got[name]).tobytes() == np.interp(when, times, row).tobytes()


def test_a_target_out_of_the_arms_limits_never_makes_the_hand_jump():
    # The right hand swept across the chest past what the shoulder's limits allow: the
    # hand stops at the limit and follows the target back, it never folds the arm over
    # the shoulder (a metre between two frames, as the IK once did).
    body = BodyProportions.from_height(1.75)
    y = np.concatenate([np.linspace(-0.2, 0.45, 60), np.linspace(0.45, -0.2, 60)])
    targets = np.stack([np.full_like(y, 0.35), y, np.full_like(y, 0.3)], axis=1)
    angles = arm_ik(body, "right", targets)
    _, hand = arm_fk(body, "right", *angles.values())
    steps = np.linalg.norm(np.diff(hand, axis=0), axis=1)
    assert steps.max() < 0.05  # the target moves 0.011 m per frame
    assert np.linalg.norm(hand - targets, axis=1)[:5].max() < 1e-6  # reachable: reached


@pytest.mark.parametrize("preset", ["novice", "nervous"])
def test_no_gesture_moves_a_hand_faster_than_a_person_can(preset):
    users = Population(preset, seed=0).draw(4)
    worst = {}
    for name in sorted(GESTURES):
        for k, user in enumerate(users):
            perf = user.perform(name, np.random.default_rng(k))
            for side in ("left", "right"):
                arm = [perf.angles[f"{side}_{n}"] for n in ("shoulder_flexion",
                       "shoulder_abduction", "shoulder_rotation", "elbow_flexion")]  # fmt: skip
                _, hand = arm_fk(user.body, side, *arm)
                step = float(np.linalg.norm(np.diff(hand, axis=0), axis=1).max())
                worst[name] = max(worst.get(name, 0.0), step)
    # 0.35 m per 1/30 s is 10 m/s, beyond any arm; a flipped arm moves the hand ~1 m
    assert max(worst.values()) < 0.35, sorted(worst.items(), key=lambda kv: -kv[1])[:3]


def test_arm_fk_is_the_humanoids_own():
    rng = np.random.default_rng(1)
    body = BodyProportions.from_height(1.75)
    with World() as world:
        human = world.add_humanoid(1.75, x=0.0, y=0.0, yaw=0.0)
        for _ in range(10):
            ang = {f"right_{n}": float(rng.uniform(lo, hi)) for n, (lo, hi) in
                   (("shoulder_flexion", (-0.5, 2.5)), ("shoulder_abduction", (-0.3, 2.0)),
                    ("shoulder_rotation", (-1.2, 1.2)), ("elbow_flexion", (0.0, 2.4)))}  # fmt: skip
            human.set_angles(ang)
            elbow, hand = arm_fk(body, "right", *ang.values())
            base = np.array([0.0, 0.0, body.hip_height])
            p = human.joint_positions()
            np.testing.assert_allclose(hand[0] + base, p[JOINT_INDEX["right_hand"]], atol=1e-5)
            np.testing.assert_allclose(elbow[0] + base, p[JOINT_INDEX["right_elbow"]], atol=1e-5)


# -- recordings ------------------------------------------------------------------------


def test_a_take_written_and_read_back_is_equal(ideal_takes, tmp_path):
    take = ideal_takes["wave"][0]
    uid = take.frames[0].user_id
    path = write_recording(tmp_path / "wave.jsonl", take.frames,
                           [Segment("wave", uid, *take.segment)], source="test")  # fmt: skip
    rec = read_recording(path, strict=True)
    assert rec.problems == [] and rec.header["source"] == "test"
    assert len(rec.frames) == len(take.frames)
    for a, b in zip(rec.frames, take.frames, strict=True):
        assert a.stamp == b.stamp and a.user_id == b.user_id
        assert a.positions.tobytes() == b.positions.tobytes()
        assert a.confidence.tobytes() == b.confidence.tobytes()
    ((_segment, frames),) = list(rec.takes())
    np.testing.assert_array_equal(hands_minus_torso(frames, *take.segment), take.features)


def _frames(n=6, user=1):
    rng = np.random.default_rng(0)
    return [SkeletonFrame(k / 30, user, rng.normal(size=(15, 3)), np.ones(15)) for k in range(n)]


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda lines: [*lines[:-1], lines[-1][: len(lines[-1]) // 2]], "truncated"),
        (lambda lines: [*lines[:3], lines[4], lines[3], *lines[5:]], "backwards"),
        (lambda lines: [*lines[:2], lines[2].replace('"c":[1.0,', '"c":['), *lines[3:]],
         "missing joints"),
        (None, "NaN"),  # built below: a position replaced by NaN
    ],
)  # fmt: skip
def test_damaged_recordings_are_reported_with_file_and_line_and_skipped(tmp_path, damage, message):
    path = write_recording(tmp_path / "take.jsonl", _frames())
    text = path.read_text()
    lines = text.rstrip("\n").split("\n")
    if message == "NaN":  # replace the first position of frame 3 (line 4+1) by NaN
        import json

        obj = json.loads(lines[4])
        obj["p"][0] = float("nan")
        lines[4] = json.dumps(obj)
    else:
        lines = damage(lines)
    path.write_text("\n".join(lines) + ("\n" if message != "truncated" else ""))
    with pytest.raises(RecordingError, match=r"take\.jsonl:\d+:"):
        read_recording(path, strict=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = read_recording(path)
    assert len(rec.problems) == 1 and caught
    assert str(path) in str(caught[0].message)
    assert len(rec.frames) == 5  # every other frame survives


def test_a_file_that_is_not_a_recording_is_refused(tmp_path):
    bad = tmp_path / "x.jsonl"
    bad.write_text('{"hello": 1}\n')
    with pytest.raises(RecordingError, match="not a gesturebot-skeleton"):
        read_recording(bad)
    with pytest.raises(RecordingError, match="cannot read"):
        read_recording(tmp_path / "missing.jsonl")


# -- ROS bags -----------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", ["ros1", "mcap"])
def test_a_bag_written_by_the_project_is_read_by_rosbags_with_openni_tracker_frames(tmp_path, fmt):
    from rosbags.highlevel import AnyReader

    frames = _frames(4, user=2)
    path = write_tf_bag(tmp_path / ("t.bag" if fmt == "ros1" else "t_mcap"), frames, fmt)
    with AnyReader([path]) as reader:
        (conn,) = [c for c in reader.connections if c.topic == "/tf"]
        assert conn.msgtype == "tf2_msgs/msg/TFMessage"
        msgs = [reader.deserialize(raw, conn.msgtype) for _, _, raw in reader.messages()]
    assert len(msgs) == 4
    first = {t.child_frame_id: t for t in msgs[0].transforms}
    assert set(first) == {f"{mirror_name(j)}_2" for j in JOINTS}
    assert all(t.header.frame_id == "openni_depth_frame" for t in first.values())
    # mirrored, as openni_tracker publishes: the user's left hand is its "right_hand"
    lh = frames[0].positions[JOINT_INDEX["left_hand"]]
    tr = first["right_hand_2"].transform.translation
    assert (tr.x, tr.y, tr.z) == tuple(lh)
    back = read_tf_bag(path)  # and un-mirrored on the way in
    assert len(back) == 4
    for a, b in zip(back, frames, strict=True):
        np.testing.assert_array_equal(a.positions, b.positions)
        assert a.user_id == 2 and a.stamp == pytest.approx(b.stamp, abs=1e-9)


def test_mirroring_names():
    assert mirror_name("left_hand") == "right_hand"
    assert mirror_name("right_knee") == "left_knee"
    assert mirror_name("torso") == "torso"


# -- motion capture -----------------------------------------------------------------------


def test_a_deepmimic_clip_plays_and_moves_the_tracked_hands():
    perf = load_clip("punch")
    config = TrackerConfig(occlusion=False, calibration_delay=0.3)
    world, human, tracker = stage(render=False, config=config)
    with world:
        take = watch(world, human, tracker, perf)
        hands = np.stack([f.positions[[JOINT_INDEX["left_hand"], JOINT_INDEX["right_hand"]]]
                          for f in take.frames])  # fmt: skip
    assert len(take.frames) > 0.8 * perf.duration * 30
    assert hands[:, 1].std(axis=0).max() > 0.1  # the punching hand moves by decimetres
    with pytest.raises(KeyError, match="installed"):
        load_clip("moonwalk")


def test_a_walking_clip_moves_the_person_on_the_ground():
    perf = load_clip("walk", loops=2)
    assert perf.base is not None and perf.base[-1, 0] > 1.5  # walks forward, metres
    with World() as world:
        human = world.add_humanoid(1.75, x=0.0, y=0.0, yaw=math.pi / 2)  # facing +y
        human.script = perf.script(world.time, human.pose())
        world.run(perf.duration)
        x, y, _ = human.pose()
        assert y > 1.5 and abs(x) < 0.8


def test_a_recording_replays_as_a_skeleton_source_and_through_the_humanoid(ideal_takes, tmp_path):
    from gesturebot.sensing import ReplaySource, SkeletonSource
    from gesturebot.sim.mocap import performance_from_frames

    take = ideal_takes["rotate_in_circle"][0]
    rec = read_recording(write_recording(tmp_path / "c.jsonl", take.frames), strict=True)
    now = [take.frames[0].stamp - 1.0]
    source = ReplaySource(rec.frames, clock=lambda: now[0])
    assert isinstance(source, SkeletonSource) and source.poll() == []
    now[0] = take.frames[10].stamp
    assert [f.stamp for f in source.poll()] == [f.stamp for f in take.frames[:11]]
    now[0] = 1e9
    assert len(source.poll()) == len(take.frames) - 11 and source.done
    # played through the humanoid and seen again by the tracker: the same gesture
    perf = performance_from_frames(rec.frames, label="replay")
    world, human, tracker = stage(seed=3)
    with world:
        again = watch(world, human, tracker, perf)
    start = again.frames[0].stamp
    t0 = take.frames[0].stamp
    feats = hands_minus_torso(again.frames, start + (take.segment[0] - t0),
                              start + (take.segment[1] - t0))  # fmt: skip
    j = dtw_distance(feats, take.features, 10) / threshold(take.features)
    assert j < 0.5


def test_a_take_survives_its_array_form_exactly():
    """The sweep keeps takes on disk as arrays: what comes back is the same take."""
    from gesturebot.sim.takes import COMMAND, Take, protocol_take

    take = protocol_take(COMMAND("wave", tail=1.0), seed=2)
    assert take.label == "protocol" and take.segment is None and len(take.frames) > 30
    back = Take.from_arrays(take.label, take.arrays())
    assert back.segment is None and len(back.frames) == len(take.frames)
    for a, b in zip(take.frames, back.frames, strict=True):
        assert (a.stamp, a.user_id) == (b.stamp, b.user_id)
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.confidence, b.confidence)
    cut = Take("wave", take.frames, (1.0, 2.0)).trimmed(0.2)
    assert cut.segment == (1.0, 2.0) and all(0.8 <= f.stamp <= 2.2 for f in cut.frames)
    assert Take.from_arrays("wave", cut.arrays()).segment == (1.0, 2.0)


def test_a_half_gesture_is_the_first_half_of_the_gestures_path_then_rest():
    """Honest negatives: a person who starts a gesture and breaks it off half way."""
    from gesturebot.sim.gestures import GESTURES, HALF_GESTURES, gesture, is_gesture

    assert set(HALF_GESTURES) == {f"half_{n}" for n in GESTURES}
    phase = np.linspace(0.0, 1.0, 61)
    for name, g in GESTURES.items():
        half = gesture(f"half_{name}")
        assert is_gesture(half.name) and half.duration == pytest.approx(g.duration / 2)
        for fluid in (True, False):
            mine, whole = half.paths(phase, fluid), g.paths(0.5 * phase, fluid)
            assert mine.keys() == whole.keys()
            for hand in mine:
                np.testing.assert_allclose(mine[hand], whole[hand])
    # (a novice whose path does not drift out of its plane, nor is cut short or overdone:
    # those differ between the half and the whole path by design)
    user = replace(Population("novice", seed=2).draw(1)[0], plane_drift=0.0, extent_spread=0.0)
    full = user.perform("move_right", np.random.default_rng(0))
    broken = user.perform("half_move_right", np.random.default_rng(0))
    assert broken.duration < full.duration
    for name in ("right_shoulder_abduction", "right_elbow_flexion"):  # back at rest, as
        assert broken.angles[name][-1] == pytest.approx(full.angles[name][-1], abs=0.03)
    # not as far toward the centre line: the arm comes forward less
    assert (
        broken.angles["right_shoulder_flexion"].max() < full.angles["right_shoulder_flexion"].max()
    )


# -- the paper's novices: the traits of people ill at ease (§V.C) ------------------------------
def _right_hand(perf: object, body: BodyProportions) -> np.ndarray:
    """(T, 3) the right hand, relative to the shoulder, m (the arm's own frame)."""
    _, hand = arm_fk(body, "right", *(perf.angles[f"right_{n}"] for n in
                     ("shoulder_flexion", "shoulder_abduction", "shoulder_rotation",
                      "elbow_flexion")))  # fmt: skip
    return hand


def test_a_pause_inside_a_gesture_holds_the_hand_then_goes_on_along_the_same_path():
    body = BodyProportions.from_height(1.75)
    plain = SimUser().perform("move_right", np.random.default_rng(0))
    paused = SimUser(pause_probability=1.0, pause_length=1.0).perform(
        "move_right", np.random.default_rng(0)
    )
    assert paused.duration > plain.duration + 0.1
    a, b = _right_hand(plain, body), _right_hand(paused, body)
    speed = np.linalg.norm(np.diff(b, axis=0), axis=1) * 30.0
    t0, t1 = paused.segment
    inside = (paused.times[1:] > t0 + 0.6) & (paused.times[1:] < t1 - 0.6)
    still = np.convolve(speed[inside] < 1e-6, np.ones(6), "valid").max()
    assert still >= 6  # held still for at least 0.2 s in the middle of the gesture
    # the same places are visited: every paused hand position lies on the plain path
    gap = np.min(np.linalg.norm(b[:, None] - a[None], axis=2), axis=1)
    assert gap.max() < 0.02


def test_gestures_cut_short_or_overdone_vary_how_far_the_hand_goes():
    body = BodyProportions.from_height(1.75)

    def lengths(user, name, n=16):  # the right hand's path length, m
        rng = np.random.default_rng(5)
        return [np.linalg.norm(np.diff(_right_hand(user.perform(name, rng), body), axis=0),
                               axis=1).sum() for _ in range(n)]  # fmt: skip

    for name in ("move_right", "rotate_in_circle"):
        steady = lengths(SimUser(), name)
        varied = lengths(SimUser(extent_spread=0.3), name)
        assert np.ptp(steady) < 1e-2 * steady[0]  # (only the frames sampled differ)
        assert min(varied) < 0.95 * steady[0] < 1.1 * steady[0] < max(varied), name


def test_an_arm_that_drifts_from_its_plane_leaves_the_plane_of_the_circle():
    body = BodyProportions.from_height(1.75)

    def depth_spread(user):  # the circle is drawn in a frontal plane: x (forward) is constant
        perf = user.perform("rotate_in_circle", np.random.default_rng(2))
        t0, t1 = perf.segment
        inside = (perf.times > t0 + 0.6) & (perf.times < t1 - 0.6)
        return np.ptp(_right_hand(perf, body)[inside, 0])

    assert depth_spread(SimUser(plane_drift=0.4)) > depth_spread(SimUser()) + 0.03


def test_hands_out_of_step_break_the_mirror_symmetry_of_a_two_handed_gesture():
    body = BodyProportions.from_height(1.75)

    def asymmetry(user):
        perf = user.perform("turn_back_and_forth", np.random.default_rng(1))
        right = _right_hand(perf, body)
        _, left = arm_fk(body, "left", *(perf.angles[f"left_{n}"] for n in
                         ("shoulder_flexion", "shoulder_abduction", "shoulder_rotation",
                          "elbow_flexion")))  # fmt: skip
        return np.abs(right[:, 2] - left[:, 2]).max()  # the heights of the two hands

    assert asymmetry(SimUser()) < 1e-6
    assert asymmetry(SimUser(hand_lag=0.1)) > 0.02


def test_a_sloppy_rest_comes_down_beside_the_rest_then_settles_into_it():
    body = BodyProportions.from_height(1.75)
    neat = SimUser().perform("move_right", np.random.default_rng(3))
    sloppy = SimUser(rest_sloppiness=0.1).perform("move_right", np.random.default_rng(3))
    assert sloppy.segment[1] > neat.segment[1] + 0.5  # the hands settle for longer
    for name in sloppy.angles:  # and end in the same idle pose
        assert sloppy.angles[name][-1] == pytest.approx(neat.angles[name][-1], abs=1e-6)
    hand = _right_hand(sloppy, body)
    end = np.searchsorted(sloppy.times, sloppy.segment[1] - 0.8 / 1.0)
    assert np.linalg.norm(hand[end] - hand[-1]) > 0.02


def test_the_attention_pose_is_held_lower_and_more_briefly_by_uneasy_users():
    rng = np.random.default_rng(0)
    high = SimUser().pose("attention", rng)["left_shoulder_abduction"]
    low = [SimUser(attention_drop=0.3).pose("attention", rng)["left_shoulder_abduction"]
           for _ in range(40)]  # fmt: skip
    assert max(low) <= high + 1e-12 and np.mean(low) < high - 0.1
    holds = [SimUser(attention_hold=0.8).hold("attention", rng) for _ in range(40)]
    assert min(holds) >= 0.8 and np.mean(holds) < 1.5
    assert min(SimUser(attention_hold=0.8).hold("t_pose", rng) for _ in range(20)) >= 1.5


def test_a_careful_demonstration_is_slower_than_the_commands_after_it():
    user = SimUser(teach_tempo=0.7)
    taught = user.perform("move_right", np.random.default_rng(0), training=True)
    command = user.perform("move_right", np.random.default_rng(0))
    span = lambda p: p.segment[1] - p.segment[0]  # noqa: E731
    assert span(taught) > 1.3 * span(command)


def _circle_points(user: SimUser, seed: int = 4) -> np.ndarray:
    """The right hand (arm frame, m) while it draws the circle (the approach and return cut)."""
    body = BodyProportions.from_height(user.height)
    perf = user.perform("rotate_in_circle", np.random.default_rng(seed))
    t0, t1 = perf.segment
    inside = (perf.times > t0 + 1.0) & (perf.times < t1 - 1.2)
    return _right_hand(perf, body)[inside]


def test_a_circle_started_elsewhere_is_the_same_circle_and_an_elliptic_one_is_not_round():
    round_ = _circle_points(SimUser())
    turned = _circle_points(SimUser(circle_start=0.6))
    # the turned circle lies on the round one (the arm's IK reaches the same points) ...
    gap = np.min(np.linalg.norm(turned[:, None] - round_[None], axis=2), axis=1)
    assert gap.max() < 0.02

    # ... but starts elsewhere: where the hand meets the circle has moved
    def start(user, seed):  # the hand as the path begins (the approach takes 0.45 s)
        perf = user.perform("rotate_in_circle", np.random.default_rng(seed))
        k = np.searchsorted(perf.times, perf.segment[0] + 0.45)
        return _right_hand(perf, BodyProportions.from_height(1.75))[k]

    moved = [np.linalg.norm(start(SimUser(circle_start=0.6), s) - start(SimUser(), s))
             for s in range(8)]  # fmt: skip
    assert max(moved) > 0.08  # 0.6 rad on a 0.22 m circle: 0.13 m at one σ
    wide = _circle_points(SimUser(circle_aspect=0.3), seed=1)  # (a draw of e^a > 1.1)
    ratio = lambda p: np.ptp(p[:, 1]) / np.ptp(p[:, 2])  # noqa: E731  width / height
    assert abs(ratio(wide) - ratio(round_)) > 0.1


def test_circle_traits_leave_every_open_path_as_it_was_and_draw_nothing_for_it():
    plain, shaped = SimUser(), SimUser(circle_start=0.5, circle_aspect=0.2)
    for name in ("move_right", "turn_back_and_forth", "wave"):
        a, b = np.random.default_rng(9), np.random.default_rng(9)
        pa, pb = plain.perform(name, a), shaped.perform(name, b)
        for joint in pa.angles:
            np.testing.assert_array_equal(pa.angles[joint], pb.angles[joint])
        assert a.random() == b.random()  # the stream left where it was


def test_two_handed_circles_stay_mirror_images_when_turned():
    body = BodyProportions.from_height(1.75)
    perf = SimUser(circle_start=0.5, circle_aspect=0.2).perform(
        "two_handed_circle", np.random.default_rng(3)
    )
    right = _right_hand(perf, body)
    _, left = arm_fk(body, "left", *(perf.angles[f"left_{n}"] for n in
                     ("shoulder_flexion", "shoulder_abduction", "shoulder_rotation",
                      "elbow_flexion")))  # fmt: skip
    np.testing.assert_allclose(left[:, 2], right[:, 2], atol=1e-6)  # same heights
    np.testing.assert_allclose(left[:, 1], -right[:, 1], atol=1e-6)  # mirrored across


@pytest.mark.parametrize("trait, value", [
    ("pause_probability", 1.5), ("extent_spread", -0.1), ("plane_drift", math.nan),
    ("attention_hold", -1.0), ("teach_tempo", 0.0), ("hand_lag", 1.0),
    ("circle_start", -0.1), ("circle_aspect", 0.9),
])  # fmt: skip
def test_the_new_traits_are_checked(trait, value):
    with pytest.raises(ValueError, match=trait):
        SimUser(**{trait: value})
