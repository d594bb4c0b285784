"""Bad input never stops the robot's loop: random frame streams through InteractionLoop.

Hypothesis builds streams from a recorded take and damages them — frozen frames,
teleporting joints, missing users, out-of-order and repeated stamps, huge and tiny values,
several users — and drives them through the controller, the pose detectors, the features
and the recogniser (all inside :class:`~gesturebot.interaction.loop.InteractionLoop`). Properties:

* ``InteractionLoop.step`` never raises, and no damage reaches its last-resort guard (no
  ``error`` event: the parts that read frames refuse bad ones themselves);
* every event is of a known kind, and every refusal (``refused``, ``timeout``,
  ``user_lost``, ``error``, ``behaviour_cancelled``) carries a reason;
* the recogniser's memory grows only through a ``labelled`` event (teaching) or a
  ``recognised`` event that says ``learned`` — never from a refused or rejected input;
* the base is never left moving without a running behaviour.

Non-finite values cannot reach the loop: ``SkeletonFrame`` refuses them, and the ROS side
drops them in the assembler (``tests/test_hardware.py`` fuzzes the /tf parser too).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gesturebot.interaction import CommandedBase, InteractionLoop
from gesturebot.interaction.controller import EVENT_KINDS
from gesturebot.recognition import Recognizer
from gesturebot.sensing.openni import OpenNIAssembler
from gesturebot.sensing.skeleton import JOINTS, SkeletonFrame

GESTURE = "turn_back_and_forth"
KINDS = set(EVENT_KINDS)
NEEDS_REASON = {"refused", "timeout", "user_lost", "error", "behaviour_cancelled"}


@pytest.fixture(scope="module")
def take():
    from gesturebot.sim.takes import TEACH_AND_COMMAND, protocol_take

    return protocol_take(TEACH_AND_COMMAND(GESTURE, tail=6.0), seed=0).frames


# one damage applied to a window of the stream
damage = st.one_of(
    st.tuples(st.just("freeze"), st.integers(5, 90)),
    st.tuples(st.just("teleport"), st.integers(0, 14), st.floats(-50, 50)),
    st.tuples(st.just("gap"), st.floats(0.05, 3.0)),
    st.tuples(st.just("reorder"), st.integers(2, 20)),
    st.tuples(st.just("repeat"), st.integers(1, 10)),
    st.tuples(st.just("scale"), st.sampled_from([1e-300, 1e-12, 1e6, 1e150])),
    st.tuples(st.just("user"), st.integers(2, 5)),
    st.tuples(st.just("drop"), st.integers(1, 60)),
)


def _damaged(take, plan, start_frac):
    """The take with the plan's damages applied, each to a window starting at its point."""
    frames = list(take)
    n = len(frames)
    for (what, *args), frac in zip(plan, start_frac, strict=True):
        i = int(frac * (n - 1))
        if what == "freeze":
            f = frames[i]
            for k in range(i + 1, min(n, i + args[0])):
                frames[k] = SkeletonFrame(frames[k].stamp, f.user_id, f.positions, f.confidence)
        elif what == "teleport":
            f = frames[i]
            pos = f.positions.copy()
            pos[args[0]] += args[1]
            frames[i] = SkeletonFrame(f.stamp, f.user_id, pos, f.confidence)
        elif what == "gap":
            frames = [f for f in frames if not (frames[i].stamp < f.stamp < frames[i].stamp
                                                 + args[0])]  # fmt: skip
            n = len(frames)
        elif what == "reorder":
            frames[i : i + args[0]] = frames[i : i + args[0]][::-1]
        elif what == "repeat":
            frames[i + 1 : i + 1] = [frames[i]] * args[0]
            n = len(frames)
        elif what == "scale":
            f = frames[i]
            frames[i] = SkeletonFrame(f.stamp, f.user_id, f.positions * args[0], f.confidence)
        elif what == "user":
            for k in range(i, min(n, i + 30)):
                f = frames[k]
                frames[k] = SkeletonFrame(f.stamp, args[0], f.positions, f.confidence)
        elif what == "drop":
            del frames[i : i + args[0]]
            n = len(frames)
        if n < 2:
            break
    return frames


def _examples(rec) -> int:
    return sum(len(rec.examples(g)) for g in rec.gestures)


def _drive(frames, ask=lambda options: GESTURE, rate: float = 30.0):
    rec = Recognizer()
    clock = [0.0]
    base = CommandedBase(lambda v, w: None, lambda: clock[0])
    loop = InteractionLoop(rec, base, ask=ask)
    events = []
    t = min(f.stamp for f in frames) if frames else 0.0
    end = max(f.stamp for f in frames) + 2.0 if frames else 1.0
    last_behaviour = -math.inf
    pending = list(frames)  # arrival order is the list's order (stamps may be out of order)
    while t <= end:
        clock[0] = t
        batch = []
        while pending and pending[0].stamp <= t + 1e-9:
            batch.append(pending.pop(0))
        if pending and pending[0].stamp < t - 1.0:  # out-of-order stamps: deliver anyway
            batch.append(pending.pop(0))
        before = _examples(rec)
        new = loop.step(t, batch)  # must never raise
        grown = _examples(rec) - before
        allowed = sum(1 for e in new if e.kind == "labelled") + sum(
            1 for e in new if e.kind == "recognised" and e.learned
        )
        assert grown <= allowed, f"{grown} examples learned from {[e.kind for e in new]}"
        if loop.busy:  # a behaviour, or the turn back to the user after it
            last_behaviour = t
        # the base stops within a second of its behaviour's end, and never moves without one
        assert not (base.moving and t - last_behaviour > 1.0), "the base was left moving"
        events += new
        t += 1.0 / rate
    return events, rec


@settings(max_examples=40)
@given(plan=st.lists(damage, min_size=1, max_size=6), data=st.data())
def test_damaged_streams_never_stop_the_loop(take, plan, data):
    fracs = data.draw(st.lists(st.floats(0.0, 1.0), min_size=len(plan), max_size=len(plan)))
    frames = _damaged(take, plan, fracs)
    events, _ = _drive(frames)
    for e in events:
        assert e.kind in KINDS, e.kind
        if e.kind in NEEDS_REASON:
            assert e.reason, e
        # damaged input is refused by the parts that read it, not caught as a fault
        assert e.kind != "error", e


def test_the_undamaged_take_teaches_and_recognises(take):
    """The baseline the fuzzing damages: without damage, teaching and a command work."""
    events, rec = _drive(take)
    kinds = [e.kind for e in events]
    assert "labelled" in kinds and "recognised" in kinds and "behaviour_finished" in kinds
    assert _examples(rec) == 2


def test_a_ten_minute_gesture_is_refused_as_too_long_and_never_learned(take):
    """After the T-pose, the user moves for ten minutes without reaching idle."""
    armed = [f for f in take if f.stamp < 6.0]  # through the T-pose and the release
    moving = [f for f in take if 6.0 <= f.stamp < 7.5]  # a stretch of the gesture
    frames, t = list(armed), armed[-1].stamp
    period = moving[-1].stamp - moving[0].stamp + 1.0 / 30
    while t < 600.0:
        for f in moving:
            frames.append(SkeletonFrame(t + f.stamp - moving[0].stamp + 1.0 / 30, f.user_id,
                                        f.positions, f.confidence))  # fmt: skip
        t += period
    asked = []
    events, rec = _drive(frames, ask=lambda options: asked.append(options) or GESTURE)
    refused = [e for e in events if e.kind == "refused"]
    assert any(e.reason == "too long" for e in refused), [e.kind for e in events][:20]
    assert _examples(rec) == 0 and not asked


def test_an_empty_stream_and_a_single_frame_are_harmless(take):
    events, rec = _drive([])
    assert events == [] and _examples(rec) == 0
    events, rec = _drive(take[:1])
    assert all(e.kind in KINDS for e in events) and _examples(rec) == 0


@settings(max_examples=200)
@given(st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True, width=64),
                          st.sampled_from(["openni_depth_frame", "map", "/openni_depth_frame"]),
                          st.sampled_from([f"{j}_{u}" for j in ("left_hand", "torso", "head",
                                                                 "tail") for u in (1, 2)]),
                          st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=3,
                                   max_size=3)),
                max_size=80))  # fmt: skip
def test_the_assembler_never_raises_and_never_lets_a_non_finite_value_through(messages):
    a = OpenNIAssembler()
    for stamp, parent, child, xyz in messages:
        f = a.add(stamp, parent, child, xyz)
        if f is not None:
            assert np.all(np.isfinite(f.positions)) and math.isfinite(f.stamp)
            assert f.positions.shape == (len(JOINTS), 3)
