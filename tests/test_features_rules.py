"""Feature sets beyond the paper's, and acceptance rules beyond its J < 1.

Body-frame features must look the same from any viewing angle; the margin rule must refuse
an input about as close to two gestures; the calibrated rule must know, per library, how
close the nearest negative comes, and keep that up to date as the library learns.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gesturebot.interaction.controller import ControllerConfig, InteractionController
from gesturebot.recognition import Recognizer
from gesturebot.recognition.rules import CalibratedRule, MarginRule, make_rule
from gesturebot.sensing.features import (
    FEATURE_SETS,
    body_frames,
    drop_glitches,
    features,
    hands_minus_torso,
)
from gesturebot.sensing.skeleton import JOINT_INDEX, SkeletonFrame


def _stream(seed: int = 0, n: int = 40, yaw: float = 0.0, shift=(0.0, 0.0, 0.0)):
    """A person 3 m ahead facing the sensor, waving the right hand; the whole scene turned
    by ``yaw`` about the vertical axis and moved by ``shift``."""
    rng = np.random.default_rng(seed)
    base = np.zeros((15, 3))
    j = JOINT_INDEX
    body = {"head": (0, 0, 0.75), "neck": (0, 0, 0.55), "torso": (0, 0, 0.3),
            "left_shoulder": (0, 0.2, 0.5), "right_shoulder": (0, -0.2, 0.5),
            "left_elbow": (0, 0.25, 0.25), "right_elbow": (0, -0.25, 0.25),
            "left_hand": (0, 0.25, 0.0), "right_hand": (0, -0.25, 0.0),
            "left_hip": (0, 0.1, 0.0), "right_hip": (0, -0.1, 0.0),
            "left_knee": (0, 0.1, -0.45), "right_knee": (0, -0.1, -0.45),
            "left_foot": (0, 0.1, -0.9), "right_foot": (0, -0.1, -0.9)}  # fmt: skip
    for name, (x, y, z) in body.items():
        # the person faces the sensor: their left is the sensor's right (−y), forward is −x
        base[j[name]] = (3.0 - x, -y, z)
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    frames = []
    for k in range(n):
        pos = base.copy()
        pos[j["right_hand"]] += (-0.3 * math.sin(k / 5), 0.2 * math.cos(k / 5), 0.4)
        pos += rng.normal(0, 0.002, pos.shape)
        pos = pos @ rot.T + np.asarray(shift)
        frames.append(SkeletonFrame(k / 30.0, 1, pos, np.ones(15)))
    return frames


def test_paper_features_are_hands_minus_torso_bit_for_bit():
    frames = _stream()
    assert np.array_equal(features(frames, "paper"), hands_minus_torso(frames))
    assert np.array_equal(features(frames), hands_minus_torso(frames))


def test_every_feature_set_has_three_values_per_joint():
    frames = _stream()
    for name, (joints, _) in FEATURE_SETS.items():
        f = features(frames, name)
        # position and displacement; body_motion: the hands' positions, every joint's
        # motion; paper_jackknife: the paper's six columns, then every joint's position
        dims = {"body_velocity": 6 * len(joints), "body_motion": 6 + 3 * len(joints),
                "paper_jackknife": 6 + 3 * len(joints)}  # fmt: skip
        assert f.shape == (len(hands_minus_torso(frames)), dims.get(name, 3 * len(joints))), name
        assert np.all(np.isfinite(f))
    f = features(frames, "body_velocity")
    np.testing.assert_allclose(f[:, :6], features(frames, "body"))
    np.testing.assert_allclose(f[1:-1, 6:], 3 * (f[2:, :6] - f[:-2, :6]) / 2)
    m, every = features(frames, "body_motion"), features(frames, "jackknife")
    np.testing.assert_allclose(m[:, :6], features(frames, "body"))
    np.testing.assert_allclose(m[1:-1, 6:], 3 * (every[2:] - every[:-2]) / 2)


@settings(max_examples=30, deadline=None)
@given(yaw=st.floats(-math.pi, math.pi), dx=st.floats(-2, 2), dy=st.floats(-2, 2))
def test_body_frame_features_look_the_same_from_any_viewing_angle(yaw, dx, dy):
    ref = _stream(seed=1)
    turned = _stream(seed=1, yaw=yaw, shift=(dx, dy, 0.0))
    for name in ("body", "arms", "whole_body", "body_velocity"):
        np.testing.assert_allclose(features(turned, name), features(ref, name), atol=1e-9)
    if abs(yaw) > 0.2:  # the paper's features change with the viewing angle
        assert not np.allclose(features(turned, "paper"), features(ref, "paper"), atol=1e-3)


def test_the_body_frame_points_forward_out_of_the_chest_and_left_along_the_shoulders():
    pos = np.stack([f.positions for f in _stream(n=1)])
    rot = body_frames(pos)[0]
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-9)
    assert rot[0] @ [-1, 0, 0] > 0.99  # the person faces the sensor: forward is −x
    assert rot[1] @ [0, -1, 0] > 0.99  # their left is the sensor's right
    assert rot[2] @ [0, 0, 1] > 0.99
    degenerate = np.zeros((1, 15, 3))
    np.testing.assert_array_equal(body_frames(degenerate)[0], np.eye(3))


def _arm_stream(n: int = 60, shoulder_noise: float = 0.0, seed: int = 0):
    """A person 3 m ahead facing the sensor, the right forearm (0.3 m, rigid) swinging
    about a still elbow; depth noise of ``shoulder_noise`` m on the shoulders only."""
    rng = np.random.default_rng(seed)
    j = JOINT_INDEX
    frames = []
    for k in range(n):
        pos = np.zeros((15, 3))
        pos[:] = (3.0, 0.0, 0.3)
        pos[j["neck"]] = (3.0, 0.0, 0.55)
        pos[j["left_shoulder"]] = (3.0, -0.18, 0.5)
        pos[j["right_shoulder"]] = (3.0, 0.18, 0.5)
        pos[j["left_elbow"]] = (3.0, -0.22, 0.25)
        pos[j["left_hand"]] = (3.0, -0.22, -0.05)
        pos[j["right_elbow"]] = (3.0, 0.22, 0.25)
        a = 0.8 * math.sin(k / 15)
        forearm = 0.3 * np.array([-math.sin(a), 0.0, math.cos(a)])
        pos[j["right_hand"]] = pos[j["right_elbow"]] + forearm
        for side in ("left_shoulder", "right_shoulder"):
            pos[j[side], 0] += rng.normal(0.0, shoulder_noise)
        frames.append(SkeletonFrame(k / 30.0, 1, pos, np.ones(15)))
    return frames


def test_a_hand_the_tracker_misplaces_for_a_moment_is_put_back_from_its_neighbours():
    clean = _arm_stream()
    glitched = []
    for k, f in enumerate(clean):
        pos = f.positions.copy()
        if 20 <= k < 32:  # 0.4 s, as openni_tracker's jumps: the hand 0.4 m off
            pos[JOINT_INDEX["right_hand"]] += (0.3, -0.2, 0.2)
        glitched.append(SkeletonFrame(f.stamp, 1, pos, f.confidence))
    for name in ("body", "body_velocity", "arms"):
        err = np.abs(features(glitched, name) - features(clean, name)).max()
        assert err < 0.03, (name, err)  # the swing, interpolated over 0.4 s
    assert np.abs(features(glitched, "paper") - features(clean, "paper")).max() > 0.25
    # a take without glitches is left exactly as it is
    pos = np.stack([f.positions for f in clean])
    assert np.array_equal(drop_glitches(pos, ("left_hand", "right_hand")), pos)


def test_a_hand_that_jumps_without_stretching_its_forearm_is_put_back_too():
    """A jump of the hand to a place as far from the elbow as the hand is (the forearm
    keeps its length, so the limb test cannot see it: a glitch of this kind was in one
    closed-loop user's demonstration) is found by the jump and the jump back; a single
    fast step that stays is movement and is kept."""
    j = JOINT_INDEX
    clean = _arm_stream()
    glitched, stepped = [], []
    for k, f in enumerate(clean):
        pos = f.positions.copy()
        if 20 <= k < 38:  # 0.6 s: the forearm swung 80° toward the camera
            elbow, hand = pos[j["right_elbow"]], pos[j["right_hand"]]
            fore = hand - elbow
            c, s = math.cos(1.4), math.sin(1.4)
            turned = np.array([c * fore[0] - s * fore[2], fore[1], s * fore[0] + c * fore[2]])
            pos[j["right_hand"]] = elbow + turned
        glitched.append(SkeletonFrame(f.stamp, 1, pos, f.confidence))
        pos = f.positions.copy()
        if k >= 30:
            pos[j["right_hand"]] += (0.0, 0.0, 0.25)  # a 0.25 m step that stays
        stepped.append(SkeletonFrame(f.stamp, 1, pos, f.confidence))
    moved = np.linalg.norm(glitched[25].positions[j["right_hand"]]
                           - clean[25].positions[j["right_hand"]])  # fmt: skip
    fore = [np.linalg.norm(f.positions[j["right_hand"]] - f.positions[j["right_elbow"]])
            for f in glitched]  # fmt: skip
    assert moved > 0.3 and np.ptp(fore) < 1e-9  # far off, the forearm as long as ever
    for name in ("body", "body_velocity"):
        err = np.abs(features(glitched, name) - features(clean, name)).max()
        assert err < 0.05, (name, err)  # the swing, interpolated over 0.6 s (0.33 m off)
    pos = np.stack([f.positions for f in stepped])
    assert np.array_equal(drop_glitches(pos, ("right_hand",)), pos)


def test_the_body_sets_average_away_the_depth_noise_the_paper_s_set_keeps(monkeypatch):
    """Kinect depth noise (σ 2.5 cm, the study's 3.9 m) on every joint: averaging each
    joint over 1/6 s before resampling brings the features nearer the noise-free take's
    than one interpolated frame per sample does, and the velocities most."""
    import gesturebot.sensing.features as fm

    rng = np.random.default_rng(3)
    clean = _arm_stream(n=90)
    noisy = []
    for f in clean:
        pos = f.positions.copy()
        pos[:, 0] += rng.normal(0.0, 0.025, 15)  # along the optical axis
        noisy.append(SkeletonFrame(f.stamp, 1, pos, f.confidence))

    def rms(name):
        return float(np.sqrt(np.mean((features(noisy, name) - features(clean, name)) ** 2,
                                     axis=0)).mean())  # fmt: skip

    smoothed = rms("body_velocity")
    monkeypatch.setattr(fm, "SMOOTH_WINDOW_S", 0.0)
    raw = rms("body_velocity")
    assert smoothed < 0.6 * raw, (smoothed, raw)
    # the paper's features are the paper's: one interpolated frame per sample
    monkeypatch.undo()
    assert np.array_equal(features(noisy, "paper"), hands_minus_torso(noisy))


def test_the_body_frame_does_not_wobble_with_the_noise_on_the_shoulders():
    # 2 cm of depth noise on each shoulder turns a per-frame body frame by ~6°; the
    # resting left hand (0.55 m below and beside the torso) must still stay put
    still = features(_arm_stream(n=150, shoulder_noise=0.0), "body")[:, :3]
    noisy = features(_arm_stream(n=150, shoulder_noise=0.02, seed=3), "body")[:, :3]
    per_frame = np.stack([body_frames(f.positions[None])[0] @ (
        f.positions[JOINT_INDEX["left_hand"]] - f.positions[JOINT_INDEX["torso"]])
        for f in _arm_stream(n=150, shoulder_noise=0.02, seed=3)])  # fmt: skip
    wobble = np.sqrt(np.mean((noisy - still) ** 2))
    assert wobble < 0.7 * np.sqrt(np.mean((per_frame - still[:1]) ** 2)), wobble


def test_unknown_feature_sets_are_refused_with_the_known_ones():
    with pytest.raises(ValueError, match="known: paper, body"):
        features(_stream(), "elbows")
    for bad in ("", "two words", 3):
        with pytest.raises(ValueError, match="feature-set name"):
            Recognizer(features=bad)
    with pytest.raises(ValueError, match="unknown feature set"):
        ControllerConfig(features="elbows")


def test_a_controller_refuses_a_recogniser_built_for_other_features(tmp_path):
    rec = Recognizer.open(tmp_path / "lib.gbl", features="body")
    with pytest.raises(ValueError, match="built for features 'body'"):
        InteractionController(rec, ["wave"], ask=lambda o: "wave")
    InteractionController(
        rec, ["wave"], ask=lambda o: "wave", config=ControllerConfig(features="body")
    )
    rec.close()
    assert Recognizer.open(tmp_path / "lib.gbl").features == "body"  # kept with the library


# ---------------------------------------------------------------------------- rules
def test_the_margin_rule_refuses_an_input_about_as_close_to_two_gestures():
    rule = MarginRule(ratio=0.8)
    assert rule.decide({"a": 0.4, "b": 0.9}).accepted
    d = rule.decide({"a": 0.4, "b": 0.45})
    assert not d.accepted and d.candidate == "a" and "not clear" in d.reason
    assert not rule.decide({"a": 1.2, "b": 3.0}).accepted  # the paper's bound still holds
    assert rule.decide({"a": 0.5}).accepted  # alone: nothing to be confused with
    assert not rule.decide({}).accepted
    for bad in (0.0, 1.5, math.nan):
        with pytest.raises(ValueError):
            MarginRule(ratio=bad)


def test_the_calibrated_rule_accepts_only_inputs_closer_than_the_nearest_negative():
    rule = CalibratedRule(factor=1.0, ratio=1.0)
    assert rule.decide({"a": 0.3, "b": 2.0}, {"a": 0.5, "b": 0.7}).accepted
    d = rule.decide({"a": 0.6, "b": 2.0}, {"a": 0.5, "b": 0.7})
    assert not d.accepted and "nearest negative 0.500" in d.reason
    assert rule.decide({"a": 0.6, "b": 2.0}, None).accepted  # uncalibrated: the paper's
    assert make_rule("calibrated", factor=0.9).params() == {"bound": 1.0, "factor": 0.9,
                                                            "ratio": 0.8}  # fmt: skip


def _walks(rng, n: int, frames: int = 30):
    return [np.cumsum(rng.normal(0, 0.05, (frames, 6)), axis=0) for _ in range(n)]


def test_the_calibration_is_the_nearest_negative_and_follows_learning():
    rng = np.random.default_rng(4)
    rec = Recognizer(rule="calibrated", clock=lambda: 0.0)
    a, b, c = _walks(rng, 3)
    for label, seq in zip("abc", (a, b, c), strict=True):
        rec.teach(label, seq)
    cal = rec.calibration()
    assert set(cal) == {"a", "b", "c"} and all(0 < v < math.inf for v in cal.values())
    # by hand for "a": b and c, and the splices of b and c (not those holding half of a)
    from gesturebot.recognition import dtw_distance

    thr = rec.threshold_of(rec.examples("a")[0])
    negs = [b, c, np.concatenate([b[:15], c[15:]]), np.concatenate([c[:15], b[15:]])]
    assert cal["a"] == pytest.approx(min(dtw_distance(n, a, 10) / thr for n in negs))
    assert rec.calibration() is cal  # unchanged memory: cached
    near_a = a + rng.normal(0, 0.01, a.shape)
    rec.learn("b", near_a)  # a "b" example right next to "a": a's nearest negative falls
    assert rec.calibration()["a"] < cal["a"]
    assert rec.calibration()["a"] == pytest.approx(dtw_distance(near_a, a, 10) / thr)
    rec.undo_last_learned()
    assert rec.calibration() == pytest.approx(cal)


def _calibration_by_hand(rec: Recognizer) -> dict[str, float]:
    """The calibration as the definition reads: every pair of demonstrations listed, the
    same deterministic choice of splices, one DTW per (negative, template)."""
    from gesturebot.recognition import dtw_distance
    from gesturebot.recognition.calibration import MAX_SPLICES

    demos = [g.examples[0] for g in rec]
    pairs = [(a, b) for a in demos for b in demos if a.label != b.label]
    if len(pairs) > MAX_SPLICES:
        pick = np.random.default_rng(len(pairs)).choice(len(pairs), MAX_SPLICES, False)
        pairs = [pairs[i] for i in sorted(pick)]
    negatives = [((e.label,), e.sequence) for g in rec for e in g.examples]
    negatives += [((a.label, b.label), np.concatenate([a.sequence[: len(a.sequence) // 2],
                                                         b.sequence[len(b.sequence) // 2 :]]))
                  for a, b in pairs]  # fmt: skip
    return {g.label: min((dtw_distance(q, e.sequence, 10) / rec.threshold_of(e)
                          for src, q in negatives if g.label not in src for e in g.examples),
                         default=math.inf) for g in rec}  # fmt: skip


def test_a_big_library_calibrates_in_batches_to_the_definition_s_values():
    """40 gestures × 3 examples (more than MAX_SPLICES pairs; the batch on all cores), then
    one more learned example (only its column and row computed): exactly the values of
    one DTW per pair."""
    rng = np.random.default_rng(8)
    rec = Recognizer(rule="calibrated", clock=lambda: 0.0, max_examples=3)
    for g in range(40):
        for k, seq in enumerate(_walks(rng, 3, frames=int(rng.integers(20, 40)))):
            (rec.teach if k == 0 else rec.learn)(f"g{g}", seq)
    assert rec.calibration() == _calibration_by_hand(rec)
    rec.learn("g3", rec.examples("g7")[1].sequence + 0.001)  # g7's nearest negative falls
    cal = rec.calibration()
    assert cal == _calibration_by_hand(rec)
    assert cal["g7"] < 0.01


def test_the_calibrated_rule_rejects_what_the_paper_would_guess_or_stretch_to():
    """Two confusable gestures (b is a drifting copy of a): an input midway between them
    is guessed by the paper's rule, rejected by the calibrated one (the margin); an input
    farther from a than b's own demonstration is, yet below the paper's bound, is accepted
    by the paper's rule and rejected by the calibrated one (the nearest negative)."""
    rng = np.random.default_rng(5)
    a = _walks(rng, 1)[0]
    drift = np.linspace(0, 1, 30)[:, None]
    paper = Recognizer(clock=lambda: 0.0)
    calibrated = Recognizer(rule="calibrated", clock=lambda: 0.0)
    for rec in (paper, calibrated):
        rec.teach("a", a)
        rec.teach("b", a + 0.4 * drift)
    midway, stretched = a + 0.2 * drift, a - 0.35 * drift
    assert paper.classify(midway).accepted and paper.classify(stretched).label == "a"
    assert "not clear" in calibrated.classify(midway).reason
    r = calibrated.classify(stretched)
    assert not r.accepted and "nearest negative" in r.reason and r.cost < 1.0
    assert calibrated.classify(a + 0.1 * drift).label == "a"
    assert calibrated.classify(a + 0.3 * drift).label == "b"


def test_scenarios_refuse_bad_rule_parameters(tmp_path):
    from gesturebot.experiments.scenario import ScenarioError, load_scenario

    path = tmp_path / "s.yaml"
    path.write_text("recognizer:\n  rule: margin\n  rule_params: {ratio: 2.0}\n")
    with pytest.raises(ScenarioError, match=r"recognizer\.rule"):
        load_scenario(path)
    path.write_text("recognizer:\n  features: elbows\n")
    with pytest.raises(ScenarioError, match="features"):
        load_scenario(path)
    path.write_text("recognizer:\n  rule: calibrated\n  rule_params: {factor: 0.9}\n"
                    "  features: body\n")  # fmt: skip
    sc = load_scenario(path)
    assert sc["recognizer"]["features"] == "body"
