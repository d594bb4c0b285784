"""Real people's takes: the binary Kinect v2 format of ``../shared/realdata/kinect-v2-takes``
(its README), read by content, and ``gesturebot evaluate`` on it.

What a user relies on: a file written by the project's writer reads back as the same
skeletons; the format is known by its content whatever the file is called; a damaged file
is refused in one line that names the file and the byte offset of the damage; the stream's
``drawn`` order is the README's recipe; and, where the real takes are on disk (every
developer and CI has them; elsewhere those tests skip and say so), the README's reference
table comes out to the digit for the paper's method and ``recommended``, and the peer
accepts what the published peer accepts.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from gesturebot.experiments.evaluate import Config, _drawn, evaluate_takes, run_protocol, summarise
from gesturebot.recognition import configuration
from gesturebot.sensing.importers import (
    KINECT_V2_BINARY_JOINTS,
    SkeletonImportError,
    is_kinect_v2_binary,
    read_kinect_v2_binary,
    write_kinect_v2_binary,
)
from gesturebot.sensing.skeleton import JOINT_INDEX, SkeletonFrame
from gesturebot.sensing.takefolder import LabelledTake, load_takes, read_skeletons
from tests.test_importers import relative, take

REAL = Path(__file__).resolve().parents[2] / "shared" / "realdata" / "kinect-v2-takes"
real = pytest.mark.skipif(not REAL.is_dir(), reason=f"the real takes are not at {REAL}")


def test_a_take_written_by_the_projects_writer_reads_back_as_the_same_skeletons(tmp_path):
    frames = take(45)
    path = write_kinect_v2_binary(tmp_path / "ex_0_moderate", frames, name="circle")
    assert path.stat().st_size == 1 + 6 + 12 + 3 * 45 * 63 * 4 + 4 + 3 * 45 * 4  # 2 empty ticks
    back = read_kinect_v2_binary(path)
    assert len(back) == len(frames)  # the recorder's empty ticks are dropped
    assert np.allclose([f.stamp for f in back], [f.stamp for f in frames], atol=1e-6)
    positions = np.stack([f.positions for f in back]) - np.stack([f.positions for f in frames])
    assert np.max(np.abs(positions)) < 1e-6  # float32, as the format keeps them
    assert np.max(np.abs(relative(back) - relative(frames))) < 1e-6


def test_the_axes_and_joints_land_in_rep_103_as_the_data_sets_readme_maps_them(tmp_path):
    """x = z_cam, y = x_cam, z = y_cam; its feet are Kinect's feet, its neck SpineShoulder."""
    cam = np.zeros((21, 3))
    cam[:, 2] = 2.8
    cam[KINECT_V2_BINARY_JOINTS.index("HandRight")] = [0.3, 0.2, 2.6]
    cam[KINECT_V2_BINARY_JOINTS.index("SpineShoulder")] = [0.0, 0.4, 2.8]
    cam[KINECT_V2_BINARY_JOINTS.index("FootLeft")] = [-0.1, -0.9, 2.7]
    cam[KINECT_V2_BINARY_JOINTS.index("AnkleLeft")] = [-0.1, -0.8, 2.8]
    rows = [np.zeros(63), cam.ravel(), np.zeros(63), cam.ravel()]
    data = (bytes([4]) + b"duck" + struct.pack("<iii", 1, 4, 63)
            + np.asarray(rows, "<f4").tobytes() + struct.pack("<i", 4)
            + np.asarray([10.0, 10.011, 10.022, 10.044], "<f4").tobytes())  # fmt: skip
    (tmp_path / "t").write_bytes(data)
    f0, f1 = read_kinect_v2_binary(tmp_path / "t")
    assert f0.stamp == 0.0 and f1.stamp == pytest.approx(0.033, abs=1e-5)
    assert np.allclose(f0.joint("right_hand"), [2.6, 0.3, 0.2])
    assert np.allclose(f0.joint("neck"), [2.8, 0.0, 0.4])
    assert np.allclose(f0.joint("left_foot"), [2.7, -0.1, -0.9])


def test_the_format_is_known_by_its_content_not_its_name(tmp_path):
    root = tmp_path / "takes"
    for person in ("Sub_a", "Sub_b"):
        for label in ("duck", "push"):
            d = root / person / label
            d.mkdir(parents=True)
            for k in range(2):
                write_kinect_v2_binary(d / f"ex_{k}_moderate", take(30, seed=k), name=label)
    write_kinect_v2_binary(root / "Sub_a" / "push" / "odd.csv", take(30), name="push")
    (root / "LICENSE").write_text("MIT licence\n")  # no take: left alone, no complaint
    (root / "Sub_a" / "notes").write_text("a person's notes, no extension\n")
    takes, problems = load_takes(root)
    assert not problems, problems
    assert len([t for t in takes if t.source.endswith("_moderate")]) == 8
    assert any(t.source.endswith("odd.csv") for t in takes)  # its content, not its name
    assert {t.person for t in takes} == {"Sub_a", "Sub_b"}
    assert is_kinect_v2_binary(root / "Sub_b" / "duck" / "ex_0_moderate")
    assert not is_kinect_v2_binary(root / "LICENSE")
    assert len(read_skeletons(root / "Sub_b" / "duck" / "ex_1_moderate")) == 30
    with pytest.raises(SkeletonImportError, match="no reader"):
        read_skeletons(root / "Sub_a" / "notes")


def _damaged(tmp_path) -> list[tuple[Path, int, str]]:
    good = write_kinect_v2_binary(tmp_path / "good", take(20), name="kick").read_bytes()
    head = 1 + 4 + 12
    frames = 60
    stamps_at = head + frames * 63 * 4
    out = []

    def case(name: str, data: bytes, offset: int, why: str) -> None:
        (tmp_path / name).write_bytes(data)
        out.append((tmp_path / name, offset, why))

    case("truncated", good[: head + 100], head + 100, "truncated")
    case("no_stamps", good[: stamps_at + 4 + 8], stamps_at + 12, "truncated")
    case("trailing", good + b"\0\0\0", len(good), "3 bytes after the time stamps")
    case("count", good[:stamps_at] + struct.pack("<i", 7) + good[stamps_at + 4 :], stamps_at,
         "7 time stamps for 60 frames")  # fmt: skip
    bad = bytearray(good)
    bad[head + 3 * 63 * 4 : head + 3 * 63 * 4 + 4] = struct.pack("<f", float("nan"))
    case("nan", bytes(bad), head + 3 * 63 * 4, "NaN")
    late = bytearray(good)  # frame 3 (the second kept) stamped before frame 0
    late[stamps_at + 4 + 12 : stamps_at + 4 + 16] = struct.pack("<f", -1.0)
    case("backwards", bytes(late), stamps_at + 4 + 12, "time does not increase")
    case("text", b"backflip is a gesture, this is a note about it\n", 0, "not a binary")
    wrong = bytearray(good)
    wrong[1 + 4 + 8 : 1 + 4 + 12] = struct.pack("<i", 75)
    case("components", bytes(wrong), 1 + 4 + 8, "75 components a frame")
    late_nan = bytearray(good)  # the 8th value of the second kept frame
    at = head + 3 * 63 * 4 + 7 * 4
    late_nan[at : at + 4] = struct.pack("<f", float("inf"))
    case("inf", bytes(late_nan), at, "NaN or infinite")
    empty = bytes([4]) + b"kick" + struct.pack("<iiii", 1, 0, 63, 0)
    case("empty", empty, 0, "0 frame(s): a take needs two")
    return out


def test_damaged_takes_are_refused_in_one_line_with_the_byte_offset(tmp_path):
    for path, offset, why in _damaged(tmp_path):
        with pytest.raises(SkeletonImportError) as err:
            read_kinect_v2_binary(path)
        text = str(err.value)
        assert text.startswith(f"{path}:{offset}: ") and why in text, (path.name, text)
        assert "\n" not in text


def test_a_folder_names_every_damaged_take_and_reads_the_rest(tmp_path):
    """In a folder, a take damaged anywhere after its name (its counts included) is named
    in the problems, never passed over in silence nor a crash; the whole ones are read."""
    root = tmp_path / "takes"
    (root / "p" / "kick").mkdir(parents=True)
    write_kinect_v2_binary(root / "p" / "kick" / "ex_0_moderate", take(20), name="kick")
    for path, _, _ in _damaged(tmp_path):
        if path.name != "text":  # a note is no take: left alone
            (root / "p" / "kick" / path.name).write_bytes(path.read_bytes())
    takes, problems = load_takes(root)
    assert [t.source for t in takes] == ["p/kick/ex_0_moderate"]
    damaged = {p.split(":")[0].rsplit("/", 1)[-1] for p in problems}
    assert damaged == {p.name for p, _, _ in _damaged(tmp_path)} - {"text"}, problems


def test_the_writer_refuses_a_name_its_reader_would_refuse(tmp_path):
    for name in ("", "x" * 1025, "two\nlines"):
        with pytest.raises(ValueError, match="printable"):
            write_kinect_v2_binary(tmp_path / "t", take(5), name=name)


def test_the_drawn_stream_order_is_the_readmes_recipe():
    """Per person i (sorted), default_rng([seed, i]): each gesture (sorted) draws a
    permutation of its takes, the first is taught, the rest are shown in a permutation."""
    takes = [LabelledTake(p, g, (), f"{p}/{g}/ex_{k}") for p in ("b", "a") for g in ("y", "x")
             for k in range(5)]  # fmt: skip
    gestures = {g: [t for t in takes if t.person == "b" and t.label == g] for g in ("y", "x")}
    rng = np.random.default_rng([3, 1])  # "b" is the second person in sorted order
    order = {g: rng.permutation(5) for g in ("x", "y")}
    pairs = [(g, int(k)) for g in ("x", "y") for k in order[g][1:]]
    pairs = [pairs[k] for k in rng.permutation(len(pairs))]
    teach, shown = _drawn(3, 1, gestures)
    assert [(g, t.source) for g, t in teach] == [(g, f"b/{g}/ex_{order[g][0]}") for g in "xy"]
    assert [t.source for t in shown] == [f"b/{g}/ex_{k}" for g, k in pairs]


@pytest.fixture(scope="module")
def real_takes():
    if not REAL.is_dir():
        pytest.skip(f"the real takes are not at {REAL}")
    takes, problems = load_takes(REAL)
    assert not problems and len(takes) == 425
    return takes


@real
def test_the_readmes_reference_table_comes_out_to_the_digit(real_takes):
    """The README of kinect-v2-takes (stream, drawn order, seed 0): the paper's method
    85.9 % / 14.1 % learning and 87.9 % / 12.1 % without; ``recommended`` 99.7 % / 0.3 %."""
    configs = [Config(n, configuration(n)) for n in ("paper", "recommended")]
    rep = evaluate_takes(real_takes, configs, ["stream"], 0, order="drawn")
    got = {(r["config"], r["protocol"]): (r["summary"]["tp"], r["summary"]["fp"])
           for r in rep["results"]}  # fmt: skip
    assert got[("paper", "stream")] == (292, 48)  # 85.9 % / 14.1 % of 340
    assert got[("paper", "stream, no learning")] == (299, 41)  # 87.9 % / 12.1 %
    assert got[("recommended", "stream")] == (339, 1)  # 99.7 % / 0.3 %
    assert got[("recommended", "stream, no learning")] == (339, 1)


@real
def test_the_peer_accepts_the_right_answers_the_published_peer_accepts(real_takes):
    """``jackknife`` trains as published (docs/recognition.md): stream TP ≥ 99.4 % with at
    most 0.3 % taken for another; one-shot (teach ex_0, classify ex_1) at most one error.
    Until its GPSR took 4 points it accepted 63.2 % of the stream."""
    peer = Config("jackknife", configuration("jackknife"))
    s = summarise(run_protocol("stream", peer, real_takes, 0, False, {}, "drawn"))
    assert s["commands"] == 340 and s["tp"] >= 338 and s["fp"] <= 1, s
    one = summarise(run_protocol("one-shot", peer, real_takes))
    assert one["commands"] == 85 and one["fp"] + one["fn"] <= 1, one


def test_the_joint_statistics_measure_what_they_say():
    """White noise of σ on a still joint: the residual from a centred 5-frame average has
    RMS σ·√(4/5) and lag-1 autocorrelation −6/20 = −0.3; a joint moving at 1 m/s is never
    still; the durations' ratio is the longest over the shortest per person × gesture."""
    from gesturebot.experiments.sensorstats import duration_ratios, joint_statistics

    rng = np.random.default_rng(5)
    sigma = 0.001
    base = take(400)[0].positions
    takes = []
    for _ in range(10):
        frames = []
        for t in range(300):
            p = base + rng.normal(0.0, sigma, base.shape)
            p[JOINT_INDEX["right_hand"]] = base[JOINT_INDEX["right_hand"]] + [t / 30.0, 0, 0]
            frames.append(SkeletonFrame(t / 30.0, 1, p, np.ones(15)))
        takes.append(frames)
    stats = joint_statistics(takes, {"torso": ("torso",), "hand": ("right_hand",)})
    torso, hand = stats["torso"], stats["hand"]
    # 1 mm of white noise looks like 0.07 m/s of motion: most frames, not all, are still
    assert torso["frames"] == 10 * 296 and torso["still_frames"] > 0.9 * torso["frames"]
    assert torso["still_rms_mm"] == pytest.approx(1000 * sigma * np.sqrt(4 / 5), rel=0.05)
    assert torso["lag1"] == pytest.approx(-0.3, abs=0.03)
    assert hand["still_frames"] == 0 and hand["still_rms_mm"] is None
    labelled = [LabelledTake("p", "g", tuple(take(n)), "x") for n in (31, 46, 61)]
    labelled.append(LabelledTake("q", "g", tuple(take(40)), "y"))  # one take: no ratio
    got = duration_ratios(labelled)
    assert got == {"median": 2.0, "max": 2.0, "groups": 1}
