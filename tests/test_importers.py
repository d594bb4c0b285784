"""Importers of what real sensors export (Azure Kinect JSON, Kinect v2 rows and blocks,
BVH) and the folder of labelled takes ``gesturebot evaluate`` reads.

What a user relies on: a file written by the project's writer reads back as the same
skeletons (relative to the torso, bit for bit where the format keeps every digit); the
sensors' axes and joints land where the docs say; and a damaged file is refused with
``file:line:`` pointing at the damage, never read half-wrong.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from gesturebot.sensing.importers import (
    AZURE_JOINTS,
    KINECT_V2_JOINTS,
    SkeletonImportError,
    read_azure_kinect,
    read_bvh,
    read_kinect_v2_blocks,
    read_kinect_v2_rows,
    write_azure_kinect,
    write_bvh,
    write_kinect_v2_blocks,
    write_kinect_v2_rows,
)
from gesturebot.sensing.recording import Segment, write_recording
from gesturebot.sensing.skeleton import JOINT_INDEX, JOINTS, SkeletonFrame
from gesturebot.sensing.takefolder import load_takes

#: A standing skeleton 3 m in front of the sensor (sensor frame, m), the user facing it:
#: the user's left is the sensor's right (negative y).
STAND = {
    "head": (3.0, 0.0, 1.65), "neck": (3.0, 0.0, 1.45), "torso": (3.0, 0.0, 1.15),
    "left_shoulder": (3.0, -0.2, 1.43), "left_elbow": (3.0, -0.25, 1.15),
    "left_hand": (2.95, -0.27, 0.9), "right_shoulder": (3.0, 0.2, 1.43),
    "right_elbow": (3.0, 0.25, 1.15), "right_hand": (2.95, 0.27, 0.9),
    "left_hip": (3.0, -0.1, 0.9), "left_knee": (3.0, -0.1, 0.5), "left_foot": (3.0, -0.1, 0.08),
    "right_hip": (3.0, 0.1, 0.9), "right_knee": (3.0, 0.1, 0.5), "right_foot": (3.0, 0.1, 0.08),
}  # fmt: skip


def take(n: int = 40, seed: int = 0, hand_path=None) -> list[SkeletonFrame]:
    """A person at 30 Hz whose right hand moves (a circle by default), with noise."""
    rng = np.random.default_rng(seed)
    base = np.array([STAND[j] for j in JOINTS])
    out = []
    for k in range(n):
        p = base + rng.normal(0.0, 0.005, base.shape)
        phase = 2 * np.pi * k / (n - 1)
        circle = (-0.2, 0.15 * np.cos(phase), 0.3 + 0.15 * np.sin(phase))
        move = hand_path(phase) if hand_path else circle
        p[JOINT_INDEX["right_hand"]] += move
        out.append(SkeletonFrame(k / 30.0, 1, p, np.ones(15)))
    return out


def relative(frames) -> np.ndarray:
    p = np.stack([f.positions for f in frames])
    return p - p[:, JOINT_INDEX["torso"] : JOINT_INDEX["torso"] + 1]


@pytest.mark.parametrize(
    ("write", "read", "ext", "exact"),
    [(write_azure_kinect, read_azure_kinect, "json", 1e-12),
     (write_kinect_v2_rows, read_kinect_v2_rows, "csv", 0.0),
     (write_kinect_v2_blocks, read_kinect_v2_blocks, "skeleton", 0.0),
     (write_bvh, read_bvh, "bvh", 1e-12)],
)  # fmt: skip
def test_a_file_written_by_the_projects_writer_reads_back_as_the_same_skeletons(
    tmp_path, write, read, ext, exact
):
    frames = take()
    path = write(tmp_path / f"take.{ext}", frames)
    back = read(path)
    assert len(back) == len(frames)
    assert np.allclose([f.stamp for f in back], [f.stamp - frames[0].stamp for f in frames],
                       atol=1e-6)  # fmt: skip
    assert np.max(np.abs(relative(back) - relative(frames))) <= exact
    if ext != "bvh":  # BVH keeps the performer, not the sensor's place: only relative
        absolute = np.stack([f.positions for f in back]) - np.stack([f.positions for f in frames])
        assert np.max(np.abs(absolute)) <= max(exact, 1e-12)


def test_the_sensors_axes_and_joints_land_in_rep_103_on_the_users_own_sides(tmp_path):
    # Azure Kinect: depth camera x right, y down, z forward, millimetres
    joints = [[0.0, 0.0, 2000.0] for _ in AZURE_JOINTS]
    joints[AZURE_JOINTS.index("HAND_LEFT")] = [100.0, -300.0, 1900.0]  # sensor's right, up
    doc = {"joint_names": list(AZURE_JOINTS),
           "frames": [{"timestamp_usec": t, "bodies": [{"body_id": 7, "joint_positions": joints}]}
                      for t in (0, 33333)]}  # fmt: skip
    (tmp_path / "a.json").write_text(json.dumps(doc))
    f = read_azure_kinect(tmp_path / "a.json")[0]
    assert np.allclose(f.joint("left_hand"), [1.9, -0.1, 0.3])
    assert np.allclose(f.joint("torso"), [2.0, 0.0, 0.0])
    # Kinect v2: camera space x to the sensor's left, y up, z forward, metres
    cam = np.zeros((25, 3))
    cam[:, 2] = 2.5
    cam[KINECT_V2_JOINTS.index("HandRight")] = [0.3, 0.2, 2.4]
    cam[KINECT_V2_JOINTS.index("SpineShoulder")] = [0.0, 0.4, 2.5]  # OpenNI's neck
    rows = [" ".join(map(str, [t, *cam.ravel()])) for t in (0.0, 1 / 30)]
    (tmp_path / "k.txt").write_text("\n".join(rows) + "\n")
    f = read_kinect_v2_rows(tmp_path / "k.txt")[0]
    assert np.allclose(f.joint("right_hand"), [2.4, 0.3, 0.2])
    assert np.allclose(f.joint("neck"), [2.5, 0.0, 0.4])


def test_bvh_rotations_are_applied_in_the_order_written(tmp_path):
    # a root with an arm of one 10 cm bone along +x; the shoulder turned 90° about z
    # puts the hand straight up (+y, BVH's up); the sensor then sees it up (+z)
    names = ["Hips", "Spine", "Neck", "Head", "LeftArm", "LeftForeArm", "LeftHand",
             "RightArm", "RightForeArm", "RightHand", "LeftUpLeg", "LeftLeg", "LeftFoot",
             "RightUpLeg", "RightLeg", "RightFoot"]  # fmt: skip
    lines = [
        "HIERARCHY",
        "ROOT Hips",
        "{",
        "  OFFSET 0 90 0",
        "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
    ]
    for name in names[1:]:
        off = "10 0 0" if name in ("LeftForeArm", "LeftHand") else "0 10 0"
        lines += [f"  JOINT {name}", "  {", f"    OFFSET {off}",
                  "    CHANNELS 3 Zrotation Xrotation Yrotation", "  }"]  # fmt: skip
    lines += ["}", "MOTION", "Frames: 2", "Frame Time: 0.0333333"]
    zero = [0.0] * (6 + 3 * (len(names) - 1))
    turned = list(zero)
    turned[6 + 3 * (names.index("LeftArm") - 1)] = 90.0  # LeftArm's Zrotation
    # flat hierarchy: every joint a child of the root, so LeftForeArm / LeftHand are
    # offset from the root; turn the root's children via the root instead
    turned[3] = 90.0  # the root's Zrotation: every child offset turns with it
    lines += [" ".join(map(str, zero)), " ".join(map(str, turned))]
    (tmp_path / "a.bvh").write_text("\n".join(lines) + "\n")
    frames = read_bvh(tmp_path / "a.bvh", scale=0.01)
    still, turned_f = frames
    # frame 0: the left hand 10 cm along BVH +x from the root = the sensor's −y
    d0 = still.joint("left_hand") - still.joint("torso")
    assert np.allclose(d0, [0.0, -0.1, -0.1])  # torso is Spine: 10 cm above the root
    # frame 1: the root turned 90° about z: BVH +x → +y (up), +y → −x
    d1 = turned_f.joint("left_hand") - turned_f.joint("torso")
    assert np.allclose(d1, [0.0, -0.1, 0.1], atol=1e-12)


def damaged_cases(tmp_path):
    frames = take(6)
    out = []
    # Azure: a frame with 31 joints, on its own line
    p = write_azure_kinect(tmp_path / "short.json", frames)
    text = p.read_text().split("\n")
    k = next(i for i, line in enumerate(text) if '"frame_id": 3' in line)
    doc = json.loads(text[k].rstrip(","))
    doc["bodies"][0]["joint_positions"].pop()
    text[k] = json.dumps(doc) + ","
    p.write_text("\n".join(text))
    out.append((read_azure_kinect, p, k + 1, "31 joint positions"))
    # Azure: truncated
    p2 = tmp_path / "cut.json"
    p2.write_text(write_azure_kinect(tmp_path / "x.json", frames).read_text()[:-300])
    out.append((read_azure_kinect, p2, None, "not JSON"))
    # Kinect v2 rows: a row with a value missing, a NaN, time going back
    p = write_kinect_v2_rows(tmp_path / "rows.csv", frames)
    lines = p.read_text().split("\n")
    for name, change, why in [
        ("missing", lambda r: r.rsplit(",", 1)[0], "100 values"),
        ("nan", lambda r: r.replace(",2,", ",nan,", 1), "NaN"),
        ("back", lambda r: "0.0" + r[r.index(",") :], "does not increase"),
    ]:
        bad = list(lines)
        bad[4] = change(bad[4])
        q = tmp_path / f"rows_{name}.csv"
        q.write_text("\n".join(bad))
        out.append((read_kinect_v2_rows, q, 5, why))
    # Kinect v2 blocks: cut in the middle of a frame's joints
    p = write_kinect_v2_blocks(tmp_path / "b.skeleton", frames)
    lines = p.read_text().split("\n")
    q = tmp_path / "b_cut.skeleton"
    q.write_text("\n".join(lines[:70]) + "\n")
    out.append((read_kinect_v2_blocks, q, None, "truncated"))
    # BVH: a motion row one channel short; the motion cut short
    p = write_bvh(tmp_path / "a.bvh", frames)
    lines = p.read_text().split("\n")
    first = lines.index("MOTION") + 3
    bad = list(lines)
    bad[first + 2] = bad[first + 2].rsplit(" ", 1)[0]
    q = tmp_path / "a_short.bvh"
    q.write_text("\n".join(bad))
    out.append((read_bvh, q, first + 3, "values, the channels need"))
    q2 = tmp_path / "a_cut.bvh"
    q2.write_text("\n".join(lines[: first + 3]) + "\n")
    out.append((read_bvh, q2, first + 4, "truncated"))
    return out


def test_damaged_files_are_refused_with_the_file_and_line_of_the_damage(tmp_path):
    for read, path, line, why in damaged_cases(tmp_path):
        with pytest.raises(SkeletonImportError) as err:
            read(path)
        text = str(err.value)
        assert text.startswith(f"{path}:"), text
        if line is not None:
            assert text.startswith(f"{path}:{line}: "), text
        assert why in text, text


def test_a_folder_of_takes_reads_every_format_and_names_what_it_skipped(tmp_path):
    root = tmp_path / "study"
    writers = {"json": write_azure_kinect, "csv": write_kinect_v2_rows,
               "skeleton": write_kinect_v2_blocks, "bvh": write_bvh}  # fmt: skip
    for person, ext in [("ann", "json"), ("bob", "csv"), ("cy", "skeleton"), ("di", "bvh")]:
        for label in ("circle", "negative_scratch"):
            for k in range(2):
                d = root / person / label
                d.mkdir(parents=True, exist_ok=True)
                writers[ext](d / f"take{k}.{ext}", take(30, seed=k))
    # a project recording with two labelled segments, at the top: the person is its name
    frames = take(60)
    write_recording(root / "eve.jsonl", frames, [Segment("circle", 1, 0.0, 0.9),
                                                 Segment("circle", 1, 1.0, 1.9)])  # fmt: skip
    (root / "ann" / "circle" / "broken.csv").write_text("t,x\n0.0,1,2\n")
    (root / "loose.bvh").write_text("HIERARCHY\n")
    takes, problems = load_takes(root)
    assert sorted({t.person for t in takes}) == ["ann", "bob", "cy", "di", "eve"]
    assert len(takes) == 4 * 4 + 2
    assert sum(t.negative for t in takes) == 8
    assert all(len(t.frames) >= 2 for t in takes)
    assert any("broken.csv:2:" in p for p in problems)
    assert any("loose.bvh:0: cannot tell the person" in p for p in problems)


def test_a_takes_listing_cuts_long_recordings_and_reports_bad_rows(tmp_path):
    write_kinect_v2_rows(tmp_path / "session.csv", take(90))
    (tmp_path / "takes.csv").write_text(
        "file,person,label,start,end\n"
        "session.csv,p1,circle,0.0,1.0\n"
        "session.csv,p1,circle,1.0,2.0\n"
        "session.csv,p1,circle,2.5,2.0\n"
        "missing.csv,p1,circle,,\n"
    )
    takes, problems = load_takes(tmp_path)
    assert [len(t.frames) for t in takes] == [31, 31]
    assert any("takes.csv:4:" in p for p in problems)
    assert any("missing.csv" in p for p in problems)


def test_a_ros_bag_is_cut_into_takes_by_the_listing(tmp_path):
    pytest.importorskip("rosbags")
    from gesturebot.sensing.rosbag import write_tf_bag

    frames = [SkeletonFrame(100.0 + f.stamp, 1, f.positions, f.confidence) for f in take(60)]
    write_tf_bag(tmp_path / "session.bag", frames)
    (tmp_path / "takes.csv").write_text(
        "file,person,label,start,end\nsession.bag,p1,circle,100.0,100.9\n"
        "session.bag,p1,negative_rest,101.0,101.9\n"
    )
    takes, problems = load_takes(tmp_path)
    assert not problems and [t.label for t in takes] == ["circle", "negative_rest"]
    assert takes[1].negative and len(takes[0].frames) == 28
    assert np.allclose(relative(takes[0].frames), relative(frames[:28]), atol=1e-9)
