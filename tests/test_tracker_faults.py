"""Faults real skeleton trackers make, each with its defined outcome (docs/interaction.md).

One recorded take — the T-pose, a gesture taught, the attention pose, the gesture commanded
— through the robot's own loop (:func:`gesturebot.experiments.fuzz.drive`, which also
checks that nothing is learnt outside a ``labelled`` or learned ``recognised`` event and
that the base never moves without a behaviour). The command's recording runs from about
16 s to 19.9 s; each test damages it the way a tracker does:

* two people cross and the tracker swaps their ids mid-gesture: the commanding id now
  follows the other body (its torso jumps, or its bones are of another size): the take is
  cut (``user_lost``), nothing is recognised, started or learnt for either;
* the user's id changes mid-gesture (a swap), or the user is lost at the edge of the view
  and found again under a new id: the cut take is neither recognised nor learnt, the old
  id is reported lost with a reason, and under the new id the person commands again;
* frames arrive late and in bursts (network delay under ``max_gap``): the same outcome as
  without; delayed beyond it: the command is lost, nothing learnt;
* frames arrive out of order: the late ones are ignored, the command still recognised —
  and, as for a recording with frozen frames, a jumping joint or frames missing, acted on
  but not learnt (damaged input never becomes an example);
* the tracker's clock steps back: the take in progress ends (``user_lost``, "the tracker's
  clock stepped back"), nothing is learnt from it, and the person is heard again at once.

The base stopped when the commanding user is gone during a behaviour: the loop's watchdog,
tested in ``tests/test_hardware.py`` (``test_the_watchdog_cancels_a_behaviour_whose_user_is_lost``).
"""

from __future__ import annotations

import numpy as np
import pytest

from gesturebot.experiments.fuzz import campaign_take, drive
from gesturebot.sensing.skeleton import JOINT_INDEX, SkeletonFrame

GESTURE = "turn_back_and_forth"


@pytest.fixture(scope="module")
def take():
    return campaign_take()


@pytest.fixture(scope="module")
def clean(take):
    events, _, problems = drive(take)
    assert problems == []
    return events


def _window(clean):
    """(start, end) of the command's recording, s."""
    start = [e.time for e in clean if e.kind == "recording_started"][-1]
    return start, next(e.time for e in clean if e.kind == "recognised")


def _as(f: SkeletonFrame, stamp: float | None = None, user: int | None = None) -> SkeletonFrame:
    stamp = f.stamp if stamp is None else stamp
    return SkeletonFrame(stamp, f.user_id if user is None else user, f.positions, f.confidence)


def _command_again(take, clean, after: float, user: int) -> list[SkeletonFrame]:
    """The take's command (attention pose to rest after the gesture) once more, as
    ``user``, from ``after`` s on."""
    begin = next(e.time for e in clean if e.kind == "command_started") - 2.0
    end = _window(clean)[1] + 1.0
    part = [f for f in take if begin <= f.stamp <= end]
    return [_as(f, after + 0.5 + f.stamp - begin, user) for f in part]


def _kinds(events, *kinds):
    return [e for e in events if e.kind in kinds]


def _learned(rec) -> int:
    return sum(e.source == "learned" for g in rec.gestures for e in rec.examples(g))


def _body(f: SkeletonFrame, scale: float, shift, user: int, stamp: float) -> SkeletonFrame:
    torso = f.positions[JOINT_INDEX["torso"]]
    pos = torso + (f.positions - torso) * scale + np.asarray(shift)
    return SkeletonFrame(stamp, user, pos, f.confidence)


@pytest.mark.parametrize(("scale", "shift"), [(1.0, (0.6, 0.0, 0.0)), (0.7, (0.0, 0.0, -0.15))],
                         ids=["the other stands behind", "the other is smaller"])  # fmt: skip
def test_ids_swapped_when_two_people_cross_cut_the_take_for_both(take, clean, scale, shift):
    start, end = _window(clean)
    cut = (start + end) / 2
    rest = [f for f in take if f.stamp < 2.0]  # the person at rest, before the T-pose
    frames = [f for f in take if f.stamp <= end + 2]
    # a bystander (id 2), at rest, shifted and scaled; at `cut` the tracker swaps the ids
    other = [_body(rest[k % len(rest)], scale, shift, 2, f.stamp) for k, f in enumerate(frames)]
    swapped = []
    for a, b in zip(frames, other, strict=True):
        if a.stamp < cut:
            swapped += [a, b]
        else:  # id 1 now follows the bystander's body, id 2 the commanding person's
            swapped += [_as(b, user=1), _as(a, user=2)]
    events, rec, problems = drive(swapped)
    assert problems == []
    assert not _kinds(events, "recognised", "behaviour_started", "rejected")
    (lost,) = [e for e in _kinds(events, "user_lost") if e.user == 1]
    assert lost.reason == "the tracker's id now follows another body"
    assert cut <= lost.time < cut + 0.5
    assert _learned(rec) == 0


@pytest.mark.parametrize("gap", [0.0, 1.5], ids=["id swapped mid-gesture", "lost at the edge"])
def test_a_new_id_mid_gesture_cuts_the_take_and_the_person_commands_again(take, clean, gap):
    start, end = _window(clean)
    cut = (start + end) / 2
    frames = [f for f in take if f.stamp < cut]
    frames += [_as(f, user=7) for f in take if f.stamp >= cut + gap and f.stamp <= end + 2]
    events, rec, problems = drive(frames)
    assert problems == []
    assert not _kinds(events, "recognised", "behaviour_started")  # the cut take: nothing
    (lost,) = [e for e in _kinds(events, "user_lost") if e.user == 1]
    assert lost.reason and lost.time > cut
    assert _learned(rec) == 0
    # the same person, now id 7, raises the attention pose and commands: recognised
    again = frames + _command_again(take, clean, frames[-1].stamp, 7)
    events, rec, problems = drive(again)
    assert problems == []
    (ok,) = _kinds(events, "recognised")
    assert ok.user == 7 and ok.label == GESTURE and _kinds(events, "behaviour_started")


def test_frames_late_in_bursts_under_max_gap_change_nothing(take, clean):
    # every frame arrives at the next multiple of 0.2 s: bursts of six, 0.2 s late at most
    arrive = [0.2 * (int(f.stamp / 0.2) + 1) for f in take]
    events, _, problems = drive(take, arrive)
    assert problems == []
    assert [(e.kind, e.label) for e in events] == [(e.kind, e.label) for e in clean]


def test_frames_delayed_beyond_max_gap_lose_the_command_and_nothing_is_learnt(take, clean):
    start, end = _window(clean)
    mid = (start + end) / 2
    # the network holds every frame of 1 s of the gesture, then delivers them at once
    arrive = [max(f.stamp, mid + 1.0) if mid <= f.stamp < mid + 1.0 else f.stamp for f in take]
    order = sorted(range(len(take)), key=lambda k: arrive[k])
    events, rec, problems = drive([take[k] for k in order], [arrive[k] for k in order])
    assert problems == []
    assert _kinds(events, "user_lost") and not _kinds(events, "behaviour_started")
    assert _learned(rec) == 0


def test_frames_out_of_order_are_ignored_and_the_command_is_still_recognised(take, clean):
    frames = list(take)
    start, end = _window(clean)
    swapped = 0
    for k in range(len(frames) - 1):  # every fourth pair of the command's frames swapped
        if start <= frames[k].stamp <= end and k % 4 == 0:
            frames[k], frames[k + 1] = frames[k + 1], frames[k]
            swapped += 1
    assert swapped > 20
    arrive = sorted(f.stamp for f in frames)  # in list order, at the frame rate
    events, _, problems = drive(frames, arrive)
    assert problems == []
    (ok,) = _kinds(events, "recognised")
    assert ok.label == GESTURE
    # acted on, but a recording with frames out of order is not learnt
    assert _kinds(events, "behaviour_started") and ok.learned is False
    assert ok.reason == "not learnt: frames out of order or repeated"


@pytest.mark.parametrize(("what", "reason"), [("frozen", "frozen frames"),
                                              ("jump", "a joint jumped"),
                                              ("missing", "frames missing")])  # fmt: skip
def test_a_command_with_tracker_trouble_inside_is_acted_on_but_not_learnt(take, clean, what,
                                                                          reason):  # fmt: skip
    start, end = _window(clean)
    mid = next(k for k, f in enumerate(take) if f.stamp > (start + end) / 2)
    frames = list(take)
    if what == "frozen":  # the tracker repeats one skeleton for a third of a second
        frames[mid : mid + 10] = [_as(take[mid], stamp=f.stamp) for f in take[mid : mid + 10]]
    elif what == "jump":  # the right hand is reported 1.5 m off for one frame
        pos = take[mid].positions.copy()
        pos[JOINT_INDEX["right_hand"]] += (0.0, 1.5, 0.0)
        frames[mid] = SkeletonFrame(take[mid].stamp, 1, pos, take[mid].confidence)
    else:  # 0.3 s of frames never arrive
        frames = [f for k, f in enumerate(take) if not mid <= k < mid + 9]
    events, rec, problems = drive(frames)
    assert problems == []
    (ok,) = _kinds(events, "recognised")
    assert ok.label == GESTURE and _kinds(events, "behaviour_started")
    assert ok.learned is False and ok.reason == f"not learnt: {reason}"
    assert _learned(rec) == 0
    # the same command without the trouble is learnt
    (plain,) = _kinds(clean, "recognised")
    assert plain.learned and plain.reason is None


@pytest.mark.parametrize("step", [2.0, 10.0])
def test_the_tracker_clock_stepping_back_ends_the_take_and_the_person_is_heard_again(
    take, clean, step
):
    start, end = _window(clean)
    cut = (start + end) / 2
    frames = [f for f in take if f.stamp < cut]
    arrive = [f.stamp for f in frames]
    after = [f for f in take if cut <= f.stamp <= end + 2]
    frames += [_as(f, f.stamp - step) for f in after]  # stamped `step` s earlier
    arrive += [f.stamp for f in after]  # but arriving on time
    again = _command_again(take, clean, after[-1].stamp - step, 1)
    frames += again
    arrive += [f.stamp + step for f in again]
    events, rec, problems = drive(frames, arrive)
    assert problems == []
    (lost,) = _kinds(events, "user_lost")
    assert lost.reason == "the tracker's clock stepped back" and lost.user == 1
    (ok,) = _kinds(events, "recognised")  # only the command after the step
    assert ok.label == GESTURE and ok.time > lost.time
    assert _learned(rec) <= 1  # at most the command recognised after the step
