"""Bad input never stops the robot's loop: damaged frame streams through InteractionLoop,
damaged messages through the /tf and marker assemblers (:mod:`gesturebot.experiments.fuzz`).

A recorded take is damaged — frozen frames, teleporting joints, gaps, out-of-order and
repeated stamps, huge and tiny values, other users, dropped frames, late bursts, the
tracker's clock stepping back — and driven through the controller, the pose detectors, the
features and the recogniser (all inside :class:`~gesturebot.interaction.loop.InteractionLoop`).
Properties (:func:`~gesturebot.experiments.fuzz.drive`):

* ``InteractionLoop.step`` never raises, and no damage reaches its last-resort guard (no
  ``error`` event: the parts that read frames refuse bad ones themselves);
* every event is of a known kind, and every refusal (``refused``, ``timeout``,
  ``user_lost``, ``error``, ``behaviour_cancelled``) carries a reason;
* the recogniser's memory grows only through a ``labelled`` event (teaching) or a
  ``recognised`` event that says ``learned`` — never from a refused or rejected input;
* the base is never left moving without a running behaviour.

Every run explores anew: the seed is drawn for each run of the suite and printed in
pytest's header (``fuzz seed: N``); ``GESTUREBOT_FUZZ_SEED=N`` replays it, here and in
``gesturebot fuzz --seed N``. Non-finite values cannot reach the loop (``SkeletonFrame``
refuses them): they are fed to the assemblers.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, seed, settings
from hypothesis import strategies as st

from gesturebot.experiments import fuzz
from gesturebot.experiments.fuzz import GESTURE, damage_stream, drive
from gesturebot.recognition import Recognizer
from gesturebot.sensing.openni import OpenNIAssembler
from gesturebot.sensing.skeleton import JOINTS, SkeletonFrame

#: This run's seed (tests/conftest.py draws it and prints it in pytest's header).
FUZZ_SEED = int(os.environ[fuzz.SEED_ENV])
#: Frames the campaign sends through the loop in every run of the suite.
CAMPAIGN_FRAMES = 100_000
CASES = Path(__file__).parent / "fuzz_cases"


@pytest.fixture(scope="module")
def take():
    return fuzz.campaign_take()


def test_a_fresh_seed_fuzzes_100000_frames_through_the_loop_and_the_assemblers(
    tmp_path, record_property
):
    report = fuzz.run_campaign(FUZZ_SEED, frames=CAMPAIGN_FRAMES, out=tmp_path)
    record_property("fuzz_seed", FUZZ_SEED)
    print(f"fuzz seed {FUZZ_SEED}: {report.cases} cases, {report.frames} frames through the "
          f"loop, {report.messages} messages into the assemblers, "
          f"{report.skeletons} out")  # fmt: skip
    assert report.frames >= CAMPAIGN_FRAMES
    assert report.files == report.cases  # one damaged file read with each case
    assert report.skeletons > 0.5 * report.frames  # the assemblers were fed real skeletons
    replay = f"replay: {fuzz.SEED_ENV}={FUZZ_SEED} pytest tests/test_fuzz.py, or gesturebot " \
             f"fuzz --seed {FUZZ_SEED} --case K"  # fmt: skip
    assert not report.failures, f"seed {FUZZ_SEED} ({replay}): {report.failures[:3]}"


def test_a_failing_case_is_saved_and_replays(take, tmp_path, monkeypatch):
    """The campaign's failure path: a loop that raises on one damage is caught as a
    problem, the case written to a file, and the file replays the same problem."""
    from gesturebot.interaction import InteractionLoop

    real = InteractionLoop.step

    def step(self, now, frames):
        if any(f.user_id == 4 for f in frames):
            raise RuntimeError("a planted fault")
        return real(self, now, frames)

    monkeypatch.setattr(InteractionLoop, "step", step)
    plans = ((k, fuzz.make_case(take, 1, k).plan) for k in range(200))
    found = next(k for k, plan in plans if any(d[0] == "user" and d[2] == 4 for d in plan))
    report = fuzz.run_campaign(1, frames=None, out=tmp_path, first_case=found, cases=1)
    (failure,) = report.failures
    assert "step raised RuntimeError: a planted fault" in failure["problems"][0]
    path = Path(failure["file"])
    assert path.name == f"fuzz-1-{found}.npz"
    case, again = fuzz.make_case(take, 1, found), fuzz.load_case(path)
    assert [(f.stamp, f.user_id) for f in again.frames] == [(f.stamp, f.user_id) for f in
                                                             case.frames]  # fmt: skip
    assert all(np.array_equal(a.positions, b.positions) for a, b in
               zip(again.frames, case.frames, strict=True))  # fmt: skip
    assert again.arrive == case.arrive and len(again.messages) == len(case.messages)
    assert fuzz.replay_case(path)[0] == failure["problems"][0]
    monkeypatch.setattr(InteractionLoop, "step", real)
    assert fuzz.replay_case(path) == []  # fixed: the same input passes


def test_a_glitch_frame_far_beyond_the_sensor_is_ignored_not_recognised(take):
    """A frame whose joints are 1e150 m away inside a command (found by the fresh-seed
    fuzzing: it used to reach the recogniser, which refused it, and the loop's guard):
    ignored as a tracker glitch, counted, and the command recognised as without it."""
    from gesturebot.interaction.controller import InteractionController

    clean, _, _ = drive(take)
    start = [e.time for e in clean if e.kind == "recording_started"][-1]  # the command
    end = next(e.time for e in clean if e.kind == "recognised")
    k = next(i for i, f in enumerate(take) if f.stamp > (start + end) / 2)
    glitched = list(take)
    glitched[k] = SkeletonFrame(take[k].stamp, take[k].user_id, take[k].positions * 1e150,
                                take[k].confidence)  # fmt: skip
    events, _, problems = drive(glitched)
    assert problems == []
    assert [e.kind for e in events] == [e.kind for e in clean]
    controller = InteractionController(Recognizer(), ["x"], ask=lambda options: "x")
    assert controller.feed(glitched[k]) == [] and controller.implausible == 1


def test_a_damaged_file_a_reader_fails_on_is_saved_and_replays(take, tmp_path, monkeypatch):
    """The file fuzzing's failure path: a reader that raises anything but its own error
    is caught, the damaged file saved, and replayed."""
    from gesturebot.sensing import importers

    originals = fuzz.file_originals(take)
    k = next(k for k in range(200) if fuzz.file_case(originals, 3, k)[0] == "bvh")

    def broken(path, scale=None):
        raise KeyError("a planted fault")

    monkeypatch.setattr(importers, "read_bvh", broken)
    target, data, problems = fuzz.file_case(originals, 3, k)
    assert target == "bvh" and problems and "KeyError instead of the reader's error" in problems[0]
    path = fuzz.save_file(tmp_path / f"fuzz-3-{k}-bvh.bin", target, data)
    assert fuzz.replay_file(path) == problems
    monkeypatch.undo()
    assert fuzz.replay_file(path) == []


def test_damaged_libraries_are_refused_unchanged_or_load_sound(take):
    """Over many damaged copies of one library, both outcomes occur and nothing else."""
    import tempfile

    from gesturebot.recognition import GestureLibrary, LibraryError

    originals = fuzz.file_originals(take)
    refused = loaded = 0
    rng = np.random.default_rng(FUZZ_SEED)
    for _ in range(60):
        data = fuzz.damage_bytes(originals["library"], "library", rng)
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "lib.gbl"
            path.write_bytes(data)
            try:
                with GestureLibrary.open(path) as lib:
                    lib.load()
                    assert lib.check() == []
                loaded += 1
            except LibraryError:
                assert path.read_bytes() == data
                refused += 1
    assert refused and refused + loaded == 60


@pytest.mark.parametrize("path", sorted(CASES.glob("*.bin")), ids=lambda p: p.name)
def test_saved_damaged_files_replay_clean(path):
    assert fuzz.replay_file(path) == []


@pytest.mark.parametrize("path", sorted(CASES.glob("*.npz")), ids=lambda p: p.name)
def test_saved_cases_replay_clean(path):
    """Inputs that once failed (or were kept as hard cases) pass today."""
    assert fuzz.replay_case(path) == []


# one damage applied to a window of the stream: (kind, where 0-1, *args)
damage = st.one_of(
    st.tuples(st.just("freeze"), st.floats(0, 1), st.integers(5, 90)),
    st.tuples(st.just("teleport"), st.floats(0, 1), st.integers(0, 14), st.floats(-50, 50)),
    st.tuples(st.just("gap"), st.floats(0, 1), st.floats(0.05, 3.0)),
    st.tuples(st.just("reorder"), st.floats(0, 1), st.integers(2, 20)),
    st.tuples(st.just("repeat"), st.floats(0, 1), st.integers(1, 10)),
    st.tuples(st.just("scale"), st.floats(0, 1), st.sampled_from([1e-300, 1e-12, 1e6, 1e150])),
    st.tuples(st.just("user"), st.floats(0, 1), st.integers(2, 5)),
    st.tuples(st.just("drop"), st.floats(0, 1), st.integers(1, 60)),
    st.tuples(st.just("late"), st.floats(0, 1), st.integers(2, 40), st.floats(0.05, 1.5)),
    st.tuples(st.just("clock_back"), st.floats(0, 1), st.floats(0.01, 30.0)),
)


@seed(FUZZ_SEED)
@settings(max_examples=40, derandomize=False)
@given(plan=st.lists(damage, min_size=1, max_size=6))
def test_damaged_streams_never_stop_the_loop(take, plan):
    marks: list[bool] = []
    frames, arrive = damage_stream(take, plan, marks)
    _, _, problems = drive(frames, arrive, marks=marks)  # nothing learnt from damage either
    assert problems == []


def test_the_undamaged_take_teaches_and_recognises(take):
    """The baseline the fuzzing damages: without damage, teaching and a command work."""
    events, rec, problems = drive(take)
    assert problems == []
    kinds = [e.kind for e in events]
    assert "labelled" in kinds and "recognised" in kinds and "behaviour_finished" in kinds
    assert sum(len(rec.examples(g)) for g in rec.gestures) == 2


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
    events, rec, problems = drive(frames, ask=lambda options: asked.append(options) or GESTURE)
    assert problems == []
    refused = [e for e in events if e.kind == "refused"]
    assert any(e.reason == "too long" for e in refused), [e.kind for e in events][:20]
    assert not rec.gestures and not asked


def test_an_empty_stream_and_a_single_frame_are_harmless(take):
    events, rec, problems = drive([])
    assert events == [] and not rec.gestures and problems == []
    events, rec, problems = drive(take[:1])
    assert problems == [] and not rec.gestures


@seed(FUZZ_SEED)
@settings(max_examples=200, derandomize=False)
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
