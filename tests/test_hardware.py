"""The hardware side without ROS: openni_tracker's /tf as frames, the robot's loop and its
watchdogs, the commanded base, and replaying a bag through the loop (rosbags only)."""

from __future__ import annotations

import contextlib
import math

import numpy as np
import pytest

from gesturebot.interaction import CommandedBase, InteractionLoop, LoopConfig
from gesturebot.interaction.base import DriveLimits
from gesturebot.recognition import Recognizer
from gesturebot.sensing.openni import OpenNIAssembler, mirror_name, parse_child
from gesturebot.sensing.rosbag import read_tf_bag, write_tf_bag
from gesturebot.sensing.skeleton import JOINT_INDEX, JOINTS, SkeletonFrame

GESTURE = "turn_back_and_forth"


@pytest.fixture(scope="module")
def take():
    from gesturebot.sim.takes import TEACH_AND_COMMAND, protocol_take

    return protocol_take(TEACH_AND_COMMAND(GESTURE, tail=9.0), seed=0).frames


def _skeleton(user=1, stamp=0.0, seed=0):
    rng = np.random.default_rng(seed)
    return SkeletonFrame(
        stamp, user, rng.normal(0, 0.3, (15, 3)) + np.array([3.0, 0.0, 1.0]), np.ones(15)
    )


# -- openni_tracker's /tf ----------------------------------------------------------------


def _joint_messages(f: SkeletonFrame, step=1e-6, parent="openni_depth_frame"):
    """openni_tracker's messages for one skeleton: one per joint, mirrored names."""
    return [(f.stamp + k * step, parent, f"{mirror_name(j)}_{f.user_id}", f.positions[k])
            for k, j in enumerate(JOINTS)]  # fmt: skip


def test_per_joint_transforms_with_their_own_stamps_become_one_unmirrored_frame():
    a = OpenNIAssembler()
    f = _skeleton(user=3, stamp=10.0)
    out = [a.add(*m) for m in _joint_messages(f)]
    assert all(o is None for o in out[:-1])
    frame = out[-1]
    assert frame.user_id == 3 and frame.stamp == pytest.approx(10.0 + 14e-6)
    np.testing.assert_array_equal(frame.positions, f.positions)  # the user's own sides
    assert a.dropped == 0


def test_two_users_interleaved_are_kept_apart():
    a = OpenNIAssembler()
    f1, f2 = _skeleton(1, 5.0, seed=1), _skeleton(2, 5.0, seed=2)
    got = []
    for m1, m2 in zip(_joint_messages(f1), _joint_messages(f2), strict=True):
        got += [x for x in (a.add(*m1), a.add(*m2)) if x is not None]
    assert [g.user_id for g in got] == [1, 2]
    np.testing.assert_array_equal(got[0].positions, f1.positions)
    np.testing.assert_array_equal(got[1].positions, f2.positions)


def test_an_incomplete_skeleton_is_dropped_and_counted_never_mixed_with_the_next():
    a = OpenNIAssembler()
    first, second = _skeleton(1, 1.0, seed=1), _skeleton(1, 1.033, seed=2)
    for m in _joint_messages(first)[:10]:  # five joints never come
        assert a.add(*m) is None
    out = [a.add(*m) for m in _joint_messages(second)]
    assert a.dropped == 1
    np.testing.assert_array_equal(out[-1].positions, second.positions)


def test_a_set_spanning_too_long_is_dropped():
    a = OpenNIAssembler(max_spread=0.02)
    f = _skeleton()
    msgs = _joint_messages(f, step=0.01)  # 0.14 s from the first joint to the last
    assert all(a.add(*m) is None for m in msgs)
    assert a.dropped >= 1


def test_non_finite_translations_and_foreign_frames_are_refused_safely():
    a = OpenNIAssembler()
    f = _skeleton()
    msgs = _joint_messages(f)
    bad = (msgs[3][0], msgs[3][1], msgs[3][2], (math.nan, 0.0, 0.0))
    spoiled = [a.add(*m) for m in [*msgs[:3], bad, *msgs[4:]]]
    assert all(x is None for x in spoiled) and a.dropped == 1  # the moment is lost, once
    assert a.add(0.0, "map", "torso_1", (0, 0, 0)) is None  # another parent
    assert a.add(0.0, "openni_depth_frame", "camera_link", (0, 0, 0)) is None  # not a joint
    assert a.ignored == 2
    later = _skeleton(stamp=1.0)
    assert [a.add(*m) for m in _joint_messages(later)][-1] is not None  # the next comes through
    assert a.dropped == 1


def test_joint_names_parse_and_unmirror():
    assert parse_child("left_hand_1") == ("right_hand", 1)
    assert parse_child("/torso_12") == ("torso", 12)
    assert parse_child("left_hand_1", mirrored=False) == ("left_hand", 1)
    assert parse_child("openni_depth_frame") is None
    assert parse_child("tail_1") is None


@pytest.mark.parametrize("per_joint", [False, True])
def test_bags_in_either_layout_read_back_to_the_same_frames(tmp_path, per_joint):
    frames = [_skeleton(2, 0.5 + k / 30, seed=k) for k in range(5)]
    path = write_tf_bag(tmp_path / "t.bag", frames, per_joint=per_joint)
    back = read_tf_bag(path)
    assert len(back) == 5
    for a, b in zip(back, frames, strict=True):
        np.testing.assert_array_equal(a.positions, b.positions)
        assert a.stamp == pytest.approx(b.stamp, abs=2e-5)


# -- the commanded base ------------------------------------------------------------------


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _base(**kw):
    clock, sent = Clock(), []
    base = CommandedBase(lambda v, w: sent.append((clock.t, v, w)), clock, **kw)
    return base, clock, sent


def _run(base, clock, seconds, rate=30.0, renew=None):
    for _ in range(round(seconds * rate)):
        clock.t += 1.0 / rate
        if renew is not None:
            base.command(*renew)
        base.update(clock.t)


def test_commands_ramp_at_the_acceleration_limits_and_respect_the_speed_limits():
    limits = DriveLimits(max_speed=0.5, max_turn_rate=1.0, max_accel=1.0, max_turn_accel=2.0)
    base, clock, sent = _base(limits=limits)
    _run(base, clock, 2.0, renew=(3.0, -5.0))
    v = np.array([s[1] for s in sent])
    w = np.array([s[2] for s in sent])
    assert v.max() == pytest.approx(0.5) and w.min() == pytest.approx(-1.0)
    assert np.abs(np.diff(v)).max() <= 1.0 / 30 + 1e-12
    assert np.abs(np.diff(w)).max() <= 2.0 / 30 + 1e-12
    with pytest.raises(ValueError, match="finite"):
        base.command(math.nan, 0.0)


def test_a_command_not_renewed_decays_to_a_stop_then_the_base_goes_quiet():
    base, clock, sent = _base(command_timeout=0.5, linger=0.3)
    base.command(0.3, 0.0)
    _run(base, clock, 3.0)  # nobody renews it
    assert base.timeouts == 1 and not base.moving
    assert sent[-1][1:] == (0.0, 0.0)
    stopped = next(t for t, v, w in sent if t > 0.5 and v == 0.0)
    assert stopped <= 0.5 + 0.3 / 1.0 + 0.1  # timeout, then the ramp down at 1 m/s²
    assert sent[-1][0] <= stopped + 0.3 + 1e-9  # then a few zeros, then silence


def test_halt_sends_zero_at_once_and_a_late_update_never_jumps():
    base, clock, sent = _base()
    _run(base, clock, 1.0, renew=(0.0, 1.5))
    n = len(sent)
    base.halt()
    assert sent[n][1:] == (0.0, 0.0) and not base.moving
    base.command(0.0, 1.5)
    clock.t += 2.0  # a stalled caller: 2 s without an update
    base.update(clock.t)
    assert abs(sent[-1][2]) <= 2.0 * base.max_step + 1e-12


def test_dead_reckoned_odometry_follows_the_velocities_sent():
    base, clock, _ = _base()
    _run(base, clock, 4.0, renew=(0.2, 0.5))
    odom = base.odometry()
    assert odom.v == pytest.approx(0.2) and odom.omega == pytest.approx(0.5)
    # an arc of radius 0.4 m: the pose stays on its circle
    assert math.hypot(odom.x, odom.y - 0.4) == pytest.approx(0.4, abs=0.01)


# -- the loop ------------------------------------------------------------------------------


def _play(loop, clock, frames, until=None, rate=30.0, stop_frames_at=None):
    """Hand the frames to the loop at ``rate`` ticks per second, on their clock."""
    events, i = [], 0
    t = frames[0].stamp
    end = frames[-1].stamp if until is None else until
    while t <= end + 1e-9:
        clock.t = t
        batch = []
        while i < len(frames) and frames[i].stamp <= t + 1e-9:
            if stop_frames_at is None or frames[i].stamp < stop_frames_at:
                batch.append(frames[i])
            i += 1
        events += [(t, e) for e in loop.step(t, batch)]
        t += 1.0 / rate
    return events


def test_the_loop_is_taught_then_recognises_and_runs_the_behaviour(take, tmp_path):
    clock, sent = Clock(), []
    base = CommandedBase(lambda v, w: sent.append((clock.t, v, w)), clock)
    with Recognizer.open(tmp_path / "lib.gbl") as rec:
        asked = []
        loop = InteractionLoop(rec, base, ask=lambda options: asked.append(options) or GESTURE)
        events = _play(loop, clock, take)
        kinds = [e.kind for _, e in events]
        assert asked and GESTURE in asked[0]
        assert (
            kinds.index("labelled") < kinds.index("recognised") < kinds.index("behaviour_finished")
        )
        assert len(rec.examples(GESTURE)) == 2  # the demonstration and the command
    w = np.array([s[2] for s in sent])
    assert w.max() > 1.0 and w.min() < -1.0 and sent[-1][1:] == (0.0, 0.0)
    assert math.degrees(base.odometry().theta) == pytest.approx(0.0, abs=3.0)


def test_the_watchdog_cancels_a_behaviour_whose_user_is_lost(take):
    """With ``watch_turning`` (the paper's behaviours turn away from the user, so they are
    watched only when asked), a lost user stops the behaviour within the watchdog time."""
    clock = Clock()
    base = CommandedBase(lambda v, w: None, clock)
    loop = InteractionLoop(Recognizer(), base, ask=lambda options: GESTURE,
                    config=LoopConfig(watchdog=0.5, watch_turning=True))  # fmt: skip
    events = _play(loop, clock, take)  # find when the behaviour starts
    started = next(t for t, e in events if e.kind == "behaviour_started")
    clock2 = Clock()
    base2 = CommandedBase(lambda v, w: None, clock2)
    loop2 = InteractionLoop(Recognizer(), base2, ask=lambda options: GESTURE,
                     config=LoopConfig(watchdog=0.5, watch_turning=True))  # fmt: skip
    lost_at = started + 1.0
    events = _play(loop2, clock2, take, stop_frames_at=lost_at)
    cancelled = [(t, e) for t, e in events if e.kind == "behaviour_cancelled"]
    assert len(cancelled) == 1
    t, e = cancelled[0]
    assert lost_at + 0.5 - 1e-6 <= t <= lost_at + 0.5 + 2 / 30
    assert "no skeleton" in e.reason
    assert not base2.moving
    assert "behaviour_finished" not in [e.kind for _, e in events]


def test_the_watchdog_can_be_told_to_let_behaviours_finish_unseen(take):
    clock = Clock()
    base = CommandedBase(lambda v, w: None, clock)
    loop = InteractionLoop(Recognizer(), base, ask=lambda options: GESTURE,
                    config=LoopConfig(watch_user=False))  # fmt: skip
    first = _play(loop, clock, take)
    started = next(t for t, e in first if e.kind == "behaviour_started")
    clock2 = Clock()
    loop2 = InteractionLoop(Recognizer(), CommandedBase(lambda v, w: None, clock2),
                     ask=lambda options: GESTURE, config=LoopConfig(watch_user=False))  # fmt: skip
    # the re-centring after the behaviour waits for the user, sees nobody, and gives up
    wait = LoopConfig().recentre_wait
    events = _play(loop2, clock2, take, until=take[-1].stamp + wait + 2.0,
                   stop_frames_at=started + 0.5)  # fmt: skip
    kinds = [e.kind for _, e in events]
    assert kinds[-2:] == ["recentred", "behaviour_finished"]
    assert "nobody seen" in events[-2][1].reason
    assert not loop2.busy and loop2.recentred == 0


def _beside(frames, since, dy):
    """The frames with everyone moved ``dy`` m to the robot's left from time ``since``."""
    out = []
    for f in frames:
        if f.stamp >= since:
            f = SkeletonFrame(f.stamp, f.user_id, f.positions + np.array([0.0, dy, 0.0]),
                              f.confidence)  # fmt: skip
        out.append(f)
    return out


def _run_to_rest(take, config):
    clock = Clock()
    base = CommandedBase(lambda v, w: None, clock)
    loop = InteractionLoop(Recognizer(), base, ask=lambda options: GESTURE, config=config)
    events = _play(loop, clock, take)
    return loop, base, events


def test_after_a_behaviour_the_loop_turns_to_face_its_user_then_reports_it_done(take):
    """Re-centring: the user stepped 0.8 m aside while the robot behaved; once the
    behaviour is over the loop turns toward them (only then is the behaviour reported
    finished); without re-centring the robot stays as the behaviour left it."""
    first = _play(InteractionLoop(Recognizer(), CommandedBase(lambda v, w: None, Clock()),
                                  ask=lambda options: GESTURE), Clock(), take)  # fmt: skip
    started = next(t for t, e in first if e.kind == "behaviour_started")
    moved = _beside(take, started + 1.0, 0.8)
    on, base_on, events = _run_to_rest(moved, LoopConfig())
    off, base_off, events_off = _run_to_rest(moved, LoopConfig(recentre=False))
    kinds = [e.kind for _, e in events]
    assert kinds.count("recentred") == 1 and "recentred" not in [e.kind for _, e in events_off]
    k = kinds.index("recentred")
    assert kinds[k + 1] == "behaviour_finished"
    recentred = events[k][1]
    torso = moved[-1].positions[JOINT_INDEX["torso"]]
    assert recentred.angle == pytest.approx(math.atan2(torso[1], torso[0]), abs=0.02)
    assert on.recentred == 1 and off.recentred == 0
    turned = base_on.odometry().theta - base_off.odometry().theta
    assert turned == pytest.approx(recentred.angle, abs=0.03)  # the turn is the difference
    # nothing was recorded while the robot turned: the controller was still behaving
    t_done = events[k + 1][0]
    assert not [e for t, e in events if started < t < t_done and e.kind == "command_started"]


def test_a_dry_run_reports_recognised_commands_done_and_never_moves_the_base(take):
    clock, sent = Clock(), []
    base = CommandedBase(lambda v, w: sent.append((v, w)), clock)
    loop = InteractionLoop(Recognizer(), base, ask=lambda options: GESTURE,
                           config=LoopConfig(behaviours=False))  # fmt: skip
    kinds = [e.kind for _, e in _play(loop, clock, take)]
    k = kinds.index("behaviour_started")
    assert kinds[k + 1] == "behaviour_finished" and "recentred" not in kinds
    assert not any(v or w for v, w in sent) and not base.moving


def test_a_behaviour_without_odometry_is_cancelled_not_run(take):
    clock = Clock()
    fresh = {"ok": True}
    base = CommandedBase(lambda v, w: None, clock,
                         odometry_source=lambda: None if not fresh["ok"] else
                         CommandedBase(lambda v, w: None, clock).odometry())  # fmt: skip
    fresh["ok"] = False
    loop = InteractionLoop(Recognizer(), base, ask=lambda options: GESTURE)
    events = _play(loop, clock, take)
    cancelled = [e for _, e in events if e.kind == "behaviour_cancelled"]
    assert cancelled and cancelled[0].reason == "no odometry from the base"
    assert not base.moving


def test_faults_become_events_and_the_loop_goes_on(take):
    class Broken(Recognizer):
        def recognize(self, sequence, learn=True):
            raise OSError("disk full")

    clock = Clock()
    base = CommandedBase(lambda v, w: None, clock)
    loop = InteractionLoop(Broken(), base, ask=lambda options: GESTURE)
    events = _play(loop, clock, take)
    errors = [e for _, e in events if e.kind == "error"]
    assert len(errors) == 1 and "OSError: disk full" in errors[0].reason
    assert loop.controller.state == "waiting" and not base.moving
    # a behaviour that raises is cancelled, the base halted
    from gesturebot.interaction import behaviours

    class Bad:
        def step(self, odom):
            raise RuntimeError("boom")

    behaviours.register("bad_behaviour",
                        lambda: behaviours.Behaviour("bad_behaviour", [Bad()]))  # fmt: skip
    try:
        clock2 = Clock()
        loop2 = InteractionLoop(Recognizer(), CommandedBase(lambda v, w: None, clock2),
                         ask=lambda options: "bad_behaviour")  # fmt: skip
        events = _play(loop2, clock2, take)
        cancelled = [e for _, e in events if e.kind == "behaviour_cancelled"]
        assert cancelled and "RuntimeError: boom" in cancelled[0].reason
    finally:
        del behaviours.BEHAVIOURS["bad_behaviour"]


def test_shutdown_during_a_behaviour_halts_the_base(take):
    clock, sent = Clock(), []
    base = CommandedBase(lambda v, w: sent.append((v, w)), clock)
    loop = InteractionLoop(Recognizer(), base, ask=lambda options: GESTURE)
    events = []
    for f in take:
        clock.t = f.stamp
        events += loop.step(f.stamp, [f])
        if loop.behaviour is not None and base.moving:
            break
    out = loop.shutdown(clock.t)
    assert [e.kind for e in out] == ["behaviour_cancelled"] and out[0].reason == "shutdown"
    assert sent[-1] == (0.0, 0.0) and not base.moving


def test_loop_config_is_validated():
    with pytest.raises(ValueError, match="watchdog"):
        LoopConfig(watchdog=0)
    with pytest.raises(ValueError, match="lose_after"):
        LoopConfig(lose_after=math.inf)


# -- replaying a bag -----------------------------------------------------------------------


def test_a_bag_replays_through_the_full_loop_without_ros(take, tmp_path, capsys):
    from gesturebot.cli import main

    bag = write_tf_bag(tmp_path / "take.bag", take, per_joint=True)
    events = tmp_path / "events.jsonl"
    twists = tmp_path / "twists.csv"
    assert main(["replay", str(bag), "--answer", GESTURE, "--events", str(events),
                 "--twists", str(twists)]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "labelled" in out and "recognised" in out and "behaviour_finished" in out
    lines = events.read_text().splitlines()
    assert any('"kind": "recognised"' in line for line in lines)
    rows = twists.read_text().splitlines()
    assert rows[0] == "time_s,v_m_s,omega_rad_s" and len(rows) > 60


def test_a_replayed_bag_is_logged_for_rerun(take, tmp_path):
    """`gesturebot replay BAG --rerun FILE`: rerun's own reader finds the skeletons, the
    recognitions (J per gesture) and the events; the replay's events are unchanged."""
    pytest.importorskip("rerun")
    from rerun.chunk import RrdReader

    from gesturebot.hardware.replay import replay_bag

    bag = write_tf_bag(tmp_path / "take.bag", take, per_joint=True)
    rrd = tmp_path / "take.rrd"
    logged = replay_bag(bag, answers=[GESTURE], rerun=rrd)
    plain = replay_bag(bag, answers=[GESTURE])
    assert [e.to_json() for e in logged["events"]] == [e.to_json() for e in plain["events"]]
    entities = {c.entity_path for c in RrdReader(rrd).stream().to_chunks()}
    assert any(e.startswith("/world/skeletons/") and e.endswith("/joints") for e in entities)
    assert {"/events", "/recognition/answer", f"/recognition/J/{GESTURE}"} <= entities
    assert any(e.startswith("/world/gesture_window/") for e in entities)


def test_replay_without_answers_discards_the_taught_gesture(take, tmp_path):
    from gesturebot.hardware.replay import replay_bag

    bag = write_tf_bag(tmp_path / "take.bag", take)
    result = replay_bag(bag, ask=lambda options: None)
    kinds = [e.kind for e in result["events"]]
    assert "labelled" not in kinds
    refused = [e for e in result["events"] if e.kind == "refused"]
    assert refused and refused[0].reason == "no behaviour chosen"


def test_replay_from_a_library_reads_it_and_never_writes_it(take, tmp_path):
    from gesturebot.hardware.replay import replay_bag
    from gesturebot.sim.takes import COMMAND, protocol_take

    lib = tmp_path / "lib.gbl"
    with Recognizer.open(lib) as rec:
        clock = Clock()
        loop = InteractionLoop(rec, CommandedBase(lambda v, w: None, clock),
                        ask=lambda options: GESTURE)  # fmt: skip
        _play(loop, clock, take)
    before = lib.read_bytes()
    command = protocol_take(COMMAND(GESTURE, tail=8.0), seed=3)
    bag = write_tf_bag(tmp_path / "cmd.bag", command.frames)
    result = replay_bag(bag, library=lib)
    assert [e.label for e in result["events"] if e.kind == "recognised"] == [GESTURE]
    assert lib.read_bytes() == before


def test_replay_reports_bad_input_clearly(tmp_path):
    from gesturebot.cli import main

    with pytest.raises(SystemExit, match="no bag at"):
        main(["replay", str(tmp_path / "missing.bag")])
    empty = write_tf_bag(tmp_path / "empty.bag", [])
    with pytest.raises(SystemExit, match="no openni_tracker skeletons"):
        main(["replay", str(empty)])


# -- without ROS ---------------------------------------------------------------------------


def test_without_ros_the_node_explains_what_to_install(monkeypatch, capsys):
    import importlib

    from gesturebot.cli import main
    from gesturebot.hardware import ros1

    real = importlib.import_module

    def fake(name, *a, **kw):
        if name == "rospy":
            raise ImportError("No module named 'rospy'")
        return real(name, *a, **kw)

    monkeypatch.setattr(importlib, "import_module", fake)
    why = ros1.missing_ros()
    assert "rospy" in why and "./run ros-setup" in why
    assert main(["live", "--ros"]) == 2
    assert "./run ros-setup" in capsys.readouterr().err


def test_the_robots_loop_needs_numpy_only():
    import subprocess
    import sys

    code = ("import sys, gesturebot.interaction.loop, gesturebot.sensing.openni; "
            "bad = [m for m in ('rospy', 'pybullet', 'numba', 'rosbags') "
            "if m in sys.modules]; print(bad); sys.exit(bool(bad))")  # fmt: skip
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


# -- the /tf wire format ---------------------------------------------------------------------


def _tf_bytes(transforms):
    from gesturebot.sensing.rosbag import typestore

    store = typestore("ros1")
    T = store.types
    msg = T["tf2_msgs/msg/TFMessage"](transforms=[
        T["geometry_msgs/msg/TransformStamped"](
            header=T["std_msgs/msg/Header"](
                seq=7, stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                frame_id=parent),
            child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2]),
                rotation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])))
        for sec, nsec, parent, child, xyz, q in transforms
    ])  # fmt: skip
    return bytes(store.serialize_ros1(msg, "tf2_msgs/msg/TFMessage"))


def test_tf_messages_are_read_straight_from_the_ros1_wire_format():
    from gesturebot.sensing.openni import parse_tf_message

    hand = (12, 500_000_000, "openni_depth_frame", "left_hand_1", (1.5, -0.25, 0.75),
            (0.0, 0.0, 0.0, 1.0))  # fmt: skip
    base = (13, 1, "odom", "base_footprint", (0.1, 0.2, 0.0), (0.0, 0.0, 0.6, 0.8))
    raw = _tf_bytes([hand, base])
    (a, b) = parse_tf_message(raw)
    assert a == (12.5, "openni_depth_frame", "left_hand_1", (1.5, -0.25, 0.75), (0, 0, 0, 1.0))
    assert b[0] == pytest.approx(13.000000001) and b[1:3] == ("odom", "base_footprint")
    assert b[4] == (0.0, 0.0, 0.6, 0.8)
    assert parse_tf_message(_tf_bytes([])) == []


def test_malformed_tf_messages_raise_tf_error_only():
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from gesturebot.sensing.openni import TfError, parse_tf_message

    raw = _tf_bytes([(1, 0, "openni_depth_frame", "torso_1", (1.0, 2.0, 3.0), (0, 0, 0, 1.0))])
    for bad in (b"", raw[:-3], b"\xff\xff\xff\xff" + raw[4:], raw[:20]):
        with pytest.raises(TfError):
            parse_tf_message(bad)

    @settings(max_examples=300, deadline=None)
    @given(st.binary(max_size=200), st.integers(0, len(raw)))
    def fuzz(noise, cut):
        for buf in (noise, raw[:cut] + noise):
            with contextlib.suppress(TfError):  # anything else fails the test
                parse_tf_message(buf)

    fuzz()


def test_record_take_writes_a_recording_and_a_bag_that_replay(tmp_path, capsys):
    from gesturebot.cli import main
    from gesturebot.sensing.recording import read_recording

    assert main(["record-take", str(tmp_path / "t.jsonl"), "--command-only", "--tail", "1"]) == 0
    frames = read_recording(tmp_path / "t.jsonl").frames
    assert len(frames) > 90 and frames[0].stamp == 0.0
    assert main(["record-take", str(tmp_path / "t.bag"), "--tail", "8"]) == 0
    assert "wrote" in capsys.readouterr().out
    assert main(["replay", str(tmp_path / "t.bag"), "--answer", GESTURE, "--json", "--quiet"]) == 0
    summary = capsys.readouterr().out
    assert '"behaviour_finished": 1' in summary and '"recognised": 1' in summary
    with pytest.raises(SystemExit, match="unknown gesture"):
        main(["record-take", str(tmp_path / "x.bag"), "--gesture", "nope"])


@pytest.mark.parametrize("skew", [-5.0, 0.0, 7.5])
def test_a_tracker_whose_clock_is_skewed_against_the_robots_works_the_same(take, skew):
    """The frames carry the tracker's stamps; the loop runs on the robot's clock."""
    clock = Clock()
    loop = InteractionLoop(Recognizer(), CommandedBase(lambda v, w: None, clock),
                    ask=lambda options: GESTURE)  # fmt: skip
    shifted = [SkeletonFrame(f.stamp + skew, f.user_id, f.positions, f.confidence) for f in take]
    events, i, t = [], 0, take[0].stamp
    while t <= take[-1].stamp:
        clock.t = t
        batch = []
        while i < len(take) and take[i].stamp <= t + 1e-9:  # arrives on the robot's clock
            batch.append(shifted[i])
            i += 1
        events += loop.step(t, batch)
        t += 1 / 30
    kinds = [e.kind for e in events]
    assert "user_lost" not in kinds, kinds
    assert kinds.count("labelled") == 1 and "behaviour_finished" in kinds
    assert loop.tracker_time(t) == pytest.approx(t + skew, abs=1e-6)


def test_a_longer_watchdog_is_honoured(take):
    clock = Clock()
    config = LoopConfig(watchdog=2.0, watch_turning=True)
    loop = InteractionLoop(Recognizer(), CommandedBase(lambda v, w: None, clock),
                    ask=lambda options: GESTURE, config=config)  # fmt: skip
    started = next(t for t, e in _play(loop, clock, take) if e.kind == "behaviour_started")
    clock2 = Clock()
    loop2 = InteractionLoop(Recognizer(), CommandedBase(lambda v, w: None, clock2),
                     ask=lambda options: GESTURE, config=config)  # fmt: skip
    events = _play(loop2, clock2, take, stop_frames_at=started + 1.0)
    ((t, e),) = [(t, e) for t, e in events if e.kind == "behaviour_cancelled"]
    assert started + 1.0 + 2.0 - 1e-6 <= t <= started + 1.0 + 2.0 + 2 / 30, e.reason


def test_a_failing_event_listener_does_not_stop_the_loop(take):
    clock = Clock()

    def listener(e):
        raise OSError("disk full")

    loop = InteractionLoop(Recognizer(), CommandedBase(lambda v, w: None, clock),
                    ask=lambda options: GESTURE, on_event=listener)  # fmt: skip
    kinds = [e.kind for _, e in _play(loop, clock, take)]
    assert "behaviour_finished" in kinds


def test_recorded_answers_keep_their_order_when_a_question_was_declined(tmp_path):
    import json

    from rosbags.rosbag1 import Writer

    from gesturebot.hardware.replay import recorded_answers
    from gesturebot.sensing.rosbag import typestore

    store = typestore("ros1")
    String = store.types["std_msgs/msg/String"]
    events = [{"kind": "labelled", "label": "wave"},
              {"kind": "refused", "reason": "no behaviour chosen"},
              {"kind": "recognised", "label": "wave"},
              {"kind": "refused", "reason": "already taught", "label": "wave"},
              {"kind": "refused", "reason": "too short"},
              {"kind": "labelled", "label": "circle"}]  # fmt: skip
    path = tmp_path / "events.bag"
    with Writer(path) as w:
        conn = w.add_connection("/robot/gesturebot/events", "std_msgs/msg/String",
                                typestore=store)  # fmt: skip
        for k, e in enumerate(events):
            w.write(conn, k, store.serialize_ros1(String(data=json.dumps(e)),
                                                  "std_msgs/msg/String"))  # fmt: skip
    assert recorded_answers(path) == ["wave", None, "wave", "circle"]


# -- the path guard --------------------------------------------------------------------------


def _bystander(frame: SkeletonFrame, uid: int, x: float, y: float) -> SkeletonFrame:
    """``frame``'s skeleton moved so that its torso stands at (x, y) in the sensor frame."""
    torso = frame.positions[JOINT_INDEX["torso"]]
    return SkeletonFrame(frame.stamp, uid, frame.positions + np.array([x - torso[0],
                                                                       y - torso[1], 0.0]),
                         frame.confidence)  # fmt: skip


def _behave_with(take, behaviour, place):
    """Teach the take's gesture as ``behaviour``, command it, and while the behaviour runs
    add a second person wherever ``place(odometry)`` says (None: nobody)."""
    clock = Clock()
    base = CommandedBase(lambda v, w: None, clock)
    loop = InteractionLoop(Recognizer(), base, ask=lambda options: behaviour)
    events, i, t = [], 0, take[0].stamp
    while t <= take[-1].stamp:
        clock.t = t
        batch = []
        while i < len(take) and take[i].stamp <= t + 1e-9:
            batch.append(take[i])
            i += 1
        if loop.behaviour is not None and batch:
            spot = place(base.odometry())
            if spot is not None:
                batch.append(_bystander(batch[-1], 7, *spot))
        events += loop.step(t, batch)
        t += 1 / 30
    return events, base


def test_someone_stepping_into_the_path_of_a_forward_drive_stops_it(take):
    events, base = _behave_with(take, "move_right",
                                lambda odom: (0.7, 0.05) if odom.v > 0.1 else None)  # fmt: skip
    cancelled = [e for e in events if e.kind == "behaviour_cancelled"]
    assert cancelled and "user 7" in cancelled[0].reason and "in the path" in cancelled[0].reason
    assert "behaviour_finished" not in [e.kind for e in events]
    assert not base.moving


def test_someone_too_close_stops_even_a_turn_in_place(take):
    events, base = _behave_with(take, "turn_back_and_forth", lambda odom: (0.35, 0.1))
    cancelled = [e for e in events if e.kind == "behaviour_cancelled"]
    assert cancelled and "from the robot" in cancelled[0].reason and not base.moving


def test_people_out_of_the_way_do_not_stop_a_behaviour(take):
    # beside the corridor while driving, and far ahead: the behaviour runs to its end
    events, _ = _behave_with(take, "move_right", lambda odom: (1.5, 1.2))
    kinds = [e.kind for e in events]
    assert "behaviour_finished" in kinds and "behaviour_cancelled" not in kinds


def test_by_default_only_behaviours_that_keep_their_user_in_view_are_watched(take):
    """The paper's behaviours turn the camera away from the user, so the default watchdog
    lets them run unseen; a behaviour that keeps its user in view (``turns_away`` False,
    the default for registered ones) is stopped when they are lost."""
    from gesturebot.interaction import behaviours

    started = next(t for t, e in _play(
        InteractionLoop(Recognizer(), CommandedBase(lambda v, w: None, Clock()),
                        ask=lambda options: GESTURE), Clock(), take)
        if e.kind == "behaviour_started")  # fmt: skip
    behaviours.register("back_off", lambda: behaviours.Behaviour(
        "back_off", [behaviours.Drive(-1.0, max_speed=0.2)]))  # fmt: skip
    try:
        outcome = {}
        for answer in (GESTURE, "back_off"):
            clock = Clock()
            base = CommandedBase(lambda v, w: None, clock)
            loop = InteractionLoop(Recognizer(), base, ask=lambda options, a=answer: a,
                                   behaviours=[GESTURE, "back_off"])  # fmt: skip
            events = _play(loop, clock, take, until=take[-1].stamp + 10.0,
                           stop_frames_at=started + 0.3)  # fmt: skip
            ends = [e for _, e in events if e.kind.startswith("behaviour_") and e.label == answer]
            outcome[answer] = [(e.kind, e.reason) for e in ends]
            assert not base.moving
    finally:
        del behaviours.BEHAVIOURS["back_off"]
    assert [k for k, _ in outcome[GESTURE]] == ["behaviour_started", "behaviour_finished"]
    assert [k for k, _ in outcome["back_off"]] == ["behaviour_started", "behaviour_cancelled"]
    assert "no skeleton" in outcome["back_off"][1][1]


def test_an_operator_can_start_a_behaviour_and_it_runs_under_the_same_guards():
    clock = Clock()
    base = CommandedBase(lambda v, w: None, clock)
    loop = InteractionLoop(Recognizer(), base, ask=lambda options: None,
                           config=LoopConfig(recentre=False))  # fmt: skip
    loop.begin(0.0, "turn_back_and_forth")
    with pytest.raises(RuntimeError, match="running"):
        loop.begin(0.0, "move_left")
    with pytest.raises(KeyError, match="unknown behaviour"):
        InteractionLoop(Recognizer(), base, ask=lambda options: None).begin(0.0, "fly")
    t = 0.0
    while loop.busy and t < 30.0:
        t += 1 / 30
        clock.t = t
        loop.step(t, [_skeleton(stamp=t)])  # someone in view, far off the path
    assert not loop.busy and not base.moving
    assert abs(base.odometry().theta) < math.radians(3)  # +45°, −90°, +45°: back where it was


def test_after_a_behaviour_a_user_beyond_the_sensors_range_is_driven_back_into_it(take):
    """The user stepped back to about 4.5 m while the robot behaved (beyond the 4 m where a
    Kinect tracks skeletons): facing them again, the loop drives straight toward them to
    0.1 m inside the range; a user within the range is not driven to."""
    first = _play(InteractionLoop(Recognizer(), CommandedBase(lambda v, w: None, Clock()),
                                  ask=lambda options: GESTURE), Clock(), take)  # fmt: skip
    started = next(t for t, e in first if e.kind == "behaviour_started")
    back = []
    for f in take:
        if f.stamp >= started + 1.0:
            f = SkeletonFrame(f.stamp, f.user_id, f.positions + np.array([0.6, 0.0, 0.0]),
                              f.confidence)  # fmt: skip
        back.append(f)
    _, base, events = _run_to_rest(back, LoopConfig())
    recentred = next(e for _, e in events if e.kind == "recentred")
    torso = back[-1].positions[JOINT_INDEX["torso"]]
    far = LoopConfig().recentre_range[1]
    assert math.hypot(torso[0], torso[1]) > far  # the premise: they stand out of range
    assert recentred.distance == pytest.approx(math.hypot(torso[0], torso[1]) - (far - 0.1),
                                               abs=0.05)  # fmt: skip
    _, base_in, events_in = _run_to_rest(take, LoopConfig())
    assert next(e for _, e in events_in if e.kind == "recentred").distance is None
    moved = math.hypot(base.odometry().x - base_in.odometry().x,
                       base.odometry().y - base_in.odometry().y)  # fmt: skip
    assert moved == pytest.approx(recentred.distance, abs=0.03)
    with pytest.raises(ValueError, match="recentre_range"):
        LoopConfig(recentre_range=(3.0, 2.0))


def _node_classes() -> list[type]:
    """Every class of the package that ticks the loop as a node (LoopTicker's subclasses),
    the hardware modules imported first (ROS itself is imported only when a node starts)."""
    import importlib
    import pkgutil

    import gesturebot.hardware as hw
    from gesturebot.hardware.nodecore import LoopTicker

    for info in pkgutil.iter_modules(hw.__path__):
        try:
            importlib.import_module(f"gesturebot.hardware.{info.name}")
        except ImportError:  # the ROS 2 modules without cyclonedds: no node there to check
            continue
    found, todo = [], [LoopTicker]
    while todo:
        for sub in todo.pop().__subclasses__():
            found.append(sub)
            todo.append(sub)
    return found


def _self_attributes(cls: type) -> set[str]:
    """The names ``cls``'s own methods assign as ``self.NAME`` (plain, annotated,
    augmented and unpacking assignments)."""
    import ast
    import inspect
    import textwrap

    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    names: set[str] = set()

    def collect(target: ast.expr) -> None:
        if isinstance(target, (ast.Tuple, ast.List)):
            for t in target.elts:
                collect(t)
        elif isinstance(target, ast.Starred):
            collect(target.value)
        elif (
            isinstance(target, ast.Attribute)
            and isinstance(target.value, ast.Name)
            and target.value.id == "self"
        ):
            names.add(target.attr)

    for node in ast.walk(tree):
        if isinstance(node, ast.Assign):
            for t in node.targets:
                collect(t)
        elif isinstance(node, (ast.AnnAssign, ast.AugAssign)):
            collect(node.target)
    return names


def test_no_attribute_of_a_node_hides_a_method_of_the_node_or_its_bases():
    """``self._watch = Thread(...)`` once hid ``LoopTicker._watch``, the method that thread
    runs, and the ROS 2 node's stall watch died at start: no node may assign an attribute
    named as a method (or property) of its class or of a base."""
    nodes = _node_classes()
    try:
        import cyclonedds  # noqa: F401

        expected = {"RosNode", "Ros2Node"}
    except ImportError:
        expected = {"RosNode"}
    assert {c.__name__ for c in nodes} >= expected
    for cls in nodes:
        classes = [c for c in cls.__mro__ if c is not object]
        methods = {
            name
            for c in classes
            for name, v in vars(c).items()
            if callable(v) or isinstance(v, (property, staticmethod, classmethod))
        }
        clashes = sorted(n for c in classes for n in _self_attributes(c) if n in methods)
        assert not clashes, f"{cls.__name__} assigns over its methods: {clashes}"
