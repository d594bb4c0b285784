"""The humanoid, the depth camera and the emulated openni_tracker."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gesturebot.sensing import CONFIDENCE_TRACKED, JOINT_INDEX, JOINTS, SkeletonFrame
from gesturebot.sim import (
    ANGLE_LIMITS,
    BodyProportions,
    CameraSpec,
    DepthNoise,
    TrackerConfig,
    World,
)

HAND = JOINT_INDEX["left_hand"]
R_HAND = JOINT_INDEX["right_hand"]
TORSO = JOINT_INDEX["torso"]


def sensor_truth(robot, human):
    """The humanoid's true joints in the robot's sensor frame (15, 3)."""
    cam, rot = robot.camera_pose()
    return (human.joint_positions() - cam) @ rot


def scene(seed=0, config=None, render=True, camera=None, x=3.0, y=0.0, height=1.75):
    world = World(seed=seed)
    robot = world.add_turtlebot()
    human = world.add_humanoid(height, x=x, y=y)
    tracker = world.add_tracker(robot, config or TrackerConfig(calibration_delay=0.5),
                                camera, render=render)  # fmt: skip
    return world, robot, human, tracker


# -- the humanoid ----------------------------------------------------------------------


def test_a_t_pose_puts_the_hands_at_shoulder_height_an_arm_away():
    with World() as world:
        human = world.add_humanoid(1.75, x=0.0, y=0.0, yaw=0.0)
        human.set_angles({"left_shoulder_abduction": math.pi / 2,
                          "right_shoulder_abduction": math.pi / 2})  # fmt: skip
        p = human.joint_positions()
        b = human.proportions
        reach = b.upper_arm + b.forearm + 0.4 * b.hand
        for side, sign in (("left", 1), ("right", -1)):
            shoulder, hand = p[JOINT_INDEX[f"{side}_shoulder"]], p[JOINT_INDEX[f"{side}_hand"]]
            assert hand[2] == pytest.approx(shoulder[2], abs=1e-6)
            assert (hand[1] - shoulder[1]) * sign == pytest.approx(reach, abs=1e-6)
        assert p[JOINT_INDEX["head"], 2] > p[JOINT_INDEX["neck"], 2] > p[TORSO, 2]
        assert p[JOINT_INDEX["left_foot"], 2] == pytest.approx(b.ankle_height, abs=1e-6)


def test_angles_mean_the_same_movement_on_both_sides_and_follow_the_facing():
    with World() as world:
        human = world.add_humanoid(1.6, x=1.0, y=2.0, yaw=math.pi / 2)  # facing +y
        human.set_angles({"left_shoulder_flexion": math.pi / 2,
                          "right_shoulder_flexion": math.pi / 2})  # fmt: skip
        p = human.joint_positions()
        for hand in (HAND, R_HAND):  # both arms point the way the person faces
            assert p[hand, 1] - 2.0 > 0.5
        assert p[HAND, 0] < 1.0 < p[R_HAND, 0]  # facing +y, the left hand is at -x
        human.set_angles({"left_elbow_flexion": math.pi / 2, "right_shoulder_flexion": 0.0})
        q = human.joint_positions()
        assert q[HAND, 2] > p[HAND, 2]  # a bent elbow lifts the forward-pointing forearm


def test_people_come_in_all_sizes_from_child_to_tall_adult():
    heights = [1.0, 1.1, 1.3, 1.6, 1.8, 2.1]
    bodies = [BodyProportions.from_height(h) for h in heights]
    assert all(np.diff([b.shoulder_height for b in bodies]) > 0)
    child, adult = bodies[1], bodies[4]
    assert child.head / child.height > adult.head / adult.height  # a child's larger head
    assert child.hip_height / child.height < adult.hip_height / adult.height
    for bad in (0.5, 2.5, math.nan, "tall"):
        with pytest.raises(ValueError):
            BodyProportions.from_height(bad)


def test_poses_outside_the_joint_limits_are_refused_and_change_nothing():
    with World() as world:
        human = world.add_humanoid()
        before = human.joint_positions()
        _lo, hi = ANGLE_LIMITS["left_elbow_flexion"]
        with pytest.raises(ValueError, match=r"left_elbow_flexion.*outside its limits"):
            human.set_angles({"right_elbow_flexion": 1.0, "left_elbow_flexion": hi + 0.2})
        with pytest.raises(ValueError, match="unknown joint angle 'left_wrist'"):
            human.set_angles({"left_wrist": 0.1})
        with pytest.raises(ValueError):
            human.set_angles({"neck_yaw": math.nan})
        np.testing.assert_array_equal(human.joint_positions(), before)


def test_several_people_share_a_scene_and_can_leave_it():
    with World() as world:
        people = [world.add_humanoid(h, x=3.0, y=y) for h, y in ((1.2, -1), (1.7, 0), (1.9, 1))]
        bodies = [set(h.bodies.values()) for h in people]
        assert not (bodies[0] & bodies[1]) and not (bodies[1] & bodies[2])
        world.remove_humanoid(people[1])
        assert world.humanoids == [people[0], people[2]]


# -- the camera -------------------------------------------------------------------------


def test_the_depth_image_shows_the_person_at_the_right_depth():
    world, robot, human, tracker = scene(config=TrackerConfig.ideal(occlusion=True))
    with world:
        world.run(0.1)
        img = tracker.image
        assert img.depth.shape == (120, 160) and img.depth.dtype == np.float32
        valid = img.depth[img.depth > 0]
        assert valid.min() >= 0.5 and valid.max() <= 4.5
        truth = sensor_truth(robot, human)
        u, v, inside = tracker.camera.project(truth[TORSO : TORSO + 1])
        assert inside[0]
        row, col = int(v[0]), int(u[0])
        assert img.body[row, col] == human.bodies["trunk"]
        # the chest's surface is half a chest in front of the spine's torso point
        expected = truth[TORSO, 0] - 0.5 * human.proportions.chest_depth
        assert img.depth[row, col] == pytest.approx(expected, abs=0.02)
        assert img.depth[0, 0] == img.depth[0, -1] == 0  # the sky: no reading


def test_the_field_of_view_is_the_kinects():
    cam = CameraSpec()
    half_h, half_v = math.radians(28.5), math.radians(21.5)
    pts = np.array([[2.0, 2.0 * math.tan(half_h) * 0.99, 0.0],  # just inside, left edge
                    [2.0, 2.0 * math.tan(half_h) * 1.01, 0.0],  # just outside
                    [2.0, 0.0, -2.0 * math.tan(half_v) * 0.99],  # just inside, bottom
                    [2.0, 0.0, -2.0 * math.tan(half_v) * 1.01],
                    [-2.0, 0.0, 0.0]])  # behind  # fmt: skip
    _, _, inside = cam.project(pts)
    assert inside.tolist() == [True, False, True, False, False]
    for bad in (dict(width=0), dict(hfov_deg=200.0), dict(min_range=5.0)):
        with pytest.raises(ValueError):
            CameraSpec(**bad)


def test_depth_noise_grows_with_the_square_of_distance():
    noise = DepthNoise()
    s1, s2, s4 = (noise.axial_sigma(z) for z in (1.0, 2.0, 4.0))
    assert s1 < s2 < s4
    # past the constant term the growth is quadratic: (4-0.4)² / (2-0.4)² ≈ 5
    assert (s4 - noise.axial_a) / (s2 - noise.axial_a) == pytest.approx(3.6**2 / 1.6**2)
    assert DepthNoise(enabled=False).axial_sigma(3.0) == 0.0


# -- the tracker ------------------------------------------------------------------------


def test_an_ideal_tracker_reports_the_true_joints_in_the_sensor_frame():
    world, robot, human, tracker = scene(config=TrackerConfig.ideal(), y=0.8)
    with world:
        human.set_angles({"right_shoulder_abduction": 1.2})
        world.run(0.5)
        frames = tracker.poll()
        assert len(frames) == 15  # 30 Hz, from the first capture
        np.testing.assert_allclose(frames[-1].positions, sensor_truth(robot, human), atol=1e-9)
        assert (frames[-1].confidence == CONFIDENCE_TRACKED).all()
        # REP 103 sensor frame: ahead is +x, the person stands to the robot's left (+y)
        assert frames[-1].positions[TORSO, 0] == pytest.approx(3.0 - 0.013, abs=0.01)
        assert frames[-1].positions[TORSO, 1] > 0.7


def test_tracked_joints_carry_the_trackers_noise_not_the_cameras_per_pixel_noise():
    """A still person's joints are reported within the body tracker's joint noise (its
    still σ × depth / reference, per joint), a tiny fraction of the depth camera's
    per-pixel σ at that depth (a tracker fits each joint to thousands of pixels)."""
    world, robot, human, tracker = scene(seed=4, x=2.6)
    cfg = tracker.config
    still = cfg.joint_noise.per_joint("still") / 1000.0 * 2.587 / cfg.joint_noise.reference_m
    with world:
        human.set_angles({"right_shoulder_abduction": 0.8, "left_elbow_flexion": 0.7})
        world.run(4.0)
        frames = tracker.poll()
        assert len(frames) > 30, "the user should be tracked after the calibration delay"
        truth = sensor_truth(robot, human)
        seen = np.all([f.confidence == CONFIDENCE_TRACKED for f in frames], axis=0)
        assert seen.sum() >= 10
        errors = np.array([f.positions - truth for f in frames[10:]])[:, seen]  # (T, J, 3)
        spread = errors.std(axis=(0, 2))
        assert np.all(spread > 0.4 * still[seen]) and np.all(spread < 2.5 * still[seen])
        assert np.all(np.abs(errors).max(axis=(0, 2)) < 6 * still[seen])
        assert spread.max() < 0.1 * cfg.noise.axial_sigma(2.6)  # the camera's: 10.4 mm


def test_an_occluder_between_camera_and_hand_drops_the_hands_confidence():
    world, robot, human, tracker = scene(seed=2, x=3.2)
    with world:
        human.set_angles({"left_shoulder_flexion": 0.5, "left_elbow_flexion": 1.0})
        world.run(1.0)
        before = tracker.poll()[-1]
        assert before.confidence[HAND] == CONFIDENCE_TRACKED
        cam, _ = robot.camera_pose()
        hand = human.joint_positions()[HAND]
        at = cam + 0.5 * (hand - cam)
        world.add_box((0.1, 0.15, 0.15), x=float(at[0]), y=float(at[1]), z=float(at[2]))
        world.run(0.2)
        after = tracker.poll()[-1]
        assert after.confidence[HAND] < CONFIDENCE_TRACKED
        assert after.confidence[R_HAND] == CONFIDENCE_TRACKED  # the other hand is in view
        # the hidden hand is estimated where it was relative to the torso
        np.testing.assert_allclose(after.positions[HAND] - after.positions[TORSO],
                                   before.positions[HAND] - before.positions[TORSO],
                                   atol=0.05)  # fmt: skip


def test_occlusion_needs_no_image_and_drawing_images_changes_nothing_reported():
    """Occlusion is one ray per joint through its pixel: a tracker that draws the depth
    images at every capture reports bit for bit what one that draws none reports (same
    seed), the occluded hand included; and the ray agrees with the image about what is
    in front of the hand."""
    runs = []
    for render in (False, True):
        world, robot, human, tracker = scene(seed=2, x=3.2, render=render)
        with world:
            human.set_angles({"left_shoulder_flexion": 0.5, "left_elbow_flexion": 1.0})
            world.run(1.0)
            cam, _ = robot.camera_pose()
            hand = human.joint_positions()[HAND]
            at = cam + 0.5 * (hand - cam)
            box = world.add_box((0.1, 0.15, 0.15), x=float(at[0]), y=float(at[1]),
                                z=float(at[2]))  # fmt: skip
            world.run(0.5)
            frames = tracker.poll()
            runs.append([(f.stamp, f.user_id, f.positions.tobytes(), f.confidence.tobytes())
                         for f in frames])  # fmt: skip
            assert frames[-1].confidence[HAND] < CONFIDENCE_TRACKED
            if render:  # the image shows the box at the hand's pixel, nearer than the hand
                u, v, _ = tracker.camera.project(sensor_truth(robot, human)[HAND : HAND + 1])
                img = tracker.image
                assert img.body[round(v[0]), round(u[0])] == box
    assert runs[0] == runs[1]


def test_a_hand_hidden_by_the_users_own_trunk_loses_confidence():
    world, _robot, human, tracker = scene(seed=2, x=3.2)
    with world:
        world.run(1.0)
        assert tracker.poll()[-1].confidence[HAND] == CONFIDENCE_TRACKED
        # the user turns away from the robot and holds the left hand in front of the belly
        human.place(3.2, 0.0, 0.0)
        human.set_angles({"left_shoulder_flexion": 0.4, "left_shoulder_abduction": -0.45,
                          "left_elbow_flexion": 1.3})  # fmt: skip
        world.run(0.2)
        frame = tracker.poll()[-1]
        assert frame.confidence[HAND] < CONFIDENCE_TRACKED
        assert frame.confidence[R_HAND] == CONFIDENCE_TRACKED


def test_walking_out_of_view_loses_the_user_and_coming_back_reacquires_after_the_delay():
    delay = 1.5
    period = 1 / 30
    world, _robot, human, tracker = scene(seed=1, config=TrackerConfig(calibration_delay=delay),
                                         y=6.0)  # far to the side: out of view  # fmt: skip
    with world:
        world.run(1.0)
        assert tracker.poll() == []  # not tracked: reported as nothing, not as garbage
        human.place(3.0, 0.0, math.pi)  # walks into view
        entered = world.time
        world.run(delay + 0.5)
        frames = tracker.poll()
        # tracked from the first capture at least `delay` after coming into view
        assert frames and entered + delay - 1e-9 <= frames[0].stamp <= entered + delay + 2 * period
        first_id = frames[0].user_id
        human.place(3.0, 6.0, math.pi)  # walks out
        world.run(1.0)
        tracker.poll()
        assert tracker.state_of(human).state == "absent"
        world.run(1.0)
        assert tracker.poll() == []
        human.place(3.0, 0.0, math.pi)  # and back in
        back = world.time
        world.run(delay - 0.3)
        assert tracker.poll() == []  # still calibrating
        world.run(0.6)
        frames = tracker.poll()
        assert frames and back + delay - 1e-9 <= frames[0].stamp <= back + delay + 2 * period
        assert frames[0].user_id != first_id  # a new id, as openni_tracker gives


def test_a_robot_that_turns_away_stops_seeing_its_user_and_finds_them_again_under_a_new_id():
    """openni_tracker drops a user who has left the view: a turning robot does not keep
    "seeing" a frozen skeleton behind it. Turned slowly (under the rotation-loss threshold),
    so it is the field of view that loses them, after ``lose_after``."""
    cfg = TrackerConfig(calibration_delay=0.5, occlusion=False)
    world, robot, human, tracker = scene(seed=2, config=cfg, render=False, x=2.5)
    with world:
        world.run(1.5)
        before = tracker.poll()
        assert before and {f.user_id for f in before} == {1}
        robot.command(0.0, 0.6)  # rad/s, below rotation_threshold (0.8)
        gone = None
        while abs(robot.true_pose()[2]) < math.radians(120):
            world.run(1 / 30)
            frames = tracker.poll()
            if tracker.state_of(human).seen.sum() < cfg.min_joints_seen and gone is None:
                gone = world.time  # out of view from here on
            if gone is not None and world.time > gone + cfg.lose_after + 2 / 30:
                assert frames == [], "reported after leaving the view for longer than lose_after"
        assert gone is not None and tracker.state_of(human).state == "absent"
        robot.command(0.0, 0.0)
        world.run(1.0)
        assert tracker.poll() == []  # still facing away: nobody
        robot.command(0.0, -0.6)  # and back
        while robot.true_pose()[2] > 0.05:
            world.run(1 / 30)
        robot.command(0.0, 0.0)
        world.run(cfg.calibration_delay + 0.5)
        after = tracker.poll()
        assert after and {f.user_id for f in after} == {2}  # found again, a new id


def test_a_user_out_of_view_for_less_than_lose_after_is_kept():
    world, _robot, human, tracker = scene(seed=1, config=TrackerConfig(calibration_delay=0.2))
    with world:
        world.run(0.5)
        user = tracker.state_of(human).user_id
        human.place(3.0, 6.0, math.pi)
        world.run(0.3)  # under lose_after = 0.5 s
        human.place(3.0, 0.0, math.pi)
        world.run(0.3)
        assert tracker.state_of(human).state == "tracked"
        assert tracker.state_of(human).user_id == user


def test_two_users_get_distinct_stable_ids():
    world, _robot, human, tracker = scene(seed=5, y=0.6)
    with world:
        other = world.add_humanoid(1.4, x=3.4, y=-0.6)
        world.run(3.0)
        frames = tracker.poll()
        ids = {f.user_id for f in frames}
        assert len(ids) == 2
        by_id: dict[int, list[SkeletonFrame]] = {}
        for f in frames:
            by_id.setdefault(f.user_id, []).append(f)
        for seq in by_id.values():  # one id per person for the whole run: y never jumps
            ys = [f.positions[TORSO, 1] for f in seq]
            assert max(ys) - min(ys) < 0.1
        assert tracker.state_of(human).user_id != tracker.state_of(other).user_id


def test_a_person_behind_the_robot_or_too_far_is_never_tracked():
    world, _robot, human, tracker = scene(x=-2.5)  # behind the camera
    with world:
        far = world.add_humanoid(1.8, x=6.0, y=0.0)  # beyond 4.5 m
        world.run(2.0)
        assert tracker.poll() == []
        assert tracker.state_of(human).state == tracker.state_of(far).state == "absent"


def test_fast_rotation_loses_the_user_and_slow_rotation_does_not():
    def lost_while_turning(rate, rotation_loss=True):
        # field_of_view off: the user stays "in view" however the robot turns, so only the
        # rotation effect can lose them
        cfg = TrackerConfig.ideal(rotation_loss=rotation_loss)
        world, robot, human, tracker = scene(seed=9, config=cfg, render=False)
        with world:
            world.run(0.2)
            start = tracker.state_of(human).user_id
            assert start is not None
            robot.command(0.0, rate)
            world.run(2.5)  # ramps up at 2 rad/s², then turns at full rate
            state = tracker.state_of(human)
            return state.state != "tracked" or state.user_id != start

    assert lost_while_turning(math.pi)
    assert not lost_while_turning(0.6)  # under the 0.8 rad/s threshold
    assert not lost_while_turning(math.pi, rotation_loss=False)


def test_the_same_seed_gives_bit_identical_tracker_output():
    def run(seed):
        world, robot, human, tracker = scene(seed=seed, x=2.7)
        with world:
            human.script = lambda t: {"right_shoulder_abduction": 1.0 + 0.5 * math.sin(2 * t)}
            robot.command(0.1, 0.2)
            world.run(1.5)
            frames = tracker.poll()
            return (
                np.stack([f.positions for f in frames]),
                np.stack([f.confidence for f in frames]),
                tracker.image.depth.copy(),
            )

    a, b, c = run(11), run(11), run(12)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])


def test_without_rendering_the_tracker_works_from_geometry():
    cfg = TrackerConfig(occlusion=False, calibration_delay=0.2)
    world, robot, human, tracker = scene(config=cfg, render=False)
    with world:
        world.run(1.0)
        frames = tracker.poll()
        assert frames and tracker.image is None
        np.testing.assert_allclose(frames[-1].positions, sensor_truth(robot, human), atol=0.1)


def test_the_tracker_refuses_bad_configurations():
    with World() as world:
        robot = world.add_turtlebot()
        with World() as other:
            with pytest.raises(ValueError, match="belong"):
                other.add_tracker(robot)
    for bad in (dict(rate_hz=0.0), dict(calibration_delay=-1.0), dict(min_joints_seen=0),
                dict(lose_after=math.inf)):  # fmt: skip
        with pytest.raises(ValueError):
            TrackerConfig(**bad)


def test_skeleton_frames_validate_their_arrays():
    good = SkeletonFrame(0.0, 1, np.zeros((15, 3)), np.ones(15))
    assert good.hands_minus_torso().shape == (6,)
    assert good.joint("head").shape == (3,)
    with pytest.raises(KeyError, match="unknown joint"):
        good.joint("tail")
    with pytest.raises(ValueError, match=r"\(15, 3\)"):
        SkeletonFrame(0.0, 1, np.zeros((14, 3)), np.ones(15))
    bad = np.zeros((15, 3))
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        SkeletonFrame(0.0, 1, bad, np.ones(15))
    assert len(JOINTS) == 15


# -- body-tracker errors (TrackerErrors) ---------------------------------------------------

QUIET = DepthNoise(enabled=False)  # the depth noise off: only the errors under test remain


def _errors_scene(errors, x=3.0, seed=4):
    cfg = TrackerConfig(
        calibration_delay=0.2,
        occlusion=False,
        noise=QUIET,
        joint_noise=None,
        smoothing=0.0,
        errors=errors,
    )
    return scene(seed=seed, config=cfg, render=False, x=x)


def _reports(world, robot, human, tracker, seconds):
    """(reported, true) joint positions (T, 15, 3) and confidences (T, 15) per capture."""
    reported, truth, conf = [], [], []
    tracker.poll()
    for _ in range(round(seconds * 30)):
        world.run(1 / 30)
        for f in tracker.poll():
            reported.append(f.positions)
            conf.append(f.confidence)
            truth.append(sensor_truth(robot, human))
    return np.array(reported), np.array(truth), np.array(conf)


def test_body_tracker_errors_are_off_by_default_and_draw_from_a_stream_of_their_own():
    from gesturebot.sim import TRACKER_ERRORS, TrackerErrors

    assert not TrackerConfig().errors.enabled and TRACKER_ERRORS["none"]() == TrackerErrors()
    assert TRACKER_ERRORS["kinect_v2"]().enabled
    runs = []
    # switched on with effects too rare to happen: every other draw must be as it was
    for errors in (TrackerErrors(), TrackerErrors(snap_hazard=1e-12)):
        cfg = TrackerConfig(calibration_delay=0.2, occlusion=False, errors=errors)
        world, robot, human, tracker = scene(seed=5, config=cfg, render=False)
        with world:
            runs.append(_reports(world, robot, human, tracker, 1.0)[0])
    np.testing.assert_array_equal(runs[0], runs[1])
    with pytest.raises(ValueError, match="jitter must be ≥ 0"):
        TrackerErrors(jitter=-1.0)
    with pytest.raises(ValueError, match="jitter_time must be > 0"):
        TrackerErrors(jitter_time=0.0)


def test_jitter_grows_with_depth_and_is_correlated_over_its_time():
    from gesturebot.sim import TrackerErrors

    errors = TrackerErrors(jitter=0.004, jitter_time=0.1)
    sigma = {}
    for x in (2.5, 4.0):  # nearer, the robot's low camera does not see the torso
        world, robot, human, tracker = _errors_scene(errors, x=x)
        with world:
            world.run(0.5)
            reported, truth, conf = _reports(world, robot, human, tracker, 12.0)
        assert (conf[:, TORSO] == CONFIDENCE_TRACKED).all()
        err = (reported - truth)[:, TORSO, 1]  # across the optical axis
        sigma[x] = float(np.std(err))
        lag1 = float(np.corrcoef(err[1:], err[:-1])[0, 1])
        assert lag1 > 0.5  # 1/30 s apart against a 0.1 s correlation time: e^(-1/3) ≈ 0.72
    for x, s in sigma.items():
        assert s == pytest.approx(0.004 * x, rel=0.35)
    assert sigma[4.0] > 1.25 * sigma[2.5]


def test_hands_held_together_are_now_and_then_reported_swapped():
    from gesturebot.sim import TrackerErrors

    world, robot, human, tracker = _errors_scene(TrackerErrors(swap_hazard=5.0))
    with world:
        # both hands in front of the chest, a few centimetres apart
        human.set_angles({"left_shoulder_flexion": 1.2, "right_shoulder_flexion": 1.2,
                          "left_shoulder_abduction": -0.35, "right_shoulder_abduction": -0.35,
                          "left_elbow_flexion": 0.6, "right_elbow_flexion": 0.6})  # fmt: skip
        world.run(0.5)
        reported, truth, _ = _reports(world, robot, human, tracker, 4.0)
    gap = np.linalg.norm(truth[:, HAND] - truth[:, R_HAND], axis=1)
    assert gap.max() < 0.15  # close enough to be confused
    swapped = np.linalg.norm(reported[:, HAND] - truth[:, R_HAND], axis=1) < 1e-9
    right = np.linalg.norm(reported[:, HAND] - truth[:, HAND], axis=1) < 1e-9
    assert swapped.any() and right.any() and (swapped | right).all()


def test_a_fast_hand_snaps_away_now_and_then_and_a_slow_one_never():
    from gesturebot.sim import TrackerErrors

    def swinging(errors, rate):
        """The reported joints of a right arm swinging 1.2 rad at ``rate`` Hz (about 9 m/s
        at the hand at 2 Hz, 0.5 m/s at 0.1 Hz)."""
        world, robot, human, tracker = _errors_scene(errors)
        with world:
            human.script = lambda t: {"right_shoulder_flexion":
                                      1.3 + 1.2 * math.sin(2 * math.pi * rate * t)}  # fmt: skip
            world.run(0.5)
            return _reports(world, robot, human, tracker, 5.0)[0]

    errors = TrackerErrors(snap_hazard=2.0, snap_speed=1.5, snap_size=0.25)
    for rate in (2.0, 0.1):
        # against the same run without errors: the errors' draws are a stream of their own
        off = np.linalg.norm(swinging(errors, rate) - swinging(TrackerErrors(), rate), axis=2)
        assert off[:, R_HAND].max() <= 0.25 + 1e-9
        if rate > 1:
            assert (off[:, R_HAND] > 0.02).sum() >= 3  # snapped, a few captures at a time
        else:
            assert off[:, R_HAND].max() < 1e-9
        assert off[:, HAND].max() < 1e-9  # the still hand never snaps


def test_crossed_legs_are_lost_and_held_where_they_were():
    from gesturebot.sim import TrackerErrors

    knee, foot = JOINT_INDEX["left_knee"], JOINT_INDEX["left_foot"]
    world, robot, human, tracker = _errors_scene(TrackerErrors(crossed_legs=True))
    with world:
        world.run(0.5)
        tracker.poll()
        world.run(0.2)
        standing = tracker.poll()[-1]
        assert standing.confidence[foot] == CONFIDENCE_TRACKED
        # the left leg crosses in front of the right one
        human.set_angles({"left_hip_flexion": 0.4, "left_hip_abduction": -0.5,
                          "right_hip_abduction": -0.3})  # fmt: skip
        world.run(0.3)
        crossed = tracker.poll()[-1]
        truth = sensor_truth(robot, human)
    assert crossed.confidence[foot] == crossed.confidence[knee] == 0.0
    np.testing.assert_allclose(crossed.positions[foot], standing.positions[foot], atol=1e-9)
    assert np.linalg.norm(truth[foot] - standing.positions[foot]) > 0.1  # the foot did move
    assert crossed.confidence[HAND] == CONFIDENCE_TRACKED  # the rest is still tracked
