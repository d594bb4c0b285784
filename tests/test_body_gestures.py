"""Whole-body gestures (gesturebot.sim.bodygestures): the vocabulary, what each moves on the
humanoid, the user's variation, mirroring, and that the arm gestures did not change."""

from __future__ import annotations

import hashlib
import math
import re
from pathlib import Path

import numpy as np
import pytest

import gesturebot.sim
from gesturebot.sensing import JOINT_INDEX, JOINTS
from gesturebot.sim import World
from gesturebot.sim.bodygestures import (
    BLEND_S,
    BODY_GESTURES,
    REST,
    ClipWindow,
    Composed,
    body_gesture,
    mirror_angles,
    mirror_base,
)
from gesturebot.sim.gestures import EVERYDAY, GESTURES, POSES, is_gesture
from gesturebot.sim.humanoid import ANGLE_LIMITS, ANGLES
from gesturebot.sim.kinematics import arm_fk
from gesturebot.sim.mocap import clips
from gesturebot.sim.users import PRESETS, Population, SimUser, sequence

ROOT = Path(__file__).resolve().parents[1]
STILL = SimUser(pause_before_idle=0.0)  # the nominal gesture, no hold at its end


# -- the arm gestures are performed bit for bit as before ------------------------------------
def _digest(h, perf) -> None:
    # rounded to 1e-9 (and −0 made +0) so that the last bit of a libm does not matter; a
    # changed draw moves values by far more
    def put(values) -> None:
        h.update((np.round(np.asarray(values, dtype=np.float64), 9) + 0.0).tobytes())

    h.update(perf.label.encode())
    put(perf.times)
    for n in sorted(perf.angles):
        h.update(n.encode())
        put(perf.angles[n])
    put(perf.segment)
    if perf.glitch is not None:
        h.update(perf.glitch.joint.encode())
        put([perf.glitch.start, perf.glitch.duration, *perf.glitch.offset])
    h.update(bytes([perf.wide, perf.base is None]))


def arm_fingerprint(preset: str = "novice") -> str:
    """Three users of ``preset`` perform every pose, gesture and everyday motion in one
    sequence, then each gesture and motion alone as a training take, from seeded
    generators."""
    h = hashlib.sha256()
    for i, user in enumerate(Population(preset, seed=0).draw(3)):
        rng = np.random.default_rng(100 + i)
        steps = [("pose", p, 0.5) for p in POSES]
        for k, name in enumerate([*GESTURES, *EVERYDAY]):
            steps += [("gesture", name, k % 2 == 0), ("pose", "idle", 0.3)]
        _digest(h, sequence(user, steps, rng))
        for name in [*GESTURES, *EVERYDAY]:
            _digest(h, user.perform(name, rng, training=True))
        h.update((np.round(rng.random(4), 9) + 0.0).tobytes())  # the stream left as it was
    return h.hexdigest()


#: measured with the novices of 2026-12-17 (:data:`NOVICE_2026_12_17`) and the experts, at
#: 50501d6 with only the circle's new place and start (2026-12-18): the code before the
#: circle traits (``circle_start``, ``circle_aspect``) were added. (Before the circle moved,
#: and before whole-body gestures were added: 3107a829… and 7ad6ba06….)
ARM_FINGERPRINT = "fec5745224af991dca1e356469ecc3cca6e8cf88093490a323f5d2e330445458"
EXPERT_FINGERPRINT = "092efe3c7ff3a4c1ec3bdaa7ddf1be2d0dee05657d9135a8d0c5b8d4c82820dd"
#: measured 2026-12-18 with the novices fitted to the paper (docs/users.md), circle traits included
NOVICE_FINGERPRINT = "4bf3ca8ab07d61c3cf90b347925758c157fd6c11f53410969e332552063de814"

#: the novice preset until 2026-12-17 (before the traits of people ill at ease)
NOVICE_2026_12_17 = {
    "height": ("normal", 1.72, 0.09, 1.5, 2.0), "tempo": ("uniform", 0.7, 1.3),
    "tempo_spread": ("fixed", 0.10), "tempo_variation": ("uniform", 0.15, 0.35),
    "amplitude": ("uniform", 0.85, 1.15), "amplitude_spread": ("fixed", 0.10),
    "offset": ("offset", 0.03), "offset_spread": ("fixed", 0.03),
    "jitter": ("uniform", 0.02, 0.04), "tremor": ("fixed", 0.003),
    "fluid": ("bernoulli", 0.8), "hesitation": ("fixed", 0.3),
    "pause_before_idle": ("fixed", 0.4), "pose_sloppiness": ("fixed", 0.08),
    "wide_probability": ("fixed", 0.02), "glitch_probability": ("fixed", 0.05),
}  # fmt: skip


def test_users_without_the_newer_traits_perform_bit_for_bit_as_before(monkeypatch):
    """Traits at their defaults draw nothing: the experts, and the novices of 2026-12-17,
    move exactly as they did before the traits of people ill at ease were added."""
    assert arm_fingerprint("expert") == EXPERT_FINGERPRINT
    monkeypatch.setitem(PRESETS, "novice", NOVICE_2026_12_17)
    assert arm_fingerprint("novice") == ARM_FINGERPRINT


def test_the_novices_perform_as_when_they_were_fitted():
    assert arm_fingerprint("novice") == NOVICE_FINGERPRINT


# -- the vocabulary ---------------------------------------------------------------------------
def test_the_vocabulary_is_complete_and_its_names_are_known_everywhere():
    assert len(BODY_GESTURES) >= 10
    assert gesturebot.sim.BODY_GESTURES is BODY_GESTURES
    assert not set(BODY_GESTURES) & (set(GESTURES) | set(EVERYDAY) | set(POSES))
    installed = set(clips())
    for name, g in BODY_GESTURES.items():
        assert g.name == name and body_gesture(name) is g and is_gesture(name)
        assert g.description and g.moves and set(g.moves) <= set(JOINTS)
        assert 1.2 <= g.duration <= 4.0, name
        if isinstance(g.source, ClipWindow):
            assert g.clip in installed and g.duration == pytest.approx(g.source.duration)
        else:
            assert isinstance(g.source, Composed) and g.clip is None
    assert {g.clip for g in BODY_GESTURES.values()} >= {"kick", "punch", "spin", "jump"}
    assert BODY_GESTURES["kick_left"].mirrored and not BODY_GESTURES["kick"].mirrored
    assert all(is_gesture(n) for n in [*GESTURES, *EVERYDAY]) and not is_gesture("moonwalk")
    with pytest.raises(KeyError, match="known: kick"):
        body_gesture("moonwalk")


def test_the_users_doc_lists_every_whole_body_gesture_with_its_picture():
    text = (ROOT / "docs" / "users.md").read_text(encoding="utf-8")
    section = text[text.index("## Whole-body gestures") :]
    section = section[: section.index("\n## ", 3)]
    rows = re.findall(r"^\| `(\w+)` \|", section, flags=re.MULTILINE)
    assert set(rows) == set(BODY_GESTURES)
    for name in BODY_GESTURES:
        assert f"img/body_gestures/{name}.png" in section
        assert (ROOT / "docs" / "img" / "body_gestures" / f"{name}.png").is_file()


# -- on the humanoid ---------------------------------------------------------------------------
def _joints(perf, yaw: float = 0.0) -> np.ndarray:
    """(T, 15, 3) OpenNI joints of the humanoid playing ``perf`` (forward kinematics, world
    frame), the person standing at the origin facing ``yaw``."""
    with World(seed=0) as world:
        human = world.add_humanoid(1.75, x=0.0, y=0.0, yaw=yaw)
        script = perf.script(0.0, (0.0, 0.0, yaw))
        out = []
        for t in perf.times:
            human.set_angles(script(float(t)))
            out.append(human.joint_positions())
    return np.array(out)


@pytest.fixture(scope="module")
def nominal():
    """Every whole-body gesture by the nominal user, and its joints (facing +x: the world
    frame is the starting body frame)."""
    out = {}
    for name in BODY_GESTURES:
        perf = STILL.perform(name, np.random.default_rng(0))
        out[name] = (perf, _joints(perf))
    return out


def _away(joints: np.ndarray, joint: str) -> np.ndarray:
    """How far ``joint`` is, over time, from where it was at rest, relative to the torso."""
    rel = joints[:, JOINT_INDEX[joint]] - joints[:, JOINT_INDEX["torso"]]
    return np.linalg.norm(rel - rel[0], axis=1)


def test_every_whole_body_gesture_moves_the_joints_it_says(nominal):
    for name, g in BODY_GESTURES.items():
        _, joints = nominal[name]
        for joint in g.moves:
            assert _away(joints, joint).max() > 0.3, (name, joint)
    _, kick = nominal["kick"]
    assert _away(kick, "right_foot").max() > 0.8
    # jumping jacks: both hands and both feet apart
    _, jacks = nominal["jumping_jacks"]
    J = JOINT_INDEX

    def gap(a, b):
        return np.linalg.norm(jacks[:, J[a]] - jacks[:, J[b]], axis=1)

    assert gap("left_hand", "right_hand").max() - gap("left_hand", "right_hand")[0] > 0.5
    assert gap("left_foot", "right_foot").max() - gap("left_foot", "right_foot")[0] > 0.5
    assert (jacks[:, J["left_hand"], 2] > jacks[:, J["head"], 2]).any()
    # a duck: knees and hips bent (which lifts the feet: the root's height is not
    # reproduced), the forearms over the head, the head bowed
    _, duck = nominal["duck"]
    assert (duck[:, J["left_foot"], 2] - duck[0, J["left_foot"], 2]).max() > 0.3
    assert (duck[:, J["right_hand"], 2] > duck[:, J["head"], 2]).any()
    assert duck[:, J["head"], 2].min() < duck[0, J["head"], 2] - 0.01
    # march: each knee comes up in turn, not both at once
    _, march = nominal["march"]
    up_l = march[:, J["left_knee"], 2] - march[0, J["left_knee"], 2] > 0.25
    up_r = march[:, J["right_knee"], 2] - march[0, J["right_knee"], 2] > 0.25
    assert up_l.any() and up_r.any() and not (up_l & up_r).any()


def test_gestures_that_move_the_person_set_the_base_and_bring_them_back(nominal):
    for name, g in BODY_GESTURES.items():
        perf, joints = nominal[name]
        moves_person = g.turns or name == "side_step"
        assert (perf.base is not None) == moves_person, name
    side, joints = nominal["side_step"]
    torso = joints[:, JOINT_INDEX["torso"]]
    assert torso[:, 1].max() > 0.35 and abs(torso[:, 0]).max() < 1e-9  # to the left, back
    assert np.allclose(side.base[-1], 0.0) and np.allclose(torso[-1, :2], 0.0)
    for name in ("spin", "spinkick", "dance"):
        perf, joints = nominal[name]
        yaw = perf.base[:, 2]
        assert abs(yaw[-1]) == pytest.approx(2 * math.pi) and np.abs(perf.base[:, :2]).max() == 0
        assert np.ptp(yaw) > 1.9 * math.pi, name  # a whole turn, facing ahead at the end
        np.testing.assert_allclose(joints[-1], joints[0], atol=1e-9)


def test_each_performance_starts_and_ends_in_the_users_idle_pose():
    users = [STILL, *Population("novice", seed=2).draw(2)]
    for k, user in enumerate(users):
        for name in BODY_GESTURES:
            perf = user.perform(name, np.random.default_rng(k))
            a, b = perf.segment
            table = np.stack([perf.angles[n] for n in ANGLES], axis=1)
            rest = (perf.times <= a) | (perf.times >= b)
            assert rest[0] and rest[-1] and (~rest).any()
            assert np.array_equal(table[rest], np.repeat(table[:1], rest.sum(), 0)), name
            moved = np.abs(table[~rest] - table[0]).max(axis=1)
            assert moved.max() > 0.4, name
            # the segment is the gesture: it moves out of the idle pose at once, and is
            # back at rest only at its end
            assert moved[1] > 1e-4 and moved[-2] > 1e-4, name
            assert perf.times[-1] - b >= 1.4 and a >= 0.3  # rest before and after
            if user is STILL:
                np.testing.assert_array_equal(table[0], [REST[n] for n in ANGLES])
            for n, (lo, hi) in ANGLE_LIMITS.items():
                assert lo <= perf.angles[n].min() and perf.angles[n].max() <= hi


def _path(perf, tempo: float, n: int = 61) -> np.ndarray:
    """(n, angles) of the gesture proper resampled by its phase (0 → 1)."""
    a = perf.segment[0] + BLEND_S / tempo
    b = perf.segment[1] - BLEND_S / tempo
    at = np.linspace(a, b, n)
    return np.stack([np.interp(at, perf.times, perf.angles[k]) for k in ANGLES], axis=1)


@pytest.mark.parametrize("name", ["kick", "march", "spin"])
def test_tempo_changes_the_duration_but_not_the_path(name):
    slow = SimUser(tempo=0.7, pause_before_idle=0.0).perform(name, np.random.default_rng(0))
    fast = SimUser(tempo=1.4, pause_before_idle=0.0).perform(name, np.random.default_rng(0))
    d_slow, d_fast = (p.segment[1] - p.segment[0] for p in (slow, fast))
    assert d_slow == pytest.approx(2.0 * d_fast, rel=0.01)
    # the same postures at the same phases, within the 30 Hz sampling of the fast one (a
    # kick's knee moves 0.4 rad in a frame of the clip)
    err = np.abs(_path(slow, 0.7) - _path(fast, 1.4))
    assert err.max() < 0.2 and err.mean() < 0.01
    other = SimUser(tempo=1.4, pause_before_idle=0.0).perform("jump", np.random.default_rng(0))
    assert np.abs(_path(slow, 0.7) - _path(other, 1.4)).mean() > 0.1  # a path differs
    if slow.base is not None:
        np.testing.assert_allclose(slow.base[-1], fast.base[-1], atol=1e-9)


def test_tempo_variation_warps_the_timing_but_keeps_the_path():
    steady = SimUser(pause_before_idle=0.0).perform("march", np.random.default_rng(0))
    uneven = SimUser(pause_before_idle=0.0, tempo_variation=0.5).perform(
        "march", np.random.default_rng(0)
    )
    a, b = _path(steady, 1.0, 200), _path(uneven, 1.0, 200)
    assert np.abs(a - b).max() > 0.2  # the same phase is reached at other times
    # every posture of the uneven execution is one of the steady path's (nearest frame)
    dense = _path(steady, 1.0, 2000)
    nearest = np.min(np.linalg.norm(b[:, None, :] - dense[None, :, :], axis=2), axis=1)
    assert nearest.max() < 0.05
    assert steady.segment == pytest.approx(uneven.segment)


def test_amplitude_scales_each_angles_deviation_from_the_idle_pose():
    rng = np.random.default_rng
    full = SimUser().perform("march", rng(0))
    half = SimUser(amplitude=0.5).perform("march", rng(0))
    for n in ANGLES:
        np.testing.assert_allclose(half.angles[n] - REST[n], 0.5 * (full.angles[n] - REST[n]),
                                   atol=1e-12)  # fmt: skip
    wide = SimUser(amplitude=3.0).perform("jumping_jacks", rng(0))
    for n, (lo, hi) in ANGLE_LIMITS.items():
        assert lo <= wide.angles[n].min() and wide.angles[n].max() <= hi
    assert wide.angles["left_hip_abduction"].max() == pytest.approx(ANGLE_LIMITS[
        "left_hip_abduction"][1])  # fmt: skip
    step = SimUser(amplitude=0.5).perform("side_step", rng(0))
    full_step = SimUser().perform("side_step", rng(0))
    assert step.base[:, 1].max() == pytest.approx(0.5 * full_step.base[:, 1].max())


def test_traits_shape_the_execution():
    rng = np.random.default_rng
    plain = SimUser().perform("punch", rng(0))
    late = [SimUser(hesitation=2.0).perform("punch", rng(k)).segment[0] for k in range(8)]
    assert np.mean(late) > plain.segment[0] + 1.0  # exponential, of mean 2 s
    held = [np.diff(SimUser(pause_before_idle=2.0).perform("punch", rng(k)).segment)[0]
            for k in range(8)]  # fmt: skip
    assert np.mean(held) > np.diff(SimUser(pause_before_idle=0.0).perform(
        "punch", rng(0)).segment)[0] + 1.0  # fmt: skip
    shaky = SimUser(jitter=0.04).perform("punch", rng(0))
    diff = np.abs(shaky.angles["left_knee_flexion"] - plain.angles["left_knee_flexion"])
    assert diff.max() > 0.01
    outside = (plain.times <= plain.segment[0]) | (plain.times >= plain.segment[1])
    assert diff[outside].max() == 0.0  # the noise is part of the movement, not of rest
    glitchy = SimUser(glitch_probability=1.0)
    g = glitchy.perform("punch_combo", rng(0), training=True).glitch
    assert g is not None and g.joint == "left_hand"
    assert glitchy.perform("punch_combo", rng(0)).glitch is None
    assert SimUser(wide_probability=1.0).perform("kick", rng(0)).wide
    forced = SimUser(fluid=False).perform("march", rng(0))
    assert not np.array_equal(forced.angles["left_hip_flexion"], plain.angles["left_hip_flexion"])


# -- mirroring ------------------------------------------------------------------------------------
def _other(name: str) -> str:
    """The name on the person's other side (itself for the head, neck and torso)."""
    return next(iter(mirror_angles({name: 0.0})))


def test_mirroring_swaps_the_sides_and_the_lateral_directions(nominal):
    angles = {"left_hip_abduction": 0.3, "right_knee_flexion": 1.0, "neck_yaw": 0.4,
              "neck_pitch": 0.2}  # fmt: skip
    assert mirror_angles(angles) == {"right_hip_abduction": 0.3, "left_knee_flexion": 1.0,
                                     "neck_yaw": -0.4, "neck_pitch": 0.2}  # fmt: skip
    assert mirror_angles(mirror_angles(angles)) == angles
    np.testing.assert_array_equal(mirror_base(np.array([[1.0, 2.0, 3.0]])), [[1.0, -2.0, -3.0]])
    assert mirror_base(None) is None
    for right, left in (("kick", "kick_left"), ("punch", "punch_left")):
        a, b = nominal[right][0], nominal[left][0]
        for n in ANGLES:
            sign = -1.0 if n == "neck_yaw" else 1.0
            np.testing.assert_array_equal(b.angles[n], sign * a.angles[_other(n)])
    # a mirrored kick kicks with the left foot, toward the person's left (+y, facing +x)
    _, kick = nominal["kick"]
    _, kick_left = nominal["kick_left"]
    assert _away(kick_left, "left_foot").max() > 2 * _away(kick_left, "right_foot").max()
    assert _away(kick, "right_foot").max() > 2 * _away(kick, "left_foot").max()
    peak = np.argmax(_away(kick, "right_foot"))
    peak_left = np.argmax(_away(kick_left, "left_foot"))
    assert kick[peak, JOINT_INDEX["right_foot"], 1] < -0.25
    assert kick_left[peak_left, JOINT_INDEX["left_foot"], 1] > 0.25
    # the whole body is the mirror image of the kick, joint for joint
    swapped = [JOINTS.index(_other(j)) for j in JOINTS]
    np.testing.assert_allclose(kick_left[:, :, 1], -kick[:, swapped, 1], atol=1e-9)
    np.testing.assert_allclose(kick_left[:, :, [0, 2]], kick[:, swapped][:, :, [0, 2]], atol=1e-9)


# -- reproducibility, sequences, the tracker ---------------------------------------------------
def test_a_seeded_population_replays_exactly():
    def run(seed):
        out = []
        for k, user in enumerate(Population("nervous", seed=seed).draw(2)):
            rng = np.random.default_rng(k)
            out += [user.perform(n, rng, training=True) for n in ("spin", "kick", "march")]
        return out

    def same(a, b):
        return (a.times.tobytes() == b.times.tobytes() and a.segment == b.segment
                and all(a.angles[n].tobytes() == b.angles[n].tobytes() for n in ANGLES)
                and (a.base is None) == (b.base is None)
                and (a.base is None or a.base.tobytes() == b.base.tobytes())
                and a.glitch == b.glitch and a.wide == b.wide)  # fmt: skip

    first, again, other = run(5), run(5), run(6)
    assert all(same(a, b) for a, b in zip(first, again, strict=True))
    assert not all(same(a, b) for a, b in zip(first, other, strict=True))


def test_whole_body_gestures_in_a_sequence_carry_the_base():
    user = Population("novice", seed=1).draw(1)[0]
    steps = [("pose", "t_pose", 1.0), ("gesture", "side_step", True), ("pose", "idle", 0.5),
             ("gesture", "spin", False), ("gesture", "wave", False)]  # fmt: skip
    perf = sequence(user, steps, np.random.default_rng(0))
    assert perf.base is not None and len(perf.base) == len(perf.times)
    assert perf.base[:, 1].max() > 0.25  # the side step
    assert perf.base[-1, 2] == pytest.approx(2 * math.pi)  # the spin, then held
    np.testing.assert_allclose(perf.base[-1, :2], 0.0, atol=1e-12)
    # a sequence of arm gestures moves nobody
    assert sequence(user, [("gesture", "wave", False)], np.random.default_rng(0)).base is None


def test_every_body_hand_moves_like_a_hand():
    """No jump of the hands (body frame) for novices: the retargeting's IK can flip an arm
    where a captured wrist leaves our reach; 0.35 m per 1/30 s is 10 m/s."""
    worst = {}
    for k, user in enumerate(Population("novice", seed=0).draw(3)):
        for name in BODY_GESTURES:
            perf = user.perform(name, np.random.default_rng(k))
            for side in ("left", "right"):
                _, hand = arm_fk(user.body, side, *(perf.angles[f"{side}_{j}"] for j in (
                    "shoulder_flexion", "shoulder_abduction", "shoulder_rotation",
                    "elbow_flexion")))  # fmt: skip
                step = float(np.linalg.norm(np.diff(hand, axis=0), axis=1).max())
                worst[name] = max(worst.get(name, 0.0), step)
    assert max(worst.values()) < 0.35, sorted(worst.items(), key=lambda kv: -kv[1])[:3]


def test_the_tracker_follows_a_whole_body_gesture_from_rest_to_rest():
    from gesturebot.sim import TrackerConfig
    from gesturebot.sim.takes import watch

    perf = SimUser().perform("march", np.random.default_rng(0))
    with World(seed=0) as world:
        robot = world.add_turtlebot()
        human = world.add_humanoid(1.75, x=3.6)
        tracker = world.add_tracker(robot, TrackerConfig(calibration_delay=0.3, occlusion=False),
                                    render=False)  # fmt: skip
        world.run(1.0)
        take = watch(world, human, tracker, perf)
    assert take.features is not None  # followed through the segment by one id
    knee = np.array([f.positions[JOINT_INDEX["left_knee"]] for f in take.frames])
    # seen by the sensor: the knee comes up (about 0.3 m; the tracker's 0.1 s smoothing
    # takes a little off the top)
    assert np.ptp(knee[:, 2]) > 0.25


def test_the_strips_are_written(tmp_path):
    from gesturebot.sim.picture import body_gesture_strips

    from .test_sim_tools import read_png

    (path,) = body_gesture_strips(tmp_path, names=["jumping_jacks"], size=(60, 80))
    img = read_png(path)
    assert path.name == "jumping_jacks.png" and img.shape[1] > 2 * img.shape[0]  # 5 in a row
    fifth = img.shape[1] // 5
    tiles = [img[:, k * fifth : (k + 1) * fifth].astype(int) for k in range(5)]
    assert np.abs(tiles[0] - tiles[1]).sum() > 0  # the person moved between two moments


def test_a_turn_or_a_step_cut_short_still_ends_where_the_whole_one_does():
    """A person who cuts a spin short still turns back to face the robot (a spin left
    part-way would leave every later act performed facing away)."""
    rng = np.random.default_rng
    for name in ("spin", "side_step"):
        whole = SimUser().perform(name, rng(0)).base[-1]
        for seed in range(6):
            cut = SimUser(extent_spread=0.5).perform(name, rng(seed)).base[-1]
            np.testing.assert_allclose(cut, whole, atol=1e-6, err_msg=name)
